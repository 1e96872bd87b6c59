"""Calibration of the nonlocal amplitude ``A`` (and a wall fluidity) from DEM velocity profiles.

``fit_nonlocal(run_dirs, law)`` is ``granrheo fit --nonlocal RUN... --law LAW.json``: the local law
(mu_s, mu_2, I_0 of plane shear, and the dilatancy) is kept as it is; only the parameters of the
fluidity equation (MODEL.md, "Nonlocal granular fluidity") are fitted:

* ``A`` always;
* ``wall_fluidity`` with ``wall = "fluidity"`` when it is not given (``g`` at the rough walls).

For each DEM run the continuum case is the one ``granrheo compare`` solves
(:func:`granrheo.compare.continuum_case_for`: the run's own angle, mass, wall pressure and slip) with
``solver.model = "nonlocal"`` and the trial ``[nonlocal]`` table, solved in memory
(:func:`granrheo.continuum.solve.solve_in_memory`). Residuals are the slip-corrected continuum velocity
minus the DEM's coarse-grained velocity over the DEM's standard error, at DEM heights one kernel width
(``cg_width``) apart (closer coarse-grained points are correlated), across the whole layer (walls to
walls, or base to where the DEM's solid fraction falls to half its bulk value). The minimum of their sum
of squares is bracketed on a grid of ``A`` (the solve may refuse some values) and refined by
Gauss-Newton (scipy ``least_squares``); the errors are the covariance of the fit scaled by
``sqrt(max(1, chi2/dof))`` (the DEM errors alone do not account for the model's own error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import ConfigError, load_json

#: the grid of A that brackets the minimum before the Gauss-Newton refinement
A_GRID = (0.05, 0.1, 0.2, 0.35, 0.6, 1.0, 1.7, 2.5)
#: residual of every point where the trial solve is refused (a steep wall for the refinement)
FAILED_RESIDUAL = 1e4


@dataclass
class FlowData:
    """One DEM run seen by the fit: its continuum case, geometry and the DEM velocity on the fit points
    (``y`` above the continuum base)."""

    run: str
    case: dict
    geo: dict
    y: np.ndarray
    u: np.ndarray
    u_err: np.ndarray
    scale: float


def flow_data(run_dir, law, mesh_n: int = 96) -> FlowData:
    """The continuum case of ``run_dir`` and the DEM velocity on points one kernel width apart."""
    from ..compare import _load_run, continuum_case_for

    p = _load_run(run_dir, "DEM")
    case, geo = continuum_case_for(run_dir, law, mesh_n=mesh_n)
    yd = np.asarray(p["cg_y"], float)
    w = float(p["cg_width"]) if "cg_width" in p else 1.0
    yb = geo["y_base"]
    if geo["kind"] == "inclined_plane":
        top = min(geo["depth"], geo["y_surface_half_nu"] - yb)
    else:
        top = geo["y_top"] - yb
    y = np.arange(0.5 * w, top - 0.5 * w + 1e-9, w)
    u = np.interp(y + yb, yd, p["cg_u"])
    ue = np.interp(y + yb, yd, np.nan_to_num(p["cg_u_err"], nan=np.nanmax(p["cg_u_err"])))
    ue = np.maximum(ue, 1e-3 * float(np.max(np.abs(u))))  # no point weighs more than a 0.1 % error
    return FlowData(str(run_dir), case, geo, y, u, ue, float(np.max(np.abs(u))) or 1.0)


def nonlocal_case(fd: FlowData, table: dict) -> dict:
    """The run's continuum case solved with the nonlocal model and ``table`` (``[nonlocal]`` keys)."""
    case = {k: (dict(v) if isinstance(v, dict) else v) for k, v in fd.case.items()}
    case.setdefault("solver", {})["model"] = "nonlocal"
    case["nonlocal"] = dict(table)
    return case


