"""A short steady plane-shear run: symmetries, pressure control, profiles, determinism, resume."""

import json

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation

SCENE = "dem/plane_shear.toml"
SMALL = ["geometry.L=20", "geometry.n=400", "measure.exclude=4", "drive.I=0.1", "run.strain=10",
         "run.transient_strain=2", "run.max_transient_strain=12", "measure.vtu=false"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, repo_root):
    out = tmp_path_factory.mktemp("shear")
    scene = load_scene(repo_root / SCENE, SMALL)
    summary = Simulation(scene, out).run()
    return out, summary


def test_steady_shear_symmetries(small_run):
    out, s = small_run
    # normal stress isotropy in the plane of shear (MODEL.md / da Cruz: Sigma_xx = Sigma_yy within a few %)
    assert abs(s["sigma_xx_over_sigma_yy"] - 1.0) < 0.05
    # grains rotate with the vorticity: <omega> = -gamma_dot / 2
    assert abs(s["omega_over_gamma_dot"] + 0.5) < 0.05
    # the pressure control holds <P_w> = P within its error bar (3 sigma) and 2 %
    assert abs(s["P_wall"] - 1.0) < max(3 * s["P_wall_err"], 0.02)
    # the measured central I is reported and close to the target
    assert 0.05 < s["I"] < 0.15
    assert 0.15 < s["mu_eff"] < 0.6 and 0.7 < s["nu"] < 0.85
    # the fabric decomposition of mu_eff adds up to the directly measured S/P (contact part)
    parts = s["mu_eff_normal_part"] + s["mu_eff_tangential_part"]
    assert abs(parts - s["mu_eff"]) < 0.03 * s["mu_eff"] + 3 * s["mu_eff_err"]


def test_central_profile_is_linear(small_run):
    out, s = small_run
    p = np.load(out / "profiles.npz")
    ya, yb = s["central_region"]
    sel = (p["y"] > ya) & (p["y"] < yb)
    y, u = p["y"][sel], p["u"][sel]
    fit = np.polyfit(y, u, 1)
    resid = u - np.polyval(fit, y)
    assert np.max(np.abs(resid)) < 0.1 * (u.max() - u.min())
    assert fit[0] == pytest.approx(s["gamma_dot"], rel=0.05)


def test_outputs_follow_the_contract(small_run):
    out, s = small_run
    for k in ("I", "nu", "mu_eff", "P", "S", "gamma_dot", "sigma_xx", "sigma_yy", "mu_wall", "Z",
              "Z_sliding", "omega_over_gamma_dot", "dv_over_gamma_dot_d", "dw_over_gamma_dot",
              "dE_over_E", "f_T", "mu_eff_normal_part", "mu_eff_tangential_part"):
        assert k in s and k + "_err" in s, k
    for k in ("n", "L", "H_mean", "strain_averaged", "steady", "intermittent", "steps", "wall_time_s",
              "particle_steps_per_s", "scene", "version"):
        assert k in s, k
    assert json.loads((out / "summary.json").read_text())["scene"]["drive"]["I"] == 0.1
    ts = np.load(out / "timeseries.npz")
    assert {"t", "H", "P_wall", "E_kin"} <= set(ts.files)
    fab = np.load(out / "fabric.npz")
    assert np.sum(fab["p"]) * np.pi / len(fab["p"]) == pytest.approx(1.0)


def test_intermittency_is_judged_on_the_raw_gap(small_run):
    """MODEL.md's intermittency test (relative fluctuations of H above 1 %, about the gap's trend) uses the
    instantaneous gap
    of each sample (timeseries H_raw), not the gap averaged over each sampling interval (H), whose
    fluctuations hide those faster than the interval: the raw series is the wall's own height at the
    sample instants and it fluctuates at least as much as the interval means (a mean over an interval
    has at most the variance of the instantaneous values, up to the sampling noise of a finite series:
    5 %)."""
    out, s = small_run
    ts = np.load(out / "timeseries.npz")
    avg = ts["phase"] == 2
    raw = ts["H_raw"][avg]
    assert s["H_relative_fluctuation"] == pytest.approx(np.std(raw) / np.mean(raw), rel=1e-12)
    assert s["H_relative_fluctuation_interval"] == pytest.approx(np.std(ts["H"][avg]) / np.mean(ts["H"][avg]),
                                                                 rel=1e-12)
    assert s["H_relative_fluctuation"] >= 0.95 * s["H_relative_fluctuation_interval"]
    # the flag is taken about the gap's linear trend (summary.detrended_fluctuation), which removes variance
    assert s["H_relative_fluctuation_detrended"] <= s["H_relative_fluctuation"] * (1 + 1e-12)
    assert s["intermittent"] == (s["H_relative_fluctuation_detrended"] > 0.01)


def test_same_seed_same_run_and_resume_is_bit_identical(tmp_path, repo_root):
    sets = SMALL[:-1] + ["run.strain=1", "run.transient_strain=1", "run.max_transient_strain=2",
                         "geometry.n=150", "geometry.L=16", "measure.exclude=2"]
    scene = load_scene(repo_root / SCENE, sets)
    a = Simulation(scene, tmp_path / "a").run()
    # interrupted twice: in a transient window (open: its sums are part of the state), then in the
    # middle of the averaging; each time checkpointed and resumed
    sim = Simulation(scene, tmp_path / "b")
    sim.run_until("transient")
    for _ in range(3):
        sim.step()
    assert sim.state.win_n == 3
    sim.checkpoint()
    sim = Simulation.resume(tmp_path / "b")
    sim.run_until("average")
    for _ in range(10):
        sim.step()
    sim.checkpoint()
    b = Simulation.resume(tmp_path / "b").run()
    c = Simulation(scene, tmp_path / "c").run()
    for k in ("mu_eff", "nu", "I", "Z", "P_wall", "steps"):
        assert a[k] == b[k] == c[k], k
    pa, pb = np.load(tmp_path / "a" / "checkpoint.npz"), np.load(tmp_path / "b" / "checkpoint.npz")
    assert np.array_equal(pa["sys_pos"], pb["sys_pos"])


def test_dense_preparation_reaches_the_same_steady_state(small_run, repo_root):
    """MODEL.md: compaction of frictionless grains, friction on afterwards, must give the same flow."""
    out, loose = small_run
    scene = load_scene(repo_root / SCENE, SMALL + ["run.preparation=dense"])
    dense = Simulation(scene).run()
    for k in ("nu", "mu_eff"):
        err = (loose[k + "_err"] ** 2 + dense[k + "_err"] ** 2) ** 0.5
        assert abs(loose[k] - dense[k]) < 3 * err + 0.005 * loose[k], (k, loose[k], dense[k], err)
