"""granrheo.stats against processes of known correlation time.

AR(1) series ``x_t = phi x_{t-1} + e_t`` (unit Gaussian innovations, started
in the stationary state) have ``tau_int = (1 + phi) / (2 (1 - phi))`` and
the exact variance of the mean of ``n`` samples
``var(x) / n (1 + 2 sum_{k<n} (1 - k/n) phi^k)``, ``var(x) = 1 / (1 - phi^2)``.
Each test draws ``M`` independent realisations and compares the estimator's
average with the exact value; the tolerances are the estimator's scatter
measured over such realisations (stated per test), not guesses.

Measured with 400 realisations per phi at n = 50, 200 and 1000 tau_int
(seed 1) and 2000 at 200 and 420 tau_int for phi = 0.5, 0.9 (seed 2): the
mean of the estimated tau_int is 0-7 % above the exact one (the
mean-subtraction correction slightly over-corrects the window's own bias),
its scatter is 0.8-0.95 of the Madras-Sokal prediction ``tau_err`` for
phi > 0, and the mean squared error bar is 1.00-1.14 of the exact variance
of the mean (1.14 for white noise at n = 100, from the floor tau_int >= 1/2).
"""

import math

import numpy as np
import pytest

from granrheo.stats import MIN_TAUS, derived, estimate

PHIS = (0.0, 0.5, 0.9, 0.99)


def tau_exact(phi):
    return (1 + phi) / (2 * (1 - phi))


def var_mean_exact(phi, n):
    k = np.arange(1, n)
    return 1.0 / (1.0 - phi**2) / n * (1.0 + 2.0 * np.sum((1.0 - k / n) * phi**k))


def ar1(phi, n, m, rng):
    """m independent stationary AR(1) series of n samples (rows)."""
    e = rng.standard_normal((n, m))
    x = np.empty((n, m))
    x[0] = e[0] / math.sqrt(1.0 - phi**2)
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x.T


def length(phi, n_taus):
    return max(int(n_taus * tau_exact(phi)), 400)


@pytest.fixture(scope="module", params=PHIS, ids=[f"phi={p}" for p in PHIS])
def realisations(request):
    phi = request.param
    m = 300
    n = length(phi, 200)
    x = ar1(phi, n, m, np.random.default_rng(int(phi * 100) + 7))
    return phi, n, x, [estimate(r) for r in x]


def test_tau_int_of_ar1(realisations):
    """Mean estimated tau_int within 15 % of the exact one: the measured bias is +3 to +7 %, and the mean
    of 300 estimates scatters by sd/sqrt(300) = 2 % of tau (sd/tau = 0.35 at 200 tau), so 15 % is the
    bias plus 4 standard deviations."""
    phi, n, x, est = realisations
    taus = np.array([e.tau for e in est])
    assert taus.mean() == pytest.approx(tau_exact(phi), rel=0.15)


def test_tau_int_uncertainty_is_the_madras_sokal_one(realisations):
    """The scatter of tau_int over the realisations against its reported error sqrt(2 (2W + 1) / N) tau:
    measured 0.8-0.95 (the formula is conservative); the bounds 0.6-1.25 allow the 4-sigma scatter of a
    standard deviation from 300 draws (+-4 x 4 %) around that."""
    phi, n, x, est = realisations
    taus = np.array([e.tau for e in est])
    pred = np.array([e.tau_err for e in est]).mean()
    if phi == 0.0:  # tau is floored at 1/2: its scatter is one-sided there
        assert np.all(taus >= 0.5)
        return
    assert 0.6 < taus.std() / pred < 1.25


