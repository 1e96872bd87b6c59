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


def _bulk(p):
    """Slabs of the dense layer (nu > 0.5) of a run's slab profiles."""
    return p["nu"] > 0.5


@pytest.mark.slow
def test_the_chute_started_from_the_law_reaches_the_same_steady_state_sooner(gravity_runs, tmp_path):
    """The quick chute (seed 1) started from the law's profile (``run.gravity_start = law``) against the
    same chute started from its preparation's velocities (the default; fixture ``gravity_runs``): the
    same steady flow, in fewer transient windows.

    Tolerances from the seed-to-seed scatter of the chute started from its preparation (seeds 1-3,
    granrheo 0.1.0, 2026-12-17): the bulk means of u differ by 4-11 % of the largest u (the profiles'
    own error bars, 0.01-0.02, are smaller than that scatter: chi2/n of 2-12 between seeds), of nu by
    0.0005-0.0016 and of |S|/P by 0.000-0.009. Asserted: 15 %, 0.004 and 0.03. Measured between the two
    starts (seed 1): 5.0 %, 0.0008 and 0.003 (the law's seed 2 against seed 1: 3.6 %, 0.0016, 0.002). A
    start that biased the average, e.g. averaging a plug still decelerating from the preparation's
    3-4 times faster flow, would move u by tens of per cent. The transient: 25 and 27 windows from the
    law (seeds 1, 2), 41 from the preparation (seed 1); the preparation's plug has to slow down from
    Q = 2.2 to 0.55 (about 20
    windows) before the 16 windows of the flow-rate test can pass."""
    from granrheo.dem.simulation import Simulation

    sc_prep, s_prep, p_prep, _ = gravity_runs["vertical_chute"]
    assert s_prep["gravity_start"] == {"from": "prepared"} and s_prep["steady"]
    sc = _scene("vertical_chute", "run.gravity_start=law")
    s_law = Simulation(sc, tmp_path / "law").run()
    assert s_law["gravity_start"]["from"] == "law" and s_law["steady"]
    with np.load(tmp_path / "law" / "profiles.npz") as z:
        p_law = {k: z[k] for k in z.files}
    k = min(len(p_law["y"]), len(p_prep["y"]))
    a, b = ({q: p[q][:k] for q in ("u", "nu", "mu")} for p in (p_law, p_prep))
    bulk = _bulk(a) & _bulk(b)
    assert bulk.sum() >= 10
    u_scale = max(a["u"][bulk].max(), b["u"][bulk].max())
    assert abs(a["u"][bulk].mean() - b["u"][bulk].mean()) < 0.15 * u_scale
    assert abs(a["nu"][bulk].mean() - b["nu"][bulk].mean()) < 0.004
    assert abs(np.abs(a["mu"][bulk]).mean() - np.abs(b["mu"][bulk]).mean()) < 0.03
    assert s_law["strain_transient"] < s_prep["strain_transient"]
