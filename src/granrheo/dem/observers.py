"""Measurements of one configuration: slab profiles, central averages, fabric.

Called only on sampling steps (never inside the time step), and only for the
quantities a scene asks for (``[measure]``). One pass over the grains and one
over the contacts fill:

* ``prof[b, F_*]``: per slab ``b`` of width ``bw`` starting at ``y0``: area
  of grains inside the slab (exact disk/slab intersection), grain count,
  mass and momentum sums, rotation, fluctuation moments about the reference
  profile ``u_ref``/``w_ref`` (piecewise linear between slab centres), the
  contact stress ``sum l (x) F`` weighted by the fraction of each branch
  vector inside the slab, and contact / sliding counts;
* ``cen[C_*]``: the same sums over the central slab ``[ya, yb)``, plus the
  branch-weighted sums that split ``mu_eff`` into its normal and tangential
  parts exactly;
* ``fab[k, 0..2]``: for contacts whose midpoint is in the central slab, per
  orientation bin ``phi in [0, pi)``: count, sum of ``N``, sum of ``T``.

In the Lees-Edwards cell (``le_geometry``) pairs are taken with the Lees-Edwards minimum image
(``cells.le_image``) and the image's velocity, and areas and branch vectors are counted with their
periodic images in y: over the cell ``[0, Ly)`` every grain and every contact counts once.

Stress convention (MODEL.md): compressive positive, ``Sigma = (1/A) sum l (x) F``
with ``l`` the branch vector from i to j and ``F`` the force exerted by i on
j; ``S = -Sigma_xy``. The contact forces are those of the step's law
(``granrheo.dem.contact.pair_law``, with the attractive-force clipping of
``material.clip_attractive``) evaluated on the stored state: overlaps, the
velocities passed in, and the tangential history as the step left it. Given the
velocities the step used (``System.vp``, ``System.wp``: Verlet's predicted
full-step velocities) they are the forces the step applied, to rounding
(tests/dem/test_observers.py); the run samples the synchronised velocities
``vel``, ``omega`` of the same instant, which differ from those in the damping
force by ``dt / 2`` times the change of acceleration over the last step.
"""

from __future__ import annotations

import math

import numpy as np

from . import step as K
from ._jit import cold
from .cells import le_image, min_image
from .contact import COULOMB_TOTAL, contact_mask, damping_coefficient, pair_law, sliding

# per-slab fields
(F_AREA, F_COUNT, F_M, F_MVX, F_MVY, F_W, F_KXX, F_KYY, F_KXY, F_DW2,
 F_CXX, F_CYY, F_CXY, F_CYX, F_Z, F_ZS) = range(16)
NF = 16
PROFILE_FIELDS = ("area", "count", "m", "mvx", "mvy", "w", "kxx", "kyy", "kxy", "dw2",
                  "cxx", "cyy", "cxy", "cyx", "z", "zs")
# central-slab fields
(C_AREA, C_COUNT, C_M, C_W, C_KXX, C_KYY, C_KXY, C_DV2, C_DW2, C_CXX, C_CYY, C_CXY, C_CYX,
 C_Z, C_ZS, C_LN, C_LNS2, C_LTC2, C_NC) = range(19)
NC = 19


@cold
def _segment_area(r, s):
    """Area of a disk of radius r below the chord at height s (relative to its centre)."""
    u = min(max(s / r, -1.0), 1.0)
    return r * r * (u * math.sqrt(1.0 - u * u) + math.asin(u) + 0.5 * math.pi)


@cold
def _interp(ref, y, y0, bw, nb):
    """Piecewise-linear interpolation of slab-centre values ``ref`` at height ``y``."""
    q = (y - y0) / bw - 0.5
    k = int(math.floor(q))
    if k < 0:
        return ref[0]
    if k >= nb - 1:
        return ref[nb - 1]
    f = q - k
    return ref[k] * (1.0 - f) + ref[k + 1] * f


@cold
def _branch(pos, i, j, L, inv_L):
    """Branch vector from grain i to grain j (minimum image along x)."""
    return min_image(pos[j, 0] - pos[i, 0], L, inv_L), pos[j, 1] - pos[i, 1]


