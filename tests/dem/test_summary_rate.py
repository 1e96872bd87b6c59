"""The shear rate of a mean velocity profile: the weighted least-squares slope of summary.rate_from_profile."""

import math

import numpy as np

from granrheo.dem.summary import rate_from_profile


def test_rate_is_the_weighted_least_squares_slope():
    """Equal to numpy's weighted polyfit (weights sqrt(m) on the residuals) to round-off, over random
    profiles with empty bins; the slope of an exactly linear profile is recovered whatever the weights."""
    rng = np.random.default_rng(3)
    yc = np.linspace(0.5, 29.5, 30)
    for _ in range(20):
        m = rng.uniform(0.2, 3.0, 30)
        m[rng.integers(0, 30, 3)] = 0.0
        u = 0.2 * yc + rng.normal(0.0, 0.5, 30)
        sel = (yc > 4) & (yc < 26) & (m > 0)
        ref = np.polyfit(yc[sel], u[sel], 1, w=np.sqrt(m[sel]))[0]
        assert abs(rate_from_profile(m * u, m, yc, 4, 26) - ref) < 1e-12
    m = rng.uniform(0.2, 3.0, 30)
    assert abs(rate_from_profile(m * (1.5 - 0.7 * yc), m, yc, 4, 26) + 0.7) < 1e-12


def test_rate_needs_three_occupied_slabs():
    m = np.zeros(30)
    m[10:12] = 1.0
    assert math.isnan(rate_from_profile(m, m, np.arange(30.0), 0, 30))
