"""``run.gravity_start``: a gravity flow starts its transient from the steady profile of the reference law.

``law_start_profile`` is the exact local mu(I) layer flow of the shipped reference law
(continuum/laws/dem_reference/LAW.json) for the prepared layer: checked here against the closed forms
of MODEL.md (Bagnold profile on the incline, the top wall's velocity in shear with gravity, the chute's
symmetry), on a layer of grains placed by hand (no DEM run). Where the law has no steady flow the run
keeps the prepared velocities and says why.
"""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from granrheo import presets
from granrheo.dem import prepare
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import START_LAW, law_start_profile


def _scene(name, *sets):
    path, quick = presets.gravity_scene("quick", name)
    return load_scene(path, quick + list(sets))


def _layer(sc, seed=1):
    """A system-like layer: the scene's flowing grains spread uniformly over its dense gap, one row of
    wall grains of diameter 1 on the base (and on the top wall line at the gap plus one)."""
    rng = np.random.default_rng(seed)
    n, L = sc.n_flowing, sc.geometry.L
    d = rng.uniform(0.8, 1.2, n)
    H = sc.dense_gap + 1.0
    nw = int(L)
    nt = nw if sc.has_top_wall else 0
    rad = np.concatenate([d / 2, np.full(nw + nt, 0.5)])
    mass = np.concatenate([prepare.masses(d, 0.2), np.ones(nw + nt)])
    pos = np.c_[rng.uniform(0, L, n), rng.uniform(0.5, H - 0.5, n)]
    return SimpleNamespace(n=n, nb=nw, nt=nt, rad=rad, mass=mass, pos=pos, y_top=H)


def _reference_law():
    return json.loads(presets.resource_dir("continuum").joinpath(*START_LAW).read_text())


def test_incline_starts_from_the_bagnold_profile_of_the_reference_law():
    """u = (2/3) I sqrt(rho g cos theta) (h^1.5 - (h - z)^1.5) with mu(I) = tan theta (saturating law:
    I = I_0 (tan theta - mu_s) / (mu_2 - tan theta)), nu = nu_max - a I and h the depth that holds the
    layer's mass per length at that density; the spin is half the vorticity, -du/dy / 2."""
    sc = _scene("inclined_plane")
    s = _layer(sc)
    u, du, info = law_start_profile(sc, s, 0.0)
    law = _reference_law()
    f, dil = law["friction"], law["dilatancy"]
    t = math.tan(math.radians(sc.geometry.angle_deg))
    I = f["I_0"] * (t - f["mu_s"]) / (f["mu_2"] - t)
    nu = dil["nu_max"] - dil["a"] * I
    rho = law["material"]["grain_density"] * nu
    h = s.mass[: s.n].sum() / sc.geometry.L / rho
    k = rho * sc.geometry.gravity * math.cos(math.radians(sc.geometry.angle_deg))
    z = np.clip(s.pos[: s.n, 1] - 0.5, 0.0, h)
    assert info["from"] == "law" and info["kind"] == "inclined_plane"
    assert info["thickness"] == pytest.approx(h, rel=1e-12)
    # u and du/dy are interpolated from 401 points across the layer: exact to 1e-4 of the surface velocity
    u_exact = 2 / 3 * I * math.sqrt(k) * (h ** 1.5 - (h - z) ** 1.5)
    assert np.allclose(u, u_exact, atol=1e-4 * u_exact.max())
    inside = z < h - 0.1
    assert np.allclose(du[inside], (I * np.sqrt(k * (h - z)))[inside], rtol=2e-3)


def test_shear_with_gravity_and_chute_start_from_their_law_profiles():
    """Shear with gravity: the grains under the top wall move at about its velocity V and the profile
    is monotone (the rigid zone at the bottom creeps at zero); the chute: symmetric about its middle,
    zero at both walls' tops, fastest in the middle, du/dy antisymmetric."""
    sc = _scene("shear_gravity")
    s = _layer(sc)
    V = 1.5
    u, du, info = law_start_profile(sc, s, V)
    assert info["kind"] == "shear_gravity" and info["u_max"] == pytest.approx(V, rel=1e-9)
    order = np.argsort(s.pos[: s.n, 1])
    assert np.all(np.diff(u[order]) >= -1e-12) and u.max() <= V and u.max() > 0.9 * V
    assert np.all(du >= -1e-9)

    sc = _scene("vertical_chute")
    s = _layer(sc)
    half = s.n // 2
    s.pos[half: 2 * half, 1] = s.y_top - s.pos[:half, 1]   # grain half + i mirrors grain i
    u, du, info = law_start_profile(sc, s, 0.0)
    assert info["kind"] == "vertical_chute" and u.min() >= 0.0
    assert np.allclose(u[half: 2 * half], u[:half], atol=1e-4 * u.max())
    assert np.allclose(du[half: 2 * half], -du[:half], atol=1e-3 * np.abs(du).max())
    y = s.pos[: s.n, 1] - 0.5
    W = info["thickness"]
    tol = 1e-12 * np.abs(du).max()   # the plug: zero up to round-off
    assert np.all(du[y < 0.4 * W] >= -tol) and np.all(du[y > 0.6 * W] <= tol)


def test_no_steady_flow_keeps_the_prepared_velocities():
    """A slope beyond the law's mu_2 (tan 45 deg = 1 > mu_2 = 0.79) has no steady flow: no profile, and
    the reason is recorded (summary.json ``gravity_start``)."""
    sc = _scene("inclined_plane", "geometry.angle_deg=45")
    u, du, info = law_start_profile(sc, _layer(sc), 0.0)
    assert u is None and du is None and info["from"] == "prepared" and "mu_2" in info["reason"]
