"""Statistical errors of correlated time series.

Successive samples of a DEM run are correlated, and each quantity has its own
correlation time (the stress decorrelates within a few collisions, the solid
fraction over about a unit of strain). Every average therefore gets its own
statistical inefficiency, estimated on its own series.

Integrated autocorrelation time (``estimate``)
    ``tau_int = 1/2 + sum_{t >= 1} rho(t)`` in samples; the variance of the
    mean of ``N`` samples is ``2 tau_int C(0) / N``. The sum is cut at the
    automatic window of Sokal (Madras and Sokal, J. Stat. Phys. 50, 109
    (1988)): the smallest ``W`` with ``W >= c tau_int(W)``, ``c = SOKAL_C = 6``,
    which leaves a truncation bias below ``exp(-c) = 0.25 %`` for an
    exponential decay. The autocovariance is estimated with the sample mean
    subtracted, which biases ``sum_{|t| <= W} C(t)`` low by ``(2W + 1) / N``
    of itself; this is corrected as in Wolff's ``UWerr`` (Comput. Phys.
    Commun. 156, 143 (2004), eq. 49). ``tau_int`` is floored at ``1/2``: an
    error bar is never smaller than the uncorrelated one (no credit for
    anticorrelation), except for a series anticorrelated by construction
    (``estimate(..., tau_min=None)``: floored at the windowed sum's resolution).

    Its own uncertainty (Madras and Sokal, eq. 2.21): ``var(tau_int) ~=
    2 (2W + 1) / N tau_int^2``, i.e. about ``sqrt(24 tau_int / N)`` relative
    with ``W ~= 6 tau_int``; the error bar, proportional to ``sqrt(tau_int)``,
    is uncertain by half of that. A series shorter than ``MIN_TAUS = 50``
    correlation times (``N < 50 tau_int``, so that the error bar is uncertain
    by more than about 35 %, and slower modes than the window saw cannot be
    excluded) or whose window does not close within ``N / 4`` lags is flagged
    (``Estimate.ok = False``); the estimate is still returned, and the
    summary lists such quantities (``granrheo.dem.summary``).

Slow modes: the block-curve fit (``block_fit``)
    A windowed sum loses what the subtracted sample mean absorbs: for a
    series only a few correlation times long, and for a window longer than
    the series' own (set by a slow input of a derived quantity), the
    mean-subtracted autocovariance sums towards zero (over all lags it sums
    to exactly zero). The block variances instead have an exact expectation
    with the mean subtracted, ``n_b / (n_b - 1) (V(b) - V(N))``; fitting them
    with white noise plus one exponential mode gives ``V(N)`` directly, the
    slow mode extrapolated beyond what a window could sum. ``estimate`` takes
    the larger of the two estimates for such series (flagged short or with a
    forced window); on AR(1) series of 5-20 correlation times the windowed
    sum alone gives error bars 5-25 % low on average and the larger one
    1-20 % high (tests/test_stats.py).

Derived quantities (``derived``)
    A function ``f`` of the means of several series (a ratio ``S / P``, the
    slope of a velocity profile, ...) is linearised at the means (delta
    method, central differences): its error is that of the mean of the
    projected series ``y_t = sum_j df/dx_j (x_{j,t} - mean x_j)``, whose
    variance holds the cross-covariances of the inputs at every lag, and
    whose own ``tau_int`` is the statistical inefficiency of ``f``. The
    window is the longest of the windows that the contribution of each input
    (each named series) needs on its own: a slow input of small amplitude
    (the shear rate from the velocity profile in ``I = gamma_dot / sqrt(P)``,
    beside the fast, large fluctuations of ``P``) carries most of the
    variance of the mean but barely shows in the autocorrelation of the sum,
    whose own Sokal window would close on the fast part and miss it.

``block_error``, ``blocks`` and ``mean_and_error_of`` are block averaging
(Flyvbjerg and Petersen, J. Chem. Phys. 91, 461 (1989)), kept for per-block
ratios of distributions and for the benchmarks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Sokal's window constant: the sum of the autocorrelation stops at the first W >= SOKAL_C tau_int(W)
SOKAL_C = 6.0
#: a series shorter than this many integrated correlation times gets a flagged (unreliable) error bar
MIN_TAUS = 50.0
#: the block-curve fit (``block_fit``) adds an exponential mode to white noise only when that lowers the
#: deviance of the block variances by more than this: white noise of 400 samples passes it in about 1 %
#: of series, an AR(1) of tau_int = 9.5 in every one (its gain is about 500; tests/test_stats.py)
MODE_DCHI2 = 40.0


@dataclass(frozen=True)
class Estimate:
    """Mean of a series (or value of a derived quantity) with its standard error.

    ``tau`` is the integrated autocorrelation time in samples (>= 1/2),
    ``tau_err`` its standard error, ``window`` the summation window, ``n``
    the number of samples, ``ok`` whether ``n >= MIN_TAUS tau`` and the
    window closed.
    """

    mean: float
    err: float
    tau: float
    tau_err: float
    window: int
    n: int
    ok: bool
    #: the series whose mean this is (for ``derived``: the projected series), for cross-correlations
    series: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def err_upper(self) -> float:
        """The error bar plus its own one-sigma uncertainty (err is proportional to sqrt(tau))."""
        if not (math.isfinite(self.tau) and self.tau > 0):
            return math.nan
        return self.err * (1.0 + 0.5 * self.tau_err / self.tau)

    def info(self) -> dict:
        """The summary's description of the error bar (``uncertainty.<key>`` in summary.json)."""
        return {"tau_int": finite_or_none(self.tau), "tau_int_err": finite_or_none(self.tau_err), "window": int(self.window),
                "n_samples": int(self.n), "reliable": bool(self.ok)}


