"""Small systems built directly from arrays, for the kernel tests."""

import math

import numpy as np

from granrheo import units
from granrheo.dem import step as K
from granrheo.dem.system import Features, System


def params(kn=1e4, e=0.5, mu=0.4, kt_over_kn=0.5, frac=0.02, L=100.0, g=(0.0, 0.0), skin=0.15):
    prm = np.zeros(K.N_PRM)
    prm[K.P_KN] = kn
    prm[K.P_KT] = kt_over_kn * kn
    prm[K.P_ZF] = units.damping_factor(e) * math.sqrt(kn)
    prm[K.P_MU] = mu
    prm[K.P_DT] = frac * units.collision_time(kn, e)
    prm[K.P_L] = L
    prm[K.P_SKIN] = skin
    prm[K.P_GX], prm[K.P_GY] = g
    prm[K.P_P] = 1.0
    prm[K.P_GP] = math.sqrt(kn)
    prm[K.P_MAXH] = 0.5
    return prm


def two_grains(d1, d2, e, frac, integrator=K.VERLET, gap=0.02, v=1.0, friction=False, kn=1e4):
    prm = params(kn=kn, e=e, frac=frac)
    rad = np.array([d1, d2]) / 2
    mass = units.grain_density(0.2) * math.pi * rad**2
    x0 = 50.0
    pos = np.array([[x0 - rad[0] - gap / 2, 5.0], [x0 + rad[1] + gap / 2, 5.0]])
    s = System(pos, rad, mass, 2, 0, 0, prm, Features(integrator, friction, False, K.WALL_NONE, False))
    s.vel[0, 0] = v * mass[1] / mass.sum()
    s.vel[1, 0] = -v * mass[0] / mass.sum()
    return s


def collide(d1, d2, e, frac, integrator=K.VERLET, gap=0.02, kn=1e4):
    """(restitution, contact duration) of a head-on binary collision."""
    s = two_grains(d1, d2, e, frac, integrator, gap, kn=kn)
    dt = s.prm[K.P_DT]
    t_in = t_out = None
    for _ in range(100000):
        s.advance(1)
        h = s.rad.sum() - (s.pos[1, 0] - s.pos[0, 0])
        if h > 0 and t_in is None:
            t_in = s.time
        if h <= 0 and t_in is not None:
            t_out = s.time
            break
    s.advance(5)
    return -(s.vel[0, 0] - s.vel[1, 0]), t_out - t_in, dt


def gas(n=200, L=20.0, H=20.0, e=1.0, mu=0.0, frac=0.02, integrator=K.VERLET, seed=3, v=0.5):
    """Grains with random velocities between two fixed rough walls (no gravity)."""
    from granrheo.dem import prepare

    rng = np.random.default_rng(seed)
    p = 0.2
    pos, d, top = prepare.loose_block(rng, n, L, p, 1.25, nu=0.45)
    wp, wd = prepare.wall_row(rng, L, p, 0.0)
    tp, td = prepare.wall_row(rng, L, p, top + 0.7)
    allpos = np.concatenate([pos, wp, tp])
    alld = np.concatenate([d, wd, td])
    mass = prepare.masses(alld, p)
    prm = params(e=e, mu=mu, frac=frac, L=L)
    s = System(allpos, alld / 2, mass, n, len(wd), len(td), prm,
               Features(integrator, mu > 0, False, K.WALL_DRIVEN, False), y_top=top + 0.7)
    s.vel[:n] = rng.normal(0, v, (n, 2))
    if mu > 0:
        s.omega[:n] = rng.normal(0, v, n)
    s.refresh_forces()
    return s


def total_energy(s):
    from granrheo.dem.observers import elastic_energy

    return s.kinetic_energy() + elastic_energy(s.pos, s.rad, s.start, s.nbr, s.delta, s.n,
                                               s.prm[K.P_L], s.prm[K.P_KN], s.prm[K.P_KT])


def prepared(repo_root, scene_file, sets):
    """The system of a scene file with ``--set`` overrides, after its preparation (dense, flowing)."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    sim = Simulation(load_scene(repo_root / scene_file, sets))
    sim.run_until("transient")
    return sim.sys