def test_error_of_the_mean_of_ar1(realisations):
    """The mean squared error bar against the exact variance of the mean: measured 1.00-1.08; a mean of
    300 squared error bars scatters by about 2 x 0.35 / sqrt(300) = 4 % (err^2 is proportional to tau),
    so 1 +- 0.2 is the bias plus 4 standard deviations. The z-scores mean / err over the realisations
    (exact mean 0) have standard deviation 1 within 4 x 1/sqrt(2 x 300) = 16 %, widened to 20 % for the
    scatter of the error bars themselves."""
    phi, n, x, est = realisations
    err = np.array([e.err for e in est])
    v = var_mean_exact(phi, n)
    assert np.mean(err**2) / v == pytest.approx(1.0, abs=0.2)
    z = x.mean(axis=1) / err
    assert z.std() == pytest.approx(1.0, abs=0.2)
    # 200 tau_int is long enough (MIN_TAUS = 50): none of 1000 draws per phi was flagged (seed 11),
    # a few in a thousand may be (tau_int overestimated by 4x); 2 % of 300 is 6 of them
    assert np.mean([e.ok for e in est]) >= 0.98


def test_a_short_series_is_flagged():
    """Series of 20 white-noise samples are always flagged (tau_int >= 1/2 needs N >= 25). Series of 10
    correlation times (phi = 0.9, 95 samples) are flagged unless their estimate of tau_int is itself
    5x too low (the window closing early on a chance decorrelation): measured over 1000 draws (seed 3),
    97.6 % flagged at 10 tau_int, 86 % at 20 and 41 % at 50; the bound 93 % is 4 binomial standard
    deviations (4 x 1.1 %) below 97.6 % for 200 draws. An error bar is still returned."""
    rng = np.random.default_rng(3)
    for phi, n, frac in ((0.9, 95, 0.93), (0.0, 20, 1.0)):
        assert n < MIN_TAUS * tau_exact(phi)
        est = [estimate(r) for r in ar1(phi, n, 200, rng)]
        assert np.mean([not e.ok for e in est]) >= frac
        assert all(math.isfinite(e.err) and e.err > 0 for e in est)
    assert estimate(ar1(0.9, 2000, 1, rng)[0]).ok   # 210 tau_int: reliable


def test_constant_and_degenerate_series():
    e = estimate(np.full(50, 2.5))
    assert (e.mean, e.err, e.tau, e.ok) == (2.5, 0.0, 0.5, True)
    assert math.isnan(estimate([1.0]).err)
    assert math.isnan(estimate([]).mean)
    assert estimate([1.0, np.nan, 3.0]).mean == 2.0   # non-finite samples dropped


def test_ratio_of_correlated_series():
    """mu = <a> / <b> with a = 10 + x, b = 5 + 0.8 x + 0.6 y, x an AR(1) of phi = 0.9 and y one of
    phi = 0.5, independent. The delta method gives exactly the variance of the mean of the projected
    series (a - mu b) / <b> = (1 - 1.6) x / 5 - 1.2 y / 5, a sum of two independent AR(1) series, so
    var(mu) = (0.6/5)^2 V_0.9 + (1.2/5)^2 V_0.5 to first order in 1/N (the second-order terms are
    below 1e-3 of it at these means). Over 300 realisations of 4000 samples (210 tau_int of x):
    the mean squared error bar and the spread of the ratios both match it within 20 % (4 standard
    deviations of a variance from 300 draws, 4 x sqrt(2/300) = 33 %, is the bound of the spread; the
    error bars scatter less). The error propagated as if a and b were independent is more than twice
    too large: the cross-covariance matters and is used."""
    rng = np.random.default_rng(4)
    m, n = 300, 4000
    x = ar1(0.9, n, m, rng)
    y = ar1(0.5, n, m, rng)
    a = 10.0 + x
    b = 5.0 + 0.8 * x + 0.6 * y
    v = (0.6 / 5) ** 2 * var_mean_exact(0.9, n) + (1.2 / 5) ** 2 * var_mean_exact(0.5, n)
    res = [derived(lambda a, b: a / b, {"a": a[i], "b": b[i]}) for i in range(m)]
    for i in (0, 1):
        assert res[i].mean == a[i].mean() / b[i].mean()     # the value is the ratio of the means, exactly
    err = np.array([r.err for r in res])
    ratios = np.array([r.mean for r in res])
    assert np.mean(err**2) / v == pytest.approx(1.0, abs=0.2)
    assert ratios.var(ddof=1) / v == pytest.approx(1.0, abs=0.33)
    # independent propagation: (err_a / b)^2 + (a err_b / b^2)^2
    ea = np.array([estimate(r).err for r in a[:20]])
    eb = np.array([estimate(r).err for r in b[:20]])
    indep = np.hypot(ea / 5.0, 2.0 * eb / 5.0)
    assert np.mean(indep) > 2.0 * math.sqrt(v)
    assert all(r.ok for r in res)


