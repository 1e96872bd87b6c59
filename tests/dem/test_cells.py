"""The neighbour list never misses a contact: compared with brute force along sheared runs.

The skin criterion is applied in the flow's frame (``granrheo.dem.step._list_expired``): only the
displacements relative to the velocity profile of the last build use up the skin. The tests check it
against brute force at every few steps with the default skin and with a skin of 0.02 d, in plane shear
and on an inclined plane (free surface, no top wall), and that it rebuilds less often than the plain
``max |d| > skin / 2`` rule would for the top wall alone.
"""

import math

import numpy as np
import pytest

from granrheo.dem import step as K
from granrheo.dem.cells import brute_force_contacts, list_pairs
from granrheo.dem.observers import contact_pairs

from .helpers import prepared


@pytest.mark.parametrize("skin", [0.15, 0.02])
def test_list_equals_brute_force_over_a_sheared_run(repo_root, skin):
    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=12", "geometry.n=120", "drive.I=0.3", "measure.exclude=1", f"run.skin={skin}"])
    L = s.prm[K.P_L]
    checked = 0
    step0, reb0 = int(s.ic[K.I_STEP]), int(s.ic[K.I_NREB])
    for it in range(30):
        s.advance(37 if skin > 0.1 else 1 + it % 5)  # not a multiple of the rebuild interval
        contacts = set(map(tuple, contact_pairs(s.pos, s.rad, s.start, s.nbr, s.n, L)))
        brute = set(brute_force_contacts(s.pos, s.rad, s.n, s.N, L, 0.0))
        assert contacts == brute
        # every pair within the skin at the last rebuild is in the list
        assert brute <= list_pairs(s.start, s.nbr, s.n)
        checked += len(brute)
    assert checked > 1000
    assert s.ic[K.I_NREB] > 3
    if skin > 0.1:
        # the plain rule would rebuild whenever the top wall has moved skin / 2
        plain = (s.ic[K.I_STEP] - step0) * s.sc[K.S_V] * s.prm[K.P_DT] / (0.5 * skin)
        assert s.ic[K.I_NREB] - reb0 < 0.5 * plain


def test_list_equals_brute_force_on_an_incline(repo_root):
    """Free surface, gravity, a Bagnold-like profile, no top wall: the frame's profile is not linear."""
    s = prepared(repo_root, "dem/inclined_plane.toml", ["geometry.n=120", "geometry.L=12", "run.skin=0.02"])
    L = s.prm[K.P_L]
    s.advance(3000)
    checked = 0
    reb0 = int(s.ic[K.I_NREB])
    for it in range(200):
        s.advance(1 + it % 4)
        brute = set(brute_force_contacts(s.pos, s.rad, s.n, s.N, L, 0.0))
        assert brute <= list_pairs(s.start, s.nbr, s.n)
        checked += len(brute)
    assert checked > 5000 and s.ic[K.I_NREB] > reb0
    assert s.sc[K.S_GROW] > 0.0 and math.isfinite(s.sc[K.S_GROW])  # the profile is in use


def test_periodic_wrap():
    from .helpers import params
    from granrheo.dem.system import Features, System

    L = 10.0
    prm = params(L=L, e=1.0)
    pos = np.array([[0.2, 5.0], [L - 0.75, 5.0]])  # in contact through the periodic boundary
    s = System(pos, np.array([0.5, 0.5]), np.ones(2), 2, 0, 0, prm,
               Features(K.VERLET, False, False, K.WALL_NONE, False))
    assert s.force[0, 0] > 0 and s.force[1, 0] < 0  # pushed apart across x = 0
    s.vel[0, 0] = -1.0
    s.advance(2000)
    assert np.all((s.pos[:, 0] >= 0) & (s.pos[:, 0] < L))


def test_the_two_force_loops_agree(repo_root):
    """The blocked, vectorised force loop (``step._block_forces_cell``, large systems) and the loop over owners
    (small ones) give the same forces, torques, tangential histories and wall sums on a dense sheared
    packing, to rounding: the law is the same formula per pair, the sums are taken in another order."""
    from numba import njit

    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=12", "geometry.n=120", "drive.I=0.1", "measure.exclude=1"])
    s.advance(500)
    p = s.prm
    w = np.empty(K.N_ROWS * K.BLOCK)

    @njit
    def forces(block, pos, vp, wp, rad, zeta_k, start, nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L,
               n, top0):
        if block:
            ky, cy, h, _ = K._block_forces(True, False, False, 0, n, pos, vp, wp, rad, zeta_k, start, nbr, own, ck,
                                           w, delta, force, torque, kn, kt, mu, dt, L, 1.0 / L, top0, 0, ck, force)
            return ky, cy, h
        return K._owner_loop_forces(True, False, 0, n, pos, vp, wp, rad, zeta_k, start, nbr, delta, force,
                                    torque, kn, kt, mu, dt, L, 1.0 / L, top0)[:3]

    out = []
    for block in (True, False):
        delta, force, torque = s.delta.copy(), np.zeros_like(s.force), np.zeros_like(s.torque)
        sums = forces(block, s.pos, s.vp, s.wp, s.rad, s.zeta_k, s.start, s.nbr, s.own, s.ck, w, delta, force,
                      torque, p[K.P_KN], p[K.P_KT], p[K.P_MU], p[K.P_DT], p[K.P_L], s.n, s.n + s.nb)
        out.append((force, torque, delta, np.array(sums)))
    (f1, t1, d1, w1), (f2, t2, d2, w2) = out
    scale = np.abs(f1).max()
    assert scale > 0 and np.abs(t1).max() > 0 and np.count_nonzero(d1) > 50
    assert s.npairs > 2 * K.BLOCK  # more than one block
    np.testing.assert_allclose(f1, f2, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(t1, t2, rtol=0, atol=1e-12 * np.abs(t1).max())
    # the same formula per pair; the overlap rounds as |l| does (fused or not), the history with it
    np.testing.assert_allclose(d1, d2, rtol=0, atol=1e-12 * np.abs(d1).max())
    np.testing.assert_array_equal(d1 == 0, d2 == 0)
    np.testing.assert_allclose(w1, w2, rtol=1e-12)


def test_min_image_and_into_box():
    """The one periodic wrap: ``min_image`` is congruent to ``dx`` modulo L and in ``[-L/2, L/2]``;
    ``into_box`` is congruent to ``x`` and in ``[0, L)``."""
    from numba import njit

    from granrheo.dem.cells import into_box, min_image

    @njit
    def wrap(a, L):
        out = np.empty((a.size, 2))
        for q in range(a.size):
            out[q, 0] = min_image(a[q], L, 1.0 / L)
            out[q, 1] = into_box(a[q], L, 1.0 / L)
        return out

    L = 12.5
    a = np.random.default_rng(0).uniform(-3 * L, 3 * L, 1000)
    w = wrap(a, L)
    assert np.all(np.abs(w[:, 0]) <= 0.5 * L) and np.all((w[:, 1] >= 0) & (w[:, 1] < L))
    for c in (0, 1):
        k = (a - w[:, c]) / L
        np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)
