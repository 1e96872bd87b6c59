"""Verlet neighbour lists built from a cell list, periodic along x (and in y with the Lees-Edwards
offset in the Lees-Edwards cell: ``le_image``, ``build_half_list_le``).

A *half* list: each pair appears once, owned by its lower index. Flowing
grains come first in the particle arrays and wall grains last, so only
flowing grains own pairs and wall-wall pairs never appear. The list holds
every pair closer than ``R_i + R_j + skin``. It stays valid (no contact is
missed) while no particle has moved more than ``skin / 2`` since the build; in a
shear flow the criterion is applied to the displacements relative to the flow's
velocity profile at the build (``affine_profile``), with a margin for the
profile's shear (``granrheo.dem.step._list_expired`` gives the bound). The step
checks it at every step while it moves the grains.

The per-contact tangential history lives beside the list (``delta[k]`` for
entry ``k``) and is carried over at every rebuild by matching partners.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import cold, hot, inline


@inline
def min_image(dx, L, inv_L):
    """Periodic minimum image along x of a separation ``dx`` (box length ``L``, ``inv_L = 1 / L``):
    the one used for every pair, by the lists, the step and the observers. ``np.rint`` rounds half to even,
    as ``round`` does, but stays a float (``round`` converts to an integer and back: two instructions on the
    path to every pair's separation)."""
    return dx - L * np.rint(dx * inv_L)


@inline
def into_box(x, L, inv_L):
    """A position along x wrapped into the periodic box ``[0, L)``. ``np.floor`` stays a float (numba's
    ``math.floor`` returns an integer: a conversion there and back, as ``round`` in ``min_image``)."""
    return x - L * np.floor(x * inv_L)


@inline
def le_image(dx, dy, L, inv_L, Ly, inv_Ly, off):
    """Lees-Edwards minimum image of a separation ``(dx, dy)`` (Lees & Edwards 1972; Allen & Tildesley,
    Computer Simulation of Liquids, sec. 8.2): the cell is periodic in y with period ``Ly``, and the image
    one period up is shifted by ``off`` along x (the accumulated strain offset). Returns
    ``(dx, dy, ky)`` of the nearest image, ``ky`` the number of periods ``Ly`` subtracted from ``dy``
    (-1, 0 or 1 for a pair within half a period); the image's x velocity differs by ``-ky V``,
    ``V = gamma_dot Ly``."""
    ky = round(dy * inv_Ly)
    return min_image(dx - ky * off, L, inv_L), dy - ky * Ly, ky


@inline
def _extent(pos, rad, N):
    """(largest radius, lowest and highest centre) of grains ``[0, N)``."""
    rmax = 0.0
    ymin = pos[0, 1]
    ymax = pos[0, 1]
    for i in range(N):
        rmax = max(rmax, rad[i])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    return rmax, ymin, ymax


@inline
def _bin_grains(pos, N, ncx, ncy, inv_csx, inv_csy, ymin, cell_of, order):
    """Counting sort of grains ``[0, N)`` into ``ncx x ncy`` cells (column ``x inv_csx``, row
    ``(y - ymin) inv_csy``, clamped to the grid): ``cell_of[i]`` is grain i's cell, ``order`` the grains
    cell by cell; returns ``count``, the start of each cell's grains in ``order`` (``ncx ncy + 1``)."""
    ncell = ncx * ncy
    count = np.zeros(ncell + 1, np.int32)
    for i in range(N):
        cx = min(max(int(pos[i, 0] * inv_csx), 0), ncx - 1)
        cy = min(max(int((pos[i, 1] - ymin) * inv_csy), 0), ncy - 1)
        c = cy * ncx + cx
        cell_of[i] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    fill = count[:ncell].copy()
    for i in range(N):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return count


@hot
def build_half_list(pos, rad, n_owner, N, L, skin, start, nbr, cell_of, order):
    """Fill ``start`` (N+1) and ``nbr`` with the half list; return the number of pairs.

    Returns ``-needed`` (negative) when ``nbr`` is too small; nothing is
    usable then and the caller grows the arrays and calls again.
    ``cell_of`` and ``order`` are int32 work arrays of length ``N``.
    """
    rmax, ymin, ymax = _extent(pos, rad, N)
    cut = 2.0 * rmax + skin
    ncx = max(int(L / cut), 1)
    csx = L / ncx
    ncy = int((ymax - ymin) / cut) + 1
    inv_csx = 1.0 / csx
    inv_cut = 1.0 / cut
    count = _bin_grains(pos, N, ncx, ncy, inv_csx, inv_cut, ymin, cell_of, order)
    inv_L = 1.0 / L
    cap = nbr.shape[0]
    k = 0
    for i in range(n_owner):
        start[i] = k
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i] + skin
        c = cell_of[i]
        cx = c % ncx
        cy = c // ncx
        for ddy in range(-1, 2):
            yy = cy + ddy
            if yy < 0 or yy >= ncy:
                continue
            for ddx in range(-1, 2):
                if ncx < 3 and ddx != 0 and (ncx == 1 or ddx == 1):
                    continue  # tiny boxes: visit each neighbour column once
                xx = (cx + ddx) % ncx
                cc = yy * ncx + xx
                for p in range(count[cc], count[cc + 1]):
                    j = order[p]
                    if j <= i:
                        continue
                    dx = min_image(pos[j, 0] - xi, L, inv_L)
                    dy = pos[j, 1] - yi
                    rc = ri + rad[j]
                    if dx * dx + dy * dy < rc * rc:
                        if k < cap:
                            nbr[k] = j
                        k += 1
    for i in range(n_owner, N + 1):
        start[i] = k
    if k > cap:
        return -k
    return k


