"""Exact steady layer flows of the mu(I) rheology, used to verify the solvers.

Coordinates as everywhere in the package: ``y`` across the layer, ``y = 0``
at the base (bottom wall), velocity ``u(y)`` along ``x``; reduced units
``d = m = 1``, ``I = gamma_dot sqrt(1 / P)``, bulk density ``rho_s nu``.
In a steady layer flow the stresses are statically determined, up to one
scalar at most, so the shear rate follows pointwise from
``gamma_dot = sqrt(P) I(|S| / P)`` (``I(mu) = 0`` below ``mu_s``) and the
velocity is one quadrature away.

* :func:`plane_shear`: walls at 0 and ``H``, top wall at ``V``, ``P = P_wall``,
  no gravity: ``u = V y / H``, ``S = mu(V / (H sqrt(P))) P``.
* :func:`shear_gravity`: the same with gravity ``-g e_y``:
  ``P(y) = P_wall + int_y^H rho_s nu g``; ``S`` uniform, fixed by
  ``int_0^H gamma_dot dy = V`` (root finding); a rigid zone where
  ``S < mu_s P`` (near the bottom).
* :func:`inclined_plane`: free surface at ``y = depth``, slope ``theta``:
  ``S = tan(theta) P`` so ``I = I(tan theta)`` and ``nu = nu(I)`` are uniform;
  ``P = rho_s nu g cos(theta) (depth - y)`` and the Bagnold profile
  ``u = (2/3) I sqrt(rho_s nu g cos theta) (depth^{3/2} - (depth - y)^{3/2})``.
* :func:`vertical_chute`: walls at 0 and ``W``, gravity along the flow
  (``+x`` points down, ``u > 0``), ``P = P_wall`` uniform,
  ``S(y) = int_y^{W/2} rho_s nu g`` (antisymmetric, zero at the centre);
  a plug where ``|S| < mu_s P``.

Each returns a :class:`LayerExact` whose ``profiles(y)`` gives ``u``,
``gamma_dot``, ``P``, ``S``, ``mu``, ``I``, ``nu`` on any array of ``y``.
Constant density: closed forms (linear friction and saturating friction in the
chute and on the incline) or adaptive quadrature split at the yield point
(shear with gravity). Density from the dilatancy law: the ODEs for the
stresses and the velocity integrated with DOP853 at ``rtol = 1e-13``.
The one scalar of the stress (the wall stress of the chute, the uniform ``S`` of
shear with gravity) is the root that the solver uses too
(:mod:`granrheo.continuum.layer_stress`): one computation of a layer's stress,
with the dense-flow bound ``nu >= DENSE_FRACTION nu(0)`` of the dilatancy law.
The laws are used without the solver's regularisation (``delta = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .layer_stress import chute_wall_stress, shear_gravity_stress
from .law import SolverLaw


def quad(*args, **kwargs):
    """``scipy.integrate.quad`` without its round-off warnings (the tolerances asked are near machine
    precision on purpose; the results are checked against closed forms in the tests). scipy.integrate
    is imported here, where it is used, not at start-up: an incline or plane shear never needs it."""
    import warnings

    from scipy.integrate import IntegrationWarning
    from scipy.integrate import quad as _quad

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return _quad(*args, **kwargs)


def _gauss_increments(f, a, b, rtol: float = 1e-13):
    """``int_a^b f`` for each interval ``[a_i, b_i]``: Gauss-Legendre with 20 and 10 nodes, vectorised
    over the intervals (``f`` takes arrays); where the two differ by more than ``rtol`` of the larger
    (a steep integrand, e.g. near a wall where mu approaches mu_2), adaptive :func:`quad` instead."""
    out = []
    for n in (10, 20):
        x, w = np.polynomial.legendre.leggauss(n)
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        t = mid[:, None] + half[:, None] * x[None, :]
        out.append(half * (f(t.ravel()).reshape(t.shape) @ w))
    coarse, fine = out
    bad = ~(np.abs(fine - coarse) <= rtol * np.maximum(np.abs(fine), 1e-300))
    for k in np.nonzero(bad)[0]:
        fine[k] = quad(lambda t: float(f(np.array([t]))[0]), a[k], b[k], epsabs=1e-14, epsrel=1e-12)[0]
    return fine


@dataclass
class LayerExact:
    """An exact layer flow: ``profiles(y)`` -> dict of arrays; scalars in ``info``."""

    kind: str
    L: float  # layer thickness (H, depth or W)
    _profiles: Callable[[np.ndarray], dict]
    info: dict = field(default_factory=dict)

    def profiles(self, y) -> dict:
        y = np.atleast_1d(np.asarray(y, dtype=float))
        return self._profiles(y)

    def u(self, y):
        return self.profiles(y)["u"]


def _complete(law: SolverLaw, y, u, gd, P, S, nu):
    Pm = np.maximum(P, 1e-300)
    I = gd / np.sqrt(Pm)
    mu = np.where(P > 0, np.abs(S) / Pm, law.mu(I))
    return {"y": y, "u": u, "gamma_dot": gd, "P": P, "S": S, "mu": mu, "I": I, "nu": nu}


def _I_of_mu(law: SolverLaw, mu):
    return np.asarray(law.I_of_mu(np.asarray(mu, dtype=float)), dtype=float)


# --------------------------------------------------------------- plane shear
def plane_shear(law: SolverLaw, H: float, V: float, P_wall: float, density: str = "constant",
                nu: float | None = 0.8) -> LayerExact:
    gd = V / H
    I = gd / math.sqrt(P_wall)
    mu = float(law.mu(I))
    if density == "dilatancy":
        law.check_dense(I, " in the plane shear")
    nu_val = float(law.nu(I)) if density == "dilatancy" else float(nu)

    def prof(y):
        one = np.ones_like(y)
        return _complete(law, y, V * y / H, gd * one, P_wall * one, mu * P_wall * one, nu_val * one)

    return LayerExact("plane_shear", H, prof, {"S": mu * P_wall, "I": I, "mu": mu, "yield_points": []})


# ------------------------------------------------------------ inclined plane
def inclined_plane(law: SolverLaw, depth: float, angle_deg: float, gravity: float = 1.0,
                   density: str = "constant", nu: float | None = 0.8) -> LayerExact:
    theta = math.radians(angle_deg)
    mu = math.tan(theta)
    I = float(law.I_of_mu(mu))  # NoSteadyFlow above mu_2, 0 below mu_s
    if density == "dilatancy":
        law.check_dense(I, " down the incline")
    nu_val = float(law.nu(I)) if density == "dilatancy" else float(nu)
    rho = law.grain_density * nu_val
    k = rho * gravity * math.cos(theta)  # dP/dz below the surface

    def prof(y):
        z = np.clip(depth - y, 0.0, None)
        P = k * z
        u = (2.0 / 3.0) * I * math.sqrt(k) * (depth**1.5 - z**1.5)
        gd = I * np.sqrt(P)
        return _complete(law, y, u, gd, P, mu * P, nu_val * np.ones_like(y))

    return LayerExact("inclined_plane", depth, prof,
                      {"I": I, "mu": mu, "nu": nu_val, "u_surface": (2.0 / 3.0) * I * math.sqrt(k) * depth**1.5,
                       "yield_points": []})


# ------------------------------------------------------------ vertical chute
def _chute_const(law: SolverLaw, W, P_wall, gravity, nu_val):
    rho = law.grain_density * nu_val
    h = 0.5 * W
    k = rho * gravity  # |dS/dy|
    S_w, _ = chute_wall_stress(law, W, P_wall, gravity, nu_val)  # NoSteadyFlow if S_w >= mu_2 P_wall
    mu_w = S_w / P_wall  # friction at the walls
    y_plug = max(h - law.mu_s * P_wall / k, 0.0) if law.mu_s > 0 else 0.0  # shear-zone width
    fr = law.friction
    sP = math.sqrt(P_wall)

    def U(m):
        """int_{m}^{mu_w} sqrt(P) I(m') dm' * P / k  (velocity gained from friction m to the wall)."""
        m = np.clip(m, law.mu_s, mu_w)
        if law.partial_regularisation:
            # cumulative from mu_w down through the sorted frictions asked for (one short quadrature each)
            ms = np.unique(np.concatenate([np.atleast_1d(m), [mu_w]]))[::-1]
            pieces = [quad(lambda t: sP * float(law.I_of_mu(t)) * P_wall / k, b, a, epsabs=1e-15, epsrel=1e-12,
                           limit=200)[0] for a, b in zip(ms[:-1], ms[1:])]
            cum = np.concatenate([[0.0], np.cumsum(pieces)])
            return np.interp(np.atleast_1d(m), ms[::-1], cum[::-1])
        if hasattr(fr, "I_0"):
            a, b, I0 = fr.mu_s, fr.mu_2, fr.I_0
            # int I0 (t - a)/(b - t) dt = I0 [ -(t - a) - (b - a) ln(b - t) ]
            F = lambda t: I0 * (-(t - a) - (b - a) * np.log(b - t))  # noqa: E731
        else:
            a, bb = fr.mu_min, fr.b
            F = lambda t: (t - a) ** 2 / (2 * bb)  # noqa: E731
        return sP * (F(mu_w) - F(m)) * P_wall / k

    def prof(y):
        s = np.where(y <= h, y, W - y)  # distance to the nearest wall
        S_abs = k * (h - s)
        m = S_abs / P_wall
        u = U(m)
        gd = sP * _I_of_mu(law, np.minimum(m, mu_w))
        S = np.where(y <= h, S_abs, -S_abs)
        return _complete(law, y, u, gd, P_wall * np.ones_like(y), S, nu_val * np.ones_like(y))

    yp = [y_plug, W - y_plug] if 0 < y_plug < h else []
    return prof, {"mu_wall": mu_w, "shear_zone_width": y_plug, "yield_points": yp}


def _chute_dilatancy(law: SolverLaw, W, P_wall, gravity):
    h = 0.5 * W
    rs = law.grain_density

    def nu_of_S(S):
        I = _I_of_mu(law, S / P_wall)
        nu = law.nu(I)
        return nu

    # the wall stress of the statically admissible stress (layer_stress: the solver's own, with the
    # dense-flow bound on nu(I)); the velocity by integrating from the wall
    Sw, _ = chute_wall_stress(law, W, P_wall, gravity, None)
    law.I_of_mu(Sw / P_wall)

    def rhs(y, z):
        S, u = z
        nu = nu_of_S(max(S, 0.0))
        gd = math.sqrt(P_wall) * float(_I_of_mu(law, max(S, 0.0) / P_wall))
        return [-rs * gravity * nu, gd]

    S_y = law.mu_s * P_wall
    # yield point: where S = mu_s P_wall
    y_c = h - quad(lambda S: 1.0 / (rs * gravity * nu_of_S(S)), 0.0, min(S_y, Sw), epsabs=1e-13, epsrel=1e-12)[0]
    pieces = []
    t0, z0 = 0.0, [Sw, 0.0]
    from scipy.integrate import solve_ivp

    for t1 in ([y_c, h] if 0 < y_c < h else [h]):
        sol = solve_ivp(rhs, (t0, t1), z0, method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
        pieces.append((t0, t1, sol.sol))
        t0, z0 = t1, sol.y[:, -1]

    def prof(y):
        s = np.where(y <= h, y, W - y)
        S_abs = np.empty_like(s)
        u = np.empty_like(s)
        for a, b, f in pieces:
            sel = (s >= a) & (s <= b)
            if np.any(sel):
                z = f(s[sel])
                S_abs[sel], u[sel] = np.maximum(z[0], 0.0), z[1]
        m = S_abs / P_wall
        gd = math.sqrt(P_wall) * _I_of_mu(law, m)
        nu = law.nu(gd / math.sqrt(P_wall))
        S = np.where(y <= h, S_abs, -S_abs)
        return _complete(law, y, u, gd, P_wall * np.ones_like(y), S, nu)

    yp = [y_c, W - y_c] if 0 < y_c < h else []
    return prof, {"mu_wall": Sw / P_wall, "shear_zone_width": max(y_c, 0.0), "yield_points": yp}


def vertical_chute(law: SolverLaw, W: float, P_wall: float, gravity: float = 1.0,
                   density: str = "constant", nu: float | None = 0.8) -> LayerExact:
    if density == "constant":
        prof, info = _chute_const(law, W, P_wall, gravity, float(nu))
    else:
        prof, info = _chute_dilatancy(law, W, P_wall, gravity)
    return LayerExact("vertical_chute", W, prof, info)


# ------------------------------------------------------ shear with gravity
def shear_gravity(law: SolverLaw, H: float, V: float, P_wall: float, gravity: float = 1.0,
                  density: str = "constant", nu: float | None = 0.8) -> LayerExact:
    rs = law.grain_density
    if not gravity > 0:  # no gravity: plane shear
        ps = plane_shear(law, H, V, P_wall, density, nu)
        return LayerExact("shear_gravity", H, ps._profiles, {"S": ps.info["S"], "yield_points": [],
                                                              "mu_top": ps.info["mu"]})

    if density == "constant":
        nu_val = float(nu)
        k = rs * nu_val * gravity

        def P_of(y):
            return P_wall + k * (H - y)

        def gd_of(y, S):
            P = P_of(y)
            return np.sqrt(P) * _I_of_mu(law, S / P)

        def y_yield(S):  # P(y_c) = S / mu_s
            if law.mu_s <= 0:
                return 0.0
            return float(np.clip(H - (S / law.mu_s - P_wall) / k, 0.0, H))

        S, _ = shear_gravity_stress(law, H, V, P_wall, gravity, nu_val)  # the solver's stress
        yc = y_yield(S)

        def prof(y):
            ys = np.sort(np.unique(np.concatenate([[0.0, yc], np.clip(y, 0, H)])))
            a, b = np.maximum(ys[:-1], yc), ys[1:]
            inc = np.zeros(a.size)
            live = b > a
            inc[live] = _gauss_increments(lambda t: gd_of(t, S), a[live], b[live])
            cum = np.concatenate([[0.0], np.cumsum(inc)])
            u = np.interp(y, ys, cum)
            P = P_of(y)
            return _complete(law, y, u, gd_of(y, S), P, S * np.ones_like(y), nu_val * np.ones_like(y))

        return LayerExact("shear_gravity", H, prof, {"S": S, "yield_points": [yc] if 0 < yc < H else [],
                                                     "mu_top": S / P_wall})

    # density from the dilatancy law: integrate from the top wall down
    def rhs(S):
        def f(y, z):
            P, u = z
            m = S / max(P, 1e-300)
            I = float(_I_of_mu(law, m))
            return [-rs * gravity * float(law.nu(I)), math.sqrt(max(P, 0.0)) * I]
        return f

    def shoot(S, dense=False):
        # from y = H (P = P_wall, u = V) down to y = 0; the yield point is where P = S / mu_s
        yield_ev = lambda y, z: z[0] - (S / law.mu_s if law.mu_s > 0 else np.inf)  # noqa: E731
        yield_ev.terminal = True
        from scipy.integrate import solve_ivp

        sol1 = solve_ivp(rhs(S), (H, 0.0), [P_wall, V], method="DOP853", rtol=1e-13, atol=1e-14,
                         dense_output=dense, events=yield_ev)
        pieces = [(sol1.t[-1], H, sol1.sol)] if dense else []
        if sol1.status == 1:  # reached the yield point: rigid below, density nu_max
            yc = sol1.t[-1]
            P_c, u_c = sol1.y[:, -1]
            return u_c, yc, pieces, (P_c, u_c)
        return sol1.y[1, -1], 0.0, pieces, None

    S, _ = shear_gravity_stress(law, H, V, P_wall, gravity, None)  # the solver's stress (dense-flow bound)
    _, yc, pieces, rigid = shoot(S, dense=True)
    nu_max = float(law.nu(0.0))

    def prof(y):
        P = np.empty_like(y)
        u = np.empty_like(y)
        a, b, fsol = pieces[0]
        sel = y >= a
        if np.any(sel):
            z = fsol(y[sel])
            P[sel], u[sel] = z[0], z[1]
        if np.any(~sel):
            P_c = rigid[0]
            P[~sel] = P_c + rs * nu_max * gravity * (yc - y[~sel])
            u[~sel] = 0.0
        u = np.where(y >= a, u, 0.0)
        I = _I_of_mu(law, S / P)
        gd = np.sqrt(P) * I
        return _complete(law, y, u, gd, P, S * np.ones_like(y), law.nu(I))

    return LayerExact("shear_gravity", H, prof, {"S": S, "yield_points": [yc] if 0 < yc < H else [],
                                                 "mu_top": S / P_wall})


def exact_for(kind: str, law: SolverLaw, flow, density) -> LayerExact | None:
    """The exact solution for a layer-flow case (``flow`` and ``density`` case sections), or None."""
    dmode = density.mode
    nu = getattr(density, "nu", 0.8)
    if kind == "plane_shear":
        return plane_shear(law, flow.H, flow.V, flow.P_wall, dmode, nu)
    if kind == "shear_gravity":
        return shear_gravity(law, flow.H, flow.V, flow.P_wall, flow.gravity, dmode, nu)
    if kind == "inclined_plane":
        return inclined_plane(law, flow.depth, flow.angle_deg, flow.gravity, dmode, nu)
    if kind == "vertical_chute":
        return vertical_chute(law, flow.W, flow.P_wall, flow.gravity, dmode, nu)
    return None
