"""Figures of ``granrheo fit``: data with error bars and the fitted laws, PNG and PDF.

:func:`make_figures` writes into ``SWEEPDIR/figures/``:

* ``dilatancy_friction``: ``nu(I)`` and ``mu_eff(I)`` with the fits (solid
  over the range fitted, dashed outside it; the dense range shaded);
* ``bagnold_pressure``: ``P / (m gamma_dot^2)`` against ``nu_max - nu`` on log
  axes, with ``a^2 / (nu_max - nu)^2``;
* ``mu_eff_nu``: ``mu_eff(nu)`` with ``b (nu* - nu) / a`` and the saturating
  law mapped through ``nu(I)``;
* ``coordination``: ``Z(I)`` with ``Z_max - c I^gamma`` and ``M(I) = Z_s / Z``;
* ``fluctuations``: ``dv/(gamma_dot d)`` and ``dw/gamma_dot`` on log axes with
  the power laws;
* ``fabric_polar``: ``p(phi)``, ``zeta_N(phi)`` (polar) and ``zeta_T(phi)`` at
  the lowest and highest ``I`` with a ``fabric.npz``;
* ``energy_fluctuations``: ``dE/E`` against ``I``;
* ``goodness_of_fit``: normalised residuals ``(y - f)/sigma`` of every fit
  against ``I``, with ``chi2/dof``.

Points left out of the law fits (non-steady, intermittent) are drawn as open
symbols. A figure whose data are absent is skipped and the reason returned.
Matplotlib is used through its object-oriented API (``Figure`` + Agg
canvas), so no global backend is set.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..report import value_with_error

FIG_DIR = "figures"
_BLUE, _RED, _GREEN, _GREY = "#1f77b4", "#d62728", "#2ca02c", "0.4"


def _col(points, key):
    out = []
    for p in points:
        v = p.get(key)
        out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan)
    return np.array(out)


def _err(points, key):
    e = _col(points, key + "_err")
    return np.where(np.isfinite(e), e, 0.0)


def _has(points, key, n=1):
    return int(np.sum(np.isfinite(_col(points, key)))) >= n


def _save(fig: Figure, folder: Path, name: str) -> list[Path]:
    """The figure as PNG (150 dpi) and PDF. The layout is computed once, for the PNG, and kept for the
    PDF (``set_layout_engine("none")`` after the first save): the constrained layout positions the axes
    in figure coordinates from the text sizes in points, the same at both resolutions, and computing it
    once more for the PDF would add half of a figure's cost."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        path = folder / f"{name}.{ext}"
        tmp = folder / f".{name}.tmp.{ext}"
        fig.savefig(tmp, dpi=150 if ext == "png" else None, format=ext)
        fig.set_layout_engine("none")
        tmp.replace(path)
        paths.append(path)
    return paths


def _errorbars(ax, x, y, yerr, used, *, xerr=None, color=_BLUE, label=None, marker="o"):
    """Used points filled, excluded points open."""
    ok = np.isfinite(x) & np.isfinite(y)
    for sel, filled, lab in ((ok & used, True, label), (ok & ~used, False,
                                                         "left out (unsteady)" if np.any(ok & ~used) else None)):
        if not np.any(sel):
            continue
        ax.errorbar(x[sel], y[sel], yerr=yerr[sel], xerr=None if xerr is None else xerr[sel],
                    fmt=marker, ms=5, capsize=2.5, lw=1, color=color,
                    mfc=color if filled else "white", label=lab, zorder=3)


def _fit_curve(ax, fit, x_lo, x_hi, *, color, label, log=True):
    """The fitted law: solid over its range, dashed when extrapolated."""
    lo, hi = fit.I_range
    grid = np.geomspace(x_lo, x_hi, 300) if log else np.linspace(x_lo, x_hi, 300)
    inside = (grid >= lo) & (grid <= hi)
    y = fit.predict(grid)
    ax.plot(grid[inside], y[inside], "-", color=color, lw=1.6, label=label, zorder=2)
    for sel in (grid <= lo, grid >= hi):
        if np.sum(sel) > 1:
            ax.plot(grid[sel], y[sel], "--", color=color, lw=1.0, zorder=2)


def _xlims(I):
    I = I[np.isfinite(I) & (I > 0)]
    return I.min() / 1.5, I.max() * 1.5


def _fmt(v, e):
    return value_with_error(v, e, digits=4)


