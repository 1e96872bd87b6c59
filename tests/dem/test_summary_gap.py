"""The gap's fluctuation about its trend (``summary.detrended_fluctuation``), on series of known answer."""

import numpy as np
import pytest

from granrheo.dem.summary import detrended_fluctuation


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
