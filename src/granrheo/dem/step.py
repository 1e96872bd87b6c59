"""The compiled time step: forces, walls, integrators, neighbour-list upkeep.

``run_chunk`` advances the system by ``nsteps`` steps inside numba (no Python
between steps). Its feature flags are *compile-time* constants (numba
``literally``): each scene compiles, and runs, only the branches it needs, and
each variant is cached on disk after its first compilation. The body is an
``overload`` (``_chunk``) whose implementation holds the flags as constants of a
closure: numba's branch pruning removes the branches they decide before type
inference (a branch on a literal *argument* survives until LLVM, after numba
has typed it and compiled its callees), and so do the force loop (``_forces``)
and the Verlet sweeps (``_verlet``).

* ``INTEGRATOR``: ``VERLET`` (velocity Verlet; damping and sliding use the
  predicted full-step velocity ``v(n+1/2) + a(n) dt/2``, which keeps the
  restitution of a binary collision within a fraction of a per cent of ``e``)
  or ``GEAR`` (the order-3 predictor-corrector of da Cruz et al. 2005,
  Allen & Tildesley coefficients 1/6, 5/6, 1, 1/3; forces evaluated at the
  predicted state);
* ``FRICTION``: tangential springs, history, torques and rotations (off for
  ``mu = 0``: no history is read or written and grains do not rotate);
* ``GRAVITY``: adds ``g`` to the accelerations of flowing grains;
* ``WALL``: ``WALL_NONE`` (no top wall), ``WALL_DRIVEN`` (top wall at fixed
  height, moving at ``V``), ``WALL_PRESSURE`` (top wall moving at ``V`` and
  free along ``y`` under the viscous pressure control of MODEL.md), ``WALL_LE`` / ``WALL_LE_P``
  (the Lees-Edwards cell: no wall grains, periodic in y with the images one period up shifted by the
  accumulated offset ``S_XW`` and moving at ``S_V = gamma_dot Ly``; fixed height ``S_YW = Ly``, or the
  height under pressure control with the grains remapped affinely in y: ``_le_stress_and_height``),
  ``WALL_INERTIAL`` (the top wall moving at ``V`` and free along ``y`` as a rigid body of mass
  ``prm[P_MW]`` pushed down by ``P L``: ``M d^2H/dt^2 = F_y - P L``, LAMMPS's ``fix rigid`` with
  ``fix addforce``, ``drive.wall = "inertial"``);
* ``LAW``: the normal-force switches of ``granrheo.dem.contact`` (``law_code``: clipping of the
  attractive force, the Coulomb cap on the total normal force);
* ``THREADED``: ``run.threads > 1``, the force loop and the Verlet sweeps on threads (numba's parallel
  mode, ``forces_threaded``, ``verlet_pass_threaded``; a one-thread step does not compile them);
* ``FLAT``: the blocked force loop with the contact law vectorised (``_block_forces_cell``, from ``FLAT_MIN``
  flowing grains on) instead of the loop over owners (``_owner_loop_forces_cell``).

Particle layout: flowing grains ``[0, n)``, then bottom-wall grains
``[n, n + nb)``, then top-wall grains ``[n + nb, N)``. Wall grains have
``inv_m = inv_I = 0``: a collision with a wall is a collision with an
infinitely heavy body, and ``m_ij = 1 / (inv_m_i + inv_m_j)``.

Pressure control (MODEL.md): ``dH/dt = (P_w - P) L / g_p`` with
``P_w L = F_y`` the force of the grains on the top wall. That force has a
viscous part ``-C dH/dt`` from the contact dashpots (``C = sum zeta n_y^2``,
about 50 ``g_p`` at the defaults) and an elastic part of stiffness
``K = k_n sum n_y^2`` (``K dt / g_p`` about 2). Both are handled over the step
with the grains held: the viscous part implicitly (an explicit treatment
amplifies ``dH/dt`` by ``-C / g_p`` per step: the wall rattles and the grains
slip under it), the elastic part by the exact exponential relaxation
``Delta H = (F - P L) / K (1 - exp(-K dt / (g_p + C)))``. The law and its
steady state ``<P_w> = P`` are MODEL.md's; only the integration is implicit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literally, prange
from numba.extending import overload

from numba import njit

from ._jit import FASTMATH, exact, exact_parallel, hot, hot_parallel, inline
from .cells import (affine_profile, build_half_list, build_half_list_le, carry_history, into_box, le_image,
                    le_profile, min_image)
from .contact import contact_mask, damping_coefficient, law, pair_force

# integrators and wall modes (compile-time flags)
VERLET = 0
GEAR = 1
WALL_NONE = 0
WALL_DRIVEN = 1
WALL_PRESSURE = 2
WALL_LE = 3      # Lees-Edwards cell (no walls), fixed height
WALL_LE_P = 4    # Lees-Edwards cell, height under pressure control
WALL_INERTIAL = 5  # top wall free along y with inertia (LAMMPS's rigid wall), not the viscous law

# indices in the float parameter vector ``prm``
P_KN, P_KT, P_ZF, P_MU, P_DT, P_L, P_SKIN, P_GX, P_GY, P_P, P_GP, P_MAXH = range(12)
N_PRM = 12
#: the inertial wall's mass (``WALL_INERTIAL``) takes the slot of g_p, which that wall does not use
P_MW = P_GP
# indices in the float state vector ``sc``
S_T, S_XW, S_YW, S_HDOT, S_V, S_FXT, S_FYT, S_FXB, S_FYB, S_NSUM, S_HMAX, S_HSUM, S_GROW, S_UB = range(14)
# Lees-Edwards cell: offset sheared since the list build, V and height at the build, 2 R_max + skin,
# largest |Ly / Ly(build) - 1| since the build
S_DOFF, S_VB, S_LYB, S_CUT, S_SDEV = range(14, 19)
# Lees-Edwards cell: sum over steps of the affine stiffness K = -dF_y/dLy (``_le_stress_and_height``)
S_KSUM = 19
N_SC = 20
# indices in the int state vector ``ic``
I_STEP, I_NREB, I_NPAIR, I_N, I_NB, I_NT, I_SB = range(7)
N_IC = 7

# status codes returned by run_chunk
OK = 0
LIST_FULL = 1      # the list is more than 80 % full: grow it before the next chunk
BAD_NUMBER = 2     # NaN or Inf in the state
OVERLAP = 3        # an overlap beyond run.max_overlap
LIST_OVERFLOW = 4  # the list overflowed (a bug or an exploding state)

#: from this many flowing grains on, the blocked force loop with the vectorised law (``_block_forces_cell``)
#: instead of the loop over owners (``_owner_loop_forces_cell``): the compile-time flag ``FLAT``
#: (``System._flags``). On the same saved steady states (whole step, docs/dem.md "Fourth round") the two loops cost
#: about the same at n = 1000 (the blocked loop 1.01x the time of the other); at n = 5000 the blocked loop is
#: faster. The branches of the loop over owners are predicted well while the predictor can learn their pattern,
#: which repeats from step to step; beyond a few thousand grains it cannot (no hardware counters on that VM to
#: confirm it).
FLAT_MIN = 3000

#: list and grain indices are never negative; masked with this, LLVM knows it, and numba's wraparound of negative
#: indices (a compare and a select per array access, and the registers they hold) drops out of the force loops.
#: Every index the loops take from an array or a loop over a range (whose start LLVM cannot prove non-negative)
#: is masked.
NONNEG = (1 << 63) - 1

# Gear order-3 corrector coefficients (Allen & Tildesley, Computer Simulation of Liquids, app. E)
G0, G1, G3 = 1.0 / 6.0, 5.0 / 6.0, 1.0 / 3.0


@inline
def _le_pair(dx, dy, vxi, L, inv_L, le):
    """Separation of the Lees-Edwards minimum image (``cells.le_image``, ``le = (Ly, 1/Ly, offset, V)``) and
    the owner's x velocity relative to that image's frame: the image ``ky`` periods down moves ``ky V``
    slower, so ``v_i - v_j(image) = (v_i + ky V) - v_j``."""
    dx, dy, ky = le_image(dx, dy, L, inv_L, le[0], le[1], le[2])
    return dx, dy, vxi + ky * le[3]


@inline
def _height_terms(WALL, c, ny, dy, fy, zeta, top):
    """A pair's share of what the height control needs: in the Lees-Edwards cell the affine stiffness
    ``c (n_y dy)^2`` and the virial ``dy f_y``; with a top wall, for a pair with a top-wall grain (``top``
    1, else 0), the normal stiffness ``c n_y^2`` and the damping ``zeta c n_y^2`` it puts on the wall."""
    if WALL_LE <= WALL <= WALL_LE_P:
        return c * (ny * dy) ** 2, dy * fy
    wy = c * ny * ny * top
    return wy, zeta * wy


@inline
def _to_partner(FRICTION, SPILL, j, lim, fx, fy, tj, force, torque, sj, sf, ns):
    """A pair's force ``(fx, fy)`` and torque ``-tj`` on its partner ``j``: added to ``force, torque``, or with
    ``SPILL`` for ``j >= lim`` spilled into ``sj[ns], sf[ns]`` (see ``_block_forces_cell``); returns the new
    number of spilled forces. ``tj`` is read only with ``FRICTION``."""
    if not SPILL or j < lim:
        if FRICTION:
            torque[j] -= tj
        force[j, 0] += fx
        force[j, 1] += fy
        return ns
    sj[ns] = j
    sf[ns, 0] = fx
    sf[ns, 1] = fy
    sf[ns, 2] = 0.0
    if FRICTION:
        sf[ns, 2] = -tj
    return ns + 1


@inline
def _owner_forces(FRICTION, LAW, WALL, SPILL, i, pos, vel, omega, rad, zeta_k, start, nbr, delta, force, torque,
                  kn, kt, mu, dt, L, inv_L, le, top0, lim, sj, sf, ns):
    """The pairs owned by grain ``i`` (half list): adds their forces and torques to the partners ``j > i``
    and returns those on ``i``, ``(fx, fy, torque, y stiffness and y damping of the top-wall contacts,
    max overlap, spilled forces)``; in the Lees-Edwards cell (``le = (Ly, 1/Ly, offset, V)``) the two sums
    are ``k_n sum (n_y l_y)^2`` and ``sum l_y F_y`` over all contacts instead (``_le_pair``). ``SPILL``:
    the forces on partners ``j >= lim`` go to ``sj[ns:], sf[ns:]`` instead (``_block_forces_cell``)."""
    kyw = 0.0
    cyw = 0.0
    hmax = 0.0
    xi = pos[i, 0]
    yi = pos[i, 1]
    vxi = vel[i, 0]
    vyi = vel[i, 1]
    ri = rad[i]
    fxi = 0.0
    fyi = 0.0
    ti = 0.0
    wri = 0.0
    if FRICTION:
        wri = ri * omega[i]
    for k in range(start[i] & NONNEG, start[i + 1]):
        k = k & NONNEG  # LLVM does not infer k >= 0 from a range's start (numba's wraparound, see NONNEG)
        j = nbr[k] & NONNEG
        vxe = vxi
        if WALL_LE <= WALL <= WALL_LE_P:
            dx, dy, vxe = _le_pair(pos[j, 0] - xi, pos[j, 1] - yi, vxi, L, inv_L, le)
        else:
            dx = min_image(pos[j, 0] - xi, L, inv_L)
            dy = pos[j, 1] - yi
        d2 = dx * dx + dy * dy
        rs = ri + rad[j]
        if d2 >= rs * rs:  # listed but not touching (about half the list): no force
            if FRICTION:
                delta[k] = 0.0
            continue
        fx, fy, tf, h, c, ny, zeta = pair_force(FRICTION, LAW, k, j, dx, dy, d2, rs, vxe, vyi, wri, vel, omega,
                                              rad, zeta_k, delta, kn, kt, mu, dt)
        hmax = max(hmax, h)
        if FRICTION:
            ti -= ri * tf
        fxi -= fx
        fyi -= fy
        ns = _to_partner(FRICTION, SPILL, j, lim, fx, fy, rad[j] * tf, force, torque, sj, sf, ns)
        # with a wall only the top-wall contacts add (the others' terms are +0.0): on a branch, predicted well,
        # their arithmetic and accumulators are off the path of the other contacts
        if WALL_LE <= WALL <= WALL_LE_P or j >= top0:
            dk, dc = _height_terms(WALL, c, ny, dy, fy, zeta, 1.0)
            kyw += dk
            cyw += dc
    return fxi, fyi, ti, kn * kyw, cyw, hmax, ns


@inline
def _owner_loop_forces_cell(FRICTION, LAW, WALL, SPILL, i0, i1, pos, vel, omega, rad, zeta_k, start, nbr, delta,
                            force, torque, kn, kt, mu, dt, L, inv_L, le, top0, lim, sj, sf):
    """The force loop (``_forces``) as a loop over owners, with an early exit for the listed pairs that do not
    touch; returns what ``_block_forces_cell`` returns (``SPILL``: as there)."""
    kyw = 0.0
    cyw = 0.0
    hmax = 0.0
    ns = 0
    for i in range(i0, i1):
        i = i & NONNEG
        fxi, fyi, ti, ky, cy, h, ns = _owner_forces(FRICTION, LAW, WALL, SPILL, i, pos, vel, omega, rad, zeta_k,
                                                    start, nbr, delta, force, torque, kn, kt, mu, dt, L, inv_L, le,
                                                    top0, lim, sj, sf, ns)
        kyw += ky
        cyw += cy
        hmax = max(hmax, h)
        force[i, 0] += fxi
        force[i, 1] += fyi
        if FRICTION:
            torque[i] += ti
    return kyw, cyw, hmax, ns


#: listed pairs per block of the vectorised force loop (``_block_forces_cell``): the block's touching pairs,
#: at most this many, are gathered into the rows of a scratch array that stays in the L1 cache
#: (``N_ROWS`` rows, 12 KiB)
BLOCK = 128
# rows of that scratch ``w`` (row ``r`` is ``w[r * BLOCK: (r + 1) * BLOCK]``): what the law needs, each
# row overwritten in place by a result (``_pair_block``): dx -> fx, dy -> fy, R_i + R_j -> overlap, dv_x ->
# the y stiffness term, dv_y -> the y damping term, R_i -> R_i T, R_j -> R_j T, history -> history after the step
R_DX, R_DY, R_RS, R_DVX, R_DVY, R_WRI, R_WRJ, R_ZETA, R_DEL, R_RI, R_RJ, R_TOP = range(12)
N_ROWS = 12


@inline
def _pair_block(FRICTION, LAW, WALL, m, w, kn, kt, mu, dt):
    """The contact law (``contact.law``) on the ``m`` gathered pairs of a block, row by row of ``w``: a loop
    without gathers, scatters or branches, which LLVM vectorises (4 pairs per AVX2 instruction). Each
    pair's arithmetic is that of ``contact.pair_force``, in the same order."""
    B = BLOCK
    for q in range(m):
        dx = w[R_DX * B + q]
        dy = w[R_DY * B + q]
        d2 = dx * dx + dy * dy
        dist = math.sqrt(d2)
        inv_d = dist * (1.0 / d2)  # 1/|l|: the division runs beside the square root, not after it
        nx = dx * inv_d
        ny = dy * inv_d
        h = w[R_RS * B + q] - dist
        c = contact_mask(h)
        zeta = w[R_ZETA * B + q]
        fx, fy, nf, nc, tf, d = law(FRICTION, LAW, True, nx, ny, h, c, w[R_DVX * B + q], w[R_DVY * B + q],
                                    w[R_WRI * B + q], w[R_WRJ * B + q], zeta, w[R_DEL * B + q], kn, kt, mu, dt)
        top = 0.0
        if not WALL_LE <= WALL <= WALL_LE_P:
            top = w[R_TOP * B + q]
        dk, dc = _height_terms(WALL, c, ny, dy, fy, zeta, top)
        w[R_DX * B + q] = fx
        w[R_DY * B + q] = fy
        w[R_RS * B + q] = h
        w[R_DVX * B + q] = dk
        w[R_DVY * B + q] = dc
        if FRICTION:
            w[R_DEL * B + q] = d
            w[R_RI * B + q] = w[R_RI * B + q] * tf
            w[R_RJ * B + q] = w[R_RJ * B + q] * tf