def predict(fd: FlowData, law, table: dict | None) -> tuple[np.ndarray, dict]:
    """Slip-corrected continuum velocity on the fit points (``table`` None: the local law) and the
    profiles of the solve."""
    from ..continuum.solve import solve_in_memory

    case = fd.case if table is None else nonlocal_case(fd, table)
    _, prof = solve_in_memory(case, law)
    yc = np.asarray(prof["y"], float)
    u = np.interp(fd.y, yc, np.asarray(prof["u"], float)) + fd.geo["u_base"]
    return u, prof


def _table(names, x, fixed: dict) -> dict:
    t = dict(fixed)
    for k, v in zip(names, x):
        t[k] = float(v)
    return t


def fit_nonlocal(run_dirs, law, model: str = "kamrin-henann", wall: str = "zero-flux",
                 wall_fluidity: float | None = None, mesh_n: int = 96) -> dict:
    """Fit ``A`` (and ``wall_fluidity`` with ``wall = "fluidity"`` when it is None) to the DEM runs.

    Returns ``A``, ``A_err``, ``wall_fluidity`` (and its error when fitted), ``chi2_dof``, per run the
    u errors (L2 and max over the layer, relative to the DEM's largest velocity) of the fitted model and
    of the local law, and the ``nonlocal`` block for LAW.json (:func:`nonlocal_block`).
    """
    from scipy.optimize import least_squares

    from ..continuum.law import as_law

    law = as_law(law)
    if not run_dirs:
        raise ConfigError("--nonlocal: give at least one DEM run folder")
    flows = [flow_data(r, law, mesh_n) for r in run_dirs]
    names = ["A"]
    fixed = {"model": model, "wall": wall}
    if wall == "fluidity":
        if wall_fluidity is None:
            names.append("wall_fluidity")
        else:
            fixed["wall_fluidity"] = float(wall_fluidity)
    elif wall_fluidity is not None:
        raise ConfigError("--wall-fluidity is used only with --wall fluidity")
    n_eval = [0]

    n_res = sum(fd.y.size for fd in flows)
    failed = []

    def residuals(x):
        """Normalised residuals at ``x``; where the solve is refused (no flowing solution, no
        convergence) every residual is FAILED_RESIDUAL, so that the refinement steps back."""
        n_eval[0] += 1
        t = _table(names, x, fixed)
        out = []
        try:
            for fd in flows:
                u, _ = predict(fd, law, t)
                out.append((u - fd.u) / fd.u_err)
        except (ConfigError, RuntimeError, ValueError, FloatingPointError) as exc:
            failed.append((list(map(float, x)), str(exc).splitlines()[0]))
            return np.full(n_res, FAILED_RESIDUAL)
        return np.concatenate(out)

    def chi2_at(x):
        r = residuals(x)
        return math.inf if np.all(r == FAILED_RESIDUAL) else float(np.sum(r**2))

    # bracket A on a grid (the wall fluidity, if fitted, starts at a tenth of the runs' median g scale)
    # bracket on a grid: A, and the wall fluidity (if fitted) on multiples of the runs' bulk shear rate
    if "wall_fluidity" in names:
        rate = float(np.median([fd.scale / max(fd.y.max(), 1.0) for fd in flows]))
        starts = [(A, f * rate) for A in A_GRID for f in (0.5, 1.0, 2.0, 4.0)]
    else:
        starts = [(A,) for A in A_GRID]
    grid = [(x, chi2_at(list(x))) for x in starts]
    finite = [(x, c) for x, c in grid if math.isfinite(c)]
    if not finite:
        raise ConfigError("the nonlocal solve failed at every start of the grid "
                          f"(A in {', '.join(f'{a:g}' for a in A_GRID)}) on these runs: {failed[-1][1]}")
    x0 = np.array(min(finite, key=lambda t: t[1])[0], dtype=float)
    lo = np.array([1e-3] + [0.0] * (len(names) - 1))
    fit = least_squares(residuals, x0, bounds=(lo, np.inf), x_scale=np.maximum(np.abs(x0), 1e-2),
                        diff_step=1e-3, xtol=1e-6)
    r = fit.fun
    dof = max(r.size - len(names), 1)
    chi2 = float(np.sum(r**2))
    J = fit.jac
    try:
        cov = np.linalg.inv(J.T @ J) * max(1.0, chi2 / dof)
        errs = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        errs = np.full(len(names), math.nan)
    res = {"model": model, "wall": wall, "chi2_dof": chi2 / dof, "n_points": int(r.size),
           "n_solves": n_eval[0], "grid": [[*x, c] for x, c in grid], "runs": [],
           "refused": len(failed)}
    for k, name in enumerate(names):
        res[name] = float(fit.x[k])
        res[name + "_err"] = float(errs[k])
    if "wall_fluidity" not in names:
        res["wall_fluidity"] = fixed.get("wall_fluidity")
    table = _table(names, fit.x, fixed)
    for fd in flows:
        u_nl, _ = predict(fd, law, table)
        u_loc, _ = predict(fd, law, None)
        res["runs"].append({"run": fd.run, "kind": fd.geo["kind"], "n_points": int(fd.y.size),
                            "u_nonlocal": _errs(u_nl, fd), "u_local": _errs(u_loc, fd)})
    res["table"] = table
    return res


