"""The contact law of MODEL.md: small scalar kernels (one formula each) and the pair law built on them.

All functions are inlined into their callers (numba IR inlining: they are compiled with the caller's
float options). ``law`` is the law on plain numbers; the time step (``granrheo.dem.step``) applies it
through ``pair_force`` (the loop over owners), which also advances the tangential history, and on
contiguous rows of gathered pairs (``step._pair_block``, vectorised); the observers
(``granrheo.dem.observers``) evaluate it through ``pair_law`` on a stored state without advancing it. The kernels are branch-free (``min``/``max``
and masks, so LLVM emits selects); the feature switches (``FRICTION``, ``LAW``, ``UPDATE``) are
compile-time constants in the step and plain values in the observers.

``LAW`` packs the switches of the normal force into one integer (``law_code``): ``CLIP`` (clip the
attractive force at zero, ``material.clip_attractive``) and ``COULOMB_TOTAL`` (the Coulomb cap on the
total normal force ``|N|``, as LAMMPS's ``pair granular`` applies it, ``material.coulomb_normal =
"total"``, instead of MODEL.md's elastic part ``N_e``).

Grains i, j; ``n`` the unit vector from i to j, ``t = (-n_y, n_x)`` so that ``(n, t)`` is positively
oriented; overlap ``h = R_i + R_j - |r_j - r_i|``; the force is the one exerted by i on j.
Reference: da Cruz, Emam, Prochnow, Roux and Chevoir, Phys. Rev. E 72, 021309 (2005), section II.
"""

from __future__ import annotations

import math

from ._jit import inline

#: bits of ``LAW``
CLIP = 1
COULOMB_TOTAL = 2


def law_code(clip: bool, coulomb_total: bool) -> int:
    """The ``LAW`` integer of the switches ``clip`` and ``coulomb_total``."""
    return (CLIP if clip else 0) | (COULOMB_TOTAL if coulomb_total else 0)


@inline
def contact_mask(h):
    """1.0 while the grains overlap (``h > 0``), else 0.0."""
    return 1.0 if h > 0.0 else 0.0


@inline
def damping_coefficient(zf, inv_mi, inv_mj):
    """``zeta = zeta_factor sqrt(k_n m_ij)`` with ``m_ij = 1 / (1/m_i + 1/m_j)``; ``zf`` is
    ``zeta_factor sqrt(k_n)`` (``granrheo.units.damping_factor(e)``: restitution ``e`` in every binary
    collision). A wall grain has ``1/m = 0``."""
    return zf * math.sqrt(1.0 / (inv_mi + inv_mj))


@inline
def normal_force(h, hdot, kn, zeta, mask, clip_attractive):
    """``N = (k_n h + zeta dh/dt) * mask``, clipped at zero with ``clip_attractive``
    (``material.clip_attractive``). Returns ``(N, N_e)``, the total and the elastic part."""
    ne = kn * h * mask
    n = ne + zeta * hdot * mask
    if clip_attractive:
        n = max(n, 0.0)
    return n, ne


@inline
def coulomb_normal(LAW, nf, ne):
    """The normal force the Coulomb cap acts on: the elastic part ``N_e`` (MODEL.md), or with
    ``COULOMB_TOTAL`` in ``LAW`` the magnitude of the total ``|N|`` (LAMMPS ``pair granular``:
    ``Fscrit = mu |F_ne + F_damp|``)."""
    if LAW & COULOMB_TOTAL:
        return abs(nf)
    return ne


@inline
def coulomb_limit(mu, nc):
    """The largest tangential force, ``mu N_c`` (``N_c`` from ``coulomb_normal``)."""
    return mu * nc


@inline
def tangential_update(delta, vt, dt, kt, mu, nc, mask):
    """Tangential spring with the Coulomb cap.

    ``d delta/dt = V_T`` while ``|k_t delta| < mu N_c`` (``N_c = N_e``, or ``|N|``: ``coulomb_normal``);
    when the cap is reached ``delta`` is held at ``+-mu N_c / k_t`` (sliding). The history is
    reset when the contact opens (``mask = 0``). Returns ``(delta, T)`` with
    ``T = k_t delta`` the tangential force exerted by i on j along ``t``.
    """
    d = (delta + vt * dt) * mask
    dmax = coulomb_limit(mu, nc) / kt
    d = min(max(d, -dmax), dmax)
    return d, kt * d


@inline
def sliding(tf, mu, nc):
    """1.0 if the tangential force ``tf`` is at the Coulomb cap of ``tangential_update`` (a sliding
    contact), else 0.0. The relative margin 1e-9 absorbs the rounding of ``N_c`` between the step,
    which capped ``delta``, and a later evaluation of the same overlap."""
    return 1.0 if (abs(tf) >= coulomb_limit(mu, nc) * (1.0 - 1e-9) and mu > 0.0) else 0.0