def _fig_dilatancy_friction(result, points, used):
    I = _col(points, "I")
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axs = fig.subplots(1, 2)
    x_lo, x_hi = 0.0, 1.08 * np.nanmax(I)
    # nu(I)
    ax = axs[0]
    dil = result.fits["dilatancy"]
    ax.axvspan(dil.I_range[0], dil.I_range[1], color=_BLUE, alpha=0.07, lw=0, label="dense range (fitted)")
    _errorbars(ax, I, _col(points, "nu"), _err(points, "nu"), used, label="DEM")
    _fit_curve(ax, dil, x_lo, x_hi, color=_BLUE, log=False,
               label=(f"$\\nu_{{max}} - aI$: $\\nu_{{max}}$ = {_fmt(dil['nu_max'], dil.err('nu_max'))}, "
                      f"a = {_fmt(dil['a'], dil.err('a'))}\n$\\chi^2$/dof = {dil.reduced_chi2:.2f}"))
    ax.set_xlim(x_lo, x_hi)
    ax.set_xlabel("inertial number $I = \\dot\\gamma\\sqrt{m/P}$")
    ax.set_ylabel("solid fraction $\\nu$")
    ax.set_title("dilatancy law")
    ax.legend(fontsize=8, loc="lower left")
    # mu(I)
    ax = axs[1]
    if "friction_linear" in result.fits:
        fl = result.fits["friction_linear"]
        ax.axvspan(fl.I_range[0], fl.I_range[1], color=_RED, alpha=0.07, lw=0, label="dense range (fitted)")
    _errorbars(ax, I, _col(points, "mu_eff"), _err(points, "mu_eff"), used, color=_RED, label="DEM")
    if "friction_linear" in result.fits:
        fl = result.fits["friction_linear"]
        _fit_curve(ax, fl, x_lo, x_hi, color=_RED, log=False,
                   label=(f"$\\mu_{{min}} + bI$: $\\mu_{{min}}$ = {_fmt(fl['mu_min'], fl.err('mu_min'))}, "
                          f"b = {_fmt(fl['b'], fl.err('b'))}\n$\\chi^2$/dof = {fl.reduced_chi2:.2f}"))
    if "friction_saturating" in result.fits:
        fs = result.fits["friction_saturating"]
        _fit_curve(ax, fs, x_lo, x_hi, color="k", log=False,
                   label=(f"saturating: $\\mu_s$ = {_fmt(fs['mu_s'], fs.err('mu_s'))}, "
                          f"$\\mu_2$ = {_fmt(fs['mu_2'], fs.err('mu_2'))},\n"
                          f"$I_0$ = {_fmt(fs['I_0'], fs.err('I_0'))}; $\\chi^2$/dof = {fs.reduced_chi2:.2f}"))
    if result.comparison:
        c = result.comparison
        ax.text(0.98, 0.03, f"preferred: {c['preferred']} ($\\Delta$BIC = {c['delta_bic']:.1f}, {c['evidence']})",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=8)
    ax.set_xlim(x_lo, x_hi)
    ax.set_xlabel("inertial number $I = \\dot\\gamma\\sqrt{m/P}$")
    ax.set_ylabel("effective friction $\\mu_{eff} = S/P$")
    ax.set_title("friction law")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def _fig_bagnold_pressure(result, points, used):
    dil = result.fits["dilatancy"]
    nu_max, a = dil["nu_max"], dil["a"]
    nu, nu_e = _col(points, "nu"), _err(points, "nu")
    P, P_e = _col(points, "P"), _err(points, "P")
    gd, gd_e = _col(points, "gamma_dot"), _err(points, "gamma_dot")
    x = nu_max - nu
    y = P / gd**2
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.sum(ok) < 2:
        return None, "bagnold_pressure skipped: fewer than 2 points with P, gamma_dot, nu below nu_max"
    rel = np.sqrt((P_e / P) ** 2 + (2 * gd_e / gd) ** 2)
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.subplots()
    _errorbars(ax, np.where(ok, x, np.nan), y, rel * y, used, xerr=nu_e, label="DEM")
    g = np.geomspace(x[ok].min() / 1.5, x[ok].max() * 1.5, 200)
    ax.plot(g, a**2 / g**2, "-", color="k", lw=1.5,
            label=f"$a^2/(\\nu_{{max}}-\\nu)^2$, a = {_fmt(a, dil.err('a'))}, $\\nu_{{max}}$ = {nu_max:.4f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$\\nu_{max} - \\nu$")
    ax.set_ylabel("$P / (m\\dot\\gamma^2)$")
    ax.set_title("Bagnold scaling of the pressure")
    ax.legend(fontsize=8)
    note = None
    if np.sum(ok) < np.sum(np.isfinite(x) & np.isfinite(y)):
        note = "bagnold_pressure: points with nu >= nu_max not shown (log axes)"
    return fig, note


