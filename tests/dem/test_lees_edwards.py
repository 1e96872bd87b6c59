"""The Lees-Edwards cell (``geometry.walls = "lees-edwards"``): a biperiodic cell sheared by its images.

The image one period ``Ly`` up is shifted along x by the offset ``S_XW`` and moves at ``V = gamma_dot Ly``
(Lees & Edwards 1972; Allen & Tildesley, Computer Simulation of Liquids, sec. 8.2). Checked here: a grain
crossing the boundary (position and velocity), the conserved momentum in the frame of the imposed flow,
the neighbour list against brute force with the LE minimum image after many strain units (fixed height
and pressure control), the homogeneous linear velocity profile of a steady run across the boundary, the
pressure control's steady state, bit-identical continuation from a checkpoint, and reproducibility.
"""

import math

import numpy as np
import pytest

from granrheo.dem import prepare
from granrheo.stats import block_error
from granrheo.dem import step as K
from granrheo.dem.cells import brute_force_contacts_le, le_image, list_pairs
from granrheo.dem import observers as O
from granrheo.dem.observers import observe
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation, build_system
from granrheo.dem.system import Features, System

from .helpers import params

LE_SETS = ["geometry.n=200", "geometry.L=14", "run.strain=6", "run.transient_strain=2", "measure.vtu=false"]


def le_gas(n=200, L=14.0, gamma_dot=0.5, e=0.5, mu=0.4, seed=5, v=0.3, skin=0.15, wall=K.WALL_LE):
    """A loose packing (solid fraction 0.5) in a Lees-Edwards cell sheared at ``gamma_dot``, velocities the
    imposed profile ``gamma_dot y`` plus Gaussian fluctuations with zero mean."""
    rng = np.random.default_rng(seed)
    p = 0.2
    pos, d, H = prepare.loose_block(rng, n, L, p, 0.0)
    prm = params(e=e, mu=mu, L=L, skin=skin)
    s = System(pos, d / 2, prepare.masses(d, p), n, 0, 0, prm, Features(K.VERLET, mu > 0, False, wall, False),
               y_top=H)
    s.sc[K.S_V] = gamma_dot * H
    dv = rng.normal(0.0, v, (n, 2))
    dv -= np.average(dv, axis=0, weights=s.mass[:n])
    s.vel[:n] = dv
    s.vel[:n, 0] += gamma_dot * pos[:, 1]
    s.rebuild()
    s.refresh_forces()
    return s


def comoving_momentum(s):
    """``sum m (v - U(y))`` with ``U = gamma_dot y e_x``: conserved by the Lees-Edwards dynamics (a
    crossing changes ``v_x`` by ``-V`` and ``y`` by ``-Ly``; the forces, images included, cancel pairwise)."""
    n = s.n
    gd = s.sc[K.S_V] / s.sc[K.S_YW]
    m = s.mass[:n]
    return np.array([np.sum(m * (s.vel[:n, 0] - gd * s.pos[:n, 1])), np.sum(m * s.vel[:n, 1])])


def check_lists(s):
    """Contacts against the listed pairs, brute force with the LE minimum image; returns the numbers of
    contacts and of contacts across the y boundary."""
    L, Ly, off = s.prm[K.P_L], s.sc[K.S_YW], s.sc[K.S_XW]
    brute = set(brute_force_contacts_le(s.pos, s.rad, s.n, L, Ly, off, 0.0))
    assert brute <= list_pairs(s.start, s.nbr, s.n), "a contact is missing from the neighbour list"
    across = sum(1 for i, j in brute if abs(s.pos[j, 1] - s.pos[i, 1]) > 0.5 * Ly)
    return np.array([len(brute), across])


@pytest.fixture(scope="module")
def steady(repo_root):
    """A steady Lees-Edwards run under pressure control (n = 200, L = 14, I = 0.1), averaged over 6
    strain units: (simulation, summary)."""
    sim = Simulation(load_scene(repo_root / "dem/lees_edwards.toml", LE_SETS))
    return sim, sim.run()


