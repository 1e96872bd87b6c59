"""Renumbering the grains along the flow (``System.reorder``, large systems: ``system.REORDER_MIN``).

The renumbering is a relabelling: the same contacts, the same forces (up to the order of the force
sums), the same trajectory to rounding, grain identities kept in ``System.ids``; and a run that
renumbers on its schedule is bit-identical across chunkings and after a resume from its checkpoint
arrays.
"""

import numpy as np
import pytest

from granrheo.dem import step as K
from granrheo.dem import system as S
from granrheo.dem.cells import brute_force_contacts

from .helpers import prepared


@pytest.fixture(scope="module")
def sheared_state(repo_root):
    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=20", "geometry.n=400", "drive.I=0.1", "measure.exclude=1"])
    s.advance(1000)
    return s


def _touching(s):
    """The touching pairs as sets of grain identities (``ids``)."""
    pairs = brute_force_contacts(s.pos, s.rad, s.n, s.N, s.prm[K.P_L], 0.0)
    return {frozenset((int(s.ids[i]), int(s.ids[j]))) for i, j in pairs}


def test_reorder_is_a_relabelling(sheared_state):
    a, b = sheared_state.variant(), sheared_state.variant()
    b.reorder()
    assert not np.array_equal(b.ids[:b.n], np.arange(b.n)), "the sheared order is not already banded"
    assert sorted(b.ids) == list(range(b.N))
    back = np.argsort(b.ids)  # b's index of each identity
    np.testing.assert_array_equal(b.pos[back], a.pos)
    assert _touching(a) == _touching(b)
    # bands: the y band of consecutive grains never decreases, x increases within a band
    cut = 2.0 * b.rad.max() + b.prm[K.P_SKIN]
    band = np.floor((b.pos[:b.n, 1] - b.pos[:b.n, 1].min()) / cut)
    assert np.all(np.diff(band) >= 0)
    same = np.diff(band) == 0
    assert np.all(np.diff(b.pos[:b.n, 0])[same] >= 0)
    # the forces of the same state, and the tangential history carried with its pairs
    a.refresh_forces()
    b.refresh_forces()
    scale = np.abs(a.force[:a.n]).max()
    np.testing.assert_allclose(b.force[back], a.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(b.torque[back], a.torque, rtol=0, atol=1e-12 * scale)


def test_reordered_trajectory_follows_the_plain_one(sheared_state):
    """200 steps: the rounding differences of the force sums grow in the dense packing (measured: 9e-14 d in
    positions and 3e-13 in velocities after 200 steps, 1e-12 and 9e-12 after 800), far below any physical
    difference; the bounds are 1e-11 and 1e-10, about 100x the measured differences."""
    a, b = sheared_state.variant(), sheared_state.variant()
    b.reorder()
    a.advance(200)
    b.advance(200)
    back = np.argsort(b.ids)
    np.testing.assert_allclose(b.pos[back], a.pos, rtol=0, atol=1e-11)
    np.testing.assert_allclose(b.vel[back], a.vel, rtol=0, atol=1e-10)


def test_scheduled_reorder_is_chunking_and_resume_independent(sheared_state, monkeypatch):
    monkeypatch.setattr(S, "REORDER_MIN", 100)
    monkeypatch.setattr(S, "REORDER_EVERY", 64)
    one = sheared_state.variant()
    step0 = one.steps
    one.advance(300)
    assert not np.array_equal(one.ids, sheared_state.ids), "no renumbering happened"
    parts = sheared_state.variant()
    parts.advance(70)
    parts.advance(121)
    resumed = S.System.from_state(parts.state_arrays())
    resumed.advance(step0 + 300 - resumed.steps)
    for name in ("pos", "vel", "omega", "ids"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(one, name))
    np.testing.assert_array_equal(resumed.delta[:resumed.npairs], one.delta[:one.npairs])
