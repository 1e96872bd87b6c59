"""2D incompressible mu(I) flows: Taylor-Hood P2/P1 on ``MeshTri`` (scikit-fem), Picard then Newton.

Unknowns: velocity ``u`` (P2, vector) and pressure ``p`` (P1, compressive positive). Equations
(steady, inertia neglected as in the layer flows)::

    -div(2 eta(|gamma_dot|, p) D(u)) + grad p = f,     div u = 0,
    |gamma_dot| = sqrt(2 D:D),  eta = mu(I) P_e / g_r  (granrheo.continuum.law.SolverLaw)

so that a simple shear ``u = (gamma_dot y, 0)`` has ``|gamma_dot| = gamma_dot`` and shear
stress ``mu(I) p``, the same law as the layer flows. Weak form, for test functions ``(v, q)``
vanishing where ``u`` is imposed::

    R_u(v) = int 2 eta D(u):D(v) - p div v - f.v  - (manufactured source),
    R_p(q) = -int q div u   (+ lambda int_Gamma q when the pressure level is imposed).

Newton's tangent (consistent): with ``g2 = 2 D:D``,
``J_uu = int 2 eta D(du):D(v) + 8 (d eta/d g2) (D:D(du)) (D:D(v))``,
``J_up = int 2 (d eta/dp) dp D:D(v) - dp div v``, ``J_pu = -int q div du``. A cold start
(u = 0, no pressure given) takes the Stokes flow with a constant viscosity as its guess, a few
Picard iterations (``eta`` frozen, evaluated at ``max(p, 0.05 max p)``) bring the iterate close,
then Newton with a step limit (pressure and shear rate) and backtracking on the residual norm,
continuation in ``delta`` refined where Newton fails; converged when ``|du|_inf <= rtol |u|_inf``
(:meth:`Stokes2D.solve`).

Boundary conditions: periodic along ``x`` (dof identification), Dirichlet on walls, natural
(traction free) on a free surface, and for a wall with an imposed normal stress its mean
pressure fixed by a Lagrange multiplier (``int_top p = P_wall L``; the multiplier vanishes for a
consistent solution since ``int div u = 0``).

Cases: ``manufactured`` (verification, observed orders), ``strip_*`` (the layer flows on a
periodic strip), ``shear_bump`` (plane shear over a bump on the bottom wall).
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, FacetBasis, LinearForm,
                   MeshTri)
from skfem.helpers import ddot, div, dot, sym_grad

from .. import __version__
from .law import SolverError, SolverLaw


# ------------------------------------------------------------------ forms
@BilinearForm
def _a_uu(u, v, w):
    Dk = w["Dk"]
    Du, Dv = sym_grad(u), sym_grad(v)
    return 2.0 * w["eta"] * ddot(Du, Dv) + 8.0 * w["deta_dg2"] * ddot(Dk, Du) * ddot(Dk, Dv)


@BilinearForm
def _a_uu_picard(u, v, w):
    return 2.0 * w["eta"] * ddot(sym_grad(u), sym_grad(v))


@BilinearForm
def _a_up(p, v, w):  # trial p, test v
    return 2.0 * w["deta_dp"] * p * ddot(w["Dk"], sym_grad(v)) - p * div(v)


@BilinearForm
def _a_up_picard(p, v, w):
    return -p * div(v)


@BilinearForm
def _a_pu(u, q, w):  # trial u, test q
    return -q * div(u)


@LinearForm
def _r_u(v, w):
    return 2.0 * w["eta"] * ddot(w["Dk"], sym_grad(v)) - w["pk"] * div(v) - dot(w["f"], v) - ddot(w["sig"], sym_grad(v))


@LinearForm
def _r_p(q, w):
    return -q * w["divu"]


class Stokes2D:
    """A 2D mu(I) problem on a mesh: bases, constraints, Picard/Newton.

    ``f(x) -> (2, ...)`` body force; ``dirichlet``: list of (dofs, values); ``periodic_L``: period in x
    or None; ``gauge``: None or (facet indicator, mean pressure); ``source``: None or a function
    ``(x) -> (sigma_dev (2, 2, ...), p)`` of a manufactured solution whose weak divergence is added.
    """

    def __init__(self, mesh: MeshTri, slaw: SolverLaw, body_force=None, intorder: int = 4):
        self.mesh = mesh
        self.slaw = slaw
        self.ub = Basis(mesh, ElementVector(ElementTriP2()), intorder=intorder)
        self.pb = self.ub.with_element(ElementTriP1())
        self.Nu, self.Np = self.ub.N, self.pb.N
        self.N = self.Nu + self.Np
        x = self.ub.global_coordinates()
        self.f = np.zeros((2,) + np.asarray(x[0]).shape) if body_force is None else body_force(np.asarray(x))
        self.src = None
        self.D = np.zeros(0, dtype=int)
        self.Dval = np.zeros(0)
        self.T = sp.identity(self.N, format="csr")
        self.gauge = None

    # --- constraints
    def set_dirichlet(self, dofs, values):
        self.D = np.concatenate([self.D, np.asarray(dofs, dtype=int)])
        self.Dval = np.concatenate([self.Dval, np.asarray(values, dtype=float)])

    def set_periodic(self, L: float):
        """Identify the dofs at ``x = L`` with those at ``x = 0`` (same component, same y)."""
        target = np.arange(self.N)
        for basis, offset, comps in ((self.ub, 0, self.ub.split_indices()), (self.pb, self.Nu, [np.arange(self.Np)])):
            loc = basis.doflocs
            for idx in comps:
                xs = loc[0, idx]
                left = idx[np.isclose(xs, 0.0)]
                right = idx[np.isclose(xs, L)]
                ly = loc[1, left]
                order = np.argsort(ly)
                for r in right:
                    j = np.searchsorted(ly[order], loc[1, r])
                    cand = [c for c in (j - 1, j, j + 1) if 0 <= c < left.size]
                    best = min(cand, key=lambda c: abs(ly[order][c] - loc[1, r]))
                    if abs(ly[order][best] - loc[1, r]) > 1e-9 * max(1.0, abs(loc[1, r])):
                        raise ValueError("periodic mesh: no matching dof on the left boundary")
                    target[offset + r] = offset + left[order][best]
        keep = np.unique(target)
        red = np.searchsorted(keep, target)
        self.T = sp.csr_matrix((np.ones(self.N), (np.arange(self.N), red)), shape=(self.N, keep.size))

    def set_pressure_gauge(self, facets, mean_p: float):
        """Impose ``int_facets p ds = mean_p |facets|`` with a Lagrange multiplier."""
        fb = FacetBasis(self.mesh, ElementTriP1(), facets=facets)
        c = LinearForm(lambda q, w: q).assemble(fb)
        length = float(c.sum())
        self.gauge = (np.concatenate([np.zeros(self.Nu), c]), mean_p * length)

    def set_source(self, exact_fn):
        """Manufactured solution ``exact_fn(x) -> (u (2, ...), grad u (2, 2, ...), p (...))``: its stress is the source."""
        x = np.asarray(self.ub.global_coordinates())
        u_e, G_e, p_e = exact_fn(x)
        D_e = 0.5 * (G_e + np.swapaxes(G_e, 0, 1))
        g2 = 2.0 * np.einsum("ij...,ij...->...", D_e, D_e)
        eta_e = self.slaw.eta(np.sqrt(g2), p_e)
        sig = 2.0 * eta_e * D_e
        sig = sig - p_e * np.eye(2)[:, :, None, None]
        self.src = sig
        self.exact = exact_fn

    # --- assembly
    def _fields(self, x, p_min: float | None = None, eta_const: float | None = None):
        """Fields at the quadrature points. ``p_min``: the viscosity is evaluated at ``max(p, p_min)``
        (the Picard safeguard); ``eta_const``: a constant viscosity (the Stokes initial guess)."""
        u, p = x[:self.Nu], x[self.Nu:self.Nu + self.Np]
        uk = self.ub.interpolate(u)
        pk = self.pb.interpolate(p)
        Dk = sym_grad(uk)
        g2 = np.asarray(2.0 * ddot(Dk, Dk))
        if eta_const is not None:
            eta = np.full_like(g2, eta_const)
            deta_dg2 = deta_dp = np.zeros_like(g2)
        else:
            pe = np.asarray(pk) if p_min is None else np.maximum(np.asarray(pk), p_min)
            eta, deta_dg2, deta_dp = self.slaw.eta_derivatives(g2, pe)
        return dict(Dk=Dk, pk=pk, eta=eta, deta_dg2=deta_dg2, deta_dp=deta_dp, divu=div(uk), g2=g2)

    def residual(self, x, fl=None):
        fl = fl or self._fields(x)
        src = self.src if self.src is not None else np.zeros((2, 2) + np.asarray(fl["eta"]).shape)
        ru = _r_u.assemble(self.ub, Dk=fl["Dk"], eta=fl["eta"], pk=fl["pk"], f=self.f, sig=src)
        rp = _r_p.assemble(self.pb, divu=fl["divu"])
        return np.concatenate([ru, rp]), fl

    def jacobian(self, fl, picard=False):
        if picard:
            Auu = _a_uu_picard.assemble(self.ub, eta=fl["eta"])
            Aup = _a_up_picard.assemble(self.pb, self.ub)
        else:
            Auu = _a_uu.assemble(self.ub, Dk=fl["Dk"], eta=fl["eta"], deta_dg2=fl["deta_dg2"])
            Aup = _a_up.assemble(self.pb, self.ub, Dk=fl["Dk"], deta_dp=fl["deta_dp"])
        Apu = _a_pu.assemble(self.ub, self.pb)
        return sp.bmat([[Auu, Aup], [Apu, None]], format="csr")

    def _step(self, x, J, r, lam):
        """Solve the constrained, periodic, Dirichlet-reduced linear system for the correction."""
        T = self.T
        K = (T.T @ J @ T).tocsr()
        b = -(T.T @ r)
        nred = K.shape[0]
        # Dirichlet rows in the reduced numbering
        red_of = T.indices  # full dof -> reduced index (one nonzero per row)
        Dred = np.unique(red_of[self.D]) if self.D.size else np.zeros(0, dtype=int)
        free = np.setdiff1d(np.arange(nred), Dred)
        if self.gauge is not None:
            c_full, target = self.gauge
            c = T.T @ c_full
            cur = float(c_full @ x)
            # bordered system [[K, c], [c^T, 0]] on the free dofs; the multiplier lam enters the p rows
            Kf = K[free][:, free]
            cf = c[free][:, None]
            A = sp.bmat([[Kf, sp.csr_matrix(cf)], [sp.csr_matrix(cf.T), None]], format="csc")
            rhs = np.concatenate([b[free] - c[free] * lam, [target - cur]])
            sol = spsolve(A, rhs)
            dxr = np.zeros(nred)
            dxr[free] = sol[:-1]
            return T @ dxr, sol[-1]
        dxr = np.zeros(nred)
        dxr[free] = spsolve(K[free][:, free].tocsc(), b[free])
        return T @ dxr, 0.0

    def _full_residual(self, x, lam, fl=None):
        r, fl = self.residual(x, fl)
        if self.gauge is not None:
            r = r + lam * self.gauge[0]
        return r, fl

    def _res_norm(self, r):
        rr = self.T.T @ r
        red_of = self.T.indices
        mask = np.ones(rr.size, dtype=bool)
        if self.D.size:
            mask[np.unique(red_of[self.D])] = False
        return float(np.linalg.norm(rr[mask]))

    # --- the three stages of a solve
    def _linear_solve(self, x, lam, fl):
        """The frozen-viscosity (Stokes) problem with the viscosity of ``fl``, solved for the new iterate."""
        r, fl = self._full_residual(x, lam, fl)
        dx, dlam = self._step(x, self.jacobian(fl, picard=True), r, lam)
        if not np.all(np.isfinite(dx)):
            raise SolverError(f"2D: non-finite Stokes/Picard iterate at delta = {self.slaw.delta:.3g}")
        return x + dx, lam + dlam, dx

    def stokes_guess(self, x, lam=0.0):
        """Cold start: the Stokes flow with a constant viscosity (1) and the same data.

        The pressure of a Stokes flow is the hydrostatic one in a layer and the data's own level
        elsewhere: a positive pressure field to evaluate the mu(I) viscosity at."""
        x, lam, _ = self._linear_solve(x, lam, self._fields(x, eta_const=1.0))
        return x, lam

    def picard(self, x, lam, n_max: int, tol: float = 1e-2):
        """Picard iterations (viscosity frozen at the last iterate), the viscosity evaluated at
        ``max(p, 0.05 max p)`` so that an iterate with a negative pressure somewhere cannot make it
        vanish; stops when ``|du|_inf <= tol |u|_inf``. Returns ``(x, lam, iterations, last change)``."""
        change = np.inf
        k = 0
        for k in range(1, n_max + 1):
            p = x[self.Nu:self.Nu + self.Np]
            p_min = 0.05 * max(float(np.max(p)), 0.0) or None
            x, lam, dx = self._linear_solve(x, lam, self._fields(x, p_min=p_min))
            change = float(np.max(np.abs(dx[:self.Nu])) / max(np.max(np.abs(x[:self.Nu])), 1e-300))
            if change <= tol:
                break
        return x, lam, k, change

    def _step_limit(self, x, dx, fl) -> float:
        """Largest step in (0, 1] along the Newton correction that keeps the iterate meaningful:
        the pressure may fall by at most 75 % where it is not already near zero (a negative pressure
        makes the viscosity vanish and the velocity run away), and no quadrature point's shear rate
        may grow by more than ``4 (|gamma_dot| + delta)`` (a bounded stress law makes longer steps
        meaningless; the same trust region as the layer flows)."""
        p = x[self.Nu:self.Nu + self.Np]
        dp = dx[self.Nu:self.Nu + self.Np]
        s = 1.0
        pmax = float(np.max(np.abs(p)))
        sel = (p > 1e-3 * pmax) & (dp < 0)
        if np.any(sel):
            s = min(s, float(np.min(0.75 * p[sel] / -dp[sel])))
        D = sym_grad(self.ub.interpolate(dx[:self.Nu]))
        dg = np.sqrt(np.asarray(2.0 * ddot(D, D)))
        gd = np.sqrt(fl["g2"])
        bound = 4.0 * (gd + self.slaw.delta)
        big = dg > bound
        if np.any(big):
            s = min(s, float(np.min(bound[big] / dg[big])))
        return s

    def newton(self, x, lam, rtol: float, max_newton: int):
        """Newton with the consistent tangent, the step limit of :meth:`_step_limit` and backtracking
        on the residual norm. Returns ``(x, lam, iterations, |R|, |du|/|u|)``; raises SolverError."""
        r, fl = self._full_residual(x, lam)
        rn = self._res_norm(r)
        u_scale0 = max(np.max(np.abs(x[:self.Nu])), 1e-300)
        rel = np.inf
        for it in range(1, max_newton + 1):
            J = self.jacobian(fl)
            dx, dlam = self._step(x, J, r, lam)
            if not np.all(np.isfinite(dx)):
                raise SolverError(f"2D Newton: non-finite correction at delta = {self.slaw.delta:.3g}")
            rel_full = float(np.max(np.abs(dx[:self.Nu])) / max(np.max(np.abs(x[:self.Nu])), 1e-300))
            if rel_full <= rtol:  # the correction is negligible already (the residual may be at round-off)
                xn = x + dx
                rn_new, _ = self._full_residual(xn, lam + dlam)
                return xn, lam + dlam, it, self._res_norm(rn_new), rel_full
            step = self._step_limit(x, dx, fl)
            for _ in range(40):
                xn = x + step * dx
                rn_new, fln = self._full_residual(xn, lam + step * dlam)
                nn = self._res_norm(rn_new)
                if np.isfinite(nn) and nn <= (1 - 1e-4 * step) * rn:
                    break
                step *= 0.5
            else:
                if not (np.isfinite(nn) and nn <= rn * (1 + 1e-12)):
                    raise SolverError(f"2D Newton: no decrease of the residual along the correction at delta = "
                                      f"{self.slaw.delta:.3g} (|R| = {rn:.3g})")
            x, lam, r, fl, rn = xn, lam + step * dlam, rn_new, fln, nn
            scale = max(np.max(np.abs(x[:self.Nu])), 1e-300)
            rel = float(np.max(np.abs(dx[:self.Nu])) / scale)
            if not np.isfinite(rn):
                raise SolverError(f"2D Newton: non-finite residual at delta = {self.slaw.delta:.3g}")
            if scale > 1e8 * u_scale0:
                raise SolverError(f"2D Newton diverged at delta = {self.slaw.delta:.3g} (|u| grew to {scale:.3g})")
            if rel <= rtol and step == 1.0:
                return x, lam, it, rn, rel
        raise SolverError(f"2D Newton did not converge in {max_newton} iterations at delta = "
                          f"{self.slaw.delta:.3g} (|du|/|u| = {rel:.3g}, |R| = {rn:.3g})")

    def solve(self, x0=None, deltas=(None,), picard: int = 6, rtol: float = 1e-10, max_newton: int = 50,
              log=None, max_refinements: int = 8):
        """Solve for ``delta`` going through ``deltas`` (None: the law's own delta).

        ``x0 = None`` is a cold start: the Stokes flow with a constant viscosity and the data (velocity on
        the walls, body force, source, pressure gauge), then ``picard`` Picard iterations (fewer if they
        settle), then Newton at each ``delta`` of the continuation. When Newton fails at the first
        ``delta``, more Picard iterations (``max(20, 4 picard)``) and a second try; when it fails at a later
        one, the continuation goes back to the last converged ``delta`` and inserts the geometric mean, up
        to ``max_refinements`` times.
        """
        x = np.zeros(self.N) if x0 is None else np.array(x0, dtype=float)
        x[self.D] = self.Dval
        lam = 0.0
        base = self.slaw
        total = 0
        log = [] if log is None else log
        queue = [base.delta if d is None else float(d) for d in deltas]
        last_delta = queue[-1]
        try:
            self.slaw = base.with_delta(queue[0])
            if x0 is None:
                x, lam = self.stokes_guess(x, lam)
                total += 1
                log.append({"stage": "stokes", "iterations": 1})
            if picard:
                x, lam, k, change = self.picard(x, lam, picard)
                total += k
                log.append({"stage": "picard", "delta": self.slaw.delta, "iterations": k, "change": change})
            d_done = None
            refinements = 0
            x_start, lam_start, more_picard, k_more = x.copy(), lam, False, 0
            while queue:
                d = queue[0]
                self.slaw = base.with_delta(d)
                final = len(queue) == 1 and d == last_delta
                try:
                    xn, lamn, it, rn, rel = self.newton(x, lam, rtol if final else max(rtol, 1e-6), max_newton)
                except SolverError as exc:
                    log.append({"delta": d, "failed": str(exc)})
                    if d_done is None:
                        # the first delta: more Picard iterations from where the last ones stopped, once
                        if more_picard:
                            raise SolverError(f"{exc}, also after {k_more} more Picard iterations (try a larger "
                                              "solver.delta_start or solver.picard)") from None
                        more_picard = True
                        x, lam, k_more, change = self.picard(x_start, lam_start, max(20, 4 * picard), tol=1e-3)
                        total += k_more
                        log.append({"stage": "picard", "delta": d, "iterations": k_more, "change": change})
                        continue
                    if refinements >= max_refinements:
                        raise SolverError(f"{exc}; the continuation in delta was refined {refinements} times "
                                          "without success (try a larger solver.delta or more elements)") from None
                    refinements += 1
                    queue.insert(0, math.sqrt(d * d_done))
                    continue
                total += it
                x, lam = xn, lamn
                d_done = d
                queue.pop(0)
                log.append({"delta": d, "iterations": it, "residual": rn, "correction": rel})
        finally:
            self.slaw = base
        self.iterations = total
        self.log = log
        self.lam = lam
        return x

    # --- post-processing
    def split(self, x):
        return x[:self.Nu], x[self.Nu:self.Nu + self.Np]

    def errors_against(self, x, exact_fn):
        """L2 errors of u and p and H1 seminorm of u against an exact solution (quadrature of the bases)."""
        u, p = self.split(x)
        X = np.asarray(self.ub.global_coordinates())
        u_e, G_e, p_e = exact_fn(X)
        uh = self.ub.interpolate(u)
        ph = self.pb.interpolate(p)
        dx = self.ub.dx
        eu = np.asarray(uh) - u_e
        eg = np.asarray(uh.grad) - G_e
        ep = np.asarray(ph) - p_e
        return {"u_L2": float(np.sqrt(np.sum(np.sum(eu**2, axis=0) * dx))),
                "u_H1": float(np.sqrt(np.sum(np.sum(eg**2, axis=(0, 1)) * dx))),
                "p_L2": float(np.sqrt(np.sum(ep**2 * dx)))}


# ------------------------------------------------------------------ manufactured solution
def manufactured_exact(amplitude: float = 1.0):
    """Divergence-free ``u = A (sin(pi x) cos(pi y), -cos(pi x) sin(pi y))``, ``p = 2 + x y`` (positive)."""
    A = amplitude
    pi = math.pi

    def fn(X):
        x, y = X[0], X[1]
        u = A * np.array([np.sin(pi * x) * np.cos(pi * y), -np.cos(pi * x) * np.sin(pi * y)])
        G = A * pi * np.array([[np.cos(pi * x) * np.cos(pi * y), -np.sin(pi * x) * np.sin(pi * y)],
                               [np.sin(pi * x) * np.sin(pi * y), -np.cos(pi * x) * np.cos(pi * y)]])
        p = 2.0 + x * y
        return u, G, p

    return fn


def solve_manufactured(slaw: SolverLaw, n: int, amplitude: float = 0.2, picard: int = 6, rtol: float = 1e-10,
                       warm: bool = False, deltas=(None,)):
    """Unit square, ``n x n`` cells (2 triangles each); u imposed on the left, right and bottom sides, the
    exact traction on the top side (so the pressure level is fixed by the flow itself).

    ``warm = False`` (default): a cold start (Stokes guess, Picard, Newton; see :meth:`Stokes2D.solve`);
    ``warm = True``: Newton from the nodal interpolant of the exact solution (to check the discretisation
    error alone)."""
    mesh = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    prob = Stokes2D(mesh, slaw)
    ex = manufactured_exact(amplitude)
    prob.set_source(ex)
    dofs = prob.ub.get_dofs(lambda x: np.isclose(x[0], 0) | np.isclose(x[0], 1) | np.isclose(x[1], 0)).all()
    loc = prob.ub.doflocs[:, dofs]
    u_e, _, _ = ex(loc[:, None, :])
    comp = np.zeros(prob.Nu, dtype=int)
    comp[prob.ub.split_indices()[1]] = 1
    vals = u_e[comp[dofs], 0, np.arange(dofs.size)]
    prob.set_dirichlet(dofs, vals)
    x0 = None
    if warm:
        x0 = np.zeros(prob.N)
        allu = np.arange(prob.Nu)
        ue_all, _, pe = ex(prob.ub.doflocs[:, None, :])
        comp_all = np.zeros(prob.Nu, dtype=int)
        comp_all[prob.ub.split_indices()[1]] = 1
        x0[:prob.Nu] = ue_all[comp_all, 0, allu]
        _, _, pe = ex(prob.pb.doflocs[:, None, :])
        x0[prob.Nu:] = pe[0]
    t0 = time.perf_counter()
    x = prob.solve(x0=x0, picard=0 if warm else picard, rtol=rtol, deltas=deltas)
    wall = time.perf_counter() - t0
    err = prob.errors_against(x, ex)
    return prob, x, err, wall


# ------------------------------------------------------------------ layer flows on a periodic strip
def strip_nodes(H, n, surface_power=None):
    s = np.linspace(0, 1, n + 1)
    if surface_power:
        s = 1 - (1 - s) ** surface_power
    return H * s


def solve_strip(slaw: SolverLaw, kind: str, L: float, H: float, n: int, nx: int = 2, angle_deg: float = 24.0,
                V: float = 3.0, P_wall: float = 1.0, gravity: float = 1.0, nu: float = 0.8,
                deltas=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6), grading_power=None, rtol=1e-10, picard=6,
                cold=True):
    """A layer flow on the periodic strip ``[0, L] x [0, H]`` (y across, flow along x).

    ``cold = True`` (default): a cold start (u = 0, the Stokes guess, Picard, Newton); ``False``: Newton from
    u = 0 and the hydrostatic pressure."""
    rho = slaw.grain_density * nu
    if kind == "strip_inclined_plane":
        th = math.radians(angle_deg)
        g = (gravity * math.sin(th), -gravity * math.cos(th))
        ynodes = strip_nodes(H, n, grading_power)
    elif kind in ("strip_shear_gravity", "strip_plane_shear"):
        g = (0.0, -gravity if kind == "strip_shear_gravity" else 0.0)
        ynodes = strip_nodes(H, n)
    else:
        raise ValueError(kind)
    mesh = MeshTri.init_tensor(np.linspace(0, L, nx + 1), ynodes)

    def body(X):
        return np.array([np.full(X.shape[1:], rho * g[0]), np.full(X.shape[1:], rho * g[1])])

    prob = Stokes2D(mesh, slaw, body_force=body)
    prob.set_periodic(L)
    bottom = prob.ub.get_dofs(lambda x: np.abs(x[1]) <= 1e-12 * H).all()
    prob.set_dirichlet(bottom, np.zeros(bottom.size))
    x0 = np.zeros(prob.N)
    ploc = prob.pb.doflocs
    if kind == "strip_inclined_plane":
        x0[prob.Nu:] = rho * gravity * math.cos(math.radians(angle_deg)) * (H - ploc[1]) + 1e-3
    else:
        top = prob.ub.get_dofs(lambda x: np.abs(x[1] - H) <= 1e-12 * H)
        tall = top.all()
        comp1 = np.isin(tall, prob.ub.split_indices()[0])
        prob.set_dirichlet(tall, np.where(comp1, V, 0.0))
        prob.set_pressure_gauge(mesh.facets_satisfying(lambda x: np.abs(x[1] - H) <= 1e-12 * H), P_wall)
        x0[prob.Nu:] = P_wall + rho * (-g[1]) * (H - ploc[1])
    t0 = time.perf_counter()
    x = prob.solve(x0=None if cold else x0, deltas=deltas, picard=picard, rtol=rtol)
    return prob, x, time.perf_counter() - t0


def strip_profile(prob: Stokes2D, x, L: float):
    """u_x(y) and p(y) at the velocity dofs of the line x = L/2 (midway through the strip) or x = 0."""
    u, p = prob.split(x)
    i1 = prob.ub.split_indices()[0]
    loc = prob.ub.doflocs[:, i1]
    sel = np.isclose(loc[0], 0.0)
    order = np.argsort(loc[1, sel])
    y = loc[1, sel][order]
    ux = u[i1][sel][order]
    ploc = prob.pb.doflocs
    ps = np.isclose(ploc[0], 0.0)
    po = np.argsort(ploc[1, ps])
    return y, ux, ploc[1, ps][po], p[ps][po]


# ------------------------------------------------------------------ case driver
def solve_case_2d(c, slaw: SolverLaw, out_dir=None, quiet=True, t0=None, law_path=None, figure=True):
    from .exact import inclined_plane, plane_shear, shear_gravity

    t0 = time.perf_counter() if t0 is None else t0
    fl = c.flow
    from ..config import to_table

    flow_rec = dict(to_table(fl), grain_density=slaw.grain_density, density_mode="constant", nu=c.density.nu,
                    bulk_density=slaw.grain_density * c.density.nu)
    sol = {"case": c.to_table(), "kind": c.kind, "dimension": 2, "flow": flow_rec, "law": slaw.describe()}
    nd = c.density.nu
    deltas = _deltas(c)
    if c.kind == "manufactured":
        prob, x, err, wall = solve_manufactured(slaw, c.mesh.n, fl.amplitude, picard=c.solver.picard,
                                                rtol=max(c.solver.rtol, 1e-12))
        sol["error"] = err
        ex_prof = None
    elif c.kind.startswith("strip_"):
        H = fl.depth
        prob, x, wall = solve_strip(slaw, c.kind, fl.L, H, c.mesh.n, nx=c.mesh.n_x or 2, angle_deg=fl.angle_deg,
                                    V=fl.V, P_wall=fl.P_wall, gravity=fl.gravity, nu=nd, deltas=deltas,
                                    grading_power=c.mesh.power if c.mesh.grading == "graded" else None,
                                    rtol=max(c.solver.rtol, 1e-12), picard=c.solver.picard)
        y, ux, yp, pp = strip_profile(prob, x, fl.L)
        if c.kind == "strip_inclined_plane":
            ex = inclined_plane(slaw, H, fl.angle_deg, fl.gravity, "constant", nd)
        elif c.kind == "strip_shear_gravity":
            ex = shear_gravity(slaw, H, fl.V, fl.P_wall, fl.gravity, "constant", nd)
        else:
            ex = plane_shear(slaw, H, fl.V, fl.P_wall, "constant", nd)
        ue = ex.u(y)
        pe = ex.profiles(yp)["P"]
        p_err = float(np.max(np.abs(pp - pe)) / max(np.max(np.abs(pe)), 1e-300))
        sol["error"] = {"u_max_rel": float(np.max(np.abs(ux - ue)) / np.max(np.abs(ue))),
                        "P_max_rel": p_err, "p_max_rel": p_err}  # (p_max_rel: the name before P_max_rel)
        sol["exact"] = {k: v for k, v in ex.info.items()}
        ex_prof = ex.profiles(np.linspace(0, H, 300))
    elif c.kind == "shear_bump":
        prob, x, wall = solve_bump(slaw, fl, c.mesh.n, c.mesh.n_x, nu=nd, deltas=deltas,
                                   rtol=max(c.solver.rtol, 1e-12), picard=c.solver.picard)
        ex_prof = None
    else:
        raise ValueError(f"unknown 2D kind {c.kind}")
    from .extrapolation import extrapolation_record

    pf = _point_fields(prob, x)
    area = np.zeros(prob.mesh.p.shape[1])
    pt = prob.mesh.p[:, prob.mesh.t]  # (2, 3, n_tri)
    tri_area = 0.5 * np.abs((pt[0, 1] - pt[0, 0]) * (pt[1, 2] - pt[1, 0]) - (pt[0, 2] - pt[0, 0]) * (pt[1, 1] - pt[1, 0]))
    np.add.at(area, prob.mesh.t.ravel(), np.repeat(tri_area[None, :], 3, axis=0).ravel())
    area /= 3.0
    flowing = (pf["mu_norm"] > slaw.mu_s) & (pf["P"] > 0)
    extra = extrapolation_record(slaw, pf["I"], flowing, area, c.density.mode, "area")
    n_tri = int(prob.mesh.t.shape[1])
    sol.update({"mesh": {"elements": n_tri, "triangles": n_tri, "element": "P2/P1 Taylor-Hood",
                         "dofs": int(prob.N)},
                "iterations": prob.iterations, "continuation": prob.log, "residual": prob.log[-1]["residual"],
                "correction": prob.log[-1]["correction"], "wall_time_s": wall,
                "u_max": float(np.max(np.hypot(pf["u"], pf["v"]))), "delta": float(deltas[-1]),
                "yield_points": None, "creep_rel": None, "regularisation_error": None, "error_estimate": None,
                "extrapolation": extra, "warnings": list(extra["warnings"]), "version": __version__})
    if law_path is not None:
        sol["law_path"] = law_path
    from .solve import report_warnings

    report_warnings(sol, quiet)
    if out_dir is not None:
        from .output import write_outputs

        prof = _profiles_2d(prob, pf, c)
        write_outputs(out_dir, sol, prof, _vtu_2d(prob, pf),
                      (lambda: _figure_2d(prob, pf, prof, ex_prof, f"{c.name}: {c.kind}")) if figure else None, t0)
    return sol


def _deltas(c):
    o = c.solver
    d0 = o.delta_start if o.delta_start > 0 else 0.1
    out = []
    d = max(d0, o.delta)
    while d > o.delta * (1 + 1e-12):
        out.append(d)
        d *= max(o.delta_factor, 0.1)
    out.append(o.delta)
    return tuple(out)


def _point_fields(prob: Stokes2D, x):
    """Fields at the mesh vertices: velocity and pressure (nodal values), and the P1 L2 projections of
    the shear-rate magnitude ``sqrt(2 D:D)``, of ``du_x/dy`` and of the deviatoric stress ``2 eta D``."""
    u, p = prob.split(x)
    ux = u[prob.ub.nodal_dofs[0]]
    uy = u[prob.ub.nodal_dofs[1]]
    pv = p[prob.pb.nodal_dofs[0]]
    p1 = prob.pb
    M = BilinearForm(lambda a, b, w: a * b).assemble(p1).tocsc()
    uk = prob.ub.interpolate(u)
    D = sym_grad(uk)
    g2 = 2.0 * np.asarray(ddot(D, D))
    pk = np.asarray(prob.pb.interpolate(p))
    eta = prob.slaw.eta(np.sqrt(g2), pk)
    G = np.asarray(uk.grad)

    def project(q):
        rhs = LinearForm(lambda v, w: w["q"] * v).assemble(p1, q=q)
        return spsolve(M, rhs)[p1.nodal_dofs[0]]

    gv = project(np.sqrt(g2))
    Pe, _ = prob.slaw.P_eff(pv)
    I = np.abs(gv) / np.sqrt(Pe)
    tau_xy = project(2.0 * eta * np.asarray(D[0][1]))
    tau_xx = project(2.0 * eta * np.asarray(D[0][0]))
    tau_yy = project(2.0 * eta * np.asarray(D[1][1]))
    dudy = project(G[0, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        mu_norm = np.sqrt(tau_xy**2 + 0.25 * (tau_xx - tau_yy) ** 2) / pv
        mu = np.where(pv > 0, tau_xy / np.where(pv > 0, pv, 1.0), np.nan)
    return dict(u=ux, v=uy, P=pv, gamma_dot=dudy, gamma_dot_norm=gv, I=I, S=tau_xy, tau_xx=tau_xx, tau_yy=tau_yy,
                mu=mu, mu_norm=mu_norm)


def _profiles_2d(prob, pf, c):
    """The profile names of docs/continuum.md ("Profiles") on the line x = 0 (strip) or x = L/2 (bump),
    DEM sign conventions (compressive positive): ``S = 2 eta D_xy``, ``sigma_xy = -S``,
    ``sigma_xx = P - 2 eta D_xx``, ``sigma_yy = P - 2 eta D_yy``, ``P = p = (sigma_xx + sigma_yy) / 2``,
    ``mu = S / P``, ``gamma_dot = du_x/dy`` (signed), ``gamma_dot_norm = sqrt(2 D:D)``,
    ``I = gamma_dot_norm / sqrt(P_e)``, ``mu_norm`` the stress ratio (deviatoric stress norm over P)."""
    pts = prob.mesh.p
    xs = np.unique(np.round(pts[0], 10))
    x_line = xs[np.argmin(np.abs(xs - (0.5 * (xs.min() + xs.max()) if c.kind == "shear_bump" else 0.0)))]
    sel = np.isclose(pts[0], x_line)
    o = np.argsort(pts[1, sel])

    def on(a):
        return np.asarray(a)[sel][o]

    y = on(pts[1])
    P = on(pf["P"])
    S = on(pf["S"])
    prof = {"y": y, "u": on(pf["u"]), "v": on(pf["v"]), "P": P,
            "sigma_xx": P - on(pf["tau_xx"]), "sigma_yy": P - on(pf["tau_yy"]), "S": S, "sigma_xy": -S,
            "mu": on(pf["mu"]), "mu_norm": on(pf["mu_norm"]), "I": on(pf["I"]), "gamma_dot": on(pf["gamma_dot"]),
            "gamma_dot_norm": on(pf["gamma_dot_norm"]), "nu": np.full_like(y, c.density.nu),
            "x_line": np.array(x_line), "y_wall": np.array(y[0])}
    return prof


def _vtu_2d(prob, pf):
    """field.vtu of a 2D solve: the profile names as point data at the vertices, ``velocity``, and ``p``
    (the name of the pressure before ``P``)."""
    vel = np.column_stack([pf["u"], pf["v"], np.zeros_like(pf["u"])])
    data = {k: pf[k] for k in ("u", "v", "P", "S", "mu", "mu_norm", "I", "gamma_dot", "gamma_dot_norm")}
    data.update(velocity=vel, p=pf["P"], sigma_xy=-pf["S"], sigma_xx=pf["P"] - pf["tau_xx"],
                sigma_yy=pf["P"] - pf["tau_yy"])
    return prob.mesh.p.T, [("triangle", prob.mesh.t.T)], data


def _figure_2d(prob, pf, prof, ex_prof, title):
    from matplotlib.tri import Triangulation

    from .output import figure_backend

    plt = figure_backend()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [2.2, 1]})
    tri = Triangulation(prob.mesh.p[0], prob.mesh.p[1], prob.mesh.t.T)
    speed = np.hypot(pf["u"], pf["v"])
    cs = ax[0].tripcolor(tri, speed, shading="gouraud", cmap="viridis")
    fig.colorbar(cs, ax=ax[0], label="|u|")
    ax[0].set_aspect("equal")
    ax[0].set_xlabel("x (d)")
    ax[0].set_ylabel("y (d)")
    ax[1].plot(prof["u"], prof["y"], lw=2, label="FEM (line)")
    if ex_prof is not None:
        ax[1].plot(ex_prof["u"], ex_prof["y"], "k--", lw=1, label="exact layer flow")
    ax[1].set_xlabel("u")
    ax[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ shear over a bump
def bump_mesh(L, H, h_b, w_b, n, nx):
    """Periodic strip whose bottom follows ``b(x) = h_b exp(-((x - L/2)/w_b)^2)``, top flat at ``y = H``;
    the vertical coordinate is stretched linearly between them."""
    nx = nx or max(4, int(round(n * L / H)))
    m = MeshTri.init_tensor(np.linspace(0, L, nx + 1), np.linspace(0, 1, n + 1))
    X, S = m.p
    b = h_b * np.exp(-(((X - 0.5 * L) / w_b) ** 2))
    Y = b + (H - b) * S
    return MeshTri(np.array([X, Y]), m.t)


def solve_bump(slaw, fl, n, nx, nu=0.8, deltas=(1e-1, 1e-2, 1e-3, 1e-4), rtol=1e-10, picard=6, cold=True):
    mesh = bump_mesh(fl.L, fl.H, fl.bump_height, fl.bump_width, n, nx)
    rho = slaw.grain_density * nu

    def body(X):
        return np.array([np.zeros(X.shape[1:]), np.full(X.shape[1:], -rho * fl.gravity)])

    prob = Stokes2D(mesh, slaw, body_force=body)
    prob.set_periodic(fl.L)
    H = fl.H
    bottom_f = mesh.facets_satisfying(lambda x: x[1] < H * 0.5 + 0 * x[0], boundaries_only=True)
    top_f = mesh.facets_satisfying(lambda x: np.abs(x[1] - H) <= 1e-12 * H, boundaries_only=True)
    bot = prob.ub.get_dofs(bottom_f).all()
    prob.set_dirichlet(bot, np.zeros(bot.size))
    top = prob.ub.get_dofs(top_f).all()
    comp1 = np.isin(top, prob.ub.split_indices()[0])
    prob.set_dirichlet(top, np.where(comp1, fl.V, 0.0))
    prob.set_pressure_gauge(top_f, fl.P_wall)
    x0 = np.zeros(prob.N)
    x0[prob.Nu:] = fl.P_wall + rho * fl.gravity * (H - prob.pb.doflocs[1])
    t0 = time.perf_counter()
    x = prob.solve(x0=None if cold else x0, deltas=deltas, picard=picard, rtol=rtol)
    return prob, x, time.perf_counter() - t0
