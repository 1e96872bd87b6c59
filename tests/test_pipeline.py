"""`granrheo pipeline`: the stages run in order, the report holds what they produced, a rerun resumes.

A tiny preset (cells of 10 d, short runs) replaces the shipped ones so that the whole chain takes about
a minute; its numbers are not physics, the orchestration is what is tested: the tiny preset runs clean
(exit status 0, no problem reported), every stage's output exists, the report lists the fitted law, the
solved cases and one comparison row per flow, and a second run reuses the finished DEM runs (no point
and no flow is run again). A stage that fails (here the fit, given a single sweep point) is reported as
a problem, in pipeline.json and report.md, with exit status 1, and the stages that need its output are
skipped. A third run with ``--model nonlocal`` reuses the DEM runs, fits A on the preset's
``nonlocal_fit`` flow into sweep/LAW_nonlocal.json and reports local mu(I) and the nonlocal model side
by side.
"""

import json

import pytest

from granrheo import cli, presets
from granrheo.presets import Preset

TINY = Preset(
    "tiny", "plane_shear.toml",
    sweep_sets=("geometry.L=10", "geometry.n=100", "measure.exclude=2", "run.strain=2",
                "run.transient_strain=1", "run.max_transient_strain=4", "measure.vtu=false"),
    I=(0.02, 0.05, 0.1, 0.2),
    flows={"inclined_plane": ("geometry.L=10", "geometry.n=120", "run.strain=2", "run.transient_strain=1",
                              "run.max_transient_strain=6")},
    fit_include_unsteady=True,  # 100-grain cells are flagged intermittent; the fit is not the point here
    nonlocal_fit=("inclined_plane",),
    description="tiny test preset")


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setitem(presets.PRESETS, "tiny", TINY)


def test_pipeline_runs_every_stage_and_resumes(tiny, tmp_path, capsys):
    out = tmp_path / "p"
    rc = cli.main(["pipeline", "--preset", "tiny", "--out", str(out), "--workers", "2", "--quiet"])
    st = json.loads((out / "pipeline.json").read_text())
    assert st["problems"] == [] and rc == 0, st["problems"]
    assert "## Problems" not in (out / "report.md").read_text()
    # every stage left its files
    sweep = json.loads((out / "sweep" / "sweep.json").read_text())
    assert [round(s["I_target"], 3) for s in sweep] == [0.02, 0.05, 0.1, 0.2]
    assert (out / "sweep" / "LAW.json").exists()
    assert all((out / "solve" / c / "solution.json").exists() for c, s in st["solves"].items() if s["ok"])
    assert (out / "flows" / "inclined_plane" / "summary.json").exists()
    assert (out / "compare" / "inclined_plane" / "comparison.json").exists()
    report = (out / "report.md").read_text()
    law = json.loads((out / "sweep" / "LAW.json").read_text())
    assert f"{law['dilatancy']['nu_max']:.3f}"[:4] in report
    assert "| plane_shear |" in report and "inclined_plane" in report
    assert st["times_s"]["total"] > 0
    # rerun: the DEM runs are reused, so the rerun is much faster than the first run
    t_first = st["times_s"]["sweep"] + st["times_s"]["flows"]
    rc2 = cli.main(["pipeline", "--preset", "tiny", "--out", str(out), "--quiet"])
    st2 = json.loads((out / "pipeline.json").read_text())
    assert st2["problems"] == [] and rc2 == 0, st2["problems"]
    assert sorted(st2["sweep"]["skipped"]) == sorted(s["run_dir"] for s in sweep)
    assert st2["flows"]["inclined_plane"]["how"] == "done"
    assert st2["times_s"]["sweep"] + st2["times_s"]["flows"] < 0.5 * t_first
    # the nonlocal model beside the local one, on the same DEM runs
    rc3 = cli.main(["pipeline", "--preset", "tiny", "--out", str(out), "--quiet", "--model", "nonlocal"])
    st3 = json.loads((out / "pipeline.json").read_text())
    assert st3["problems"] == [] and rc3 == 0, st3["problems"]
    assert st3["nonlocal_fit"]["flows"] == ["inclined_plane"] and st3["nonlocal_fit"]["A"] > 0
    law3 = json.loads((out / "sweep" / "LAW_nonlocal.json").read_text())
    assert law3["nonlocal"]["fitted_on"] == [str(out / "flows" / "inclined_plane")]
    assert law3["friction"] == law["friction"]  # the local law is kept
    cmp3 = json.loads((out / "compare" / "inclined_plane" / "comparison.json").read_text())
    assert cmp3["nonlocal_model"]["errors"]["u"]["all"]["n_points"] == cmp3["errors"]["u"]["all"]["n_points"]
    assert "## Local mu(I) and nonlocal fluidity side by side" in (out / "report.md").read_text()


def test_a_failed_stage_is_reported_as_a_failure(monkeypatch, tmp_path, capsys):
    one = Preset("one", "plane_shear.toml", sweep_sets=TINY.sweep_sets, I=(0.05,), flows={},
                 fit_include_unsteady=True, description="one sweep point: too few for the fit")
    monkeypatch.setitem(presets.PRESETS, "one", one)
    out = tmp_path / "one"
    rc = cli.main(["pipeline", "--preset", "one", "--out", str(out), "--workers", "1", "--quiet"])
    st = json.loads((out / "pipeline.json").read_text())
    assert rc == 1
    assert len(st["problems"]) == 1 and st["problems"][0].startswith("fit:"), st["problems"]
    assert "at least 3" in st["problems"][0]
    assert st["sweep"]["finished"] == 1 and st["law"] is None
    assert st["solves"] == {} and st["comparisons"] == {}  # the stages that need a law were skipped
    report = (out / "report.md").read_text()
    assert "## Problems" in report and st["problems"][0] in report


def test_bad_preset_scene_fails_before_any_run(monkeypatch, tmp_path, capsys):
    bad = Preset("bad", "plane_shear.toml", sweep_sets=TINY.sweep_sets, I=TINY.I,
                 flows={"inclined_plane": ("geometry.n=20",)})
    monkeypatch.setitem(presets.PRESETS, "bad", bad)
    assert cli.main(["pipeline", "--preset", "bad", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "geometry.n" in err[0]
    assert not (tmp_path / "b" / "sweep").exists()  # nothing ran


def test_unknown_preset_is_one_line(capsys):
    assert cli.main(["pipeline", "--preset", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "quick" in err[0]
