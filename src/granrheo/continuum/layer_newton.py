"""Newton and continuation for a layer flow on one mesh (:class:`LayerSolver`).

Newton with the consistent tangent ``dtau/du'`` (symmetric positive definite, banded), a trust region
on the shear rate and a backtracking line search on the convex energy
``E(u) = int Phi(u', P) dy - int f u dy`` (``Phi`` the dissipation potential of
:class:`~granrheo.continuum.law.SolverLaw`), continuation in ``delta`` from a shear-rate scale of the
flow down to the final ``delta`` by factors ``solver.delta_factor``, and in dilatancy mode a fixed point
on the density ``nu(I)`` (``I`` from the statically admissible stress) around Newton. Converged when the
Newton correction ``|du|_inf <= rtol |u|_inf``; every failure raises :class:`SolverError` with the reason.
"""

from __future__ import annotations

import math

import numpy as np

from .layer_fem import LayerFEM
from .law import NoSteadyFlow, SolverError


class LayerSolver(LayerFEM):
    """:class:`LayerFEM` with Newton, the continuation in ``delta`` and the density fixed point.

    ``delta_final``: the last ``delta`` of the continuation (``solver.delta``, or smaller when the driver
    tightens it to meet the regularisation error target).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.delta_final = self.opts.delta

    def newton(self, u, P_q, f_q, slaw, rtol, max_iter, budget):
        """Newton + backtracking line search; returns (u, iterations, |R|, |du|/|u|)."""
        free = self.free
        it = 0
        res_norm = np.inf
        rel = np.inf

        perm = self.perm

        def residual(uu):
            tau, dtau = slaw.shear_stress(self.grad(uu), P_q)
            return self.assemble_residual(tau, f_q), dtau

        def energy(uu):
            phi = slaw.dissipation_potential(self.grad(uu), P_q) - f_q * self.value(uu)
            return float(np.sum(phi * self.dxq))

        r, dtau = residual(u)
        res_norm = np.linalg.norm(r[free])
        # the scale of the residual's terms (stress and body force): |R| below 1e-12 of it is round-off
        tau_abs, _ = slaw.shear_stress(np.abs(self.grad(u)) + slaw.delta, P_q)
        r_scale = float(np.linalg.norm(self.assemble_residual(np.abs(tau_abs), -np.abs(f_q))[free])) + 1e-300
        while it < max_iter:
            if it >= budget:
                raise SolverError(f"Newton: total iteration budget ({self.opts.max_total}) exhausted at "
                                  f"delta = {slaw.delta:.3g} (|R| = {res_norm:.3g}); raise solver.max_total or "
                                  f"solver.delta")
            du = np.zeros_like(u)
            with np.errstate(all="ignore"):
                du[perm] = self.solve_tangent(dtau, -r[perm])
            if not np.all(np.isfinite(du)):
                raise SolverError(f"Newton: non-finite correction at delta = {slaw.delta:.3g} "
                                  "(singular tangent; check the law and the loading)")
            rel_full = float(np.max(np.abs(du)) / max(np.max(np.abs(u)), 1e-300))
            if rel_full <= rtol:  # the full correction is negligible: take it (the energy is at round-off)
                u = u + du
                rn, _ = residual(u)
                return u, it + 1, float(np.linalg.norm(rn[free])), rel_full
            # backtracking (Armijo, safeguarded quadratic) on the convex energy E = int Phi(u') - int f u;
            # dE/ds along the step is R(u + s du) . du
            g0 = float(r[free] @ du[free])
            E0 = energy(u)
            # trust region on the shear rate, in a log sense: at no quadrature point may |u'| grow by more
            # than 4 (|u'| + delta) or shrink below a fifth (overshoots of a bounded stress law are useless)
            gd0 = self.grad(u)
            dg = self.grad(du)
            sg = np.where(gd0 >= 0, 1.0, -1.0)
            a, d = np.abs(gd0), sg * dg  # move towards larger |u'| when d > 0
            up = 4.0 * (a + slaw.delta)
            down = 0.8 * a + 4.0 * slaw.delta
            with np.errstate(divide="ignore", invalid="ignore"):
                smax = np.where(d > up, up / d, np.where(-d > down, down / -d, 1.0))
            step0 = step = float(min(1.0, np.min(smax)))
            accepted = False
            e_floor = 1e-13 * (abs(E0) + 1.0)  # energy differences below this are round-off
            for _ in range(40):
                un = u + step * du
                En = energy(un)
                if np.isfinite(En) and En <= E0 + 1e-4 * step * g0:
                    # a decrease at round-off after many reductions is no evidence: the residual decides
                    accepted = step > 1e-3 * step0 or E0 - En > e_floor
                    break
                if np.isfinite(En) and abs(En - E0) <= 1e-14 * (abs(E0) + 1.0) and step == step0:
                    accepted = True
                    break  # first step at round-off level: E can no longer discriminate
                if np.isfinite(En) and g0 < 0:
                    s_q = -g0 * step**2 / (2.0 * (En - E0 - g0 * step))
                    step = min(max(s_q, 0.1 * step), 0.5 * step)
                else:
                    step *= 0.25
            if accepted:
                rn, dtn = residual(un)
                nn = np.linalg.norm(rn[free])
            else:
                # the energy changes are at round-off (at I >> 1 the stress saturates: the tangent ~ mu'(I)
                # vanishes and E is flat to 1e-13 of itself): the residual norm decides the step
                step = step0
                for _ in range(30):
                    un = u + step * du
                    rn, dtn = residual(un)
                    nn = np.linalg.norm(rn[free])
                    if np.isfinite(nn) and nn < res_norm:
                        break
                    step *= 0.5
                else:  # no step lowers |R|: converged if it is at its round-off floor
                    if rel_full <= 10 * math.sqrt(rtol) and res_norm <= 1e-10 * r_scale:
                        return u, it + 1, float(res_norm), rel_full
                    raise SolverError(f"Newton: no step lowers the energy or the residual at delta = "
                                      f"{slaw.delta:.3g} (|du|/|u| = {rel_full:.3g}, |R| = {res_norm:.3g})")
            if not np.isfinite(nn):
                raise SolverError(f"Newton: non-finite residual at delta = {slaw.delta:.3g}")
            u, r, dtau, res_norm = un, rn, dtn, nn
            it += 1
            scale = max(np.max(np.abs(u)), 1e-300)
            if scale > self.u_bound:
                raise SolverError(f"Newton diverged at delta = {slaw.delta:.3g}: |u| = {scale:.3g} exceeds any "
                                  f"plausible velocity ({self.u_bound:.3g}); try a larger solver.delta_factor")
            rel = np.max(np.abs(du)) / scale
            # converged: the full Newton correction is below rtol, or it is below sqrt(rtol) and the
            # predicted energy decrease is at round-off (a free surface makes the last digits of u there
            # ill determined: its tangent vanishes with P)
            if (rel <= rtol and step == 1.0) or (rel <= 10 * math.sqrt(rtol) and (
                    abs(g0) <= 1e-15 * (abs(E0) + 1) or res_norm <= 1e-12 * r_scale)):
                return u, it, res_norm, rel
        raise SolverError(f"Newton did not converge in {max_iter} iterations at delta = {slaw.delta:.3g} "
                          f"(last |du|/|u| = {rel:.3g}, |R| = {res_norm:.3g}); try a larger solver.delta, "
                          "a smaller solver.delta_factor or more solver.max_newton")

    def initial(self):
        x = self.basis.doflocs[0]
        if self.setup.u_guess == "linear":
            return (self.setup.top_value or 0.0) * x / self.setup.L
        return np.zeros(self.basis.N)

    def solve(self, u0=None, nu0=None, d_from=None, d_to=None):
        o = self.opts
        slaw = self.slaw
        s = self.setup
        dilat = self.density.mode == "dilatancy"
        nu_q = (np.full_like(self.yq, float(slaw.nu(0.0))) if nu0 is None else nu0) if dilat else self.density.nu
        u = self.initial() if u0 is None else u0.copy()
        u[self.D] = self.Dvalue
        d_fin = self.delta_final
        d_to = d_fin if d_to is None else max(d_to, d_fin)
        if d_from is None:
            d_from = o.delta_start if o.delta_start > 0 else s.gd_scale
        deltas = []
        d = max(d_from, d_to)
        while d > d_to * (1 + 1e-12):
            deltas.append(d)
            d *= o.delta_factor
        deltas.append(d_to)
        total = 0
        log = []
        P_q, P_nodes, f_q, F_nodes = self.fields(nu_q)
        for i, d in enumerate(deltas):
            sl = slaw.with_delta(d)
            last = i == len(deltas) - 1 and d_to == d_fin
            u, it, rn, rel = self.newton(u, P_q, f_q, sl, o.rtol if last else max(o.rtol, 1e-6),
                                         o.max_newton, o.max_total - total)
            total += it
            log.append({"delta": d, "iterations": it, "residual": rn, "correction": rel})
        if dilat:
            sl = slaw.with_delta(d_to)
            mu_top = slaw.mu_2 * (1 - 1e-12) if math.isfinite(slaw.mu_2) else np.inf
            for k in range(100):
                # I from the statically admissible stress, I = I(|tau| / P) (0 where rigid): exact in a layer
                # flow, and free of the noise of the discrete shear rate where P -> 0 at a free surface
                tau_q = self.tau_at_base(u, P_q, f_q, F_nodes, sl) - self._F_q
                Pe, _ = slaw.P_eff(P_q)
                I_q = np.asarray(slaw.I_of_mu(np.minimum(np.abs(tau_q) / Pe, mu_top)), dtype=float)
                nu_q = np.clip(slaw.nu(I_q), slaw.DENSE_FRACTION * float(slaw.nu(0.0)), None)
                old_P, old_F = P_nodes, F_nodes
                P_q, P_nodes, f_q, F_nodes = self.fields(nu_q)
                # the change of the density field through what it does: the pressure and the body force
                change = max(float(np.max(np.abs(P_nodes - old_P))) / max(float(np.max(np.abs(P_nodes))), 1e-300),
                             float(np.max(np.abs(F_nodes - old_F))) / max(float(np.max(np.abs(F_nodes))), 1e-300)
                             if np.any(F_nodes) else 0.0)
                u, it, rn, rel = self.newton(u, P_q, f_q, sl, o.rtol if d_to == d_fin else max(o.rtol, 1e-8),
                                             o.max_newton, o.max_total - total)
                total += it
                log.append({"density_update": k + 1, "change": float(change), "iterations": it})
                if change < (1e-12 if d_to == d_fin else 1e-8):
                    break
            else:
                raise SolverError(f"density fixed point (nu(I)) did not converge in 100 updates (last relative "
                                  f"change of P and of the body force {change:.3g})")
            # where P is at round-off level (a free surface) I carries no weight
            loaded = P_q > 1e-6 * max(float(np.max(P_q)), 1e-300)
            slaw.check_dense(I_q[loaded] if np.any(loaded) else 0.0)
        # the statically admissible stress
        tau_nodes = self.tau_at_base(u, P_q, f_q, F_nodes, slaw.with_delta(deltas[-1])) - F_nodes
        return dict(u=u, iterations=total, residual=float(rn), correction=float(rel), log=log, nu_q=nu_q,
                    P_nodes=P_nodes, tau_nodes=tau_nodes)

    def regularisation_error(self, u, nu_q) -> float | None:
        """A posteriori estimate of the error of the regularisation, velocity and mass flux.

        The same problem (same density) solved at ``delta_up = delta / delta_factor`` from ``u``: the creep of
        the rigid zones (``gamma_dot ~ delta r / sqrt(1 - r^2)``, ``r = |S| / (mu_s P)``) is linear in
        ``delta``, so the change extrapolates to ``delta -> 0``: ``u_0 = u - (u(delta_up) - u) delta /
        (delta_up - delta)``; the estimate is ``max |u - u_0| / max |u_0|`` or the same for the flux
        ``Q = int u dy`` relative to ``|Q_0|``, the larger. None if that solve fails."""
        o = self.opts
        d = self.delta_final
        d_up = d / o.delta_factor
        P_q, _, f_q, _ = self.fields(nu_q)
        try:
            u_up, _, _, _ = self.newton(u.copy(), P_q, f_q, self.slaw.with_delta(d_up), max(o.rtol, 1e-10),
                                        o.max_newton, o.max_newton)
        except (SolverError, NoSteadyFlow):
            return None
        k = d / (d_up - d)
        u0 = u - k * (u_up - u)  # extrapolated to delta = 0
        q, q_up = self.flux(u), self.flux(u_up)
        q0 = q - k * (q_up - q)
        scale = float(np.max(np.abs(u0)))
        if not scale > 0:
            return 0.0
        return max(float(np.max(np.abs(u - u0))) / scale, abs(q - q0) / max(abs(q0), 1e-300))
