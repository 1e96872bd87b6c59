"""The transient's steady-state test (``Simulation._is_steady``) on synthetic transient windows.

The kinetic-energy test allows a drift within ``DRIFT_SIGMAS`` standard errors of the windows' trend: a
stationary but noisy series (the quick cell at I = 0.01: window-to-window scatter of E of 20-40 %) passes
at once, a real relaxation (a smooth ramp) still fails, and series with little scatter get the decision
of the bare 15 % tolerance.
"""

import math

import numpy as np
import pytest

from granrheo import presets
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import RunState, Simulation, window_trend


def _judge(windows, sets=()):
    """``_is_steady`` of a plane-shear run whose closed transient windows are ``windows``."""
    sim = Simulation.__new__(Simulation)
    sim.scene = load_scene("dem/plane_shear.toml", ["geometry.n=400", "geometry.L=20", *sets])
    sim.state = RunState(phase="transient", strain_tr=float(len(windows)), windows=windows)
    return sim._is_steady()


def _windows(E, H=20.6):
    return [{"H": H, "E": float(e), "I": 0.01, "V": 0.2, "Q": math.nan, "adjusted": False} for e in E]


def test_window_trend_of_a_line_and_of_noise():
    """On an exact line the change is slope (k - 1) with zero error; on noise of standard deviation s the
    error is about s (k - 1) / sqrt(sum (x - xbar)^2) (= 1.34 s for four windows)."""
    change, err = window_trend([1.0, 1.5, 2.0, 2.5])
    assert change == pytest.approx(1.5) and err == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(3)
    errs = [window_trend(rng.normal(0.0, 1.0, 4))[1] for _ in range(4000)]
    # the residual variance has 2 degrees of freedom: E[s_hat^2] = s^2, so the rms of the error is 1.34
    assert math.sqrt(np.mean(np.square(errs))) == pytest.approx(3 / math.sqrt(5), rel=0.05)
    assert window_trend([2.0])[1] == math.inf and window_trend([2.0, 3.0])[1] == math.inf


def test_noisy_stationary_energy_is_steady():
    """A stationary E with 30 % window scatter is steady in most sets of four windows: 0.90 of these 400
    draws with the error term (asserted above 0.8: 7 binomial sigma below), 0.31 with the bare 15 % test
    (P(|N(0, 0.4)| < 0.15) = 0.29: the change of the line has a standard deviation of 1.34 x 0.3)."""
    rng = np.random.default_rng(11)
    draws = [3.0 * (1 + 0.3 * rng.standard_normal(4)) for _ in range(400)]
    ok = np.mean([_judge(_windows(E)) for E in draws])
    bare = np.mean([window_trend(E)[0] < 0.15 * E.mean() for E in draws])
    assert ok > 0.8
    assert bare < 0.45


