"""Sweep of DEM plane-shear runs -> fitted constitutive laws with uncertainties.

The methods are described with their formulas in ``docs/fitting.md``; in short:

* **Weighted least squares with absolute sigma.** Every fit minimises
  ``chi2 = sum_i ((y_i - f(I_i; p)) / sigma_i)^2`` with ``sigma_i`` the
  point's standard error (``*_err`` in the summary). When the summary also
  gives ``I_err``, the *effective variance* ``sigma_i^2 + (f'(I_i) I_err_i)^2``
  is used (iterated). The covariance ``C = (J^T W J)^-1`` gives the
  *absolute* errors ``sqrt(C_kk)``; the *scaled* errors multiply them by
  ``sqrt(chi2/dof)``. The laws written to LAW.json carry the **conservative**
  errors ``sqrt(C_kk) * sqrt(max(1, chi2/dof))``; ``fit_report`` lists both.
  A point whose error is missing, zero or not finite is left out of that fit
  (and reported); when no point of a quantity has an error, the fit is
  unweighted and its errors come from the scatter (``sigma^2 = RSS/dof``).
* **Dense-regime range** (:func:`choose_dense_range`): the points are
  sorted by ``I``; for each candidate upper bound ``I_max`` (at least
  ``min_points`` points from the lowest ``I``) the linear law is tested by
  (i) its goodness of fit, ``p = P(chi2_{n-2} >= chi2)``, and (ii) a
  curvature test, ``Delta chi2 = chi2_lin - chi2_quad`` against ``chi2_1``.
  The dense range is the **largest** ``I_max`` at which neither test rejects
  the linear law at level ``p_min`` (default 0.05). The dilatancy and the
  friction laws get their own ranges; the scan is reported.
* **Saturating law** ``mu = mu_s + (mu_2 - mu_s) / (1 + I_0/I)`` on all the
  usable points: variable projection (a grid in ``log I_0``, linear WLS in
  ``(mu_s, mu_2 - mu_s)`` at each node) then Gauss-Newton refinement; the
  profile interval of ``I_0`` (``Delta chi2 <= max(1, chi2/dof)``) is
  reported too, because ``I_0`` is weakly constrained when ``I <= 0.3``.
* ``Z(I) = Z_max - c I^gamma`` likewise (grid in ``gamma``); fluctuation
  scalings ``y = A I^-alpha`` by WLS of ``ln y`` on ``ln I`` with
  ``sigma_ln y = y_err / y``.
* **Form comparison** of the linear and saturating friction laws on the same
  points (all usable ones): ``chi2/dof``, p-value,
  ``AIC = chi2 + 2k``, ``BIC = chi2 + k ln n``; the preferred form is the
  one of lower BIC, and ``Delta BIC`` says by how much (Kass & Raftery
  scale: < 2 weak, 2-6 positive, 6-10 strong, > 10 very strong).

LAW.json (written through :class:`granrheo.laws.Law` and
:func:`granrheo.laws.save_law`, read back by :func:`granrheo.laws.load_law`):

* ``dilatancy``: always the linear law on its dense range;
* ``friction``: ``--law linear`` -> the linear law on its dense range;
  ``--law saturating`` -> the saturating law on all usable points;
  ``--law all`` (default) -> the saturating law (bounded by ``mu_2``, what
  continuum solvers need), with the linear one recorded under the extra key
  ``friction_linear`` and the form comparison in ``fit_report``;
* ``bagnold``: the Bagnold forms of the two linear laws, written by
  :class:`~granrheo.laws.Law` itself when the friction is linear; with
  ``--law all`` the same object (plus ``nu_star_err`` and ``I_range``) is the
  extra key ``bagnold_linear`` (both left out, with a note, when the linear
  friction law is not admissible); with ``--law saturating`` no Bagnold forms
  (the linear friction law is not fitted);
* extra keys ``coordination`` (``Z(I)``), ``fluctuations`` (``alpha``,
  ``beta``) when their data are present, and ``fit_report``;
* ``material``: ``grain_density`` (``granrheo.units.grain_density``),
  ``kappa``, ``e``, ``mu``, ``kt_over_kn``, ``polydispersity`` from the scene.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy import optimize, stats

from .. import __version__
from ..config import ConfigError, load_json
from ..io import jsonable
from ..laws import Bagnold, LinearDilatancy, LinearFriction, Law, SaturatingFriction, law_from_dict, save_law
from ..units import INERTIAL_NUMBER_DEFINITION, grain_density

LAW_CHOICES = ("linear", "saturating", "all")

#: minimum number of points of a linear fit (one degree of freedom for the errors)
MIN_POINTS_LINEAR = 3


# ----------------------------------------------------------------------------------------------
# fit results


@dataclass
class ParamFit:
    """One weighted least-squares fit ``y = f(I; p)``.

    ``values``/``cov`` are the parameters and their covariance with absolute
    sigma (the points' standard errors); ``x``, ``y``, ``sigma`` (shape ``(n,)``)
    are the points actually used, ``sigma`` the effective errors.
    """

    form: str
    names: tuple[str, ...]
    values: np.ndarray
    cov: np.ndarray
    chi2: float
    x: np.ndarray
    y: np.ndarray
    sigma: np.ndarray
    model: Callable = field(repr=False)
    weighted: bool = True
    notes: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.x.size)

    @property
    def k(self) -> int:
        return len(self.names)

    @property
    def dof(self) -> int:
        return self.n - self.k

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan

    @property
    def p_value(self) -> float:
        if not self.weighted or self.dof <= 0:
            return math.nan
        return float(stats.chi2.sf(self.chi2, self.dof))

    @property
    def errors(self) -> np.ndarray:
        """Absolute errors ``sqrt(diag C)``."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def error_scale(self) -> float:
        """``sqrt(max(1, chi2/dof))``: the factor of the conservative errors."""
        r = self.reduced_chi2
        return math.sqrt(max(1.0, r)) if self.weighted and np.isfinite(r) else 1.0

    @property
    def errors_scaled(self) -> np.ndarray:
        """Errors scaled by ``sqrt(chi2/dof)`` (whatever its value)."""
        r = self.reduced_chi2
        return self.errors * (math.sqrt(r) if self.weighted and np.isfinite(r) else 1.0)

    @property
    def errors_conservative(self) -> np.ndarray:
        """``sqrt(diag C) * sqrt(max(1, chi2/dof))``: what LAW.json stores."""
        return self.errors * self.error_scale

    @property
    def cov_conservative(self) -> np.ndarray:
        return self.cov * self.error_scale**2

    @property
    def rss(self) -> float:
        return float(np.sum((self.y - self.predict(self.x)) ** 2))

    @property
    def aic(self) -> float:
        """``chi2 + 2k`` (weighted); ``n ln(RSS/n) + 2(k+1)`` when unweighted."""
        if self.weighted:
            return self.chi2 + 2 * self.k
        return self.n * math.log(max(self.rss, 1e-300) / self.n) + 2 * (self.k + 1)

    @property
    def bic(self) -> float:
        """``chi2 + k ln n`` (weighted); ``n ln(RSS/n) + (k+1) ln n`` when unweighted."""
        if self.weighted:
            return self.chi2 + self.k * math.log(self.n)
        return self.n * math.log(max(self.rss, 1e-300) / self.n) + (self.k + 1) * math.log(self.n)

    @property
    def I_range(self) -> tuple[float, float]:
        return (float(self.x.min()), float(self.x.max()))

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def err(self, name: str, kind: str = "conservative") -> float:
        arr = {"conservative": self.errors_conservative, "absolute": self.errors,
               "scaled": self.errors_scaled}[kind]
        return float(arr[self.names.index(name)])

    def predict(self, I):
        return self.model(np.asarray(I, dtype=float), self.values)

    def normalized_residuals(self) -> np.ndarray:
        return (self.y - self.predict(self.x)) / self.sigma

    @property
    def model_error(self) -> float:
        """The misfit as a model error: the scatter ``s`` that, added in quadrature to every point's
        error, brings ``sum r_i^2 / (sigma_i^2 + s^2)`` to ``dof`` at the fitted parameters (0 when
        chi2/dof <= 1; NaN unweighted or without dof). In the units of the fitted quantity (of ``ln y``
        for the power laws)."""
        if not self.weighted or self.dof <= 0:
            return math.nan
        r2, s2 = (self.y - self.predict(self.x)) ** 2, self.sigma ** 2
        if self.form == "power_law":        # fitted in ln y, with sigma_ln y = sigma / y
            r2, s2 = np.log(self.y / self.predict(self.x)) ** 2, (self.sigma / self.y) ** 2
        if np.sum(r2 / s2) <= self.dof:
            return 0.0
        lo, hi = 0.0, float(np.max(r2))
        for _ in range(100):                 # sum r2 / (s2 + m^2) falls monotonically in m
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sum(r2 / (s2 + mid)) > self.dof else (lo, mid)
        return float(math.sqrt(0.5 * (lo + hi)))

    def to_dict(self) -> dict:
        d = {
            "form": self.form,
            "params": {n: float(v) for n, v in zip(self.names, self.values)},
            "errors": {n: float(v) for n, v in zip(self.names, self.errors_conservative)},
            "errors_absolute": {n: float(v) for n, v in zip(self.names, self.errors)},
            "errors_scaled": {n: float(v) for n, v in zip(self.names, self.errors_scaled)},
            "correlation": _correlation(self.cov).tolist(),
            "chi2": float(self.chi2),
            "dof": self.dof,
            "chi2_dof": float(self.reduced_chi2),
            "p_value": float(self.p_value),
            "model_error": float(self.model_error),
            "aic": float(self.aic),
            "bic": float(self.bic),
            "n_points": self.n,
            "I_range": list(self.I_range),
            "weighted": self.weighted,
        }
        d.update(self.extra)
        if self.notes:
            d["notes"] = list(self.notes)
        return d


def _correlation(cov: np.ndarray) -> np.ndarray:
    s = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        c = cov / np.outer(s, s)
    return np.where(np.isfinite(c), c, 0.0)


@dataclass
class DenseRange:
    """The dense-regime range chosen by :func:`choose_dense_range`."""

    I_max: float
    n_points: int
    accepted: bool
    p_min: float
    scan: list[dict]
    criterion: str

    def to_dict(self) -> dict:
        return {"I_max": self.I_max, "n_points": self.n_points, "accepted": self.accepted,
                "p_min": self.p_min, "criterion": self.criterion, "scan": self.scan}


# ----------------------------------------------------------------------------------------------
# data cleaning


def _prepare(I, y, y_err, I_err=None, what: str = "y", positive: bool = False, I_range=None):
    """Arrays of the usable points, sorted by I, and notes on what was dropped.

    Returns ``(x, y, sigma, x_err, weighted, notes)``. Points with a missing
    value are dropped; points with a missing, zero or non-finite error are
    dropped unless no point has an error (then the fit is unweighted).
    """
    x = np.asarray(I, dtype=float).ravel()
    yv = np.asarray(y, dtype=float).ravel()
    if x.shape != yv.shape:
        raise ValueError(f"I and {what} differ in length ({x.size} and {yv.size})")
    s = np.full_like(x, np.nan) if y_err is None else np.asarray(y_err, dtype=float).ravel()
    xe = np.zeros_like(x) if I_err is None else np.asarray(I_err, dtype=float).ravel()
    xe = np.where(np.isfinite(xe) & (xe > 0), xe, 0.0)
    notes = []
    ok = np.isfinite(x) & np.isfinite(yv) & (x > 0)
    if positive:
        ok &= yv > 0
    if I_range is not None:
        lo, hi = I_range
        ok &= (x >= (lo if lo is not None else -np.inf)) & (x <= (hi if hi is not None else np.inf))
    has_err = np.isfinite(s) & (s > 0)
    weighted = bool(np.any(has_err & ok))
    if weighted:
        drop = ok & ~has_err
        if np.any(drop):
            notes.append(f"{what}: {int(drop.sum())} point(s) without a standard error left out "
                         f"(I = {', '.join(f'{v:.3g}' for v in x[drop])})")
        ok &= has_err
    else:
        if np.any(ok):
            notes.append(f"{what}: no standard errors; unweighted fit, errors from the scatter")
        s = np.ones_like(x)
    order = np.argsort(x[ok], kind="stable")
    return x[ok][order], yv[ok][order], s[ok][order], xe[ok][order], weighted, notes


# ----------------------------------------------------------------------------------------------
# linear (polynomial) WLS


def _poly_wls(x, y, sigma, degree: int = 1, x_err=None, iterations: int = 4):
    """WLS of ``y = sum_j c_j x^j``; effective variance when ``x_err`` is given.

    Returns ``(c, cov, chi2, sigma_eff)``.
    """
    A = np.vander(x, degree + 1, increasing=True)
    sig = sigma.copy()
    has_xerr = x_err is not None and np.any(x_err > 0)
    for _ in range(iterations if has_xerr else 1):
        Aw = A / sig[:, None]
        yw = y / sig
        c, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
        if not has_xerr:
            break
        slope = sum(j * c[j] * x ** (j - 1) for j in range(1, degree + 1))
        sig = np.sqrt(sigma**2 + (slope * x_err) ** 2)
    Aw = A / sig[:, None]
    c, *_ = np.linalg.lstsq(Aw, y / sig, rcond=None)
    cov = np.linalg.pinv(Aw.T @ Aw)
    chi2 = float(np.sum(((y - A @ c) / sig) ** 2))
    return c, cov, chi2, sig


def _linear_fit(form, names, sign, x, y, sigma, x_err, weighted, notes) -> ParamFit:
    """``y = p0 + sign * p1 * I``."""
    if x.size < MIN_POINTS_LINEAR:
        raise ConfigError(f"{form}: only {x.size} usable point(s), need at least {MIN_POINTS_LINEAR}")
    c, cov, chi2, sig = _poly_wls(x, y, sigma, 1, x_err)
    T = np.diag([1.0, sign])
    values = T @ c
    cov = T @ cov @ T
    if not weighted:
        dof = x.size - 2
        s2 = chi2 / dof
        cov = cov * s2
        sig = np.full_like(sig, math.sqrt(s2))
        chi2 = float(dof)

    def model(I, p, sign=sign):
        return p[0] + sign * p[1] * I

    return ParamFit(form, names, values, cov, chi2, x, y, sig, model, weighted, notes)


def fit_linear_dilatancy(I, nu, nu_err, I_max=None, *, I_err=None) -> ParamFit:
    """Linear dilatancy law ``nu(I) = nu_max - a I`` by WLS.

    ``I``, ``nu``, ``nu_err``: arrays of shape ``(n,)``; ``I_max``: upper end
    of the range fitted (``None``: all points; ``"auto"``: chosen by
    :func:`choose_dense_range`); ``I_err``: optional errors on ``I``
    (effective variance). Parameters ``("nu_max", "a")``.
    """
    if isinstance(I_max, str) and I_max == "auto":
        I_max = choose_dense_range(I, nu, nu_err, I_err=I_err).I_max
    x, y, s, xe, w, notes = _prepare(I, nu, nu_err, I_err, "nu", I_range=(None, I_max))
    return _linear_fit("dilatancy_linear", ("nu_max", "a"), -1.0, x, y, s, xe, w, notes)


def fit_linear_friction(I, mu, mu_err, I_max=None, *, I_err=None) -> ParamFit:
    """Linear friction law ``mu_eff(I) = mu_min + b I`` by WLS (see :func:`fit_linear_dilatancy`).

    Parameters ``("mu_min", "b")``.
    """
    if isinstance(I_max, str) and I_max == "auto":
        I_max = choose_dense_range(I, mu, mu_err, I_err=I_err).I_max
    x, y, s, xe, w, notes = _prepare(I, mu, mu_err, I_err, "mu_eff", I_range=(None, I_max))
    return _linear_fit("friction_linear", ("mu_min", "b"), 1.0, x, y, s, xe, w, notes)


def choose_dense_range(I, y, y_err, *, p_min: float = 0.05, min_points: int = 4, I_err=None,
                       what: str = "y") -> DenseRange:
    """The largest ``I_max`` up to which a linear law ``y = c0 + c1 I`` holds.

    Points sorted by ``I``; for each ``k >= min_points`` the linear WLS fit of
    the ``k`` lowest-``I`` points is tested by

    * goodness of fit: ``p_gof = P(chi2_{k-2} >= chi2_lin)``;
    * curvature: ``Delta chi2 = chi2_lin - chi2_quad`` (adding ``c2 I^2``),
      ``p_curv = P(chi2_1 >= Delta chi2)`` (for ``k >= 4``).

    The range is the largest ``k`` with ``p_gof >= p_min`` and
    ``p_curv >= p_min``. Without standard errors only the curvature test is
    made, as an F test ``F = (RSS_lin - RSS_quad) / (RSS_quad / (k-3))``.
    If no ``k`` passes, ``min_points`` points are used and ``accepted`` is
    False. Fewer than ``min_points`` usable points (but at least 3): all.
    """
    x, yv, s, xe, weighted, _ = _prepare(I, y, y_err, I_err, what)
    n = x.size
    if n < MIN_POINTS_LINEAR:
        raise ConfigError(f"{what}: only {n} usable point(s) for the dense-range choice, "
                          f"need at least {MIN_POINTS_LINEAR}")
    kmin = min(max(min_points, MIN_POINTS_LINEAR), n)
    scan = []
    best = None
    for k in range(kmin, n + 1):
        xs, ys, ss = x[:k], yv[:k], s[:k]
        xes = xe[:k]
        c1, _, chi_lin, sig = _poly_wls(xs, ys, ss, 1, xes)
        row = {"I_max": float(xs[-1]), "n": k}
        p_gof = p_curv = math.nan
        if k >= 4:
            # compare on the same effective errors
            A1 = np.vander(xs, 2, increasing=True)
            A2 = np.vander(xs, 3, increasing=True)
            r1 = np.linalg.lstsq(A1 / sig[:, None], ys / sig, rcond=None)[0]
            r2 = np.linalg.lstsq(A2 / sig[:, None], ys / sig, rcond=None)[0]
            chi1 = float(np.sum(((ys - A1 @ r1) / sig) ** 2))
            chi2q = float(np.sum(((ys - A2 @ r2) / sig) ** 2))
            if weighted:
                p_curv = float(stats.chi2.sf(max(chi1 - chi2q, 0.0), 1))
            elif k >= 5 and chi2q > 0:
                F = (chi1 - chi2q) / (chi2q / (k - 3))
                p_curv = float(stats.f.sf(max(F, 0.0), 1, k - 3))
        if weighted:
            p_gof = float(stats.chi2.sf(chi_lin, k - 2))
            row["chi2_dof"] = chi_lin / (k - 2)
        row["p_gof"] = p_gof
        row["p_curvature"] = p_curv
        ok = all(not np.isfinite(p) or p >= p_min for p in (p_gof, p_curv))
        row["accepted"] = ok
        scan.append(row)
        if ok:
            best = k
    accepted = best is not None
    k = best if accepted else kmin
    crit = (f"largest I_max with p_gof >= {p_min} and p_curvature >= {p_min}"
            if weighted else f"largest I_max with curvature F-test p >= {p_min} (no standard errors)")
    return DenseRange(float(x[k - 1]), int(k), accepted, p_min, scan, crit)


# ----------------------------------------------------------------------------------------------
# nonlinear fits by variable projection + Gauss-Newton


def _profile_chi2(Aw, yw) -> float:
    lin = np.linalg.lstsq(Aw, yw, rcond=None)[0]
    return float(np.sum((Aw @ lin - yw) ** 2))


def _separable_fit(form, names, x, y, sigma, x_err, weighted, notes, *, basis, model, jac, dfdx,
                   grid, theta_name, theta_bounds, to_params):
    """Fit ``y = A(x; theta) @ lin`` with one nonlinear parameter ``theta``.

    ``basis(x, theta) -> (n, 2)``; ``to_params(lin, theta) -> p``; ``model(x, p)``;
    ``jac(x, p) -> (n, k)``; ``dfdx(x, p)`` for the effective variance.
    Returns the ParamFit and the chi2 profile over ``grid``.
    """
    k = len(names)
    if x.size < k + 1:
        raise ConfigError(f"{form}: only {x.size} usable point(s), need at least {k + 1}")
    sig = sigma.copy()
    has_xerr = np.any(x_err > 0)
    for _pass in range(3 if has_xerr else 1):
        prof = np.array([_profile_chi2(basis(x, th) / sig[:, None], y / sig) for th in grid])
        i0 = int(np.argmin(prof))
        lin0 = np.linalg.lstsq(basis(x, grid[i0]) / sig[:, None], y / sig, rcond=None)[0]
        p0 = to_params(lin0, grid[i0])
        lo = np.full(k, -np.inf)
        hi = np.full(k, np.inf)
        j = names.index(theta_name)
        lo[j], hi[j] = theta_bounds
        p0[j] = min(max(p0[j], lo[j] * (1 + 1e-9)), hi[j] * (1 - 1e-9))
        res = optimize.least_squares(lambda p: (model(x, p) - y) / sig, p0,
                                     jac=lambda p: jac(x, p) / sig[:, None],
                                     bounds=(lo, hi), method="trf", x_scale="jac",
                                     xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
        p = res.x
        if has_xerr:
            sig = np.sqrt(sigma**2 + (dfdx(x, p) * x_err) ** 2)
    J = jac(x, p) / sig[:, None]
    cov = np.linalg.pinv(J.T @ J)
    chi2 = float(np.sum(((model(x, p) - y) / sig) ** 2))
    # chi2 profile over theta with the final errors
    prof = np.array([_profile_chi2(basis(x, th) / sig[:, None], y / sig) for th in grid])
    if not weighted:
        dof = x.size - k
        s2 = chi2 / dof
        cov *= s2
        sig = np.full_like(sig, math.sqrt(s2))
        prof = prof / s2
        chi2 = float(dof)
    fit = ParamFit(form, tuple(names), p, cov, chi2, x, y, sig, model, weighted, notes)
    return fit, prof


def _profile_interval(grid, prof, chi2_min, threshold):
    inside = prof <= chi2_min + threshold
    idx = np.nonzero(inside)[0]
    if idx.size == 0:
        return [None, None], False
    lo = None if idx[0] == 0 else float(grid[idx[0]])
    hi = None if idx[-1] == grid.size - 1 else float(grid[idx[-1]])
    return [lo, hi], idx[-1] == grid.size - 1 or idx[0] == 0


def _saturating_model(I, p):
    mu_s, mu_2, I_0 = p
    return mu_s + (mu_2 - mu_s) * I / (I + I_0)


def _saturating_jac(I, p):
    mu_s, mu_2, I_0 = p
    g = I / (I + I_0)
    return np.column_stack([1.0 - g, g, -(mu_2 - mu_s) * I / (I + I_0) ** 2])


def fit_saturating_friction(I, mu, mu_err, *, I_err=None, I_range=None) -> ParamFit:
    """Saturating friction ``mu(I) = mu_s + (mu_2 - mu_s) / (1 + I_0 / I)`` by WLS.

    Arrays of shape ``(n,)``; ``I_range`` optionally restricts the points.
    Parameters ``("mu_s", "mu_2", "I_0")``. ``fit.extra`` holds
    ``I_0_interval_profile`` (``[lo, hi]``, ``None`` for unbounded) and
    ``I_0_resolved`` (False when the best ``I_0`` sits at the upper end of the
    search, ``100 max(I)``: the data show no saturation).
    """
    x, y, s, xe, w, notes = _prepare(I, mu, mu_err, I_err, "mu_eff", I_range=I_range)
    if x.size < 4:
        raise ConfigError(f"friction_saturating: only {x.size} usable point(s), need at least 4")
    I_hi = 100.0 * x.max()
    grid = np.geomspace(x.min() * 1e-2, I_hi, 161)

    def basis(I, I0):
        return np.column_stack([np.ones_like(I), I / (I + I0)])

    fit, prof = _separable_fit(
        "friction_saturating", ("mu_s", "mu_2", "I_0"), x, y, s, xe, w, notes,
        basis=basis, model=_saturating_model, jac=_saturating_jac,
        dfdx=lambda I, p: (p[1] - p[0]) * p[2] / (I + p[2]) ** 2,
        grid=grid, theta_name="I_0", theta_bounds=(grid[0], I_hi),
        to_params=lambda lin, I0: np.array([lin[0], lin[0] + lin[1], I0]))
    thr = max(1.0, fit.reduced_chi2) if np.isfinite(fit.reduced_chi2) else 1.0
    interval, _ = _profile_interval(grid, prof, min(fit.chi2, prof.min()), thr)
    resolved = fit["I_0"] < 0.999 * I_hi
    fit.extra["I_0_interval_profile"] = interval
    fit.extra["I_0_resolved"] = bool(resolved)
    if not resolved:
        fit.notes.append("friction_saturating: the data show no saturation (I_0 at the upper end of "
                         f"the search, {I_hi:.3g}); mu_2 and I_0 are not determined")
    elif interval[1] is None:
        fit.notes.append("friction_saturating: I_0 has no upper bound at Delta chi2 = "
                         f"{thr:.3g} (weakly constrained by the data)")
    return fit


def _coord_model(I, p):
    Z_max, c, gamma = p
    return Z_max - c * I**gamma


def _coord_jac(I, p):
    Z_max, c, gamma = p
    Ig = I**gamma
    return np.column_stack([np.ones_like(I), -Ig, -c * Ig * np.log(I)])


def fit_coordination(I, Z, Z_err, *, I_err=None, I_range=None) -> ParamFit:
    """Coordination law ``Z(I) = Z_max - c I^gamma`` by WLS; parameters ``("Z_max", "c", "gamma")``.

    ``gamma`` is searched in ``[0.05, 4]``.
    """
    x, y, s, xe, w, notes = _prepare(I, Z, Z_err, I_err, "Z", I_range=I_range)
    grid = np.geomspace(0.05, 4.0, 121)

    def basis(I, g):
        return np.column_stack([np.ones_like(I), -(I**g)])

    fit, prof = _separable_fit(
        "coordination_power", ("Z_max", "c", "gamma"), x, y, s, xe, w, notes,
        basis=basis, model=_coord_model, jac=_coord_jac,
        dfdx=lambda I, p: -p[1] * p[2] * I ** (p[2] - 1.0),
        grid=grid, theta_name="gamma", theta_bounds=(grid[0], grid[-1]),
        to_params=lambda lin, g: np.array([lin[0], lin[1], g]))
    thr = max(1.0, fit.reduced_chi2) if np.isfinite(fit.reduced_chi2) else 1.0
    fit.extra["gamma_interval_profile"], _ = _profile_interval(grid, prof, min(fit.chi2, prof.min()), thr)
    return fit


def fit_power_law(I, y, y_err, *, I_err=None, I_range=None, what: str = "y") -> ParamFit:
    """Power law ``y = A I^(-exponent)``: WLS of ``ln y = ln A - exponent ln I``.

    ``sigma_{ln y} = y_err / y`` (first order); with ``I_err`` the effective
    variance adds ``(exponent I_err / I)^2``. Parameters ``("A", "exponent")``;
    the covariance is that of ``(A, exponent)`` (``A_err = A sigma_{ln A}``).
    Points with ``y <= 0`` are left out.
    """
    x, yv, s, xe, w, notes = _prepare(I, y, y_err, I_err, what, positive=True, I_range=I_range)
    if x.size < MIN_POINTS_LINEAR:
        raise ConfigError(f"{what}: only {x.size} usable point(s) for a power law, need at least "
                          f"{MIN_POINTS_LINEAR}")
    lx, ly = np.log(x), np.log(yv)
    ls = s / yv if w else np.ones_like(s)
    lxe = xe / x
    c, cov, chi2, sig = _poly_wls(lx, ly, ls, 1, lxe)
    if not w:
        dof = x.size - 2
        cov = cov * chi2 / dof
        sig = np.full_like(sig, math.sqrt(chi2 / dof))
        chi2 = float(dof)
    A = math.exp(c[0])
    T = np.array([[A, 0.0], [0.0, -1.0]])  # d(A, exponent)/d(c0, c1)
    values = np.array([A, -c[1]])
    covp = T @ cov @ T.T

    def model(I, p):
        return p[0] * I ** (-p[1])

    # the fit lives in log space: x, y, sigma in log space would confuse plots, so keep the data and
    # convert sigma back (sigma_y = y * sigma_ln y)
    fit = ParamFit("power_law", ("A", "exponent"), values, covp, chi2, x, yv, sig * yv, model, w, notes)
    fit.extra["fitted_in"] = "ln y against ln I"
    return fit


# ----------------------------------------------------------------------------------------------
# comparison of forms


def _evidence(delta: float) -> str:
    """Kass & Raftery (1995) scale for Delta BIC."""
    if delta < 2:
        return "weak"
    if delta < 6:
        return "positive"
    if delta < 10:
        return "strong"
    return "very strong"


def compare_forms(fits: dict[str, ParamFit]) -> dict:
    """Compare fits of the same points: chi2/dof, p-value, AIC, BIC; the lower BIC is preferred.

    Returns ``{"criterion": "BIC", "preferred": name, "delta_bic": ..., "delta_aic": ...,
    "evidence": ..., "akaike_weights": {...}, "forms": {name: {...}}}`` where the deltas are
    (second best - best) >= 0.
    """
    if len(fits) < 2:
        raise ValueError("need at least two fits to compare")
    ns = {f.n for f in fits.values()}
    if len(ns) != 1:
        raise ValueError("the fits compared must use the same points")
    forms = {}
    for name, f in fits.items():
        forms[name] = {"k": f.k, "chi2": float(f.chi2), "dof": f.dof, "chi2_dof": float(f.reduced_chi2),
                       "p_value": float(f.p_value), "aic": float(f.aic), "bic": float(f.bic)}
    by_bic = sorted(fits, key=lambda n: fits[n].bic)
    best, second = by_bic[0], by_bic[1]
    aics = np.array([fits[n].aic for n in fits])
    wts = np.exp(-(aics - aics.min()) / 2)
    wts /= wts.sum()
    by_aic = min(fits, key=lambda n: fits[n].aic)
    d_bic = fits[second].bic - fits[best].bic
    return {
        "criterion": "BIC",
        "preferred": best,
        "preferred_by_aic": by_aic,
        "delta_bic": float(d_bic),
        "delta_aic": float(fits[second].aic - fits[best].aic),
        "delta_chi2": float(fits[second].chi2 - fits[best].chi2),
        "evidence": _evidence(d_bic),
        "akaike_weights": {n: float(w) for n, w in zip(fits, wts)},
        "n_points": next(iter(ns)),
        "I_range": list(next(iter(fits.values())).I_range),
        "forms": forms,
    }


# ----------------------------------------------------------------------------------------------
# sweep -> laws


def _get(p: dict, key: str) -> float:
    v = p.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


def _column(points, key):
    return np.array([_get(p, key) for p in points])


def _label(p: dict) -> str:
    return str(p.get("run_dir") or f"I={_get(p, 'I'):.3g}")


@dataclass
class FitResult:
    """Everything :func:`fit_sweep` fitted.

    ``law`` is what LAW.json holds (a :class:`granrheo.laws.Law`); ``points``
    are the non-failed summaries (in order of I) and ``used`` (bool, same
    length) marks the ones used in the law fits; ``fits`` maps a name
    (``dilatancy``, ``friction_linear``, ``friction_linear_full_range``,
    ``friction_saturating``, ``coordination``, ``dv_over_gamma_dot_d``,
    ``dw_over_gamma_dot``) to its :class:`ParamFit`.
    """

    law: Law
    law_option: str
    fits: dict[str, ParamFit]
    dense_range: dict[str, DenseRange]
    comparison: dict | None
    points: list[dict]
    used: np.ndarray
    excluded: list[dict]
    failed: list[dict]
    notes: list[str]
    include_unsteady: bool = False

    def report(self) -> dict:
        """The ``fit_report`` object of LAW.json."""
        return {
            "granrheo_version": __version__,
            "law_option": self.law_option,
            "method": ("weighted least squares with absolute sigma (the points' standard errors); "
                       "the *_err of the laws are conservative: sqrt(diag C) * sqrt(max(1, chi2/dof)); "
                       "dense range: largest I_max where the linear law passes the goodness-of-fit and "
                       "curvature tests at level p_min; forms compared by BIC = chi2 + k ln n"),
            "errors_stored": "conservative",
            "include_unsteady": self.include_unsteady,
            "points": {
                "total": len(self.points) + len(self.failed),
                "used": [_label(p) for p, u in zip(self.points, self.used) if u],
                "excluded": self.excluded,
                "failed": self.failed,
            },
            "dense_range": {k: v.to_dict() for k, v in self.dense_range.items()},
            "fits": {k: v.to_dict() for k, v in self.fits.items()},
            "comparison": self.comparison,
            "notes": list(self.notes),
        }


def _material(points: list[dict], notes: list[str]) -> dict:
    keys = ("kappa", "e", "mu", "kt_over_kn")
    seen: dict[str, set] = {k: set() for k in keys + ("polydispersity",)}
    for p in points:
        scene = p.get("scene") if isinstance(p.get("scene"), dict) else {}
        mat = scene.get("material") if isinstance(scene.get("material"), dict) else {}
        grains = scene.get("grains") if isinstance(scene.get("grains"), dict) else {}
        for k in keys:
            v = mat.get(k)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                seen[k].add(float(v))
        v = grains.get("polydispersity")
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            seen["polydispersity"].add(float(v))
    out = {}
    for k, vals in seen.items():
        if len(vals) > 1:
            where = "grains" if k == "polydispersity" else "material"
            raise ConfigError(f"sweep.json: the points differ in scene.{where}.{k} "
                              f"({', '.join(f'{v:g}' for v in sorted(vals))}); fit one material at a time")
        if vals:
            out[k] = next(iter(vals))
    missing = [k for k in seen if k not in out]
    if missing:
        notes.append(f"material: {', '.join(missing)} not found in the points' scenes")
    if "polydispersity" not in out:
        raise ConfigError("sweep.json: no point's scene gives grains.polydispersity, so LAW.json cannot record "
                          "material.grain_density (the grain density the law is calibrated with)")
    return {"grain_density": grain_density(out["polydispersity"]), **out}


def _law_entry(fit: ParamFit, cls):
    kw = {}
    for name in fit.names:
        kw[name] = fit[name]
        kw[name + "_err"] = fit.err(name)
    return cls(**kw, I_range=fit.I_range)


def _bagnold_linear(dil: ParamFit, fr: ParamFit) -> dict:
    bag = Bagnold(dil["nu_max"], dil["a"], fr["mu_min"], fr["b"])
    a, mu_min, b = bag.a, bag.mu_min, bag.b
    grad = np.array([1.0, mu_min / b, a / b, -a * mu_min / b**2])
    C = np.zeros((4, 4))
    C[:2, :2] = dil.cov_conservative
    C[2:, 2:] = fr.cov_conservative
    d = bag.to_dict()
    d["nu_star_err"] = float(math.sqrt(max(grad @ C @ grad, 0.0)))
    lo = max(dil.I_range[0], fr.I_range[0])
    hi = min(dil.I_range[1], fr.I_range[1])
    d["I_range"] = [lo, hi]
    return d


def fit_sweep(summaries: list[dict], include_unsteady: bool = False, law: str = "all", *,
              p_min: float = 0.05, min_points: int = 4) -> FitResult:
    """Fit the laws of MODEL.md to a sweep's point summaries (the list in sweep.json).

    Failed points (``"failed": true``) are skipped; non-steady or
    intermittent points are left out of the law fits unless
    ``include_unsteady``. ``law`` chooses the friction form(s) fitted and the
    one in ``FitResult.law.friction`` (see the module docstring). Raises
    :class:`ConfigError` when too few points are usable, the points' scenes do
    not give ``grains.polydispersity`` (LAW.json must record the grain density),
    or the fitted law is not admissible (e.g. ``b <= 0``).
    """
    if law not in LAW_CHOICES:
        raise ConfigError(f"--law {law!r} is not known; choose one of {', '.join(LAW_CHOICES)}")
    if not isinstance(summaries, list):
        raise ConfigError("sweep.json: expected a list of point summaries")
    notes: list[str] = []
    failed, points = [], []
    for i, p in enumerate(summaries):
        if not isinstance(p, dict):
            raise ConfigError(f"sweep.json: point {i} is not an object")
        if p.get("failed"):
            failed.append({"run_dir": p.get("run_dir"), "I": p.get("I"), "error": str(p.get("error", ""))})
            continue
        if not np.isfinite(_get(p, "I")):
            failed.append({"run_dir": p.get("run_dir"), "I": None, "error": "no inertial number I"})
            continue
        points.append(p)
    for f in failed:
        notes.append(f"point {f['run_dir'] or f['I']} skipped (failed: {f['error'] or 'no reason given'})")
    points.sort(key=lambda p: _get(p, "I"))
    excluded = []
    used = np.ones(len(points), dtype=bool)
    for i, p in enumerate(points):
        reasons = []
        if p.get("steady") is False:
            reasons.append("not steady")
        if p.get("intermittent") is True:
            reasons.append("intermittent")
        if p.get("localised") is True:
            reasons.append("shear localised at the walls")
        if reasons:
            excluded.append({"run_dir": p.get("run_dir"), "I": _get(p, "I"), "reason": " and ".join(reasons),
                             "included": include_unsteady})
            if not include_unsteady:
                used[i] = False
    if excluded:
        what = "included (--include-unsteady)" if include_unsteady else "excluded from the law fits"
        notes.append(f"{len(excluded)} non-steady/intermittent point(s) {what}: "
                     + ", ".join(f"{e['run_dir'] or e['I']} ({e['reason']})" for e in excluded))
    pts = [p for p, u in zip(points, used) if u]
    if len(pts) < MIN_POINTS_LINEAR:
        hint = (f"; {len(points) - len(pts)} left out as non-steady/intermittent (try --include-unsteady)"
                if len(pts) < len(points) else "")
        raise ConfigError(f"sweep.json: only {len(pts)} usable point(s) (of {len(summaries)}); "
                          f"the fits need at least {MIN_POINTS_LINEAR}{hint}")
    material = _material(pts, notes)

    I = _column(pts, "I")
    I_err = _column(pts, "I_err")
    I_err = None if not np.any(np.isfinite(I_err)) else I_err
    col = lambda k: (_column(pts, k), _column(pts, k + "_err"))  # noqa: E731

    fits: dict[str, ParamFit] = {}
    ranges: dict[str, DenseRange] = {}

    nu, nu_err = col("nu")
    if np.sum(np.isfinite(nu)) < MIN_POINTS_LINEAR:
        raise ConfigError(f"sweep.json: only {int(np.sum(np.isfinite(nu)))} point(s) with nu; "
                          f"the dilatancy fit needs at least {MIN_POINTS_LINEAR}")
    ranges["dilatancy"] = choose_dense_range(I, nu, nu_err, p_min=p_min, min_points=min_points,
                                             I_err=I_err, what="nu")
    fits["dilatancy"] = fit_linear_dilatancy(I, nu, nu_err, ranges["dilatancy"].I_max, I_err=I_err)

    mu, mu_err = col("mu_eff")
    if np.sum(np.isfinite(mu)) < MIN_POINTS_LINEAR:
        raise ConfigError(f"sweep.json: only {int(np.sum(np.isfinite(mu)))} point(s) with mu_eff; "
                          f"the friction fit needs at least {MIN_POINTS_LINEAR}")
    if law in ("linear", "all"):
        ranges["friction"] = choose_dense_range(I, mu, mu_err, p_min=p_min, min_points=min_points,
                                                I_err=I_err, what="mu_eff")
        fits["friction_linear"] = fit_linear_friction(I, mu, mu_err, ranges["friction"].I_max, I_err=I_err)
    comparison = None
    if law in ("saturating", "all"):
        fits["friction_saturating"] = fit_saturating_friction(I, mu, mu_err, I_err=I_err)
    if law == "all":
        full = fit_linear_friction(I, mu, mu_err, None, I_err=I_err)
        fits["friction_linear_full_range"] = full
        comparison = compare_forms({"linear": full, "saturating": fits["friction_saturating"]})
        comparison["note"] = ("both forms fitted to all usable points; the linear law in LAW.json "
                              "(friction_linear) is fitted on its dense range only")

    # secondary laws: fitted when their data are present
    Z, Z_err = col("Z")
    if np.sum(np.isfinite(Z)) >= 4:
        try:
            fits["coordination"] = fit_coordination(I, Z, Z_err, I_err=I_err)
        except ConfigError as exc:
            notes.append(f"coordination not fitted: {exc}")
    else:
        notes.append("coordination Z(I) not fitted: fewer than 4 points with Z")
    for key, expo in (("dv_over_gamma_dot_d", "alpha"), ("dw_over_gamma_dot", "beta")):
        y, y_err = col(key)
        if np.sum(np.isfinite(y) & (y > 0)) >= MIN_POINTS_LINEAR:
            fits[key] = fit_power_law(I, y, y_err, I_err=I_err, what=key)
            fits[key].extra["exponent_name"] = expo
        else:
            notes.append(f"{key} ~ I^-{expo} not fitted: fewer than {MIN_POINTS_LINEAR} points with {key}")

    for f in fits.values():
        notes.extend(n for n in f.notes if n not in notes)
    for name, r in ranges.items():
        if not r.accepted:
            notes.append(f"{name}: the linear law is rejected even on the {r.n_points} lowest-I points "
                         f"(p < {p_min}); its errors are scaled by sqrt(chi2/dof)")

    extra: dict = {}
    if law == "all":
        try:
            linear = _law_entry(fits["friction_linear"], LinearFriction)
        except ConfigError as exc:
            notes.append(f"friction_linear not written (nor bagnold_linear): {exc}")
        else:
            extra["friction_linear"] = linear.to_dict()
            extra["bagnold_linear"] = _bagnold_linear(fits["dilatancy"], fits["friction_linear"])
    if "coordination" in fits:
        f = fits["coordination"]
        extra["coordination"] = {"form": "Z_max - c*I**gamma",
                                 **{k: v for n in f.names for k, v in ((n, f[n]), (n + "_err", f.err(n)))},
                                 "I_range": list(f.I_range)}
    flu = {}
    for key, expo in (("dv_over_gamma_dot_d", "alpha"), ("dw_over_gamma_dot", "beta")):
        if key in fits:
            f = fits[key]
            flu[key] = {"form": f"A*I**(-{expo})", "A": f["A"], "A_err": f.err("A"),
                        expo: f["exponent"], expo + "_err": f.err("exponent"), "I_range": list(f.I_range)}
    if flu:
        extra["fluctuations"] = flu
    def inadmissible(exc: ConfigError) -> ConfigError:
        return ConfigError(f"fitted law: {exc} (not admissible: LAW.json not written; try another --law or "
                           "check the points)")

    try:  # the forms and the Law check themselves (granrheo.laws)
        dil = _law_entry(fits["dilatancy"], LinearDilatancy)
        friction = (_law_entry(fits["friction_linear"], LinearFriction) if law == "linear"
                    else _law_entry(fits["friction_saturating"], SaturatingFriction))
        fitted = Law(friction=friction, dilatancy=dil, material=material, I_definition=INERTIAL_NUMBER_DEFINITION,
                     source="", extra=extra)
    except ConfigError as exc:
        raise inadmissible(exc) from None
    result = FitResult(law=fitted, law_option=law, fits=fits, dense_range=ranges, comparison=comparison,
                       points=points, used=used, excluded=excluded, failed=failed, notes=notes,
                       include_unsteady=include_unsteady)
    result.law.extra["fit_report"] = result.report()
    try:  # LAW.json must read back through granrheo.laws.load_law
        law_from_dict(jsonable(result.law.to_dict()), source="fitted law")
    except ConfigError as exc:
        raise inadmissible(exc) from None
    return result


def load_sweep(sweep_dir: str | Path) -> list[dict]:
    """Read ``SWEEPDIR/sweep.json``; every problem is a one-line ConfigError."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.exists():
        raise ConfigError(f"{sweep_dir}: no such folder")
    if not sweep_dir.is_dir():
        raise ConfigError(f"{sweep_dir}: not a folder (expected a sweep folder holding sweep.json)")
    path = sweep_dir / "sweep.json"
    data = load_json(path, hint=f" (is {sweep_dir} a sweep folder?)")
    if not isinstance(data, list):
        raise ConfigError(f"{path}: expected a JSON list of point summaries, got {type(data).__name__}")
    return data


def calibrate(sweep_dir: str | Path, law: str = "all", out: str | Path | None = None, figures: bool = True,
              include_unsteady: bool = False, *, p_min: float = 0.05, min_points: int = 4) -> dict:
    """``granrheo fit``: read SWEEPDIR/sweep.json, fit, write LAW.json (and the figures).

    ``out`` defaults to ``SWEEPDIR/LAW.json``; figures go to
    ``SWEEPDIR/figures/`` (PNG and PDF). Returns ``{"path": Path of LAW.json,
    "law": the LAW.json object, "figures": [Path, ...], "notes": [str, ...],
    "result": FitResult}``.
    """
    sweep_dir = Path(sweep_dir)
    summaries = load_sweep(sweep_dir)
    result = fit_sweep(summaries, include_unsteady=include_unsteady, law=law, p_min=p_min,
                       min_points=min_points)
    cmd = f"granrheo fit {sweep_dir} --law {law}" + (" --include-unsteady" if include_unsteady else "")
    lawobj = dataclasses.replace(result.law, source=f"sweep {sweep_dir.resolve()} ({cmd})")
    result.law = lawobj
    out = sweep_dir / "LAW.json" if out is None else Path(out)
    notes = list(result.notes)
    figs: list[Path] = []
    if figures:
        from .plots import make_figures

        figs, fig_notes = make_figures(result, sweep_dir)
        notes.extend(fig_notes)
        lawobj.extra["fit_report"]["figures"] = [str(p.relative_to(sweep_dir)) if p.is_relative_to(sweep_dir)
                                                 else str(p) for p in figs]
        lawobj.extra["fit_report"]["notes"] = notes
    path = save_law(lawobj, out)
    return {"path": path, "law": jsonable(lawobj.to_dict()), "figures": figs, "notes": notes, "result": result}