@inline
def _block_forces_cell(FRICTION, LAW, WALL, SPILL, i0, i1, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w,
                       delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, lim, sj, sf):
    """Half-list force loop over the pairs owned by grains ``[i0, i1)``, in blocks of ``BLOCK`` listed pairs
    (``own[k]`` is the owner of pair ``k``); ``ck`` int32 and ``w`` float (``N_ROWS * BLOCK``) scratch.
    Returns (y stiffness and y damping of the top-wall contacts, max overlap, number of spilled forces).

    Per block, four passes: the listed pairs that touch (about 40 %) are found and compacted (their index
    into ``ck``, their separation and ``R_i + R_j`` into rows of ``w``; the history of the others reset); the
    velocities, rims' speeds, damping and history of those are gathered into further rows; the law is
    applied to the rows by a vectorised loop (``_pair_block``); the forces and torques are scattered. The
    sums are taken pair by pair in list order, as a scalar loop over the touching pairs takes them.

    With ``SPILL``, forces and torques on partners ``j >= lim`` are not added but spilled into ``sj``
    (partner) and ``sf`` (fx, fy, torque), to be added afterwards in a fixed order: in the threaded step each
    thread owns the grains below the next thread's first owner. Without (one thread) that code is not there.
    """
    B = BLOCK
    kyw = 0.0
    cyw = 0.0
    hmax = 0.0
    ns = 0
    for b0 in range(start[i0] & NONNEG, start[i1], B):
        # ---- which listed pairs touch
        m = 0
        for k in range(b0, min(b0 + B, start[i1])):
            k = k & NONNEG
            m = m & NONNEG
            i = own[k] & NONNEG
            j = nbr[k] & NONNEG
            if WALL_LE <= WALL <= WALL_LE_P:
                dx, dy, vxe = _le_pair(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], vel[i, 0], L, inv_L, le)
                w[R_DVX * B + m] = vxe
            else:
                dx = min_image(pos[j, 0] - pos[i, 0], L, inv_L)
                dy = pos[j, 1] - pos[i, 1]
            rs = rad[i] + rad[j]
            touch = dx * dx + dy * dy < rs * rs
            ck[m] = k
            w[R_DX * B + m] = dx
            w[R_DY * B + m] = dy
            w[R_RS * B + m] = rs
            if FRICTION:  # the history of every listed pair is reset, and that of the touching ones restored
                w[R_DEL * B + m] = delta[k]
                delta[k] = 0.0
            m += touch
        # ---- what the law needs of the touching pairs
        for q in range(m):
            k = ck[q] & NONNEG
            i = own[k] & NONNEG
            j = nbr[k] & NONNEG
            if WALL_LE <= WALL <= WALL_LE_P:
                w[R_DVX * B + q] = w[R_DVX * B + q] - vel[j, 0]
            else:
                w[R_DVX * B + q] = vel[i, 0] - vel[j, 0]
                w[R_TOP * B + q] = 1.0 if j >= top0 else 0.0
            w[R_DVY * B + q] = vel[i, 1] - vel[j, 1]
            w[R_ZETA * B + q] = zeta_k[k]
            if FRICTION:
                ri = rad[i]
                rj = rad[j]
                w[R_RI * B + q] = ri
                w[R_RJ * B + q] = rj
                w[R_WRI * B + q] = ri * omega[i]
                w[R_WRJ * B + q] = rj * omega[j]
        # ---- the law, vectorised
        _pair_block(FRICTION, LAW, WALL, m, w, kn, kt, mu, dt)
        # ---- forces, torques, history and sums
        for q in range(m):
            k = ck[q] & NONNEG
            i = own[k] & NONNEG
            j = nbr[k] & NONNEG
            fx = w[R_DX * B + q]
            fy = w[R_DY * B + q]
            hmax = max(hmax, w[R_RS * B + q])
            kyw += w[R_DVX * B + q]
            cyw += w[R_DVY * B + q]
            if FRICTION:
                delta[k] = w[R_DEL * B + q]
                torque[i] -= w[R_RI * B + q]
            force[i, 0] -= fx
            force[i, 1] -= fy
            ns = _to_partner(FRICTION, SPILL, j, lim, fx, fy, w[R_RJ * B + q], force, torque, sj, sf, ns)
    return kn * kyw, cyw, hmax, ns


