"""benchmarks/engine_tile.py: copies of a steady cell side by side are the same state in a wider cell."""

import sys
from pathlib import Path

import numpy as np

from granrheo.dem import step as K
from granrheo.dem.cells import brute_force_contacts, list_pairs

from .helpers import prepared

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from engine_tile import tile  # noqa: E402


def test_tiled_cell_has_the_forces_of_its_copies(repo_root):
    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=20", "geometry.n=300", "drive.I=0.1", "measure.exclude=1"])
    s.advance(500)
    k = 3
    t = tile(s, k)
    assert (t.n, t.nb, t.nt) == (k * s.n, k * s.nb, k * s.nt)
    # every touching pair is listed, with the pairs across each copy's period joined to the next copy
    listed = {tuple(sorted(p)) for p in list_pairs(t.start, t.nbr, t.n)}
    touching = {tuple(sorted(p)) for p in brute_force_contacts(t.pos, t.rad, t.n, t.N, t.prm[K.P_L], 0.0)}
    assert touching and touching <= listed
    s.refresh_forces()
    t.refresh_forces()
    # a copy's positions are shifted by r L: their separations round differently, by a few ulp of k L,
    # which changes an elastic force by k_n times that (measured: up to 9e-11 here, k_n = 1e4)
    atol = 16 * np.finfo(float).eps * t.prm[K.P_L] * t.prm[K.P_KN]
    for r in range(k):  # the flowing grains of copy r are t's [r n, (r + 1) n)
        np.testing.assert_allclose(t.force[r * s.n:(r + 1) * s.n], s.force[:s.n], rtol=0, atol=atol)
        np.testing.assert_allclose(t.torque[r * s.n:(r + 1) * s.n], s.torque[:s.n], rtol=0, atol=atol)
