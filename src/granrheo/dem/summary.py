"""From the samples of a run to summary.json, profiles.npz, timeseries.npz, fabric.npz, particles.vtu.

Every statistical average comes with a standard error from the integrated
autocorrelation time of its own series (``granrheo.stats.estimate``); ratios
and fits (``mu_eff = S / P``, the shear rate from the slope of the mean
velocity profile, ``I``, the fabric amplitudes, ...) are linearised at the
means and get the error of their projected series (``granrheo.stats.derived``),
which holds the cross-covariances of their inputs. ``summary.json`` lists, per
quantity, the correlation time behind its error bar under ``uncertainty``
(``tau_int`` and ``tau_int_err`` in samples, ``window``, ``n_samples``,
``reliable``), and under ``errors_unreliable`` the quantities whose series is
shorter than ``granrheo.stats.MIN_TAUS`` correlation times, or that move with a
shear rate whose series is (:func:`slow_mode_followers`; their error bars are
likely low: average longer or run replicas). Some errors follow from the cell's physics instead:
``P_wall_err`` from the viscous pressure law of the top wall (:func:`wall_pressure_estimate`), the central
normal stresses from the momentum balance next to it (:func:`pinned_estimate`), and for ``H_mean`` and
``E_kin_per_grain`` the seed-to-seed spread that the draw of the grain sizes makes
(:func:`preparation_sd_of_height`, :func:`with_preparation`: ``X_err`` holds it, ``X_time_err`` is the
error of one packing's time average). ``dE_over_E`` gets Bartlett's error of a sample variance
(``granrheo.stats.relative_sd``). ``V`` is the velocity the run imposed (:func:`imposed_velocity`).
``zeta_T`` and ``f_T`` follow the seed paper's sign (:func:`fabric_distributions`).

The functions here read a run through these attributes only (a :class:`~granrheo.dem.simulation.Simulation`
has them; ``granrheo.interop.measure`` builds the same from recorded frames): ``scene``, ``samples``
(``cen``, ``prof``, ``slab``, ``fab``, ``ts``), ``bins``, ``n``, ``H``, ``wall_time``, ``out``,
``state`` (``bin_factor``, ``stop_reason``, ``V``, ``gd_est``, ``strain_avg``, ``strain_tr``, ``steady``)
and ``sys`` (``steps``, ``n``, ``nb``, ``N``, ``time``, ``ic``, ``pos``, ``vel``, ``omega``, ``rad``,
``features``).

In plane shear without gravity ``balance`` compares the central stresses with the forces on the walls
(:func:`momentum_balance`, docs/uncertainty.md "Momentum balance").
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .. import __version__
from ..io import _UMASK, save_npz, write_json
from ..stats import MIN_TAUS, Estimate, blocks, blocks_for_tau, derived, estimate, finite_or_none, relative_sd
from . import observers as O
from . import step as K


def rate_from_profile(mvx, m, yc, ya, yb):
    """Slope of the mean velocity over the slabs with centres in (ya, yb) (weighted least squares)."""
    sel = (yc > ya) & (yc < yb) & (m > 0)
    if sel.sum() < 3:
        return math.nan
    # the closed form of np.polyfit(y, u, 1, w=sqrt(m)): weights m on the squared residuals (the
    # summary's delta method calls this twice per profile bin: 17 us a call against polyfit's 51)
    w, y, u = m[sel], yc[sel], mvx[sel] / m[sel]
    dy = y - (w * y).sum() / w.sum()
    return float((w * dy * u).sum() / (w * dy * dy).sum())


def time_series(sim) -> dict:
    """The run's time series as arrays, one value per sample; a series that does not cover every
    sample (one the run started recording after a resume from an older checkpoint) is left out."""
    ts = {k: np.asarray(v) for k, v in sim.samples.ts.items()}
    n = len(ts.get("t", ()))
    return {k: v for k, v in ts.items() if len(v) == n}


def _stress_series(sim):
    """(central area, sigma_xx, sigma_yy, sigma_xy, P, S) per sample of the averaging."""
    cen = np.asarray(sim.samples.cen)
    slab = np.asarray(sim.samples.slab)
    A = sim.scene.geometry.L * (slab[:, 1] - slab[:, 0])
    sxx = (cen[:, O.C_CXX] + cen[:, O.C_KXX]) / A
    syy = (cen[:, O.C_CYY] + cen[:, O.C_KYY]) / A
    sxy = (0.5 * (cen[:, O.C_CXY] + cen[:, O.C_CYX]) + cen[:, O.C_KXY]) / A
    return A, sxx, syy, sxy, 0.5 * (sxx + syy), -sxy


#: the momentum balance closes when both of its gaps (shear and normal) are within this many joint
#: standard errors: with honest normal errors a balanced run fails it in 0.5 % of runs (two tests at
#: 3 sigma), and the error bars are themselves uncertain by 17-35 % (docs/uncertainty.md)
BALANCE_SIGMAS = 3.0


def mu_eff_estimate(sim) -> Estimate:
    """mu_eff = <S> / <P> of the central region with its error (what run.target_error watches)."""
    _, _, _, _, P, S = _stress_series(sim)
    return derived(lambda S, P: S / P, {"S": S, "P": P})


def central_averages(sim) -> dict:
    """The central-region averages with errors, as summary keys (MODEL.md, "What is measured")."""
    sc = sim.scene
    cen = np.asarray(sim.samples.cen)
    if cen.shape[0] < 2:
        raise ValueError("fewer than two samples")
    slab = np.asarray(sim.samples.slab)
    A, sxx, syy, sxy, P, S = _stress_series(sim)
    cnt = np.maximum(cen[:, O.C_COUNT], 1.0)
    nu = cen[:, O.C_AREA] / A
    kin_p = 0.5 * (cen[:, O.C_KXX] + cen[:, O.C_KYY]) / A
    kin_s = -cen[:, O.C_KXY] / A
    y0, bw, nb = sim.bins
    yc = y0 + (np.arange(nb) + 0.5) * bw
    prof = np.asarray(sim.samples.prof)
    mvx, mass = prof[:, :, O.F_MVX], prof[:, :, O.F_M]
    ya, yb = float(slab[:, 0].mean()), float(slab[:, 1].mean())
    out, info, series = {}, {}, {}

    def rate(mvx, m):
        return rate_from_profile(mvx, m, yc, ya, yb)

    def put(name, est: Estimate, value=None):
        out[name] = float(est.mean if value is None else value)
        out[name + "_err"] = float(est.err)
        info[name] = est.info()
        series[name] = est.series

    own = {}
    for name, x in (("nu", nu), ("P", P), ("S", S), ("sigma_xx", sxx), ("sigma_yy", syy),
                    ("sigma_xy", sxy)):
        own[name] = estimate(x)
        put(name, own[name])
    mu_est = derived(lambda S, P: S / P, {"S": S, "P": P})
    put("mu_eff", mu_est)
    put("sigma_xx_over_sigma_yy", derived(lambda a, b: a / b, {"a": sxx, "b": syy}))
    put("kinetic_pressure_fraction", derived(lambda k, P: k / P, {"k": kin_p, "P": P}))
    put("kinetic_shear_fraction", derived(lambda k, S: k / S, {"k": kin_s, "S": S}))
    # shear rate from the mean velocity profile (slope of its least-squares line)
    vel = {"mvx": mvx, "m": mass}
    gd_est = derived(rate, vel)
    put("gamma_dot", gd_est)
    gd = gd_est.mean

    def rate_of(mvx, m, P):
        return rate(mvx, m) * math.sqrt(1.0 / P) if P > 0 else math.nan

    put("I", derived(rate_of, {**vel, "P": P}))
    # microstructure
    Zc = cen[:, O.C_Z]
    put("Z", derived(lambda z, c: z / c, {"z": Zc, "c": cnt}))
    put("Z_sliding", derived(lambda z, c: z / c, {"z": cen[:, O.C_ZS], "c": cnt}))
    put("M", derived(lambda zs, z: zs / z if z > 0 else 0.0, {"zs": cen[:, O.C_ZS], "z": Zc}))
    def per_rate(x, mvx, m):   # x / gamma_dot; NaN for a layer at rest (no shear rate to scale by)
        r = rate(mvx, m)
        return x / r if r != 0 else math.nan

    put("omega_over_gamma_dot", derived(lambda w, c, mvx, m: per_rate(w / c, mvx, m),
                                        {"w": cen[:, O.C_W], "c": cnt, **vel}))
    gd_safe = gd if gd and math.isfinite(gd) and gd > 0 else math.nan
    for name, col in (("dv_over_gamma_dot_d", O.C_DV2), ("dw_over_gamma_dot", O.C_DW2)):
        a = cen[:, col]
        value = math.sqrt(np.mean(a, axis=0) / np.mean(cnt, axis=0)) / gd_safe
        put(name, derived(lambda a, c, mvx, m: per_rate(math.sqrt(a / c), mvx, m), {"a": a, "c": cnt, **vel}),
            value)
    # walls
    ts = time_series(sim)
    avg = ts["phase"] == 2
    if sc.has_top_wall or sc.lees_edwards:
        # P_wall: the top wall's normal force per length, or in the Lees-Edwards cell the step's sigma_yy
        # over the cell (what the height control acts on; there is no wall friction)
        Pw = ts["P_wall"][avg]
        pw = wall_pressure_estimate(sim, Pw, ts, avg)
        put("P_wall", pw)
        if viscous_wall(sc) and Pw.size >= 3:   # the balance ties sigma_yy to the controlled wall
            _, My = stored_momentum(sim)
            t = ts["t"][avg]
            for name, x in (("P", P), ("sigma_xx", sxx), ("sigma_yy", syy)):
                own[name] = pinned_estimate(x, syy, Pw, My, t, sc.geometry.L, pw)
                put(name, own[name])
            put("S", product_estimate(own["S"], mu_est, own["P"]))
        if sc.has_top_wall:
            # wall shear force per length, counted positive (0 in samples where the wall touched no grain)
            fx = np.where(Pw > 0, ts["mu_wall"][avg] * Pw, 0.0)
            put("mu_wall", derived(lambda fx, fy: fx / fy, {"fx": fx, "fy": Pw}))
        put("H_mean", estimate(ts["H"][avg]))
        with_preparation(out, info, "H_mean", preparation_sd_of_height(sc, out["H_mean"]))
        # intermittency (MODEL.md: relative fluctuations of H above about 1 %) is judged on the raw gap,
        # the instantaneous H at each sample: the mean over a sampling interval hides fluctuations faster
        # than the interval (``H_relative_fluctuation_interval`` is that of the interval means)
        Hr = ts["H_raw"][avg] if "H_raw" in ts else ts["H"][avg]
        out["H_relative_fluctuation"] = float(np.std(Hr) / max(np.mean(Hr), 1e-12))
        out["H_relative_fluctuation_interval"] = float(np.std(ts["H"][avg]) / max(np.mean(ts["H"][avg]), 1e-12))
        out["H_relative_fluctuation_detrended"] = detrended_fluctuation(ts["t"][avg], Hr)
        if sc.geometry.walls == "shear" and sc.geometry.gravity == 0.0:
            out["balance"] = momentum_balance(sim, S, syy, ts, avg)
    E = ts["E_kin"][avg]
    put("dE_over_E", relative_sd(E))
    put("E_kin_per_grain", estimate(E / max(sim.n, 1)))
    if "H_mean_preparation_sd" in out and sc.drive.I > 0:
        # V = I sqrt(P) H of the prepared gap: the kinetic energy, about V^2, varies as H^2 between packings
        with_preparation(out, info, "E_kin_per_grain",
                         2.0 * abs(out["E_kin_per_grain"]) * out["H_mean_preparation_sd"] / out["H_mean"])
    out["central_region"] = [ya, yb]
    out["n_samples"] = int(cen.shape[0])
    # fabric
    if sim.samples.fab:
        fab_out, fab_info, fab_series = fabric_scalars(sim, P)
        out.update(fab_out)
        info.update(fab_info)
        series.update(fab_series)
    for name in slow_mode_followers(series, info):
        info[name]["reliable"] = False
        info[name]["follows_slow_mode"] = True
    # blocks of the profile errors (profiles.npz): at least 4 tau_int of the central solid fraction
    out["n_blocks"] = profile_blocks(sim)
    out["uncertainty"] = info
    out["errors_unreliable"] = sorted(k for k, v in info.items() if not v["reliable"])
    return out


def with_preparation(out: dict, info: dict, name: str, sd: float) -> None:
    """Make ``name_err`` the error of ``name`` as an estimate for the material: the error of the run's time
    average (kept as ``name_time_err``) and the predicted spread ``sd`` of the preparation
    (``name_preparation_sd``, what the draw of one packing's grain sizes adds) in quadrature. A run of one
    packing cannot see that draw in its time series; ``sd`` is predicted from the scene (no fit to other
    runs), and ``uncertainty.<name>.preparation_sd`` records it."""
    out[name + "_preparation_sd"] = float(sd)
    out[name + "_time_err"] = out[name + "_err"]
    out[name + "_err"] = float(math.hypot(out[name + "_err"], sd))
    info[name]["preparation_sd"] = finite_or_none(sd)


def preparation_sd_of_height(scene, H: float) -> float:
    """The standard deviation of the mean gap between preparations (seeds) that the draw of the grain
    sizes alone makes: ``H`` scales with the grains' total area ``sum d^2``, whose relative standard
    deviation for ``n`` diameters uniform in ``[1 - p, 1 + p]`` is ``sqrt(var(d^2) / n) / <d^2>``, with
    ``<d^2> = 1 + p^2/3`` and ``var(d^2) = 4 p^2/3 + 4 p^4/45``. ``H_mean_time_err`` is the error of the
    time average of one packing; this is the part of the seed-to-seed spread that no time average sees
    (reference cell: 0.19 d against 0.20 d measured between 8 seeds and H_mean_time_err = 0.02)."""
    p, n = scene.grains.polydispersity, max(scene.geometry.n, 1)
    d2 = 1.0 + p * p / 3.0
    var = 4.0 * p * p / 3.0 + 4.0 * p ** 4 / 45.0
    return float(H * math.sqrt(var / n) / d2)


def viscous_wall(scene) -> bool:
    """Plane shear between walls whose top wall follows the viscous pressure law of MODEL.md."""
    return bool(scene.has_top_wall and scene.geometry.walls == "shear" and scene.drive.pressure_control
                and scene.drive.wall == "viscous")


def wall_pressure_estimate(sim, Pw, ts: dict, avg) -> Estimate:
    """The mean of the top wall's pressure ``P_wall`` with the error that its pressure control sets.

    The viscous law ``g_p dH/dt = (P_w - P) L`` (MODEL.md) integrates to ``<P_w> = P + g_p Delta H /
    (L T)`` over the averaging time ``T``: the feedback pins the long-time mean, and the sample
    autocorrelation of ``P_w``, whose negative tail reaches past any window a run can resolve, gives an
    error 7x too large on the reference cell (docs/uncertainty.md). The error is therefore that of
    ``g_p Delta H / (L T)``, ``sqrt(2 var(H)) g_p / (L T)`` for a stationary gap (:func:`storage_term`,
    from the instantaneous gap ``H_raw``). The Lees-Edwards cell's height control, the inertial wall and a
    fixed gap keep the error of the series (``granrheo.stats.estimate``).

    The damping in that error is the one the integrated law realises, :func:`effective_wall_damping`
    (never below ``g_p``): the step's implicit treatment of the wall contacts' dashpots makes the recorded
    wall pressure answer the gap's rate with 1.18 g_p at I = 0.1 and 1.53 g_p at I = 0.01 on the
    reference cell, and the nominal g_p gave errors 1.5x too small at I = 0.01 (docs/accuracy.md).
    """
    sc = sim.scene
    est = estimate(Pw)
    if not viscous_wall(sc) or Pw.size < 2:
        return est
    H = ts["H"][avg]
    t = ts["t"][avg]
    T = float(t[-1] - t[0] + (t[1] - t[0]))
    gp = sc.drive.gp * math.sqrt(sc.kn)            # g_p in units of sqrt(m k_n), m = 1
    g = effective_wall_damping(ts, avg, sc.geometry.L, sc.drive.P)
    g = max(g, gp) if math.isfinite(g) else gp
    _, err = storage_term(g * H, sc.geometry.L, T)
    if not (math.isfinite(err) and est.err > 0):
        return est
    tau = est.tau * (err / est.err) ** 2           # the statistical inefficiency that this error means
    return Estimate(est.mean, float(err), float(tau), float(est.tau_err * (err / est.err) ** 2), est.window,
                    est.n, est.ok)


def effective_wall_damping(ts: dict, avg, L: float, P: float) -> float:
    """The damping ``g`` with which the recorded top-wall pressure answers the rate of the gap, per sampling
    interval ``P_w,k - P = g (H_k - H_{k-1}) / (L dt_k)`` (least squares through the origin, ``H`` the
    instantaneous gap ``H_raw`` at the samples), over the intervals between consecutive averaging samples;
    NaN without ``H_raw`` or with fewer than two such intervals.

    MODEL.md's law has ``g = g_p``. The step (dem/step.py) integrates it with the wall contacts' viscosity
    ``C`` implicitly and their stiffness ``K`` by an exponential relaxation over the step,
    ``(g_p + C) dH/dt = phi (F_y + C dH/dt_old - P L)``, ``phi = (1 - exp(-x)) / x``, ``x = K dt / (g_p + C)``;
    summed over the steps the ``C`` terms telescope except for ``C (1 - phi)``, so the mean pressure that
    the wall records answers the gap's change with ``g = (g_p + C (1 - phi)) / phi`` (``C`` about 50 g_p and
    ``K dt`` about 2 g_p at the defaults: ``g`` up to about 2 g_p, less where fewer grains touch the wall).
    ``C`` and ``K`` change with every contact and are not recorded, so ``g`` is measured: on the reference
    cell 1.181 ± 0.010 g_p at I = 0.1 and 1.528 ± 0.016 g_p at I = 0.01 (mean ± sd over 24 and 11 seeds)."""
    if "H_raw" not in ts:
        return math.nan
    avg = np.asarray(avg, dtype=bool)
    idx = np.flatnonzero(avg)
    idx = idx[idx >= 1]
    idx = idx[avg[idx - 1]]   # both ends in the averaging (the run's and a re-measure's intervals are the same)
    if idx.size < 2:
        return math.nan
    Hr, t = np.asarray(ts["H_raw"], dtype=float), np.asarray(ts["t"], dtype=float)
    u = (Hr[idx] - Hr[idx - 1]) / (L * (t[idx] - t[idx - 1]))
    y = np.asarray(ts["P_wall"], dtype=float)[idx] - P
    den = float(np.sum(u * u))
    return float(np.sum(u * y) / den) if den > 0 else math.nan


#: a quantity whose block means correlate with those of the shear rate at least this much follows the
#: slow shear-rate mode (docs/uncertainty.md): at I = 0.01 nu, Z, M, the fluctuations and the fabric
#: amplitudes (mean |r| 0.6-1.0 over five seeds) scatter between seeds by 1.07-1.32x their errors (16
#: seeds), mu_eff, S, P and mu_wall (mean |r| 0.2-0.47, at most 0.59 in one run) by 1.19-1.30x
SLOW_MODE_CORRELATION = 0.6


def slow_mode_followers(series: dict, info: dict, slow: str = "gamma_dot") -> list[str]:
    """The quantities whose error bars a short series of the slow mode ``slow`` makes unreliable.

    When the shear rate's own error is flagged (its series spans fewer than MIN_TAUS of its correlation
    times, so that its variation between runs can exceed what the run shows), every quantity whose means
    over blocks of half the shear rate's window correlate with the shear rate's at ``|r| >=
    SLOW_MODE_CORRELATION`` moves with that mode and shares its blind spot. ``series``: name -> the
    (projected) series behind each error; ``info``: the ``uncertainty`` entries."""
    g = series.get(slow)
    if g is None or info.get(slow, {}).get("reliable", True):
        return []
    b = max(int(info[slow].get("window", 2)) // 2, 1)
    nb = g.size // b
    if nb < 4:
        return []
    gb = blocks(g, nb)
    if not np.std(gb) > 0:
        return []
    out = []
    for name, x in series.items():
        if name == slow or x is None or x.size != g.size or not info[name]["reliable"]:
            continue
        xb = blocks(x, nb)
        if np.std(xb) > 0 and abs(float(np.corrcoef(gb, xb)[0, 1])) >= SLOW_MODE_CORRELATION:
            out.append(name)
    return out


def pinned_estimate(x, syy, Pw, My, t, L: float, wall: Estimate) -> Estimate:
    """The mean of a central normal stress ``x`` (``sigma_yy``, ``P``, ``sigma_xx``) with the error that
    the momentum balance gives it next to a pressure-controlled wall.

    Per sampling interval ``k`` the balance of the grains between the central window and the top wall
    (:func:`stored_momentum`) splits ``sigma_yy,k = P_w,k + Delta K_y,k / (L dt_k) + r_k``: the wall's
    pressure (whose mean the control pins: ``wall``, :func:`wall_pressure_estimate`), the change of the
    stored momentum (whose sum is ``(K_y(end) - K_y(start)) / L``: error ``storage_term``'s rms) and the
    residual ``r_k`` of a snapshot against an interval mean, which decorrelates within a few samples and
    is anticorrelated by construction (the fluctuation a snapshot holds at the end of one interval is
    still in the wall's mean over the next: lag-1 autocorrelation -0.25 and tau_int 0.08-0.29 on the reference cell at I = 0.1), so its error is not
    floored at the uncorrelated one (``estimate(..., tau_min=None)``).
    ``x = sigma_yy + (x - sigma_yy)`` adds the normal-stress difference, which no wall pins. The error is
    ``sqrt(wall.err^2 + storage_rms^2 + err(r + x - sigma_yy)^2)``, the last from the series
    (``granrheo.stats.estimate``): the slow negative tail that the feedback gives the autocorrelation of
    ``x`` is in the first two terms instead of beyond a window (on the reference cell at I = 0.1 the
    between-seed spread of P is 1.09 of this error and 0.37 of the series' own over 24 seeds,
    docs/accuracy.md)."""
    x, syy, Pw, My, t = (np.asarray(a, dtype=float) for a in (x, syy, Pw, My, t))
    n = min(x.size, Pw.size, My.size, t.size)
    own = estimate(x)
    if n < 3:
        return own
    x, syy, Pw, My, t = x[-n:], syy[-n:], Pw[-n:], My[-n:], t[-n:]
    dt = np.diff(t, prepend=2 * t[0] - t[1])
    dMy = np.diff(My, prepend=My[0])
    rest = estimate(syy - Pw - dMy / (L * dt) + (x - syy), tau_min=None)   # anticorrelated: see the docstring
    T = float(t[-1] - t[0] + dt[0])
    _, rms = storage_term(My, L, T)
    err = math.sqrt(wall.err ** 2 + (rms if math.isfinite(rms) else 0.0) ** 2 + rest.err ** 2)
    if not (math.isfinite(err) and own.err > 0):
        return own
    scale = (err / own.err) ** 2
    return Estimate(own.mean, float(err), float(own.tau * scale), float(own.tau_err * scale), rest.window,
                    own.n, own.ok and rest.ok, own.series)


def product_estimate(own: Estimate, mu: Estimate, P: Estimate) -> Estimate:
    """The central shear stress ``S = mu_eff P`` with the error of that product next to a pressure-controlled
    wall: ``sqrt((P err_mu)^2 + (mu_eff err_P)^2)``, from mu_eff's error (its own series) and the pinned
    error of ``P`` (:func:`pinned_estimate`).

    Per sample ``S`` follows the central pressure at a nearly fixed friction (correlation 0.92 with
    ``sigma_yy`` on the reference cell at I = 0.1), so its series carries the pressure's fast fluctuations
    while the wall pins their long-time mean; the autocorrelation of ``S`` cannot see that pinning (its
    error comes out 1.85x the between-seed spread of 24 seeds, docs/accuracy.md). The friction's projected
    series and the pressure's are nearly uncorrelated (per-sample correlation -0.06 at I = 0.1, +0.13 at
    I = 0.01), and the cross term is left out. ``own`` is the estimate of the S series (its mean, window and
    series are kept)."""
    err = math.hypot(P.mean * mu.err, mu.mean * P.err)
    if not (math.isfinite(err) and own.err > 0):
        return own
    scale = (err / own.err) ** 2
    return Estimate(own.mean, float(err), float(own.tau * scale), float(own.tau_err * scale), own.window,
                    own.n, own.ok and mu.ok and P.ok, own.series)


def stored_momentum(sim) -> tuple[np.ndarray, np.ndarray]:
    """Per averaging sample, the momentum stored between the central window ``[ya, yb]`` and the top
    wall, ``(K_x, K_y)``: ``K_x = sum_i m_i (v_x,i w(y_i) - G(y_i))``, ``K_y = sum_i m_i v_y,i w(y_i)``.

    ``w(y) = clip((y - ya) / (yb - ya), 0, 1)`` is the fraction of the window below a grain and
    ``G(y) = int_ya^y u w' dy`` with ``u`` the mean velocity profile of the averaging. Their rates of
    change are what separate the central stresses from the top wall's (momentum balance of the grains):
    ``dK_x/dt = L (S_wall - S_center)`` and ``dK_y/dt = L (sigma_yy - P_wall)``. For
    ``d/dt sum m v w = sum F w + sum m v v_y w'``: the contact forces inside the window enter the first sum
    with the fraction of their branch vector inside it (the central contact stress), the top wall acts on
    grains with ``w = 1`` only, and the convection ``sum m v v_y w'`` is the central kinetic stress once
    ``G`` takes the mean profile out of it (the summary's kinetic stress is that of the fluctuations
    about the mean profile: ``d/dt sum m G = sum m u v_y w'``).

    Grains count at the centres of their observation slabs. The window is its mean position over the
    samples (with each sample's window, which follows the gap ``H``, ``K`` would change also as the
    window moves, which is no flow of momentum). ``measure.profiles = false`` keeps no y momentum:
    ``K_y = 0``.
    """
    prof = np.asarray(sim.samples.prof)
    slab = np.asarray(sim.samples.slab)
    y0, bw, nb = sim.bins
    yc = y0 + (np.arange(nb) + 0.5) * bw
    ya, yb = float(slab[:, 0].mean()), float(slab[:, 1].mean())
    w = np.clip((yc - ya) / (yb - ya), 0.0, 1.0)
    mass = prof[:, :, O.F_M].sum(axis=0)
    u = np.divide(prof[:, :, O.F_MVX].sum(axis=0), mass, out=np.zeros(nb), where=mass > 0)
    G = np.cumsum(np.where((yc > ya) & (yc < yb), u, 0.0)) * bw / (yb - ya)
    return prof[:, :, O.F_MVX] @ w - prof[:, :, O.F_M] @ G, prof[:, :, O.F_MVY] @ w


def storage_term(M, L: float, T: float) -> tuple[float, float]:
    """``(change, rms)`` of the stored momentum ``M`` (one value per sample, over a time ``T``) as a
    stress: ``(M[-1] - M[0]) / (L T)`` and its expected size for a stationary ``M``,
    ``sqrt(2 var(M)) / (L T)`` (``var(M_end - M_start) = 2 var(M) (1 - rho(T)) <= 2 var(M)``), with the
    sample variance corrected for its bias ``-2 tau_int / N`` from the mean subtracted (the correction
    capped at a factor 2: beyond, the series is too short for its correlation time)."""
    M = np.asarray(M, dtype=float)
    if M.size < 2 or not T > 0:
        return math.nan, math.nan
    est = estimate(M)
    tau = est.tau if math.isfinite(est.tau) else 0.5
    var = float(M.var()) / max(1.0 - 2.0 * tau / M.size, 0.5)
    return float((M[-1] - M[0]) / (L * T)), math.sqrt(2.0 * var) / (L * T)


def momentum_balance(sim, S, syy, ts: dict, avg) -> dict:
    """The central stresses against the top wall's traction and pressure (summary key ``balance``).

    ``S``, ``syy``: the central shear stress and ``sigma_yy`` per averaging sample; ``ts``, ``avg``: the
    time series and the mask of the averaging samples. In a steady state the time averages agree,
    ``S_center = S_wall = mu_wall P_wall`` and ``P_center = sigma_yy = P_wall`` (not the central ``P``,
    which holds ``sigma_xx``), up to the change of the momentum stored between the central window and
    the top wall (``stored_momentum``): ``S_center - S_wall = S_storage = -dK_x / (L T)`` and
    ``P_center - P_wall = P_storage = dK_y / (L T)`` exactly for continuous averages; ``*_residual`` is
    what the storage does not account for (the central stresses are snapshots, one per sample: their
    sampling noise, of the order of ``S_center_err``).

    The slow modes of the velocity profile (the shear rate of the centre against the slip at the
    walls, correlated over strains of order one) store momentum that does not average out like noise:
    the gap's error ``*_gap_err`` is the statistical error of the difference series combined with the
    expected size ``*_storage_rms`` of the storage term (:func:`storage_term`). ``*_gap_sigma`` is
    the gap in those joint errors; ``closes`` is true when both are within ``BALANCE_SIGMAS``.
    ``S_bottom``, ``P_bottom``: the bottom wall's, when the time series holds ``P_bottom``.
    """
    L = sim.scene.geometry.L
    Pw = ts["P_wall"][avg]
    fx = np.where(Pw > 0, ts["mu_wall"][avg] * Pw, 0.0)   # the top wall's traction on the grains
    t = ts["t"][avg]
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    Mx, My = stored_momentum(sim)
    n = min(len(S), len(fx), len(Mx))
    out = {}
    for name, center, wall, M, sign in (("S", S, fx, Mx, -1.0), ("P", syy, Pw, My, 1.0)):
        c, w, g = estimate(center), estimate(wall), estimate(center[-n:] - wall[-n:])
        dM, rms = storage_term(M[-n:], L, T)
        err = math.sqrt(g.err ** 2 + rms ** 2) if math.isfinite(rms) else g.err
        out.update({f"{name}_center": c.mean, f"{name}_center_err": c.err, f"{name}_wall": w.mean,
                    f"{name}_wall_err": w.err, f"{name}_gap": g.mean, f"{name}_gap_err": err,
                    f"{name}_gap_sigma": g.mean / err if err > 0 else math.nan,
                    f"{name}_storage": sign * dM, f"{name}_storage_rms": rms,
                    f"{name}_residual": g.mean - sign * dM})
    if "P_bottom" in ts:
        Pb = ts["P_bottom"][avg]
        fb = np.where(Pb > 0, np.nan_to_num(ts["mu_bottom"][avg]) * Pb, 0.0)
        for name, x in (("S_bottom", fb), ("P_bottom", Pb)):
            e = estimate(x)
            out[name], out[name + "_err"] = e.mean, e.err
    out = {k: float(v) for k, v in out.items()}
    out["closes"] = bool(all(abs(out[f"{q}_gap_sigma"]) <= BALANCE_SIGMAS for q in ("S", "P")))
    out["sigmas"] = BALANCE_SIGMAS
    return out


#: MODEL.md's threshold of intermittency: relative fluctuations of the gap about its trend
INTERMITTENT_FLUCTUATION = 0.01


def detrended_fluctuation(t, H) -> float:
    """The standard deviation of the gap ``H(t)`` about its least-squares line, over its mean (0 with fewer
    than three samples). Intermittency (MODEL.md) is the gap's fluctuation; a steady trend (compaction,
    dilation) is a drift, and would otherwise pass for fluctuations: a monodisperse layer compacting by 6 %
    in the first half of its averaging reads 2.2 % with the trend, 1.37 % about it."""
    t, H = np.asarray(t, float), np.asarray(H, float)
    if H.size < 3 or np.ptp(t) <= 0:
        return 0.0
    slope, icpt = np.polyfit(t - t.mean(), H, 1)
    return float(np.std(H - (icpt + slope * (t - t.mean()))) / max(abs(np.mean(H)), 1e-12))


def window_drift(values, n: int = 4) -> float:
    """Relative change of a transient's window averages (one per unit of strain): ``|mean(last n) -
    mean(the n before)| / |mean(both)|``; NaN with fewer than ``2 n`` finite values.

    A stationarity test of the central I (or of any window quantity) for ``simulation._is_steady``: on
    the reference cell the central I of consecutive windows drifts by 1.4 % (I = 0.23, seed 1, windows 3-6
    against 7-10) to 5 % (seed 2, windows 1-8 against 9-16: the wall slip still growing after 16 strain),
    with a window-to-window scatter of about 1.5 %.
    """
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size < 2 * n:
        return math.nan
    last, before = x[-n:].mean(), x[-2 * n:-n].mean()
    both = 0.5 * (last + before)
    return float(abs(last - before) / abs(both)) if both != 0 else math.nan


def balance_note(bal: dict) -> str:
    """The warning of a momentum balance that does not close ('' when it closes)."""
    if bal.get("closes", True):
        return ""
    parts = [f"{q} {bal[f'{q}_center']:.4g} in the centre against {bal[f'{q}_wall']:.4g} on the top wall "
             f"({bal[f'{q}_gap_sigma']:+.1f} joint sigma; stored momentum {bal[f'{q}_storage']:+.3g})"
             for q in ("S", "P") if abs(bal[f"{q}_gap_sigma"]) > bal["sigmas"]]
    return ("momentum balance does not close: " + "; ".join(parts)
            + " (a drifting velocity profile or an unfinished transient: average longer)")


def profile_blocks(sim) -> int:
    """Block count of the per-slab errors of profiles.npz: blocks of at least 4 tau_int of the total
    solid area of the layer (between 8 and 64 blocks; 1 with fewer than two samples)."""
    prof = np.asarray(sim.samples.prof)
    ns = prof.shape[0]
    if ns < 2:
        return 1
    tau = estimate(prof[:, :, O.F_AREA].sum(axis=1)).tau
    return max(min(blocks_for_tau(ns, tau if math.isfinite(tau) else 0.5), ns), 2)


def fabric_distributions(fab_sum: np.ndarray):
    """p(phi), zeta_N(phi), zeta_T(phi) over ``[0, pi)`` from summed (count, sum N, sum t) per bin.

    Sign of ``zeta_T`` (MODEL.md, the seed paper's convention): ``T`` is positive when it turns the
    grain counterclockwise. The observers sum ``t = F . t_ij`` with ``F`` the force of ``i`` on ``j`` and
    ``t_ij`` the unit normal ``n_ij`` (from ``i`` to ``j``) turned counterclockwise by 90 degrees; that
    force acts on ``j`` at ``-(d_j / 2) n_ij`` and its reaction on ``i`` at ``+(d_i / 2) n_ij``, so both
    torques are ``-(d / 2) t``: a positive ``t`` turns both grains clockwise, and ``T = -t``. With it
    ``mu_contact = int (-zeta_N sin 2phi + zeta_T cos 2phi) dphi`` (:func:`fabric_parts`): a positive
    ``f_T`` is a tangential force that adds to the shear resistance.
    """
    nphi = fab_sum.shape[0]
    dphi = math.pi / nphi
    phi = (np.arange(nphi) + 0.5) * dphi
    count, sN, sT = fab_sum[:, 0], fab_sum[:, 1], -fab_sum[:, 2]
    ctot = max(count.sum(), 1.0)
    Ntot = sN.sum() if sN.sum() != 0 else 1.0
    p = count / ctot / dphi
    zN = sN / Ntot / dphi
    zT = sT / Ntot / dphi
    return phi, p, zN, zT


def fabric_parts(fab_sum: np.ndarray):
    """(mu normal part, mu tangential part, f_T) from the distributions (bin-width corrected).

    With the branch length taken uncorrelated with the forces,
    ``mu_contact = int (-zeta_N sin 2phi + zeta_T cos 2phi) dphi`` (``S = -sigma_xy``, ``T`` in the
    convention of :func:`fabric_distributions`); the bin averages of ``sin 2phi``/``cos 2phi`` are
    ``sinc(dphi)`` times their centre values, which is divided out. ``f_T`` is the least-squares
    amplitude of ``zeta_T / zeta_N = f_T cos 2phi`` weighted by ``zeta_N``.
    """
    phi, p, zN, zT = fabric_distributions(fab_sum)
    dphi = phi[1] - phi[0]
    sinc = math.sin(dphi) / dphi
    muN = -np.sum(zN * np.sin(2 * phi)) * dphi / sinc
    muT = np.sum(zT * np.cos(2 * phi)) * dphi / sinc
    den = np.sum(zN * np.cos(2 * phi) ** 2) * dphi
    fT = np.sum(zT * np.cos(2 * phi)) * dphi / den if den > 0 else math.nan
    return muN, muT, fT


def fabric_scalars(sim, P) -> tuple[dict, dict, dict]:
    """The fabric amplitudes with errors (delta method on the mean distributions and pressures), their
    ``uncertainty`` entries and their projected series."""
    fab = np.asarray(sim.samples.fab)
    out, info = {}, {}
    full = fabric_parts(fab.sum(axis=0))
    # the parts above are normalised by the contact normal force; rescale to the total pressure
    cen = np.asarray(sim.samples.cen)
    slab = np.asarray(sim.samples.slab)
    A = sim.scene.geometry.L * (slab[:, 1] - slab[:, 0])
    Pc = 0.5 * (cen[:, O.C_CXX] + cen[:, O.C_CYY]) / A
    frac = float(np.mean(Pc) / np.mean(P))
    series, projected = {"fab": fab, "Pc": Pc, "P": P}, {}
    for k, name in enumerate(("mu_eff_normal_part", "mu_eff_tangential_part", "f_T")):
        scale = (lambda Pc, P: Pc / P) if k < 2 else (lambda Pc, P: 1.0)
        est = derived(lambda fab, Pc, P, k=k, scale=scale: fabric_parts(fab)[k] * scale(Pc, P), series)
        out[name] = float(full[k] * frac) if k < 2 else float(full[k])
        out[name + "_err"] = float(est.err)
        info[name] = est.info()
        projected[name] = est.series
    # exact branch-weighted split of the contact part (no l-N decorrelation assumed)
    ln = cen[:, O.C_LN].sum()
    if ln > 0:
        out["mu_eff_normal_part_exact"] = float(-cen[:, O.C_LNS2].sum() / ln * frac)
        out["mu_eff_tangential_part_exact"] = float(-cen[:, O.C_LTC2].sum() / ln * frac)
    return out, info, projected


def _profile_fields(p, A):
    """Profile fields from (summed) observation sums ``p[..., F_*]`` over a slab of area ``A``."""
    m = np.where(p[..., O.F_M] > 0, p[..., O.F_M], np.nan)
    c = np.where(p[..., O.F_COUNT] > 0, p[..., O.F_COUNT], np.nan)
    sxx = (p[..., O.F_CXX] + p[..., O.F_KXX]) / A
    syy = (p[..., O.F_CYY] + p[..., O.F_KYY]) / A
    sxy = (0.5 * (p[..., O.F_CXY] + p[..., O.F_CYX]) + p[..., O.F_KXY]) / A
    P = 0.5 * (sxx + syy)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "nu": p[..., O.F_AREA] / A,
            "rho": p[..., O.F_M] / A,
            "u": p[..., O.F_MVX] / m,
            "v": p[..., O.F_MVY] / m,
            "omega": p[..., O.F_W] / c,
            "sigma_xx": sxx, "sigma_yy": syy, "sigma_xy": sxy,
            "sigma_xx_kinetic": p[..., O.F_KXX] / A, "sigma_yy_kinetic": p[..., O.F_KYY] / A,
            "sigma_xy_kinetic": p[..., O.F_KXY] / A,
            "P": P, "S": -sxy, "mu": -sxy / P,
            "dv": np.sqrt((p[..., O.F_KXX] + p[..., O.F_KYY]) / m),
            "dw": np.sqrt(p[..., O.F_DW2] / c),
            "Z": p[..., O.F_Z] / c, "Z_sliding": p[..., O.F_ZS] / c,
            "number_density": p[..., O.F_COUNT] / A,
        }


def _with_errors(out, prefix, mean, per, nbk, keep):
    for k, v in mean.items():
        out[prefix + k] = v[keep]
        with warnings.catch_warnings():  # slabs with fewer than two filled blocks get NaN errors
            warnings.simplefilter("ignore", RuntimeWarning)
            out[prefix + k + "_err"] = (np.nanstd(per[k], axis=0, ddof=1) / math.sqrt(nbk))[keep] \
                if per is not None else np.full(int(keep.sum()), np.nan)


def _local_rate(out, prefix):
    y, u = out[prefix + "y"], out[prefix + "u"]
    gd = np.gradient(u, y) if y.size > 2 else np.full(y.size, np.nan)
    out[prefix + "gamma_dot"] = gd
    with np.errstate(invalid="ignore", divide="ignore"):
        out[prefix + "I"] = np.abs(gd) * np.sqrt(1.0 / out[prefix + "P"])


def profile_arrays(sim) -> dict:
    """Time-averaged profiles across the layer with block errors (profiles.npz).

    Two estimates from the same observation slabs (``bin_factor`` of them per
    profile slab; all observed quantities are additive sums):

    * slab averages over ``measure.bin_width`` (``y``, ``u``, ``nu``, ...):
      grain quantities by centre, solid fraction by exact disk/slab area,
      contact stress by the fraction of each branch vector inside the slab,
      so that the slab stress is the mean of the stress across the planes of
      the slab (exact momentum balance, up to the kinetic part assigned by centre);
    * coarse-grained fields (``cg_y``, ``cg_u``, ``cg_nu``, ``cg_rho``, ...): the
      same sums convolved with a Gaussian of standard deviation
      ``measure.cg_width``, evaluated at the observation-slab centres; smooth,
      and their stress still balances the weight of the layer above
      (tested), since the convolution commutes with d/dy.

    ``gamma_dot`` and ``I`` are the local shear rate (centred differences of u)
    and inertial number ``|gamma_dot| sqrt(1/P)`` (m = 1).
    """
    prof = np.asarray(sim.samples.prof)
    y0, bwf, nbf = sim.bins
    k = sim.state.bin_factor
    L = sim.scene.geometry.L
    ns = prof.shape[0]
    nbk = profile_blocks(sim)
    # slab profiles: sum the observation slabs k at a time
    nb = -(-nbf // k)
    pad = nb * k - nbf
    coarse = np.pad(prof, ((0, 0), (0, pad), (0, 0))).reshape(ns, nb, k, O.NF).sum(axis=2)
    bw = bwf * k
    yc = y0 + (np.arange(nb) + 0.5) * bw
    keep = coarse[:, :, O.F_AREA].sum(axis=0) > 0
    top = _lees_edwards_top(sim)
    if top is not None:   # whole slabs inside the cell only (the slabs above hold only the images' area)
        keep &= yc + 0.5 * bw <= top + 1e-9
    cb = blocks(coarse, nbk) if nbk >= 2 else None
    out = {"y": yc[keep]}
    _with_errors(out, "", _profile_fields(coarse.mean(axis=0), L * bw),
                 _profile_fields(cb, L * bw) if cb is not None else None, nbk, keep)
    _local_rate(out, "")
    out["bin_width"] = np.array(bw)
    # coarse-grained profiles
    w = sim.scene.measure.cg_width
    if w > 0:
        yf = y0 + (np.arange(nbf) + 0.5) * bwf
        Wk = np.exp(-0.5 * ((yf[:, None] - yf[None, :]) / w) ** 2) / (math.sqrt(2 * math.pi) * w)
        mean_f = np.einsum("eb,bf->ef", Wk, prof.mean(axis=0))
        per_f = np.einsum("eb,qbf->qef", Wk, blocks(prof, nbk)) if nbk >= 2 else None
        mass = prof[:, :, O.F_M].sum(axis=0)
        filled = np.flatnonzero(mass > 0)
        keep_f = np.zeros(nbf, bool)
        if filled.size:
            keep_f[max(filled[0] - int(2 * w / bwf), 0): filled[-1] + int(2 * w / bwf) + 1] = True
        if top is not None:   # where the kernel (2 widths) lies inside the cell: it does not wrap
            keep_f &= (yf >= 2 * w) & (yf <= top - 2 * w)
        out["cg_y"] = yf[keep_f]
        _with_errors(out, "cg_", _profile_fields(mean_f, L),
                     _profile_fields(per_f, L) if per_f is not None else None, nbk, keep_f)
        _local_rate(out, "cg_")
        out["cg_width"] = np.array(w)
    return out


def _lees_edwards_top(sim):
    """The lowest cell height of the averaging in a Lees-Edwards cell (None otherwise): the profiles
    stop there. The observation slabs reach above the cell (room for its height to change); above its
    height they hold no grain centres, only the area of the periodic images."""
    if not sim.scene.lees_edwards:
        return None
    ts = time_series(sim)
    avg = ts["phase"] == 2
    H = ts["H_raw"][avg] if "H_raw" in ts else ts["H"][avg]
    return float(H.min()) if H.size else float(sim.H)


def summarize(sim) -> dict:
    """summary.json content (CONTRACT.md): averages with errors plus run metadata."""
    sc, s, st = sim.scene, sim.sys, sim.state
    out = {}
    if len(sim.samples.cen) >= 2 and (sc.has_top_wall or sc.lees_edwards):
        out.update(central_averages(sim))
    ts = time_series(sim)
    steps = s.steps
    wall = sim.wall_time
    avg = ts.get("phase", np.zeros(0)) == 2
    # MODEL.md's intermittency: fluctuations of the gap above 1 % of it, about its trend (a layer that
    # compacts during the averaging is drifting, not intermittent)
    intermittent = bool(out.get("H_relative_fluctuation_detrended", 0.0) > INTERMITTENT_FLUCTUATION)
    # plane shear whose centre barely shears (a crystallised or jammed block sliding at the walls):
    # its central I and mu_eff are not those of a uniform flow
    localised = False
    notes = [st.stop_reason] if st.stop_reason else []
    if sc.geometry.walls == "shear" and sc.geometry.gravity == 0.0 and "gamma_dot" in out:
        nominal = st.V / max(sim.H, 1e-9)
        gd = out["gamma_dot"]
        if nominal > 0 and not (math.isfinite(gd) and gd > 0.2 * nominal):
            localised = True
            notes.append(f"shear localised at the walls: central shear rate {gd:.3g} < 0.2 V/H = "
                         f"{0.2 * nominal:.3g}; I and mu_eff are not those of a uniform flow")
    threads = int(s.features.threads)
    if threads != sc.run.threads:   # a sweep gave the point an idle core (granrheo.sweep, handover)
        notes.append(f"the run went on with {threads} threads from a checkpoint (run.threads = {sc.run.threads}): "
                     "the same physics, not the same trajectory to the last digit")
    bal = out.get("balance")
    if bal and balance_note(bal):
        notes.append(balance_note(bal))
    if out.get("errors_unreliable"):
        notes.append(f"error bars likely low (series shorter than {MIN_TAUS:g} correlation times, or moving "
                     f"with the slow shear-rate mode; average longer or run replicas): "
                     f"{', '.join(out['errors_unreliable'])}")
    out.update({
        "n": int(s.n), "L": float(sc.geometry.L),
        "H_mean": out.get("H_mean", float(np.mean(ts["H"][avg])) if avg.any() else float(sim.H)),
        "strain_averaged": float(out.get("gamma_dot", st.gd_est) * (ts["t"][avg][-1] - ts["t"][avg][0]
                                 + (ts["t"][avg][1] - ts["t"][avg][0])) if avg.sum() > 1 else 0.0),
        "strain_averaged_nominal": float(st.strain_avg),
        "strain_transient": float(st.strain_tr),
        # steady: the transient's tests passed (simulation._is_steady) and the momentum balance closes
        "steady": bool(st.steady) and bool(bal is None or bal["closes"]),
        "steady_transient": bool(st.steady),
        "intermittent": intermittent, "localised": localised,
        "steps": int(steps), "time": float(s.time), "dt": float(sc.dt), "tau_c": float(sc.tau_c),
        "wall_time_s": float(wall),
        "particle_steps_per_s": float(steps * s.n / wall) if wall > 0 else 0.0,
        "V": imposed_velocity(sim, ts, avg), "I_target": float(sc.drive.I),
        "neighbour_rebuilds": int(s.ic[K.I_NREB]),
        "scene": sc.to_dict(), "seed": int(sc.run.seed), "version": __version__,
        "notes": "; ".join(notes),
    })
    return out


def imposed_velocity(sim, ts: dict, avg) -> float:
    """The summary's ``V``: the velocity that the run imposed on its top boundary.

    Walled cells: the top wall's velocity (``state.V``). The pressure-controlled Lees-Edwards cell keeps its
    shear rate ``gamma_dot = V / Ly`` exact, so the image one period up moves at ``gamma_dot Ly(t)`` as the
    height changes (``step``: ``S_V`` follows ``S_YW``): ``V`` is the time mean of that image velocity over
    the averaging samples, ``(S_V / S_YW) <H_raw>``, not the velocity of the prepared height. A run measured
    from frames (``granrheo.interop.measure``) has no ``sys.sc`` and sets ``state.V`` to the mean image
    velocity of its frames itself.
    """
    sc, st = sim.scene, sim.state
    s = getattr(sim, "sys", None)
    if not sc.lees_edwards or getattr(s, "sc", None) is None or not avg.any():
        return float(st.V)
    Ly = float(s.sc[K.S_YW])
    H = ts["H_raw"][avg] if "H_raw" in ts else ts["H"][avg]
    return float(s.sc[K.S_V] / Ly * np.mean(H)) if Ly > 0 else float(st.V)


def write_outputs(sim, summary: dict):
    out = sim.out
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary)
    ts = time_series(sim)
    save_npz(out / "timeseries.npz", **ts)
    if sim.samples.prof and sim.scene.measure.profiles:
        save_npz(out / "profiles.npz", **profile_arrays(sim))
    if sim.samples.fab:
        fab = np.asarray(sim.samples.fab)
        phi, p, zN, zT = fabric_distributions(fab.sum(axis=0))
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(zN > 0, zT / zN, np.nan)
        save_npz(out / "fabric.npz", phi=phi, p=p, zeta_N=zN, zeta_T=zT, zeta_T_over_zeta_N=ratio,
                 f_T=np.array(summary.get("f_T", np.nan)))
    if sim.scene.measure.vtu:
        write_vtu(out / "particles.vtu", sim.sys)


def write_vtu(path, system):
    """The last configuration (flowing and wall grains) as a ParaView-readable point cloud."""
    import meshio

    N = system.N
    pts = np.zeros((N, 3))
    pts[:, :2] = system.pos
    kind = np.zeros(N, dtype=np.int32)
    kind[system.n: system.n + system.nb] = 1
    kind[system.n + system.nb:] = 2
    vel = np.zeros((N, 3))
    vel[:, :2] = system.vel  # wall grains carry their rigid velocity (set in the step)
    mesh = meshio.Mesh(pts, [("vertex", np.arange(N).reshape(-1, 1))],
                       point_data={"radius": system.rad.copy(), "velocity": vel,
                                   "omega": system.omega.copy(), "kind": kind})
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(suffix=".vtu", dir=path.parent)
    os.close(fd)
    try:
        meshio.write(tmp, mesh, binary=True)
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
