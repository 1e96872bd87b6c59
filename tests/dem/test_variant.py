"""The LAMMPS-compatible variant of the contact law and of the top wall (docs/lammps.md):
``material.coulomb_normal = "total"`` caps the tangential force at ``mu |N|`` (LAMMPS ``pair granular``),
``drive.wall = "inertial"`` moves the top wall as a rigid body of mass M pushed by ``P L``; each is a
compile-time switch (``Features.coulomb_total``, ``WALL_INERTIAL``), and the defaults compile as before."""

import math

import numpy as np
import pytest

from granrheo.dem import step as K
from granrheo.dem.scene import load_scene
from granrheo.dem.system import Features, System
from granrheo.dem.variant import features_of, parameters

from .helpers import params


#: the default plane-shear kernel and the LAMMPS variant's (the tests share them: one compilation each)
DEFAULT = Features(K.VERLET, True, False, K.WALL_PRESSURE, False)
VARIANT = Features(K.VERLET, True, False, K.WALL_INERTIAL, False, coulomb_total=True)


def cell(features, pos0, vel0, L=10.0, M=7.0, y_top=30.0):
    """One flowing grain at ``pos0`` with velocity ``vel0`` over a fixed wall grain at the origin of a cell of
    length ``L``, a row of top-wall grains at ``y_top`` (the inertial wall's mass ``M``)."""
    prm = params(kn=1e4, e=0.3, mu=0.3, frac=0.02, L=L)
    if features.wall == K.WALL_INERTIAL:
        prm[K.P_MW] = M
    nt = int(L)
    pos = np.vstack([[pos0], [[0.0, 0.0]], [[0.5 + q, y_top] for q in range(nt)]])
    s = System(pos, np.full(len(pos), 0.5), np.ones(len(pos)), 1, 1, nt, prm, features, y_top=y_top)
    s.vel[0] = vel0
    s.vp[:] = s.vel
    return s


def impact_on_wall_grain(features, steps):
    """A grain thrown obliquely onto a fixed wall grain (vx = 1, vy = -0.5), ``steps`` steps after touching:
    ``(|T|, N_e, N)`` of the contact."""
    s = cell(features, (0.0, 1.001), (1.0, -0.5))
    while 1.0 - np.hypot(*(s.pos[0] - s.pos[1])) <= 0.0:
        s.advance(1)
    s.advance(steps)
    n = (s.pos[1] - s.pos[0]) / np.hypot(*(s.pos[1] - s.pos[0]))
    h = 1.0 - np.hypot(*(s.pos[0] - s.pos[1]))
    hdot = n @ (s.vp[0] - s.vp[1])  # the velocities the step's law used
    zeta = s.prm[K.P_ZF] * math.sqrt(1.0)  # m_ij = m of the grain (the wall grain is infinitely heavy)
    return abs(s.prm[K.P_KT] * s.delta[0]), 1e4 * h, 1e4 * h + zeta * hdot


@pytest.mark.parametrize("steps", [8, 20])
def test_coulomb_cap_on_the_total_normal_force(steps):
    """While the grain is still pressed in (dh/dt > 0) the dashpot adds to N: the default caps the sliding
    contact at mu N_e, the variant at mu |N_e + N_v| (larger here)."""
    T, ne, ntot = impact_on_wall_grain(DEFAULT, steps)
    assert T == pytest.approx(0.3 * ne, rel=1e-9)
    T, ne, ntot = impact_on_wall_grain(VARIANT, steps)
    assert ntot > 1.2 * ne
    assert T == pytest.approx(0.3 * abs(ntot), rel=1e-9)


def test_variant_keeps_the_restitution():
    """A head-on collision has no tangential force: the variant's restitution is the default's, bit for bit,
    and within 1 % of e = 0.3 (the bound of tests/dem/test_contact.py at tau_c/50 is 3.7 %)."""
    out = []
    for f in (DEFAULT, VARIANT):
        s = cell(f, (0.0, 1.02), (0.0, -0.5))
        s.advance(400)
        out.append(s.vel[0].copy())
    assert np.array_equal(out[0], out[1])
    assert out[1][1] / 0.5 == pytest.approx(0.3, rel=0.037)


def test_inertial_wall_falls_freely():
    """With no grain under it the inertial wall accelerates at -P L / M: V_y after k steps is -k dt P L / M
    and the height follows the symplectic Euler steps, y_k = y_0 - a dt^2 k (k - 1) / 2."""
    M = 7.0
    s = cell(VARIANT, (5.0, 0.99), (0.0, 0.0), M=M)
    k = 200
    s.advance(k)
    a = s.prm[K.P_P] * s.prm[K.P_L] / M
    dt = s.prm[K.P_DT]
    assert s.sc[K.S_HDOT] == pytest.approx(-k * dt * a, rel=1e-12)
    assert s.y_top == pytest.approx(30.0 - a * dt**2 * k * (k - 1) / 2, rel=1e-12)


def test_scene_keys_compile_to_the_switches(repo_root):
    path = repo_root / "dem" / "plane_shear.toml"
    default = load_scene(path)
    f = features_of(default)
    assert (f.wall, f.coulomb_total, f.law) == (K.WALL_PRESSURE, False, 0)
    var = load_scene(path, ["material.coulomb_normal=total", "drive.wall=inertial"])
    f = features_of(var)
    assert (f.wall, f.coulomb_total) == (K.WALL_INERTIAL, True)
    # the wall mass takes g_p's slot: the mass of a row of grains closing L (L in units of m), or the key
    assert parameters(var)[K.P_MW] == pytest.approx(var.geometry.L)
    assert parameters(load_scene(path, ["drive.wall=inertial", "drive.wall_mass=12"]))[K.P_MW] == 12.0
    assert parameters(default)[K.P_GP] == pytest.approx(math.sqrt(default.kn))
    # a checkpoint written before the switch existed (six values) reads with its default
    assert Features.from_array(f.to_array()[:6]).coulomb_total is False