def _errs(u, fd: FlowData) -> dict:
    d = u - fd.u
    return {"l2_rel": float(np.sqrt(np.mean(d**2)) / fd.scale), "max_rel": float(np.max(np.abs(d)) / fd.scale)}


def nonlocal_block(res: dict, source: str) -> dict:
    """The LAW.json ``nonlocal`` block of a fit (docs/continuum.md, "Nonlocal granular fluidity": Keys)."""
    return {"model": res["model"], "A": res["A"], "A_err": res["A_err"], "wall": res["wall"],
            "wall_fluidity": res.get("wall_fluidity"), "surface": "zero-flux",
            "fitted_on": [r["run"] for r in res["runs"]], "source": source}


def write_law(law_path, block: dict, out) -> Path:
    """LAW.json ``law_path`` with ``block`` as its ``nonlocal`` (the local parts unchanged), to ``out``;
    the result is read back by :func:`granrheo.laws.load_law` (so a bad block is refused here)."""
    from ..io import write_json
    from ..laws import load_law

    d = load_json(Path(law_path))
    d["nonlocal"] = block
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, d)
    load_law(out)
    return out


def figure(res: dict, law, path) -> Path:
    """DEM velocity (+-2 sigma) against the fitted nonlocal and the local prediction, one panel per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..continuum.law import as_law

    law = as_law(law)
    runs = res["runs"]
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.5), squeeze=False)
    for ax, rr in zip(axes[0], runs):
        fd = flow_data(rr["run"], law)
        ax.fill_betweenx(fd.y, fd.u - 2 * fd.u_err, fd.u + 2 * fd.u_err, color="C0", alpha=0.3, lw=0)
        ax.plot(fd.u, fd.y, "C0o", ms=3, label="DEM (fit points, ±2σ)")
        for table, style, lab in ((None, "C3--", "local μ(I)"),
                                  (res["table"], "C2-", f"nonlocal, A = {res['A']:.3g}")):
            _, prof = predict(fd, law, table)
            ax.plot(np.asarray(prof["u"]) + fd.geo["u_base"], prof["y"], style, lw=1.5, label=lab)
        ax.set_title(f"{Path(rr['run']).name}: L2 local {100 * rr['u_local']['l2_rel']:.1f} %, "
                     f"nonlocal {100 * rr['u_nonlocal']['l2_rel']:.1f} %", fontsize=8)
        ax.set_xlabel(r"$u$ ($d\sqrt{P/m}$)")
        ax.set_ylabel(r"$y$ above the base ($d$)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