def _fig_mu_nu(result, points, used):
    dil = result.fits["dilatancy"]
    nu, nu_e = _col(points, "nu"), _err(points, "nu")
    mu, mu_e = _col(points, "mu_eff"), _err(points, "mu_eff")
    if np.sum(np.isfinite(nu) & np.isfinite(mu)) < 2:
        return None, "mu_eff_nu skipped: fewer than 2 points with nu and mu_eff"
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.subplots()
    _errorbars(ax, nu, mu, mu_e, used, xerr=nu_e, color=_RED, label="DEM")
    ok = np.isfinite(nu)
    g = np.linspace(nu[ok].min() - 0.01, min(nu[ok].max() + 0.01, dil["nu_max"]), 200)
    if "friction_linear" in result.fits:
        fl = result.fits["friction_linear"]
        a, b, mu_min, nu_max = dil["a"], fl["b"], fl["mu_min"], dil["nu_max"]
        nu_star = nu_max + a * mu_min / b
        lo = nu_max - a * min(dil.I_range[1], fl.I_range[1])  # nu at the end of the dense range
        hi = nu_max - a * max(dil.I_range[0], fl.I_range[0])
        inside = (g >= lo) & (g <= hi)
        ax.plot(g[inside], b * (nu_star - g[inside]) / a, "-", color=_RED, lw=1.5,
                label=f"Bagnold: $b(\\nu^* - \\nu)/a$, $\\nu^*$ = {nu_star:.4f}")
        for sel in (g <= lo, g >= hi):
            if np.sum(sel) > 1:
                ax.plot(g[sel], b * (nu_star - g[sel]) / a, "--", color=_RED, lw=1.0)
    if "friction_saturating" in result.fits:
        fs = result.fits["friction_saturating"]
        Ig = np.clip((dil["nu_max"] - g) / dil["a"], 1e-12, None)
        ax.plot(g, fs.predict(Ig), "--", color="k", lw=1.2, label="saturating $\\mu(I)$ with $I = (\\nu_{max}-\\nu)/a$")
    ax.set_xlabel("solid fraction $\\nu$")
    ax.set_ylabel("effective friction $\\mu_{eff}$")
    ax.set_title("friction against solid fraction")
    ax.legend(fontsize=8)
    return fig, None


def _fig_coordination(result, points, used):
    I = _col(points, "I")
    Z = _col(points, "Z")
    M = _col(points, "M")
    M_e = _err(points, "M")
    if not np.any(np.isfinite(M)):
        Zs = _col(points, "Z_sliding")
        M = Zs / Z
        M_e = np.zeros_like(M)
    if not (np.any(np.isfinite(Z)) or np.any(np.isfinite(M))):
        return None, "coordination skipped: no Z or M in the summaries"
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axs = fig.subplots(1, 2)
    x_lo, x_hi = _xlims(I)
    ax = axs[0]
    _errorbars(ax, I, Z, _err(points, "Z"), used, label="DEM")
    if "coordination" in result.fits:
        f = result.fits["coordination"]
        _fit_curve(ax, f, x_lo, x_hi, color=_BLUE,
                   label=(f"$Z_{{max}} - cI^\\gamma$: $Z_{{max}}$ = {_fmt(f['Z_max'], f.err('Z_max'))},\n"
                          f"c = {_fmt(f['c'], f.err('c'))}, $\\gamma$ = {_fmt(f['gamma'], f.err('gamma'))}; "
                          f"$\\chi^2$/dof = {f.reduced_chi2:.2f}"))
    ax.set_xscale("log")
    ax.set_xlabel("inertial number $I$")
    ax.set_ylabel("coordination number $Z$ (contacts per grain)")
    ax.set_title("coordination")
    ax.legend(fontsize=8, loc="lower left")
    ax = axs[1]
    if np.any(np.isfinite(M)):
        _errorbars(ax, I, M, M_e, used, color=_GREEN, label="DEM")
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xscale("log")
    ax.set_xlabel("inertial number $I$")
    ax.set_ylabel("friction mobilisation $M = Z_s / Z$")
    ax.set_title("sliding contacts")
    return fig, None