@cold
def _branch_fraction(yi, yj, a, b):
    lo = min(yi, yj)
    hi = max(yi, yj)
    if hi - lo < 1e-12:
        return 1.0 if (lo >= a and lo < b) else 0.0
    return max(0.0, min(hi, b) - max(lo, a)) / (hi - lo)


@cold
def _periodic_fraction(yi, yj, a, b, ly):
    """``_branch_fraction`` of a branch from ``yi`` to ``yj`` (``yj`` may be an image outside ``[0, ly)``)
    counted with its periodic images in y (period ``ly > 0``; ``ly = 0``: the branch alone)."""
    f = _branch_fraction(yi, yj, a, b)
    if ly > 0.0:
        f += _branch_fraction(yi - ly, yj - ly, a, b) + _branch_fraction(yi + ly, yj + ly, a, b)
    return f


@cold
def _slab_area(r, y, lo, hi, ly):
    """Area of the disk of radius ``r`` at height ``y`` between ``lo`` and ``hi``, with its images
    ``y +- ly`` if ``ly > 0`` (the Lees-Edwards cell)."""
    a = _segment_area(r, hi - y) - _segment_area(r, lo - y)
    if ly > 0.0:
        for yy in (y - ly, y + ly):
            a += _segment_area(r, hi - yy) - _segment_area(r, lo - yy)
    return a


@cold
def sample(pos, vel, omega, rad, mass, inv_m, start, nbr, delta, n, N, L, kn, kt, zf, mu,
           friction, y0, bw, nb, ya, yb, u_ref, w_ref, nphi, prof, cen, fab, law=0, ly=0.0, off=0.0, vle=0.0):
    """Fill ``prof (nb, NF)``, ``cen (NC,)``, ``fab (nphi, 3)`` (zeroed here) for the current state.

    ``friction``, ``law``: the scene's ``Features.friction`` and ``Features.law``
    (``contact.law_code`` of ``material.clip_attractive`` and ``material.coulomb_normal``), the switches
    of the step's contact law. ``observe`` passes
    them from a ``System``. ``ly > 0``: the Lees-Edwards cell of height ``ly``, image offset ``off`` and
    image velocity ``vle`` (pairs by ``cells.le_image``; areas and branch vectors counted with their
    periodic images in y, so that over ``[0, ly)`` every grain and every contact counts once).
    """
    prof[:, :] = 0.0
    cen[:] = 0.0
    fab[:, :] = 0.0
    # ---------------- grains
    for i in range(n):
        y = pos[i, 1]
        r = rad[i]
        m = mass[i]
        vx = vel[i, 0]
        vy = vel[i, 1]
        w = omega[i]
        du = vx - _interp(u_ref, y, y0, bw, nb)
        dv = vy
        dw = w - _interp(w_ref, y, y0, bw, nb)
        nsh = 3 if ly > 0.0 else 1  # the grain and, in the Lees-Edwards cell, its images one period away
        for q in range(nsh):
            yy = y + (q - nsh // 2) * ly
            b0 = int(math.floor((yy - r - y0) / bw))
            b1 = int(math.floor((yy + r - y0) / bw))
            for b in range(max(b0, 0), min(b1, nb - 1) + 1):
                lo = y0 + b * bw
                a = _segment_area(r, lo + bw - yy) - _segment_area(r, lo - yy)
                prof[b, F_AREA] += a
        bc = int(math.floor((y - y0) / bw))
        if bc >= 0 and bc < nb:
            prof[bc, F_COUNT] += 1.0
            prof[bc, F_M] += m
            prof[bc, F_MVX] += m * vx
            prof[bc, F_MVY] += m * vy
            prof[bc, F_W] += w
            prof[bc, F_KXX] += m * du * du
            prof[bc, F_KYY] += m * dv * dv
            prof[bc, F_KXY] += m * du * dv
            prof[bc, F_DW2] += dw * dw
        cen[C_AREA] += _slab_area(r, y, ya, yb, ly)
        if y >= ya and y < yb:
            cen[C_COUNT] += 1.0
            cen[C_M] += m
            cen[C_W] += w
            cen[C_KXX] += m * du * du
            cen[C_KYY] += m * dv * dv
            cen[C_KXY] += m * du * dv
            cen[C_DV2] += du * du + dv * dv
            cen[C_DW2] += dw * dw
    # ---------------- contacts
    inv_L = 1.0 / L
    inv_ly = 1.0 / ly if ly > 0.0 else 0.0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            vxi = vel[i, 0]
            if ly > 0.0:
                dx, dy, ky = le_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], L, inv_L, ly, inv_ly, off)
                vxi += ky * vle  # the velocity relative to the image's frame (step._le_pair)
            else:
                dx, dy = _branch(pos, i, j, L, inv_L)
            dist = math.sqrt(dx * dx + dy * dy)
            h = rad[i] + rad[j] - dist
            if h <= 0.0:
                continue
            # the geometry of contact.pair_force, with IEEE division where the step multiplies by 1/|l|
            # (the same unit normal to rounding)
            nx = dx / dist
            ny = dy / dist
            zeta = damping_coefficient(zf, inv_m[i], inv_m[j])
            fx, fy, nf, nc, tf = pair_law(friction, law, False, k, j, nx, ny, h, contact_mask(h), vxi,
                                          vel[i, 1], 0.0, vel, omega, rad, zeta, delta, kn, kt, mu, 0.0)
            slide = sliding(tf, mu, nc) if friction else 0.0
            add_contact(i, j, n, pos, dx, dy, dist, nx, ny, fx, fy, nf, tf, slide, y0, bw, nb, ya, yb, nphi, ly,
                        inv_ly, prof, cen, fab)


