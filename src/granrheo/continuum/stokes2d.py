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

Nonlocal granular fluidity (``solver.model = "nonlocal"``): :class:`NonlocalStokes2D` adds the
fluidity ``g`` (P2) as a third field, the viscosity ``P_e / sqrt(g^2 + delta^2)`` and the fluidity
equation of :mod:`granrheo.continuum.fluidity`, solved by Newton with the exact tangent of
``(u, p, g)`` (docs/continuum.md, "Nonlocal granular fluidity in the 2D solver").
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, FacetBasis, LinearForm,
                   MeshTri)
from skfem.helpers import ddot, div, dot, grad, sym_grad

from .. import __version__
from ..config import ConfigError
from .fluidity import source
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
        for basis, offset, comps in self._blocks():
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

    def _blocks(self):
        """``(basis, offset in x, list of dof index sets)`` of each field, for the periodic identification."""
        return [(self.ub, 0, self.ub.split_indices()), (self.pb, self.Nu, [np.arange(self.Np)])]

    def set_pressure_gauge(self, facets, mean_p: float):
        """Impose ``int_facets p ds = mean_p |facets|`` with a Lagrange multiplier."""
        fb = FacetBasis(self.mesh, ElementTriP1(), facets=facets)
        c = LinearForm(lambda q, w: q).assemble(fb)
        length = float(c.sum())
        self.gauge = (np.concatenate([np.zeros(self.Nu), c, np.zeros(self.N - self.Nu - self.Np)]), mean_p * length)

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

    def _correction(self, x, dx) -> float:
        """The convergence measure of a Newton correction: ``|du|_inf / |u|_inf``."""
        return float(np.max(np.abs(dx[:self.Nu])) / max(np.max(np.abs(x[:self.Nu])), 1e-300))

    def newton(self, x, lam, rtol: float, max_newton: int):
        """Newton with the consistent tangent, the step limit of :meth:`_step_limit` and backtracking
        on the residual norm. Returns ``(x, lam, iterations, |R|, |du|/|u|)``; raises SolverError."""
        r, fl = self._full_residual(x, lam)
        rn = self._res_norm(r)
        self.history = [rn]  # |R| after each Newton step (the rate of convergence)
        u_scale0 = max(np.max(np.abs(x[:self.Nu])), 1e-300)
        rel = np.inf
        for it in range(1, max_newton + 1):
            J = self.jacobian(fl)
            dx, dlam = self._step(x, J, r, lam)
            if not np.all(np.isfinite(dx)):
                raise SolverError(f"2D Newton: non-finite correction at delta = {self.slaw.delta:.3g}")
            rel_full = self._correction(x, dx)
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
            self.history.append(rn)
            scale = max(np.max(np.abs(x[:self.Nu])), 1e-300)
            rel = self._correction(x, dx)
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

    def viscosity(self, x):
        """``eta`` at the quadrature points (the regularised mu(I) viscosity of :class:`SolverLaw`)."""
        u, p = self.split(x)
        D = sym_grad(self.ub.interpolate(u))
        return self.slaw.eta(np.sqrt(2.0 * np.asarray(ddot(D, D))), np.asarray(self.pb.interpolate(p)))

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


# ------------------------------------------------------------------ nonlocal granular fluidity
@BilinearForm
def _n_up(p, v, w):  # trial p, test v
    return 2.0 * w["eta_p"] * p * ddot(w["Dk"], sym_grad(v)) - p * div(v)


@BilinearForm
def _n_ug(g, v, w):  # trial g, test v
    return 2.0 * w["eta_g"] * g * ddot(w["Dk"], sym_grad(v))


@BilinearForm
def _n_gu(u, phi, w):  # trial u, test phi
    return w["F_D"] * ddot(w["Dk"], sym_grad(u)) * phi


@BilinearForm
def _n_gp(p, phi, w):  # trial p, test phi
    return w["F_p"] * p * phi


@BilinearForm
def _n_gg(g, phi, w):
    return w["A2"] * dot(grad(g), grad(phi)) + w["F_gg"] * g * phi


@LinearForm
def _rn_g(phi, w):
    return w["A2"] * dot(w["dg"] - w["dg_e"], grad(phi)) + (w["F"] - w["F_e"]) * phi