_NO_LE = (0.0, 0.0, 0.0, 0.0)


@inline
def _owner_loop_forces(FRICTION, LAW, i0, i1, pos, vel, omega, rad, zeta_k, start, nbr, delta, force, torque, kn,
                       kt, mu, dt, L, inv_L, top0):
    """``_owner_loop_forces_cell`` of a walled (or wall-free, not Lees-Edwards) cell."""
    return _owner_loop_forces_cell(FRICTION, LAW, WALL_PRESSURE, False, i0, i1, pos, vel, omega, rad, zeta_k, start,
                                   nbr, delta, force, torque, kn, kt, mu, dt, L, inv_L, _NO_LE, top0, 0, nbr, force)


@inline
def _block_forces(FRICTION, LAW, SPILL, i0, i1, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w, delta, force,
                  torque, kn, kt, mu, dt, L, inv_L, top0, lim, sj, sf):
    """``_block_forces_cell`` of a walled (or wall-free, not Lees-Edwards) cell."""
    return _block_forces_cell(FRICTION, LAW, WALL_PRESSURE, SPILL, i0, i1, pos, vel, omega, rad, zeta_k, start, nbr,
                              own, ck, w, delta, force, torque, kn, kt, mu, dt, L, inv_L, _NO_LE, top0, lim, sj, sf)


