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


def test_rest_in_averaging_finds_a_layer_that_stopped_after_its_steady_test():
    """Near h_stop a layer judged steady can decelerate and come to rest tens of strain later
    (benchmarks/nonlocal_flows.py found 18 such runs of thin inclines at 15.5-18 deg, granrheo 0.1.0,
    2026-12-18), or stop and slide again (stick-slip). The classification reads the averaging samples only:
    a layer at rest in its transient or preparation does not count, one at rest at the last sample is
    stopped, one at rest before and moving at the end is flagged. Threshold: rms speed 1e-3 sqrt(g h)."""
    from granrheo.dem.simulation import at_rest, rest_in_averaging

    M, v = 100.0, 0.5                       # E at the threshold: M (REST_SPEED v)^2 / 2
    E_rest = 0.5 * M * (REST_SPEED * v) ** 2
    assert at_rest([0.99 * E_rest, 1.01 * E_rest, 0.0, -1e-30], M, v).tolist() == [True, False, True, True]
    flowing = np.full(6, 1e4 * E_rest)
    phase = np.array([0, 1, 1, 2, 2, 2])
    rest_in_transient = flowing.copy()
    rest_in_transient[1] = 0.0
    assert rest_in_averaging(rest_in_transient, phase, M, v) == (None, False)
    stops = flowing.copy()
    stops[4:] = 1e-20
    assert rest_in_averaging(stops, phase, M, v) == (1, True)
    stick_slip = flowing.copy()
    stick_slip[3] = 1e-20
    assert rest_in_averaging(stick_slip, phase, M, v) == (0, False)
    assert rest_in_averaging(flowing, phase, M, v) == (None, False)
    assert rest_in_averaging(flowing[:3], phase[:3], M, v) == (None, False)


def test_a_window_at_rest_never_starts_the_averaging(scene_path):
    """The steadiness tests compare windows' means and drifts; a layer coming to rest can pass them on
    the very window in which it stops (a 5.7 d layer at 17 deg did, benchmarks/nonlocal_flows.py). The
    averaging must not start on a window at rest: only an incline or chute window below the rest speed
    is one, a driven layer never is."""
    sim = Simulation(load_scene(scene_path, SETS + ["geometry.angle_deg=16"]), None)
    M = float(np.sum(sim.sys.mass[: sim.n]))
    v = sim._rest_scale()[0]
    E_rest = 0.5 * M * (REST_SPEED * v) ** 2
    assert sim._window_at_rest({"E": 0.5 * E_rest}) and not sim._window_at_rest({"E": 2.0 * E_rest})
    sim.state.windows = [{"E": 1e3 * E_rest}]     # a flowing window; the one closed below is at rest
    sim._is_steady = lambda: True          # the case of the run above: the tests pass on its last window
    sim.state.win_n, sim.state.win_H, sim.state.win_E = 1, 4.0, 0.5 * E_rest
    sim.state.win_mvx, sim.state.win_m = np.zeros(3), np.zeros(3)   # no profile: the rates are not needed
    sim._close_window()
    assert sim.phase != "average" and not sim.state.steady and not sim.state.stopped
    sim.state.win_n, sim.state.win_H, sim.state.win_E = 1, 4.0, 0.5 * E_rest
    sim.state.win_mvx, sim.state.win_m = np.zeros(3), np.zeros(3)
    sim._close_window()                     # the second window at rest in a row: stopped
    assert sim.phase == "average" and sim.state.stopped and not sim.state.steady
