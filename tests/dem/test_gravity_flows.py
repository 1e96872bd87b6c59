"""DEM flows with gravity: each scene runs only what it needs, and the measured stress profiles obey the
momentum balance of a steady layer (the weight of the grains above a plane is carried across it).

The three shipped scenes are run on small cells (the sizes of the quick preset, ``granrheo.presets``),
once per test session (fixture ``gravity_runs`` of tests/conftest.py). The balance is checked on the
coarse-grained profiles (Gaussian kernel, width 1 d):
the kernel commutes with d/dy, so a steady flow must satisfy it exactly up to (i) the statistical error
of the time average (about 1-3 % per point here), (ii) the residual acceleration allowed by the steady
state test (a drift of the mean velocity over 16 windows below 1 % plus two standard errors of it:
``Simulation._flow_rate_steady``), and (iii) the kinetic stress, which
is assigned by grain centre rather than by plane crossings (a small part of the stress in the dense bulk).
Hence the tolerances on the inclined plane, averaged over the bulk: 10 % on the shear stress, 7 % on the
normal stress. They are set from the seed-to-seed scatter of this small layer (10 d deep, 10 strain),
measured on 5 runs (seeds 1-3, with the plain and the flow-frame skin criterion, which change the
trajectories at rounding level): shear stress -4.0 ... +6.0 % (standard deviation 4.3 %), normal stress
-5.5 ... +1.6 % (2.6 %), i.e. about 2.5 standard deviations; 5 % and 3 % fail for some seeds. The balance is a statement on the mean
and is checked to that precision; a layer whose stress did not carry its weight (a lost contact force or
a wrong kinetic part, tens of per cent) fails it.
"""

import math

import numpy as np
import pytest

from granrheo import presets
from granrheo.dem import step as K
from granrheo.dem.scene import load_scene
from granrheo.dem.variant import features_of


def _scene(name):
    path, sets = presets.gravity_scene("quick", name)
    return load_scene(path, sets)


@pytest.fixture
def runs(gravity_runs):
    class View:
        def __getitem__(self, name):
            return gravity_runs[name][:3]

    return View()


def _above(p):
    """Mass per area of the flowing layer above each height (from the coarse-grained density)."""
    y, rho = p["cg_y"], p["cg_rho"]
    seg = 0.5 * (rho[1:] + rho[:-1]) * np.diff(y)
    return np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])


def test_each_scene_compiles_only_what_it_needs():
    f = features_of(_scene("inclined_plane"))
    assert f.wall == K.WALL_NONE and f.gravity and f.friction
    f = features_of(_scene("shear_gravity"))
    assert f.wall == K.WALL_PRESSURE and f.gravity
    f = features_of(_scene("vertical_chute"))
    assert f.wall == K.WALL_PRESSURE and f.gravity
    f = features_of(load_scene("dem/plane_shear.toml"))
    assert not f.gravity
    f = features_of(load_scene("dem/inclined_plane.toml", ["material.mu=0"]))
    assert not f.friction


def test_inclined_plane_stress_carries_the_weight_above(runs):
    sc, summary, p = runs["inclined_plane"]
    assert summary["steady"]
    g = sc.geometry.gravity
    th = math.radians(sc.geometry.angle_deg)
    y, nu = p["cg_y"], p["cg_nu"]
    M = _above(p)
    bulk = (y > 2.5) & (nu > 0.6)
    bulk &= y < y[nu > 0.6].max() - 2.0
    assert bulk.sum() > 20
    sxy, syy = p["cg_sigma_xy"][bulk], p["cg_sigma_yy"][bulk]
    pred_xy = -g * math.sin(th) * M[bulk]
    pred_yy = g * math.cos(th) * M[bulk]
    assert abs(sxy.sum() / pred_xy.sum() - 1.0) < 0.10
    assert abs(syy.sum() / pred_yy.sum() - 1.0) < 0.07
    # the layer is uniformly at mu = tan(theta) (Bagnold): within 10 % in the bulk
    mu = -sxy / syy
    assert abs(np.median(mu) / math.tan(th) - 1.0) < 0.10
    # flowing downhill, faster at the surface, with the Bagnold shape: the shear rate decreases towards
    # the surface (gamma_dot ~ sqrt(h - y) for uniform I): lower third of the bulk vs upper third
    u = p["cg_u"][bulk]
    assert np.all(np.diff(u) > -3 * p["cg_u_err"][bulk][1:])
    gd = np.gradient(u, y[bulk])
    k = gd.size // 3
    assert gd[:k].mean() > 1.2 * gd[-k:].mean()


def test_shear_with_gravity_uniform_shear_stress_and_hydrostatic_pressure(runs):
    sc, summary, p = runs["shear_gravity"]
    assert summary["steady"]
    g = sc.geometry.gravity
    y = p["cg_y"]
    H = summary["H_mean"]
    bulk = (y > 2.5) & (y < H - 2.5)
    S = -p["cg_sigma_xy"][bulk]
    assert np.std(S) / np.mean(S) < 0.05  # d sigma_xy / dy = 0: no gravity along x
    M = _above(p)
    P_top = summary["P_wall"]
    pred = P_top + g * M[bulk]
    syy = p["cg_sigma_yy"][bulk]
    assert abs(syy.sum() / pred.sum() - 1.0) < 0.03
    assert syy[0] > 1.3 * syy[-1]  # the pressure grows with depth
    # the shear localises under the moving wall: the lower third barely moves
    u = p["cg_u"]
    low = (y > 2.5) & (y < H / 3)
    assert u[low].max() < 0.1 * u[(y < H - 1)].max()


def test_vertical_chute_symmetry_and_balance(runs):
    sc, summary, p = runs["vertical_chute"]
    assert summary["steady"]
    g = sc.geometry.gravity
    y = p["cg_y"]
    H = summary["H_mean"]
    mid = 0.5 * H
    bulk = (y > 2.5) & (y < H - 2.5)
    # velocity symmetric about the middle (within 3 standard errors + 2 % of the plug speed)
    u, ue = p["cg_u"], p["cg_u_err"]
    yb = y[bulk]
    u_mirror = np.interp(2 * mid - yb, y, u)
    assert np.all(np.abs(u[bulk] - u_mirror) < 3 * ue[bulk] + 0.03 * u.max())
    # d sigma_xy / dy = rho g: sigma_xy(y) - sigma_xy(mid) = g * (mass between mid and y)
    M = _above(p)
    M_mid = np.interp(mid, y, M)
    pred = -g * (M[bulk] - M_mid)
    sxy = p["cg_sigma_xy"][bulk] - np.interp(mid, y, p["cg_sigma_xy"])
    far = np.abs(yb - mid) > 3.0
    assert abs(np.sum(sxy[far] * np.sign(yb[far] - mid)) / np.sum(pred[far] * np.sign(yb[far] - mid)) - 1) < 0.05
    # uniform normal stress equal to the wall's
    syy = p["cg_sigma_yy"][bulk]
    assert abs(np.mean(syy) / summary["P_wall"] - 1.0) < 0.03
    # a plug in the middle: shear rate there far below that near the walls
    gd = np.abs(p["cg_gamma_dot"])
    assert gd[np.abs(y - mid) < 2].max() < 0.2 * gd[bulk].max()