@inline
def law(FRICTION, LAW, UPDATE, nx, ny, h, c, dvx, dvy, wri, wrj, zeta, d, kn, kt, mu, dt):
    """The contact law on plain numbers: the force exerted by i on j from the unit normal ``(nx, ny)``,
    the overlap ``h`` and mask ``c``, the relative velocity ``(dvx, dvy) = v_i - v_j``, the rims' speeds
    ``wri = R_i omega_i`` and ``wrj = R_j omega_j``, the damping coefficient ``zeta`` and the tangential
    history ``d``. No array is read or written (the step's vector pass, ``step._pair_block``, applies it to
    contiguous arrays of pairs).

    ``UPDATE``: the history advanced over ``dt``; otherwise ``T = k_t d`` of the given history (an observer:
    ``wri``, ``wrj``, ``dt`` unused). ``LAW``: the normal-force switches (``law_code``). Returns
    ``(fx, fy, N, N_c, T, d)``, ``N_c`` the normal force of the Coulomb cap (``coulomb_normal``) and ``d``
    the history after the step.
    """
    hdot = nx * dvx + ny * dvy
    nf, ne = normal_force(h, hdot, kn, zeta, c, LAW & CLIP)
    nc = coulomb_normal(LAW, nf, ne)
    fx = nf * nx
    fy = nf * ny
    tf = 0.0
    if FRICTION:
        if UPDATE:
            # V_T = t.(v_i - v_j) + R_i w_i + R_j w_j
            vt = -ny * dvx + nx * dvy + wri + wrj
            d, tf = tangential_update(d, vt, dt, kt, mu, nc, c)
        else:
            tf = kt * d
        fx -= tf * ny
        fy += tf * nx
    return fx, fy, nf, nc, tf, d


@inline
def pair_law(FRICTION, LAW, UPDATE, k, j, nx, ny, h, c, vxi, vyi, wri, vel, omega, rad, zeta, delta, kn, kt, mu, dt):
    """``law`` for the pair with history ``delta[k]`` and partner ``j``, from the velocity ``(vxi, vyi)`` of
    i and that of j (``vel[j]``), ``wri = R_i omega_i`` and ``R_j omega[j]``.

    ``UPDATE``: advance the history over ``dt`` and store it in ``delta[k]`` (the time step);
    otherwise ``T = k_t delta[k]`` of the stored history (an observer: ``wri``, ``omega``, ``dt``
    unused, ``delta`` unchanged). Returns ``(fx, fy, N, N_c, T)``.
    """
    wrj = rad[j] * omega[j] if UPDATE else 0.0
    fx, fy, nf, nc, tf, d = law(FRICTION, LAW, UPDATE, nx, ny, h, c, vxi - vel[j, 0], vyi - vel[j, 1], wri, wrj,
                                zeta, delta[k], kn, kt, mu, dt)
    if FRICTION and UPDATE:
        delta[k] = d
    return fx, fy, nf, nc, tf


@inline
def pair_force(FRICTION, LAW, k, j, dx, dy, d2, rs, vxi, vyi, wri, vel, omega, rad, zeta_k, delta, kn, kt, mu,
               dt):
    """``pair_law`` for the time step: the listed pair ``k`` (partner ``j``, separation ``(dx, dy)``,
    ``d2 = |.|^2``, ``rs = R_i + R_j``), with the owner's velocity ``(vxi, vyi)`` and ``wri = R_i omega_i``;
    advances the tangential history ``delta[k]``. Returns the force on ``j`` ``(fx, fy)``, the
    tangential force ``tf``, the overlap ``h``, the contact mask ``c``, ``n_y`` and ``zeta``."""
    dist = math.sqrt(d2)
    inv_d = dist * (1.0 / d2)  # 1/|l|: the division runs beside the square root, not after it
    nx = dx * inv_d
    ny = dy * inv_d
    h = rs - dist
    c = contact_mask(h)  # 0 when the pair does not touch (or rounding gives dist = rs)
    zeta = zeta_k[k]
    # ``pair_law`` with the history advanced, written out: one level of numba's IR inlining less in the step
    wrj = rad[j] * omega[j] if FRICTION else 0.0
    fx, fy, nf, nc, tf, d = law(FRICTION, LAW, True, nx, ny, h, c, vxi - vel[j, 0], vyi - vel[j, 1], wri, wrj, zeta,
                                delta[k], kn, kt, mu, dt)
    if FRICTION:
        delta[k] = d
    return fx, fy, tf, h, c, ny, zeta
