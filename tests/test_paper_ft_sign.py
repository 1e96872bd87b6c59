"""f_T in the seed paper's convention from any summary (benchmarks/paper.py, docs/paper.md section l).

The fabric sums of the observers hold ``t = F . t_ij`` (``F`` the force of i on j, ``t_ij`` the contact
normal turned by +90 degrees), and a positive ``t`` turns both grains clockwise: the paper's ``T`` is
``-t`` (granrheo.dem.summary.fabric_distributions). A distribution with ``t = -a N cos 2phi`` in every bin
and a uniform normal force is ``zeta_T / zeta_N = a cos 2phi`` exactly at the bin centres, so its f_T is
``a`` to rounding; a summary written with the opposite sign of ``f_T`` must give the same value.
"""

import math

import numpy as np
import pytest

from granrheo.dem.summary import fabric_parts


def _fabric(a: float, nphi: int = 18) -> np.ndarray:
    phi = (np.arange(nphi) + 0.5) * math.pi / nphi
    count = np.full(nphi, 100.0)
    sN = np.full(nphi, 250.0)
    return np.stack([count, sN, -a * sN * np.cos(2 * phi)], axis=1)


@pytest.mark.parametrize("a", [0.07, -0.03])
def test_f_T_in_the_paper_sign_whatever_the_summary_convention(paper, a):
    muN, muT, fT = fabric_parts(_fabric(a))
    assert fT == pytest.approx(a, rel=1e-12)
    assert math.copysign(1.0, muT) == math.copysign(1.0, a)   # tangential forces with f_T > 0 resist the shear
    present = {"f_T": fT, "mu_eff_tangential_part": muT}
    opposite = {"f_T": -fT, "mu_eff_tangential_part": muT}   # T = +F.t: the same sums, f_T turned round
    assert paper.f_T_paper(present) == pytest.approx(a, rel=1e-12)
    assert paper.f_T_paper(opposite) == pytest.approx(a, rel=1e-12)


def test_f_T_without_tangential_part_or_friction(paper):
    assert paper.f_T_paper({"f_T": 0.05}) == 0.05              # nothing to check it against: as it is
    assert paper.f_T_paper({"f_T": 0.0, "mu_eff_tangential_part": -0.0}) == 0.0   # frictionless grains
    assert math.isnan(paper.f_T_paper({"f_T": None}))
