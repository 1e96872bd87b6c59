"""Steady layer flows of the mu(I) rheology on a 1D mesh (scikit-fem ``MeshLine``, P1 or P2).

The unknown is the velocity ``u(y)`` along the flow, ``y`` across the layer
(``y = 0`` at the base). Momentum along ``x``, weak form: find ``u`` with the
wall values such that for every test function ``v`` vanishing on the walls::

    R(u; v) = int tau(u', P(y)) v' dy - int f(y) v dy = 0,

``tau`` the regularised shear stress of :class:`~granrheo.continuum.law.SolverLaw`
(``tau = mu(I) P_e u' / sqrt(u'^2 + delta^2)``, ``I = g_r / sqrt(P_e)``),
``P(y)`` the pressure from the normal momentum balance and ``f`` the body
force along the flow:

=============== ============================================ =========================== ===================
kind            P(y)                                         f(y)                        walls
=============== ============================================ =========================== ===================
plane_shear     P_wall                                       0                           u(0)=0, u(H)=V
shear_gravity   P_wall + int_y^H rho_s nu g                  0                           u(0)=0, u(H)=V
inclined_plane  int_y^depth rho_s nu g cos(theta)            rho_s nu g sin(theta)       u(0)=0, tau(depth)=0
vertical_chute  P_wall                                       rho_s nu g (x points down)  u(0)=0, u(W)=0
=============== ============================================ =========================== ===================

With ``density.mode = "dilatancy"``, ``nu = nu(I)`` at each quadrature point with
``I = I(|tau| / P)`` from the statically admissible stress (0 where rigid), and ``P``
integrated from it (spectrally within each element); the density is updated by a
fixed point around Newton until P and the body force no longer change (1e-12).

The pieces, one job each: :mod:`.layer_mesh` (uniform and graded nodes),
:mod:`.layer_stress` (the statically admissible stress before solving: yield points, existence of a
steady flow, the shear rate for the mesh grading), :mod:`.layer_fem` (basis, element kernels, density
fields), :mod:`.layer_result` (:class:`LayerResult`: evaluation, profiles, a posteriori error),
:mod:`.layer_newton` (Newton, continuation in ``delta``, the density
fixed point). This module sets a case up (:func:`layer_setup`) and drives them (:func:`solve_layer`):
mesh fitted to the predicted yield points (or read off a discrete solution when the stress cannot be
located before solving, ``solver.remesh_passes`` times), then the a posteriori error checked and delta
lowered until it meets ERROR_TARGET (or a warning says why not).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..config import ConfigError
from .layer_fem import LayerFEM, LayerSetup
from .layer_result import LayerResult
from .layer_mesh import layer_nodes
from .layer_newton import LayerSolver
from .layer_stress import chute_wall_stress, predicted_yield_points, shear_gravity_stress
from .law import NoSteadyFlow, SolverError, SolverLaw

#: the relative error of u and of its flux a layer solve aims at (a posteriori estimates,
#: :meth:`LayerResult.equilibrium_error`): the solver lowers delta until the regularisation part is below it,
#: and warns when it cannot or when the discretisation part is above it
ERROR_TARGET = 1e-4
#: at most this many reductions of delta (each by 10 to 1000)
MAX_TIGHTENING = 6
#: delta is not lowered below this fraction of the flow's shear-rate scale
DELTA_FLOOR_REL = 1e-12

__all__ = ["ERROR_TARGET", "LayerSetup", "LayerResult", "LayerFEM", "LayerSolver", "layer_setup", "layer_nodes",
           "solve_layer", "chute_wall_stress", "shear_gravity_stress", "predicted_yield_points"]


def layer_setup(case, slaw: SolverLaw) -> LayerSetup:
    fl = case.flow
    k = fl.kind
    if k == "plane_shear":
        return LayerSetup(k, fl.H, fl.V, 0.0, fl.P_wall, 0.0, False, fl.V / fl.H, "linear")
    if k == "shear_gravity":
        return LayerSetup(k, fl.H, fl.V, fl.gravity, fl.P_wall, 0.0, False, fl.V / fl.H, "linear")
    if k == "inclined_plane":
        th = math.radians(fl.angle_deg)
        mu = math.tan(th)
        I_flow = float(slaw.I_of_mu(mu))  # NoSteadyFlow above mu_2: say so before iterating
        scale = fl.gravity * math.cos(th) * fl.depth * slaw.grain_density
        return LayerSetup(k, fl.depth, None, fl.gravity * math.cos(th), 0.0, fl.gravity * math.sin(th), True,
                          max(math.sqrt(scale) * 0.3, 1e-6), "zero", max(1e6, 100.0 * I_flow))
    if k == "vertical_chute":
        nu = case.density.nu if case.density.mode == "constant" else float(slaw.nu(0.0))
        mu_w = slaw.grain_density * nu * fl.gravity * 0.5 * fl.W / fl.P_wall
        if case.density.mode == "constant":
            I_w = float(slaw.I_of_mu(mu_w))
        else:
            S_w, _ = chute_wall_stress(slaw, fl.W, fl.P_wall, fl.gravity, None)  # NoSteadyFlow if none
            I_w = float(slaw.I_of_mu(S_w / fl.P_wall))
        return LayerSetup(k, fl.W, 0.0, 0.0, fl.P_wall, fl.gravity, False, 0.3 * math.sqrt(fl.P_wall), "zero",
                          max(1e6, 100.0 * I_w))
    raise ValueError(f"not a layer flow: {k}")


def solve_layer(case, slaw: SolverLaw) -> LayerResult:
    """Solve a layer-flow case (a :class:`~granrheo.continuum.cases.Case`) with the law ``slaw``.

    Graded meshes with rigid zones: the continuation first stops at ``delta_mid = 1e-5 x`` the
    shear-rate scale, the yield points are read off that solution, the mesh is rebuilt with nodes on
    them, and the continuation goes on to ``solver.delta`` on the new mesh; then up to
    ``solver.remesh_passes - 1`` more passes at the final ``delta`` while the yield points still move.
    """
    t0 = time.perf_counter()
    setup = layer_setup(case, slaw)
    m = case.mesh
    o = case.solver
    nodes = layer_nodes(setup.L, m.n, m.grading, m.power, setup.free_surface)
    lay = LayerSolver(setup, nodes, m.order, slaw, case.density, o)
    fit = m.grading == "graded" and o.remesh_passes > 0 and slaw.mu_s > 0 and not slaw.partial_regularisation \
        and setup.kind in ("shear_gravity", "vertical_chute")
    # the statically admissible stress decides whether a steady flow exists (NoSteadyFlow if not), on any mesh
    try:
        predicted = predicted_yield_points(setup.kind, case, slaw)
    except ConfigError:
        raise
    except (ValueError, ArithmeticError) as exc:  # a root the quadratures could not bracket: solve without
        predicted = None
        prediction_failed = f"{type(exc).__name__}: {exc}"
    else:
        prediction_failed = ""
    exists = predicted is not None or setup.kind in ("plane_shear", "inclined_plane")
    if m.grading != "graded":
        predicted = None
    nu_init = None
    if predicted is not None:
        # the yield points are known before solving: fit the mesh to them and solve once (thin shear
        # zones are then resolved however thin: each flowing piece gets its share of the elements)
        yp, rigid, nu_init, shear_rate = predicted
        nodes = layer_nodes(setup.L, m.n, "graded", m.power, setup.free_surface, yp, rigid,
                            shear_rate=shear_rate if o.equidistribute else None)
        lay = LayerSolver(setup, nodes, m.order, slaw, case.density, o)
        fit = False
    d_mid = max(o.delta, 1e-5 * setup.gd_scale) if fit else None
    out = lay.solve(d_to=d_mid, nu0=None if nu_init is None else nu_init(lay.yq))
    total = out["iterations"]
    cont = list(out["log"])
    yp = lay.yield_points(out["P_nodes"], out["tau_nodes"])
    d_now = d_mid if fit else o.delta
    passes = 0
    while fit and passes < o.remesh_passes:
        passes += 1
        if not yp:
            if d_now > o.delta:
                out = lay.solve(u0=out["u"], nu0=out["nu_q"] if case.density.mode == "dilatancy" else None,
                                d_from=d_now * o.delta_factor)
                total += out["iterations"]
                cont += out["log"]
                d_now = o.delta
            break
        P_n, t_n, nd = out["P_nodes"], out["tau_nodes"], lay.nodes
        rigid = lambda y: abs(np.interp(y, nd, t_n)) < slaw.mu_s * np.interp(y, nd, P_n)  # noqa: E731
        nodes = layer_nodes(setup.L, m.n, "graded", m.power, setup.free_surface, yp, rigid)
        new = LayerSolver(setup, nodes, m.order, slaw, case.density, o)
        old = LayerResult(lay.nodes, m.order, out["u"], lay.basis.doflocs[0], lay.basis.element_dofs, slaw,
                          setup, 0, 0, 0, [], None, out["P_nodes"], out["tau_nodes"], [], 0)
        u0, _ = old.evaluate(new.basis.doflocs[0])
        nu0 = None
        if case.density.mode == "dilatancy":
            yq_mid = 0.5 * (lay.nodes[:-1] + lay.nodes[1:])
            nu0 = np.interp(new.yq, yq_mid, out["nu_q"].mean(axis=1))
        lay = new
        d_from = d_now * o.delta_factor if d_now > o.delta else o.delta
        out = lay.solve(u0=u0, nu0=nu0, d_from=d_from)
        d_now = o.delta
        total += out["iterations"]
        cont += [dict(d, remesh=passes) for d in out["log"]]
        new_yp = lay.yield_points(out["P_nodes"], out["tau_nodes"])
        moved = max((abs(a - b) for a, b in zip(new_yp, yp)), default=0.0) if len(new_yp) == len(yp) else np.inf
        yp = new_yp
        if moved < 1e-10 * setup.L:
            break
    if d_now > o.delta:  # no remeshing pass happened: finish the continuation
        out = lay.solve(u0=out["u"], nu0=out["nu_q"] if case.density.mode == "dilatancy" else None,
                        d_from=d_now * o.delta_factor)
        total += out["iterations"]
        cont += out["log"]
        yp = lay.yield_points(out["P_nodes"], out["tau_nodes"])
    if predicted is not None:
        yp = list(predicted[0])
    if math.isfinite(slaw.mu_2) and not exists:
        # existence not decided before solving: a discrete stress at mu_2 P means no steady flow (the uniform
        # stress is compared with the nodal pressure: when existence is known, a coarse top element may
        # carry S slightly above mu_2 P_wall, its quadrature pressures being larger)
        P_n = np.maximum(out["P_nodes"], slaw.P_floor)
        ratio = np.max(np.abs(out["tau_nodes"]) / P_n)
        if ratio >= slaw.mu_2 * (1 - 1e-9):
            raise NoSteadyFlow(f"no steady flow: the discrete solution needs a friction {ratio:.9g} at the limit "
                               f"mu_2 = {slaw.mu_2:.6g} (the loading asks for more than the law can sustain"
                               + (f"; the stress could not be located before solving: {prediction_failed})"
                                  if prediction_failed else ")"))
    dil = case.density.mode == "dilatancy"

    def result(lay, out):
        return LayerResult(nodes=lay.nodes, order=m.order, u_dofs=out["u"], doflocs=lay.basis.doflocs[0],
                           element_dofs=lay.basis.element_dofs, slaw=slaw, setup=setup, iterations=total,
                           residual=out["residual"], correction=out["correction"], continuation=cont,
                           nu_q=out["nu_q"], P_nodes=out["P_nodes"], tau_nodes=out["tau_nodes"], yield_points=yp,
                           wall_time_s=time.perf_counter() - t0, xq=lay.basis.quadrature[0][0], wq=lay.wq,
                           regularisation_error=lay.regularisation_error(out["u"], out["nu_q"]),
                           delta=lay.delta_final)

    res = result(lay, out)
    est = res.equilibrium_error()
    why_not = ""
    floor = DELTA_FLOOR_REL * setup.gd_scale
    stalled = False  # a smaller delta did not lower the estimate: the discretisation error dominates
    for _ in range(MAX_TIGHTENING):
        total_err = max(est["u_max_rel"], est["flux_rel"])
        if est["at_rest"] or total_err <= ERROR_TARGET:
            break
        # the delta-extrapolated estimate sets the step when it explains the error (the creep is then
        # linear in delta); otherwise (delta above the shear rates: no asymptotic regime yet) a factor 1e-3
        reg = res.regularisation_error
        factor = 0.1 * ERROR_TARGET / reg if reg is not None and reg >= 0.3 * total_err else 1e-3
        d_old = lay.delta_final
        d_new = max(floor, d_old * min(0.1, max(1e-3, factor)))
        if d_old <= floor * (1 + 1e-9):
            why_not = (f"delta is at its floor {floor:.2g} (1e-12 of the shear-rate scale of the flow: the tangent "
                       "of the rigid zones is then too stiff for double precision)")
            break
        new = None
        for d_try in dict.fromkeys([d_new, max(floor, 0.1 * d_old)]):  # a gentler step if the first fails
            lay.delta_final = d_try
            try:
                new = lay.solve(u0=out["u"], nu0=out["nu_q"] if dil else None, d_from=d_old * o.delta_factor)
                break
            except SolverError as exc:
                why_not = f"the solve at delta = {d_try:.2g} stopped ({exc})"
        if new is None:
            lay.delta_final = d_old
            break
        why_not = ""
        out = new
        total += out["iterations"]
        cont += [dict(d, tightened=True) for d in out["log"]]
        res = result(lay, out)
        est = res.equilibrium_error()
        if max(est["u_max_rel"], est["flux_rel"]) > 0.5 * total_err:
            stalled = True
            break
    res.warnings.extend(_error_warnings(res, est, why_not, stalled))
    res.error_estimate = est
    if res.regularisation_error is not None and not est["at_rest"]:
        # the regularisation part cannot exceed the whole error: outside the regime where the creep is
        # linear in delta the extrapolation overestimates it (4.2e-4 against 8.7e-5, a 1e-16 delta)
        res.regularisation_error = min(res.regularisation_error, max(est["u_max_rel"], est["flux_rel"]))
    res.wall_time_s = time.perf_counter() - t0
    return res


def _error_warnings(res, est: dict, why_not: str, stalled: bool) -> list[str]:
    """One line for each way the a posteriori estimates say the solution may be wrong (above ERROR_TARGET)."""
    d = res.delta
    if est["at_rest"]:
        u_max = float(np.max(np.abs(res.u_dofs)))
        return [f"the layer is at rest (|S| <= mu_s P everywhere): its velocity (max |u| = {u_max:.2g}) is the "
                f"creep of the regularisation (delta = {d:.2g}), not a flow"] if u_max > 0 else []
    e_u, e_q = est["u_max_rel"], est["flux_rel"]
    if max(e_u, e_q) <= ERROR_TARGET:
        return []
    what = f"the a posteriori error estimate of u is {e_u:.1e} of its maximum and of the flux {e_q:.1e}"
    if not stalled:
        return [f"{what}, from the regularisation (delta = {d:.2g}), which cannot be lowered further: "
                f"{why_not or 'the number of reductions of delta is exhausted'}"]
    return [f"{what}, above {ERROR_TARGET:g}: the mesh does not resolve the shear rate (steep near a wall at a "
            f"friction close to mu_2, or a thin shear zone); raise mesh.n"]
