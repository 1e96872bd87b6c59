"""The statically admissible stress of a layer flow, computed before solving (and used by the exact solutions).

In a steady layer flow the stresses follow from equilibrium alone, up to one scalar at most: the
shear stress ``S`` and the pressure ``P`` are explicit in one variable, so the shear rate
``sqrt(P) I(|S| / P)`` is known pointwise and the velocity one quadrature away:

* vertical chute: ``P = P_wall``, ``S(W/2) = 0`` by symmetry and ``dS/dy = -rho_s nu g`` with ``nu``
  constant or ``nu(I(|S| / P_wall))``: the distance from the centre is ``int_0^S dS' / (rho_s g nu(S'))``,
  the wall stress is its root at ``W/2`` (:func:`chute_wall_stress`);
* shear with gravity: ``S`` uniform, ``dy/dP = -1 / (rho_s nu g)``: the depth of the yield point and the
  velocity of the top wall are two quadratures in ``P``; ``S`` is the root of ``u(H) = V``
  (:func:`shear_gravity_stress`).

In dilatancy mode the solid fraction is ``nu(I)`` down to the dense-flow bound
``SolverLaw.DENSE_FRACTION nu(0)``: a stress that needs ``I`` beyond ``SolverLaw.I_dense_max()`` is no
dense steady flow (:class:`NoSteadyFlow`), and no quadrature goes through ``nu = 0``.
:func:`predicted_yield_points` turns the stress into what the mesh needs (yield points, rigid pieces,
initial density, shear rate); :mod:`granrheo.continuum.exact` uses the same stress for its dilatant
chute and shear with gravity.
"""

from __future__ import annotations

import math

import numpy as np

from .law import NoSteadyFlow, SolverLaw


_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


def _brentq(*args, **kwargs):
    """``scipy.optimize.brentq``, imported on first use (an incline or plane shear never needs it, and
    scipy.optimize is most of a small solve's start-up)."""
    from scipy.optimize import brentq

    return brentq(*args, **kwargs)


def _graded_gauss(a: float, b: float, eps: float):
    """Composite 16-point Gauss-Legendre nodes and weights on ``[a, b]``, sub-intervals growing
    geometrically (factor 2) from a first one of relative width ``eps`` at ``a`` (for an integrand
    nearly singular just below ``a``)."""
    eps = float(np.clip(eps, 1e-15, 1.0))
    t = [0.0]
    w = eps
    while t[-1] + w < 1.0:
        t.append(t[-1] + w)
        w *= 2.0
    t.append(1.0)
    t = a + (b - a) * np.asarray(t)
    lo, hi = t[:-1, None], t[1:, None]
    x = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _GL_X
    wt = 0.5 * (hi - lo) * _GL_W
    return x.ravel(), np.broadcast_to(wt, x.shape).ravel()


def chute_wall_stress(slaw: SolverLaw, W: float, P_wall: float, gravity: float, nu: float | None = None):
    """Wall shear stress of the vertical chute and the stress profile, before solving.

    By symmetry ``S(W/2) = 0`` and ``dS/dy = -rho_s nu g`` with ``nu`` constant or ``nu(I(S/P_wall))``, so the
    distance from the centre is ``int_0^S dS' / (rho_s g nu(S'))``, explicit in ``S``; the wall stress is its
    root at ``W/2``. Returns ``(S_w, y_of_S)`` with ``y_of_S(S)`` the distance from the wall where the stress
    is ``S`` (``0 <= S <= S_w``). Raises :class:`NoSteadyFlow` when the wall needs ``mu >= mu_2`` or a solid
    fraction below ``DENSE_FRACTION nu_max``.
    """
    rs = slaw.grain_density
    half = 0.5 * W
    P = P_wall
    mu2 = slaw.mu_2
    if nu is not None:  # constant solid fraction
        k = rs * float(nu) * gravity
        S_w = k * half
        slaw.I_of_mu(S_w / P)  # NoSteadyFlow at and above mu_2
        return S_w, (lambda S: half - np.asarray(S, dtype=float) / k)
    nu0 = float(slaw.nu(0.0))
    S_y = slaw.mu_s * P
    I_cap = slaw.I_dense_max()
    mu_cap = float(slaw.mu(I_cap)) if math.isfinite(I_cap) else mu2
    S_cap = min(mu_cap, mu2) * P if math.isfinite(min(mu_cap, mu2)) else math.inf

    def width(S):
        """distance from the centre where the stress is S (vector of S, all >= S_y, or scalars)"""
        S = np.atleast_1d(np.asarray(S, dtype=float))
        out = np.minimum(S, S_y) / (rs * gravity * nu0)
        for i, Si in enumerate(S):
            if Si > S_y:
                sing = S_cap if math.isfinite(S_cap) else 2.0 * Si + P
                x, w = _graded_gauss(Si, S_y, (sing - Si) / max(Si - S_y, 1e-300))  # clustered at Si
                w = np.abs(w)
                out[i] += float((w / (rs * gravity * slaw.nu(slaw.friction.I_of_mu(x / P)))).sum())
        return out if out.size > 1 else float(out[0])

    if width(S_y) >= half:
        S_w = rs * gravity * nu0 * half  # a plug from wall to wall
    else:
        top = S_cap * (1 - 1e-12) if math.isfinite(S_cap) else None
        if top is None:
            top = 2.0 * S_y + P
            while width(top) < half:
                top *= 2.0
        elif width(top) < half:
            if mu_cap < mu2:
                slaw.check_dense(I_cap * 1.001, " in the chute")
            raise NoSteadyFlow(f"no steady flow in the chute: gravity needs a wall friction >= mu_2 = {mu2:.6g}")
        S_w = _brentq(lambda S: width(S) - half, S_y, top, xtol=1e-15 * top, rtol=1e-15)
    wall = width(S_w)
    return S_w, (lambda S: wall - width(S))