@cold
def add_contact(i, j, n, pos, dx, dy, dist, nx, ny, fx, fy, nf, tf, slide, y0, bw, nb, ya, yb, nphi, ly, inv_ly,
                prof, cen, fab):
    """Add the contact of grains ``i`` and ``j`` (branch vector ``(dx, dy)`` of length ``dist`` from i to j, unit
    normal ``(nx, ny)``, force ``(fx, fy)`` exerted by i on j with normal and tangential parts ``nf``, ``tf``,
    ``slide`` 1.0 if it slides) to the sums of ``sample``: slab and central contact stress (branch fractions),
    coordination of the flowing grains (index ``< n``), fabric of the contacts whose midpoint is central."""
    cxx = dx * fx
    cyy = dy * fy
    cxy = dx * fy
    cyx = dy * fx
    yi = pos[i, 1]
    yj = yi + dy if ly > 0.0 else pos[j, 1]  # the partner or (Lees-Edwards) its image
    nsh = 3 if ly > 0.0 else 1
    for q in range(nsh):
        sh = (q - nsh // 2) * ly
        lo = min(yi, yj) + sh
        hi = max(yi, yj) + sh
        b0 = int(math.floor((lo - y0) / bw))
        b1 = int(math.floor((hi - y0) / bw))
        for b in range(max(b0, 0), min(b1, nb - 1) + 1):
            f = _branch_fraction(yi + sh, yj + sh, y0 + b * bw, y0 + (b + 1) * bw)
            prof[b, F_CXX] += f * cxx
            prof[b, F_CYY] += f * cyy
            prof[b, F_CXY] += f * cxy
            prof[b, F_CYX] += f * cyx
    f = _periodic_fraction(yi, yj, ya, yb, ly)
    cen[C_CXX] += f * cxx
    cen[C_CYY] += f * cyy
    cen[C_CXY] += f * cxy
    cen[C_CYX] += f * cyx
    # coordination per grain (flowing grains only)
    for q in range(2):
        g = i if q == 0 else int(j)
        if g < n:
            yg = pos[g, 1]
            bg = int(math.floor((yg - y0) / bw))
            if bg >= 0 and bg < nb:
                prof[bg, F_Z] += 1.0
                prof[bg, F_ZS] += slide
            if yg >= ya and yg < yb:
                cen[C_Z] += 1.0
                cen[C_ZS] += slide
    ym = 0.5 * (yi + yj)
    if ly > 0.0:
        ym -= ly * math.floor(ym * inv_ly)
    if ym >= ya and ym < yb:
        phi = math.atan2(ny, nx)
        if phi < 0.0:
            phi += math.pi
        if phi >= math.pi:
            phi -= math.pi
        kb = min(int(phi / math.pi * nphi), nphi - 1)
        fab[kb, 0] += 1.0
        fab[kb, 1] += nf
        fab[kb, 2] += tf
        s2 = 2.0 * nx * ny       # sin 2 phi
        c2 = nx * nx - ny * ny   # cos 2 phi
        cen[C_LN] += dist * nf
        cen[C_LNS2] += dist * nf * s2
        cen[C_LTC2] += dist * tf * c2
        cen[C_NC] += 1.0


#: relative margin of ``sample_forces``'s sliding test: forces recorded by another code are evaluated with
#: the velocities of the output step, the Coulomb cap with those of the time step (LAMMPS: half a step apart),
#: so a sliding contact's ``|T|`` can fall short of ``mu N_c`` by the change of the damping over dt / 2
SLIDING_MARGIN = 1e-3


@cold
def sample_forces(pos, rad, n, L, pi, pj, force, slide_in, kn, mu, law, y0, bw, nb, ya, yb, nphi, prof, cen, fab,
                  ly=0.0, off=0.0):
    """Add contacts with given forces to the sums of ``sample`` (which filled the grain sums: call it first
    with an empty pair list): pairs ``pi[k], pj[k]`` (indices of ``pos``; walls included), ``force[k]`` the
    force exerted by ``pi[k]`` on ``pj[k]``. A pair counts while the disks overlap. ``slide_in[k]`` is 1 / 0
    if the source recorded whether the contact slides, -1 if not: then it slides when ``|T| >= mu N_c (1 -
    SLIDING_MARGIN)``, ``N_c = |N|`` with ``law & contact.COULOMB_TOTAL``, else ``k_n h``. ``ly > 0``: the
    Lees-Edwards cell of height ``ly`` and image offset ``off`` (the branch vector by ``cells.le_image``,
    areas and branch fractions counted with the periodic images in y)."""
    inv_L = 1.0 / L
    inv_ly = 1.0 / ly if ly > 0.0 else 0.0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        if ly > 0.0:
            dx, dy, _ = le_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], L, inv_L, ly, inv_ly, off)
        else:
            dx, dy = _branch(pos, i, j, L, inv_L)
        dist = math.sqrt(dx * dx + dy * dy)
        h = rad[i] + rad[j] - dist
        if h <= 0.0 or dist == 0.0:  # coincident centres (a corrupt frame): no normal, no contact
            continue
        nx = dx / dist
        ny = dy / dist
        fx = force[k, 0]
        fy = force[k, 1]
        nf = fx * nx + fy * ny
        tf = -fx * ny + fy * nx
        if slide_in[k] >= 0:
            slide = float(slide_in[k])
        else:
            nc = abs(nf) if law & COULOMB_TOTAL else kn * h
            slide = 1.0 if (mu > 0.0 and abs(tf) >= mu * nc * (1.0 - SLIDING_MARGIN)) else 0.0
        add_contact(i, j, n, pos, dx, dy, dist, nx, ny, fx, fy, nf, tf, slide, y0, bw, nb, ya, yb, nphi, ly, inv_ly,
                    prof, cen, fab)


