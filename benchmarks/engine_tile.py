"""Large steady plane-shear states without a large preparation: ``tile(s, k)`` repeats a steady
walled cell ``k`` times along x (the periodic direction).

A copy of a steady state side by side with itself is a steady state of the wider cell (same stresses,
same profile; the copies are correlated at first and decorrelate as the flow runs), so a cell of
``k n`` grains starts sheared at once: the preparation costs that of the small cell plus a few
hundred steps. Used by benchmarks/dem_throughput.py for n = 1e5 and 1e6.
"""

from __future__ import annotations

import numpy as np


def tile(s, k: int):
    """The system of ``k`` copies of the walled system ``s`` side by side along x (period ``k L``):
    grains, velocities, rotations, walls, and the neighbour list with its tangential history (a pair
    across the small cell's periodic boundary joins the neighbouring copy)."""
    from granrheo.dem import step as K
    from granrheo.dem.system import System

    d = s.state_arrays()
    n, nb, nt = s.n, s.nb, s.nt
    L = float(s.prm[K.P_L])
    N = n + nb + nt
    parts = (np.arange(n), np.arange(n, n + nb), np.arange(n + nb, N))
    counts = (n, nb, nt)
    base = np.cumsum((0,) + tuple(k * c for c in counts))[:3]

    def new_index(j, r):
        """Index in the tiled system of grain ``j`` of copy ``r``: flowing grains first, copy by copy,
        then the bottom walls, then the top walls."""
        j = np.asarray(j)
        part = (j >= n).astype(int) + (j >= n + nb)
        local = j - np.array([0, n, n + nb])[part]
        return np.array(base)[part] + r * np.array(counts)[part] + local

    order = np.concatenate([new_index(np.arange(N), r) for r in range(k)])  # new index of (r, j)
    out = {}
    for name in ("pos", "vel", "acc", "jerk", "theta", "omega", "alpha", "alpha_dot", "vp", "wp",
                 "ref", "ua", "rad", "inv_m", "inv_I", "mass"):
        a = d[name]
        t = np.empty((k * N,) + a.shape[1:], a.dtype)
        for r in range(k):
            b = a.copy()
            if name in ("pos", "ref"):
                b[:, 0] += r * L
            t[order[r * N:(r + 1) * N]] = b
        out[name] = t
    # the list: owner i of copy r keeps its partners, a partner across the small period joins copy r -/+ 1
    start, nbr, delta = d["start"], d["nbr"], d["delta"]
    own = np.repeat(np.arange(n), np.diff(start[:n + 1]))
    wrap = np.round((d["pos"][nbr, 0] - d["pos"][own, 0]) / L).astype(int)
    npair = len(nbr)
    new_nbr = np.empty(k * npair, np.int32)
    for r in range(k):
        new_nbr[r * npair:(r + 1) * npair] = new_index(nbr, (r - wrap) % k)
    counts_per_owner = np.diff(start[:n + 1])
    new_start = np.zeros(k * N + 1, np.int64)
    new_start[1:k * n + 1] = np.cumsum(np.tile(counts_per_owner, k))
    new_start[k * n + 1:] = k * npair
    out.update(start=new_start, nbr=new_nbr, delta=np.tile(delta, k))
    prm = d["prm"].copy()
    prm[K.P_L] = k * L
    ic = d["ic"].copy()
    ic[K.I_N], ic[K.I_NB], ic[K.I_NT] = k * n, k * nb, k * nt
    ic[K.I_NPAIR] = k * npair
    x0 = d["wall_x0"]
    out.update(prm=prm, sc=d["sc"].copy(), ic=ic, features=d["features"],
               wall_x0=np.concatenate([x0 + r * L for r in range(k)]))
    return System.from_state(out)