@hot
def affine_profile(pos, vel, rad, n, nb, N, skin, ua):
    """The x velocity profile ``U(y)`` at a list build, for the skin criterion in the flow's frame.

    ``U`` is piecewise linear between the mean x velocities of all grains (walls included) in
    slabs ``4 R_max`` thick, empty slabs interpolated, constant beyond the first and last slab
    centres; ``ua[i] = U(y_i)``. Any profile keeps the criterion exact (a poor one only rebuilds
    more often). Returns ``(G (2 R_max + skin), max |U|`` over the bottom-wall grains ``[n, n+nb))``
    with ``G`` the largest slope of ``U``.
    """
    rmax, ymin, ymax = _extent(pos, rad, N)
    w = 4.0 * rmax
    nbin = int((ymax - ymin) / w) + 1
    su = np.zeros(nbin)
    cnt = np.zeros(nbin)
    for i in range(N):
        b = min(int((pos[i, 1] - ymin) / w), nbin - 1)
        su[b] += vel[i, 0]
        cnt[b] += 1.0
    # slab means; empty slabs take the linear interpolation of their non-empty neighbours
    prev = -1
    for b in range(nbin):
        if cnt[b] == 0.0:
            continue
        su[b] /= cnt[b]
        if prev < 0:
            for q in range(b):
                su[q] = su[b]
        else:
            for q in range(prev + 1, b):
                su[q] = su[prev] + (su[b] - su[prev]) * (q - prev) / (b - prev)
        prev = b
    for q in range(prev + 1, nbin):
        su[q] = su[prev]
    G = 0.0
    for b in range(nbin - 1):
        G = max(G, abs(su[b + 1] - su[b]) / w)
    ub = 0.0
    for i in range(N):
        p = (pos[i, 1] - ymin) / w - 0.5
        if p <= 0.0:
            u = su[0]
        elif p >= nbin - 1:
            u = su[nbin - 1]
        else:
            b = int(p)
            u = su[b] + (su[b + 1] - su[b]) * (p - b)
        ua[i] = u
        if n <= i < n + nb:
            ub = max(ub, abs(u))
    return G * (2.0 * rmax + skin), ub