@hot_parallel
def forces_threaded(FRICTION, LAW, WALL, FLAT, T, n, N, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w, delta,
                    force, torque, kn, kt, mu, dt, L, inv_L, le, top0, bounds, sj, sf, red):
    """The force loop on ``T`` threads (``run.threads``), one contiguous range of owners each, with about equal
    numbers of listed pairs: ``_block_forces_cell`` with ``FLAT``, else ``_owner_loop_forces_cell``.

    Thread ``t`` adds forces directly to the grains below the next thread's first owner (its owners
    and most partners: no other thread writes there) and spills those on later grains (the partners
    across the boundary and the wall grains) into ``sj[t], sf[t]``, added afterwards in thread order:
    no races, and the same result for the same ``T`` (at rounding level different from ``T = 1``).
    ``bounds`` int64 ``(T+1,)``, ``sj`` int32 ``(T, cap)``, ``sf`` ``(T, cap, 3)``, ``red`` ``(4 T,)``
    scratch. Returns what ``_forces`` returns.
    """
    FRICTION = literally(FRICTION)
    LAW = literally(LAW)
    WALL = literally(WALL)
    FLAT = literally(FLAT)
    npair = start[n]
    bounds[0] = 0
    bounds[T] = n
    for t in range(1, T):
        target = t * npair // T
        lo = 0
        hi = n
        while lo < hi:
            mid = (lo + hi) // 2
            if start[mid] < target:
                lo = mid + 1
            else:
                hi = mid
        bounds[t] = max(lo, bounds[t - 1])
    for t in prange(T):
        lim = bounds[t + 1] if t < T - 1 else N + 1
        nw = N_ROWS * BLOCK
        if FLAT:
            ky, cy, h, ns = _block_forces_cell(FRICTION, LAW, WALL, True, bounds[t], bounds[t + 1], pos, vel, omega,
                                               rad, zeta_k, start, nbr, own, ck[start[bounds[t]]:],
                                               w[t * nw:(t + 1) * nw], delta, force, torque, kn, kt, mu, dt, L, inv_L,
                                               le, top0, lim, sj[t], sf[t])
        else:
            ky, cy, h, ns = _owner_loop_forces_cell(FRICTION, LAW, WALL, True, bounds[t], bounds[t + 1], pos, vel,
                                                    omega, rad, zeta_k, start, nbr, delta, force, torque, kn, kt, mu,
                                                    dt, L, inv_L, le, top0, lim, sj[t], sf[t])
        red[4 * t] = ky
        red[4 * t + 1] = cy
        red[4 * t + 2] = h
        red[4 * t + 3] = ns
    kyw = 0.0
    cyw = 0.0
    hmax = 0.0
    for t in range(T):
        kyw += red[4 * t]
        cyw += red[4 * t + 1]
        hmax = max(hmax, red[4 * t + 2])
        for q in range(int(red[4 * t + 3])):
            j = sj[t, q]
            force[j, 0] += sf[t, q, 0]
            force[j, 1] += sf[t, q, 1]
            if FRICTION:
                torque[j] += sf[t, q, 2]
    return kyw, cyw, hmax


@hot
def pair_damping(start, nbr, inv_m, zf, n, zeta_k, own):
    """Owner and damping coefficient of every listed pair, ``zeta = zeta_factor sqrt(k_n m_ij)`` (at
    each rebuild)."""
    for i in range(n):
        imi = inv_m[i]
        for k in range(start[i], start[i + 1]):
            zeta_k[k] = damping_coefficient(zf, imi, inv_m[nbr[k]])
            own[k] = i


@inline
def _total_force(force, i0, i1):
    """Sum of the forces on grains ``[i0, i1)`` (a rigid wall)."""
    fx = 0.0
    fy = 0.0
    for i in range(i0, i1):
        fx += force[i, 0]
        fy += force[i, 1]
    return fx, fy


@inline
def _le_geometry(sc):
    """``(Ly, 1/Ly, offset, V)`` of the Lees-Edwards cell from the state vector (the height ``S_YW``, the
    offset of the image one period up ``S_XW``, its velocity ``S_V = gamma_dot Ly``); unused elsewhere."""
    Ly = sc[S_YW]
    return (Ly, 1.0 / Ly, sc[S_XW], sc[S_V])


@njit(inline="always", fastmath=False, error_model="numpy", boundscheck=False, cache=True)
def _verlet_range(FRICTION, GRAVITY, WALL, KICK, DRIFT, i0, i1, pos, vel, acc, theta, omega, alpha, vp, wp, force,
                  torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le):
    """One sweep of velocity Verlet over the grains ``[i0, i1)``; returns the largest squared displacement
    since the list build relative to the affine drift ``tsb * ua`` (``ua`` the velocity profile at the
    build, ``tsb`` the time since it; see ``_list_expired``), 0 without ``DRIFT``.

    ``KICK``: the closing half kick of the step that ends (accelerations from the new forces).
    ``DRIFT``: the opening half kick and the drift of the next step, its predicted full-step
    velocities ``vp, wp``, and its forces zeroed for the next force loop. In the middle of a chunk
    both are done in one sweep through memory; at a chunk's ends apart, so that a chunk ends with
    synchronised velocities and accelerations. ``KICK`` and ``DRIFT`` are run-time values (one compiled
    sweep serves the three call sites of the step, ``_verlet``); the branches they decide are the same for
    every grain. The loop is here, not in the caller: an inlined helper called per grain with these arrays
    would assign them to new variables at each call, and numba's reference counts of those (atomic
    increments and decrements, which its pruning removes only where no run-time branch separates them)
    made the sweep 10 times slower.

    Lees-Edwards cell (``le = (Ly, 1/Ly, offset at the new positions, V)``): a grain that leaves through
    the top re-enters at the bottom at ``x - offset`` with ``v_x - V`` (and conversely), so that its velocity
    relative to the imposed flow ``U(y) = gamma_dot y`` is unchanged; its displacement since the build
    is taken on the unwrapped trajectory (the reference ``ky`` periods up, at ``x + ky offset``)."""
    hdt = 0.5 * dt
    inv_L = 1.0 / L
    a2max = 0.0
    for i in range(i0, i1):
        vx = vel[i, 0]
        vy = vel[i, 1]
        if KICK:
            ax = force[i, 0] * inv_m[i]
            ay = force[i, 1] * inv_m[i]
            if GRAVITY:
                ax += gx
                ay += gy
            if not DRIFT:  # only read again at the start of the next chunk
                acc[i, 0] = ax
                acc[i, 1] = ay
            vx += hdt * ax
            vy += hdt * ay
        else:
            ax = acc[i, 0]
            ay = acc[i, 1]
        if DRIFT:
            force[i, 0] = 0.0
            force[i, 1] = 0.0
            vx += hdt * ax
            vy += hdt * ay
            x = pos[i, 0] + vx * dt
            x = into_box(x, L, inv_L)
            y = pos[i, 1] + vy * dt
            if WALL_LE <= WALL <= WALL_LE_P:
                w = math.floor(y * le[1])  # 1: left through the top, -1: through the bottom
                if w != 0:
                    y -= w * le[0]
                    x = into_box(x - w * le[2], L, inv_L)
                    vx -= w * le[3]
                ddx, ddy, _ = le_image(x - ref[i, 0], y - ref[i, 1], L, inv_L, le[0], le[1], le[2])
                ddx -= tsb * ua[i]
            else:
                ddx = min_image(x - ref[i, 0], L, inv_L) - tsb * ua[i]
                ddy = y - ref[i, 1]
            pos[i, 0] = x
            pos[i, 1] = y
            a2max = max(a2max, ddx * ddx + ddy * ddy)
            vp[i, 0] = vx + hdt * ax
            vp[i, 1] = vy + hdt * ay
        vel[i, 0] = vx
        vel[i, 1] = vy
        if FRICTION:
            w = omega[i]
            if KICK:
                al = torque[i] * inv_I[i]
                if not DRIFT:
                    alpha[i] = al
                w += hdt * al
            else:
                al = alpha[i]
            if DRIFT:
                torque[i] = 0.0
                w += hdt * al
                theta[i] += w * dt
                wp[i] = w + hdt * al
            omega[i] = w
    return a2max