def finite_or_none(x) -> float | None:
    """``float(x)``, or None where it is not finite (JSON has no NaN or infinity)."""
    x = float(x)
    return x if math.isfinite(x) else None


def autocovariance(x) -> np.ndarray:
    """C(t) = sum_i (x_i - m)(x_{i+t} - m) / (N - t) for t = 0 .. N-1 (FFT, mean subtracted)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    d = x - x.mean()
    f = np.fft.rfft(d, 2 * n)
    acf = np.fft.irfft(f * np.conj(f), 2 * n)[:n]
    return acf / np.arange(n, 0, -1)


def _sokal_window(g: np.ndarray, c: float) -> tuple[int, bool]:
    """(W, closed): the smallest W <= N/4 with W >= c tau_int(W), from the autocovariance g."""
    n = g.size
    wmax = max(n // 4, 1)
    tau_w = 0.5 + np.cumsum(g[1:wmax + 1]) / g[0]
    w = np.arange(1, tau_w.size + 1)
    hit = np.flatnonzero(w >= c * tau_w)
    return (int(w[hit[0]]), True) if hit.size else (int(w[-1]), False)


def estimate(x, c: float = SOKAL_C, min_taus: float = MIN_TAUS, min_window: int = 0,
             tau_min: float | None = 0.5) -> Estimate:
    """Mean, standard error and integrated autocorrelation time of a correlated series.

    Non-finite samples are dropped. The window is Sokal's, or ``min_window``
    if that is longer (capped at N/4). A series that Sokal's estimate finds
    short (``N < min_taus tau_int`` or the window not closed), or whose window
    ``min_window`` is longer than its own, gets the larger of that estimate
    and the block-curve fit's (:func:`block_fit`), which extrapolates one slow
    mode with the exact bias of the subtracted mean. See the module docstring.

    ``tau_min`` floors tau_int: 1/2 by default, so that an error bar is never
    below the uncorrelated one. ``None`` lets an anticorrelated series (negative
    autocorrelation within the window, tau_int < 1/2) keep its smaller error, down
    to the windowed sum's one-sigma resolution ``0.5 sqrt(2 (2W + 1) / N)``
    (Madras and Sokal's ``tau_err`` at tau_int = 1/2): for a series that is
    anticorrelated by construction, such as the difference between a snapshot and
    the mean over the interval around it (an MA(1) ``e_t - theta e_{t-1}`` has
    tau_int = (1 - theta)^2 / (2 (1 + theta^2))), where the default floor
    overstates the error by ``sqrt(1 / (2 tau_int))``.
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, math.nan, 0, 0, False)
    mean = float(x.mean())
    if n < 2:
        return Estimate(mean, math.nan, math.nan, math.nan, 0, n, False)
    g = autocovariance(x)
    if not g[0] > 0:  # a constant series
        return Estimate(mean, 0.0, 0.5, 0.0, 0, n, True)
    W_own, closed = _sokal_window(g, c)
    W = min(max(W_own, int(min_window)), max(n // 4, 1))
    cf = g[0] + 2.0 * g[1:W + 1].sum()                  # sum_{|t| <= W} C(t)
    cfw = cf * (1.0 + (2 * W + 1) / n)                  # mean-subtraction bias corrected (Wolff)
    g0 = g[0] + cf / n
    floor = 0.5 * math.sqrt(2.0 * (2 * W + 1) / n) if tau_min is None else tau_min
    tau = max(0.5 * cfw / g0, floor)
    ok = bool(closed and n >= min_taus * tau)
    # a short series, or a window longer than the series' own (set by a slow input): the windowed sum
    # has lost the part of the correlation that the subtracted mean absorbs; the block-curve fit keeps it
    if (not ok or W > W_own) and n >= MIN_FIT_SAMPLES:
        fit = block_fit(x)
        tau_fit = fit.var_mean * n / (2.0 * g0)
        if fit.kind == "correlated" and tau_fit > tau:
            tau = tau_fit
            W = min(max(W, int(math.ceil(c * fit.tau_exp))), max(n // 4, 1))
            ok = bool(closed and n >= min_taus * tau)
    var_mean = 2.0 * tau * g0 / n
    tau_err = max(tau, 0.5) * math.sqrt(2.0 * (2 * W + 1) / n)
    return Estimate(mean, math.sqrt(var_mean), float(tau), float(tau_err), W, n, ok, x)


#: the block-curve fit needs this many samples (blocks of 1 to N/5 samples, at least 5 of them)
MIN_FIT_SAMPLES = 40


@dataclass(frozen=True)
class BlockFit:
    """The block-curve fit of :func:`block_fit`: ``var_mean`` the variance of the mean of the whole
    series, ``tau_exp`` the fitted mode's exponential time (samples; 0 for white noise), ``kind``
    ``"white"`` or ``"correlated"`` (a mode kept), ``dchi2`` the deviance gain of the mode over white
    noise."""

    var_mean: float
    tau_exp: float
    kind: str
    dchi2: float
    #: the model's autocovariance ``white delta_t0 + mode exp(-|t| / tau_exp)`` (units of the series squared)
    white: float = 0.0
    mode: float = 0.0

    def rho(self, t) -> np.ndarray:
        """The fitted autocorrelation at lags ``t`` (1 at ``t = 0``)."""
        t = np.abs(np.asarray(t, dtype=float))
        c0 = self.white + self.mode
        if not c0 > 0:
            return np.where(t == 0, 1.0, 0.0)
        decay = np.exp(-t / self.tau_exp) if self.tau_exp > 0 else np.where(t == 0, 1.0, 0.0)
        return np.where(t == 0, 1.0, self.mode * decay / c0)


def _lag_sum(phi: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``sum_{|t| < m} (m - |t|) phi^|t|`` for modes ``phi`` (G,) and lengths ``m`` (B,): shape (G, B)."""
    p = phi[:, None]
    m = m[None, :].astype(float)
    return m * (1 + p) / (1 - p) - 2 * p * (1 - p ** m) / (1 - p) ** 2


def block_fit(x, n_grid: int = 60, min_blocks: int = 5) -> BlockFit:
    """Fit the block curve of ``x`` with white noise plus one positive exponential mode.

    For about 30 block lengths ``b``, geometric from 1 to N / ``min_blocks``, the sample variance ``s_b^2`` of the ``n_b = N // b`` block means (ddof = 1, the last ``n_b b`` samples) has the exact
    expectation ``n_b / (n_b - 1) (V(b) - V(n_b b))`` for a stationary series, ``V(m)`` the variance of
    the mean of ``m`` consecutive samples: the subtraction of the sample mean, which makes the block
    curve of a series a few correlation times long bend down, is part of the model rather than a bias.
    The model's autocovariance is ``a delta_t0 + A phi^|t|`` (``a >= 0``, ``A > 0``), for which
    ``V(m) = (a m + A sum_{|t|<m} (m - |t|) phi^|t|) / m^2``; ``(a, A)`` are linear weighted least squares
    at each ``phi = exp(-1/tau_exp)`` of a log grid of ``tau_exp`` from 0.3 to N / 2 samples, iteratively
    reweighted with the weights ``(n_b - 1) / (2 E[s_b^2]^2)`` of a chi2 variable. Each fit is scored by
    its deviance ``2 sum k_b (ln m_b + s_b^2 / m_b)``, ``k_b = (n_b - 1) / 2`` (the Gamma likelihood of
    a variance with ``n_b - 1`` degrees of freedom and expectation ``m_b``). The best mode is kept when it
    lowers the deviance below white noise's by ``MODE_DCHI2``, else the series is white. The block
    variances share their samples, so that threshold is set by the measured false-alarm rate on white
    noise, not by a chi2 table. Beyond the window of an autocorrelation sum this extrapolates a slow
    mode that the series holds only a few times.
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    c0 = float(x.var())
    if n < 2 * min_blocks or not c0 > 0:
        return BlockFit(c0 / max(n, 1), 0.0, "white", 0.0, c0, 0.0)
    bs = np.unique(np.round(np.geomspace(1, n // min_blocks, 30)).astype(int))
    nb = n // bs
    y = np.array([x[n - k * b:].reshape(k, b).mean(axis=1).var(ddof=1) for b, k in zip(bs, nb)]) / c0
    nt = nb * bs
    taus = np.geomspace(0.3, 0.5 * n, n_grid)
    phis = np.exp(-1.0 / taus)
    fw = nb / (nb - 1.0)
    Xa = fw * (1.0 / bs - 1.0 / nt)
    XA = fw * (_lag_sum(phis, bs) / bs ** 2 - _lag_sum(phis, nt) / nt ** 2)
    hN = _lag_sum(phis, np.array([n]))[:, 0]
    k = 0.5 * (nb - 1.0)                      # s_b^2 ~ Gamma(shape k, mean m_b): weights k / m_b^2
    floor = 1e-9 * float(y.max())

    def deviance(m):
        """-2 ln L + const of the block variances for the expectations ``m`` (..., B)."""
        m = np.maximum(m, floor)
        return 2.0 * np.sum(k * (np.log(m) + y / m), axis=-1)

    a0 = float(np.sum(k * y / Xa) / np.sum(k))        # white noise: the Gamma maximum likelihood of a
    d0 = float(deviance(a0 * Xa))
    G = phis.size
    m = np.broadcast_to(np.maximum(y, floor), (G, y.size))
    # grid points without a solution (a singular system: NaN or inf) are excluded below
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(4):                    # iteratively reweighted least squares, per grid point
            w = k / np.maximum(m, floor) ** 2
            saa, say = w @ Xa ** 2, w @ (Xa * y)
            sAA, sAy, saA = np.sum(w * XA ** 2, axis=1), np.sum(w * XA * y, axis=1), np.sum(w * XA * Xa, axis=1)
            det = saa * sAA - saA ** 2
            a = (sAA * say - saA * sAy) / det
            A = (saa * sAy - saA * say) / det
            A_only = sAy / sAA
            neg_a = ~(a >= 0)
            a = np.where(neg_a, 0.0, a)
            A = np.where(neg_a, A_only, A)
            m = a[:, None] * Xa[None, :] + A[:, None] * XA
        dev = deviance(m)
        vN = a * n + A * hN
    dev = np.where(np.isfinite(dev) & np.all(m > 0, axis=1) & (A > 0), dev, np.inf)
    g = int(np.argmin(dev))
    if d0 - dev[g] > MODE_DCHI2:
        kind, dchi = "correlated", float(d0 - dev[g])
    else:
        kind, g, dchi = "white", None, 0.0
    if g is None:
        return BlockFit(a0 * c0 / n, 0.0, kind, 0.0, a0 * c0, 0.0)
    return BlockFit(float(vN[g] / n ** 2 * c0), float(taus[g]), kind, float(dchi), float(a[g] * c0),
                    float(A[g] * c0))


def relative_sd(x, c: float = SOKAL_C, min_taus: float = MIN_TAUS) -> Estimate:
    """The relative fluctuation ``sqrt(var x) / <x>`` of a series with its error from the variance of a
    sample variance (Bartlett; Priestley, Spectral Analysis and Time Series (1981), eq. 5.3.23).

    For a stationary Gaussian series the sample variance ``s^2`` of ``N`` samples has
    ``var(s^2) / sigma^4 = (2 / N) sum_{|t| < N} (1 - |t| / N) rho(t)^2`` (Isserlis), and it is uncorrelated
    with the sample mean (no third moment), so ``(err / value)^2 = var(s^2) / (4 sigma^4) + (err<x> /
    <x>)^2``. ``rho`` is the autocorrelation of the block-curve fit (:func:`block_fit`: white noise plus one
    exponential mode, with the exact bias of the subtracted mean) when it keeps a mode, else the sample
    autocorrelation within Sokal's window of ``x``. The delta method on ``(<x>, <x^2>)`` instead needs the
    autocorrelation of the squared fluctuations, a slower and noisier series whose window the subtracted
    mean of a short series cuts short (on the reference cell its errors are 1.6-1.8x too small,
    docs/accuracy.md). The value is ``sqrt(s^2) / <x>`` with ``s^2`` the biased (ddof 0) sample variance;
    ``tau`` is the statistical inefficiency of ``s^2`` (``tau2 = (1/2) sum rho^2``, so that ``var(s^2) /
    sigma^4 = 4 tau2 / N``), and ``ok`` that of the mean's estimate and ``N >= min_taus tau_exp``.
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    m = estimate(x, c, min_taus)
    if n < 2 or not (m.mean != 0 and math.isfinite(m.mean)):
        return Estimate(math.nan, math.nan, math.nan, math.nan, 0, n, False)
    var = float(x.var())
    value = math.sqrt(var) / abs(m.mean)
    if not var > 0:
        return Estimate(value, 0.0, 0.5, 0.0, 0, n, m.ok)
    t = np.arange(1, n)
    fit = block_fit(x) if n >= MIN_FIT_SAMPLES else None
    if fit is not None and fit.kind == "correlated":
        rho = fit.rho(t)
        window, slow = int(math.ceil(c * fit.tau_exp)), fit.tau_exp
    else:
        g = autocovariance(x)
        window, _ = _sokal_window(g, c)
        rho = np.where(t <= window, g[1:] / g[0], 0.0)
        slow = m.tau
    tau2 = 0.5 + float(np.sum((1.0 - t / n) * rho ** 2))
    rel2 = tau2 / n + (m.err / m.mean) ** 2
    err = value * math.sqrt(rel2)
    ok = bool(m.ok and n >= min_taus * slow)
    return Estimate(value, float(err), tau2, float(tau2 * math.sqrt(2.0 * (2 * window + 1) / n)), window, n, ok,
                    (x - m.mean) ** 2)


def _gradient(fn, means: dict, scales: dict, rel: float = 1e-6):
    """df/dx at the means, per input array (central differences of step rel * scale per element)."""
    grads = {}
    for k, m in means.items():
        m = np.asarray(m, dtype=float)
        gk = np.zeros(m.shape)
        flat, sc = m.reshape(-1), np.asarray(scales[k], dtype=float).reshape(-1)
        for j in range(flat.size):
            h = rel * sc[j]
            if not h > 0:
                continue
            up, dn = flat.copy(), flat.copy()
            up[j] += h
            dn[j] -= h
            fu = fn(**{**means, k: up.reshape(m.shape) if m.ndim else float(up[0])})
            fd = fn(**{**means, k: dn.reshape(m.shape) if m.ndim else float(dn[0])})
            gk.reshape(-1)[j] = (fu - fd) / (2.0 * h)
        grads[k] = gk
    return grads


def derived(fn, series: dict, c: float = SOKAL_C, min_taus: float = MIN_TAUS) -> Estimate:
    """Value of ``fn(**means)`` and its error by the delta method on the projected series.

    ``series`` maps names to arrays of shape ``(N, ...)`` (time first);
    ``fn`` takes their time means (arrays of shape ``(...)`` or floats) and
    returns a float. The value is exactly ``fn`` of the means.
    """
    arrs = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    means = {k: (np.mean(v, axis=0) if v.ndim > 1 else float(np.mean(v))) for k, v in arrs.items()}
    value = float(fn(**means))
    n = min(v.shape[0] for v in arrs.values())
    if n < 2 or not math.isfinite(value):
        return Estimate(value, math.nan, math.nan, math.nan, 0, n, False)
    scales = {}
    for k, v in arrs.items():
        s = np.maximum(np.abs(np.asarray(means[k])), np.std(v, axis=0))
        scales[k] = np.where(s > 0, s, 0.0)
    grads = _gradient(fn, means, scales)
    y = np.zeros(n)
    window, closed = 0, True
    for k, v in arrs.items():
        yk = (v[-n:] - np.asarray(means[k])).reshape(n, -1) @ grads[k].reshape(-1)
        if not np.isfinite(yk).all():
            return Estimate(value, math.nan, math.nan, math.nan, 0, n, False)
        gk = autocovariance(yk)
        if gk[0] > 0:  # the window each input needs on its own
            wk, ck = _sokal_window(gk, c)
            window, closed = max(window, wk), closed and ck
        y += yk
    e = estimate(y, c, min_taus, min_window=window)
    return Estimate(value, e.err, e.tau, e.tau_err, e.window, e.n, e.ok and closed, y)


# ----------------------------------------------------------------- block averaging
def block_levels(x, min_blocks: int = 8):
    """[(n_blocks, standard error)] for block lengths 1, 2, 4, ..."""
    x = np.asarray(x, dtype=float)
    out = []
    while x.size >= min_blocks:
        n = x.size
        out.append((n, math.sqrt(np.var(x, ddof=1) / n) if n > 1 else math.inf))
        if n % 2:
            x = x[1:]  # drop the oldest sample
        x = 0.5 * (x[0::2] + x[1::2])
    return out


def block_error(x, min_blocks: int = 8) -> tuple[float, float, float]:
    """(mean, standard error, correlation time in samples) by block averaging.

    The largest estimate among the levels with at least ``min_blocks`` blocks
    (conservative, and noisy at the levels with few blocks).
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan, math.nan
    levels = block_levels(x, min_blocks)
    if not levels:
        return mean, float(np.std(x, ddof=1) / math.sqrt(x.size)), math.nan
    se = max(s for _, s in levels)
    naive = levels[0][1]
    tau = 0.5 * (se / naive) ** 2 if naive > 0 else 0.0
    return mean, float(se), float(tau)


def n_blocks_for(x, min_blocks: int = 8) -> int:
    """A block count whose blocks exceed the correlation time (for ratios and fits per block)."""
    x = np.asarray(x, dtype=float)
    _, _, tau = block_error(x, min_blocks)
    if not math.isfinite(tau) or tau <= 0:
        return max(min(x.size, 16), 1)
    return blocks_for_tau(x.size, tau, min_blocks)


def blocks_for_tau(n: int, tau: float, min_blocks: int = 8, max_blocks: int = 64) -> int:
    """Blocks of at least ``4 tau`` samples (between ``min_blocks`` and ``max_blocks`` of them)."""
    nb = int(n / max(4.0 * tau, 1.0))
    return int(min(max(nb, min(min_blocks, n)), max_blocks))


def blocks(x, nb: int, axis: int = 0):
    """Means over ``nb`` contiguous blocks (the oldest samples dropped to make them equal)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[axis] // nb * nb
    x = np.take(x, np.arange(x.shape[axis] - n, x.shape[axis]), axis=axis)
    shape = list(x.shape)
    shape[axis:axis + 1] = [nb, n // nb]
    return x.reshape(shape).mean(axis=axis + 1)


def mean_and_error_of(fn, series: dict, nb: int):
    """Value of ``fn(**means)`` and its standard error from the spread over ``nb`` blocks.

    ``fn`` takes the time means of the named series (e.g. a ratio S / P) and
    is evaluated on the whole run and on each block (error = std over
    blocks / sqrt(nb)).
    """
    full = fn(**{k: np.mean(v, axis=0) for k, v in series.items()})
    if nb < 2:
        return full, math.nan
    bl = {k: blocks(v, nb) for k, v in series.items()}
    per = np.asarray([fn(**{k: b[q] for k, b in bl.items()}) for q in range(nb)], dtype=float)
    return full, np.std(per, axis=0, ddof=1) / math.sqrt(nb)