class NonlocalStokes2D(Stokes2D):
    """The 2D flow coupled with the nonlocal granular fluidity ``g`` (MODEL.md, "Nonlocal granular fluidity").

    Unknowns ``(u, p, g)``: velocity P2 (vector), pressure P1, fluidity P2 (scalar). Equations::

        -div(2 eta D(u)) + grad p = f,   div u = 0,   eta = P_e / g_r,   g_r = sqrt(g^2 + delta^2),
        A^2 laplacian(g) = F(g; mu, P_e),   mu = |tau| / P_e = |gamma_dot| / g_r,   |gamma_dot| = sqrt(2 D:D),

    ``F`` the Kamrin-Henann (``(mu_s - mu) g + c(mu, P) g^2``) or Kamrin-Koval (``|mu - mu_s| (g - g_loc)``)
    right-hand side of :func:`granrheo.continuum.fluidity.source`, ``|tau| = sqrt(tau:tau / 2)`` of the deviatoric
    stress ``tau = 2 eta D``, and ``P_e`` the floored pressure of :class:`SolverLaw`. So ``|tau| = mu P_e`` and
    ``|gamma_dot| = mu g_r``: the stress ``2 (P/g) D`` of the model, with the fluidity regularised by ``delta``
    as the local solver regularises the shear rate. Weak form, tests ``(v, q, phi)``::

        R_u = int 2 eta D(u):D(v) - p div v - f.v,      R_p = -int q div u,
        R_g = int A^2 grad g . grad phi + F phi          (zero flux where g is not imposed).

    Newton's tangent is exact: the stress is linear in ``D`` at fixed ``(p, g)``, so
    ``J_uu = int 2 eta D(du):D(v)``, ``J_up = int 2 (dP_e/dp / g_r) dp D(u):D(v) - dp div v``,
    ``J_ug = -int 2 (P_e g / g_r^3) dg D(u):D(v)``; and with ``dmu/dD = 2 D / (|gamma_dot| g_r)``,
    ``dmu/dg = -|gamma_dot| g / g_r^3``: ``J_gu = int F_mu 2 D(u):D(du) / (|gamma_dot| g_r) phi``,
    ``J_gp = int F_P dP_e/dp dp phi``, ``J_gg = int A^2 grad dg . grad phi + (F_g + F_mu dmu/dg) dg phi``.
    ``|gamma_dot|`` is not differentiable where ``D = 0``; there (a set of measure zero at the quadrature
    points) ``J_gu`` is taken as 0.

    A cold start (:meth:`solve` with ``x0 = None``) solves the local problem with the same data at the first
    ``delta`` of the continuation (:class:`Stokes2D`: Stokes guess, Picard, Newton), takes as ``g`` the L2
    projection of the local fluidity ``|gamma_dot| / mu`` (floored at ``delta``, made periodic), and runs Newton
    on the coupled system through the continuation in ``delta``; where Newton fails at the first ``delta``, a
    continuation in ``A`` from the local limit.
    """

    def __init__(self, mesh: MeshTri, slaw: SolverLaw, nl, body_force=None, intorder: int = 4):
        super().__init__(mesh, slaw, body_force=body_force, intorder=intorder)
        if nl.A is None:
            raise ConfigError("nonlocal.A is missing: a nonlocal solve needs the amplitude A")
        self.nl = nl
        self.A = float(nl.A)
        self.local = Stokes2D(mesh, slaw, body_force=body_force, intorder=intorder)
        self.gb = self.ub.with_element(ElementTriP2())
        self.Ng = self.gb.N
        self.N = self.Nu + self.Np + self.Ng
        self.T = sp.identity(self.N, format="csr")
        self.src_g = None

    # --- constraints: u and p go to the local problem of the cold start as well
    def _blocks(self):
        return super()._blocks() + [(self.gb, self.Nu + self.Np, [np.arange(self.Ng)])]

    def set_dirichlet(self, dofs, values):
        super().set_dirichlet(dofs, values)
        if np.all(np.asarray(dofs) < self.Nu):
            self.local.set_dirichlet(dofs, values)

    def set_fluidity_dirichlet(self, gdofs, values):
        """Impose ``g`` at the fluidity dofs ``gdofs`` (a wall fluidity, or the data of a manufactured solution)."""
        gdofs = np.asarray(gdofs, dtype=int)
        super().set_dirichlet(gdofs + self.Nu + self.Np, np.broadcast_to(np.asarray(values, float), gdofs.shape))

    def set_periodic(self, L: float):
        super().set_periodic(L)
        self.local.set_periodic(L)

    def set_pressure_gauge(self, facets, mean_p: float):
        super().set_pressure_gauge(facets, mean_p)
        self.local.set_pressure_gauge(facets, mean_p)

    def set_source(self, exact_fn):
        """Manufactured solution ``exact_fn(x) -> (u, grad u, p, g, grad g)``: the sources of both equations.

        The momentum source is the weak divergence of the exact stress ``2 (P_e / g_r) D - p I``, the fluidity
        source ``int A^2 grad g_e . grad phi + F(g_e; mu_e, P_e) phi`` (so that the natural boundary
        conditions are the exact traction and the exact flux)."""
        x = np.asarray(self.ub.global_coordinates())
        u_e, G_e, p_e, g_e, dg_e = exact_fn(x)
        D_e = 0.5 * (G_e + np.swapaxes(G_e, 0, 1))
        gd_e = np.sqrt(2.0 * np.einsum("ij...,ij...->...", D_e, D_e))
        Pe, _ = self.slaw.P_eff(p_e)
        gr = np.sqrt(g_e**2 + self.slaw.delta**2)
        self.src = 2.0 * (Pe / gr) * D_e - p_e * np.eye(2)[:, :, None, None]
        F_e = source(self.slaw.law, self.nl.model, gd_e / gr, Pe, g_e)[0]
        self.src_g = (F_e, dg_e)
        self.exact = exact_fn
        self.local.set_source(lambda X: exact_fn(X)[:3])

    # --- assembly
    def split3(self, x):
        return x[:self.Nu], x[self.Nu:self.Nu + self.Np], x[self.Nu + self.Np:]

    def _fields(self, x, p_min=None, eta_const=None):
        u, p, g = self.split3(x)
        uk = self.ub.interpolate(u)
        pk = self.pb.interpolate(p)
        gk = self.gb.interpolate(g)
        Dk = sym_grad(uk)
        g2 = np.asarray(2.0 * ddot(Dk, Dk))
        gd = np.sqrt(g2)
        Pe, dPe = self.slaw.P_eff(np.asarray(pk))
        gv = np.asarray(gk)
        gr = np.sqrt(gv * gv + self.slaw.delta**2)
        mu = gd / gr
        F, F_g, F_mu, F_P = source(self.slaw.law, self.nl.model, mu, Pe, gv)
        with np.errstate(divide="ignore", invalid="ignore"):
            F_D = np.where(gd > 0, 2.0 * F_mu / (gd * gr), 0.0)
        return dict(Dk=Dk, pk=pk, gk=gk, g2=g2, divu=div(uk), eta=Pe / gr, eta_p=dPe / gr,
                    eta_g=-Pe * gv / gr**3, mu=mu, P_e=Pe, F=F, F_D=F_D, F_p=F_P * dPe,
                    F_gg=F_g - F_mu * gd * gv / gr**3)

    def residual(self, x, fl=None):
        fl = fl or self._fields(x)
        shape = np.asarray(fl["eta"]).shape
        src = self.src if self.src is not None else np.zeros((2, 2) + shape)
        F_e, dg_e = self.src_g if self.src_g is not None else (np.zeros(shape), np.zeros((2,) + shape))
        ru = _r_u.assemble(self.ub, Dk=fl["Dk"], eta=fl["eta"], pk=fl["pk"], f=self.f, sig=src)
        rp = _r_p.assemble(self.pb, divu=fl["divu"])
        rg = _rn_g.assemble(self.gb, A2=self.A**2, dg=fl["gk"].grad, dg_e=dg_e, F=fl["F"], F_e=F_e)
        return np.concatenate([ru, rp, rg]), fl

    def jacobian(self, fl, picard=False):
        ub, pb, gb = self.ub, self.pb, self.gb
        Juu = _a_uu_picard.assemble(ub, eta=fl["eta"])  # (eta does not depend on u)
        Jup = _n_up.assemble(pb, ub, Dk=fl["Dk"], eta_p=fl["eta_p"])
        Jug = _n_ug.assemble(gb, ub, Dk=fl["Dk"], eta_g=fl["eta_g"])
        Jpu = _a_pu.assemble(ub, pb)
        Jgu = _n_gu.assemble(ub, gb, Dk=fl["Dk"], F_D=fl["F_D"])
        Jgp = _n_gp.assemble(pb, gb, F_p=fl["F_p"])
        Jgg = _n_gg.assemble(gb, A2=self.A**2, F_gg=fl["F_gg"])
        return sp.bmat([[Juu, Jup, Jug], [Jpu, None, None], [Jgu, Jgp, Jgg]], format="csr")

    def _correction(self, x, dx) -> float:
        """``max(|du|_inf / |u|_inf, |dg|_inf / max(|g|_inf, delta))``: below ``delta`` the fluidity no longer
        changes the viscosity ``P_e / sqrt(g^2 + delta^2)``, so a layer at rest (``g -> 0``) converges too."""
        o = self.Nu + self.Np
        rel_g = float(np.max(np.abs(dx[o:])) / max(np.max(np.abs(x[o:])), self.slaw.delta, 1e-300))
        return max(super()._correction(x, dx), rel_g)

    def _step_limit(self, x, dx, fl) -> float:
        """The pressure limit of :meth:`Stokes2D._step_limit`, and the same for ``g``: it may fall by at most
        75 % where it is not already near zero (the fluidity equation has the spurious root ``g = g_loc < 0``
        below yield; a positive ``g`` stays positive)."""
        s = 1.0
        for lo, hi in ((self.Nu, self.Nu + self.Np), (self.Nu + self.Np, self.N)):
            v, dv = x[lo:hi], dx[lo:hi]
            vmax = float(np.max(np.abs(v)))
            sel = (v > 1e-3 * vmax) & (dv < 0)
            if np.any(sel):
                s = min(s, float(np.min(0.75 * v[sel] / -dv[sel])))
        return s

    # --- the solve
    def initial_fluidity(self, x_local):
        """``g`` from a local solution: the L2 projection of ``|gamma_dot| / mu`` (``mu = |tau| / P_e`` of the local
        stress, i.e. ``g_r / mu(I)``), floored at ``delta``."""
        u, p = x_local[:self.Nu], x_local[self.Nu:self.Nu + self.Np]
        D = sym_grad(self.ub.interpolate(u))
        g2 = np.asarray(2.0 * ddot(D, D))
        gr = np.sqrt(g2 + self.slaw.delta**2)
        Pe, _ = self.slaw.P_eff(np.asarray(self.pb.interpolate(p)))
        g_q = gr / self.slaw.mu(gr / np.sqrt(Pe))
        M = BilinearForm(lambda a, b, w: a * b).assemble(self.gb)
        rhs = LinearForm(lambda v, w: w["q"] * v).assemble(self.gb, q=g_q)
        g = spsolve(M.tocsc(), rhs)
        return np.maximum(g, max(self.slaw.delta, 1e-12))

    def solve(self, x0=None, deltas=(None,), picard: int = 6, rtol: float = 1e-10, max_newton: int = 50,
              log=None, max_refinements: int = 8):
        """Solve the coupled system through the continuation ``deltas`` (None: the law's delta).

        ``x0 = None``: the cold start of the class docstring, the local problem solved at the first ``delta``
        (Stokes guess, ``picard`` Picard iterations, Newton) and its fluidity; otherwise Newton from ``x0``
        (``u, p, g``). Then Newton at each ``delta``; where it fails at a later ``delta`` the continuation goes
        back to the last converged one and inserts the geometric mean, up to ``max_refinements`` times. Newton
        at the first ``delta`` failing, the amplitude is continued from the local limit instead (``A_k``
        halfway between the last converged amplitude, 0 at first, and ``A``). ``A = 0`` is the local limit
        itself: the local solution and its fluidity. Raises SolverError (naming the keys to change)."""
        log = [] if log is None else log
        base = self.slaw
        queue = [base.delta if d is None else float(d) for d in deltas]
        total = 0
        if x0 is None:
            xl = self.local.solve(None, deltas=queue if self.A == 0 else queue[:1], picard=picard,
                                  rtol=max(rtol, 1e-8), max_newton=max_newton)
            total += self.local.iterations
            log.extend(dict(e, problem="local") for e in self.local.log)
            self.slaw = base.with_delta(self.local.slaw.delta if self.A == 0 else queue[0])
            x = np.concatenate([xl, self.initial_fluidity(xl)])
            self.slaw = base
            lam = self.local.lam
            if self.A == 0:
                queue = []
        else:
            x, lam = np.array(x0, dtype=float), 0.0
        # periodic copies equal (the corrections are T dx_reduced, so they stay equal): the projected fluidity of
        # the cold start is not periodic by construction, its copies are averaged
        x = self.T @ ((self.T.T @ x) / (self.T.T @ np.ones(self.N)))
        x[self.D] = self.Dval
        A_target, d_done, A_done, refinements = self.A, None, 0.0, 0
        try:
            while queue:
                d = queue[0]
                self.slaw = base.with_delta(d)
                final = len(queue) == 1
                try:
                    xn, lamn, it, rn, rel = self.newton(x, lam, rtol if final else max(rtol, 1e-6), max_newton)
                except SolverError as exc:
                    log.append({"A": self.A, "delta": d, "failed": str(exc)})
                    if refinements >= max_refinements:
                        raise SolverError(f"2D nonlocal Newton did not converge at nonlocal.A = {A_target:g} ({exc}; "
                                          f"continuation refined {refinements} times; try more elements, mesh.n, "
                                          "to resolve xi = A d / sqrt|mu - mu_s|, or a larger solver.delta or "
                                          "solver.delta_start)") from None
                    refinements += 1
                    if d_done is None:  # the first delta: continuation in A from the local limit
                        self.A = 0.5 * (A_done + self.A)
                    else:
                        queue.insert(0, math.sqrt(d * d_done))
                    continue
                total += it
                x, lam = xn, lamn
                log.append({"A": self.A, "delta": d, "iterations": it, "residual": rn, "correction": rel})
                if self.A < A_target:  # (continuation in A at the first delta)
                    A_done, self.A = self.A, A_target
                    continue
                d_done = d
                queue.pop(0)
        finally:
            self.slaw = base
            self.A = A_target
        self.iterations = total
        self.log = log
        self.lam = lam
        return x

    # --- post-processing
    def viscosity(self, x):
        """``eta = P_e / g_r`` at the quadrature points."""
        Pe, _ = self.slaw.P_eff(np.asarray(self.pb.interpolate(self.split3(x)[1])))
        return Pe / np.sqrt(np.asarray(self.gb.interpolate(self.split3(x)[2])) ** 2 + self.slaw.delta**2)

    def errors_against(self, x, exact_fn):
        """The errors of :meth:`Stokes2D.errors_against` and ``g_L2``, ``g_H1`` (seminorm) of the fluidity."""
        err = super().errors_against(x, lambda X: exact_fn(X)[:3])
        X = np.asarray(self.ub.global_coordinates())
        _, _, _, g_e, dg_e = exact_fn(X)
        gh = self.gb.interpolate(self.split3(x)[2])
        dx = self.gb.dx
        err["g_L2"] = float(np.sqrt(np.sum((np.asarray(gh) - g_e) ** 2 * dx)))
        err["g_H1"] = float(np.sqrt(np.sum(np.sum((np.asarray(gh.grad) - dg_e) ** 2, axis=0) * dx)))
        return err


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