@inline
def verlet_pass(FRICTION, GRAVITY, WALL, KICK, DRIFT, n, pos, vel, acc, theta, omega, alpha, vp, wp, force,
                torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le):
    """``_verlet_range`` over all flowing grains (one thread). Compiled ``exact`` (``_verlet``): the fused and
    the separate sweeps round the same, so a run does not depend on where its chunks (checkpoints) end."""
    return _verlet_range(FRICTION, GRAVITY, WALL, KICK, DRIFT, 0, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                         force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le)


@exact_parallel
def verlet_pass_threaded(FRICTION, GRAVITY, WALL, KICK, DRIFT, T, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                         force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le, red):
    """``verlet_pass`` in ``T`` contiguous chunks of grains, one per thread (the same arithmetic per
    grain: the result does not depend on ``T``). ``red`` is float scratch of length ``>= T``; ``KICK`` and
    ``DRIFT`` run-time values."""
    FRICTION = literally(FRICTION)
    GRAVITY = literally(GRAVITY)
    WALL = literally(WALL)
    for t in prange(T):
        red[t] = _verlet_range(FRICTION, GRAVITY, WALL, KICK, DRIFT, t * n // T, (t + 1) * n // T, pos, vel, acc,
                               theta, omega, alpha, vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L,
                               le)
    a2max = 0.0
    for t in range(T):
        a2max = max(a2max, red[t])
    return a2max


@inline
def _list_expired(a2max, tsb, skin, sc):
    """Whether the half list may miss a contact: the Verlet skin criterion in the flow's frame.

    Displacements since the build are split as ``d_i = a_i + tsb * U(y_i) e_x`` with ``U`` the
    piecewise-linear velocity profile of the build (``ua``, Lipschitz constant ``G``). For a pair
    absent from the list, ``|r_ij| >= (1 - G tsb) |r_ij(build)| - |a_i| - |a_j|`` and
    ``|r_ij(build)| >= R_i + R_j + skin``, so it cannot touch while
    ``2 max|a| + G tsb (2 R_max + skin) < skin`` (``sc[S_GROW] = G (2 R_max + skin)``). With ``U = 0``
    this is the usual ``max|d| < skin / 2``; in a shear flow only the fluctuations (and the slow
    growth of the affine term) use up the skin, not the wall's speed.
    """
    amax = math.sqrt(max(a2max, (tsb * sc[S_UB]) ** 2))  # the bottom wall does not move: a = -tsb U
    return 2.0 * amax + tsb * sc[S_GROW] >= skin


@inline
def _list_expired_le(a2max, tsb, skin, sc):
    """``_list_expired`` in the Lees-Edwards cell, for pairs across the shifted boundary too.

    Unwrapped, every grain and every image moves with the imposed profile ``U(y) = gamma_dot y`` of the
    build (``ua``, slope ``G``, ``S_GROW = G (2 R_max + skin)``) plus its own ``a_i``; the image one period
    up is displaced by the offset sheared since the build ``S_DOFF`` where the profile predicts
    ``t V_b`` (``S_VB``: they differ if ``V`` was changed or the height relaxed), and a remap of the
    height by ``s = Ly / Ly_b`` changes every ``l_y`` by ``(s - 1) l_y``. For a pair absent from the list
    (``|l_b| >= R_i + R_j + skin = cut - 2 R_max + R_i + R_j``) ``|l| >= (1 - G t - |s - 1|) |l_b| - |a_i|
    - |a_j| - |S_DOFF - t V_b|``, so it cannot touch while
    ``2 max|a| + (G t + max|s - 1|) cut + |S_DOFF - t V_b| < skin``. At fixed height and ``V`` this is
    ``_list_expired`` with the imposed profile.
    """
    return (2.0 * math.sqrt(a2max) + tsb * sc[S_GROW] + sc[S_SDEV] * sc[S_CUT]
            + abs(sc[S_DOFF] - tsb * sc[S_VB]) >= skin)


@inline
def _expired(WALL, a2max, tsb, skin, sc):
    """The skin criterion of the cell: ``_list_expired`` or ``_list_expired_le``."""
    if WALL_LE <= WALL <= WALL_LE_P:
        return _list_expired_le(a2max, tsb, skin, sc)
    return _list_expired(a2max, tsb, skin, sc)


@inline
def _le_drift(WALL, sc, dt, L, inv_L):
    """``le`` of the Verlet drift: the Lees-Edwards geometry with the offset at the new positions (one step
    on: the offset moves in step 2 of the step that follows the drift); zeros elsewhere."""
    if WALL_LE <= WALL <= WALL_LE_P:
        Ly = sc[S_YW]
        return (Ly, 1.0 / Ly, into_box(sc[S_XW] + sc[S_V] * dt, L, inv_L), sc[S_V])
    return (0.0, 0.0, 0.0, 0.0)


@hot
def le_reference(pos, rad, n, skin, ua, sc):
    """The state of the Lees-Edwards skin criterion at a list build (``_list_expired_le``)."""
    Ly = sc[S_YW]
    sc[S_GROW], sc[S_CUT] = le_profile(pos, rad, n, sc[S_V] / Ly, skin, ua)
    sc[S_UB] = 0.0
    sc[S_DOFF] = 0.0
    sc[S_VB] = sc[S_V]
    sc[S_LYB] = Ly
    sc[S_SDEV] = 0.0


@inline
def _le_stress_and_height(WALL, ksum, lf, n, vp, inv_m, prm, sc):
    """The normal stress of the Lees-Edwards cell and, with ``WALL_LE_P``, its height control.

    ``F_y = L sigma_yy = (sum_c l_y F_y + sum_i m_i v_y,i^2) / Ly`` (contacts: ``lf``; kinetic part with the
    step's velocities; the mean y velocity is zero) is added to ``S_FYT`` as the top wall's force is in
    the walled cell (``P_wall = F_y / L`` in the time series); there is no wall shear force
    (``S_FXT = NaN``). ``K = k_n sum (n_y l_y)^2 / Ly^2`` (``ksum / Ly^2``), the stiffness
    ``-dF_y/dLy`` of the contacts under an affine remap of the height, is summed into ``S_KSUM``.
    Pressure control: MODEL.md's ``dLy/dt = (F_y - P L) / g`` with the gain ``g = prm[P_GP]``
    (``System.le_pressure_gain``, docs/dem.md "Lees-Edwards cell").
    """
    Ly = sc[S_YW]
    kin = 0.0
    for i in range(n):
        kin += vp[i, 1] * vp[i, 1] / inv_m[i]
    fy = (lf + kin) / Ly
    sc[S_FYT] += fy
    sc[S_FXT] = math.nan
    sc[S_HSUM] += Ly
    sc[S_KSUM] += ksum / (Ly * Ly)
    if WALL == WALL_LE_P:
        sc[S_HDOT] = (fy - prm[P_P] * prm[P_L]) / prm[P_GP]


