"""The public API (docs/api.md): its worked example runs, its names resolve, and importing it is light.

The worked example is the doc's ```python blocks, run in order in one namespace from the repository's
root, so that the documented calls and their asserted outcomes (a dense sheared DEM flow, the exact
incline profile to 1e-5) stay true.
"""

import importlib
import os
import re
import subprocess
import sys

import pytest

import granrheo

#: modules that `import granrheo` and `granrheo --help` must not load (each costs 0.1-2 s at start-up)
HEAVY = ("numpy", "scipy", "numba", "matplotlib", "skfem", "meshio", "dask", "distributed", "tqdm")


def doc_blocks(path):
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def test_worked_example_of_docs_api_runs(repo_root, monkeypatch, capsys):
    blocks = doc_blocks(repo_root / "docs" / "api.md")
    assert len(blocks) >= 2, "docs/api.md lost its worked example"
    monkeypatch.chdir(repo_root)
    namespace = {"__name__": "docs_api_example"}
    for block in blocks:
        exec(compile(block, "docs/api.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "mu_eff =" in out and "±" in out and "inclined_plane" in out
    assert namespace["summary"]["steps"] > 0 and namespace["sol"]["iterations"] > 0


def test_every_documented_name_resolves(repo_root):
    text = (repo_root / "docs" / "api.md").read_text()
    table = re.findall(r"^\| `(\w+)\(", text, flags=re.M)
    assert set(table) == set(granrheo._API) - {"ConfigError"}
    for name in granrheo.__all__:
        assert getattr(granrheo, name) is not None
    assert granrheo.solve_case.__module__ == "granrheo.continuum.solve"
    assert issubclass(granrheo.ConfigError, ValueError)
    with pytest.raises(AttributeError, match="no_such_name"):
        granrheo.no_such_name
    # the function, even once its submodule of the same name is imported (docs/fitting.md)
    importlib.import_module("granrheo.fit.calibrate")
    from granrheo.fit import calibrate

    assert callable(calibrate) and calibrate is granrheo.calibrate


def _loaded_by(code):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    res = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, env=env, check=True)
    return set(res.stdout.split()) if res.stdout else set()


@pytest.mark.parametrize("code", [
    "import granrheo",
    "import granrheo.fit, granrheo.dem, granrheo.continuum",
    "from granrheo import cli\ncli.build_parser()",
])
def test_import_and_parsing_load_no_numerical_library(code):
    """`granrheo --help` is fast because nothing heavy is imported until a command runs."""
    loaded = _loaded_by(code)
    assert "granrheo" in loaded
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY)
    assert heavy == [], heavy


def test_help_of_every_command_and_the_fit_forms(capsys):
    from granrheo import cli
    from granrheo.commands import COMMANDS
    from granrheo.fit.calibrate import LAW_CHOICES

    parser = cli.build_parser()
    helps = {}
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([name, "--help"])
        assert exc.value.code == 0
        helps[name] = capsys.readouterr().out
        assert helps[name].startswith(f"usage: granrheo {name}")
    # the --law metavar of `granrheo fit` names the library's choices; with SWEEPDIR the command accepts
    # exactly them (--law is also a LAW.json path for --nonlocal, so the check is the command's, in one line)
    from granrheo.commands.fit import _friction_form
    from granrheo.config import ConfigError

    assert "{" + ",".join(LAW_CHOICES) + "}" in helps["fit"]
    for form in LAW_CHOICES:
        assert _friction_form(parser.parse_args(["fit", "S", "--law", form]).law) == form
    with pytest.raises(ConfigError, match="--law 'cubic': with SWEEPDIR choose from"):
        _friction_form(parser.parse_args(["fit", "S", "--law", "cubic"]).law)


def test_value_with_error_is_the_one_formatter():
    from granrheo.report import value_with_error

    assert value_with_error(0.37123, 0.0021) == "0.3712 ± 0.0021"
    assert value_with_error(0.051234, 0.00031) == "0.05123 ± 0.00031"
    assert value_with_error(12.345, 1.5) == "12.3 ± 1.5"
    assert value_with_error(1234.5, 25.0) == "1234 ± 25"
    assert value_with_error(0.123456, None) == "0.12346"
    assert value_with_error(0.123456, float("nan"), digits=3) == "0.123"
    assert value_with_error(None, 0.1) == "n/a" and value_with_error(float("nan")) == "n/a"


