"""``solve_case``: one continuum flow with a calibrated law, and the files it leaves.

What a solve writes in ``out_dir`` (CONTRACT.md, "What a continuum solve writes"):

* ``solution.json``: the resolved case, the law and its well-posed ``I`` range,
  the mesh, Newton iterations, final residual and correction, wall time, the
  a posteriori error estimates, ``extrapolation`` (where the law is used outside its
  well-posed or calibrated ``I`` range), ``warnings`` and, where an exact solution
  exists, the errors against it (the keys of 1D and 2D solves: docs/continuum.md,
  "solution.json");
* ``profiles.npz``: ``y, u, v, nu, S, sigma_xy (= -S), sigma_yy, sigma_xx, P,
  mu (= S/P), mu_norm, I, gamma_dot (= du/dy), gamma_dot_norm`` with the DEM names and
  sign conventions (docs/continuum.md, "Profiles"), at the mesh nodes and the P2
  midpoints; ``y = 0`` at the base (bottom wall); for 2D flows the same names on a
  vertical line (``x = 0`` for the strips, ``x = L/2`` for the bump);
* ``field.vtu`` (meshio, opens in ParaView): the same names as point data, and ``velocity``;
* ``profile.png``: a figure of the profiles (with the exact solution if any).

All four go through one writer (:mod:`granrheo.continuum.output`). Each warning is also
printed as one line on stderr unless ``quiet``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import ConfigError
from .cases import LAYER_KINDS, load_case
from .law import SolverLaw, check_law_for_case, load_solver_law

#: the profiles of 1D and 2D solves (profiles.npz; field.vtu point data), docs/continuum.md "Profiles"
PROFILE_KEYS = ("y", "u", "v", "nu", "S", "sigma_xy", "sigma_yy", "sigma_xx", "P", "mu", "mu_norm", "I",
                "gamma_dot", "gamma_dot_norm")
#: what a nonlocal solve adds: the fluidity ``g = gamma_dot / mu`` (1/time) and the local law's ``g_loc``
NONLOCAL_PROFILE_KEYS = ("g", "g_loc")

def make_solver_law(law, case) -> SolverLaw:
    """The solver's law for a case: ``law`` a SolverLaw, a Law, a LAW.json path or dict (checked against
    what the case needs: a dilatancy part for ``density.mode = "dilatancy"``)."""
    o = case.solver
    source = str(law) if isinstance(law, (str, Path)) else "LAW.json"
    slaw = load_solver_law(law, source=source, delta=o.delta, P_floor=o.P_floor,
                           partial_regularisation=o.partial_regularisation, alpha=o.alpha)
    check_law_for_case(slaw, case, source)
    return slaw


def flow_record(c, slaw, ex=None) -> dict:
    """The flow parameters used (solution.json ``flow``): the case's flow keys, the grain density, the
    density mode and solid fraction, and the derived quantities of the exact solution if any."""
    from ..config import to_table

    rec = dict(to_table(c.flow))
    rec["grain_density"] = slaw.grain_density
    rec["density_mode"] = c.density.mode
    if c.density.mode == "constant":
        rec["nu"] = c.density.nu
        rec["bulk_density"] = slaw.grain_density * c.density.nu
    if ex is not None:
        rec["derived"] = {k: (list(map(float, v)) if isinstance(v, (list, tuple)) else float(v))
                          for k, v in ex.info.items()}
    return rec


def layer_errors(res, ex) -> dict:
    """Relative errors of a layer solution against the exact one (dense sampling, 8 points per element): u
    (max and L2, relative to max |u|), the flux ``int u dy``, S, P and the yield points."""
    y = res.sample_points(8)
    uh, _ = res.evaluate(y)
    pe = ex.profiles(y)
    ue = pe["u"]
    scale = float(np.max(np.abs(ue)))
    e_max = float(np.max(np.abs(uh - ue)))
    err = {"u_max_abs": e_max}
    if scale > 0:  # (a layer at rest has no relative error: u_max_abs is the creep of the regularisation)
        err["u_max_rel"] = e_max / scale
        err["u_l2_rel"] = float(np.sqrt(np.mean((uh - ue) ** 2)) / scale)
    # the mass flux int u dy (per unit bulk density), 8-point Gauss-Legendre on each element
    xg, wg = np.polynomial.legendre.leggauss(8)
    a, h = res.nodes[:-1, None], np.diff(res.nodes)[:, None]
    yq = (a + 0.5 * h * (xg + 1.0)).ravel()
    wq = (0.5 * h * wg).ravel()
    q_h, q_e = float(wq @ res.evaluate(yq)[0]), float(wq @ ex.profiles(yq)["u"])
    if q_e != 0:
        err["flux_rel"] = abs(q_h - q_e) / abs(q_e)
    Sh = res.shear_stress(y)
    Se = pe["S"]
    err["S_max_rel"] = float(np.max(np.abs(Sh - Se)) / max(np.max(np.abs(Se)), 1e-300))
    Ph = res.pressure(y)
    err["P_max_rel"] = float(np.max(np.abs(Ph - pe["P"])) / max(np.max(np.abs(pe["P"])), 1e-300))
    yp_e = ex.info.get("yield_points", [])
    if yp_e and len(res.yield_points) == len(yp_e):
        err["yield_point_abs"] = float(max(abs(a - b) for a, b in zip(res.yield_points, yp_e)))
    return err


def creep_estimate(res) -> float:
    """How far the rigid zones moved by the creep of the regularisation, relative to max |u|.

    The exact rigid zones (``|S| < mu_s P``) do not shear; the regularised law lets them creep at
    ``gamma_dot ~ delta r / sqrt(1 - r^2)``, ``r = |S| / (mu_s P)``, so the creep grows when a rigid zone
    is close to yielding everywhere. The change of ``u`` across the nodes inside each rigid zone
    (``|S| < mu_s P``, S the stress of the a posteriori estimate: with a moving wall, the one whose
    velocity reaches the wall's, which places a shear zone thinner than an element) is that error."""
    slaw = res.slaw
    if slaw.mu_s <= 0 or slaw.partial_regularisation:
        return 0.0
    y = res.nodes
    u, _ = res.evaluate(y)
    S = res.shear_stress(y)
    est = res.error_estimate or {}
    if est.get("S_base") is not None:  # the stress whose velocity reaches the wall's (equilibrium_error)
        S = S - res.tau_nodes[0] + est["S_base"]
    rigid = np.abs(S) < slaw.mu_s * res.pressure(y) * (1 - 1e-12)
    total = 0.0
    i = 0
    while i < y.size:
        if not rigid[i]:
            i += 1
            continue
        j = i
        while j + 1 < y.size and rigid[j + 1]:
            j += 1
        total += float(np.max(u[i:j + 1]) - np.min(u[i:j + 1]))
        i = j + 1
    scale = float(np.max(np.abs(u)))
    return total / scale if scale > 0 else 0.0


def _vtu_1d(prof: dict):
    y = prof["y"]
    pts = np.column_stack([np.zeros_like(y), y, np.zeros_like(y)])
    cells = [("line", np.column_stack([np.arange(y.size - 1), np.arange(1, y.size)]))]
    data = {k: np.asarray(v, dtype=float) for k, v in prof.items() if k != "y"}
    data["velocity"] = np.column_stack([prof["u"], np.zeros_like(y), np.zeros_like(y)])
    data["p"] = data["P"]  # the 2D name of the pressure field before P (CONTRACT.md)
    return pts, cells, data


def _figure_1d(prof: dict, exact_prof: dict | None, title: str, warnings: list):
    from .output import figure_backend

    plt = figure_backend()
    nonlocal_ = "g" in prof
    fig, ax = plt.subplots(1, 4 if nonlocal_ else 3, figsize=(14.5 if nonlocal_ else 11, 4), sharey=True)
    y = prof["y"]
    if nonlocal_:  # the fluidity and the local law's at the same stress (log scale: the creep tail)
        ax[3].semilogx(np.where(prof["g"] > 0, prof["g"], np.nan), y, "-", lw=2, label="g (nonlocal)")
        ax[3].semilogx(np.where(prof["g_loc"] > 0, prof["g_loc"], np.nan), y, "k--", lw=1, label="g_loc")
        ax[3].set_xlabel("fluidity g = gamma_dot / mu")
        ax[3].legend()
    ax[0].plot(prof["u"], y, "-", lw=2, label="FEM")
    ax[1].plot(prof["mu"], y, "-", lw=2)
    ax[2].plot(prof["nu"], y, "-", lw=2)
    if exact_prof is not None:
        ax[0].plot(exact_prof["u"], exact_prof["y"], "k--", lw=1, label="exact")
        ax[1].plot(exact_prof["mu"], exact_prof["y"], "k--", lw=1)
        ax[2].plot(exact_prof["nu"], exact_prof["y"], "k--", lw=1)
    ax[0].set_xlabel("u (d / sqrt(d m / P))")
    ax[1].set_xlabel("mu = S / P")
    ax[2].set_xlabel("nu")
    ax[0].set_ylabel("y (d)")
    ax[0].legend()
    fig.suptitle(title + (f"\nwarning: {len(warnings)} (solution.json)" if warnings else ""))
    fig.tight_layout()
    return fig


def report_warnings(sol: dict, quiet: bool) -> None:
    """Each warning of a solve as one line on stderr (unless ``quiet``)."""
    if quiet:
        return
    import sys

    for w in sol.get("warnings", []):
        print(f"granrheo solve: warning: {w}", file=sys.stderr)


def case_nonlocal(c, slaw: SolverLaw, source: str = "case"):
    """The resolved nonlocal table of a case, ``(Nonlocal, origin)``, or None for ``solver.model = "local"``.

    Each key of the case ``[nonlocal]`` overrides the law's LAW.json ``nonlocal`` block
    (:func:`granrheo.continuum.fluidity.resolve_nonlocal`); ``origin[key]`` says which ("case", "LAW.json",
    "default"). A nonlocal solve with no ``A`` anywhere is refused in one line naming ``nonlocal.A``.
    """
    if c.solver.model != "nonlocal":
        return None
    from .fluidity import resolve_nonlocal

    return resolve_nonlocal(c.nonlocal_, slaw.law.nonlocal_, source)


def nonlocal_record(nl, origin: dict) -> dict:
    """solution.json ``nonlocal``: the resolved table (LAW.json keys) and ``origin``, where each key came from."""
    return dict(nl.to_dict(), origin=dict(origin))


def _layer_solution(c, slaw: SolverLaw, nonlocal_, law_path):
    """A layer solve: ``(solution, profiles, exact profiles or None)``; ``nonlocal_`` is
    :func:`case_nonlocal`'s result (None: the local law)."""
    from .exact import exact_for
    from .extrapolation import layer_extrapolation, nonlocal_extrapolation
    from .flows1d import solve_layer

    if nonlocal_ is None:
        res = solve_layer(c, slaw)
        extra = layer_extrapolation(res, c.density.mode)
        ex = exact_for(c.kind, slaw, c.flow, c.density)
    else:
        from .layer_nonlocal import solve_layer_nonlocal

        res = solve_layer_nonlocal(c, slaw, nonlocal_[0])
        extra = nonlocal_extrapolation(res, c.density.mode)
        ex = None  # the exact solutions are the local law's
    prof = res.profiles()
    sol = {
        "case": c.to_table(), "kind": c.kind, "dimension": 1, "model": c.solver.model,
        "flow": flow_record(c, slaw, ex),
        "law": slaw.describe(),
        "mesh": {"elements": int(res.nodes.size - 1), "element": f"P{res.order} Lagrange", "order": res.order,
                 "grading": c.mesh.grading, "L": float(res.setup.L),
                 "dofs": int(res.u_dofs.size), "h_min": float(np.diff(res.nodes).min()),
                 "h_max": float(np.diff(res.nodes).max())},
        "iterations": res.iterations, "residual": res.residual, "correction": res.correction,
        "continuation": res.continuation, "yield_points": res.yield_points,
        "wall_time_s": res.wall_time_s,
        "u_max": float(np.max(np.abs(prof["u"]))),
    }
    if nonlocal_ is None:
        sol.update({"delta": res.delta, "creep_rel": creep_estimate(res),
                    "regularisation_error": res.regularisation_error})
    else:
        sol["nonlocal"] = nonlocal_record(*nonlocal_)
        sol["S_base"] = res.S0
        sol["at_rest"] = res.at_rest
        sol["flux"] = res.flux()
        if res.rest_eigenvalue is not None:
            sol["rest_eigenvalue"] = res.rest_eigenvalue
    sol.update({"error_estimate": res.error_estimate, "extrapolation": extra,
                "warnings": list(res.warnings) + list(extra["warnings"])})
    exact_prof = None
    if ex is not None:
        sol["error"] = layer_errors(res, ex)
        sol["exact"] = {k: v for k, v in ex.info.items()}
        exact_prof = ex.profiles(np.linspace(0.0, res.setup.L, 400))
    sol["version"] = __version__
    if law_path is not None:
        sol["law_path"] = law_path
    keys = PROFILE_KEYS + (NONLOCAL_PROFILE_KEYS if nonlocal_ is not None else ())
    return sol, {k: prof[k] for k in keys}, exact_prof


def _prepare(case, law, overrides, model):
    c = load_case(case, overrides)
    if model is not None:
        from .cases import MODELS

        if model not in MODELS:
            raise ConfigError(f"--model {model!r} is not allowed; choose one of {', '.join(MODELS)}")
        c = load_case(c, [f"solver.model={model!r}"])
    slaw = make_solver_law(law, c)
    law_path = str(Path(law).resolve()) if isinstance(law, (str, Path)) else None
    source = str(case) if isinstance(case, (str, Path)) else "case"
    return c, slaw, law_path, case_nonlocal(c, slaw, source)


def solve_in_memory(case, law, overrides=(), model: str | None = None) -> tuple[dict, dict]:
    """The solve of :func:`solve_case` without writing files: ``(solution, profiles)``.

    ``profiles`` has the PROFILE_KEYS (y from the base, d = 1) and, for a nonlocal solve, ``g`` (the
    fluidity, 1/time) and ``g_loc`` (the local law's at the same stress). ``model`` ("local" or
    "nonlocal") overrides ``solver.model``. A 2D case is solved into a temporary folder (the 2D solver
    builds its profiles when it writes them), whose profiles.npz is read back.
    """
    c, slaw, law_path, nonlocal_ = _prepare(case, law, overrides, model)
    if c.kind in LAYER_KINDS:
        sol, prof, _ = _layer_solution(c, slaw, nonlocal_, law_path)
        return sol, prof
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sol = _solve_2d(c, slaw, nonlocal_, tmp, True, law_path, False)
        with np.load(Path(tmp) / "profiles.npz") as z:
            prof = {k: np.array(z[k]) for k in z.files}
    sol.pop("files", None)
    return sol, prof


def _solve_2d(c, slaw, nonlocal_, out_dir, quiet, law_path, figure, t0=None):
    from .stokes2d import solve_case_2d

    return solve_case_2d(c, slaw, out_dir=out_dir, quiet=quiet, t0=t0, law_path=law_path, figure=figure,
                         nonlocal_=nonlocal_)


def solve_case(case, law, overrides=(), out_dir=None, quiet: bool = True, figure: bool = True,
               model: str | None = None) -> dict:
    """Solve a continuum case with a calibrated law; write the files when ``out_dir`` is given.

    Parameters
    ----------
    case : str, Path, dict or Case
        A case TOML path (``continuum/inclined_plane.toml``), or the parsed table (a dict with
        ``[flow]`` (``kind`` and its keys), optional ``[density]``, ``[mesh]``, ``[solver]``,
        ``[nonlocal]`` and ``name``; the keys and their ranges are those of
        :mod:`granrheo.continuum.cases`), or a :class:`~granrheo.continuum.cases.Case`.
    law : str, Path, dict, Law or SolverLaw
        A LAW.json path, the LAW.json object (dict), a :class:`granrheo.laws.Law`, or a
        :class:`~granrheo.continuum.law.SolverLaw` (its regularisation is then replaced by the case's
        ``solver.delta``, ``solver.P_floor`` and ``solver.partial_regularisation``).
    overrides : sequence of str
        ``KEY=VALUE`` strings as for ``--set`` (``"flow.angle_deg=25"``, ``"mesh.n=128"``,
        ``"nonlocal.A=0.7"``).
    out_dir : str or Path, optional
        Where to write ``solution.json``, ``profiles.npz``, ``field.vtu`` and (with ``figure``)
        ``profile.png``.
    quiet : bool
        Do not print the warnings (each is one line on stderr otherwise; they are in solution.json
        ``warnings`` either way).
    figure : bool
        Draw ``profile.png`` (matplotlib) into ``out_dir``.
    model : str, optional
        ``"local"`` or ``"nonlocal"``: overrides the case's ``solver.model`` (``granrheo solve --model``).

    Returns the content of ``solution.json``: ``case`` (resolved), ``model`` ("local" or "nonlocal"),
    ``flow`` (the flow parameters used, the grain density and the density mode, and the derived
    quantities of the flow, e.g. ``I`` and ``mu`` of an incline, ``S`` and ``mu_top`` of a shear with
    gravity, ``mu_wall`` of a chute), ``law`` (and ``law_path``, the resolved LAW.json path when one was
    given), ``mesh``, ``iterations``, ``residual``, ``wall_time_s``, ``error`` (against the exact solution
    where one exists), ``yield_points``, ``delta`` (the last delta of the continuation), ``creep_rel``,
    ``regularisation_error`` and ``error_estimate`` (a posteriori estimates), ``extrapolation`` and
    ``warnings``; a nonlocal layer solve has ``nonlocal`` (the resolved table and where each key came
    from), ``at_rest``, ``flux`` and ``rest_eigenvalue`` instead of the regularisation keys
    (docs/continuum.md, "solution.json"). Raises :class:`~granrheo.config.ConfigError` on bad input (one
    line naming the file and the key; ``NoSteadyFlow`` included) and
    :class:`~granrheo.continuum.law.SolverError` when the solver stops without converging.
    """
    t0 = time.perf_counter()
    c, slaw, law_path, nonlocal_ = _prepare(case, law, overrides, model)
    if c.kind not in LAYER_KINDS:
        return _solve_2d(c, slaw, nonlocal_, out_dir, quiet, law_path, figure, t0)
    sol, prof, exact_prof = _layer_solution(c, slaw, nonlocal_, law_path)
    report_warnings(sol, quiet)
    if out_dir is not None:
        from .output import write_outputs

        write_outputs(out_dir, sol, prof, _vtu_1d(prof),
                      (lambda: _figure_1d(prof, exact_prof, f"{c.name}: {c.kind}" + (
                          f" (nonlocal, A = {nonlocal_[0].A:g})" if nonlocal_ else ""), sol["warnings"]))
                      if figure else None, t0)
    return sol