def manufactured_nonlocal_exact(amplitude: float = 0.1, shear: float = 0.5):
    """The manufactured solution of the nonlocal problem: ``u = (s y, 0) + A (sin(pi x) cos(pi y),
    -cos(pi x) sin(pi y))`` (divergence free; the simple shear ``s`` keeps ``|gamma_dot| >= s > 0``, so that
    ``mu = |gamma_dot| / g`` is smooth), ``p = 2 + x y``, ``g = 2 + x y + 0.5 sin(pi x) sin(pi y / 2)``.
    With the defaults ``mu`` spans 0.17-0.40 (both sides of ``mu_s = 0.25`` of the reference law).
    Returns ``fn(X) -> (u, grad u, p, g, grad g)``."""
    s, pi = shear, math.pi
    base = manufactured_exact(amplitude)

    def fn(X):
        x, y = X[0], X[1]
        u, G, p = base(X)
        u = u + np.array([s * y, 0.0 * y])
        G = G + np.array([[0.0 * x, s + 0.0 * x], [0.0 * x, 0.0 * x]])
        g = 2.0 + x * y + 0.5 * np.sin(pi * x) * np.sin(0.5 * pi * y)
        dg = np.array([y + 0.5 * pi * np.cos(pi * x) * np.sin(0.5 * pi * y),
                       x + 0.25 * pi * np.sin(pi * x) * np.cos(0.5 * pi * y)])
        return u, G, p, g, dg

    return fn


