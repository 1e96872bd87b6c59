"""Fits recover known parameters, and their 1-sigma intervals cover the truth ~68 % of the time.

Every coverage test draws many synthetic data sets with Gaussian noise of the
stated standard errors (fixed seeds). With N draws the coverage fraction of a
correct implementation is 0.683 +- sqrt(0.683 * 0.317 / N); the tolerances
are > 3 of those standard deviations, while errors off by a factor sqrt(2)
(coverage 0.52 or 0.84) fail them.
"""

import numpy as np
import pytest

from granrheo.config import ConfigError
from granrheo.fit import (fit_coordination, fit_linear_dilatancy, fit_linear_friction, fit_power_law,
                          fit_saturating_friction)

I_SWEEP = np.geomspace(0.003, 0.3, 14)


def coverage(fit_fn, truth, draws, make, kind="absolute", factor=1.0):
    """Fraction of draws with |estimate - truth| <= factor * error, per parameter."""
    hits = np.zeros(len(truth))
    for s in range(draws):
        rng = np.random.default_rng(12345 + s)
        fit = fit_fn(*make(rng))
        errs = {"absolute": fit.errors, "conservative": fit.errors_conservative}[kind]
        hits += np.abs(fit.values - truth) <= factor * errs
    return hits / draws


def test_linear_dilatancy_recovers_da_cruz_values():
    rng = np.random.default_rng(0)
    err = np.full(I_SWEEP.size, 0.002)
    nu = 0.81 - 0.3 * I_SWEEP + err * rng.normal(size=I_SWEEP.size)
    fit = fit_linear_dilatancy(I_SWEEP, nu, err)
    assert fit.names == ("nu_max", "a")
    assert fit["nu_max"] == pytest.approx(0.81, abs=4 * fit.err("nu_max"))
    assert fit["a"] == pytest.approx(0.3, abs=4 * fit.err("a"))
    assert fit.err("a") < 0.02
    assert fit.dof == I_SWEEP.size - 2
    assert fit.I_range == (I_SWEEP[0], I_SWEEP[-1])


def test_linear_fit_matches_closed_form_wls():
    rng = np.random.default_rng(3)
    x = np.linspace(0.01, 0.2, 9)
    s = rng.uniform(0.002, 0.01, size=x.size)
    y = 0.25 + 1.1 * x + s * rng.normal(size=x.size)
    fit = fit_linear_friction(x, y, s)
    w = 1 / s**2
    S, Sx, Sy, Sxx, Sxy = w.sum(), (w * x).sum(), (w * y).sum(), (w * x * x).sum(), (w * x * y).sum()
    D = S * Sxx - Sx**2
    assert fit["b"] == pytest.approx((S * Sxy - Sx * Sy) / D, rel=1e-10)
    assert fit["mu_min"] == pytest.approx((Sxx * Sy - Sx * Sxy) / D, rel=1e-10)
    assert fit.errors[1] == pytest.approx(np.sqrt(S / D), rel=1e-10)
    assert fit.errors[0] == pytest.approx(np.sqrt(Sxx / D), rel=1e-10)


def test_I_max_restricts_the_points():
    y = 0.25 + 1.1 * I_SWEEP
    fit = fit_linear_friction(I_SWEEP, y, np.full(I_SWEEP.size, 0.01), I_max=0.1)
    assert fit.I_range[1] <= 0.1
    assert fit.n == int(np.sum(I_SWEEP <= 0.1))


@pytest.mark.parametrize("which", ["dilatancy", "friction"])
def test_linear_fit_coverage(which):
    err = np.full(I_SWEEP.size, 0.003)
    if which == "dilatancy":
        truth = np.array([0.81, 0.3])
        fn = fit_linear_dilatancy
        make = lambda r: (I_SWEEP, 0.81 - 0.3 * I_SWEEP + err * r.normal(size=I_SWEEP.size), err)  # noqa: E731
    else:
        truth = np.array([0.25, 1.1])
        fn = fit_linear_friction
        make = lambda r: (I_SWEEP, 0.25 + 1.1 * I_SWEEP + err * r.normal(size=I_SWEEP.size), err)  # noqa: E731
    cov = coverage(fn, truth, 1500, make)
    assert np.all(np.abs(cov - 0.683) < 0.045), cov
    # the tolerance discriminates: errors off by sqrt(2) either way fail it
    for factor in (np.sqrt(2), 1 / np.sqrt(2)):
        wrong = coverage(fn, truth, 1500, make, factor=factor)
        assert np.all(np.abs(wrong - 0.683) > 0.1), (factor, wrong)


def test_conservative_errors_repair_underestimated_point_errors():
    """True noise twice the stated errors: the absolute errors undercover, the scaled ones do not."""
    I = np.linspace(0.005, 0.2, 25)
    stated = np.full(I.size, 0.002)
    make = lambda r: (I, 0.81 - 0.3 * I + 2 * stated * r.normal(size=I.size), stated)  # noqa: E731
    truth = np.array([0.81, 0.3])
    absolute = coverage(fit_linear_dilatancy, truth, 600, make)
    conservative = coverage(fit_linear_dilatancy, truth, 600, make, kind="conservative")
    assert np.all(absolute < 0.5), absolute  # 2 * Phi(0.5) - 1 = 0.38
    assert np.all(np.abs(conservative - 0.683) < 0.07), conservative
    fit = fit_linear_dilatancy(*make(np.random.default_rng(1)))
    assert fit.reduced_chi2 > 2
    assert fit.errors_conservative == pytest.approx(fit.errors_scaled)


