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
    anticorrelation).

    Its own uncertainty (Madras and Sokal, eq. 2.21): ``var(tau_int) ~=
    2 (2W + 1) / N tau_int^2``, i.e. about ``sqrt(24 tau_int / N)`` relative
    with ``W ~= 6 tau_int``; the error bar, proportional to ``sqrt(tau_int)``,
    is uncertain by half of that. A series shorter than ``MIN_TAUS = 50``
    correlation times (``N < 50 tau_int``, so that the error bar is uncertain
    by more than about 35 %, and slower modes than the window saw cannot be
    excluded) or whose window does not close within ``N / 4`` lags is flagged
    (``Estimate.ok = False``); the estimate is still returned, and the
    summary lists such quantities (``granrheo.dem.summary``).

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
from dataclasses import dataclass

import numpy as np

#: Sokal's window constant: the sum of the autocorrelation stops at the first W >= SOKAL_C tau_int(W)
SOKAL_C = 6.0
#: a series shorter than this many integrated correlation times gets a flagged (unreliable) error bar
MIN_TAUS = 50.0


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

    @property
    def err_upper(self) -> float:
        """The error bar plus its own one-sigma uncertainty (err is proportional to sqrt(tau))."""
        if not (math.isfinite(self.tau) and self.tau > 0):
            return math.nan
        return self.err * (1.0 + 0.5 * self.tau_err / self.tau)

    def info(self) -> dict:
        """The summary's description of the error bar (``uncertainty.<key>`` in summary.json)."""
        return {"tau_int": _num(self.tau), "tau_int_err": _num(self.tau_err), "window": int(self.window),
                "n_samples": int(self.n), "reliable": bool(self.ok)}


def _num(x) -> float | None:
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


def estimate(x, c: float = SOKAL_C, min_taus: float = MIN_TAUS, min_window: int = 0) -> Estimate:
    """Mean, standard error and integrated autocorrelation time of a correlated series.

    Non-finite samples are dropped. The window is Sokal's, or ``min_window``
    if that is longer (capped at N/4). See the module docstring.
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
    W, closed = _sokal_window(g, c)
    W = min(max(W, int(min_window)), max(n // 4, 1))
    cf = g[0] + 2.0 * g[1:W + 1].sum()                  # sum_{|t| <= W} C(t)
    cfw = cf * (1.0 + (2 * W + 1) / n)                  # mean-subtraction bias corrected (Wolff)
    g0 = g[0] + cf / n
    tau = max(0.5 * cfw / g0, 0.5)
    var_mean = 2.0 * tau * g0 / n
    tau_err = tau * math.sqrt(2.0 * (2 * W + 1) / n)
    ok = bool(closed and n >= min_taus * tau)
    return Estimate(mean, math.sqrt(var_mean), float(tau), float(tau_err), W, n, ok)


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
    return Estimate(value, e.err, e.tau, e.tau_err, e.window, e.n, e.ok and closed)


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
