"""The finite-element discretisation of a layer flow: basis, quadrature kernels, density fields.

:class:`LayerFEM` holds one mesh (scikit-fem ``MeshLine``, P1 or P2): the basis and its quadrature
points, the element kernels of the residual ``R(u; v) = int tau v' dy - int f v dy`` and of the
tangent ``int dtau/du' du' v'`` (assembled by the solver's own vectorised quadrature, then a banded
Cholesky in the y order of the free dofs), and the pressure ``P(y)`` and body force ``f(y)`` of a
density field (the solution itself: :mod:`.layer_result`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