def test_conservative_errors_never_shrink():
    rng = np.random.default_rng(2)
    err = np.full(I_SWEEP.size, 0.01)
    y = 0.81 - 0.3 * I_SWEEP + 0.1 * err * rng.normal(size=I_SWEEP.size)  # over-estimated errors
    fit = fit_linear_dilatancy(I_SWEEP, y, err)
    assert fit.reduced_chi2 < 1
    assert np.all(fit.errors_conservative == fit.errors)
    assert np.all(fit.errors_scaled < fit.errors)


def test_saturating_recovery_and_coverage():
    err = np.full(I_SWEEP.size, 0.005)
    truth = np.array([0.25, 0.75, 0.4])

    def make(r):
        return I_SWEEP, 0.25 + 0.5 * I_SWEEP / (I_SWEEP + 0.4) + err * r.normal(size=I_SWEEP.size), err

    fit = fit_saturating_friction(*make(np.random.default_rng(7)))
    assert fit.names == ("mu_s", "mu_2", "I_0")
    for name, t in zip(fit.names, truth):
        assert fit[name] == pytest.approx(t, abs=4 * fit.err(name))
    # I <= 0.3 constrains I_0 and mu_2 only weakly: the uncertainty shows it
    assert fit.err("I_0") / fit["I_0"] > 0.1
    assert fit.err("mu_s") < 0.01
    lo, hi = fit.extra["I_0_interval_profile"]
    assert lo is not None and lo < 0.4 and (hi is None or hi > 0.4)
    assert fit.extra["I_0_resolved"]
    cov = coverage(fit_saturating_friction, truth, 250, make)
    assert np.all(np.abs(cov - 0.683) < 0.09), cov


def test_saturating_on_linear_data_says_not_resolved():
    err = np.full(I_SWEEP.size, 0.005)
    y = 0.25 + 1.1 * I_SWEEP
    fit = fit_saturating_friction(I_SWEEP, y, err)
    assert not fit.extra["I_0_resolved"]
    assert any("no saturation" in n for n in fit.notes)


def test_coordination_recovery_and_coverage():
    err = np.full(I_SWEEP.size, 0.02)
    truth = np.array([3.1, 3.5, 0.8])

    def make(r):
        return I_SWEEP, 3.1 - 3.5 * I_SWEEP**0.8 + err * r.normal(size=I_SWEEP.size), err

    cov = coverage(fit_coordination, truth, 250, make)
    assert np.all(np.abs(cov - 0.683) < 0.09), cov


@pytest.mark.parametrize("exponent", [0.5, 1.0])
def test_power_law_recovery_and_coverage(exponent):
    rel = 0.03

    def make(r):
        y = 0.25 * I_SWEEP**-exponent
        return I_SWEEP, y * (1 + rel * r.normal(size=I_SWEEP.size)), rel * y

    cov = coverage(fit_power_law, np.array([0.25, exponent]), 1000, make)
    assert np.all(np.abs(cov - 0.683) < 0.05), cov


def test_errors_on_I_widen_the_uncertainty():
    rng = np.random.default_rng(4)
    err = np.full(I_SWEEP.size, 0.002)
    nu = 0.81 - 0.3 * I_SWEEP + err * rng.normal(size=I_SWEEP.size)
    plain = fit_linear_dilatancy(I_SWEEP, nu, err)
    with_x = fit_linear_dilatancy(I_SWEEP, nu, err, I_err=0.05 * I_SWEEP)
    assert with_x.errors[1] > plain.errors[1]
    assert np.all(with_x.sigma >= err)


def test_points_without_errors_are_left_out_or_fit_unweighted():
    y = 0.25 + 1.1 * I_SWEEP + 0.003 * np.random.default_rng(5).normal(size=I_SWEEP.size)
    err = np.full(I_SWEEP.size, 0.003)
    err[[2, 5]] = np.nan
    fit = fit_linear_friction(I_SWEEP, y, err)
    assert fit.n == I_SWEEP.size - 2 and fit.notes
    unweighted = fit_linear_friction(I_SWEEP, y, None)
    assert not unweighted.weighted
    assert unweighted.err("b") == pytest.approx(fit.err("b"), rel=0.6)


def test_too_few_points_is_a_config_error():
    with pytest.raises(ConfigError, match="usable point"):
        fit_linear_dilatancy([0.01, 0.02], [0.8, 0.79], [0.001, 0.001])
    with pytest.raises(ConfigError, match="usable point"):
        fit_saturating_friction([0.01, 0.02, 0.05], [0.26, 0.27, 0.3], [0.01] * 3)


def test_model_error_is_the_scatter_the_point_errors_miss():
    """200 points of a linear law with errors 0.005 and an extra scatter 0.01 that no error bar holds:
    model_error recovers it (measured 0.0100 +- 0.00066 over 300 draws, seed 3: bound about 4 sigma,
    0.0025); with honest errors the model error is 0 or small (at most 0.0024 in 300 draws: bound
    0.005); a power law reports it relative, in ln y (0.0489 +- 0.0024 for 5 % scatter beside 1 %
    errors: bound 0.01)."""
    rng = np.random.default_rng(21)
    I = np.linspace(0.01, 0.2, 200)
    mu = 0.26 + 0.9 * I
    err = np.full(I.size, 0.005)
    noisy = fit_linear_friction(I, mu + err * rng.standard_normal(I.size) + 0.01 * rng.standard_normal(I.size),
                                err, I_max=1.0)
    assert noisy.model_error == pytest.approx(0.01, abs=0.0025)
    honest = fit_linear_friction(I, mu + err * rng.standard_normal(I.size), err, I_max=1.0)
    assert honest.model_error < 0.005
    y = 2.0 * I ** -0.5
    p = fit_power_law(I, y * np.exp(0.05 * rng.standard_normal(I.size)), 0.01 * y)
    assert p.model_error == pytest.approx(0.049, abs=0.01)   # sqrt(0.05^2 - 0.01^2)