@cold
def _contact_forces(pos, vel, omega, rad, inv_m, start, nbr, delta, n, L, kn, kt, zf, mu, friction, law,
                    ly=0.0, off=0.0, vle=0.0):
    """The pairs in contact with the force of ``pair_law`` on the stored state (as ``sample`` evaluates it):
    ``(pi, pj, force by pi on pj (K, 2), sliding (K,) 0 / 1)``. ``ly > 0``: the Lees-Edwards cell of height
    ``ly``, image offset ``off`` and image velocity ``vle`` (pairs by ``cells.le_image``, the owner's x
    velocity shifted by ``ky vle`` into the image's frame, as ``sample``)."""
    inv_L = 1.0 / L
    inv_ly = 1.0 / ly if ly > 0.0 else 0.0
    K = start[n]
    pi = np.zeros(K, np.int64)
    pj = np.zeros(K, np.int64)
    force = np.zeros((K, 2))
    slide = np.zeros(K, np.int64)
    q = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if ly > 0.0:
                dx, dy, ky = le_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], L, inv_L, ly, inv_ly, off)
            else:
                dx, dy = _branch(pos, i, j, L, inv_L)
                ky = 0.0
            dist = math.sqrt(dx * dx + dy * dy)
            h = rad[i] + rad[j] - dist
            if h <= 0.0:
                continue
            zeta = damping_coefficient(zf, inv_m[i], inv_m[j])
            fx, fy, nf, nc, tf = pair_law(friction, law, False, k, j, dx / dist, dy / dist, h, contact_mask(h),
                                          vel[i, 0] + ky * vle, vel[i, 1], 0.0, vel, omega, rad, zeta, delta, kn,
                                          kt, mu, 0.0)
            pi[q] = i
            pj[q] = j
            force[q, 0] = fx
            force[q, 1] = fy
            slide[q] = 1 if (friction and sliding(tf, mu, nc) > 0.0) else 0
            q += 1
    return pi[:q], pj[:q], force[:q], slide[:q]