# --------------------------------------------------------------------------- the pipeline's report and exit code
def _state(problems=(), extrapolation=None):
    """A pipeline state as run_pipeline leaves it, for one shipped case and one flow (no DEM run)."""
    from granrheo.pipeline import solution_flags

    sol = {"case": {"solver": {"delta": 1e-9}}, "creep_rel": 0.0, "regularisation_error": 0.0}
    if extrapolation is not None:
        sol["extrapolation"] = extrapolation
    flags = solution_flags(sol)
    warnings = [f"solve inclined_plane: {w}" for w in flags["warnings"]]
    errs = {"l2_rel": 0.05, "max_rel": 0.1, "n_points": 10}
    return {"preset": "tiny", "description": "a test state", "out": "OUT", "problems": list(problems),
            "warnings": warnings, "times_s": dict.fromkeys(("sweep", "fit", "solve", "flows", "compare", "total"), 1.0),
            "law": "OUT/sweep/LAW.json", "sweep": {"points": 4, "finished": 4},
            "law_content": {"dilatancy": {"nu_max": 0.81, "nu_max_err": 0.002, "a": 0.3, "a_err": 0.01},
                            "friction": {"form": "linear", "mu_min": 0.26, "mu_min_err": 0.003, "b": 0.9,
                                         "b_err": 0.05}},
            "fit_table": [], "fit_notes": [], "figures": [],
            "solves": {"inclined_plane": {"ok": True, "iterations": 9, "wall_time_s": 0.05,
                                          "error": {"u_max_rel": 1e-7}, "u_max": 1.0, **flags}},
            "flows": {"inclined_plane": {"ok": True, "steady": True, "wall_time_s": 10.0}},
            "comparisons": {"inclined_plane": {"ok": True, "errors": {"u": {"local": errs, "nonlocal": errs},
                                                                      "nu": {"local": errs, "nonlocal": errs}},
                                               "errors_no_slip": {"u": {"local": errs}}, "dem_u_error_scale": 0.02,
                                               **flags}}}


def test_report_shows_each_flows_extrapolation_and_warnings():
    from granrheo.pipeline import render_report

    ext = {"warnings": ["the flow is outside the well-posed range on 12 % of the layer"], "ill_posed_fraction": 0.12,
           "outside_I_range_fraction": 0.031, "ill_posed_everywhere": False}
    report = render_report(_state(extrapolation=ext))
    assert "every stage ran clean, 1 warning(s)" in report
    assert "## Warnings" in report and "- solve inclined_plane: the flow is outside the well-posed" in report
    row = next(line for line in report.splitlines() if line.startswith("| inclined_plane | converged"))
    assert "ill-posed 12.0 %, outside I range 3.1 %" in row and "outside the well-posed range" in row
    flow_row = next(line for line in report.splitlines() if line.startswith("| [inclined_plane]"))
    assert flow_row.rstrip().endswith("ill-posed 12.0 %, outside I range 3.1 % |")
    assert "mu_min = 0.2600 ± 0.0030" in report
    everywhere = render_report(_state(extrapolation=dict(ext, ill_posed_everywhere=True)))
    assert "ill-posed everywhere" in everywhere
    # a solution.json without the record (older solver) reads n/a, with no warning section
    plain = render_report(_state())
    assert "## Warnings" not in plain and "every stage ran clean, no warnings" in plain
    assert "| n/a | none |" in plain


def test_pipeline_exit_code_and_problems_on_stderr(monkeypatch, capsys):
    import granrheo.pipeline
    from granrheo import cli

    for problems, rc in (((), 0), (("flow inclined_plane: run stopped",), 1)):
        monkeypatch.setattr(granrheo.pipeline, "run_pipeline", lambda *a, st=_state(problems), **k: st)
        assert cli.main(["pipeline", "--preset", "tiny", "--quiet"]) == rc
        cap = capsys.readouterr()
        assert cap.out.strip() == "wrote OUT/report.md"
        if problems:
            assert "granrheo pipeline: problem: flow inclined_plane: run stopped" in cap.err
            assert "1 stage problem(s)" in cap.err and "exit code 1" in cap.err
        else:
            assert cap.err == ""


# --------------------------------------------------------------------------- io: the public writers other modules use
def test_atomic_write_via_and_jsonable(tmp_path):
    import numpy as np

    from granrheo.io import FILE_MODE, atomic_write_via, jsonable

    target = tmp_path / "field.vtu"
    seen = []

    def writer(name):
        seen.append(name)
        with open(name, "w") as fh:
            fh.write("data")

    atomic_write_via(target, writer)
    assert target.read_text() == "data" and seen[0].endswith(".vtu")   # the writer sees the real suffix
    assert target.stat().st_mode & 0o777 == FILE_MODE
    with pytest.raises(RuntimeError):
        atomic_write_via(target, lambda name: (writer(name), (_ for _ in ()).throw(RuntimeError("disk full"))))
    assert target.read_text() == "data" and sorted(p.name for p in tmp_path.iterdir()) == ["field.vtu"]
    assert jsonable({"a": np.float64("nan"), "b": np.arange(2), "c": (np.int32(3), float("inf"))}) == \
        {"a": None, "b": [0, 1], "c": [3, None]}