@pytest.mark.parametrize("ramp", [0.15, 0.25, -0.15])
def test_a_relaxing_energy_is_not_steady(ramp):
    """A ramp of 15-25 % of the first window's E per window with 3 % scatter (the gravity flows' E
    relaxes by 5-20 % per window) is a transient in every draw: the change of its line (37-58 % of
    the mean) exceeds 15 % of the mean + 2 sigma (about 8 % of it)."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        E = 3.0 * (1 + ramp * np.arange(4.0)) * (1 + 0.03 * rng.standard_normal(4))
        assert not _judge(_windows(E))


def test_quiet_series_keep_the_bare_tolerance():
    """With 1 % scatter the error term adds at most ~3 % of E: a steady series passes, a drift of 25 %
    over the four windows fails, as with the bare tolerance; a drifting gap fails whatever E does."""
    rng = np.random.default_rng(8)
    for _ in range(100):
        noise = 1 + 0.01 * rng.standard_normal(4)
        assert _judge(_windows(3.0 * noise))
        assert not _judge(_windows(3.0 * (1 + 0.25 / 3 * np.arange(4.0)) * noise))
    drifting_gap = _windows([3.0] * 4)
    for k, w in enumerate(drifting_gap):
        w["H"] = 20.6 + 0.05 * k
    assert not _judge(drifting_gap)


def test_the_quick_cell_at_low_I_ends_its_transient_on_the_first_four_windows():
    """The kinetic energy of the first four transient windows of the quick cell at I = 0.01 (seed 1,
    granrheo 0.1.0, ``granrheo pipeline --preset quick``): 3.815, 2.626, 2.049, 2.306 with the gap
    20.56-20.63; the bare 15 % test failed there and on 14 more windows (19 in all)."""
    E = [3.815, 2.626, 2.049, 2.306]
    assert window_trend(E)[0] > 0.15 * np.mean(E)
    w = _windows(E)
    for x, H in zip(w, (20.560, 20.586, 20.626, 20.529)):
        x["H"] = H
    assert _judge(w, ("drive.I=0.01",))


def _judge_flow(Q, E=50.0, H=16.0):
    """``_is_steady`` of the quick chute whose last 16 closed transient windows have flow rates ``Q`` (a
    steady gap and kinetic energy: only the flow-rate test decides)."""
    sim = Simulation.__new__(Simulation)
    path, sets = presets.gravity_scene("quick", "vertical_chute")
    sim.scene = load_scene(path, sets)
    windows = [{"H": H, "E": E, "I": math.nan, "V": 0.0, "Q": float(q), "adjusted": False} for q in Q]
    sim.state = RunState(phase="transient", strain_tr=float(len(windows)), windows=windows)
    return sim._is_steady()


def test_noisy_stationary_flow_rate_is_steady():
    """The quick chute's flow rate scatters by 10-15 % from window to window once it has reached its
    level (Q = 0.45-0.68 around 0.55, windows 3-70 of a start from the law's profile, seed 1): a
    stationary Q of that scatter (12 %) passes in most sets of 16 windows, 0.955 of these 400 draws with
    the error term (asserted above 0.8), against 0.13 with the bare 1 % on the means of the two halves
    (their difference has a standard deviation of 0.06 of Q: P(|N(0, 0.06)| < 0.012) = 0.16)."""
    rng = np.random.default_rng(13)
    draws = [0.55 * (1 + 0.12 * rng.standard_normal(16)) for _ in range(400)]
    ok = np.mean([_judge_flow(Q) for Q in draws])
    bare = np.mean([abs(Q[8:].mean() - Q[:8].mean()) < 0.01 * Q.mean() + 1e-3 for Q in draws])
    assert ok > 0.8
    assert bare < 0.25


@pytest.mark.parametrize("decay", [0.03, 0.01, -0.01])
def test_a_relaxing_flow_rate_is_not_steady(decay):
    """A flow rate drifting by 1-3 % of its first window per window with 2 % scatter (the chute started
    from its preparation: Q from 2.2 to 0.55 over 20 windows, 2-10 % per window; the quick incline
    accelerating by 1-2 % per window) is a transient in every draw: its line's half-means differ by
    8-24 % of Q, beyond 1 % + 2 sigma (about 2 % of Q)."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        Q = 0.55 * (1 - decay * np.arange(16.0)) * (1 + 0.02 * rng.standard_normal(16))
        assert not _judge_flow(Q)


def test_quiet_flow_rates_keep_the_bare_tolerance():
    """With 0.2 % scatter the error term adds about 0.2 % of Q: a steady Q passes, a drift of 0.3 % per
    window (2.4 % between the halves) fails, as with the bare 1 %; fewer than 16 windows never pass."""
    rng = np.random.default_rng(9)
    for _ in range(100):
        noise = 1 + 0.002 * rng.standard_normal(16)
        assert _judge_flow(0.55 * noise)
        assert not _judge_flow(0.55 * (1 + 0.003 * np.arange(16.0)) * noise)
    assert not _judge_flow([0.55] * 15)


@pytest.mark.parametrize("window", [0.5, 1.0])
def test_transient_windows_last_run_window_strain(window, tmp_path):
    """A transient window closes after ``run.window_strain`` of strain (``samples_per_strain x
    window_strain`` samples of 1 / samples_per_strain strain each): the counted transient strain is
    ``window_strain`` per closed window (to the rounding of the samples' step counts, below 1 %), and
    the transient lasts at least four windows and ``run.transient_strain``."""
    scene = load_scene("dem/plane_shear.toml", ["geometry.L=10", "geometry.n=100", "measure.exclude=2",
                                                "drive.I=0.2", "run.strain=0.5", "run.transient_strain=1",
                                                "run.max_transient_strain=6", f"run.window_strain={window}",
                                                "measure.vtu=false"])
    sim = Simulation(scene, tmp_path)
    sim.run_until("average")
    st = sim.state
    assert len(st.windows) >= 4 and st.strain_tr >= 1.0 - 1e-9
    assert st.strain_tr / len(st.windows) == pytest.approx(window, rel=0.01)