def le_cell(pos, rad, L, Ly, V, off, mu=0.0):
    """Grains at given positions in a Lees-Edwards cell ``L x Ly`` with image velocity ``V``, offset ``off``."""
    pos = np.asarray(pos, dtype=float)
    rad = np.asarray(rad, dtype=float)
    n = len(rad)
    mass = np.pi * rad**2 * 4 / np.pi  # m = d^2 (any positive masses do)
    s = System(pos, rad, mass, n, 0, 0, params(mu=mu, L=L), Features(K.VERLET, mu > 0, False, K.WALL_LE, False),
               y_top=Ly)
    s.sc[K.S_V] = V
    s.sc[K.S_XW] = off
    s.rebuild()
    return s


def test_crossing_grain_keeps_its_velocity_relative_to_the_flow():
    """Out through the top: back at the bottom at ``x - offset`` with ``v_x - V``; and the reverse."""
    L, Ly, V, off = 10.0, 10.0, 3.0, 3.7
    s = le_cell([(2.0, Ly - 1e-4)], [0.5], L, Ly, V, off)
    dt = s.prm[K.P_DT]
    s.vel[0] = (V + 0.25, 1e-4 / dt + 0.5)  # 0.25 faster than the flow U(Ly) = V at the top
    vy = s.vel[0, 1]
    s.refresh_forces()
    s.advance(1)
    off1 = s.sc[K.S_XW]
    assert off1 == pytest.approx(off + V * dt, abs=1e-12)
    assert s.pos[0, 1] == pytest.approx(Ly - 1e-4 + vy * dt - Ly, abs=1e-12)
    assert 0.0 <= s.pos[0, 1] < 0.01
    assert s.pos[0, 0] == pytest.approx((2.0 + (V + 0.25) * dt - off1) % L, abs=1e-12)
    assert s.vel[0, 0] == pytest.approx(0.25, abs=1e-12)  # 0.25 faster than U(0) = 0
    assert s.vel[0, 1] == vy
    # and back down through the bottom: at x + offset, with v_x + V
    s.vel[0, 1] = -vy
    y = s.pos[0, 1]
    x = s.pos[0, 0]
    s.advance(1)
    off2 = s.sc[K.S_XW]
    assert s.pos[0, 1] == pytest.approx(y - vy * dt + Ly, abs=1e-12)
    assert s.pos[0, 0] == pytest.approx((x + 0.25 * dt + off2) % L, abs=1e-12)
    assert s.vel[0, 0] == pytest.approx(0.25 + V, abs=1e-12)


def test_pair_across_the_boundary_feels_the_image():
    """Two grains touching only through the shifted boundary: equal and opposite forces along the image
    separation; with the top grain moving at V (at rest relative to the bottom one seen through the
    boundary) there is no damping force, and with it at rest the damping acts on the relative V."""
    L, Ly, V, off = 10.0, 10.0, 2.0, 4.0
    s = le_cell([(1.0, 0.3), (1.0 + off + 0.2, Ly - 0.6)], [0.5, 0.5], L, Ly, V, off)
    dx, dy, ky = le_image(s.pos[1, 0] - s.pos[0, 0], s.pos[1, 1] - s.pos[0, 1], L, 1 / L, Ly, 1 / Ly, off)
    assert ky == 1 and dx == pytest.approx(0.2) and dy == pytest.approx(-0.9)
    assert list_pairs(s.start, s.nbr, s.n) == {(0, 1)}
    h = 1.0 - math.hypot(0.2, 0.9)
    nrm = np.array([0.2, -0.9]) / math.hypot(0.2, 0.9)
    s.vel[1, 0] = V
    s.refresh_forces()
    f = s.force[:2].copy()
    assert np.allclose(f[0], -f[1], rtol=0, atol=1e-12)
    assert np.allclose(f[1], s.prm[K.P_KN] * h * nrm, rtol=1e-12)
    s.vel[1, 0] = 0.0  # now j's image moves at -V relative to i: the dashpot sees n . (v_i - v_j') = -V n_x
    s.refresh_forces()
    m01 = 1.0 / (1.0 / s.mass[0] + 1.0 / s.mass[1])
    zeta = s.prm[K.P_ZF] * math.sqrt(m01)
    hdot = nrm[0] * V  # dh/dt = n . (v_i - v_j(image)) = n_x (0 - (0 - V))
    assert np.allclose(s.force[1], (s.prm[K.P_KN] * h + zeta * hdot) * nrm, rtol=1e-12)


