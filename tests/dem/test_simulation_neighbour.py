"""A run started from the steady state of a neighbouring point (``Simulation.from_neighbour``) reaches the
steady state of a freshly prepared run: the same nu and mu_eff within their joint errors, without the
preparation.

The cell is small (n = 200, L = 10 d, 4 strain averaged: 3-6 s a run once numba's cache is loaded);
the donor is the same cell at I = 0.05, the point I = 0.1: a sweep starts a point from a slower neighbour
(``granrheo.sweep.neighbour_of``), whose denser packing dilates within the first windows.
"""

import math

import numpy as np
import pytest

from granrheo.config import ConfigError
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation
from granrheo.sweep import run_sweep, sweep_points

SETS = ["geometry.L=10", "geometry.n=200", "measure.exclude=2", "measure.vtu=false", "run.strain=4",
        "run.transient_strain=1", "run.max_transient_strain=8"]


def _scene(I, *more):
    return load_scene("dem/plane_shear.toml", [*SETS, f"drive.I={I}", *more])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A one-worker sweep at I = 0.05 and 0.1 with neighbour starts (0.05, the costlier, runs first and
    is the donor of 0.1), and a fresh run at I = 0.1 with a long transient (at least 8 strain)."""
    d = tmp_path_factory.mktemp("neighbour")
    res = run_sweep("dem/plane_shear.toml", sweep_points(I=[0.05, 0.1]), d / "sweep", workers=1, sets=SETS,
                    neighbour_start=True)
    fresh = Simulation(_scene(0.1, "run.transient_strain=8", "run.max_transient_strain=12"), d / "fresh").run()
    warm = next(s for s in res.summaries if s["run_dir"] == "I=0.1")
    return d, res, fresh, warm


def test_the_steady_state_is_that_of_a_fresh_start(runs):
    """nu, mu_eff and I of the neighbour start agree with those of a fresh run that sheared 8 strain
    before averaging, within 3 joint standard errors, nu's errors doubled: on this cell the scatter of nu
    between runs is twice its reported error (granrheo 0.1.0, 2026-12-17, I = 0.1: nu = 0.7897, 0.7823
    from fresh runs with 4 and 9 transient windows, 0.7852 and 0.7855 from neighbour starts at I = 0.2 and
    0.05; standard deviation 0.0030 against reported errors of 0.0011-0.0017). Both runs are steady."""
    _, _, fresh, warm = runs
    assert warm["steady"] and fresh["steady"]
    for k, inflate in (("nu", 2.0), ("mu_eff", 1.0), ("I", 1.0)):
        joint = inflate * math.hypot(warm[k + "_err"], fresh[k + "_err"])
        assert abs(warm[k] - fresh[k]) < 3 * joint, (k, warm[k], fresh[k], joint)


def test_it_skips_the_preparation_and_says_where_it_started(runs):
    """No preparation samples, fewer steps than the fresh run (90 time units of preparation, 4 strain more
    of transient), the
    donor's folder and I in summary.json, the velocities scaled by I / I_donor; a rerun of the sweep
    reuses both points."""
    d, res, fresh, warm = runs
    donor = d / "sweep" / "I=0.05"
    assert res.neighbour_started == {"I=0.1": "I=0.05"}
    assert warm["start"] == {"from": str(donor.resolve()), "I": 0.05, "velocity_factor": 2.0}
    assert fresh["start"] == {"from": None}
    with np.load(d / "sweep" / "I=0.1" / "timeseries.npz") as z:
        assert not (z["phase"] == 0).any() and (z["phase"] == 1).any()
    assert warm["steps"] < fresh["steps"]
    assert warm["strain_averaged"] == pytest.approx(4.0, abs=0.2)
    again = run_sweep("dem/plane_shear.toml", sweep_points(I=[0.05, 0.1]), d / "sweep", workers=1, sets=SETS,
                      neighbour_start=True)
    assert sorted(again.skipped) == ["I=0.05", "I=0.1"] and again.neighbour_started == {}


def test_a_donor_of_another_scene_is_refused(runs):
    """Another material, or a folder without a checkpoint, is a one-line ConfigError."""
    donor = runs[0] / "sweep" / "I=0.05"
    with pytest.raises(ConfigError, match="not a neighbour.*material.mu"):
        Simulation.from_neighbour(_scene(0.1, "material.mu=0.2"), runs[0] / "x", donor)
    with pytest.raises(ConfigError, match="no checkpoint"):
        Simulation.from_neighbour(_scene(0.1), runs[0] / "x", runs[0] / "nowhere")