def _literals(*tys):
    """The values of the literal types ``tys`` (the flags of an overload, when it is typed), or None if one
    is not literal (a plain call, before ``literally`` asks for the literal retry)."""
    if not all(hasattr(t, "literal_value") for t in tys):
        return None
    return tuple(t.literal_value for t in tys)


def _forces(threaded, friction, law, wall, flat, T, n, N, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w, delta,
            force, torque, kn, kt, mu, dt, L, inv_L, le, top0, bounds, sj, sf, red):
    """The force loop of the time step: ``forces_threaded``, ``_block_forces_cell`` or
    ``_owner_loop_forces_cell``; returns (y stiffness and y damping of the top-wall contacts, max overlap;
    Lees-Edwards: see ``_owner_forces``)."""


@overload(_forces, prefer_literal=True, jit_options=dict(fastmath=FASTMATH, error_model="numpy", boundscheck=False))
def _forces_impl(threaded, friction, law, wall, flat, T, n, N, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w,
                 delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, bounds, sj, sf, red):
    # the flags are constants of the closure: numba removes the branches they decide before it types the
    # loop (a branch on a literal argument is typed, and its callees compiled, before LLVM removes it)
    flags = _literals(threaded, friction, law, wall, flat)
    if flags is None:
        return None
    THREADED, FRICTION, LAW, WALL, FLAT = flags

    def impl(threaded, friction, law, wall, flat, T, n, N, pos, vel, omega, rad, zeta_k, start, nbr, own, ck, w,
             delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, bounds, sj, sf, red):
        if THREADED:
            return forces_threaded(FRICTION, LAW, WALL, FLAT, T, n, N, pos, vel, omega, rad, zeta_k, start, nbr, own,
                                   ck, w, delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, bounds, sj, sf, red)
        if FLAT:
            ky, cy, h, _ = _block_forces_cell(FRICTION, LAW, WALL, False, 0, n, pos, vel, omega, rad, zeta_k, start,
                                              nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L, inv_L, le,
                                              top0, 0, ck, force)
            return ky, cy, h
        ky, cy, h, _ = _owner_loop_forces_cell(FRICTION, LAW, WALL, False, 0, n, pos, vel, omega, rad, zeta_k, start,
                                               nbr, delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, 0, nbr,
                                               force)
        return ky, cy, h
    return impl


def _verlet(threaded, friction, gravity, wall, kick, drift, T, n, pos, vel, acc, theta, omega, alpha, vp, wp, force,
            torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le, red):
    """A Verlet sweep of the time step: ``verlet_pass`` (inlined) on one thread, ``verlet_pass_threaded``."""


@overload(_verlet, prefer_literal=True, jit_options=dict(fastmath=False, error_model="numpy", boundscheck=False))
def _verlet_impl(threaded, friction, gravity, wall, kick, drift, T, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                 force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le, red):
    # the sweep of every step (kick and drift literal True) is compiled with both as constants; the two at a
    # chunk's ends, run once per chunk, pass them as run-time booleans and share one compiled sweep
    flags = _literals(threaded, friction, gravity, wall)
    if flags is None:
        return None
    THREADED, FRICTION, GRAVITY, WALL = flags
    kd = _literals(kick, drift)
    if kd is not None and kd != (True, True):
        raise TypeError("_verlet: kick and drift are literal True (the fused sweep) or run-time booleans")
    if kd is not None:
        def impl(threaded, friction, gravity, wall, kick, drift, T, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                 force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le, red):
            if THREADED:
                return verlet_pass_threaded(FRICTION, GRAVITY, WALL, True, True, T, n, pos, vel, acc, theta, omega,
                                            alpha, vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L,
                                            le, red)
            return verlet_pass(FRICTION, GRAVITY, WALL, True, True, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                               force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le)
        return impl

    def impl(threaded, friction, gravity, wall, kick, drift, T, n, pos, vel, acc, theta, omega, alpha, vp, wp,
             force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le, red):
        if THREADED:
            return verlet_pass_threaded(FRICTION, GRAVITY, WALL, kick, drift, T, n, pos, vel, acc, theta, omega,
                                        alpha, vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le,
                                        red)
        return verlet_pass(FRICTION, GRAVITY, WALL, kick, drift, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                           force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L, le)
    return impl


@hot
def run_chunk(INTEGRATOR, FRICTION, GRAVITY, WALL, LAW, THREADED, FLAT, nsteps, pos, vel, acc, jerk, theta, omega,
              alpha, alpha_dot, vp, wp, force, torque, rad, inv_m, inv_I, wall_x0, ref, ua, start, nbr, own, ck, delta,
              zeta_k, tmp_start, tmp_nbr, tmp_delta, cell_of, order, pbounds, psj, psf, pred, prm, sc, ic):
    """Advance ``nsteps`` time steps; return a status code (``OK``, ``LIST_FULL``, ...). ``nsteps < 0``: only
    the forces and torques of the current state, from the velocities ``vp, wp`` (the tangential history is
    advanced over ``dt`` as in a step), so that a scene compiles one kernel, not a second one for this.

    Arrays: ``pos, vel, acc, jerk, force, vp, ref`` are ``(N, 2)``; ``theta,
    omega, alpha, alpha_dot, torque, wp, rad, inv_m, inv_I, ua`` are ``(N,)``;
    ``wall_x0`` ``(nt,)`` the x offsets of the top-wall grains; ``start``
    ``(N+1,)`` int, ``nbr`` and ``own`` int32, ``delta`` and ``zeta_k`` float the half list (partner
    and owner of each pair), its tangential history and the damping coefficient of each pair, ``ck``
    int32 scratch of the same size (``tmp_*`` the same sizes, scratch for rebuilds);
    ``cell_of``, ``order`` int32 ``(N,)`` scratch; ``ref`` the positions and ``ua`` the x velocity
    profile at the last list build. ``prm``, ``sc``, ``ic``
    are the parameter and state vectors indexed by the ``P_*``, ``S_*`` and
    ``I_*`` constants. Wall-force sums ``S_FXT...S_FYB`` accumulate over the
    steps (divide by ``S_NSUM``). ``vp``/``wp`` hold the velocities seen by the
    contact law (Verlet's predicted full-step velocities).

    Velocity Verlet steps run as drift | forces, kick + drift | forces, kick + drift | ... | forces,
    kick: the closing kick of a step and the drift of the next share one sweep over the grains
    (``verlet_pass``), and a chunk ends with synchronised velocities. (Advancing each grain inside the
    force loop, as soon as its force is complete, was measured slower: 38.8 against 33 ns per
    particle-step at n = 1000.)
    """
    literally(INTEGRATOR)
    literally(FRICTION)
    literally(GRAVITY)
    literally(WALL)
    literally(LAW)
    literally(THREADED)
    literally(FLAT)
    return _chunk(INTEGRATOR, FRICTION, GRAVITY, WALL, LAW, THREADED, FLAT, nsteps, pos, vel, acc, jerk, theta, omega,
                  alpha, alpha_dot, vp, wp, force, torque, rad, inv_m, inv_I, wall_x0, ref, ua, start, nbr, own, ck,
                  delta, zeta_k, tmp_start, tmp_nbr, tmp_delta, cell_of, order, pbounds, psj, psf, pred, prm, sc, ic)