def test_comoving_momentum_is_conserved():
    """Over 8 strain units with many crossings; the drift is rounding only (measured ~1e-13 of sum m |v|)."""
    s = le_gas(gamma_dot=0.5)
    p0 = comoving_momentum(s)
    scale = np.sum(s.mass[: s.n] * np.abs(s.vel[: s.n, 0]))
    H = s.sc[K.S_YW]
    crossings = 0
    y_prev = s.pos[: s.n, 1].copy()
    steps = int(8.0 / 0.5 / s.prm[K.P_DT])
    for _ in range(40):
        s.advance(steps // 40)
        crossings += int(np.sum(np.abs(s.pos[: s.n, 1] - y_prev) > 0.5 * H))
        y_prev = s.pos[: s.n, 1].copy()
    assert crossings > 20
    assert np.all(np.abs(comoving_momentum(s) - p0) < 1e-10 * scale)


@pytest.mark.parametrize("skin", [0.15, 0.02])
def test_lists_equal_brute_force_after_many_strain_units(skin):
    """Fixed height, 30 strain units at gamma_dot = 1 (the offset wraps about 30 Ly / L ~ 30 times), checked
    every few steps (skin 0.02) or at irregular intervals of ~100 steps (skin 0.15)."""
    s = le_gas(gamma_dot=1.0, skin=skin, v=0.5, e=0.9)
    L = s.prm[K.P_L]
    checked = np.zeros(2, int)
    dt = s.prm[K.P_DT]
    while s.time < 30.0:
        s.advance(int(30.0 / dt) // 300 + s.steps % 17 if skin > 0.1 else 3 + s.steps % 5)
        checked += check_lists(s)
        if skin < 0.1 and s.time > 2.0:  # every few steps over 2 strain units, then a jump
            s.advance(int(27.0 / dt))
            skin = 1.0
    assert s.ic[K.I_NREB] > 20
    assert checked[0] > 1000 and checked[1] > 20  # contacts checked, of which across the boundary
    # the offset is the imposed one, V t mod L
    assert s.sc[K.S_XW] == pytest.approx((s.sc[K.S_V] * s.time) % L, abs=1e-9 * s.sc[K.S_V] * s.time)


def test_lists_equal_brute_force_under_pressure_control(steady):
    """The height relaxes and the grains are remapped between rebuilds: the dense steady packing."""
    sim, _ = steady
    s = System.from_state(sim.sys.state_arrays())
    assert s.features.wall == K.WALL_LE_P
    H0 = s.sc[K.S_YW]
    moved = 0.0
    checked = np.zeros(2, int)
    for it in range(80):
        s.advance(17 + it % 11)
        moved = max(moved, abs(s.sc[K.S_YW] / H0 - 1.0))
        checked += check_lists(s)
    assert checked[0] > 5000 and checked[1] > 200 and moved > 0.0


def test_homogeneous_linear_velocity_profile(steady):
    """The mean velocity is gamma_dot y over the whole cell and continues through the periodic boundary: the
    slope from the top slab to the bottom slab seen through the boundary (u + V) is the imposed one (no
    kink, as lammps/lammps #4602 reports for some setups).

    Tolerances from the measured scatter: in this 14 d cell averaged over 6 strain units the profile keeps
    slow long-wave deviations (modes of wavelength ~H decaying over several strain units) of rms 1.6-1.7 %
    of V = gamma_dot H (two seeds of the preparation), which the block errors of single slabs (10 blocks,
    0.01-0.02 sqrt(P/m)) understate, and the fitted slope was 1.6 % and 3.3 % off gamma_dot (3 and 4 of its
    block errors); the bounds: rms deviation 3.5 % of V, slopes within 3 errors plus 3 % of gamma_dot.
    """
    sim, summary = steady
    sc = sim.scene
    gd = sc.drive.I * math.sqrt(sc.drive.P)
    H = summary["H_mean"]
    V = gd * H
    assert summary["steady"]
    assert summary["gamma_dot"] == pytest.approx(gd, abs=3 * summary["gamma_dot_err"] + 0.03 * gd)
    prof = np.asarray(sim.samples.prof)
    y0, bw, nb = sim.bins
    k = sim.state.bin_factor  # observation slabs per profile slab
    ns = prof.shape[0]
    c = np.pad(prof, ((0, 0), (0, (-nb) % k), (0, 0))).reshape(ns, -1, k, O.NF).sum(axis=2)
    yc = y0 + (np.arange(c.shape[1]) + 0.5) * bw * k
    ok = (c[:, :, O.F_M].sum(axis=0) > 0) & (yc + 0.5 * bw * k < H)
    y = yc[ok]
    u = c[:, :, O.F_MVX].sum(axis=0)[ok] / c[:, :, O.F_M].sum(axis=0)[ok]
    nbk = 10
    ub = np.array([c[q][:, :, O.F_MVX].sum(axis=0)[ok] / c[q][:, :, O.F_M].sum(axis=0)[ok]
                   for q in np.array_split(np.arange(ns), nbk)])
    err = ub.std(axis=0, ddof=1) / math.sqrt(nbk)
    resid = u - gd * y
    resid -= np.average(resid, weights=1 / err**2)  # the whole flow may move along x (co-moving momentum)
    assert np.sqrt(np.mean(resid**2)) < 0.035 * V
    # across the boundary: the slope between the top slab and the bottom slab's image
    jump = (u[0] + V - u[-1]) / (y[0] + H - y[-1])
    jump_err = math.hypot(err[0], err[-1]) / (y[0] + H - y[-1])
    interior = np.polyfit(y, u, 1)[0]
    assert abs(jump - gd) < 3 * jump_err + 0.03 * gd and abs(jump - interior) < 3 * jump_err + 0.03 * gd


def test_profiles_stop_at_the_cell_height(steady):
    """profiles.npz of the Lees-Edwards cell holds the cell only: whole slabs below its lowest height of
    the averaging (the observation slabs reach above the cell, where only the images' area falls, which
    gave nu ~ 0.8 with no grain centre, u = NaN), and coarse-grained fields where the kernel (2 widths)
    lies inside the cell; every velocity is finite."""
    from granrheo.dem.summary import profile_arrays

    sim, summary = steady
    p = profile_arrays(sim)
    ts = np.asarray(sim.samples.ts["H_raw"])[np.asarray(sim.samples.ts["phase"]) == 2]
    assert p["y"].max() + 0.5 * float(p["bin_width"]) <= ts.min() + 1e-9
    assert p["y"].max() + 1.5 * float(p["bin_width"]) > ts.min()  # the last whole slab is kept
    assert np.all(np.isfinite(p["u"])) and np.all(np.isfinite(p["cg_u"]))
    w = float(p["cg_width"])
    assert p["cg_y"].min() >= 2 * w - 1e-9 and p["cg_y"].max() <= ts.min() - 2 * w + 1e-9


def test_pressure_control_reaches_the_imposed_stress(steady):
    """<sigma_yy> = P in the steady state (the quantity the height control acts on), and the whole cell is
    measured (central region = the cell)."""
    sim, summary = steady
    assert summary["sigma_yy"] == pytest.approx(1.0, abs=3 * summary["sigma_yy_err"] + 0.02)
    ts = sim.samples.ts
    avg = np.asarray(ts["phase"]) == 2
    mean, err, _ = block_error(np.asarray(ts["P_wall"])[avg])  # the step's F_y / L, what the control uses
    assert mean == pytest.approx(1.0, abs=3 * err + 0.02)
    ya, yb = summary["central_region"]
    assert ya == 0.0 and yb == pytest.approx(summary["H_mean"], rel=0.01)
    assert summary["P_wall"] == pytest.approx(mean, rel=1e-12) and summary["H_relative_fluctuation"] < 0.01
    assert 0.05 < summary["mu_eff"] < 1.0 and 0.6 < summary["nu"] < 0.85
    # the gain is MODEL.md's g_p, and the explicit step of the affine mode is monotone with it
    s = sim.sys
    g = s.prm[K.P_GP]
    assert g == pytest.approx(sim.scene.drive.gp * math.sqrt(sim.scene.kn), rel=1e-15)
    stiffness = s.sc[K.S_KSUM] / s.sc[K.S_NSUM]
    assert 0.0 < s.prm[K.P_DT] * stiffness / g < 0.5


def _same(a, b) -> bool:
    """Bit for bit equal (NaN where NaN: the cell has no wall shear force, ``S_FXT`` is NaN)."""
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def test_resume_from_checkpoint_is_bit_identical(steady, tmp_path):
    sim, _ = steady
    a = System.from_state(sim.sys.state_arrays())
    b = System.from_state(a.state_arrays())
    a.advance(3000)
    b.advance(1111)
    b = System.from_state(b.state_arrays())  # a checkpoint in between
    b.advance(1889)
    for k, v in a.state_arrays().items():
        assert _same(v, b.state_arrays()[k]), k
    # and the whole run: continue one from its checkpoint file
    sc = sim.scene
    out = tmp_path / "run"
    r1 = Simulation(sc, out)
    r1.run_until("transient")
    for _ in range(5):
        r1.step()
    r1.checkpoint()
    r2 = Simulation.resume(out)
    for _ in range(7):
        r1.step()
        r2.step()
    for k, v in r1.sys.state_arrays().items():
        assert _same(v, r2.sys.state_arrays()[k]), k
    assert r1.samples.ts.keys() == r2.samples.ts.keys()
    for k in r1.samples.ts:
        assert _same(np.asarray(r1.samples.ts[k]), np.asarray(r2.samples.ts[k])), k


def test_reproducible_with_a_seed(repo_root):
    sc = load_scene(repo_root / "dem/lees_edwards.toml", LE_SETS)
    a, b = build_system(sc), build_system(sc)
    other = build_system(load_scene(repo_root / "dem/lees_edwards.toml", LE_SETS + ["run.seed=2"]))
    for s in (a, b, other):
        s.advance(2000)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    assert not np.array_equal(a.pos, other.pos)


def test_observer_counts_every_grain_and_contact_once(steady):
    """Over the whole cell the area is the grains' area and the contact stress the full virial, also for
    grains and contacts across the boundary (the dense steady packing)."""
    s = steady[0].sys
    H, L = s.sc[K.S_YW], s.prm[K.P_L]
    nbin = 10
    prof, cen, fab = observe(s, 0.0, H / nbin, nbin, 0.0, H, np.zeros(nbin), np.zeros(nbin), 18)
    area = np.sum(np.pi * s.rad[: s.n] ** 2)
    assert cen[O.C_AREA] == pytest.approx(area, rel=1e-12)
    assert prof[:, O.F_AREA].sum() == pytest.approx(area, rel=1e-12)
    # a branch vector across the boundary is counted whole: the slabs' contact stress adds up to the cell's
    crossing = [1 for i, j in brute_force_contacts_le(s.pos, s.rad, s.n, L, H, s.sc[K.S_XW], 0.0)
                if abs(s.pos[j, 1] - s.pos[i, 1]) > 0.5 * H]
    assert len(crossing) > 0
    for fp, fc in ((O.F_CXX, O.C_CXX), (O.F_CYY, O.C_CYY), (O.F_CXY, O.C_CXY)):
        assert prof[:, fp].sum() == pytest.approx(cen[fc], rel=1e-9)
    assert cen[O.C_CYY] > 0


def test_the_two_force_loops_agree_across_the_boundary(steady):
    """The blocked force loop (n >= step.FLAT_MIN) and the loop over owners give the same forces, torques,
    histories and stress sums in the Lees-Edwards cell (its test cells are smaller than FLAT_MIN, so only this
    test runs the blocked loop with images), to rounding."""
    from numba import njit

    s = System.from_state(steady[0].sys.state_arrays())
    p = s.prm
    le = (s.sc[K.S_YW], 1.0 / s.sc[K.S_YW], s.sc[K.S_XW], s.sc[K.S_V])
    w = np.empty(K.N_ROWS * K.BLOCK)

    @njit
    def forces(block, pos, vp, wp, rad, zeta_k, start, nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L, le,
               n):
        if block:
            ky, cy, h, _ = K._block_forces_cell(True, False, K.WALL_LE_P, False, 0, n, pos, vp, wp, rad, zeta_k,
                                                start, nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L,
                                                1.0 / L, le, n, 0, ck, force)
            return ky, cy, h
        return K._owner_loop_forces_cell(True, False, K.WALL_LE_P, False, 0, n, pos, vp, wp, rad, zeta_k, start, nbr,
                                         delta, force, torque, kn, kt, mu, dt, L, 1.0 / L, le, n, 0, ck, force)[:3]

    out = []
    for block in (True, False):
        delta, force, torque = s.delta.copy(), np.zeros_like(s.force), np.zeros_like(s.torque)
        sums = forces(block, s.pos, s.vp, s.wp, s.rad, s.zeta_k, s.start, s.nbr, s.own, s.ck, w, delta, force, torque,
                      p[K.P_KN], p[K.P_KT], p[K.P_MU], p[K.P_DT], p[K.P_L], le, s.n)
        out.append((force, torque, delta, np.array(sums)))
    (f1, t1, d1, w1), (f2, t2, d2, w2) = out
    scale = np.abs(f1).max()
    assert scale > 0 and np.count_nonzero(d1) > 50 and w1[0] > 0 and w1[1] > 0
    np.testing.assert_allclose(f1, f2, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(t1, t2, rtol=0, atol=1e-12 * np.abs(t1).max())
    np.testing.assert_allclose(d1, d2, rtol=0, atol=1e-12 * np.abs(d1).max())  # the overlap's rounding
    np.testing.assert_array_equal(d1 == 0, d2 == 0)
    np.testing.assert_allclose(w1, w2, rtol=1e-12)
    assert abs(f1[: s.n].sum(axis=0)).max() < 1e-10 * scale  # Newton's third law, images included


def test_two_threads_follow_one_thread(steady):
    """``run.threads = 2`` (the threaded force loop and Verlet sweeps) with the Lees-Edwards images: the same
    trajectory as one thread to rounding over 200 steps, and a list that misses no contact."""
    a = System.from_state(steady[0].sys.state_arrays())
    b = a.variant(threads=2)
    a.advance(200)
    b.advance(200)
    assert np.abs(a.pos - b.pos).max() < 1e-9 and np.abs(a.vel - b.vel).max() < 1e-9
    assert check_lists(b)[1] > 0


@pytest.mark.parametrize("sets, key", [
    (["geometry.gravity=1"], "geometry.gravity"),
    (["run.integrator=gear"], "run.integrator"),
    (["drive.I_control=central"], "drive.I_control"),
    (["drive.I=0"], "drive.I"),
    (["geometry.n=40", "geometry.L=14"], "geometry"),
    (["geometry.nu=0.8"], "drive.pressure_control"),
])
def test_bad_lees_edwards_scenes_are_refused(repo_root, sets, key):
    from granrheo.config import ConfigError

    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_scene(repo_root / "dem/lees_edwards.toml", sets)


def test_constant_volume_at_a_given_solid_fraction(repo_root):
    """``drive.pressure_control = false`` with ``geometry.nu``: the height is brought to the solid fraction
    and held, gamma_dot stays the imposed one, and the stress is what the flow gives (P(nu, gamma_dot))."""
    sets = LE_SETS + ["drive.pressure_control=false", "geometry.nu=0.77", "run.strain=2",
                      "run.max_transient_strain=4"]
    sim = Simulation(load_scene(repo_root / "dem/lees_edwards.toml", sets))
    summary = sim.run()
    assert sim.sys.features.wall == K.WALL_LE
    assert summary["nu"] == pytest.approx(0.77, rel=1e-9)  # the whole cell, exact disk areas
    assert summary["H_relative_fluctuation"] < 1e-12  # held (HSUM averages round)
    gd = sim.scene.drive.I * math.sqrt(sim.scene.drive.P)
    assert sim.sys.sc[K.S_V] / sim.sys.sc[K.S_YW] == pytest.approx(gd, rel=1e-12)
    # below the steady solid fraction at I = 0.1 under P (0.782): a lower stress than P
    assert 0.0 < summary["sigma_yy"] < 1.0