def _fig_fluctuations(result, points, used):
    I = _col(points, "I")
    keys = [("dv_over_gamma_dot_d", "$\\delta v / (\\dot\\gamma d)$", "\\alpha", _BLUE),
            ("dw_over_gamma_dot", "$\\delta\\omega / \\dot\\gamma$", "\\beta", _RED)]
    keys = [k for k in keys if _has(points, k[0])]
    if not keys:
        return None, "fluctuations skipped: no dv_over_gamma_dot_d or dw_over_gamma_dot in the summaries"
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.subplots()
    x_lo, x_hi = _xlims(I)
    for key, label, expo, color in keys:
        y = _col(points, key)
        _errorbars(ax, I, np.where(y > 0, y, np.nan), _err(points, key), used, color=color, label=label)
        if key in result.fits:
            f = result.fits[key]
            _fit_curve(ax, f, x_lo, x_hi, color=color,
                       label=f"$A I^{{-{expo}}}$: ${expo}$ = {_fmt(f['exponent'], f.err('exponent'))}, "
                             f"$\\chi^2$/dof = {f.reduced_chi2:.2f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("inertial number $I$")
    ax.set_ylabel("velocity fluctuations (dimensionless)")
    ax.set_title("fluctuations")
    ax.legend(fontsize=8)
    return fig, None


def _load_fabric(sweep_dir: Path, p: dict):
    rd = p.get("run_dir")
    if not rd:
        return None
    path = sweep_dir / str(rd) / "fabric.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            d = {k: np.asarray(z[k], dtype=float) for k in ("phi", "p", "zeta_N", "zeta_T") if k in z.files}
    except (OSError, ValueError):
        return None
    return d if "phi" in d and "p" in d else None


def _fig_fabric(result, points, used, sweep_dir: Path):
    have = [(p, f) for p, f in ((p, _load_fabric(sweep_dir, p)) for p in points) if f is not None]
    if not have:
        return None, "fabric_polar skipped: no fabric.npz in the point folders"
    steady = [(p, f) for (p, f) in have if p.get("steady") is not False and p.get("intermittent") is not True]
    pool = steady or have
    pool.sort(key=lambda t: float(t[0]["I"]))
    pick = [pool[0]] if len(pool) == 1 else [pool[0], pool[-1]]
    fig = Figure(figsize=(13, 4.4), layout="constrained")
    ax_p = fig.add_subplot(1, 3, 1, projection="polar")
    ax_n = fig.add_subplot(1, 3, 2, projection="polar")
    ax_t = fig.add_subplot(1, 3, 3)
    for (p, f), color in zip(pick, (_BLUE, _RED)):
        phi = f["phi"]
        full = np.concatenate([phi, phi + np.pi, phi[:1] + 2 * np.pi])  # p(phi + pi) = p(phi), closed
        lab = f"I = {float(p['I']):.3g}"
        ax_p.plot(full, np.concatenate([f["p"], f["p"], f["p"][:1]]), color=color, lw=1.5, label=lab)
        if "zeta_N" in f:
            zn = f["zeta_N"]
            ax_n.plot(full, np.concatenate([zn, zn, zn[:1]]), color=color, lw=1.5, label=lab)
        if "zeta_T" in f:
            ax_t.plot(phi / np.pi, f["zeta_T"], "-o", ms=3, color=color, lw=1.2, label=lab)
    for ax in (ax_p, ax_n):
        ax.set_rlabel_position(100)
        ax.yaxis.set_major_locator(MaxNLocator(3))
        ax.tick_params(axis="y", labelsize=7)
    ax_p.set_title("contact density $p(\\varphi)$", pad=14)
    ax_n.set_title("normal forces $\\zeta_N(\\varphi) = p\\langle N\\rangle_\\varphi/\\langle N\\rangle$", pad=14)
    ax_p.legend(fontsize=8, loc="lower left", bbox_to_anchor=(-0.15, -0.12))
    ax_t.axhline(0, color=_GREY, lw=0.8)
    ax_t.set_xlabel("contact orientation $\\varphi / \\pi$")
    ax_t.set_ylabel("$\\zeta_T(\\varphi) = p\\langle T\\rangle_\\varphi/\\langle N\\rangle$")
    ax_t.set_title("tangential forces")
    ax_t.set_xlim(0, 1)
    if ax_t.lines:
        ax_t.legend(fontsize=8)
    fig.suptitle("fabric at low and high $I$ ($\\varphi$ from the flow direction $x$)")
    note = None if len(pick) == 2 else "fabric_polar: only one point with a fabric.npz"
    return fig, note


def _fig_energy(result, points, used):
    if not _has(points, "dE_over_E"):
        return None, "energy_fluctuations skipped: no dE_over_E in the summaries"
    I = _col(points, "I")
    y = _col(points, "dE_over_E")
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.subplots()
    _errorbars(ax, I, np.where(y > 0, y, np.nan), _err(points, "dE_over_E"), used, color=_GREEN, label="DEM")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("inertial number $I$")
    ax.set_ylabel("kinetic energy fluctuations $\\delta E / \\langle E\\rangle$")
    ax.set_title("kinetic energy fluctuations")
    ax.legend(fontsize=8)
    return fig, None


_GOF_LABELS = {
    "dilatancy": "$\\nu$: linear",
    "friction_linear": "$\\mu_{eff}$: linear (dense range)",
    "friction_linear_full_range": "$\\mu_{eff}$: linear (all points)",
    "friction_saturating": "$\\mu_{eff}$: saturating",
    "coordination": "$Z$: $Z_{max} - cI^\\gamma$",
    "dv_over_gamma_dot_d": "$\\delta v/(\\dot\\gamma d)$: power law",
    "dw_over_gamma_dot": "$\\delta\\omega/\\dot\\gamma$: power law",
}


def _fig_gof(result, points, used):
    names = [n for n in _GOF_LABELS if n in result.fits]
    fig = Figure(figsize=(7, 1.55 * len(names) + 0.8), layout="constrained")
    axs = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    for ax, name in zip(axs, names):
        f = result.fits[name]
        r = f.normalized_residuals()
        ax.axhspan(-1, 1, color="0.85", lw=0)
        ax.axhspan(-2, 2, color="0.93", lw=0, zorder=0)
        ax.axhline(0, color=_GREY, lw=0.8)
        ax.plot(f.x, r, "o", ms=4, color=_BLUE)
        lim = max(3.0, float(np.nanmax(np.abs(r))) * 1.15) if r.size else 3.0
        ax.set_ylim(-lim, lim)
        p = f.p_value
        ax.text(0.01, 0.95, f"{_GOF_LABELS[name]}:  $\\chi^2$/dof = {f.chi2:.1f}/{f.dof} = {f.reduced_chi2:.2f}"
                + (f", p = {p:.2g}" if np.isfinite(p) else ""),
                transform=ax.transAxes, va="top", fontsize=8)
        ax.set_ylabel("$(y - f)/\\sigma$")
    axs[-1].set_xscale("log")
    axs[-1].set_xlabel("inertial number $I$")
    fig.suptitle("goodness of fit: normalised residuals (bands: 1 and 2 $\\sigma$)")
    return fig


def make_figures(result, sweep_dir: str | Path, folder: str | Path | None = None) -> tuple[list[Path], list[str]]:
    """Write every figure (PNG and PDF) into ``folder`` (default ``SWEEPDIR/figures``).

    ``result`` is a :class:`granrheo.fit.calibrate.FitResult`. Returns the
    paths written and notes on the figures skipped.
    """
    sweep_dir = Path(sweep_dir)
    folder = sweep_dir / FIG_DIR if folder is None else Path(folder)
    points = result.points
    used = np.asarray(result.used, dtype=bool)
    paths: list[Path] = []
    notes: list[str] = []
    makers = [
        ("dilatancy_friction", lambda: (_fig_dilatancy_friction(result, points, used), None)),
        ("bagnold_pressure", lambda: _fig_bagnold_pressure(result, points, used)),
        ("mu_eff_nu", lambda: _fig_mu_nu(result, points, used)),
        ("coordination", lambda: _fig_coordination(result, points, used)),
        ("fluctuations", lambda: _fig_fluctuations(result, points, used)),
        ("fabric_polar", lambda: _fig_fabric(result, points, used, sweep_dir)),
        ("energy_fluctuations", lambda: _fig_energy(result, points, used)),
        ("goodness_of_fit", lambda: (_fig_gof(result, points, used), None)),
    ]
    for name, make in makers:
        fig, note = make()
        if note:
            notes.append(note)
        if fig is not None:
            paths.extend(_save(fig, folder, name))
    return paths, notes
