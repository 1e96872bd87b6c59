"""Initial configurations: rough walls of glued grains and loose random packings.

* Wall rows: contiguous touching grains, diameters uniform in ``[1-p, 1+p]``,
  rescaled so that the row closes exactly over the period ``L`` (as in the
  LAMMPS anchor's ``gen.py``); the bottom row's centres lie on ``y = 0``.
* Flowing grains: one per site of a loose rectangular grid with random
  jitter, no contacts, solid fraction about 0.5 (MODEL.md), diameters drawn
  at random; at rest.

Masses are proportional to the disk area with the density of
``granrheo.units.grain_density`` (expected grain mass 1).
"""

from __future__ import annotations

import math

import numpy as np

from .. import units


def diameters(rng: np.random.Generator, count: int, p: float) -> np.ndarray:
    return rng.uniform(1.0 - p, 1.0 + p, size=count) if p > 0 else np.ones(count)


def wall_row(rng: np.random.Generator, L: float, p: float, y: float, scale: float = 1.0):
    """(x, y, diameter) of a row of touching grains closing over the period L; their diameters are
    ``scale`` times the flowing grains' distribution (before the row is stretched to close)."""
    ds = []
    while sum(ds) < L:
        ds.append(scale * float(diameters(rng, 1, p)[0]))
    if len(ds) > 1 and abs(sum(ds[:-1]) - L) < abs(sum(ds) - L):
        ds = ds[:-1]
    ds = np.asarray(ds) * (L / sum(ds))
    x = np.cumsum(ds) - 0.5 * ds
    return np.column_stack([x, np.full(ds.size, y)]), ds


def loose_block(rng: np.random.Generator, n: int, L: float, p: float, y0: float, nu: float = 0.5):
    """``n`` grains on a jittered grid above ``y0`` at solid fraction about ``nu``, without contacts.

    Returns (positions (n, 2), diameters (n,), y of the highest grain top).
    """
    dmax = 1.0 + p
    area = math.pi / 4 * units.mean_d2(p) / nu
    a = max(math.sqrt(area), dmax * 1.02)
    nx = max(int(L / a), 1)
    ax = L / nx
    ay = max(area / ax, dmax * 1.02)
    if ax < dmax * 1.0001:
        raise ValueError(f"geometry.L = {L} is too short for grains of diameter {dmax}")
    rows = -(-n // nx)
    d = diameters(rng, n, p)
    k = np.arange(n)
    col, row = k % nx, k // nx
    jx = (ax - d) / 2 * rng.uniform(-0.9, 0.9, n)
    jy = (ay - d) / 2 * rng.uniform(-0.9, 0.9, n)
    x = (col + 0.5) * ax + jx
    y = y0 + (row + 0.5) * ay + jy
    pos = np.column_stack([x % L, y])
    return pos, d, y0 + rows * ay


def masses(d: np.ndarray, p: float) -> np.ndarray:
    return units.grain_density(p) * math.pi / 4 * d**2
