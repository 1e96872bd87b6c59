"""DEM against nonlocal fluidity on a quick cell, with a paired negative control (issue 12, item 7).

The nonlocal law is the shipped ``continuum/laws/dem_reference/LAW_nonlocal.json``: the local law of
LAW.json (plane shear) with A fitted by ``granrheo fit --nonlocal`` on the 12.5 d chute
(dem/vertical_chute_narrow.toml) and the quick preset's shear with gravity (docs/validation.md,
"Nonlocal fluidity"). The DEM flow here is the quick preset's chute (W = 15 d; fixture ``gravity_runs``),
which A was not fitted on: a prediction.

Paired on the same DEM run and the same points (so the seed-to-seed scatter of the DEM profile cancels),
the criterion is: whole-layer u L2 (relative to the DEM's largest velocity) at most RATIO of that of
local mu(I), and at least GAP below it. The fitted A must pass it; the negative control, the same
nonlocal solve with A = 0 (its local limit), must fail it (it reproduces local mu(I), ratio 1).
Measured on seeds 1-3 of this cell (granrheo 0.1.0, 2026-12-17, ``python tests/test_nonlocal_dem.py 1 2 3``,
one JSON line per seed): fitted A 6.17 / 3.64 / 4.00 %, A = 0 (= local mu(I)) 8.01 / 5.01 / 5.51 %:
ratios 0.73-0.77, gaps 1.37-1.85 points. The absolute level moves with the seed by more than the gap
(no fixed L2 tolerance separates the models on every seed), the paired ratio and gap do not:
RATIO = 0.85 and GAP = 0.7 points leave margins of 2-4 times the seed-to-seed spread of each.
"""

import json
import sys
from pathlib import Path

import pytest

from granrheo.compare import predict_and_compare

LAW = "continuum/laws/dem_reference/LAW_nonlocal.json"

#: fitted / local whole-layer u L2 must be below RATIO and the difference above GAP (module docstring)
RATIO = 0.85
GAP = 0.007


def paired(run_dir, law_path, folder) -> dict:
    """Whole-layer u L2 and max of the fitted nonlocal model and of A = 0 on the same DEM run and points."""
    fitted = predict_and_compare(run_dir, law_path, Path(folder) / "fitted", model="nonlocal")
    zero = predict_and_compare(run_dir, law_path, Path(folder) / "zero", model="nonlocal",
                               nonlocal_table={"A": 0.0})
    out = {}
    for key, res in (("fitted", fitted), ("A0", zero)):
        for zone in ("all", "nonlocal"):
            e = res["nonlocal_model"]["errors"]["u"][zone]
            out[f"{key}_{zone}"] = {"l2_rel": e["l2_rel"], "max_rel": e["max_rel"], "n_points": e["n_points"]}
    # A = 0 is the local law: its nonlocal solve reproduces the local solve on the same points
    loc = zero["errors"]["u"]["all"]["l2_rel"]
    out["local_solve"] = loc
    return out


def passes(e: dict, local: float) -> bool:
    """The paired criterion of the module docstring for a model's whole-layer error ``e``."""
    return e["l2_rel"] <= RATIO * local and local - e["l2_rel"] >= GAP


def test_fitted_A_predicts_the_quick_chute_and_A0_does_not(gravity_runs, repo_root, tmp_path):
    _, summary, _, run_dir = gravity_runs["vertical_chute"]
    assert summary["steady"]
    r = paired(run_dir, repo_root / LAW, tmp_path)
    local = r["local_solve"]
    assert abs(r["A0_all"]["l2_rel"] - local) < 2e-3, r  # the local limit of the solver is local mu(I)
    assert passes(r["fitted_all"], local), r
    assert not passes(r["A0_all"], local), r


def _measure(seeds):
    import tempfile

    from granrheo import presets
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            path, sets = presets.gravity_scene("quick", "vertical_chute")
            folder = Path(tmp) / f"chute-{seed}"
            Simulation(load_scene(path, [*sets, f"run.seed={seed}"]), folder / "run").run()
            print(json.dumps({"seed": seed, **paired(folder / "run", root / LAW, folder)}), flush=True)


if __name__ == "__main__":
    _measure([int(a) for a in sys.argv[1:]] or [1])