@hot
def build_half_list_le(pos, rad, n, L, Ly, off, skin, start, nbr, cell_of, order):
    """``build_half_list`` in the Lees-Edwards cell ``[0, L) x [0, Ly)`` (grains ``[0, n)``, no walls).

    Cells are periodic in x and y; the neighbours of a grain in the bottom row of cells across the
    y boundary are the images of the top row, shifted by ``-off`` along x, so the columns searched
    there are those around ``x + off`` (and around ``x - off`` from the top row upwards). Needs at
    least three rows and columns of cells (``Ly, L >= 3 (2 R_max + skin)``: the scene checks it);
    returns ``-1`` if there are fewer rows, ``-needed`` if ``nbr`` is too small.
    """
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, rad[i])
    cut = 2.0 * rmax + skin
    ncx = max(int(L / cut), 1)
    ncy = int(Ly / cut)
    if ncy < 3:
        return -1
    inv_csx = ncx / L
    inv_csy = ncy / Ly
    count = _bin_grains(pos, n, ncx, ncy, inv_csx, inv_csy, 0.0, cell_of, order)
    inv_L = 1.0 / L
    inv_Ly = 1.0 / Ly
    cap = nbr.shape[0]
    k = 0
    for i in range(n):
        start[i] = k
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i] + skin
        cy = cell_of[i] // ncx
        for ddy in range(-1, 2):
            yy = cy + ddy
            xs = xi
            if yy < 0:  # the images of the top row, below the bottom one: x shifted by -off
                yy += ncy
                xs = into_box(xi + off, L, inv_L)
            elif yy >= ncy:  # the images of the bottom row, above the top one: x shifted by +off
                yy -= ncy
                xs = into_box(xi - off, L, inv_L)
            cxs = min(max(int(xs * inv_csx), 0), ncx - 1)
            for ddx in range(-1, 2):
                if ncx < 3 and ddx != 0 and (ncx == 1 or ddx == 1):
                    continue  # tiny boxes: visit each neighbour column once
                cc = yy * ncx + (cxs + ddx) % ncx
                for p in range(count[cc], count[cc + 1]):
                    j = order[p]
                    if j <= i:
                        continue
                    dx, dy, _ = le_image(pos[j, 0] - xi, pos[j, 1] - yi, L, inv_L, Ly, inv_Ly, off)
                    rc = ri + rad[j]
                    if dx * dx + dy * dy < rc * rc:
                        if k < cap:
                            nbr[k] = j
                        k += 1
    start[n] = k
    if k > cap:
        return -k
    return k


@hot
def le_profile(pos, rad, n, gamma_dot, skin, ua):
    """The flow-frame profile of the Lees-Edwards cell, the imposed ``U(y) = gamma_dot y``:
    ``ua[i] = U(y_i)``; returns ``(G (2 R_max + skin), 2 R_max + skin)`` with ``G = |gamma_dot|``.

    The profile is the one the image lattice moves with (the image one period up moves at
    ``U(y) + gamma_dot Ly = U(y + Ly)``), so ``step._list_expired_le`` holds across the boundary.
    """
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, rad[i])
        ua[i] = gamma_dot * pos[i, 1]
    cut = 2.0 * rmax + skin
    return abs(gamma_dot) * cut, cut


@hot
def carry_history(old_start, old_nbr, old_delta, new_start, new_nbr, new_delta, n_owner):
    """Copy the tangential history of every pair present in both lists; new pairs start at 0."""
    for i in range(n_owner):
        a0 = old_start[i]
        a1 = old_start[i + 1]
        for k in range(new_start[i], new_start[i + 1]):
            j = new_nbr[k]
            d = 0.0
            for q in range(a0, a1):
                if old_nbr[q] == j:
                    d = old_delta[q]
                    break
            new_delta[k] = d


@cold
def brute_force_contacts(pos, rad, n_owner, N, L, margin):
    """All pairs (i < j, i a flowing grain) closer than ``R_i + R_j + margin``: the test reference."""
    inv_L = 1.0 / L
    out = []
    for i in range(n_owner):
        for j in range(i + 1, N):
            dx = min_image(pos[j, 0] - pos[i, 0], L, inv_L)
            dy = pos[j, 1] - pos[i, 1]
            rc = rad[i] + rad[j] + margin
            if dx * dx + dy * dy < rc * rc:
                out.append((i, j))
    return out


@cold
def brute_force_contacts_le(pos, rad, n, L, Ly, off, margin):
    """``brute_force_contacts`` in the Lees-Edwards cell (``le_image``): the test reference."""
    inv_L = 1.0 / L
    inv_Ly = 1.0 / Ly
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy, _ = le_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], L, inv_L, Ly, inv_Ly, off)
            rc = rad[i] + rad[j] + margin
            if dx * dx + dy * dy < rc * rc:
                out.append((i, j))
    return out


def list_pairs(start, nbr, n_owner, margin_pos=None):
    """The set of (i, j) pairs of a half list (testing and debugging)."""
    pairs = set()
    for i in range(n_owner):
        for k in range(start[i], start[i + 1]):
            pairs.add((i, int(nbr[k])))
    return pairs


def initial_capacity(N: int) -> int:
    """Generous first guess for the half-list length (grown on demand)."""
    return max(64, int(math.ceil(6 * N)))
