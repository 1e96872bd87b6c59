"""The observers measure the stress of the forces the step applied, with and without clipping.

``granrheo.dem.observers.sample`` evaluates the step's contact law (``granrheo.dem.contact.pair_law``)
on the stored state. On a sheared packing (e = 0.1: many separating contacts whose viscous force is
attractive, clipped at zero with ``material.clip_attractive``) the tests compare the measured contact
stress ``sum l (x) F`` with the stress of the forces left in the step's force arrays by its last
step (``System.force``, ``System.torque``):

* directly, for the components with a branch along y: y is not periodic, so
  ``sum_pairs (y_j - y_i) F_ij = sum_grains y_g F_g`` (``F_ij`` on j, ``-F_ij`` on i; wall grains
  included);
* in full (all four components, fabric, ``sum |l| N``), through per-pair forces recomputed here in
  numpy from MODEL.md's law; their sums over each grain equal the step's force and torque arrays.

Tolerances: the step rounds with fused multiply-adds (``_jit.FASTMATH``), the observers and numpy
without. The overlap ``h = R_i + R_j - |l|`` loses about four digits to cancellation (``h ~ 1e-4 d``),
so a normal force carries an absolute rounding of about ``k_n * 1e-16 d = 1e-12 P d``. Measured (0.1.0,
2026-12-17) on these snapshots: largest difference 9e-14 (grain forces, relative to the largest force) and 4e-14
(contact sums, relative to the sum of the absolute terms); the tolerances are 1e-10 and 1e-12. The
law with the other clipping setting changes the contact sums by up to 2e-2 (no clipping in the
step) and 6e-2 (clipping) relative, the whole-cell pressure of the clipped states by 1.5 to 4 %.
"""

import copy

import numpy as np
import pytest

from granrheo.dem import observers as O
from granrheo.dem import step as K
from granrheo.dem.system import System

from .helpers import prepared

FORCE_RTOL = 1e-10
SUM_RTOL = 1e-12


SNAPSHOTS = 4


@pytest.fixture(scope="module", params=[False, True], ids=["no-clip", "clip"])
def sheared(request, repo_root):
    """Copies of a packing sheared at I = 0.3 (e = 0.1, mu = 0.4), taken every 301 steps after 1500 steps
    of shear following its preparation; each holds the force arrays of its last step."""
    clip = request.param
    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=12", "geometry.n=120", "drive.I=0.3", "measure.exclude=1",
                  f"material.clip_attractive={'true' if clip else 'false'}"])
    assert s.features.clip == clip
    s.sc[K.S_V] = 0.3 * s.y_top  # V = I H (gamma_dot d / sqrt(P/m) = 0.3)
    s.advance(1500)
    out = []
    for _ in range(SNAPSHOTS):
        s.advance(301)
        out.append(copy.deepcopy(s))
    return out


def _sample(s, vel, omega, clip):
    """Contact sums of the whole cell (one slab holding every grain), evaluated with ``vel``, ``omega``."""
    nb = 4
    bw = (s.pos[:, 1].max() + 4.0) / nb
    prof, cen, fab = O.empty_buffers(nb, 8)
    p = s.prm
    O.sample(s.pos, vel, omega, s.rad, s.mass, s.inv_m, s.start, s.nbr, s.delta, s.n, s.N, p[K.P_L],
             p[K.P_KN], p[K.P_KT], p[K.P_ZF], p[K.P_MU], s.features.friction, -2.0, bw, nb, -1e9, 1e9,
             np.zeros(nb), np.zeros(nb), 8, prof, cen, fab, clip)
    return prof, cen, fab


def _pair_forces(s, clip):
    """Per touching pair: owner, partner, branch ``l``, unit normal, ``N`` and ``T`` of MODEL.md's law at
    the velocities of the last force evaluation (``vp``, ``wp``) and the history the step left."""
    p = s.prm
    k = np.arange(s.npairs)
    i, j = s.own[k], s.nbr[k]
    L = p[K.P_L]
    lx = s.pos[j, 0] - s.pos[i, 0]
    lx -= L * np.round(lx / L)
    ly = s.pos[j, 1] - s.pos[i, 1]
    dist = np.hypot(lx, ly)
    touch = dist < s.rad[i] + s.rad[j]
    k, i, j, lx, ly, dist = k[touch], i[touch], j[touch], lx[touch], ly[touch], dist[touch]
    nx, ny = lx / dist, ly / dist
    h = s.rad[i] + s.rad[j] - dist
    hdot = nx * (s.vp[i, 0] - s.vp[j, 0]) + ny * (s.vp[i, 1] - s.vp[j, 1])
    N = p[K.P_KN] * h + s.zeta_k[k] * hdot
    if clip:
        N = np.maximum(N, 0.0)
    T = p[K.P_KT] * s.delta[k]
    return i, j, lx, ly, nx, ny, N, T


def _grain_sums(s, i, j, fx, fy, T):
    force = np.zeros((s.N, 2))
    torque = np.zeros(s.N)
    for a, f in enumerate((fx, fy)):
        np.add.at(force[:, a], j, f)
        np.add.at(force[:, a], i, -f)
    np.add.at(torque, i, -s.rad[i] * T)
    np.add.at(torque, j, -s.rad[j] * T)
    return force, torque


def _close(a, b, rtol, scale):
    return np.all(np.abs(np.asarray(a) - np.asarray(b)) <= rtol * scale)


