"""A converged layer solution (:class:`LayerResult`): evaluation anywhere, profiles, a posteriori error.

``u`` and ``u'`` from the FE dofs; ``P`` and ``S`` exact for the discrete density field (the pressure
integrated from it, the shear stress statically admissible); the profiles of docs/continuum.md
("Profiles") from that stress under the law; and the estimate of the whole error of ``u`` and of its
flux from the velocity the stress implies (:meth:`LayerResult.equilibrium_error`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .layer_fem import LayerSetup, _lagrange_integration_matrix
from .law import SolverLaw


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
        max |u_h - u*| / max |u*|`` (on the piece ends), ``flux_rel = |Q_h - Q*| / |Q*|``, ``at_rest``
        (``gamma_dot* = 0`` everywhere: the exact layer does not move, ``u_h`` is the creep of the
        regularisation) and ``S_base``, the ``S(0)`` of that stress.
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
        s_base = float(S_f[0] + shift)
        if at_rest:
            return {"u_max_rel": math.inf if np.any(u_h) else 0.0, "flux_rel": math.inf if q_h else 0.0,
                    "at_rest": True, "S_base": s_base}
        return {"u_max_rel": float(np.max(np.abs(u_h - u_star))) / scale,
                "flux_rel": abs(q_h - q_star) / max(abs(q_star), 1e-300), "at_rest": False, "S_base": s_base}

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