def _component_values(basis, fn_u, dofs):
    """Values of a vector field ``fn_u(x) -> (2, ...)`` at the vector dofs ``dofs`` of a P2 basis."""
    comp = np.zeros(basis.N, dtype=int)
    comp[basis.split_indices()[1]] = 1
    u_e = fn_u(basis.doflocs[:, dofs][:, None, :])
    return u_e[comp[dofs], 0, np.arange(dofs.size)]


def solve_manufactured(slaw: SolverLaw, n: int, amplitude: float = 0.2, picard: int = 6, rtol: float = 1e-10,
                       warm: bool = False, deltas=(None,), nl=None):
    """Unit square, ``n x n`` cells (2 triangles each); u imposed on the left, right and bottom sides, the
    exact traction on the top side (so the pressure level is fixed by the flow itself).

    ``nl`` (a :class:`granrheo.laws.Nonlocal`): the nonlocal problem with the solution of
    :func:`manufactured_nonlocal_exact` (``amplitude`` its vortex amplitude), ``g`` imposed on the same three
    sides and the exact flux on the top. ``warm = False`` (default): a cold start (:meth:`Stokes2D.solve`,
    :meth:`NonlocalStokes2D.solve`); ``warm = True``: Newton from the nodal interpolant of the exact solution
    (to check the discretisation error alone)."""
    mesh = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    if nl is None:
        prob = Stokes2D(mesh, slaw)
        ex = manufactured_exact(amplitude)
    else:
        prob = NonlocalStokes2D(mesh, slaw, nl)
        ex = manufactured_nonlocal_exact(amplitude)
    prob.set_source(ex)

    def on_dirichlet(x):
        return np.isclose(x[0], 0) | np.isclose(x[0], 1) | np.isclose(x[1], 0)

    dofs = prob.ub.get_dofs(on_dirichlet).all()
    prob.set_dirichlet(dofs, _component_values(prob.ub, lambda X: ex(X)[0], dofs))
    if nl is not None:
        gd = prob.gb.get_dofs(on_dirichlet).all()
        prob.set_fluidity_dirichlet(gd, ex(prob.gb.doflocs[:, gd][:, None, :])[3][0])
    x0 = None
    if warm:
        allu = np.arange(prob.Nu)
        x0 = [_component_values(prob.ub, lambda X: ex(X)[0], allu), ex(prob.pb.doflocs[:, None, :])[2][0]]
        if nl is not None:
            x0.append(ex(prob.gb.doflocs[:, None, :])[3][0])
        x0 = np.concatenate(x0)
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
                cold=True, nl=None):
    """A layer flow on the periodic strip ``[0, L] x [0, H]`` (y across, flow along x).

    ``cold = True`` (default): a cold start (u = 0, the Stokes guess, Picard, Newton); ``False``: Newton from
    u = 0 and the hydrostatic pressure. ``nl`` (a :class:`~granrheo.laws.Nonlocal`): the nonlocal
    problem (always a cold start), ``g = nl.wall_fluidity`` on the walls with ``nl.wall = "fluidity"``, zero
    flux otherwise and at the free surface."""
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

    prob = Stokes2D(mesh, slaw, body_force=body) if nl is None else NonlocalStokes2D(mesh, slaw, nl, body_force=body)
    prob.set_periodic(L)
    bottom = prob.ub.get_dofs(lambda x: np.abs(x[1]) <= 1e-12 * H).all()
    prob.set_dirichlet(bottom, np.zeros(bottom.size))
    walls = [lambda x: np.abs(x[1]) <= 1e-12 * H]
    x0 = np.zeros(prob.Nu + prob.Np)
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
        walls.append(lambda x: np.abs(x[1] - H) <= 1e-12 * H)
    if nl is not None:
        _wall_fluidity(prob, nl, walls)
    t0 = time.perf_counter()
    x = prob.solve(x0=None if (cold or nl is not None) else x0, deltas=deltas, picard=picard, rtol=rtol)
    return prob, x, time.perf_counter() - t0