def test_the_states_have_clipped_contacts(sheared):
    """The test states are not trivial: contacts open with an attractive viscous force, many slide."""
    counts = np.array([[len(N), np.count_nonzero(N < 0.0), np.count_nonzero(T)]
                       for *_, N, T in (_pair_forces(s, False) for s in sheared)]).sum(axis=0)
    assert counts[0] > 100 and counts[1] > 10 and counts[2] > 100, counts  # measured: 242, 23, 242 and 156, 29, 156


def test_stress_of_the_y_branches_equals_the_virial_of_the_applied_forces(sheared):
    """``Sigma_yy A`` and ``Sigma_yx A`` measured with the step's velocities equal
    ``sum_g y_g F_g`` of the step's own force arrays, no reference implementation involved. The other
    setting of the clipping is far outside the tolerance (in at least one snapshot)."""
    other_error = 0.0
    for s in sheared:
        y = s.pos[:, 1]
        _, cen, _ = _sample(s, s.vp, s.wp, s.features.clip)
        _, other, _ = _sample(s, s.vp, s.wp, not s.features.clip)
        for c, a in ((O.C_CYY, 1), (O.C_CYX, 0)):
            virial = np.sum(y * s.force[:, a])
            scale = np.sum(np.abs(y * s.force[:, a]))
            assert _close(cen[c], virial, SUM_RTOL, scale), c
            other_error = max(other_error, abs(other[c] - virial) / scale)
    assert other_error > 1e3 * SUM_RTOL


def test_full_stress_and_fabric_equal_those_of_the_applied_pair_forces(sheared):
    """All contact sums of the observers equal those of the per-pair forces, and these are the forces the
    step applied (their sums over each grain are its force and torque arrays)."""
    for s in sheared:
        clip = s.features.clip
        i, j, lx, ly, nx, ny, N, T = _pair_forces(s, clip)
        fx = N * nx - T * ny
        fy = N * ny + T * nx
        force, torque = _grain_sums(s, i, j, fx, fy, T)
        assert _close(force, s.force, FORCE_RTOL, np.abs(s.force).max())
        assert _close(torque, s.torque, FORCE_RTOL, np.abs(s.torque).max())
        prof, cen, fab = _sample(s, s.vp, s.wp, clip)
        for c, terms in ((O.C_CXX, lx * fx), (O.C_CYY, ly * fy), (O.C_CXY, lx * fy), (O.C_CYX, ly * fx),
                         (O.C_LN, np.hypot(lx, ly) * N)):
            assert _close(cen[c], terms.sum(), SUM_RTOL, np.abs(terms).sum()), c
        for f, c in ((O.F_CXX, O.C_CXX), (O.F_CYY, O.C_CYY)):  # the slabs share the branches out exactly
            assert _close(prof[:, f].sum(), cen[c], SUM_RTOL, abs(cen[c]))
        assert fab[:, 0].sum() == len(N)
        assert _close(fab[:, 1].sum(), N.sum(), SUM_RTOL, np.abs(N).sum())
        assert _close(fab[:, 2].sum(), T.sum(), SUM_RTOL, np.abs(T).sum())
        P = 0.5 * (cen[O.C_CXX] + cen[O.C_CYY])
        S = -0.5 * (cen[O.C_CXY] + cen[O.C_CYX])
        assert P > 0 and S > 0  # compressed, and sheared in the sense of the top wall


def test_observe_measures_the_step_kernel_forces_of_the_sampled_state(sheared):
    """``observe`` (the run's entry point: synchronised velocities, the scene's switches) measures the
    forces that the step's force kernel gives for the state it samples (``System.refresh_forces``:
    ``vp = vel``, ``wp = omega``, history advanced by the kernel)."""
    for snap in sheared:
        s = System.from_state(snap.state_arrays())
        s.refresh_forces()
        prof, cen, fab = O.observe(s, -2.0, 1.0, 30, -1e9, 1e9, np.zeros(30), np.zeros(30), 8)
        y = s.pos[:, 1]
        for c, a in ((O.C_CYY, 1), (O.C_CYX, 0)):
            assert _close(cen[c], np.sum(y * s.force[:, a]), SUM_RTOL, np.sum(np.abs(y * s.force[:, a])))
        _, ref, _ = _sample(s, s.vel, s.omega, s.features.clip)
        np.testing.assert_array_equal(cen, ref)


def test_sliding_contacts_are_those_at_the_coulomb_cap(sheared):
    """``Z_sliding`` counts the contacts whose history the step held at ``mu N_e / k_t``."""
    sliding = 0
    for s in sheared:
        i, j, lx, ly, nx, ny, N, T = _pair_forces(s, s.features.clip)
        h = s.rad[i] + s.rad[j] - np.hypot(lx, ly)
        at_cap = np.abs(T) >= s.prm[K.P_MU] * s.prm[K.P_KN] * h * (1.0 - 1e-9)
        _, cen, _ = _sample(s, s.vp, s.wp, s.features.clip)
        flowing = (i < s.n).astype(float) + (j < s.n)
        assert cen[O.C_ZS] == np.sum(flowing * at_cap)
        assert cen[O.C_Z] == flowing.sum()
        sliding += np.count_nonzero(at_cap)
        assert np.count_nonzero(at_cap) < len(T)
    assert sliding > 20