def shear_gravity_stress(slaw: SolverLaw, H: float, V: float, P_wall: float, gravity: float,
                         nu: float | None = None, with_nu: bool = False):
    """The uniform shear stress ``S`` of plane shear with gravity and its yield point, before solving.

    The stresses are statically admissible up to ``S``: with the pressure ``P`` as the variable,
    ``dy/dP = -1 / (rho_s nu g)`` and ``du/dP = sqrt(P) I(S/P) dy/dP`` are explicit in ``P`` (``nu`` constant
    or ``nu(I(S/P))``), so the depth of the yield point (``P_c = S / mu_s``) and the velocity of the top wall
    are two quadratures; ``S`` is the root of ``u(H) = V`` (monotone). Returns ``(S, y_c)``, ``y_c = None``
    when the whole layer shears (with ``with_nu``: ``(S, y_c, nu_init)``, ``nu_init(y)`` the solid fraction
    of that stress field in dilatancy mode, else None). Raises :class:`NoSteadyFlow` when ``V`` needs
    ``S >= mu_2 P_wall``, or a solid fraction below ``DENSE_FRACTION nu_max``.
    """
    rs = slaw.grain_density
    mu2 = slaw.mu_2
    dil = nu is None
    nu_c = None if dil else float(nu)

    def nu_of(P, S):
        return nu_c if not dil else slaw.nu(_I(S / P))

    def _I(m):
        return np.asarray(slaw.friction.I_of_mu(np.minimum(m, np.nextafter(mu2, 0) if math.isfinite(mu2) else m)),
                          dtype=float)

    # the integrands are nearly singular just below P_wall: at P = S / mu_2 (I -> inf) and, in dilatancy
    # mode, at P = S / mu(nu_max / a) where nu(I) reaches 0 (the nearer of the two sets the grading)
    mu_sing = mu2
    if dil and slaw.dilatancy.a > 0:
        mu_sing = min(mu2, float(slaw.mu(slaw.dilatancy.nu_max / slaw.dilatancy.a)))

    def quad(S, P_end, what):
        eps = (P_wall - (S / mu_sing if math.isfinite(mu_sing) else 0.0)) / max(P_end - P_wall, 1e-300)
        P, w = _graded_gauss(P_wall, P_end, eps)
        dy = w / (rs * gravity * nu_of(P, S))
        if what == "y":
            return float(dy.sum())
        return float((np.sqrt(P) * _I(S / P) * dy).sum())

    def bottom(S):
        """Pressure at the end of the shear zone: the yield point, or the bottom wall if above it."""
        P_c = S / slaw.mu_s
        if P_c <= P_wall:
            return P_wall, False
        if not dil:
            P_b = P_wall + rs * nu_c * gravity * H
            return (P_c, True) if P_c < P_b else (P_b, False)
        if quad(S, P_c, "y") < H:
            return P_c, True
        return _brentq(lambda Pb: quad(S, Pb, "y") - H, P_wall, P_c, xtol=1e-14 * P_c, rtol=1e-14), False

    def flux(S):
        P_end, _ = bottom(S)
        return quad(S, P_end, "u") if P_end > P_wall else 0.0

    S_lo = slaw.mu_s * P_wall
    I_cap = slaw.I_dense_max() if dil else math.inf
    mu_cap = float(slaw.mu(I_cap)) if math.isfinite(I_cap) else math.inf
    if mu_cap < mu2:  # the solid fraction at the top wall (the largest I) limits S before mu_2 does
        S_hi = mu_cap * P_wall
        if flux(S_hi) < V:
            slaw.check_dense(I_cap * 1.001, " at the top wall")
    elif math.isfinite(mu2):
        S_hi = mu2 * P_wall * (1 - 1e-15)
        if flux(S_hi) < V:
            raise NoSteadyFlow(f"no steady flow: the top-wall velocity V = {V:.6g} needs a shear stress at or "
                               f"above mu_2 P_wall = {mu2 * P_wall:.6g} (the law saturates at mu_2 = {mu2:.6g})")
    else:
        S_hi = max(2.0 * S_lo, P_wall)
        while flux(S_hi) < V:
            S_hi *= 2.0
    S = _brentq(lambda S: flux(S) - V, S_lo, S_hi, xtol=1e-15 * max(S_hi, 1e-300), rtol=1e-15)
    P_end, yielded = bottom(S)
    if dil:
        slaw.check_dense(_I(S / P_wall), " at the top wall")
    y_c = H - quad(S, P_end, "y") if yielded else None
    y_c = y_c if y_c is not None and 0.0 < y_c < H else None
    if not with_nu:
        return S, y_c
    nu_init = None  # noqa: F811 - defined below in dilatancy mode
    if dil:
        # P(depth) in the shear zone on a grid clustered at the top wall, where I is largest
        P_grid = P_wall + (P_end - P_wall) * (0.5 * (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, 600))))
        depth = np.array([quad(S, Pg, "y") if Pg > P_wall else 0.0 for Pg in P_grid])
        nu_grid = slaw.nu(_I(S / P_grid))
        nu0 = float(slaw.nu(0.0))

        def nu_init(y):
            d = H - np.asarray(y, dtype=float)
            return np.where(d <= depth[-1], np.interp(d, depth, nu_grid), nu0)

        def P_of(y):
            return np.interp(H - np.asarray(y, dtype=float), depth, P_grid)
    else:
        def P_of(y):
            return P_wall + rs * nu_c * gravity * (H - np.asarray(y, dtype=float))

    def shear_rate(y):
        P = P_of(y)
        return np.sqrt(P) * _I(S / P)

    return S, y_c, nu_init, shear_rate


