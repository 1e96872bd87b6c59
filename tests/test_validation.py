"""Cross-checks: the law calibrated in plane shear predicts flows with gravity (issue 5, item 4).

The calibration is shipped in ``continuum/laws/dem_reference/`` (LAW.json written by ``granrheo fit`` on a
sweep of the reference plane-shear cell; the commands that made it are in
``continuum/laws/dem_reference/README.md``). The DEM flows are the quick preset's small gravity scenes
(``gravity_runs`` fixture, shared with tests/dem/test_gravity_flows.py); the continuum case of each is
set up from the run itself by ``granrheo.compare`` (no number copied by hand).

Tolerances, on the slip-corrected velocity in the zone where local mu(I) should apply
(``mu_s < S/P < mu_2``, I in the fitted range, more than 3 d from walls and surface), relative to the
largest DEM velocity. These small layers (10-15 d deep, 10 strain) give a different DEM profile for each
seed. Local L2 / max over seeds 1-6 of the quick preset's scenes (granrheo 0.1.0, 2026-12-17,
``python tests/test_validation.py 1 2 3 4 5 6``, one JSON line per run; the test runs seed 1):

* inclined plane: L2 1.6-7.5 %, max 1.9-8.6 % (local zone 51-54 points). Tolerance L2 < 8 %, max < 12 %.
  The DEM profile has a statistical error of about 1 %; the fitted mu(I) is known to +-0.004 at
  I ~ 0.15, which moves the Bagnold velocity (u ~ I) by ~3 %. The rest is the seed-to-seed spread of
  the effective friction of this ~10 d deep layer: on seeds 4 and 5 (4.0 % and 7.5 %) a law with its
  friction lowered by 0.02 predicts the flow better (3.6 % and 0.8 %), on seeds 1-3 and 6 worse
  (6.5-9.7 % against 1.6-2.0 %). Some preparations of a thin layer flow as if less frictional than the
  25 d plane-shear cell of the calibration, which a local law cannot describe.
* shear with gravity: L2 2.3-9.1 %, max 4.5-10.1 % (local zone 111-124 points); over 16 runs on three
  builds of the DEM step of granrheo 0.1.0 (2026-12-13; seeds 1-6 twice and seeds 1-4) L2 1.9-10.1 %,
  max 3.9-13.6 %. Tolerance L2 < 12 %, max < 16 %. Besides the statistics, the creeping zone below the
  yield depth, which local mu(I) cannot describe (rigid there; the DEM creeps), sits at the lower end of
  the local zone, and how far the creep reaches changes from seed to seed.

What the comparison can tell apart is checked on the same DEM run and on the same points (paired, so
the seed-to-seed scatter cancels): the zone is the calibrated law's local zone, fixed by the DEM
profiles, and every law is compared there with the same velocity scale. The calibrated law predicts
each flow better than a law whose friction is raised by 0.05 (about 18 sigma of the fitted mu_s), and
the incline better than one lowered by 0.05. Measured (seeds 1-6, same command): on the incline +0.05
gives L2 15.3-22.0 % (max 20.0-27.0 %), 13.7-16.7 points worse than the calibrated law and above the
tolerance on every seed, and -0.05 gives 12.3-24.4 %, 4.7-22.8 points worse; in shear with gravity
+0.05 gives 5.7-12.7 %, 3.3-3.9 points worse on every seed. In shear with gravity -0.05 predicts the
flow *better* than the calibrated law on 5 of 6 seeds (1.8-4.4 % against 3.7-9.1 %; seed 1: 3.8 %
against 2.3 %): like the incline, this thin layer flows as if less frictional than the 25 d calibration
cell, so that direction is not a negative control there.
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from granrheo.compare import predict_and_compare
from granrheo.laws import load_law, save_law

LAW = "continuum/laws/dem_reference/LAW.json"

TOL = {"inclined_plane": (0.08, 0.12), "shear_gravity": (0.12, 0.16)}

#: friction shifts of the negative controls per flow (module docstring: why not -0.05 in shear with gravity)
SHIFTS = {"inclined_plane": (0.05, -0.05), "shear_gravity": (0.05,)}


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


def _shifted(law_path, shift, folder):
    law = load_law(law_path)
    fr = law.friction
    wrong = dataclasses.replace(law, friction=dataclasses.replace(fr, mu_s=fr.mu_s + shift, mu_2=fr.mu_2 + shift))
    return save_law(wrong, Path(folder) / f"shifted{shift:+.2f}.json")


def _zone(cal: dict) -> np.ndarray:
    """Heights above the continuum base of the calibrated comparison's local zone (its own grid points)."""
    with np.load(Path(cal["continuum_run"]) / "profiles.npz") as z:
        y = z["y"]
    sel = np.zeros(y.shape, bool)
    for y0, y1 in cal["zones"]["local_y"]:
        sel |= (y >= y0) & (y <= y1)
    return y[sel]


