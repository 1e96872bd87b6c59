"""The order parameter of benchmarks/paper.py (docs/paper.md, monodisperse packing).

|psi_6| is 1 on a triangular lattice (six neighbours 60 degrees apart) and 0 on a square lattice (four
neighbours at 90 degrees: exp(6 i 90 deg) alternates in sign); both are exact, to rounding.
"""

import math

import numpy as np
import pytest


def _point(tmp_path, pos, L):
    np.savez(tmp_path / "checkpoint.npz", sys_pos=pos, sys_rad=np.full(len(pos), 0.5))
    return {"run_dir": str(tmp_path), "n": len(pos), "L": L, "central_region": [2.0, 8.0]}


def test_psi6_is_one_on_a_triangular_lattice(paper, tmp_path):
    nx, ny = 12, 12
    L = float(nx)
    pos = np.array([[i + 0.5 * (j % 2), j * math.sqrt(3) / 2] for j in range(ny) for i in range(nx)])
    o = paper.psi6(_point(tmp_path, pos, L))
    assert o["psi6_central"] == pytest.approx(1.0, abs=1e-9)
    assert o["psi6_central_fraction_above_0.8"] == 1.0


def test_psi6_vanishes_on_a_square_lattice(paper, tmp_path):
    nx, ny = 12, 12
    pos = np.array([[i, j] for j in range(ny) for i in range(nx)], dtype=float)
    o = paper.psi6(_point(tmp_path, pos, float(nx)))
    assert o["psi6_central"] == pytest.approx(0.0, abs=1e-9)

