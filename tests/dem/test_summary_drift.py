"""The two halves of the averaging (``summary.averaging_drift``) and the gap's fluctuation about its trend
(``summary.detrended_fluctuation``), on series of known answer."""

import numpy as np
import pytest

from granrheo.dem.summary import AVERAGING_DRIFT_SIGMAS, averaging_drift, detrended_fluctuation
from granrheo.stats import estimate


def _drift(x):
    return averaging_drift({"x": lambda k: estimate(x[k])}, len(x))


def test_a_stationary_series_does_not_drift_and_a_step_does():
    """White noise of unit variance over 2000 samples: the halves' means differ by N(0, 1) joint sigma,
    so over 200 series at most a few exceed 4 sigma by chance (P = 6e-5 each; the bound 2 allows the
    block errors' own scatter). A step of 0.3 (13 joint standard errors of 1000-sample halves) always
    drifts, with the sign of the step."""
    rng = np.random.default_rng(5)
    flagged = sum(_drift(rng.normal(size=2000))["drifting"] for _ in range(200))
    assert flagged <= 2
    x = rng.normal(size=2000)
    x[1000:] += 0.3
    d = _drift(x)
    assert d["drifting"] and d["x"]["sigma"] > AVERAGING_DRIFT_SIGMAS
    assert d["x"]["last"] - d["x"]["first"] == pytest.approx(0.3, abs=0.15)


def test_too_short_an_averaging_is_not_judged():
    d = _drift(np.arange(20.0))
    assert d == {"drifting": False, "sigmas": AVERAGING_DRIFT_SIGMAS}


def test_the_gap_fluctuation_is_taken_about_its_trend():
    """A gap compacting linearly by 6 % with 0.3 % noise: the raw relative spread is 1.8 % (above the 1 %
    of intermittency), about the trend it is the noise, 0.3 % (to the sampling error of 2000 samples, 2 %);
    a stationary series is unchanged to that error."""
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 100.0, 2000)
    noise = 0.003 * 30.0 * rng.normal(size=t.size)
    H = 30.0 * (1.0 - 0.06 * t / 100.0) + noise
    assert np.std(H) / np.mean(H) > 0.015
    assert detrended_fluctuation(t, H) == pytest.approx(0.003 * 30.0 / np.mean(H), rel=0.05)
    flat = 30.0 + noise
    assert detrended_fluctuation(t, flat) == pytest.approx(np.std(flat) / np.mean(flat), rel=0.02)
    assert detrended_fluctuation(t[:2], H[:2]) == 0.0