def test_derived_of_vector_inputs_is_the_linear_combination():
    """For a linear function of array-valued series the delta method is exact: the error of
    sum_j w_j <X_j> is the estimate of the series sum_j w_j X_{t,j} itself."""
    rng = np.random.default_rng(5)
    X = np.stack([ar1(0.5, 2000, 1, rng)[0], ar1(0.9, 2000, 1, rng)[0], ar1(0.0, 2000, 1, rng)[0]], axis=1)
    w = np.array([1.0, -2.0, 0.5])
    d = derived(lambda X: float(w @ X), {"X": X})
    e = estimate(X @ w)
    assert d.err == pytest.approx(e.err, rel=1e-6)
    assert d.tau == pytest.approx(e.tau, rel=1e-6)


def test_a_slow_input_of_small_amplitude_sets_the_window():
    """y = s + w with s = 0.05 x, x an AR(1) of phi = 0.99 (tau_int 99.5), and w white noise of unit
    variance: s has 1/8 of the variance per sample but 25/26 of the variance of the mean. Sokal's
    window on y alone closes on w after about ten lags and gives an error bar far too small (below half
    the exact one in every draw); ``derived`` takes the window that s needs on its own and gets the
    exact variance (mean of 100 squared error bars within 25 %: their scatter is sqrt(24 tau / N) ~ 0.35
    relative each at 200 tau_int, 3.5 % for the mean, so 25 % also covers the +3-7 % bias)."""
    rng = np.random.default_rng(6)
    m, n = 100, length(0.99, 200)
    x = ar1(0.99, n, m, rng)
    w = rng.standard_normal((m, n))
    v = 0.05**2 * var_mean_exact(0.99, n) + 1.0 / n
    res = [derived(lambda s, w: s + w, {"s": 0.05 * x[i], "w": w[i]}) for i in range(m)]
    err = np.array([r.err for r in res])
    assert np.mean(err**2) / v == pytest.approx(1.0, abs=0.25)
    single = np.array([estimate(0.05 * x[i] + w[i]).err for i in range(m)])
    assert np.all(single < 0.5 * math.sqrt(v))


def test_a_series_of_five_correlation_times_is_extrapolated():
    """AR(1) with phi = 0.98 (tau_int = 49.5) over 500 samples, 300 draws: a window a fifth of the series
    long sums what the subtracted mean leaves, giving mean squared error bars 0.82-0.86 of the exact
    variance of the mean with 20-22 % of them below half the true error; the block-curve fit that
    estimate adds for such (flagged) series gives 1.68-1.89 (conservative: the fitted mode's time
    scatters by 50 % at five correlation times) and 7-15 % below half (seeds 11-13). Bounds: 1.2-2.5
    and 0.2, beyond that scatter of three seeds by about its own width."""
    rng = np.random.default_rng(11)
    phi, n = 0.98, 500
    est = [estimate(r) for r in ar1(phi, n, 300, rng)]
    err = np.array([e.err for e in est])
    v = var_mean_exact(phi, n)
    assert 1.2 < np.mean(err**2) / v < 2.5
    assert np.mean(err < 0.5 * math.sqrt(v)) < 0.2
    # still flagged: five correlation times are not fifty (measured 98 % of the draws; the others had a
    # chance decorrelation that made tau_int 10x too small)
    assert np.mean([not e.ok for e in est]) >= 0.9


