"""What a scene compiles to: its compile-time switches (:class:`~granrheo.dem.system.Features`, one
compiled kernel variant per combination) and the run-time parameter vector of the kernels (``step.P_*``).

Each scene compiles only what it needs (no wall loop without walls, no gravity term without gravity, no
friction branch for frictionless grains): ``features_of`` is where that is decided.
"""

from __future__ import annotations

import math

import numpy as np

from .. import units
from . import step as K
from .scene import Scene
from .system import Features


def features_of(scene: Scene) -> Features:
    wall = K.WALL_NONE
    if scene.has_top_wall:
        wall = K.WALL_PRESSURE if scene.pressure_controlled else K.WALL_DRIVEN
        if scene.pressure_controlled and scene.drive.wall == "inertial":
            wall = K.WALL_INERTIAL
    if scene.lees_edwards:
        wall = K.WALL_LE_P if scene.drive.pressure_control else K.WALL_LE
    return Features(integrator=K.GEAR if scene.run.integrator == "gear" else K.VERLET,
                    friction=scene.material.mu > 0.0,
                    gravity=scene.geometry.gravity > 0.0,
                    wall=wall, clip=scene.material.clip_attractive, threads=scene.run.threads,
                    coulomb_total=scene.material.coulomb_normal == "total")


def inertial_wall_mass(scene: Scene) -> float:
    """The mass of the inertial top wall (``drive.wall = "inertial"``): ``drive.wall_mass``, or if 0 the
    expected mass of its grains: a row of diameters summing to ``L`` has mass ``L`` in units of the mean
    grain mass (``sum d_i^2 / <d^2>`` with ``<d> = 1``), the mass LAMMPS's ``fix rigid`` gives it (to the
    per cent the row's own polydispersity makes)."""
    if scene.drive.wall_mass > 0.0:
        return float(scene.drive.wall_mass)
    return float(scene.geometry.L)


def parameters(scene: Scene) -> np.ndarray:
    m, g, d = scene.material, scene.geometry, scene.drive
    kn = scene.kn
    prm = np.zeros(K.N_PRM)
    prm[K.P_KN] = kn
    prm[K.P_KT] = m.kt_over_kn * kn
    prm[K.P_ZF] = units.damping_factor(m.e) * math.sqrt(kn)
    prm[K.P_MU] = m.mu
    prm[K.P_DT] = scene.dt
    prm[K.P_L] = g.L
    prm[K.P_SKIN] = scene.run.skin
    th = math.radians(g.angle_deg)
    prm[K.P_GX] = g.gravity * math.sin(th)
    prm[K.P_GY] = -g.gravity * math.cos(th)
    prm[K.P_P] = d.P
    prm[K.P_GP] = d.gp * math.sqrt(kn)  # g_p = (g_p / sqrt(m k_n)) sqrt(m k_n), m = 1
    if features_of(scene).wall == K.WALL_INERTIAL:
        prm[K.P_MW] = inertial_wall_mass(scene)
    prm[K.P_MAXH] = scene.run.max_overlap
    return prm
