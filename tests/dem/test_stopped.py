"""A gravity flow that comes to rest is a result, ``stopped: true``, not a failure (Simulation._has_stopped).

The layers are dem/thin_incline.toml at its shallowest depth (n = 80 grains on L = 20 d, h ~ 4.2 d), one
below and one above its stopping angle: measured with ``python benchmarks/nonlocal_flows.py run``
(granrheo 0.1.0, 2026-12-17), this 4 d layer comes to rest at 16 deg (within ~100 time units of its
deposition; kinetic energy 1e-23 afterwards, 20 orders of magnitude below that of the flow) and flows at
20 deg (u_mean / sqrt(g h) = 0.39, steady). Both are far from the threshold of the criterion (rms grain speed
below 1e-3 sqrt(g h)): the flowing layer moves 400 times faster than it, the stopped one at rest to
rounding; so the classification cannot flip with the seed. Each run costs ~10 s.
"""

import json
import math

import numpy as np
import pytest

from granrheo.cli import main
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import REST_SPEED, Simulation

SETS = ["geometry.n=80", "run.strain=2", "measure.vtu=false", "measure.fabric=false"]


@pytest.fixture(scope="module")
def scene_path(repo_root):
    return repo_root / "dem" / "thin_incline.toml"


def test_a_thin_layer_below_its_stopping_angle_stops(scene_path, tmp_path):
    out = tmp_path / "run"
    # through the command line: a stopped run is a finished run (exit 0)
    assert main(["run", str(scene_path), *sum((["--set", s] for s in SETS + ["geometry.angle_deg=16"]), []),
                 "--out", str(out), "--quiet"]) == 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["stopped"] is True and summ["steady"] is False
    assert "stopped" in summ["notes"]
    with np.load(out / "timeseries.npz") as z:
        E, phase = z["E_kin"], z["phase"]
    # at rest: the averaged packing's kinetic energy is far below the flow's at the start of the transient
    assert E[phase == 2].max() < 1e-6 * E[phase == 1].max()
    with np.load(out / "profiles.npz") as z:
        assert np.nanmax(np.abs(z["u"])) < 1e-3


def test_a_thin_layer_above_its_stopping_angle_flows(scene_path, tmp_path):
    sc = load_scene(scene_path, SETS + ["geometry.angle_deg=20"])
    summ = Simulation(sc, tmp_path / "run").run()
    assert summ["stopped"] is False and summ["steady"] is True
    with np.load(tmp_path / "run" / "profiles.npz") as z:
        rho, u = z["rho"], z["u"]
    ok = rho > 0
    u_mean = float(np.sum(rho[ok] * u[ok]) / np.sum(rho[ok]))
    h = sc.geometry.n / sc.geometry.L
    assert u_mean > 100 * REST_SPEED * math.sqrt(sc.geometry.gravity * h)


def test_walled_shear_is_never_classified_stopped(gravity_runs):
    """Only flows without a moving wall can come to rest; shear with gravity is driven by its wall."""
    _, summary, _, _ = gravity_runs["shear_gravity"]
    assert summary["stopped"] is False