def _wall_fluidity(prob, nl, walls):
    """``g = nl.wall_fluidity`` at the dofs on the walls (indicators ``walls``) when ``nl.wall = "fluidity"``."""
    if nl.wall_value is None:
        return
    for on_wall in walls:
        dofs = prob.gb.get_dofs(on_wall).all()
        prob.set_fluidity_dirichlet(dofs, nl.wall_value)


def line_values(basis, values, x_line: float = 0.0):
    """``(y, values)`` at the dofs of a scalar ``basis`` on the line ``x = x_line``, sorted by y."""
    loc = basis.doflocs
    sel = np.isclose(loc[0], x_line)
    o = np.argsort(loc[1, sel])
    return loc[1, sel][o], np.asarray(values)[sel][o]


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
def solve_case_2d(c, slaw: SolverLaw, out_dir=None, quiet=True, t0=None, law_path=None, figure=True, nonlocal_=None):
    """A 2D case: solution.json's content (and the files in ``out_dir``). ``nonlocal_``: ``(Nonlocal, origin)``
    of :func:`granrheo.continuum.solve.case_nonlocal` for ``solver.model = "nonlocal"`` (None: the local law);
    the nonlocal solution has no ``error``/``exact`` against the local layer flows, except for the manufactured
    case (its own exact solution)."""
    from .exact import inclined_plane, plane_shear, shear_gravity

    t0 = time.perf_counter() if t0 is None else t0
    fl = c.flow
    from ..config import to_table

    flow_rec = dict(to_table(fl), grain_density=slaw.grain_density, density_mode="constant", nu=c.density.nu,
                    bulk_density=slaw.grain_density * c.density.nu)
    nl = None if nonlocal_ is None else nonlocal_[0]
    sol = {"case": c.to_table(), "kind": c.kind, "dimension": 2, "model": "local" if nl is None else "nonlocal",
           "flow": flow_rec, "law": slaw.describe()}
    if nl is not None:
        from .solve import nonlocal_record

        sol["nonlocal"] = nonlocal_record(*nonlocal_)
    nd = c.density.nu
    deltas = _deltas(c)
    if c.kind == "manufactured":
        prob, x, err, wall = solve_manufactured(slaw, c.mesh.n, fl.amplitude, picard=c.solver.picard,
                                                rtol=max(c.solver.rtol, 1e-12), nl=nl)
        sol["error"] = err
        ex_prof = None
    elif c.kind.startswith("strip_"):
        H = fl.depth
        prob, x, wall = solve_strip(slaw, c.kind, fl.L, H, c.mesh.n, nx=c.mesh.n_x or 2, angle_deg=fl.angle_deg,
                                    V=fl.V, P_wall=fl.P_wall, gravity=fl.gravity, nu=nd, deltas=deltas,
                                    grading_power=c.mesh.power if c.mesh.grading == "graded" else None,
                                    rtol=max(c.solver.rtol, 1e-12), picard=c.solver.picard, nl=nl)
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
        if nl is not None:  # the exact layer flows are the local law's
            del sol["error"], sol["exact"]
            ex_prof = None
    elif c.kind == "shear_bump":
        prob, x, wall = solve_bump(slaw, fl, c.mesh.n, c.mesh.n_x, nu=nd, deltas=deltas,
                                   rtol=max(c.solver.rtol, 1e-12), picard=c.solver.picard, nl=nl)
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
    if nl is None:
        extra = extrapolation_record(slaw, pf["I"], flowing, area, c.density.mode, "area")
    else:  # the law enters the fluidity equation at I(mu), mu = |tau| / P_e at the quadrature points
        mu_q = np.asarray(prob._fields(x)["mu"]).ravel()
        fq = mu_q > slaw.mu_s
        top = np.nextafter(slaw.mu_2, 0.0) if math.isfinite(slaw.mu_2) else np.inf
        I_q = np.where(fq, np.asarray(slaw.friction.I_of_mu(np.minimum(np.where(fq, mu_q, slaw.mu_s), top)),
                                      dtype=float), 0.0)
        extra = extrapolation_record(slaw, I_q, fq, np.asarray(prob.ub.dx).ravel(), c.density.mode, "area")
    n_tri = int(prob.mesh.t.shape[1])
    sol.update({"mesh": {"elements": n_tri, "triangles": n_tri, "element": "P2/P1 Taylor-Hood",
                         "dofs": int(prob.N)},
                "iterations": prob.iterations, "continuation": prob.log, "residual": prob.log[-1]["residual"],
                "correction": prob.log[-1]["correction"], "wall_time_s": wall,
                "u_max": float(np.max(np.hypot(pf["u"], pf["v"]))), "delta": float(deltas[-1]),
                "yield_points": None, "creep_rel": None, "regularisation_error": None, "error_estimate": None,
                "extrapolation": extra, "warnings": list(extra["warnings"]), "version": __version__})
    if nl is not None:
        g_max = float(np.max(pf["g"]))
        # at rest (a result, as for the layer flows): the fluidity vanishes everywhere, u is the creep of delta
        sol["at_rest"] = bool(g_max <= 10.0 * prob.slaw.delta)
    if law_path is not None:
        sol["law_path"] = law_path
    from .solve import report_warnings

    report_warnings(sol, quiet)
    if out_dir is not None:
        from .output import write_outputs

        prof = _profiles_2d(prob, pf, c)
        write_outputs(out_dir, sol, prof, _vtu_2d(prob, pf),
                      (lambda: _figure_2d(prob, pf, prof, ex_prof, f"{c.name}: {c.kind}" + (
                          "" if nl is None else f" (nonlocal, A = {nl.A:g})"))) if figure else None, t0)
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
    eta = prob.viscosity(x)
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
    out = dict(u=ux, v=uy, P=pv, gamma_dot=dudy, gamma_dot_norm=gv, I=I, S=tau_xy, tau_xx=tau_xx, tau_yy=tau_yy,
               mu=mu, mu_norm=mu_norm)
    if isinstance(prob, NonlocalStokes2D):
        from .fluidity import g_loc

        out["g"] = prob.split3(x)[2][prob.gb.nodal_dofs[0]]
        top = np.nextafter(prob.slaw.mu_2, 0.0) if math.isfinite(prob.slaw.mu_2) else np.inf
        with np.errstate(divide="ignore", invalid="ignore"):  # (g_loc is inf at and above mu_2: NaN there)
            gl = g_loc(prob.slaw.law, np.where(mu_norm < top, mu_norm, np.nan), Pe)
        out["g_loc"] = np.where(np.isfinite(gl), gl, np.nan)
    return out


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
    for k in ("g", "g_loc"):  # a nonlocal solve
        if k in pf:
            prof[k] = on(pf[k])
    return prof


