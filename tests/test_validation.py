"""Cross-checks: the law calibrated in plane shear predicts flows with gravity (issue 5, item 4).

The calibration is shipped in ``continuum/laws/dem_reference/`` (LAW.json written by our own
``granrheo fit`` on a sweep of the reference plane-shear cell; the commands that made it are in
``continuum/laws/dem_reference/README.md``). The DEM flows are the quick preset's small gravity scenes
(``gravity_runs`` fixture, shared with tests/dem/test_gravity_flows.py); the continuum case of each is
set up from the run itself by ``granrheo.compare`` (no number copied by hand).

Tolerances, on the slip-corrected velocity in the zone where local mu(I) should apply
(``mu_s < S/P < mu_2``, I in the fitted range, more than 3 d from walls and surface), relative to the
largest DEM velocity. These small layers (10-15 d deep, 10 strain) give a different DEM profile for each
seed; measured in session 3 (local L2 / max; seeds 1-6 of this engine, and for shear with gravity also a
second series of seeds 1-6 during its development and seeds 1-4 of session 2's engine):

* inclined plane: L2 1.6-7.5 %, max 1.9-8.6 %. Tolerance L2 < 8 %, max < 12 %. The DEM profile has a
  statistical error of about 1 %; the fitted mu(I) is known to +-0.004 at I ~ 0.15, which moves the
  Bagnold velocity (u ~ I) by ~3 %. The main difference is physical: this layer is only ~10 d deep, and
  it flows as if its friction were ~0.02 lower than in the 25 d plane-shear cell of the calibration (a law
  shifted by -0.02 predicts it to 2.4 %; the law of the quick preset's 20 d cell to 1.4 %): the size
  dependence of mu(I) in thin layers, which a local law cannot have.
* shear with gravity: L2 1.9-10.1 %, max 3.9-13.6 % over 16 runs. Tolerance L2 < 12 %, max < 16 %.
  Besides the statistics, the creeping zone below the yield depth, which local mu(I) cannot describe
  (rigid there; the DEM creeps), sits at the lower end of the local zone, and how far the creep reaches
  changes from seed to seed. (Session 2 stated 6 % / 12 %, from seed 1 alone; its seed 4 gives 9.6 %.)

What the comparison can tell apart is checked on the same DEM run (paired, so the seed-to-seed scatter
cancels): the calibrated law predicts each flow better than a law whose friction is raised by 0.05 (about
18 sigma of the fitted mu_s), and the incline better than one lowered by 0.05. Measured (6 incline runs,
12 in shear with gravity): +0.05 gives L2 15-22 % on the incline (where it also fails the absolute tolerance) and 6.1-16.3 % in
shear with gravity, 2.9-6.2 points worse than the calibrated law on every run; -0.05 gives 12-25 % on the
incline. In shear with gravity, -0.05 predicts the flow *better* than the calibrated law on 5 of 6 runs
(1.7-4.6 % against 2.3-9.1 %): like the incline, this thin layer flows as if less frictional than the
25 d calibration cell, so that direction is not a negative control there.
"""

import dataclasses

import pytest

from granrheo.compare import predict_and_compare
from granrheo.laws import load_law, save_law

LAW = "continuum/laws/dem_reference/LAW.json"

TOL = {"inclined_plane": (0.08, 0.12), "shear_gravity": (0.12, 0.16)}


@pytest.fixture(scope="module")
def law_path(repo_root):
    p = repo_root / LAW
    assert p.exists(), f"the shipped calibration {LAW} is missing"
    return p


@pytest.mark.parametrize("flow", ["inclined_plane", "shear_gravity"])
def test_calibrated_law_predicts_the_gravity_flow(flow, gravity_runs, law_path, tmp_path):
    _, summary, _, run_dir = gravity_runs[flow]
    assert summary["steady"]
    res = predict_and_compare(run_dir, law_path, tmp_path / "cmp")
    e = res["errors"]["u"]["local"]
    l2, mx = TOL[flow]
    assert e["n_points"] >= 20, res["zones"]
    assert e["l2_rel"] < l2 and e["max_rel"] < mx, e
    # the solid fraction in the local zone is predicted by the dilatancy law to 0.02
    assert res["errors"]["nu"]["local"]["l2_rel"] < 0.02


def _shifted(law_path, shift, tmp_path):
    law = load_law(law_path)
    fr = law.friction
    wrong = dataclasses.replace(law, friction=dataclasses.replace(fr, mu_s=fr.mu_s + shift, mu_2=fr.mu_2 + shift))
    return save_law(wrong, tmp_path / f"shifted{shift:+.2f}.json")


@pytest.mark.parametrize("flow", ["inclined_plane", "shear_gravity"])
def test_the_calibrated_law_beats_laws_with_shifted_friction(flow, gravity_runs, law_path, tmp_path):
    """Negative control, paired on the same DEM run: friction raised by 0.05 (mu_s and mu_2), and on the
    incline also lowered by 0.05, predicts the flow worse than the calibrated law; on the incline the
    +0.05 law misses the tolerance (see the module docstring for why -0.05 is no control in shear with
    gravity)."""
    _, _, _, run_dir = gravity_runs[flow]
    ref = predict_and_compare(run_dir, law_path, tmp_path / "cal")["errors"]["u"]["local"]
    for shift in ((0.05, -0.05) if flow == "inclined_plane" else (0.05,)):
        res = predict_and_compare(run_dir, _shifted(law_path, shift, tmp_path), tmp_path / f"cmp{shift:+.2f}")
        e = res["errors"]["u"]["local"]
        assert e["n_points"] == 0 or e["l2_rel"] > ref["l2_rel"], (shift, e, ref)
        if flow == "inclined_plane" and shift > 0:
            l2, mx = TOL[flow]
            assert e["n_points"] == 0 or e["l2_rel"] > l2 or e["max_rel"] > mx, e