def _u_errors_on(y, cmp: dict, cal: dict, run_dir) -> dict:
    """L2 and max of the slip-corrected continuum velocity of comparison ``cmp`` against the DEM at the
    heights ``y`` above the base, relative to the calibrated comparison's velocity scale (the same points
    and the same scale for every law)."""
    with np.load(Path(cmp["continuum_run"]) / "profiles.npz") as z:
        yc, uc = z["y"], z["u"]
    with np.load(Path(run_dir) / "profiles.npz") as z:
        u_dem = np.interp(y + cal["geometry"]["y_base"], z["cg_y"], z["cg_u"])
    assert y.max() <= yc.max() + 1e-9, f"the zone reaches {y.max():.2f} d, above this layer ({yc.max():.2f} d)"
    d = np.interp(y, yc, uc) + cmp["geometry"]["u_base"] - u_dem
    scale = cal["velocity_scale"]
    return {"n_points": int(y.size), "l2_rel": float(np.sqrt(np.mean(d**2)) / scale),
            "max_rel": float(np.max(np.abs(d)) / scale)}


def paired_errors(run_dir, law_path, folder, shifts) -> dict:
    """shift -> u errors in the calibrated law's local zone (shift 0.0: the calibrated law itself)."""
    folder = Path(folder)
    cal = predict_and_compare(run_dir, law_path, folder / "cal")
    y = _zone(cal)
    out = {0.0: _u_errors_on(y, cal, cal, run_dir)}
    # the helper reproduces granrheo.compare's own numbers on the calibrated law's grid
    e = cal["errors"]["u"]["local"]
    assert out[0.0]["n_points"] == e["n_points"], (out[0.0], e)
    assert abs(out[0.0]["l2_rel"] - e["l2_rel"]) < 1e-9 and abs(out[0.0]["max_rel"] - e["max_rel"]) < 1e-9
    for shift in shifts:
        cmp = predict_and_compare(run_dir, _shifted(law_path, shift, folder), folder / f"cmp{shift:+.2f}")
        out[shift] = _u_errors_on(y, cmp, cal, run_dir)
    return out


@pytest.mark.parametrize("flow", ["inclined_plane", "shear_gravity"])
def test_the_calibrated_law_beats_laws_with_shifted_friction(flow, gravity_runs, law_path, tmp_path):
    """Negative control, paired on the same DEM run and on the same points (the local zone of the
    calibrated law): friction raised by 0.05 (mu_s and mu_2), and on the incline also lowered by 0.05,
    predicts the flow worse than the calibrated law; on the incline the +0.05 law misses the tolerance
    (see the module docstring for why -0.05 is no control in shear with gravity)."""
    _, _, _, run_dir = gravity_runs[flow]
    errs = paired_errors(run_dir, law_path, tmp_path, SHIFTS[flow])
    ref = errs[0.0]
    assert ref["n_points"] >= 20, ref
    for shift in SHIFTS[flow]:
        e = errs[shift]
        assert e["l2_rel"] > ref["l2_rel"], (shift, e, ref)
        if flow == "inclined_plane" and shift > 0:
            l2, mx = TOL[flow]
            assert e["l2_rel"] > l2 or e["max_rel"] > mx, e


def _measure(seeds, flows):
    """The numbers of the module docstring: each flow of the quick preset at each seed, the calibrated
    law's u errors and those of the laws shifted by +0.05, -0.05 and -0.02 on the same points, one JSON
    line per run (``python tests/test_validation.py 1 2 3 4 5 6 [inclined_plane|shear_gravity]``)."""
    import tempfile

    from granrheo import presets
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    law_path = Path(__file__).resolve().parent.parent / LAW
    with tempfile.TemporaryDirectory() as tmp:
        for flow in flows:
            for seed in seeds:
                path, sets = presets.gravity_scene("quick", flow)
                folder = Path(tmp) / f"{flow}-{seed}"
                summary = Simulation(load_scene(path, [*sets, f"run.seed={seed}"]), folder / "run").run()
                errs = paired_errors(folder / "run", law_path, folder, (0.05, -0.05, -0.02))
                row = {"flow": flow, "seed": seed, "steady": summary["steady"],
                       **{f"{s:+.2f}": errs[s] for s in errs}}
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    _measure([int(a) for a in sys.argv[1:] if a.isdigit()] or [1],
             [a for a in sys.argv[1:] if not a.isdigit()] or list(TOL))