def test_a_window_longer_than_the_series_own_keeps_the_correlation():
    """The window a slow input of a derived quantity sets (N/4 = 100 lags here) on an AR(1) whose own
    window is about 60: the mean-subtracted autocovariance summed that far loses a third of tau_int in a
    third of the draws (measured 31-36 % of the error bars below half the true one, mean squared error
    0.82-0.90 of exact); with the block-curve fit, 1.27-1.32 and at most 0.3 % below half (seeds 11-13,
    300 draws). Bounds 1.05-1.6 and 2 %: four times the scatter of the mean of 300 squared errors (the
    fit's variance scatters by 0.7 of itself per draw: 4 %) around the measured range."""
    rng = np.random.default_rng(12)
    phi, n = 0.9, 400
    err = np.array([estimate(r, min_window=100).err for r in ar1(phi, n, 300, rng)])
    v = var_mean_exact(phi, n)
    assert 1.05 < np.mean(err**2) / v < 1.6
    assert np.mean(err < 0.5 * math.sqrt(v)) < 0.02


def test_a_sum_of_a_fast_and_a_slow_ar1():
    """x = AR(1, phi = 0.5) + 0.3 AR(1, phi = 0.95) over 400 samples: the slow mode (tau_int 19.5) holds
    39 % of the variance of the mean. Mean squared error bar 0.94-1.00 of the exact variance of the mean,
    4-5 % of the error bars below half the true error (seeds 11-13, 300 draws); bounds 0.8-1.25 and 10 %
    (4 x the 4 % scatter of the mean of 300 squared errors, plus the spread between seeds)."""
    rng = np.random.default_rng(13)
    n = 400
    x = ar1(0.5, n, 300, rng) + 0.3 * ar1(0.95, n, 300, rng)
    v = var_mean_exact(0.5, n) + 0.09 * var_mean_exact(0.95, n)
    err = np.array([estimate(r).err for r in x])
    assert 0.8 < np.mean(err**2) / v < 1.25
    assert np.mean(err < 0.5 * math.sqrt(v)) < 0.1


def test_block_fit_finds_the_mode_of_ar1_and_none_in_white_noise():
    """block_fit on 300 draws of 400 samples: white noise is called white in 298-300 (seeds 11-13; the
    bound 97 % is 4 binomial standard deviations below); an AR(1) with phi = 0.9 (exponential time
    -1/ln 0.9 = 9.5 samples) always has its mode (deviance gains 240-300 and more against
    MODE_DCHI2 = 40), median fitted time 9.1 (sd 4.4-4.9 per draw), mean variance of the mean 1.10-1.16 of
    exact (sd 0.7 per draw, so 4 % for the mean of 300): bounds 7.5-11.5 and 0.95-1.35."""
    from granrheo.stats import block_fit

    rng = np.random.default_rng(14)
    kinds = [block_fit(r).kind for r in ar1(0.0, 400, 300, rng)]
    assert kinds.count("white") >= 0.97 * 300
    fits = [block_fit(r) for r in ar1(0.9, 400, 300, rng)]
    assert all(f.kind == "correlated" for f in fits)
    assert 7.5 < np.median([f.tau_exp for f in fits]) < 11.5
    assert 0.95 < np.mean([f.var_mean for f in fits]) / var_mean_exact(0.9, 400) < 1.35


def _dE_over_E_delta(x):
    """The delta method on (<x>, <x^2>): what relative_sd replaces for a slow series."""
    return derived(lambda E, E2: math.sqrt(max(E2 - E * E, 0.0)) / E, {"E": x, "E2": x * x})