def _vtu_2d(prob, pf):
    """field.vtu of a 2D solve: the profile names as point data at the vertices, ``velocity``, and ``p``
    (the name of the pressure before ``P``)."""
    vel = np.column_stack([pf["u"], pf["v"], np.zeros_like(pf["u"])])
    data = {k: pf[k] for k in ("u", "v", "P", "S", "mu", "mu_norm", "I", "gamma_dot", "gamma_dot_norm", "g", "g_loc")
            if k in pf}
    data.update(velocity=vel, p=pf["P"], sigma_xy=-pf["S"], sigma_xx=pf["P"] - pf["tau_xx"],
                sigma_yy=pf["P"] - pf["tau_yy"])
    return prob.mesh.p.T, [("triangle", prob.mesh.t.T)], data


def _figure_2d(prob, pf, prof, ex_prof, title):
    from matplotlib.tri import Triangulation

    from .output import figure_backend

    plt = figure_backend()
    nonlocal_ = "g" in prof
    fig, ax = plt.subplots(1, 3 if nonlocal_ else 2, figsize=(15.5 if nonlocal_ else 12, 4.5),
                           gridspec_kw={"width_ratios": [2.2, 1, 1] if nonlocal_ else [2.2, 1]})
    if nonlocal_:  # the fluidity on the line and the local law's at the same stress (log scale: the creep)
        ax[2].semilogx(np.where(prof["g"] > 0, prof["g"], np.nan), prof["y"], lw=2, label="g (nonlocal)")
        ax[2].semilogx(np.where(prof["g_loc"] > 0, prof["g_loc"], np.nan), prof["y"], "k--", lw=1, label="g_loc")
        ax[2].set_xlabel("fluidity g = gamma_dot / mu")
        ax[2].legend()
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


def solve_bump(slaw, fl, n, nx, nu=0.8, deltas=(1e-1, 1e-2, 1e-3, 1e-4), rtol=1e-10, picard=6, cold=True,
               nl=None):
    """Shear over the bump (:func:`bump_mesh`); ``nl``: the nonlocal problem (as in :func:`solve_strip`, both
    walls rough)."""
    mesh = bump_mesh(fl.L, fl.H, fl.bump_height, fl.bump_width, n, nx)
    rho = slaw.grain_density * nu

    def body(X):
        return np.array([np.zeros(X.shape[1:]), np.full(X.shape[1:], -rho * fl.gravity)])

    prob = Stokes2D(mesh, slaw, body_force=body) if nl is None else NonlocalStokes2D(mesh, slaw, nl, body_force=body)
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
    if nl is not None:
        _wall_fluidity(prob, nl, [bottom_f, top_f])
    x0 = np.zeros(prob.Nu + prob.Np)
    x0[prob.Nu:] = fl.P_wall + rho * fl.gravity * (H - prob.pb.doflocs[1])
    t0 = time.perf_counter()
    x = prob.solve(x0=None if (cold or nl is not None) else x0, deltas=deltas, picard=picard, rtol=rtol)
    return prob, x, time.perf_counter() - t0
