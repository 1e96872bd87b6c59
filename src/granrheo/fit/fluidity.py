"""The granular fluidity measured directly on DEM fields, and two checks of nonlocal-fluidity theory on it.

``fluidity_profile(profiles)``: ``g = |gamma_dot| / |mu|`` (1/time, ``d = m = P_ref = 1``) from the
coarse-grained profiles of a run (profiles.npz ``cg_*``), with its standard error.

``local_A(profiles, law)``: the local check of the steady fluidity equation of MODEL.md
(Kamrin & Henann, Soft Matter 11, 179, 2015),

    A^2 g'' = (mu_s - mu) g + c(mu, P) g^2,

with mu = |S| / P and P measured, ``c`` of the calibrated law (granrheo.continuum.fluidity.c_coef): the
amplitude ``A`` that makes its residual vanish where the data resolve ``g''``, by weighted least squares
of ``A^2 g'' - f`` with errors from the DEM's.

``zhang_kamrin(profiles)``: the proposal of Zhang & Kamrin (PRL 118, 058001, 2017) that
``g d / delta_v`` is a function of the solid fraction alone (``delta_v``: the rms velocity fluctuation
``cg_dv``); :func:`collapse` measures how well points of several flows fall on one curve.

Errors. The coarse-grained fields are Gaussian-smoothed over ``cg_width`` and sampled every ``cg_width /
4``: neighbouring points are strongly correlated. Derivatives are therefore taken by central differences
over a baseline of one kernel width on each side, where the errors of the two ends are close to
independent: ``sigma(u') = sqrt(s(y + w)^2 + s(y - w)^2) / (2 w)``, and fits use one point per kernel width.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError


def _need(p: dict, keys):
    missing = [k for k in keys if k not in p]
    if missing:
        raise ConfigError(f"profiles.npz lacks {', '.join(missing)} (a run with measure.cg_width > 0 is needed)")


def _shift(a: np.ndarray, k: int) -> np.ndarray:
    """``a`` shifted by ``k`` points (NaN where it runs off the ends)."""
    out = np.full_like(a, np.nan, dtype=float)
    if k > 0:
        out[:-k] = a[k:]
    elif k < 0:
        out[-k:] = a[:k]
    else:
        out[:] = a
    return out


def _derivative(f: np.ndarray, err: np.ndarray, dy: float, k: int):
    """Central difference of ``f`` over ``+-k`` points and its error (ends independent)."""
    fp, fm = _shift(f, k), _shift(f, -k)
    ep, em = _shift(err, k), _shift(err, -k)
    return (fp - fm) / (2 * k * dy), np.sqrt(ep**2 + em**2) / (2 * k * dy)


def _kernel_step(p: dict) -> tuple[float, int]:
    y = np.asarray(p["cg_y"], float)
    dy = float(np.median(np.diff(y)))
    w = float(p["cg_width"]) if "cg_width" in p else 1.0
    return dy, max(int(round(w / dy)), 1)


def fluidity_profile(p: dict) -> dict:
    """``y``, ``g = |gamma_dot| / |mu|`` and ``g_err``, with ``mu``, ``P``, ``nu``, ``dv`` on the same points.

    ``gamma_dot`` is the derivative of ``cg_u`` over one kernel width on each side (module doc), so that
    its error is that of two nearly independent velocities; ``mu`` is ``|S| / P`` (``cg_mu``).
    """
    _need(p, ("cg_y", "cg_u", "cg_u_err", "cg_mu", "cg_P", "cg_nu"))
    dy, k = _kernel_step(p)
    u = np.asarray(p["cg_u"], float)
    ue = np.nan_to_num(np.asarray(p["cg_u_err"], float), nan=np.inf)
    gd, gd_err = _derivative(u, ue, dy, k)
    mu = np.abs(np.asarray(p["cg_mu"], float))
    mu_err = np.abs(np.asarray(p.get("cg_mu_err", np.zeros_like(mu)), float))
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.abs(gd) / mu
        g_err = np.sqrt((gd_err / mu) ** 2 + (g * mu_err / mu) ** 2)
    out = {"y": np.asarray(p["cg_y"], float), "g": g, "g_err": g_err, "gamma_dot": gd,
           "gamma_dot_err": gd_err, "mu": mu, "mu_err": mu_err, "P": np.asarray(p["cg_P"], float),
           "nu": np.asarray(p["cg_nu"], float), "step": k, "dy": dy}
    if "cg_dv" in p:
        out["dv"] = np.asarray(p["cg_dv"], float)
        out["dv_err"] = np.asarray(p.get("cg_dv_err", np.zeros_like(out["dv"])), float)
    return out


def local_A(p: dict, law, y_range=None, min_significance: float = 2.0) -> dict:
    """The amplitude A for which the fluidity equation holds locally on the DEM fields (module doc).

    ``g''`` is the central difference of ``g`` over one kernel width, ``f = (mu_s - mu) g + c g^2`` uses
    the DEM's mu and P. Used: points inside ``y_range`` (DEM heights; default: all), dense (nu > 0.5),
    one per kernel width, whose ``g''`` differs from zero by more than ``min_significance`` of its
    error and has the sign of ``f`` (a positive ``A^2`` needs both). ``A^2`` minimises
    ``sum ((A^2 g'' - f) / sigma)^2`` with ``sigma^2 = (A^2 sigma_g'')^2 + sigma_f^2`` (iterated);
    its error is the fit's, scaled by ``sqrt(max(1, chi2/dof))``. Returns A, A_err, the pointwise
    ``A^2 = f / g''`` with errors, the residual at the fitted A and the points used.
    """
    from ..continuum.fluidity import c_coef, friction_of

    fp = fluidity_profile(p)
    y, g, ge, mu, P, k, dy = fp["y"], fp["g"], fp["g_err"], fp["mu"], fp["P"], fp["step"], fp["dy"]
    mu_s = friction_of(law).mu_static
    gp, gpe = _derivative(g, ge, dy, k)
    g2, g2e = _derivative(gp, gpe, dy, k)
    c = c_coef(law, mu, np.maximum(P, 1e-12))
    f = (mu_s - mu) * g + c * g**2
    fe = np.abs((mu_s - mu) + 2 * c * g) * ge
    sel = np.isfinite(g2) & np.isfinite(f) & (fp["nu"] > 0.5) & np.isfinite(g2e) & (g2e > 0)
    if y_range is not None:
        sel &= (y >= y_range[0]) & (y <= y_range[1])
    sel &= (np.abs(g2) > min_significance * g2e) & (np.sign(g2) == np.sign(f))
    idx = np.flatnonzero(sel)
    # one point per kernel width (the coarse-grained points closer than that are correlated)
    keep, last = [], -10**9
    for i in idx:
        if i - last >= k:
            keep.append(i)
            last = i
    keep = np.asarray(keep, int)
    with np.errstate(invalid="ignore", divide="ignore"):
        A2_pt = f / g2
        A2_pt_err = np.abs(A2_pt) * np.sqrt((fe / f) ** 2 + (g2e / g2) ** 2)
    res = {"y": y, "A2_pointwise": A2_pt, "A2_pointwise_err": A2_pt_err, "used": keep, "n_points": int(keep.size),
           "A": None, "A_err": None, "chi2_dof": None}
    if keep.size < 2:
        return res
    G, F, GE, FE = g2[keep], f[keep], g2e[keep], fe[keep]
    A2 = float(np.sum(F * G / (GE**2 + FE**2)) / np.sum(G * G / (GE**2 + FE**2)))
    for _ in range(20):
        w = 1.0 / ((max(A2, 0.0) * GE) ** 2 + FE**2)
        new = float(np.sum(w * F * G) / np.sum(w * G * G))
        if abs(new - A2) <= 1e-10 * max(abs(A2), 1e-30):
            A2 = new
            break
        A2 = new
    w = 1.0 / ((max(A2, 0.0) * GE) ** 2 + FE**2)
    chi2 = float(np.sum(w * (A2 * G - F) ** 2))
    dof = max(keep.size - 1, 1)
    A2_err = math.sqrt(1.0 / float(np.sum(w * G * G))) * math.sqrt(max(1.0, chi2 / dof))
    res.update({"A2": A2, "A2_err": A2_err, "chi2_dof": chi2 / dof,
                "residual": A2 * g2 - f, "residual_err": np.sqrt((A2 * g2e) ** 2 + fe**2)})
    if A2 > 0:
        res["A"] = math.sqrt(A2)
        res["A_err"] = 0.5 * A2_err / res["A"]
    return res


def zhang_kamrin(p: dict) -> dict:
    """``nu``, ``g d / delta_v`` and its error on the dense points of a run (Zhang & Kamrin 2017)."""
    fp = fluidity_profile(p)
    if "dv" not in fp:
        raise ConfigError("profiles.npz lacks cg_dv (velocity fluctuations)")
    with np.errstate(invalid="ignore", divide="ignore"):
        x = fp["g"] / fp["dv"]
        xe = np.abs(x) * np.sqrt((fp["g_err"] / fp["g"]) ** 2 + (fp["dv_err"] / fp["dv"]) ** 2)
    ok = np.isfinite(x) & (x > 0) & (fp["nu"] > 0.5) & np.isfinite(xe) & (xe < 0.5 * x)
    return {"nu": fp["nu"][ok], "gd_over_dv": x[ok], "err": xe[ok], "g": fp["g"][ok], "y": fp["y"][ok],
            "mu": fp["mu"][ok], "P": fp["P"][ok]}


def collapse(groups: dict, deg: int = 2) -> dict:
    """How well several flows' ``(nu, g d / delta_v)`` fall on one curve: a polynomial of degree ``deg``
    in ``nu`` fitted to ``log10(g d / delta_v)`` of all points, the rms of the residuals in decades,
    against the same for ``log10(g sqrt(m / P))`` (the fluidity made dimensionless by the pressure alone,
    i.e. ``I / mu``, without the fluctuations): a collapse makes the first much smaller than the second."""
    nu = np.concatenate([v["nu"] for v in groups.values()])
    x = np.concatenate([np.log10(v["gd_over_dv"]) for v in groups.values()])
    gP = np.concatenate([np.log10(v["g"] / np.sqrt(v["P"])) for v in groups.values()])
    if nu.size <= deg + 1:
        return {"n_points": int(nu.size), "rms_decades": None, "rms_decades_g": None}
    cx = np.polyfit(nu, x, deg)
    cg = np.polyfit(nu, gP, deg)
    return {"n_points": int(nu.size), "coef": cx.tolist(),
            "rms_decades": float(np.sqrt(np.mean((x - np.polyval(cx, nu)) ** 2))),
            "rms_decades_g": float(np.sqrt(np.mean((gP - np.polyval(cg, nu)) ** 2))),
            "nu_range": [float(nu.min()), float(nu.max())]}


def creep_tail(p: dict, law, u_ref: float | None = None, side: str = "below") -> dict:
    """The creep tail of a flow: where the DEM's stress ratio is below mu_s, the velocity relative to the
    slowest wall (the fixed base) and its decay.

    ``side = "below"`` (shear with gravity: the tail runs from the yield height down to the base). The
    velocity ``u - u_base`` (``u_base`` the DEM velocity at the lowest dense point) is compared with its
    own standard error: the *noise floor* is the median error of the averaged velocity over the tail
    (the block-averaging error of each point, ``cg_u_err``); the tail is resolved down to where
    ``u - u_base`` falls to twice the floor, and ``decades`` is ``log10`` of the ratio of the velocity at
    the yield height to that level. The decay length ``xi`` is the inverse of the weighted least-squares
    slope of ``ln(u - u_base)`` against ``y`` over the resolved tail (one point per kernel width; an
    exponential fluidity ``g ~ exp(y / xi)`` gives a velocity with the same exponent), and
    ``A_creep = xi sqrt(<mu_s - mu>)``: the amplitude of the linearised fluidity equation
    ``A^2 g'' = (mu_s - mu) g`` (MODEL.md) whose solution decays over that length (an estimate: mu varies
    along the tail).
    """
    from ..continuum.fluidity import friction_of

    _need(p, ("cg_y", "cg_u", "cg_u_err", "cg_mu", "cg_nu"))
    if side != "below":
        raise ConfigError(f"creep_tail side = {side!r}: only 'below' (shear with gravity)")
    mu_s = friction_of(law).mu_static
    y = np.asarray(p["cg_y"], float)
    nu = np.asarray(p["cg_nu"], float)
    mu = np.abs(np.asarray(p["cg_mu"], float))
    dense = np.flatnonzero(nu > 0.5)
    if dense.size < 4:
        raise ConfigError("creep_tail: fewer than 4 dense points")
    i0, i1 = dense[0], dense[-1]
    u = np.asarray(p["cg_u"], float)
    ue = np.asarray(p["cg_u_err"], float)
    u_base = float(u[i0])
    du = u - u_base
    # yield height: the highest dense point below which mu < mu_s everywhere
    sub = np.flatnonzero((mu < mu_s) & (nu > 0.5))
    if sub.size == 0:
        return {"resolved": False, "reason": "no point below mu_s"}
    iy = sub[0]
    while iy + 1 <= i1 and mu[iy + 1] < mu_s:
        iy += 1
    tail = np.arange(i0, iy + 1)
    floor = float(np.nanmedian(ue[tail]))
    level = 2.0 * floor
    u_y = float(du[iy])
    res_pts = tail[du[tail] > level]
    low = int(res_pts.min()) if res_pts.size else iy
    out = {"y_yield": float(y[iy]), "u_yield": u_y, "u_base": u_base, "noise_floor": floor,
           "y_resolved_down_to": float(y[low]), "u_ref": u_ref,
           "decades": float(math.log10(u_y / level)) if u_y > level else 0.0, "resolved": bool(u_y > level)}
    _, k = _kernel_step(p)
    sel = np.arange(low, iy + 1)
    sel = sel[du[sel] > level][:: max(k, 1)]
    if sel.size >= 3:
        w = (du[sel] / ue[sel]) ** 2
        c, cov = np.polyfit(y[sel], np.log(du[sel]), 1, w=np.sqrt(w), cov="unscaled")
        slope, slope_err = float(c[0]), float(math.sqrt(cov[0, 0]))
        out.update({"ln_u_slope": slope, "ln_u_slope_err": slope_err, "n_fit_points": int(sel.size)})
        if slope > 0:
            xi = 1.0 / slope
            dm = float(np.mean(mu_s - mu[sel]))
            out.update({"xi": xi, "xi_err": slope_err / slope**2, "mean_mu_s_minus_mu": dm,
                        "A_creep": xi * math.sqrt(max(dm, 0.0)),
                        "A_creep_err": slope_err / slope**2 * math.sqrt(max(dm, 0.0))})
    return out