def predicted_yield_points(kind: str, case, slaw: SolverLaw):
    """Yield points from the statically admissible stress, located before solving.

    * vertical chute: by symmetry ``S(W/2) = 0`` and the plug (``I = 0``) has the solid fraction
      ``nu(0)`` (or the constant one), so ``S = rho_s nu g |y - W/2|`` there and the plug edges are at
      ``|y - W/2| = mu_s P_wall / (rho_s nu g)`` exactly (:func:`chute_wall_stress` also checks that a
      steady flow exists);
    * shear with gravity: :func:`shear_gravity_stress`.

    Returns ``(points, rigid, nu_init, shear_rate)`` with ``rigid(y) -> bool``, ``nu_init(y)`` the solid
    fraction of that stress field (dilatancy mode, else None) and ``shear_rate(y)`` its shear rate (for
    the mesh grading), or ``None`` for the other flows.
    """
    if slaw.mu_s <= 0 or slaw.partial_regularisation:
        return None
    fl = case.flow
    dil = case.density.mode == "dilatancy"
    nu = None if dil else case.density.nu
    if kind == "vertical_chute":
        S_w, y_of_S = chute_wall_stress(slaw, fl.W, fl.P_wall, fl.gravity, nu)
        half = 0.5 * fl.W
        S_y = slaw.mu_s * fl.P_wall
        # S on a grid clustered at the wall stress (where I is largest); distance from the wall, decreasing in S
        S_grid = S_y + (S_w - S_y) * np.sin(0.5 * np.pi * np.linspace(0.0, 1.0, 800)) if S_w > S_y \
            else np.linspace(0.0, S_w, 2)
        S_grid = np.concatenate([[0.0], S_grid]) if S_w > S_y else S_grid
        y_grid = np.asarray(y_of_S(S_grid), dtype=float)
        I_grid = np.asarray(slaw.friction.I_of_mu(np.minimum(S_grid / fl.P_wall, S_w / fl.P_wall)), dtype=float)
        nu_init = None  # noqa: F811 - defined below in dilatancy mode
        if dil:
            nu_grid = slaw.nu(I_grid)

            def nu_init(y):
                s_ = np.minimum(y, fl.W - y)
                return np.interp(s_, y_grid[::-1], nu_grid[::-1])

        def shear_rate(y):
            s_ = np.minimum(y, fl.W - np.asarray(y, dtype=float))
            return math.sqrt(fl.P_wall) * np.interp(s_, y_grid[::-1], I_grid[::-1])

        if S_w <= S_y:
            return [], (lambda y: True), nu_init, None
        d = half - float(y_of_S(S_y))
        return [half - d, half + d], (lambda y: abs(y - half) < d), nu_init, shear_rate
    if kind == "shear_gravity" and fl.gravity > 0:
        S, y_c, nu_init, shear_rate = shear_gravity_stress(slaw, fl.H, fl.V, fl.P_wall, fl.gravity, nu,
                                                           with_nu=True)
        if y_c is None:
            return [], (lambda y: False), nu_init, shear_rate
        return [y_c], (lambda y: y < y_c), nu_init, shear_rate
    return None