def _chunk(integrator, friction, gravity, wall, law, threaded, flat, nsteps, pos, vel, acc, jerk, theta, omega, alpha,
           alpha_dot, vp, wp, force, torque, rad, inv_m, inv_I, wall_x0, ref, ua, start, nbr, own, ck, delta, zeta_k,
           tmp_start, tmp_nbr, tmp_delta, cell_of, order, pbounds, psj, psf, pred, prm, sc, ic):
    """The body of ``run_chunk`` for the variant of the literal flags."""


@overload(_chunk, prefer_literal=True, jit_options=dict(fastmath=FASTMATH, error_model="numpy", boundscheck=False))
def _chunk_impl(integrator, friction, gravity, wall, law, threaded, flat, nsteps, pos, vel, acc, jerk, theta, omega,
                alpha, alpha_dot, vp, wp, force, torque, rad, inv_m, inv_I, wall_x0, ref, ua, start, nbr, own, ck,
                delta, zeta_k, tmp_start, tmp_nbr, tmp_delta, cell_of, order, pbounds, psj, psf, pred, prm, sc, ic):
    flags = _literals(integrator, friction, gravity, wall, law, threaded, flat)
    if flags is None:
        return None
    INTEGRATOR, FRICTION, GRAVITY, WALL, LAW, THREADED, FLAT = flags

    def impl(integrator, friction, gravity, wall, law, threaded, flat, nsteps, pos, vel, acc, jerk, theta, omega, alpha,
             alpha_dot, vp, wp, force, torque, rad, inv_m, inv_I, wall_x0, ref, ua, start, nbr, own, ck, delta, zeta_k,
             tmp_start, tmp_nbr, tmp_delta, cell_of, order, pbounds, psj, psf, pred, prm, sc, ic):
        T = pbounds.shape[0] - 1  # threads (THREADED)
        # kick and drift of the sweeps at a chunk's ends, as run-time booleans (``bool`` of a constant is not a
        # numba literal): the two share one compiled sweep (``_verlet``)
        YES = bool(1)
        NO = bool(0)
        if FLAT or THREADED:
            w = np.empty(T * N_ROWS * BLOCK)  # the blocked force loop's scratch, one per thread
        else:
            w = prm  # not used by the loop over owners

        n = ic[I_N]
        nb = ic[I_NB]
        nt = ic[I_NT]
        N = n + nb + nt
        top0 = n + nb
        kn = prm[P_KN]
        kt = prm[P_KT]
        zf = prm[P_ZF]
        mu = prm[P_MU]
        dt = prm[P_DT]
        L = prm[P_L]
        inv_L = 1.0 / L
        skin = prm[P_SKIN]
        gx = prm[P_GX]
        gy = prm[P_GY]
        dt2 = dt * dt
        status = OK

        if nsteps < 0:  # the forces and torques of the current state only (``System.refresh_forces``)
            for i in range(N):
                force[i, 0] = 0.0
                force[i, 1] = 0.0
                torque[i] = 0.0
            le = (0.0, 0.0, 0.0, 0.0)
            if WALL_LE <= WALL <= WALL_LE_P:
                le = _le_geometry(sc)
            _forces(THREADED, FRICTION, LAW, WALL, FLAT, T, n, N, pos, vp, wp, rad, zeta_k, start, nbr, own, ck, w,
                    delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0, pbounds, psj, psf, pred)
            return OK

        # positions are at step index ic[I_STEP] + 1 once a step's drift is done; the list was built at
        # step index ic[I_SB]
        a2max = 0.0
        if INTEGRATOR == VERLET and nsteps > 0:  # the first drift of the chunk, from synchronised velocities
            tsb = (ic[I_STEP] + 1 - ic[I_SB]) * dt
            a2max = _verlet(THREADED, FRICTION, GRAVITY, WALL, NO, YES, T, n, pos, vel, acc, theta, omega, alpha,
                            vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy, dt, L,
                            _le_drift(WALL, sc, dt, L, inv_L), pred)
        for _step in range(nsteps):
            tsb = (ic[I_STEP] + 1 - ic[I_SB]) * dt
            # ---- 1. advance flowing grains to the new positions (tracking the largest non-affine
            #         displacement since the last list build). Verlet: done by the previous sweep.
            if INTEGRATOR == GEAR:
                a2max = 0.0
                for i in range(n):
                    for a in range(2):
                        x = pos[i, a] + dt * vel[i, a] + 0.5 * dt2 * acc[i, a] + dt2 * dt * jerk[i, a] / 6.0
                        if a == 0:
                            x = into_box(x, L, inv_L)
                        pos[i, a] = x
                        vel[i, a] += dt * acc[i, a] + 0.5 * dt2 * jerk[i, a]
                        acc[i, a] += dt * jerk[i, a]
                        vp[i, a] = vel[i, a]
                        force[i, a] = 0.0
                    if FRICTION:
                        theta[i] += dt * omega[i] + 0.5 * dt2 * alpha[i] + dt2 * dt * alpha_dot[i] / 6.0
                        omega[i] += dt * alpha[i] + 0.5 * dt2 * alpha_dot[i]
                        alpha[i] += dt * alpha_dot[i]
                        wp[i] = omega[i]
                        torque[i] = 0.0
                    ddx = min_image(pos[i, 0] - ref[i, 0], L, inv_L) - tsb * ua[i]
                    ddy = pos[i, 1] - ref[i, 1]
                    a2max = max(a2max, ddx * ddx + ddy * ddy)

            # ---- 2. the top wall moves rigidly (all its grains by the same displacement)
            if WALL == WALL_DRIVEN or WALL == WALL_PRESSURE or WALL == WALL_INERTIAL:
                V = sc[S_V]
                xw = sc[S_XW] + V * dt
                xw = into_box(xw, L, inv_L)
                sc[S_XW] = xw
                hd = 0.0
                if WALL == WALL_PRESSURE or WALL == WALL_INERTIAL:
                    hd = sc[S_HDOT]
                    sc[S_YW] += hd * dt
                yw = sc[S_YW]
                for q in range(nt):
                    i = top0 + q
                    x = wall_x0[q] + xw
                    pos[i, 0] = into_box(x, L, inv_L)
                    pos[i, 1] = yw
                    vp[i, 0] = V
                    vp[i, 1] = hd
                    vel[i, 0] = V  # kept in step so that observers see the wall's velocity too
                    vel[i, 1] = hd
                if nt > 0:
                    ddx = min_image(pos[top0, 0] - ref[top0, 0], L, inv_L) - tsb * ua[top0]
                    ddy = pos[top0, 1] - ref[top0, 1]
                    a2max = max(a2max, ddx * ddx + ddy * ddy)
            elif WALL_LE <= WALL <= WALL_LE_P:
                # the image one period up moves at V = gamma_dot Ly: its offset, and (pressure control)
                # the height, the grains remapped affinely in y with their list references
                V = sc[S_V]
                sc[S_XW] = into_box(sc[S_XW] + V * dt, L, inv_L)
                sc[S_DOFF] += V * dt
                if WALL == WALL_LE_P:
                    Ly = sc[S_YW]
                    Ly_new = Ly + sc[S_HDOT] * dt
                    f = Ly_new / Ly
                    for i in range(n):
                        pos[i, 1] *= f
                        ref[i, 1] *= f
                    sc[S_YW] = Ly_new
                    sc[S_V] = V * f  # gamma_dot = V / Ly unchanged
                    sc[S_SDEV] = max(sc[S_SDEV], abs(Ly_new / sc[S_LYB] - 1.0))

            # ---- 3. neighbour list upkeep
            if _expired(WALL, a2max, tsb, skin, sc):
                if WALL_LE <= WALL <= WALL_LE_P:
                    k = build_half_list_le(pos, rad, n, L, sc[S_YW], sc[S_XW], skin, tmp_start, tmp_nbr, cell_of, order)
                else:
                    k = build_half_list(pos, rad, n, N, L, skin, tmp_start, tmp_nbr, cell_of, order)
                if k < 0:
                    # cannot happen while the caller keeps 25 % headroom (see below)
                    ic[I_NPAIR] = -k
                    return LIST_OVERFLOW
                if k > 0.8 * nbr.shape[0]:
                    status = LIST_FULL  # finish this chunk's step, then the caller grows the arrays
                if FRICTION:
                    carry_history(start, nbr, delta, tmp_start, tmp_nbr, tmp_delta, n)
                for i in range(N + 1):
                    start[i] = tmp_start[i]
                for q in range(k):
                    nbr[q] = tmp_nbr[q]
                if FRICTION:
                    for q in range(k):
                        delta[q] = tmp_delta[q]
                for i in range(N):
                    ref[i, 0] = pos[i, 0]
                    ref[i, 1] = pos[i, 1]
                if WALL_LE <= WALL <= WALL_LE_P:
                    le_reference(pos, rad, n, skin, ua, sc)
                else:
                    sc[S_GROW], sc[S_UB] = affine_profile(pos, vel, rad, n, nb, N, skin, ua)
                ic[I_SB] = ic[I_STEP] + 1
                ic[I_NPAIR] = k
                ic[I_NREB] += 1
                pair_damping(start, nbr, inv_m, zf, n, zeta_k, own)

            # ---- 4. forces (those of the flowing grains were zeroed by the drift)
            for i in range(n, N):
                force[i, 0] = 0.0
                force[i, 1] = 0.0
            if FRICTION:
                for i in range(n, N):
                    torque[i] = 0.0
            le = (0.0, 0.0, 0.0, 0.0)
            if WALL_LE <= WALL <= WALL_LE_P:
                le = _le_geometry(sc)
            kwall, cwall, hmax = _forces(THREADED, FRICTION, LAW, WALL, FLAT, T, n, N, pos, vp, wp, rad, zeta_k,
                                         start, nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L, inv_L, le, top0,
                                         pbounds, psj, psf, pred)
            sc[S_HMAX] = max(sc[S_HMAX], hmax)

            # ---- 5. wall forces and pressure control
            fxb, fyb = _total_force(force, n, top0)
            sc[S_FXB] += fxb
            sc[S_FYB] += fyb
            if WALL_LE <= WALL <= WALL_LE_P:
                _le_stress_and_height(WALL, kwall, cwall, n, vp, inv_m, prm, sc)
            elif WALL != WALL_NONE:
                fxt, fyt = _total_force(force, top0, N)
                sc[S_FXT] += fxt
                sc[S_FYT] += fyt
                if WALL == WALL_PRESSURE:
                    # g_p dH/dt = F_y(H, dH/dt) - P L over one step with the grains held. The wall
                    # contacts add a viscosity C = sum zeta n_y^2 (about 50 g_p at the defaults: it
                    # must be implicit, fyt was computed with the previous dH/dt) and a stiffness
                    # K = k_n sum n_y^2 against which the wall relaxes exponentially.
                    hd_old = sc[S_HDOT]
                    g_eff = prm[P_GP] + cwall
                    x = dt * kwall / g_eff
                    phi = 1.0 - 0.5 * x + x * x / 6.0 if x < 1e-4 else -math.expm1(-x) / x
                    sc[S_HDOT] = (fyt + cwall * hd_old - prm[P_P] * L) / g_eff * phi
                    sc[S_HSUM] += sc[S_YW]
                elif WALL == WALL_INERTIAL:
                    # M dV_y/dt = F_y - P L (symplectic Euler: the height moved with the old velocity above);
                    # explicit, stable while dt (K / M)^(1/2) and dt C / M are small (about 0.03 at the defaults)
                    sc[S_HDOT] += dt * (fyt - prm[P_P] * L) / prm[P_MW]
                    sc[S_HSUM] += sc[S_YW]
            sc[S_NSUM] += 1.0

            # ---- 6. correct velocities
            if INTEGRATOR == VERLET:
                # the closing half kick, and (unless the chunk ends here) the next step's drift
                if _step == nsteps - 1 or status != OK:
                    _verlet(THREADED, FRICTION, GRAVITY, WALL, YES, NO, T, n, pos, vel, acc, theta, omega, alpha,
                            vp, wp, force, torque, inv_m, inv_I, ref, ua, 0.0, gx, gy, dt, L, (0.0, 0.0, 0.0, 0.0),
                            pred)
                else:
                    tsb = (ic[I_STEP] + 2 - ic[I_SB]) * dt  # the next step's positions (after a rebuild too)
                    a2max = _verlet(THREADED, FRICTION, GRAVITY, WALL, True, True, T, n, pos, vel,
                                    acc, theta, omega, alpha, vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, gx, gy,
                                    dt, L, _le_drift(WALL, sc, dt, L, inv_L), pred)
            else:  # Gear corrector
                for i in range(n):
                    for a in range(2):
                        ac = force[i, a] * inv_m[i]
                        if GRAVITY:
                            ac += gx if a == 0 else gy
                        da = ac - acc[i, a]
                        x = pos[i, a] + G0 * 0.5 * dt2 * da
                        if a == 0:
                            x = into_box(x, L, inv_L)
                        pos[i, a] = x
                        vel[i, a] += G1 * 0.5 * dt * da
                        acc[i, a] = ac
                        j3 = jerk[i, a] + 3.0 * G3 * da / dt
                        # flushed to zero: in free flight the jerk decays into denormals (acc + dt jerk
                        # underflows and does not correct it), and denormal arithmetic is ~3x slower
                        jerk[i, a] = j3 if abs(j3) > 1e-280 else 0.0
                    if FRICTION:
                        ac = torque[i] * inv_I[i]
                        da = ac - alpha[i]
                        theta[i] += G0 * 0.5 * dt2 * da
                        omega[i] += G1 * 0.5 * dt * da
                        alpha[i] = ac
                        ad = alpha_dot[i] + 3.0 * G3 * da / dt
                        alpha_dot[i] = ad if abs(ad) > 1e-280 else 0.0
            sc[S_T] += dt
            ic[I_STEP] += 1
            if status != OK:
                break

        # ---- guards, once per chunk
        if sc[S_HMAX] > prm[P_MAXH]:
            return OVERLAP
        e = 0.0
        for i in range(n):
            e += vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] + pos[i, 1]
        if not math.isfinite(e) or not math.isfinite(sc[S_YW]):
            return BAD_NUMBER
        return status
    return impl
