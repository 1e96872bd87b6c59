"""Nonlocal granular fluidity in the layer flows: the fluidity ``g`` on the P2 mesh, then ``u``.

In a steady layer flow the stresses follow from equilibrium alone (:mod:`.layer_stress`): with the
solid fraction field ``nu``, ``P(y) = P_top + g_n int_y^L rho_s nu`` and ``S(y) = S_0 - int_0^y f``, so
the friction ``mu = S / P`` is known pointwise up to one scalar at most:

=============== =============================================== ==============================
kind            mu(y)                                           unknowns
=============== =============================================== ==============================
plane_shear     S_0 / P_wall (uniform)                          g, S_0 (closed by u(H) = V)
shear_gravity   S_0 / P(y)                                      g, S_0 (closed by u(H) = V)
inclined_plane  tan(theta) exactly (S and P integrate one nu)   g
vertical_chute  S_0 - int_0^y f over P_wall, S_0 = int_0^{W/2} f g
=============== =============================================== ==============================

(the chute's ``S(W/2) = 0`` by symmetry). The fluidity then solves the steady equation of
:mod:`.fluidity`, ``A^2 d^2 g'' = f(g; mu, P)``, in weak form: for every test function ``v``::

    R(g; v) = A^2 int g' v' dy + int f(g; mu, P) v dy = 0,

with ``g = wall_fluidity`` on the walls (``nonlocal.wall = "fluidity"``; the test functions vanish
there) or no flux ``g' = 0`` (``"zero-flux"``, natural), and no flux at a free surface. The flow rule
``gamma_dot = g mu`` gives the velocity, ``u(y) = int_0^y g S / P`` (``u(0) = 0``); the shear flows add
``u(H) = V`` as the equation of ``S_0``. Newton on ``(g, S_0)`` with the exact tangent
(``A^2 int v' w' + int f_g v w``, ``d/dS_0`` through ``dmu/dS_0 = 1 / P``; the bordered system by one
sparse LU and two right-hand sides), a backtracking line search on ``|R|``.

In dilatancy mode the solid fraction is the local law's at the same stress, ``nu = nu(I(|mu|))``, as
the local solver takes it (:mod:`.layer_stress`): the statics then needs nothing of ``g`` but ``S_0``, and
the density is a fixed point around Newton only through ``S_0`` and the body force of the chute
(converged to a relative change of ``P`` and of the body force below 1e-12). The
NGF of Kamrin & Henann is incompressible and says nothing of the density; the flow's own
``I = g |mu| / sqrt(P)`` is not used for it because at a free surface, where ``P -> 0`` while ``g``
stays finite, it diverges within a fraction of a grain of the surface, where the dilatancy law has no
dense state (the fixed point on it then creeps along the quadrature points of that sliver). On an
incline ``nu`` is thus uniform, ``nu(I(tan theta))``.

``g = 0`` solves the equation whenever the walls do not impose a fluidity: the layer is at rest where
no other solution with ``g >= 0`` exists. That is decided by the linear stability of rest, the lowest
eigenvalue of ``A^2 int v' w' + int (mu_s - |mu|) v w`` against the mass matrix: negative, the rest state
is unstable and Newton must find the flowing branch (from the local fluidity, then from the unstable
mode); positive, the layer stops (the thin incline below its stopping angle, MODEL.md).

``A = 0`` is the local law exactly (the equation is algebraic, its stable root ``g = g_loc``): the
local solver is used and ``g = |gamma_dot| / |mu|`` reported.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..config import ConfigError
from ..laws import Nonlocal
from . import fluidity as fl
from .layer_fem import LayerFEM
from .layer_mesh import layer_nodes
from .layer_result import LayerResult
from .law import SolverError, SolverLaw

#: above this estimate of the relative error of u or of its flux (the difference from the solve on the mesh
#: refined twice) a warning asks for a larger mesh.n: the local layer solver's target
ERROR_TARGET = 1e-4
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)

__all__ = ["ERROR_TARGET", "FluidityProblem", "NonlocalLayerResult", "solve_layer_nonlocal"]


class NonlocalLayerResult:
    """A converged nonlocal layer solution: ``g`` on the P2 mesh, ``S_0``, the density, and what follows.

    ``u`` at any point is the exact integral of ``g S / P`` from the base (8-point Gauss-Legendre on
    each piece between the mesh nodes and the requested points); ``u_dofs`` are its values at the
    P2 dofs.
    """

    def __init__(self, fem: LayerFEM, g, S0, nu_q, slaw: SolverLaw, nl: Nonlocal, at_rest: bool):
        self._local = None  # A = 0: the local solution this one reports
        self.fem = fem
        self.setup = fem.setup
        self.nodes = fem.nodes
        self.order = fem.order
        self.slaw = slaw
        self.nonlocal_ = nl
        self.g_dofs = np.asarray(g, dtype=float)
        self.S0 = float(S0)
        self.nu_q = nu_q
        self.at_rest = bool(at_rest)
        P_q, P_nodes, f_q, F_nodes = fem.fields(nu_q)
        self.P_nodes = P_nodes
        self.tau_nodes = self.S0 - F_nodes
        b = fem.basis
        # the FE interpolation and the static stress at any point (LayerResult's exact integration of nu)
        self._lr = LayerResult(self.nodes, self.order, self.g_dofs, b.doflocs[0], b.element_dofs, slaw, self.setup,
                               0, 0.0, 0.0, [], nu_q, P_nodes, self.tau_nodes, [], 0.0, xq=b.quadrature[0][0],
                               wq=b.quadrature[1])
        self.doflocs = b.doflocs[0]
        self.element_dofs = b.element_dofs
        self.u_dofs = self.velocity(self.doflocs)
        self.iterations = 0
        self.residual = 0.0
        self.correction = 0.0
        self.continuation: list = []
        self.warnings: list[str] = []
        self.error_estimate: dict | None = None
        self.rest_eigenvalue: float | None = None
        self.wall_time_s = 0.0
        self.yield_points: list = []

    # --- fields at any point
    def fluidity(self, y):
        """``g`` (the P2 interpolant; with ``A = 0`` the local law's ``|gamma_dot| / |mu|``) at the points ``y``."""
        if self._local is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                m = np.abs(self._local.shear_stress(y)) / self._local.pressure(y)
                return np.where(m > 0, np.abs(self._local.recovered_shear_rate(y)) / np.where(m > 0, m, 1), 0.0)
        return self._lr.evaluate(y)[0]

    def pressure(self, y):
        return self._lr.pressure(y)

    def shear_stress(self, y):
        return self._lr.shear_stress(y)

    def friction(self, y):
        """Signed ``mu = S / P`` (``tan theta`` on an incline, also at its free surface)."""
        y = np.asarray(y, dtype=float)
        if self.setup.free_surface:
            return np.full_like(y, self.setup.along_gravity / self.setup.normal_gravity)
        return self.shear_stress(y) / self.pressure(y)

    def shear_rate(self, y):
        """``gamma_dot = g mu`` (signed as ``S``)."""
        return self.fluidity(y) * self.friction(y)

    def _pieces(self, y):
        """Gauss points and weights on the pieces between the sorted union of the nodes and ``y``."""
        edges = np.unique(np.concatenate([self.nodes, np.clip(np.asarray(y, dtype=float).ravel(), 0.0,
                                                                   self.nodes[-1])]))
        a, h = edges[:-1, None], np.diff(edges)[:, None]
        Y = a + 0.5 * h * (_GL_X + 1.0)
        return edges, Y, 0.5 * h * _GL_W

    def velocity(self, y):
        """``u(y) = int_0^y g S / P`` at the points ``y``."""
        y = np.asarray(y, dtype=float)
        if self._local is not None:
            return self._local.evaluate(y)[0]
        if self.at_rest:
            return np.zeros_like(y)
        edges, Y, W = self._pieces(y)
        gd = self.shear_rate(Y.ravel()).reshape(Y.shape)
        cum = np.concatenate([[0.0], np.cumsum((W * gd).sum(axis=1))])
        return np.interp(y, edges, cum)

    def flux(self) -> float:
        """The mass flux per unit bulk density ``Q = int_0^L u = int_0^L (L - t) gamma_dot(t) dt``."""
        if self._local is not None:
            return float(self._local_flux)
        if self.at_rest:
            return 0.0
        _, Y, W = self._pieces(self.nodes)
        return float(((self.nodes[-1] - Y) * W * self.shear_rate(Y.ravel()).reshape(Y.shape)).sum())

    def sample_points(self, per_element: int = 8) -> np.ndarray:
        return self._lr.sample_points(per_element)

    def evaluate(self, y):
        """``u`` and ``u'`` at the points ``y`` (the LayerResult interface)."""
        return self.velocity(y), self.shear_rate(y)

    def profiles(self, y=None) -> dict:
        """The profiles of docs/continuum.md ("Profiles") and ``g``, ``g_loc``: ``gamma_dot = g mu`` and
        ``I = |gamma_dot| / sqrt(P)`` are those of the nonlocal flow (creep below yield included),
        ``g_loc = I(|mu|) sqrt(P) / |mu|`` the local law's fluidity at the same stress."""
        if y is None:
            y = np.unique(np.concatenate([self.nodes, np.sort(self.doflocs)]))
        y = np.asarray(y, dtype=float)
        P = self.pressure(y)
        S = self.shear_stress(y)
        mu = self.friction(y)
        g = np.zeros_like(y) if self.at_rest else self.fluidity(y)
        gd = g * mu
        m = np.abs(mu)
        with np.errstate(divide="ignore", invalid="ignore"):
            I = np.where(P > 0, np.abs(gd) / np.sqrt(np.where(P > 0, P, 1.0)), 0.0)
            if self.setup.free_surface:  # P -> 0: I is the limit of the last element (g finite, P -> 0)
                I = np.where(P > 0, I, np.nan)
            gl = np.where(m > 0, fl.g_loc(self.slaw, np.where(m > 0, m, 1.0), np.maximum(P, 0.0)), 0.0)
        if self.nu_q is not None and np.ndim(self.nu_q) == 2:
            nu = np.clip(self.slaw.nu(np.nan_to_num(I, nan=np.inf)),
                         self.slaw.DENSE_FRACTION * float(self.slaw.nu(0.0)), None)
        else:
            nu = np.full_like(y, float(self.nu_q))
        u = self.velocity(y)
        return {"y": y, "u": u, "v": np.zeros_like(y), "gamma_dot": gd, "gamma_dot_norm": np.abs(gd), "P": P,
                "sigma_yy": P, "sigma_xx": P.copy(), "S": S, "sigma_xy": -S, "mu": mu, "mu_norm": m, "I": I,
                "nu": nu, "g": g, "g_loc": gl}


class _Quadrature:
    """The basis at the quadrature points of the fluidity equation: the mesh's Gauss points, except in the
    element at a free surface, where ``y = a + h (1 - (1 - x)^2)`` maps them (the Jacobian ``2 h (1 - x)``
    takes out the ``(depth - y)^(-1/2)`` of ``c ~ 1 / sqrt(P)``, which Gauss points integrate to only
    ``O(h^(1/2))``; the incline's Kamrin-Henann solution then converges at the order of the elements)."""

    def __init__(self, fem: LayerFEM):
        self.fem = fem
        self.phi, self.dphi, self.dxq, self.yq = fem.phi, fem.dphi, fem.dxq, fem.yq
        self.surface = bool(fem.setup.free_surface and fem.order == 2)
        if not self.surface:
            return
        xq = fem.basis.quadrature[0][0]
        wq = fem.basis.quadrature[1]
        x = 1.0 - (1.0 - xq) ** 2
        a, h = fem.nodes[-2], fem.nodes[-1] - fem.nodes[-2]
        phi, dphi = self.phi.copy(), self.dphi.copy()
        # scikit-fem ElementLineP2: vertex 0, vertex 1, midpoint
        phi[0, -1], phi[1, -1], phi[2, -1] = (1 - x) * (1 - 2 * x), x * (2 * x - 1), 4 * x * (1 - x)
        dphi[0, -1], dphi[1, -1], dphi[2, -1] = (4 * x - 3) / h, (4 * x - 1) / h, (4 - 8 * x) / h
        self.phi, self.dphi = phi, dphi
        self.dxq = fem.dxq.copy()
        self.dxq[-1] = h * wq * 2.0 * (1.0 - xq)
        self.yq = fem.yq.copy()
        self.yq[-1] = a + h * x
        from .layer_fem import _lagrange_integration_matrix

        self._Mint = _lagrange_integration_matrix(xq, x)  # int_x^1 of the Lagrange basis on the Gauss points

    def value(self, u):
        return np.einsum("ie,ieq->eq", u[self.fem.edofs], self.phi)

    def grad(self, u):
        return np.einsum("ie,ieq->eq", u[self.fem.edofs], self.dphi)

    def surface_pressure(self, P_q, nu_q):
        """``P`` at these points: the mesh's, with the surface element's from the same density polynomial."""
        if not self.surface:
            return P_q
        fem = self.fem
        rho = fem.rho_s * (np.asarray(nu_q) * np.ones_like(fem.yq))[-1]
        out = P_q.copy()
        h = fem.nodes[-1] - fem.nodes[-2]
        out[-1] = fem.setup.P_top + fem.setup.normal_gravity * h * (self._Mint @ rho)
        return out


class FluidityProblem:
    """The discrete fluidity equation on one mesh: residual, tangent, Newton, rest stability.

    ``forcing``: None, or a function of ``y`` (at the quadrature points) subtracted from ``f``, i.e. the
    equation ``A^2 d^2 g'' = f(g; mu, P) - forcing(y)``: the source of a manufactured solution.
    """

    def __init__(self, fem: LayerFEM, slaw: SolverLaw, nl: Nonlocal, case):
        self.fem, self.slaw, self.nl, self.case = fem, slaw, nl, case
        s = fem.setup
        self.s = s
        self.A2 = float(nl.A) ** 2
        x = fem.basis.doflocs[0]
        tol = 1e-12 * s.L
        walls = [np.nonzero(np.abs(x) <= tol)[0]]
        if not s.free_surface:
            walls.append(np.nonzero(np.abs(x - s.L) <= tol)[0])
        self.D = np.concatenate(walls) if nl.wall == "fluidity" else np.zeros(0, dtype=int)
        self.free = np.setdiff1d(np.arange(fem.basis.N), self.D)
        self.has_S0 = s.kind in ("plane_shear", "shear_gravity")
        # the sparsity pattern of the element matrices
        e = fem.edofs
        nloc = e.shape[0]
        self.rows = np.repeat(e[:, None, :], nloc, axis=1).ravel()
        self.cols = np.repeat(e[None, :, :], nloc, axis=0).ravel()
        self.q = q = _Quadrature(fem)
        self.stiff = np.einsum("eq,ieq,jeq->ije", q.dxq, q.dphi, q.dphi)
        self.forcing = None

    # --- the stress for a density field and S_0
    def stress(self, nu_q, S0):
        """``(P_q, mu_q signed, f_q)`` at the quadrature points."""
        P_q, P_nodes, f_q, F_nodes = self.fem.fields(nu_q)
        s = self.s
        if s.free_surface:
            P_q = self.q.surface_pressure(P_q, nu_q)
            mu_q = np.full_like(P_q, s.along_gravity / s.normal_gravity)
        else:
            mu_q = (S0 - self.fem._F_q) / P_q
        return P_q, mu_q, F_nodes

    def chute_S0(self, F_nodes) -> float:
        return 0.5 * float(F_nodes[-1])  # S(W/2) = 0: half the body force of the layer (symmetric density)

    def residual(self, g, S0, P_q, mu_q, with_tangent=True):
        fem, q = self.fem, self.q
        gq, dgq = q.value(g), q.grad(g)
        m = np.abs(mu_q)
        f, f_g, f_mu, _ = fl.source(self.slaw, self.nl.model, m, P_q, gq)
        if self.forcing is not None:
            f = f - self.forcing(q.yq)
        loc = self.A2 * np.einsum("eq,ieq->ie", dgq * q.dxq, q.dphi) + np.einsum("eq,ieq->ie", f * q.dxq,
                                                                                    q.phi)
        R = np.bincount(fem.edofs.ravel(), weights=loc.ravel(), minlength=fem.basis.N)
        out = {"R": R}
        if self.has_S0:
            out["rc"] = float(np.sum(gq * mu_q * q.dxq)) - self.s.top_value
        if not with_tangent:
            return out
        mass = np.einsum("eq,ieq,jeq->ije", f_g * q.dxq, q.phi, q.phi)
        out["K"] = (self.A2 * self.stiff + mass).ravel()
        if self.has_S0:
            sgn = np.sign(mu_q)
            out["b"] = np.bincount(fem.edofs.ravel(), weights=np.einsum("eq,ieq->ie", f_mu * sgn / P_q * q.dxq,
                                                                         q.phi).ravel(), minlength=fem.basis.N)
            out["c"] = np.bincount(fem.edofs.ravel(), weights=np.einsum("eq,ieq->ie", mu_q * q.dxq,
                                                                         q.phi).ravel(), minlength=fem.basis.N)
            out["d"] = float(np.sum(gq / P_q * q.dxq))
        return out

    def _matrix(self, K):
        from scipy.sparse import coo_matrix

        N = self.fem.basis.N
        M = coo_matrix((K, (self.rows, self.cols)), shape=(N, N)).tocsc()
        return M[self.free][:, self.free]

    def norm(self, r) -> float:
        n = float(np.linalg.norm(r["R"][self.free]))
        if self.has_S0:
            n = math.hypot(n, r["rc"] * self.c_scale)
        return n

    def newton(self, g, S0, nu_q, rtol, max_iter):
        """Newton with the exact tangent and a backtracking line search on ``|R|``; returns
        ``(g, S0, iterations, |R|, |dg|/|g|)``. Raises :class:`SolverError` when it does not converge."""
        from scipy.sparse.linalg import splu

        free = self.free
        g = g.copy()
        if self.D.size:
            g[self.D] = self.nl.wall_value
        P_q, mu_q, F_nodes = self.stress(nu_q, S0)
        if self.s.kind == "vertical_chute":
            S0 = self.chute_S0(F_nodes)
            P_q, mu_q, _ = self.stress(nu_q, S0)
        g_scale = float(np.max(np.abs(fl.g_loc(self.slaw, np.abs(mu_q), P_q)[np.isfinite(mu_q)]), initial=0.0))
        g_scale = max(g_scale, float(np.max(np.abs(g))), math.sqrt(max(float(np.max(P_q)), 1e-300)) * 1e-6)
        # the constraint u(H) = V is weighted as a residual of the fluidity equation of the same size
        self.c_scale = 1.0 / max(self.s.L, 1e-300) if self.has_S0 else 0.0
        r = self.residual(g, S0, P_q, mu_q)
        rn = self.norm(r)
        rel = math.inf
        for it in range(1, max_iter + 1):
            Kf = self._matrix(r["K"])
            try:
                lu = splu(Kf)
                if self.has_S0:
                    sol = lu.solve(np.column_stack([-r["R"][free], r["b"][free]]))
                    x1, x2 = sol[:, 0], sol[:, 1]
                    den = r["d"] - float(r["c"][free] @ x2)
                    if not (math.isfinite(den) and den != 0.0):
                        raise SolverError("nonlocal Newton: singular tangent (u(H) does not depend on S_0 at "
                                          "this fluidity)")
                    dS = (-r["rc"] - float(r["c"][free] @ x1)) / den
                    dg_f = x1 - x2 * dS
                else:
                    dS = 0.0
                    dg_f = lu.solve(-r["R"][free])
            except RuntimeError as exc:  # an exactly singular tangent
                raise SolverError(f"nonlocal Newton: singular tangent ({exc})") from None
            if not (np.all(np.isfinite(dg_f)) and math.isfinite(dS)):
                raise SolverError("nonlocal Newton: non-finite correction (singular tangent)")
            dg = np.zeros_like(g)
            dg[free] = dg_f
            rel = max(float(np.max(np.abs(dg))) / max(float(np.max(np.abs(g))), g_scale),
                      abs(dS) / max(abs(S0), 1e-300) if self.has_S0 else 0.0)
            step = 1.0
            for _ in range(40):
                gn, Sn = g + step * dg, S0 + step * dS
                if self.has_S0 and self.s.kind == "shear_gravity" and not Sn > 0:
                    step *= 0.5
                    continue
                Pn, mun, _ = self.stress(nu_q, Sn) if self.has_S0 else (P_q, mu_q, None)
                if self.has_S0 and math.isfinite(self.slaw.mu_2) and float(np.max(np.abs(mun))) >= self.slaw.mu_2:
                    step *= 0.5
                    continue
                rnew = self.residual(gn, Sn, Pn, mun)
                nn = self.norm(rnew)
                if math.isfinite(nn) and nn <= (1 - 1e-4 * step) * rn:
                    break
                if math.isfinite(nn) and rel <= rtol:  # converged: |R| is at round-off
                    break
                step *= 0.5
            else:
                if rel <= 1e3 * rtol:
                    return g, S0, it, rn, rel
                raise SolverError(f"nonlocal Newton: no step lowers the residual (|R| = {rn:.3g}, "
                                  f"|dg|/|g| = {rel:.3g})")
            g, S0, r, rn = gn, Sn, rnew, nn
            if self.has_S0:
                P_q, mu_q = Pn, mun
            if rel <= rtol and step == 1.0:
                return g, S0, it, rn, rel
        raise SolverError(f"nonlocal Newton did not converge in {max_iter} iterations (last |dg|/|g| = {rel:.3g}, "
                          f"|R| = {rn:.3g}); raise solver.max_newton or mesh.n")

    def branch_amplitude(self, lam: float, mode, nu_q) -> float:
        """The amplitude ``eps`` of the flowing branch ``g ~ eps v`` near the onset of flow (Lyapunov-Schmidt:
        the residual ``eps lam M v + eps^2 int c v^2 w`` projected on ``v``): ``eps = -lam v.M.v / int c v^3``."""
        q = self.q
        P_q, mu_q, _ = self.stress(nu_q, 0.0)
        c = fl.c_coef(self.slaw, np.abs(mu_q), P_q)
        vq = q.value(mode)
        num = float(np.sum(vq * vq * q.dxq))
        den = float(np.sum(c * vq**3 * q.dxq))
        return -lam * num / den if den > 0 else 0.0

    def rest_stability(self, nu_q):
        """The lowest eigenvalue ``lam`` of the linearisation about rest, ``A^2 int v' w' + int (mu_s - |mu|) v w``
        against the mass matrix (negative: rest is unstable), and its eigenvector (>= 0, max 1).

        Inverse iteration shifted to the lower bound ``min(mu_s - |mu|)`` of ``lam`` (the gap to the second
        eigenvalue makes it converge by a factor of about 9 per step in a layer), then Rayleigh-quotient
        iteration: ``lam`` to round-off of its terms (a dense eigensolver's error is of the order of
        1e-16 times the largest eigenvalue, ``A^2 / h_min^2`` on a mesh graded towards a free surface, which
        blurs the onset of flow at the 1e-6 level).
        Kamrin-Koval: rest (``g = 0``) is a solution only where ``mu <= mu_s`` everywhere, and then the only one.
        """
        from scipy.sparse.linalg import splu

        if self.has_S0:
            return -math.inf, None  # a moving wall: the layer cannot be at rest
        P_q, mu_q, _ = self.stress(nu_q, self.chute_S0(self.fem.fields(nu_q)[3]))
        fem, q = self.fem, self.q
        m = np.abs(mu_q)
        if self.nl.model == "kamrin-koval":
            return (-math.inf if np.any(m > self.slaw.mu_s) else math.inf), None
        lin = self.slaw.mu_s - m
        K = self._matrix((self.A2 * self.stiff + np.einsum("eq,ieq,jeq->ije", lin * q.dxq, q.phi,
                                                            q.phi)).ravel())
        M = self._matrix(np.einsum("eq,ieq,jeq->ije", q.dxq, q.phi, q.phi).ravel())
        scale = float(np.max(np.abs(lin))) + self.A2 / self.s.L**2
        shift = float(np.min(lin)) - 1e-3 * scale
        v = np.ones(K.shape[0])
        lam = math.inf
        lu = splu((K - shift * M).tocsc())
        for k in range(200):
            w = lu.solve(M @ v)
            v = w / np.linalg.norm(w)
            new = float(v @ (K @ v)) / float(v @ (M @ v))
            done = abs(new - lam) <= 1e-6 * abs(new - shift)
            lam = new
            if done:
                break
        for _ in range(3):  # Rayleigh-quotient iteration from there
            try:
                w = splu((K - lam * M).tocsc()).solve(M @ v)
            except RuntimeError:  # exactly singular: lam is an eigenvalue to round-off
                break
            if not np.all(np.isfinite(w)):
                break
            v = w / np.linalg.norm(w)
            lam = float(v @ (K @ v)) / float(v @ (M @ v))
        vec = np.zeros(fem.basis.N)
        vec[self.free] = np.abs(v)
        return lam, vec / max(float(np.max(vec)), 1e-300)


def _nodes(case, setup, breakpoints=()) -> np.ndarray:
    m = case.mesh
    return layer_nodes(setup.L, m.n, m.grading, m.power, setup.free_surface, breakpoints)


def _initial(prob: FluidityProblem, case, slaw: SolverLaw, nu_q, S0=None):
    """The local law as the first guess: ``S_0`` of the local solution (unless given), ``g = g_loc(mu, P)``
    at the dofs."""
    s = prob.s
    fl_ = case.flow
    if S0 is not None:
        pass
    elif s.kind == "plane_shear":
        S0 = float(slaw.mu(fl_.V / (fl_.H * math.sqrt(fl_.P_wall)))) * fl_.P_wall
    elif s.kind == "shear_gravity":
        from .layer_stress import shear_gravity_stress

        nu = None if case.density.mode == "dilatancy" else case.density.nu
        S0 = float(shear_gravity_stress(slaw, fl_.H, fl_.V, fl_.P_wall, fl_.gravity, nu)[0])
    else:
        S0 = 0.0
    P_q, mu_q, F_nodes = prob.stress(nu_q, S0)
    if s.kind == "vertical_chute":
        S0 = prob.chute_S0(F_nodes)
        P_q, mu_q, _ = prob.stress(nu_q, S0)
    # g_loc at the quadrature points, projected on the P2 space (a lumped L2 projection: positive)
    fem, q = prob.fem, prob.q
    gl = np.nan_to_num(fl.g_loc(slaw, np.abs(mu_q), P_q), posinf=0.0)
    num = np.bincount(fem.edofs.ravel(), weights=np.einsum("eq,ieq->ie", gl * q.dxq, np.abs(q.phi)).ravel(),
                      minlength=fem.basis.N)
    den = np.bincount(fem.edofs.ravel(), weights=np.einsum("eq,ieq->ie", q.dxq, np.abs(q.phi)).ravel(),
                      minlength=fem.basis.N)
    g = num / den
    if prob.has_S0:  # scaled so that u(H) = int g mu = V (uniform where the local shear zone is unresolved)
        flux = float(np.sum(q.value(g) * mu_q * q.dxq))
        g = g * (s.top_value / flux) if flux > 0 else np.full_like(g, s.top_value / float(np.sum(mu_q * q.dxq)))
    return g, S0


def _solve_on(case, slaw: SolverLaw, nl: Nonlocal, setup, nodes, g0=None, S0=None, nu0=None):
    """Solve on one mesh (from ``g0(y)``, ``S0`` and the density ``nu0`` when given, else from the local law):
    a :class:`NonlocalLayerResult`, flowing or at rest."""
    o = case.solver
    fem = LayerFEM(setup, nodes, case.mesh.order, slaw, case.density, o)
    prob = FluidityProblem(fem, slaw, nl, case)
    dil = case.density.mode == "dilatancy"
    nu_q = (np.full_like(fem.yq, float(slaw.nu(0.0))) if nu0 is None else nu0) if dil else case.density.nu
    guess, S0 = _initial(prob, case, slaw, nu_q, S0)
    g = guess if g0 is None else g0(fem.basis.doflocs[0])
    log = []
    total = 0
    lam = None
    at_rest = False
    why = "the solution has g <= 0"

    def solve_fixed(g, S0, nu_q):
        return prob.newton(g, S0, nu_q, o.rtol, o.max_newton)

    def flowing(g):
        # g > 0 dominates (a P2 undershoot below 0 in an unresolved boundary layer is warned about, not
        # refused); the other branch of the Kamrin-Henann form near the onset of flow has g <= 0 everywhere
        return float(np.max(g)) > 0 and float(np.max(g)) >= -float(np.min(g))

    try:
        g, S0, it, rn, rel = solve_fixed(g, S0, nu_q)
        total += it
        ok = flowing(g) and float(np.max(g)) > 1e-10 * max(float(np.max(guess)), 1e-300)
    except SolverError as exc:
        ok, why = False, str(exc)
    if not ok and not prob.has_S0:
        lam, mode = prob.rest_stability(nu_q)
        # at the onset the flowing branch has an amplitude of order |lam|: within round-off of the terms
        # of lam, rest and flow are the same solution
        if lam >= -REST_TOL * (prob.slaw.mu_s + 1.0):  # rest is stable: the layer stops
            at_rest, ok = True, True
            g = np.zeros_like(g)
            if prob.D.size:
                g[prob.D] = nl.wall_value
            rn = rel = 0.0
        elif mode is not None:  # rest is unstable: the flowing branch from the unstable mode
            eps = prob.branch_amplitude(lam, mode, nu_q)
            for start in [eps * mode] + [amp * float(np.max(guess)) * mode for amp in (1.0, 1e-2, 1e-4)]:
                try:
                    g, S0, it, rn, rel = solve_fixed(start, S0, nu_q)
                    total += it
                except SolverError as exc:
                    why = str(exc)
                    continue
                if flowing(g) and float(np.max(g)) > 0:
                    ok = True
                    break
    if not ok:
        raise SolverError(f"the nonlocal fluidity equation did not converge to a flowing solution (nonlocal.A = "
                          f"{nl.A:g}, nonlocal.model = {nl.model!r}): {why}; raise mesh.n (the mesh must resolve "
                          "boundary layers as thin as the cooperativity length)")
    log.append({"iterations": total, "residual": float(rn), "correction": float(rel)})
    if dil and not at_rest:
        g, S0, nu_q, its = _density_fixed_point(prob, g, S0, nu_q, log)
        total += its
        rn, rel = log[-1]["residual"], log[-1]["correction"]
    if prob.s.kind == "vertical_chute":
        S0 = prob.chute_S0(fem.fields(nu_q)[3])
    if prob.s.free_surface:
        S0 = float(fem.fields(nu_q)[3][-1])  # S(depth) = 0
    res = NonlocalLayerResult(fem, g, S0, nu_q, slaw, nl, at_rest)
    res.iterations = total
    res.residual, res.correction = float(rn), float(rel)
    res.continuation = log
    res.rest_eigenvalue = lam
    return res


#: rest is taken as stable when its lowest eigenvalue is above -REST_TOL (mu_s + 1) (round-off of its terms)
REST_TOL = 1e-12

def _density_fixed_point(prob: FluidityProblem, g, S0, nu_q, log):
    """``nu = nu(I(|mu|))``, the local law's solid fraction at the stress of that ``nu`` (and of the ``S_0``
    of the solution): a fixed point around Newton, converged when the relative change of ``P`` and of the
    body force is below 1e-12 (7 updates in the chute and shear with gravity of continuum/)."""
    fem, slaw, o = prob.fem, prob.slaw, prob.case.solver
    nu_min = slaw.DENSE_FRACTION * float(slaw.nu(0.0))
    total = 0
    change = math.inf
    for k in range(100):
        P_q, mu_q, F_nodes = prob.stress(nu_q, S0)
        if prob.s.kind == "vertical_chute":
            P_q, mu_q, F_nodes = prob.stress(nu_q, prob.chute_S0(F_nodes))
        mu_top = slaw.mu_2 * (1 - 1e-12) if math.isfinite(slaw.mu_2) else np.inf
        I_q = np.asarray(slaw.I_of_mu(np.minimum(np.abs(mu_q), mu_top)), dtype=float)
        slaw.check_dense(I_q)
        mapped = np.clip(slaw.nu(I_q), nu_min, None)
        old, cur = fem.fields(nu_q), fem.fields(mapped)
        change = max(float(np.max(np.abs(cur[1] - old[1]))) / max(float(np.max(np.abs(cur[1]))), 1e-300),
                     float(np.max(np.abs(cur[3] - old[3]))) / max(float(np.max(np.abs(cur[3]))), 1e-300)
                     if np.any(cur[3]) else 0.0)
        if change < 1e-12:
            return g, S0, nu_q, total
        nu_q = mapped
        g, S0, it, rn, rel = prob.newton(g, S0, nu_q, o.rtol, o.max_newton)
        total += it
        log.append({"density_update": k + 1, "change": change, "iterations": it, "residual": float(rn),
                    "correction": float(rel)})
    raise SolverError(f"nonlocal density fixed point (nu(I)) did not converge in 100 updates (last relative "
                      f"change {change:.3g})")


def solve_layer_nonlocal(case, slaw: SolverLaw, nl: Nonlocal) -> NonlocalLayerResult:
    """The nonlocal layer flow of ``case`` with the resolved table ``nl`` (:func:`fluidity.resolve_nonlocal`).

    Solved on the case's mesh and on the mesh refined twice (each element halved); the returned
    solution is the case mesh's, with ``error_estimate`` the difference of the two (``u_max_rel`` of
    ``max |u|``, ``flux_rel``, ``g_max_rel`` of ``max g``), a warning when it is above ERROR_TARGET.
    """
    from .flows1d import layer_setup, solve_layer

    t0 = time.perf_counter()
    if not isinstance(nl, Nonlocal) or nl.A is None:
        raise ConfigError("nonlocal.A is missing: a nonlocal solve needs the amplitude A")
    setup = layer_setup(case, slaw)
    if nl.A == 0:
        return _local_limit(case, slaw, nl, setup, solve_layer(case, slaw), t0)
    nodes = _nodes(case, setup, _initial_kinks(case, slaw, setup, nl))
    res = _solve_on(case, slaw, nl, setup, nodes)
    for _ in range(MESH_PASSES):  # nodes onto the points where the equation is not smooth, once they are known
        kinks = _kinks(res, nl)
        if case.mesh.grading != "graded" or all(np.min(np.abs(nodes - k)) <= 1e-9 * setup.L for k in kinks):
            break
        nodes = _nodes(case, setup, kinks)
        res = _solve_on(case, slaw, nl, setup, nodes, g0=res.fluidity, S0=res.S0, nu0=_density_on(res, nodes))
    fine_nodes = np.sort(np.concatenate([nodes, 0.5 * (nodes[1:] + nodes[:-1])]))
    fine = _solve_on(case, slaw, nl, setup, fine_nodes, g0=res.fluidity, S0=res.S0, nu0=_density_on(res, fine_nodes))
    res.error_estimate = _difference(res, fine)
    res.warnings.extend(_warnings(res))
    res.wall_time_s = time.perf_counter() - t0
    return res


def _density_on(res: NonlocalLayerResult, nodes):
    """The density of ``res`` at the quadrature points of a mesh with ``nodes`` (interpolated), or None
    with a constant density."""
    if np.ndim(res.nu_q) < 2:
        return None
    from skfem import Basis, ElementLineP2, MeshLine

    yq = res.fem.yq.ravel()
    order = np.argsort(yq)
    b = Basis(MeshLine(np.asarray(nodes, dtype=float)), ElementLineP2(), intorder=2 * res.order + 4)
    yf = np.asarray(b.global_coordinates())[0]
    return np.interp(yf, yq[order], np.asarray(res.nu_q).ravel()[order])


#: graded meshes: solves with the nodes moved onto the points where the equation is not smooth
MESH_PASSES = 2


def _initial_kinks(case, slaw: SolverLaw, setup, nl: Nonlocal) -> list[float]:
    """The points where ``f(g; mu, P)`` is not smooth in ``y``, from the statics before solving: the chute's
    centre (``|mu|`` has a kink at ``mu = 0``) and, for Kamrin-Koval (whose ``|mu - mu_s|`` and ``g_loc`` have
    kinks at ``mu_s``), the yield points of a chute of constant density (exact before solving: its stress
    does not depend on the flow; otherwise they depend on ``S_0`` or the density and are placed after the
    first solve)."""
    if case.mesh.grading != "graded":
        return []
    out = [0.5 * setup.L] if setup.kind == "vertical_chute" else []
    if nl.model == "kamrin-koval" and setup.kind == "vertical_chute" and case.density.mode == "constant":
        # S = rho_s nu g (W/2 - y), P = P_wall: |mu| = mu_s at W/2 -+ mu_s P_wall / (rho_s nu g)
        d = slaw.mu_s * case.flow.P_wall / (slaw.grain_density * case.density.nu * case.flow.gravity)
        out += [0.5 * setup.L - d, 0.5 * setup.L + d] if d < 0.5 * setup.L else []
    return sorted(out)


def _kinks(res: NonlocalLayerResult, nl: Nonlocal) -> list[float]:
    """:func:`_initial_kinks` from the solution's own stress (its ``S_0`` and density)."""
    from scipy.optimize import brentq

    s = res.setup
    out = [0.5 * s.L] if s.kind == "vertical_chute" else []
    if nl.model != "kamrin-koval" or s.free_surface:
        return out
    mu_s = res.slaw.mu_s
    y = res.sample_points(16)
    m = np.abs(res.friction(y)) - mu_s
    f = lambda t: float(np.abs(res.friction(np.array([t])))[0]) - mu_s  # noqa: E731
    for i in np.nonzero(m[:-1] * m[1:] < 0)[0]:
        out.append(brentq(f, y[i], y[i + 1], xtol=1e-13 * s.L))
    return sorted(out)


def _difference(res: NonlocalLayerResult, fine: NonlocalLayerResult) -> dict:
    """The estimate of the error of ``res``: its difference from ``fine`` on 8 points per element."""
    y = res.sample_points(8)
    if res.at_rest and fine.at_rest:
        return {"u_max_rel": 0.0, "flux_rel": 0.0, "g_max_rel": 0.0, "at_rest": True,
                "method": "difference from the solve on the mesh refined twice"}
    u, uf = res.velocity(y), fine.velocity(y)
    g, gf = res.fluidity(y), fine.fluidity(y)
    scale = max(float(np.max(np.abs(uf))), 1e-300)
    q, qf = res.flux(), fine.flux()
    return {"u_max_rel": float(np.max(np.abs(u - uf))) / scale,
            "flux_rel": abs(q - qf) / max(abs(qf), 1e-300),
            "g_max_rel": float(np.max(np.abs(g - gf))) / max(float(np.max(np.abs(gf))), 1e-300),
            "at_rest": bool(res.at_rest), "method": "difference from the solve on the mesh refined twice"}


def _warnings(res: NonlocalLayerResult) -> list[str]:
    out = []
    est = res.error_estimate or {}
    e = max(est.get("u_max_rel", 0.0), est.get("flux_rel", 0.0))
    if e > ERROR_TARGET:
        out.append(f"the error estimate of the nonlocal solution (difference from the mesh refined twice) is {e:.1e} "
                   f"of max |u| or of the flux, above {ERROR_TARGET:g}: raise mesh.n")
    g_max, g_min = float(np.max(res.g_dofs)), float(np.min(res.g_dofs))
    if not res.at_rest and g_min < -1e-6 * g_max:
        xi_min = float(res.nonlocal_.A / np.sqrt(np.max(np.abs(np.abs(res.friction(res.doflocs)) - res.slaw.mu_s))))
        out.append(f"the fluidity undershoots to {g_min / g_max:.2g} of its maximum (negative g: a boundary layer "
                   f"thinner than the mesh, whose smallest cooperativity length is {xi_min:.3g} d against "
                   f"elements of {float(np.max(np.diff(res.nodes))):.3g} d); raise mesh.n")
    if res.at_rest:
        out.append(f"the layer is at rest: rest is linearly stable under the nonlocal fluidity equation (lowest "
                   f"eigenvalue {res.rest_eigenvalue:.3g} >= 0; nonlocal.A = {res.nonlocal_.A:g}), so no flowing "
                   "solution exists (below the stopping angle of a thin layer, MODEL.md)")
    return out


def _local_limit(case, slaw, nl, setup, local, t0) -> NonlocalLayerResult:
    """``A = 0``: the local solution, with ``g = |gamma_dot| / |mu|`` on its mesh."""
    nodes = local.nodes
    fem = LayerFEM(setup, nodes, local.order, slaw, case.density, case.solver)
    x = fem.basis.doflocs[0]
    P, S = local.pressure(x), local.shear_stress(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(P > 0, np.abs(S) / np.where(P > 0, P, 1.0), 0.0)
        g = np.where(mu > 0, np.abs(local.recovered_shear_rate(x)) / np.where(mu > 0, mu, 1.0), 0.0)
    res = NonlocalLayerResult(fem, g, local.tau_nodes[0], local.nu_q, slaw, nl,
                              at_rest=bool((local.error_estimate or {}).get("at_rest", False)))
    res.iterations, res.residual, res.correction = local.iterations, local.residual, local.correction
    res.continuation = list(local.continuation)
    res.error_estimate = dict(local.error_estimate or {}, method="the local solver's estimate (A = 0)")
    res.warnings = list(local.warnings)
    res.yield_points = list(local.yield_points)
    res.wall_time_s = time.perf_counter() - t0
    res._local = local
    res._local_flux = float(np.sum(fem.value(local.u_dofs) * fem.dxq))
    res.u_dofs = local.u_dofs
    return res


