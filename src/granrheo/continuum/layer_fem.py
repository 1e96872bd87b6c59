"""The finite-element discretisation of a layer flow: basis, quadrature kernels, density fields.

:class:`LayerFEM` holds one mesh (scikit-fem ``MeshLine``, P1 or P2): the basis and its quadrature
points, the element kernels of the residual ``R(u; v) = int tau v' dy - int f v dy`` and of the
tangent ``int dtau/du' du' v'`` (assembled by the solver's own vectorised quadrature, then a banded
Cholesky in the y order of the free dofs), and the pressure ``P(y)`` and body force ``f(y)`` of a
density field. :class:`LayerResult` is a converged solution with its evaluation anywhere
(``u``, ``u'``, the statically admissible ``P`` and ``S``) and its profiles (docs/continuum.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from skfem import Basis, ElementLineP1, ElementLineP2, MeshLine

from .law import SolverLaw


@dataclass
class LayerSetup:
    """What the 1D solver needs to know about a flow (built by :func:`layer_setup`)."""

    kind: str
    L: float
    top_value: float | None  # Dirichlet value at y = L, None for a free surface
    normal_gravity: float  # g_n: dP/dy = -rho_s nu g_n (from the top, P(L) = P_top)
    P_top: float
    along_gravity: float  # g_t: f = rho_s nu g_t
    free_surface: bool
    gd_scale: float  # a shear-rate scale, start of the continuation
    u_guess: str  # "linear" or "zero"
    I_max: float = 1e6  # the largest I the flow may need (divergence guard)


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
            S_w, _ = chute_wall_stress(slaw, fl.W, fl.P_wall, fl.gravity, case.density)  # NoSteadyFlow if none
            I_w = float(slaw.I_of_mu(S_w / fl.P_wall))
        return LayerSetup(k, fl.W, 0.0, 0.0, fl.P_wall, fl.gravity, False, 0.3 * math.sqrt(fl.P_wall), "zero",
                          max(1e6, 100.0 * I_w))
    raise ValueError(f"not a layer flow: {k}")


def _lagrange_integration_matrix(xq: np.ndarray, x_eval: np.ndarray | None = None) -> np.ndarray:
    """``M[q, j] = int_{x[q]}^{1} l_j(x) dx`` for the Lagrange basis ``l_j`` on the points ``xq`` of [0, 1]
    (``x = xq`` unless ``x_eval`` is given)."""
    nq = xq.size
    x = xq if x_eval is None else np.asarray(x_eval, dtype=float)
    V = np.vander(xq, nq, increasing=True)  # V[q, k] = xq^k
    C = np.linalg.inv(V)  # l_j(x) = sum_k C[k, j] x^k
    k = np.arange(nq)
    Fq = (1.0 - x[:, None] ** (k + 1)) / (k + 1)  # int_{x}^1 t^k
    return Fq @ C



@dataclass
class LayerResult:
    nodes: np.ndarray
    order: int
    u_dofs: np.ndarray
    doflocs: np.ndarray
    element_dofs: np.ndarray
    slaw: SolverLaw
    setup: LayerSetup
    iterations: int
    residual: float
    correction: float
    continuation: list
    nu_q: np.ndarray
    P_nodes: np.ndarray
    tau_nodes: np.ndarray
    yield_points: list
    wall_time_s: float
    log: list = field(default_factory=list)
    regularisation_error: float | None = None  # a posteriori estimate (LayerSolver.regularisation_error)
    delta: float | None = None  # the last delta of the continuation (solver.delta or tightened)
    warnings: list = field(default_factory=list)  # one line each: what may be wrong with this solution
    error_estimate: dict | None = None  # equilibrium_error() of the returned solution
    xq: np.ndarray | None = None  # reference quadrature points of nu_q on [0, 1]
    wq: np.ndarray | None = None  # and their weights

    # --- evaluation of the FE solution anywhere
    def _locate(self, y):
        y = np.clip(np.asarray(y, dtype=float), self.nodes[0], self.nodes[-1])
        e = np.clip(np.searchsorted(self.nodes, y, side="right") - 1, 0, self.nodes.size - 2)
        a, b = self.nodes[e], self.nodes[e + 1]
        return y, e, (y - a) / (b - a), b - a

    def evaluate(self, y):
        """``u`` and ``u'`` at the points ``y`` (one-sided inside the element that contains y)."""
        y, e, xi, h = self._locate(y)
        dofs = self.element_dofs[:, e]  # (nloc, m)
        vals = self.u_dofs[dofs]
        if self.order == 1:
            u = vals[0] * (1 - xi) + vals[1] * xi
            du = (vals[1] - vals[0]) / h
        else:  # vertex 0, vertex 1, midpoint (scikit-fem ElementLineP2)
            l0 = (1 - xi) * (1 - 2 * xi)
            l1 = xi * (2 * xi - 1)
            l2 = 4 * xi * (1 - xi)
            u = vals[0] * l0 + vals[1] * l1 + vals[2] * l2
            du = (vals[0] * (4 * xi - 3) + vals[1] * (4 * xi - 1) + vals[2] * (4 - 8 * xi)) / h
        return u, du

    def sample_points(self, per_element: int = 8) -> np.ndarray:
        s = np.linspace(0.0, 1.0, per_element + 1)[:-1]
        a, h = self.nodes[:-1], np.diff(self.nodes)
        return np.concatenate([(a[:, None] + h[:, None] * s[None, :]).ravel(), self.nodes[-1:]])

    def _G(self, y):
        """``G(y) = int_y^L rho_s nu``: exact for the solver's density field (the Lagrange polynomial
        through its quadrature-point values in each element, as the solver integrates it)."""
        y = np.asarray(y, dtype=float)
        rs = self.slaw.grain_density
        L = self.setup.L
        if self.nu_q is None or np.ndim(self.nu_q) < 2 or self.xq is None:
            return rs * float(np.mean(self.nu_q)) * (L - np.clip(y, 0.0, L))
        rho = rs * self.nu_q  # (n_el, nq)
        h = np.diff(self.nodes)
        tot = h * (rho @ self.wq)
        G_nodes = np.concatenate([np.cumsum(tot[::-1])[::-1], [0.0]])
        yc, e, xi, hh = self._locate(y)
        M = _lagrange_integration_matrix(self.xq, np.atleast_1d(xi))  # (m, nq)
        return G_nodes[e + 1] + hh * np.einsum("mj,mj->m", M, rho[e])

    def pressure(self, y):
        """``P(y) = P_top + g_n int_y^L rho_s nu`` (exact for the discrete density field)."""
        s = self.setup
        return s.P_top + s.normal_gravity * self._G(y)

    def shear_stress(self, y):
        """The statically admissible shear stress ``tau(0) - int_0^y f`` (exact for the discrete equilibrium;
        ``tau(0)`` the base reaction, or from symmetry in the chute, or from ``tau(depth) = 0`` on an incline)."""
        s = self.setup
        G = self._G(y)
        if s.free_surface:  # tau(L) = 0: S = g_t G, without the cancellation of tau(0) - g_t (G(0) - G)
            return s.along_gravity * G
        G0 = self._G(np.array([0.0]))[0]
        return self.tau_nodes[0] - s.along_gravity * (G0 - G)

    def _law_shear_rate(self, P, S):
        """``sign(S) sqrt(P) I(|S| / P)``: 0 where rigid (``|S| <= mu_s P``) and where ``P <= 0``."""
        slaw = self.slaw
        Pp = np.where(P > 0, P, 1.0)
        m = np.abs(S) / Pp
        if math.isfinite(slaw.mu_2):
            m = np.minimum(m, np.nextafter(slaw.mu_2, 0.0))
        I = np.asarray(slaw.I_of_mu(m), dtype=float)
        return np.where(P > 0, np.sign(S) * np.sqrt(Pp) * I, 0.0)

    def recovered_shear_rate(self, y):
        """The shear rate of the statically admissible stress under the law without regularisation,
        ``sign(S) sqrt(P) I(|S| / P)`` (0 where rigid, ``|S| <= mu_s P``, and where ``P <= 0``)."""
        return self._law_shear_rate(self.pressure(y), self.shear_stress(y))

    def _consistent_stress(self, yf):
        """``P`` and ``S`` on the sorted points ``yf`` (``yf[0] = 0``, ``yf[-1] = L``) with the density
        ``nu(I(|S| / P))`` of that stress itself (dilatancy mode: 4 fixed-point passes, trapezoid integration
        of ``G = int_y^L rho_s nu`` on ``yf``), and ``S(0)`` from the same rule as the solver's (zero shear at a
        free surface, at the centre of the chute, the discrete base reaction otherwise)."""
        s, sl = self.setup, self.slaw
        G = self._G(yf)

        def stress(G):
            P = s.P_top + s.normal_gravity * G
            if s.free_surface:
                tau0 = s.along_gravity * G[0]
            elif s.kind == "vertical_chute":
                tau0 = s.along_gravity * (G[0] - np.interp(0.5 * s.L, yf, G))
            else:
                tau0 = self.tau_nodes[0]
            return P, tau0 - s.along_gravity * (G[0] - G)

        if self.nu_q is not None and np.ndim(self.nu_q) == 2:
            nu_min = sl.DENSE_FRACTION * float(sl.nu(0.0))
            for _ in range(4):
                P, S = stress(G)
                I = np.abs(self._law_shear_rate(P, S)) / np.sqrt(np.where(P > 0, P, 1.0))
                rho = sl.grain_density * np.clip(sl.nu(I), nu_min, None)
                seg = 0.5 * (rho[1:] + rho[:-1]) * np.diff(yf)
                G = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
        return stress(G)

    def equilibrium_error(self, n_sub: int = 4) -> dict:
        """A posteriori estimate of the whole error of ``u`` (regularisation and discretisation) and of the flux.

        In a layer flow the discrete stress is statically admissible (:meth:`shear_stress`), so the law gives
        the shear rate pointwise (:meth:`recovered_shear_rate`; in dilatancy mode with the density of that
        stress, :meth:`_consistent_stress`; with a moving top wall ``S(0)`` is chosen so that this velocity
        reaches the wall's, as in the exact solution) and the velocity it implies,
        ``u*(y) = int_0^y gamma_dot*`` (8-point Gauss-Legendre on ``n_sub`` pieces of each element; on the
        piece at a free surface ``y = L - (L - a)(1 - s)^2`` takes out the ``(L - y)^{1/2}`` singularity),
        and the flux ``Q* = int_0^L (L - t) gamma_dot*(t) dt``. Returns ``u_max_rel =
        max |u_h - u*| / max |u*|`` (on the piece ends), ``flux_rel = |Q_h - Q*| / |Q*|`` and ``at_rest``
        (``gamma_dot* = 0`` everywhere: the exact layer does not move, ``u_h`` is the creep of the
        regularisation).
        """
        L = self.setup.L
        xg, wg = np.polynomial.legendre.leggauss(8)
        xg, wg = 0.5 * (xg + 1.0), 0.5 * wg
        t = np.linspace(0.0, 1.0, n_sub + 1)[:-1]
        a, h = self.nodes[:-1], np.diff(self.nodes)
        edges = np.concatenate([(a[:, None] + h[:, None] * t[None, :]).ravel(), [self.nodes[-1]]])
        lo, width = edges[:-1, None], np.diff(edges)[:, None]
        Y = lo + width * xg[None, :]
        Wt = width * wg[None, :] * np.ones_like(Y)
        if self.setup.free_surface:  # the last piece: y = lo + width (1 - (1 - s)^2)
            Y[-1] = lo[-1] + width[-1] * (1.0 - (1.0 - xg) ** 2)
            Wt[-1] = width[-1] * wg * 2.0 * (1.0 - xg)
        yf = np.unique(np.concatenate([edges, Y.ravel()]))
        P_f, S_f = self._consistent_stress(yf)
        P_Y, S_Y = np.interp(Y.ravel(), yf, P_f), np.interp(Y.ravel(), yf, S_f)
        V = self.setup.top_value
        shift = 0.0
        if V:  # a moving top wall: S(0) is the root of u*(L) = V (monotone in S(0)), as in the exact solution
            from scipy.optimize import brentq

            def top(c):
                return float((Wt.ravel() * self._law_shear_rate(P_Y, S_Y + c)).sum()) - V

            # bracket the root outwards from the discrete S(0), between the yield stress and mu_2 P at the top
            lo_lim = self.slaw.mu_s * P_f[-1] - S_f[-1]
            hi_lim = self.slaw.mu_2 * P_f[-1] - S_f[-1] if math.isfinite(self.slaw.mu_2) else math.inf
            step = 1e-9 * max(abs(S_f[0]), 1e-300)
            lo, hi = max(lo_lim, -step), min(hi_lim, step)
            for _ in range(60):
                f_lo, f_hi = top(lo), top(hi)
                if f_lo <= 0 <= f_hi:
                    break
                step *= 8.0
                lo = max(lo_lim, -step) if f_lo > 0 else lo
                hi = min(hi_lim, step) if f_hi < 0 else hi
            shift = brentq(top, lo, hi, xtol=1e-300, rtol=1e-15) if f_lo < 0 < f_hi else 0.0
        G = self._law_shear_rate(P_Y, S_Y + shift).reshape(Y.shape)
        u_star = np.concatenate([[0.0], np.cumsum((Wt * G).sum(axis=1))])
        q_star = float(((L - Y) * Wt * G).sum())
        u_h, _ = self.evaluate(edges)
        q_h = float((Wt * self.evaluate(Y.ravel())[0].reshape(Y.shape)).sum())  # exact for the P1/P2 pieces
        scale = float(np.max(np.abs(u_star)))
        at_rest = not float(np.max(np.abs(G))) > 0
        if at_rest:
            return {"u_max_rel": math.inf if np.any(u_h) else 0.0, "flux_rel": math.inf if q_h else 0.0,
                    "at_rest": True}
        return {"u_max_rel": float(np.max(np.abs(u_h - u_star))) / scale,
                "flux_rel": abs(q_h - q_star) / max(abs(q_star), 1e-300), "at_rest": False}

    def profiles(self, y=None) -> dict:
        """Profiles with the DEM names and sign conventions (docs/continuum.md, "Profiles").

        ``y`` (0 at the base / bottom wall; default: the mesh nodes and the P2 midpoints), ``u`` (the FE
        velocity), ``S`` (the statically admissible shear stress, positive where u increases with y),
        ``sigma_xy = -S`` (DEM stresses are compressive positive), ``P``, ``sigma_yy = sigma_xx = P`` (the
        incompressible mu(I) model has isotropic normal stresses), ``mu = S / P`` (signed, as the DEM's
        ``-sigma_xy / P``; at a free surface, where ``S = P = 0``, its limit, ``S / P`` just below),
        ``I = I(|S| / P)`` and ``gamma_dot = sign(S) sqrt(P) I`` (the law at the solution's stress:
        0 where rigid, and no artefact of the discrete shear rate where ``P -> 0``; the FE derivative of
        u differs from it by the regularisation and discretisation errors, :meth:`equilibrium_error`),
        ``nu`` (constant, or ``nu(I)`` down to the dense-flow bound, as the solver uses it), and
        ``v = 0``, ``mu_norm = |mu|``, ``gamma_dot_norm = |gamma_dot|`` (the names of the 2D profiles).
        """
        if y is None:
            y = np.unique(np.concatenate([self.nodes, np.sort(self.doflocs)]))
        y = np.asarray(y, dtype=float)
        u, _ = self.evaluate(y)
        P = self.pressure(y)
        S = self.shear_stress(y)
        surface = ~(P > 0)
        if np.any(surface):  # S = P = 0: the limit of S / P, taken inside the last element
            y_in = self.nodes[-1] - 1e-3 * (self.nodes[-1] - self.nodes[-2])
            ratio = float(self.shear_stress(np.array([y_in]))[0] / self.pressure(np.array([y_in]))[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            mu = np.where(surface, ratio if np.any(surface) else np.nan, S / np.where(surface, 1.0, P))
        gd = self.recovered_shear_rate(y)
        m = np.abs(mu)
        if math.isfinite(self.slaw.mu_2):
            m = np.minimum(m, np.nextafter(self.slaw.mu_2, 0.0))
        I = np.asarray(self.slaw.I_of_mu(np.where(np.isfinite(m), m, 0.0)), dtype=float)
        if self.nu_q is not None and np.ndim(self.nu_q) == 2:
            nu = np.clip(self.slaw.nu(I), self.slaw.DENSE_FRACTION * float(self.slaw.nu(0.0)), None)
        else:
            nu = np.full_like(y, float(self.nu_q))
        return {"y": y, "u": u, "v": np.zeros_like(y), "gamma_dot": gd, "gamma_dot_norm": np.abs(gd), "P": P,
                "sigma_yy": P, "sigma_xx": P.copy(), "S": S, "sigma_xy": -S, "mu": mu, "mu_norm": np.abs(mu),
                "I": I, "nu": nu}


class LayerFEM:
    """One mesh: basis, quadrature points, element kernels, fields P(y), f(y) for a density field."""

    def __init__(self, setup: LayerSetup, nodes: np.ndarray, order: int, slaw: SolverLaw, density, opts):
        self.setup = setup
        self.nodes = nodes
        self.order = order
        self.slaw = slaw
        self.density = density
        self.opts = opts
        mesh = MeshLine(nodes)
        elem = ElementLineP1() if order == 1 else ElementLineP2()
        self.basis = Basis(mesh, elem, intorder=2 * order + 4)
        self.yq = np.asarray(self.basis.global_coordinates())[0]  # (nel, nq)
        self.h = np.diff(nodes)
        xq = self.basis.quadrature[0][0]
        self.wq = self.basis.quadrature[1]
        self.Mint = _lagrange_integration_matrix(xq)
        tol = 1e-12 * setup.L  # (np.isclose's default rtol would take nodes within 1e-5 L for the wall)
        self.D = self.basis.get_dofs(lambda x: np.abs(x[0]) <= tol).all()
        self.n_base = self.D.size
        self.Dvals = [0.0]
        if setup.top_value is not None:
            top = self.basis.get_dofs(lambda x: np.abs(x[0] - setup.L) <= tol).all()
            self.D = np.concatenate([self.D, top])
            self.Dvals = [0.0, setup.top_value]
        self.Dvalue = np.zeros(self.D.size)
        self.Dvalue[-1] = self.Dvals[-1]
        self.free = np.setdiff1d(np.arange(self.basis.N), self.D)
        self._setup_kernels()
        self.rho_s = slaw.grain_density
        # no flow can be faster than I = I_max (1e6, or 100 times the I the loading needs) everywhere
        P_max = setup.P_top + setup.normal_gravity * self.rho_s * setup.L
        self.u_bound = setup.I_max * setup.L * math.sqrt(max(P_max, setup.P_top, 1e-300)) \
            + 1e3 * (setup.top_value or 0.0)

    # --- element kernels: the basis values at the quadrature points, vectorised over elements
    def _setup_kernels(self):
        b = self.basis
        nloc = b.Nbfun
        self.edofs = b.element_dofs  # (nloc, nel)
        self.phi = np.array([np.asarray(b.basis[i][0]) for i in range(nloc)])  # (nloc, nel, nq)
        self.dphi = np.array([np.asarray(b.basis[i][0].grad[0]) for i in range(nloc)])
        self.dxq = np.asarray(b.dx)  # quadrature weights times the Jacobian, (nel, nq)
        # the free dofs ordered along y: the tangent is then banded (half-bandwidth = order)
        x = b.doflocs[0]
        self.perm = self.free[np.argsort(x[self.free], kind="stable")]
        red = np.full(b.N, -1)
        red[self.perm] = np.arange(self.perm.size)
        self.band = self.order
        nf = self.perm.size
        rows, cols, sel = [], [], []
        nel = self.edofs.shape[1]
        for i in range(nloc):
            for j in range(nloc):
                ri, rj = red[self.edofs[i]], red[self.edofs[j]]
                keep = (ri >= 0) & (rj >= 0) & (ri <= rj)
                rows.append(self.band + ri[keep] - rj[keep])
                cols.append(rj[keep])
                sel.append((i * nloc + j) * nel + np.nonzero(keep)[0])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        if rows.size and (rows.min() < 0 or rows.max() > self.band):
            raise RuntimeError("layer mesh: the tangent is not banded in the y order of the dofs")
        self._ab_index = rows * nf + cols
        self._ab_sel = np.concatenate(sel)
        self._nf = nf

    def grad(self, u):
        return np.einsum("ie,ieq->eq", u[self.edofs], self.dphi)

    def value(self, u):
        return np.einsum("ie,ieq->eq", u[self.edofs], self.phi)

    def flux(self, u) -> float:
        """The mass flux (per unit bulk density) ``Q = int_0^L u dy``."""
        return float(np.sum(self.value(u) * self.dxq))

    def assemble_residual(self, tau, f):
        loc = np.einsum("eq,ieq->ie", tau * self.dxq, self.dphi) - np.einsum("eq,ieq->ie", f * self.dxq, self.phi)
        return np.bincount(self.edofs.ravel(), weights=loc.ravel(), minlength=self.basis.N)

    def solve_tangent(self, dtau, rhs_free_perm):
        """Solve the tangent system (free dofs, in the y order of ``perm``), banded Cholesky."""
        from scipy.linalg import LinAlgError, solve_banded, solveh_banded

        kloc = np.einsum("eq,ieq,jeq->ije", dtau * self.dxq, self.dphi, self.dphi).ravel()
        nf, w = self._nf, self.band
        if nf == 0:
            return np.zeros(0)
        ab = np.bincount(self._ab_index, weights=kloc[self._ab_sel], minlength=(w + 1) * nf).reshape(w + 1, nf)
        if nf <= w + 1:  # a tiny mesh: dense
            A = np.zeros((nf, nf))
            for k in range(w + 1):
                for j in range(nf):
                    i = j - (w - k)
                    if 0 <= i < nf:
                        A[i, j] = A[j, i] = ab[k, j]
            return np.linalg.solve(A, rhs_free_perm)
        try:
            return solveh_banded(ab, rhs_free_perm, check_finite=False)
        except LinAlgError:  # not positive definite at round-off: the general banded LU
            full = np.zeros((2 * w + 1, nf))
            full[:w + 1] = ab
            for k in range(1, w + 1):  # lower diagonals from the upper ones (symmetric)
                full[w + k, :nf - k] = ab[w - k, k:]
            return solve_banded((w, w), full, rhs_free_perm)

    # --- density-dependent fields
    def fields(self, nu_q):
        """P at quadrature points and nodes, f at quadrature points, for the solid fraction ``nu_q``."""
        s = self.setup
        rho_q = self.rho_s * nu_q * np.ones_like(self.yq)
        # G(y) = int_y^L rho dy: element totals, then within the element by Lagrange integration
        tot = self.h * (rho_q @ self.wq)
        G_nodes = np.concatenate([np.cumsum(tot[::-1])[::-1], [0.0]])
        G_q = G_nodes[1:, None] + self.h[:, None] * (rho_q @ self.Mint.T)
        P_q = s.P_top + s.normal_gravity * G_q
        P_nodes = s.P_top + s.normal_gravity * G_nodes
        f_q = s.along_gravity * rho_q
        F_nodes = s.along_gravity * (G_nodes[0] - G_nodes)  # int_0^y f
        self._F_q = s.along_gravity * (G_nodes[0] - G_q)
        return P_q, P_nodes, f_q, F_nodes

    def tau_at_base(self, u, P_q, f_q, F_nodes, slaw) -> float:
        """``tau(0)`` of the statically admissible stress ``tau(y) = tau(0) - int_0^y f``: from
        ``tau(depth) = 0`` at a free surface, from the symmetry ``tau(W/2) = 0`` in the chute, else the
        reaction of the discrete solution at the base."""
        s = self.setup
        if s.free_surface:
            return float(F_nodes[-1])
        if s.kind == "vertical_chute":
            return float(np.interp(0.5 * s.L, self.nodes, F_nodes))
        tau, _ = slaw.shear_stress(self.grad(u), P_q)
        r_full = self.assemble_residual(tau, f_q)
        return -float(r_full[self.D[:self.n_base]].sum())

    def initial(self):
        x = self.basis.doflocs[0]
        if self.setup.u_guess == "linear":
            return (self.setup.top_value or 0.0) * x / self.setup.L
        return np.zeros(self.basis.N)

    def yield_points(self, P_nodes, tau_nodes):
        slaw = self.slaw
        if slaw.mu_s <= 0 or slaw.partial_regularisation:
            return []
        tol = 1e-9 * max(np.max(np.abs(tau_nodes)), 1e-300)
        out = []
        for sign in (1.0, -1.0):  # tau = +mu_s P and tau = -mu_s P: both linear inside an element
            g = sign * tau_nodes - slaw.mu_s * P_nodes
            sgn = np.where(np.abs(g) <= tol, 0.0, np.sign(g))
            out += [float(self.nodes[i]) for i in np.nonzero(sgn == 0)[0] if 0 < i < self.nodes.size - 1]
            for i in np.nonzero(sgn[:-1] * sgn[1:] < 0)[0]:
                a, b = self.nodes[i], self.nodes[i + 1]
                out.append(float(a + (b - a) * g[i] / (g[i] - g[i + 1])))
        out = sorted(out)
        return [y for k, y in enumerate(out) if k == 0 or y - out[k - 1] > 1e-9 * self.setup.L]


