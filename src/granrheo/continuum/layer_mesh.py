"""Mesh nodes of a layer (``0 <= y <= L``): uniform, or graded onto the yield points and a free surface.

A graded mesh puts a node on each yield point (``|tau| = mu_s P``: ``u''`` jumps there), few elements in
each rigid piece (the velocity is constant there up to ``O(delta)``), a power-law refinement
``y = L (1 - (1 - s)^p)`` towards a free surface (where ``u' ~ (L - y)^{1/2}``) and, inside each shear
zone whose shear rate is known before solving, nodes equidistributing the P2 interpolation error.
"""

from __future__ import annotations

import numpy as np


def layer_nodes(L: float, n: int, grading: str = "uniform", power: float = 2.5, free_surface: bool = False,
                breakpoints=(), rigid=None, shear_rate=None) -> np.ndarray:
    """Mesh nodes on ``[0, L]``: ``n`` elements, uniform, or graded (nodes on ``breakpoints``,
    power-law refinement ``p`` of the last piece towards a free surface at ``y = L``).

    ``rigid(y) -> bool`` tells which pieces between breakpoints do not flow: they get
    ``max(1, n // 32)`` elements each (the velocity is constant there up to ``O(delta)``); the
    flowing pieces share the rest in proportion to their lengths, each getting at least a quarter
    of an equal share (thin shear zones near a wall stay resolved). ``shear_rate(y)``: the shear rate
    of the flow, known before solving (chute, shear with gravity); inside each flowing piece the nodes
    then equidistribute ``(|gamma_dot"| + alpha)^(1/3)`` (the P2 interpolation error of u is
    ``h^3 |u'''|``, ``alpha`` the cube of the mean of ``|gamma_dot"|^(1/3)``), which grades the mesh into the steep part
    of a shear zone at a wall where the friction approaches mu_2.
    """
    if grading == "uniform":
        return np.linspace(0.0, L, n + 1)
    bps = sorted(b for b in breakpoints if 1e-9 * L < b < L * (1 - 1e-9))
    edges = np.array([0.0, *bps, L])
    lengths = np.diff(edges)
    is_rigid = np.zeros(lengths.size, dtype=bool)
    if rigid is not None:
        is_rigid = np.array([bool(rigid(0.5 * (a + b))) for a, b in zip(edges[:-1], edges[1:])])
    if rigid is not None and len(bps) and is_rigid.any() and not is_rigid.all():
        nr = max(1, n // 32)
        weights = np.where(is_rigid, 0.0, lengths)
        n_flow = n - nr * is_rigid.sum()
        # each flowing piece gets at least a quarter of its fair share, however thin it is
        n_min = max(2, n_flow // (4 * int((~is_rigid).sum())))
        counts = np.maximum(n_min, np.round(n_flow * weights / weights.sum()).astype(int))
        counts[is_rigid] = nr
        while counts.sum() > n and counts.max() > n_min:
            counts[np.argmax(np.where(is_rigid, 0, counts))] -= 1
        while counts.sum() < n:
            counts[np.argmax(np.where(is_rigid, 0.0, lengths / counts))] += 1
    else:
        counts = np.maximum(1, np.round(n * lengths / L).astype(int))
        while counts.sum() > n and counts.max() > 1:
            counts[np.argmax(counts)] -= 1
        while counts.sum() < n:
            counts[np.argmax(lengths / counts)] += 1
    return _pieces(edges, counts, free_surface, power, shear_rate, is_rigid)


def _equidistributed(a: float, b: float, count: int, shear_rate) -> np.ndarray:
    """``count + 1`` nodes on ``[a, b]`` equidistributing ``(|gamma_dot"| + alpha)^(1/3)``."""
    t = 0.5 * (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, 4001)))  # fine sampling, clustered at both ends
    y = a + (b - a) * t
    g = np.asarray(shear_rate(y), dtype=float)
    if not np.all(np.isfinite(g)) or np.ptp(g) == 0:
        return np.linspace(a, b, count + 1)
    g2 = np.abs(np.gradient(np.gradient(g, y), y))
    dy = np.diff(y)
    mid = 0.5 * (g2[1:] + g2[:-1])
    alpha = float(((mid ** (1.0 / 3.0)) * dy).sum() / (b - a)) ** 3  # Huang: about half the nodes graded
    if not alpha > 0:
        return np.linspace(a, b, count + 1)
    M = (mid + alpha) ** (1.0 / 3.0)
    cum = np.concatenate([[0.0], np.cumsum(M * dy)])
    nodes = np.interp(np.linspace(0.0, cum[-1], count + 1), cum, y)
    nodes[0], nodes[-1] = a, b
    return nodes


def _pieces(edges, counts, free_surface, power, shear_rate=None, is_rigid=None):
    pieces = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        if shear_rate is not None and not (is_rigid is not None and is_rigid[i]):
            pts = _equidistributed(a, b, counts[i], shear_rate)
            pieces.append(pts if i == 0 else pts[1:])
            continue
        s = np.linspace(0.0, 1.0, counts[i] + 1)
        if free_surface and i == len(counts) - 1:
            s = 1.0 - (1.0 - s) ** power
        pts = a + (b - a) * s
        pieces.append(pts if i == 0 else pts[1:])
    return np.concatenate(pieces)