def test_relative_fluctuation_of_known_processes():
    """``relative_sd`` (sqrt(var x) / <x>, Bartlett's variance of a sample variance) on 300 series of 400
    samples plus an offset of 10 standard deviations: the between-series sd of the value over the mean
    error is 0.96-1.06 for AR(1) with phi = 0, 0.5, 0.9 (seeds 3, 11, 12), 0.97-0.98 for 1000 samples of
    phi = 0.98 (tau_exp 50), 0.93-1.05 for the anticorrelated MA(1) ``e_t - 0.8 e_{t-1}`` and 0.91-0.99 for
    two modes (AR(1) phi = 0.5 plus half an AR(1) phi = 0.95; seeds 21-23). The sd of 300 values is
    uncertain by 1/sqrt(2 x 299) = 4 %, bounds 4 of that (0.84-1.16). For 400 samples of phi = 0.98
    (8 tau_exp) it is 0.84-0.86 (conservative: the fitted mode scatters), where the delta method on
    (<x>, <x^2>) gives 1.21-1.29 (too small errors); the bound asks the delta method to be at least 1.25x
    further than relative_sd (measured 1.40-1.50)."""
    from granrheo.stats import relative_sd

    rng = np.random.default_rng(11)
    e = rng.standard_normal((300, 401))
    cases = [ar1(phi, n, 300, rng) + 10.0 / math.sqrt(1 - phi**2)
             for phi, n in ((0.0, 400), (0.5, 400), (0.9, 400), (0.98, 1000))]
    cases += [e[:, 1:] - 0.8 * e[:, :-1] + 10.0, ar1(0.5, 400, 300, rng) + 0.5 * ar1(0.95, 400, 300, rng) + 10.0]
    for phi, x in zip(("0", "0.5", "0.9", "0.98", "MA(1)", "two modes"), cases):
        es = [relative_sd(r) for r in x]
        v = np.array([e.mean for e in es])
        np.testing.assert_allclose(v, x.std(axis=1) / x.mean(axis=1), rtol=1e-12)
        assert 0.84 < v.std(ddof=1) / np.mean([e.err for e in es]) < 1.16, phi
    x = ar1(0.98, 400, 300, rng) + 50.0
    v = x.std(axis=1) / x.mean(axis=1)
    new = v.std(ddof=1) / np.mean([relative_sd(r).err for r in x])
    delta = v.std(ddof=1) / np.mean([_dE_over_E_delta(r).err for r in x])
    assert 0.7 < new < 1.16
    assert delta > 1.25 * new


def test_an_anticorrelated_series_keeps_its_smaller_error():
    """MA(1) ``x_t = e_t - theta e_{t-1}`` (tau_int = (1 - theta)^2 / (2 (1 + theta^2)): 0.264 for theta =
    0.25, 0.1 for theta = 0.5), 400 samples, 300 draws: with ``tau_min=None`` the mean squared error bar
    over the exact variance of the mean, ``((1 - theta)^2 N + 2 theta) / N^2``, measured 0.97-1.00 (theta
    0.25) and 0.99-1.01 (theta 0.5) over seeds 21-23, and the draws' means scatter by 1.01-1.05 of the
    mean error; the default floor 1/2 gives 1.88 and 4.95. Bounds 0.8-1.2: the mean of 300 squared error
    bars scatters by about 4 % (tau_err / tau about 0.6 at the resolution floor, over sqrt(300)): 4
    standard deviations plus the measured bias."""
    rng = np.random.default_rng(21)
    n, m = 400, 300
    for theta, tau in ((0.25, 0.264), (0.5, 0.1)):
        assert (1 - theta) ** 2 / (2 * (1 + theta**2)) == pytest.approx(tau, abs=1e-3)
        e = rng.standard_normal((m, n + 1))
        x = e[:, 1:] - theta * e[:, :-1]
        v = ((1 - theta) ** 2 * n + 2 * theta) / n**2
        free = np.array([estimate(r, tau_min=None).err for r in x])
        floored = np.array([estimate(r).err for r in x])
        assert 0.8 < np.mean(free**2) / v < 1.2, theta
        assert np.mean(floored**2) / v > 1.7, theta
        assert np.all(free > 0)
