"""DEM profiles against the continuum prediction of the calibrated law.

``compare_runs(dem_run, continuum_run)`` puts both on the same coordinates and
measures how well local mu(I) predicts the DEM flow; ``continuum_case_for``
builds the continuum case from the DEM run's own scene and measurements, so
that no number is copied by hand.

Coordinates. The DEM's ``y = 0`` is the line of the bottom wall grains'
centres; the continuum's ``y = 0`` is its no-slip base. The base of the
continuum is put on the top of the DEM's bottom wall row (``y_b`` = mean
radius of the bottom wall grains), a top wall on the bottom of the DEM's top
row (``H - r_top``), and the free surface of an incline where the continuum
layer holds the DEM's mass per length: ``depth = (M / L) / (rho_s nu(I(tan
theta)))`` with ``M`` the flowing mass and ``nu`` the calibrated dilatancy law.

Wall slip. Rough DEM walls of glued grains let the first layer of grains slip
(a few tenths of the wall speed at the top wall of plane shear); local mu(I)
has no slip. The comparison therefore uses the *slip-corrected* continuum
flow: the continuum is solved with the velocity difference the DEM grains see
across the flowing layer (``V_eff`` = DEM ``u`` next to the top wall minus
that next to the base, for plane shear) and shifted by the DEM's base
velocity ``u_b`` (Galilean invariance of the layer equations). The raw
no-slip errors are reported beside it (``errors_no_slip``).

Zones. The local law is expected to hold where the DEM's local stress ratio
is in the flowing range of the law (``mu_s < mu < mu_2``), the local ``I``
is inside the fitted ``I`` range (up to a factor 1.5 beyond its ends), the
solid fraction is dense (``nu > 0.5``) and the point is more than
``wall_zone`` (default 3 d) from walls and the free surface. Errors are
reported separately in that "local" zone and in the rest of the layer
("nonlocal": creeping zones below mu_s, near walls, the dilute surface).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .config import ConfigError, load_json
from .io import write_json
from .report import percent

#: continuum kind of the DEM scenes without a moving top wall (geometry.walls -> flow kind)
KINDS = {"base": "inclined_plane", "chute": "vertical_chute"}


def _load_run(run_dir: Path, what: str):
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such {what} folder")
    prof = run_dir / "profiles.npz"
    if not prof.exists():
        raise ConfigError(f"{run_dir}: no profiles.npz (is it a finished {what} run?)")
    with np.load(prof) as z:
        p = {k: z[k] for k in z.files}
    return p


def dem_kind(scene: dict) -> str:
    g = scene["geometry"]
    if g["walls"] == "shear":
        return "shear_gravity" if g.get("gravity", 0.0) > 0 else "plane_shear"
    if g["walls"] in KINDS:
        return KINDS[g["walls"]]
    raise ConfigError(f"geometry.walls = {g['walls']!r}: no continuum counterpart")


def _wall_radii(dem_run: Path) -> tuple[float, float]:
    """Mean radius of the bottom and top wall grains (from the last configuration, else 0.5)."""
    vtu = Path(dem_run) / "particles.vtu"
    if vtu.exists():
        import meshio

        m = meshio.read(vtu)
        kind = np.asarray(m.point_data["kind"])
        rad = np.asarray(m.point_data["radius"])
        rb = float(rad[kind == 1].mean()) if (kind == 1).any() else 0.5
        rt = float(rad[kind == 2].mean()) if (kind == 2).any() else 0.5
        return rb, rt
    return 0.5, 0.5


def _u_at(p: dict, y: float) -> float:
    """DEM coarse-grained velocity at height y (linear interpolation)."""
    return float(np.interp(y, p["cg_y"], p["cg_u"]))


def dem_geometry(dem_run: str | Path, p: dict | None = None) -> dict:
    """Where the continuum's walls and surface sit in DEM coordinates, and the DEM's wall slip
    (``p``: the run's profiles, if already loaded)."""
    dem_run = Path(dem_run)
    if p is None:
        p = _load_run(dem_run, "DEM")
    summ = load_json(dem_run / "summary.json")
    if "cg_y" not in p:
        raise ConfigError(f"{dem_run}: profiles.npz has no coarse-grained profiles (measure.cg_width = 0)")
    scene = summ["scene"]
    kind = dem_kind(scene)
    rb, rt = _wall_radii(dem_run)
    g = scene["geometry"]
    geo = {"kind": kind, "y_base": rb, "L": g["L"], "gravity": g.get("gravity", 0.0),
           "angle_deg": g.get("angle_deg", 0.0), "n": summ["n"]}
    geo["u_base"] = _u_at(p, rb)
    if kind in ("plane_shear", "shear_gravity", "vertical_chute"):
        H = float(summ["H_mean"])
        geo["y_top"] = H - rt
        geo["u_top"] = _u_at(p, H - rt)
        geo["P_wall"] = float(summ.get("P_wall", scene["drive"]["P"]))
        geo["V_wall"] = float(summ.get("V", 0.0))
    else:  # free surface: where the coarse-grained solid fraction falls to half its bulk value
        nu = p["cg_nu"]
        y = p["cg_y"]
        bulk = float(np.median(nu[nu > 0.5 * nu.max()]))
        top = np.flatnonzero(nu > 0.5 * bulk)[-1]
        geo["y_surface_half_nu"] = float(y[top])
        # flowing mass per length, from the slab profile (grains counted by centre: exact; the
        # coarse-grained density loses the part of its kernel that reaches below y = 0)
        if "rho" in p:
            mass = float(np.sum(p["rho"]) * float(p["bin_width"]))
        else:
            mass = float(np.trapezoid(p["cg_rho"], y))
        geo["mass_per_length"] = mass
    return geo


def continuum_case_for(dem_run: str | Path, law, mesh_n: int = 96) -> tuple[dict, dict]:
    """(case table, geometry) of the continuum flow matching a finished DEM run (see the module doc)."""
    from .continuum.law import as_law

    geo = dem_geometry(dem_run)
    law = as_law(law)
    kind = geo["kind"]
    g = geo["gravity"]
    if kind == "inclined_plane":
        th = math.radians(geo["angle_deg"])
        mu = math.tan(th)
        I = float(law.friction.I_of_mu(mu))
        if not math.isfinite(I):
            raise ConfigError(f"angle_deg = {geo['angle_deg']}: tan(theta) = {mu:.3f} is beyond the law's "
                              f"mu_2: no steady flow")
        nu = float(law.dilatancy.nu(I)) if law.dilatancy is not None else 0.8
        depth = geo["mass_per_length"] / (law.grain_density * nu)
        geo["depth"] = depth
        flow = {"kind": kind, "depth": depth, "angle_deg": geo["angle_deg"], "gravity": g}
        mesh = {"n": mesh_n, "order": 2, "grading": "graded"}
    elif kind == "vertical_chute":
        W = geo["y_top"] - geo["y_base"]
        flow = {"kind": kind, "W": W, "P_wall": geo["P_wall"], "gravity": g}
        mesh = {"n": mesh_n, "order": 2, "grading": "graded"}
    else:
        H = geo["y_top"] - geo["y_base"]
        V_eff = geo["u_top"] - geo["u_base"]
        if V_eff <= 0:
            raise ConfigError(f"{dem_run}: the DEM layer does not shear (u_top - u_base = {V_eff:.3g})")
        geo["V_eff"] = V_eff
        flow = {"kind": kind, "H": H, "V": V_eff, "P_wall": geo["P_wall"]}
        if kind == "shear_gravity":
            flow["gravity"] = g
        mesh = {"n": mesh_n, "order": 2, "grading": "graded" if kind == "shear_gravity" else "uniform"}
    case = {"name": f"{kind} (from {Path(dem_run).name})", "flow": flow,
            "density": {"mode": "dilatancy"} if law.dilatancy is not None else {"mode": "constant", "nu": 0.8},
            "mesh": mesh, "solver": {"delta": 1e-9}}
    return case, geo


def _zones(p: dict, geo: dict, law, y_c: np.ndarray, wall_zone: float) -> np.ndarray:
    """True where local mu(I) is expected to hold (module doc), on DEM heights ``y_c + y_base``."""
    yd = p["cg_y"]
    mu = np.abs(np.interp(y_c + geo["y_base"], yd, p["cg_mu"]))  # signed in the chute
    I = np.interp(y_c + geo["y_base"], yd, p["cg_I"])
    nu = np.interp(y_c + geo["y_base"], yd, p["cg_nu"])
    fr = law.friction
    lo, hi = fr.mu_static, fr.mu_limit
    ok = (mu > lo) & (mu < hi) & (nu > 0.5)
    lo_I, hi_I = (float(v) if v is not None else math.inf for v in fr.I_range)
    ok &= (I > lo_I / 1.5) & (I < hi_I * 1.5)
    top = y_c.max()
    ok &= (y_c > wall_zone) & (y_c < top - wall_zone)
    return ok


def _errors(a, b, scale, sel) -> dict:
    if not sel.any():
        return {"n_points": 0, "l2_rel": None, "max_rel": None, "max_abs": None}
    d = a[sel] - b[sel]
    return {"n_points": int(sel.sum()), "l2_rel": float(np.sqrt(np.mean(d**2)) / scale),
            "max_rel": float(np.max(np.abs(d)) / scale), "max_abs": float(np.max(np.abs(d)))}


def compare_runs(dem_run, continuum_run, out=None, law=None, wall_zone: float = 3.0,
                 figure: bool = True, nonlocal_run=None) -> dict:
    """``granrheo compare``: errors of the continuum profiles against the DEM's; writes comparison.json.

    ``nonlocal_run``: a second continuum solve of the same flow (the nonlocal model) compared on the same
    points and zones (those of the local law, set by the DEM profiles); its errors go to
    ``res["nonlocal_model"]`` and its profile into the same figure."""
    from .continuum.law import as_law

    dem_run, continuum_run = Path(dem_run), Path(continuum_run)
    p = _load_run(dem_run, "DEM")
    c = _load_run(continuum_run, "continuum")
    sol = load_json(continuum_run / "solution.json")
    if law is None:
        law = sol.get("law_path")  # written by solve_case when it was given a LAW.json path
    if law is None:
        raise ConfigError(f"{continuum_run}/solution.json does not say which law it used; pass --law")
    law = as_law(law)
    geo = dem_geometry(dem_run, p)
    kind = geo["kind"]
    if sol.get("kind") != kind:
        raise ConfigError(f"{continuum_run} is a {sol.get('kind')!r} solve but {dem_run} is a {kind!r} run")
    # common coordinates: continuum y (0 at the base), DEM heights y_c + y_base
    y_c = np.asarray(c["y"])
    top = y_c.max()
    yd = y_c + geo["y_base"]
    u_dem = np.interp(yd, p["cg_y"], p["cg_u"])
    u_err = np.interp(yd, p["cg_y"], p["cg_u_err"])
    nu_dem = np.interp(yd, p["cg_y"], p["cg_nu"])
    u_cont = np.asarray(c["u"]) + geo["u_base"]          # slip-corrected
    nu_cont = np.asarray(c["nu"])
    scale = float(np.max(np.abs(u_dem))) or 1.0
    local = _zones(p, geo, law, y_c, wall_zone)
    inside = (y_c >= 0.0) & (y_c <= top)
    if kind == "inclined_plane":  # the dilute surface layer: no continuum there
        inside &= yd <= geo["y_surface_half_nu"]
    nonlocal_ = inside & ~local

    def zone_errors(u, nu) -> dict:
        """u (relative to the DEM's velocity scale) and nu (absolute) errors in each zone."""
        zones = {"local": local, "nonlocal": nonlocal_, "all": inside}
        return {"u": {z: _errors(u, u_dem, scale, sel) for z, sel in zones.items()},
                "nu": {z: _errors(nu, nu_dem, 1.0, sel) for z, sel in zones.items()}}

    res = {"dem_run": str(dem_run), "continuum_run": str(continuum_run), "kind": kind,
           "geometry": geo, "case": sol.get("case"), "wall_zone": wall_zone,
           "velocity_scale": scale,
           "zones": {"local_y": _ranges(y_c, local), "rule": "mu_s < mu_DEM < mu_2, I_DEM within the fitted "
                     "range (x1.5), nu_DEM > 0.5, more than wall_zone from walls / surface"},
           "errors": zone_errors(u_cont, nu_cont),
           "errors_no_slip": {"u": {"local": _errors(u_cont - geo["u_base"], u_dem, scale, local),
                                    "all": _errors(u_cont - geo["u_base"], u_dem, scale, inside)}},
           "dem_u_error_scale": float(np.nanmedian(u_err[local]) / scale) if local.any() else None,
           # what the continuum solve said about itself: the law outside its well-posed or calibrated I
           # range (solution.json "extrapolation"), and every warning of the solve
           "extrapolation": sol.get("extrapolation"),
           "warnings": list(sol.get("warnings") or [])}
    c_nl = None
    if nonlocal_run is not None:
        c_nl = _load_run(nonlocal_run, "continuum")
        sol_nl = load_json(Path(nonlocal_run) / "solution.json")
        u_nl = np.interp(y_c, np.asarray(c_nl["y"]), np.asarray(c_nl["u"])) + geo["u_base"]
        nu_nl = np.interp(y_c, np.asarray(c_nl["y"]), np.asarray(c_nl["nu"]))
        res["nonlocal_model"] = {
            "continuum_run": str(nonlocal_run), "nonlocal": sol_nl.get("nonlocal"),
            "errors": zone_errors(u_nl, nu_nl),
            "warnings": list(sol_nl.get("warnings") or [])}
        res["warnings"] += [f"nonlocal solve: {w}" for w in res["nonlocal_model"]["warnings"]]
    res["summary"] = summary_lines(res)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if figure:
            _figure(out / "comparison.png", p, c, geo, y_c, local, res, c_nl)
            res["figure"] = "comparison.png"
        write_json(out / "comparison.json", res)
    return res


def _ranges(y, sel) -> list:
    """[[y0, y1], ...] of the runs of True in ``sel``."""
    out, start = [], None
    for k, s in enumerate(sel):
        if s and start is None:
            start = k
        if (not s or k == len(sel) - 1) and start is not None:
            end = k if s else k - 1
            out.append([float(y[start]), float(y[end])])
            start = None
    return out


def _figure(path, p, c, geo, y_c, local, res, c_nl=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    yb = geo["y_base"]
    fig, ax = plt.subplots(1, 3, figsize=(12, 4.5), sharey=True)
    yd = p["cg_y"] - yb
    sel = (yd > -1) & (yd < y_c.max() + 2)
    for a in ax:
        for y0, y1 in res["zones"]["local_y"]:
            a.axhspan(y0, y1, color="0.92", zorder=0)
    ax[0].fill_betweenx(yd[sel], (p["cg_u"] - 2 * p["cg_u_err"])[sel], (p["cg_u"] + 2 * p["cg_u_err"])[sel],
                        color="C0", alpha=0.3, lw=0)
    ax[0].plot(p["cg_u"][sel], yd[sel], "C0-", lw=1.5, label="DEM (coarse-grained, ±2σ)")
    ax[0].plot(c["u"] + geo["u_base"], y_c, "C3--", lw=1.5, label="continuum, local μ(I)")
    if c_nl is not None:
        A = (res["nonlocal_model"].get("nonlocal") or {}).get("A")
        lab = "continuum, nonlocal" + (f" (A = {A:.3g})" if isinstance(A, (int, float)) else "")
        ax[0].plot(np.asarray(c_nl["u"]) + geo["u_base"], c_nl["y"], "C2-", lw=1.5, label=lab)
        ax[1].plot(c_nl["nu"], c_nl["y"], "C2-", lw=1.5)
        ax[2].plot(np.abs(c_nl["mu"]), c_nl["y"], "C2-", lw=1.5)
    ax[0].set_xlabel(r"$u$ ($d\,\sqrt{P/m}$)")
    ax[0].set_ylabel(r"$y$ above the base ($d$)")
    ax[0].legend(fontsize=8, loc="best")
    ax[1].plot(p["cg_nu"][sel], yd[sel], "C0-", lw=1.5)
    ax[1].plot(c["nu"], y_c, "C3--", lw=1.5)
    ax[1].set_xlabel(r"solid fraction $\nu$")
    ax[1].set_xlim(0.5, 0.9)
    ax[2].plot(np.abs(p["cg_mu"][sel]), yd[sel], "C0-", lw=1.5, label=r"DEM $|S|/P$")
    ax[2].plot(np.abs(c["mu"]), y_c, "C3--", lw=1.5, label="continuum")
    ax[2].set_xlabel(r"$|\mu| = |S|/P$")
    ax[2].set_xlim(0.0, 0.8)
    ax[2].legend(fontsize=8)
    e = res["errors"]["u"]["local"]
    title = (f"{geo['kind']}: DEM vs continuum (grey: zone where local μ(I) applies; "
             f"u error there: L2 {percent(e['l2_rel'])}, max {percent(e['max_rel'])})")
    if c_nl is not None:
        ea, en = res["errors"]["u"]["all"], res["nonlocal_model"]["errors"]["u"]["all"]
        title += (f"\nwhole layer u L2: local {percent(ea['l2_rel'])}, nonlocal {percent(en['l2_rel'])}; "
                  f"max: local {percent(ea['max_rel'])}, nonlocal {percent(en['max_rel'])}")
    fig.suptitle(title, fontsize=10)
    warns = res.get("warnings") or []
    if warns:  # the continuum solve's own warnings, one line each, under the panels
        fig.text(0.01, 0.01, "\n".join("continuum warning: " + w for w in warns), fontsize=6, va="bottom",
                 wrap=True)
    fig.tight_layout(rect=(0, 0.04 * min(len(warns), 6), 1, 1))
    fig.savefig(path, dpi=120)
    fig.savefig(path.with_suffix(".pdf"))
    plt.close(fig)


def error_lines(res: dict) -> list[str]:
    """The u and nu errors of a comparison, one line per zone with points; with a nonlocal solve
    (``res["nonlocal_model"]``) its errors on the same zones, ``[nonlocal model]``, and the whole layer
    (``all``) for both."""
    out = []
    models = [("", res["errors"])]
    if res.get("nonlocal_model"):
        models.append((" [nonlocal model]", res["nonlocal_model"]["errors"]))
    zones = ("local", "nonlocal", "all") if len(models) > 1 else ("local", "nonlocal")
    for label, errs in models:
        for q in ("u", "nu"):
            for zone in zones:
                e = errs[q][zone]
                if e["n_points"]:
                    out.append(f"{res['kind']} {q} {zone}{label}: L2 {e['l2_rel']:.3g} max {e['max_rel']:.3g} "
                               f"({e['n_points']} points)")
    return out


def summary_lines(res: dict) -> list[str]:
    """The report of a comparison in a few lines: ``error_lines``, then each warning of the continuum
    solve (extrapolation of the law, a posteriori errors) as ``warning: ...``."""
    return error_lines(res) + [f"warning: {w}" for w in res.get("warnings") or []]


def has_nonlocal(law) -> bool:
    """Whether ``law`` (a LAW.json path or a law) carries a ``nonlocal`` block with an amplitude A."""
    from .laws import load_law

    lw = load_law(law) if isinstance(law, (str, Path)) else law
    nl = getattr(lw, "nonlocal_", None)
    return nl is not None and nl.A is not None


def predict_and_compare(dem_run, law, out, wall_zone: float = 3.0, quiet: bool = True,
                        model: str | None = None, nonlocal_table: dict | None = None) -> dict:
    """Set up the continuum case from the DEM run, solve it into ``out/continuum``, compare into ``out``.

    ``model``: ``"local"`` (local mu(I) only), ``"nonlocal"`` (local mu(I) and the nonlocal model side by
    side: the second solve into ``out/continuum_nonlocal``, with ``solver.model = "nonlocal"`` and the
    ``[nonlocal]`` keys of ``nonlocal_table`` over the law's block), or None: ``"nonlocal"`` when the law
    has a ``nonlocal`` block with A, else ``"local"``."""
    from .continuum.solve import solve_case

    if model is None:
        model = "nonlocal" if (nonlocal_table or has_nonlocal(law)) else "local"
    if model not in ("local", "nonlocal"):
        raise ConfigError(f"--model {model!r}: choose local or nonlocal")
    out = Path(out)
    case, _ = continuum_case_for(dem_run, law)
    cdir = out / "continuum"
    # no profile.png of the continuum runs: comparison.png draws their profiles against the DEM's (the
    # figure would cost a third of a comparison)
    solve_case(case, law, (), cdir, quiet=quiet, figure=False)  # its solution.json records law_path
    nl_dir = None
    if model == "nonlocal":
        nl_case = {**case, "solver": {**case.get("solver", {}), "model": "nonlocal"}}
        if nonlocal_table:
            nl_case["nonlocal"] = dict(nonlocal_table)
        nl_dir = out / "continuum_nonlocal"
        solve_case(nl_case, law, (), nl_dir, quiet=quiet, figure=False)
    return compare_runs(dem_run, cdir, out, law=law, wall_zone=wall_zone, nonlocal_run=nl_dir)