def contact_forces(s):
    """``_contact_forces`` of the ``System`` ``s`` (walled or Lees-Edwards, ``le_geometry``): the forces
    ``observe`` measures, per pair."""
    p = s.prm
    return _contact_forces(s.pos, s.vel, s.omega, s.rad, s.inv_m, s.start, s.nbr, s.delta, s.n, p[K.P_L],
                           p[K.P_KN], p[K.P_KT], p[K.P_ZF], p[K.P_MU], s.features.friction, s.features.law,
                           *le_geometry(s))


@cold
def elastic_energy(pos, rad, start, nbr, delta, n, L, kn, kt):
    """Energy stored in the contact springs: ``sum k_n h^2 / 2 + k_t delta^2 / 2``."""
    inv_L = 1.0 / L
    e = 0.0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx, dy = _branch(pos, i, j, L, inv_L)
            h = rad[i] + rad[j] - math.sqrt(dx * dx + dy * dy)
            if h > 0.0:
                e += 0.5 * kn * h * h + 0.5 * kt * delta[k] * delta[k]
    return e


@cold
def contact_pairs(pos, rad, start, nbr, n, L):
    """(i, j) of the pairs in contact (overlap > 0), as an int array (testing)."""
    inv_L = 1.0 / L
    out = []
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx, dy = _branch(pos, i, j, L, inv_L)
            if dx * dx + dy * dy < (rad[i] + rad[j]) ** 2:
                out.append((i, j))
    return out


def empty_buffers(nb: int, nphi: int):
    return np.zeros((nb, NF)), np.zeros(NC), np.zeros((nphi, 3))


def le_geometry(s) -> tuple:
    """``(Ly, offset, V)`` of a Lees-Edwards ``System`` (``sample``'s ``ly, off, vle``), zeros otherwise."""
    if s.features.wall in (K.WALL_LE, K.WALL_LE_P):
        return float(s.sc[K.S_YW]), float(s.sc[K.S_XW]), float(s.sc[K.S_V])
    return 0.0, 0.0, 0.0


def observe(s, y0, bw, nb, ya, yb, u_ref, w_ref, nphi):
    """``sample`` of the current state of the ``granrheo.dem.system.System`` ``s`` with its own contact
    law switches (friction, clipping); returns ``(prof, cen, fab)``."""
    prof, cen, fab = empty_buffers(nb, nphi)
    p = s.prm
    sample(s.pos, s.vel, s.omega, s.rad, s.mass, s.inv_m, s.start, s.nbr, s.delta, s.n, s.N, p[K.P_L], p[K.P_KN],
           p[K.P_KT], p[K.P_ZF], p[K.P_MU], s.features.friction, y0, bw, nb, ya, yb, u_ref, w_ref, nphi, prof, cen,
           fab, s.features.law, *le_geometry(s))
    return prof, cen, fab
