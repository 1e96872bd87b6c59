"""`granrheo compare`: coordinates, case set-up from a DEM run, error measures, zones.

A synthetic "DEM run" is written whose profiles are the exact continuum solution of a flow, shifted to
DEM coordinates (base at the top of the wall row, y_b = 0.5) and given a wall slip u_b. Comparing it with
the continuum case that `continuum_case_for` sets up from that run must give zero error (to the
interpolation error of the coarse grid, 1e-3), recover the mass-equivalent depth and the slip, and the
no-slip errors must show the slip. A wrong sign, offset or scale in any of these fails the test.
"""

import json
import math

import numpy as np
import pytest

from granrheo.compare import compare_runs, continuum_case_for, predict_and_compare
from granrheo.config import ConfigError
from granrheo.continuum.law import as_law
from granrheo.continuum.solve import solve_case


def _fake_dem_run(folder, scene, y, prof, summary_extra=None):
    folder.mkdir(parents=True, exist_ok=True)
    summ = {"scene": scene, "n": 400, "steady": True}
    summ.update(summary_extra or {})
    (folder / "summary.json").write_text(json.dumps(summ))
    np.savez(folder / "profiles.npz", **{f"cg_{k}": v for k, v in prof.items()}, cg_y=y,
             cg_u_err=np.full(y.size, 1e-3))


def _scene(walls, gravity, angle, P=1.0):
    return {"geometry": {"walls": walls, "gravity": gravity, "angle_deg": angle, "L": 20.0},
            "drive": {"P": P}}


def _uniform_incline_run(folder):
    """A fake incline run (10 d, uniform fields, u = y): enough for the checks made before any solve."""
    y = np.linspace(0, 10, 50)
    one = np.ones_like(y)
    _fake_dem_run(folder, _scene("base", 0.05, 24.0), y,
                  {"u": y, "nu": 0.8 * one, "rho": one, "mu": 0.4 * one, "I": 0.1 * one,
                   "sigma_yy": one, "sigma_xy": -0.4 * one})
    return folder


@pytest.fixture(scope="module")
def law(repo_root):
    return repo_root / "continuum" / "laws" / "reference_law.json"


def test_inclined_plane_round_trip(tmp_path, law):
    lw = as_law(law)
    th, g, yb, ub = 24.0, 0.05, 0.5, 0.2
    mu = math.tan(math.radians(th))
    nu = float(lw.dilatancy.nu(lw.friction.I_of_mu(mu)))
    mass = 20.0  # per length
    depth = mass / (lw.grain_density * nu)
    sol_dir = tmp_path / "truth"
    solve_case({"flow": {"kind": "inclined_plane", "depth": depth, "angle_deg": th, "gravity": g},
                "density": {"mode": "dilatancy"}, "mesh": {"n": 64, "order": 2, "grading": "graded"}},
               law, (), sol_dir)
    with np.load(sol_dir / "profiles.npz") as z:
        c = {k: z[k] for k in z.files}
    y = np.linspace(-1.0, depth + 3.0, 800)
    yc = y - yb
    inside = (yc >= 0) & (yc <= depth)
    rho = np.where(inside, lw.grain_density * nu, 0.0)
    prof = {"u": np.interp(yc, c["y"], c["u"]) + ub, "nu": np.where(inside, nu, 0.0), "rho": rho,
            "mu": np.where(inside, mu, 0.0), "I": np.interp(yc, c["y"], c["I"]),
            "sigma_yy": np.interp(yc, c["y"], c["P"]), "sigma_xy": -np.interp(yc, c["y"], c["S"])}
    dem = tmp_path / "dem"
    _fake_dem_run(dem, _scene("base", g, th), y, prof)
    case, geo = continuum_case_for(dem, law)
    assert case["flow"]["kind"] == "inclined_plane" and case["flow"]["angle_deg"] == th
    assert abs(geo["mass_per_length"] - mass) < 0.02 * mass
    assert abs(case["flow"]["depth"] - depth) < 0.02 * depth
    assert abs(geo["u_base"] - ub) < 5e-3  # interpolation on the 0.03 d grid, where du/dy ~ 0.1
    res = predict_and_compare(dem, law, tmp_path / "cmp", wall_zone=2.0)
    e = res["errors"]["u"]
    assert e["local"]["n_points"] > 50
    assert e["local"]["max_rel"] < 0.02 and e["local"]["l2_rel"] < 0.01
    assert res["errors"]["nu"]["local"]["max_abs"] < 1e-4  # the solver's I(y) is uniform to ~1e-5
    # without the slip correction the base velocity shows up as an error of u_b / u_max
    ns = res["errors_no_slip"]["u"]["local"]["l2_rel"]
    assert abs(ns - ub / res["velocity_scale"]) < 0.02
    assert (tmp_path / "cmp" / "comparison.json").exists() and (tmp_path / "cmp" / "comparison.png").exists()


def test_shear_gravity_round_trip_and_zones(tmp_path, law):
    """Plane shear with gravity: a slipping top wall (V_wall > u_top) and a rigid zone below mu_s."""
    lw = as_law(law)
    g, Pw, yb, rt = 0.05, 1.0, 0.5, 0.5
    H_layer, V_eff = 25.0, 2.0
    sol_dir = tmp_path / "truth"
    solve_case({"flow": {"kind": "shear_gravity", "H": H_layer, "V": V_eff, "P_wall": Pw, "gravity": g},
                "density": {"mode": "dilatancy"}, "mesh": {"n": 96, "order": 2, "grading": "graded"}},
               law, (), sol_dir)
    with np.load(sol_dir / "profiles.npz") as z:
        c = {k: z[k] for k in z.files}
    y = np.linspace(-1.0, H_layer + yb + rt + 1.0, 900)
    yc = y - yb
    prof = {"u": np.interp(yc, c["y"], c["u"]), "nu": np.interp(yc, c["y"], c["nu"]),
            "rho": lw.grain_density * np.interp(yc, c["y"], c["nu"]),
            "mu": np.interp(yc, c["y"], c["mu"]), "I": np.interp(yc, c["y"], c["I"]),
            "sigma_yy": np.interp(yc, c["y"], c["P"]), "sigma_xy": -np.interp(yc, c["y"], c["S"])}
    dem = tmp_path / "dem"
    H_centres = H_layer + yb + rt
    _fake_dem_run(dem, _scene("shear", g, 0.0, Pw), y, prof,
                  {"H_mean": H_centres, "P_wall": Pw, "V": 1.3 * V_eff})
    case, geo = continuum_case_for(dem, law)
    assert abs(case["flow"]["H"] - H_layer) < 1e-9
    assert abs(case["flow"]["V"] - V_eff) < 1e-3 * V_eff  # the velocity the grains see, not the wall's
    res = predict_and_compare(dem, law, tmp_path / "cmp")
    assert res["errors"]["u"]["all"]["max_rel"] < 0.01
    # the rigid zone (mu < mu_s) is outside the local zone
    y_yield = min(yp for yp in json.loads((sol_dir / "solution.json").read_text())["yield_points"])
    assert all(y0 >= y_yield - 0.1 for y0, _ in res["zones"]["local_y"])


def test_compare_refuses_mismatched_runs(tmp_path, law):
    dem = _uniform_incline_run(tmp_path / "dem")
    sol_dir = tmp_path / "cont"
    solve_case({"flow": {"kind": "plane_shear", "H": 10.0, "V": 1.0, "P_wall": 1.0},
                "density": {"mode": "dilatancy"}}, law, (), sol_dir)
    with pytest.raises(ConfigError, match="plane_shear"):
        compare_runs(dem, sol_dir, tmp_path / "x", law=law)
    with pytest.raises(ConfigError, match="no such"):
        compare_runs(tmp_path / "nothing", sol_dir, law=law)


def test_continuum_warnings_reach_the_comparison(tmp_path, law):
    """A law calibrated on I in [0.01, 0.1] used on an incline at I = 0.306 (24 degrees): the continuum solve
    records the extrapolation over the whole depth, and the comparison carries its warning into
    comparison.json and its summary lines."""
    from granrheo.compare import summary_lines

    d = json.loads(law.read_text())
    d["friction"]["I_range"] = [0.01, 0.1]
    narrow = tmp_path / "LAW.json"
    narrow.write_text(json.dumps(d))
    th, g, depth = 24.0, 0.05, 20.0
    cdir = tmp_path / "cont"
    sol = solve_case({"flow": {"kind": "inclined_plane", "depth": depth, "angle_deg": th, "gravity": g},
                      "density": {"mode": "constant", "nu": 0.8}, "mesh": {"n": 64}}, narrow, (), cdir)
    ext = sol["extrapolation"]
    assert ext["I_range"] == [0.01, 0.1] and ext["outside_I_range_fraction"] == pytest.approx(1.0, abs=1e-3)
    with np.load(cdir / "profiles.npz") as z:
        c = {k: z[k] for k in z.files}
    y = np.linspace(-1.0, depth + 3.0, 400)
    yc = y - 0.5
    inside = (yc >= 0) & (yc <= depth)
    prof = {"u": np.interp(yc, c["y"], c["u"]), "nu": np.where(inside, 0.8, 0.0),
            "rho": np.where(inside, 0.8 * 1.2565, 0.0), "mu": np.where(inside, math.tan(math.radians(th)), 0.0),
            "I": np.interp(yc, c["y"], c["I"]), "sigma_yy": np.interp(yc, c["y"], c["P"]),
            "sigma_xy": -np.interp(yc, c["y"], c["S"])}
    dem = tmp_path / "dem"
    _fake_dem_run(dem, _scene("base", g, th), y, prof)
    res = compare_runs(dem, cdir, tmp_path / "cmp", law=narrow, figure=False)
    assert any("extrapolated over 100 % of the depth" in w for w in res["warnings"]), res["warnings"]
    assert res["extrapolation"]["outside_I_range_fraction"] == ext["outside_I_range_fraction"]
    saved = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert saved["warnings"] == res["warnings"] and saved["summary"] == summary_lines(res)
    assert any(line.startswith("warning: the law is extrapolated") for line in saved["summary"])


def test_local_and_nonlocal_side_by_side(tmp_path, repo_root):
    """A synthetic chute made with the nonlocal solver (A = 0.6): compared with ``--model nonlocal`` and
    that A, the nonlocal prediction has zero error (to the interpolation error of the 0.02 d grid, 2e-3)
    on the same points as the local one, which misses the creeping plug by more than 2 %; both are in one
    figure and in the error lines."""
    from granrheo.compare import error_lines
    from granrheo.continuum.solve import solve_in_memory

    law = repo_root / "continuum" / "laws" / "dem_reference" / "LAW.json"
    lw = as_law(law)
    W, g, yb, ub = 15.0, 0.058, 0.5, 0.3
    case = {"flow": {"kind": "vertical_chute", "W": W, "P_wall": 1.0, "gravity": g},
            "density": {"mode": "dilatancy"}, "mesh": {"n": 96, "order": 2, "grading": "graded"},
            "solver": {"model": "nonlocal", "delta": 1e-9}, "nonlocal": {"A": 0.6}}
    _, c = solve_in_memory(case, law)
    y = np.linspace(-1.0, W + 2 * yb + 1.0, 900)
    yc = np.clip(y - yb, 0.0, W)
    inside = (y - yb >= 0) & (y - yb <= W)
    nu = np.interp(yc, c["y"], c["nu"])
    prof = {"u": np.interp(yc, c["y"], c["u"]) + ub, "nu": np.where(inside, nu, 0.0),
            "rho": np.where(inside, lw.grain_density * nu, 0.0), "mu": np.interp(yc, c["y"], c["mu"]),
            "I": np.interp(yc, c["y"], c["I"]), "sigma_yy": np.interp(yc, c["y"], c["P"]),
            "sigma_xy": -np.interp(yc, c["y"], c["S"])}
    dem = tmp_path / "dem"
    _fake_dem_run(dem, {"geometry": {"walls": "chute", "gravity": g, "angle_deg": 90.0, "L": 20.0},
                        "drive": {"P": 1.0}}, y, prof, {"H_mean": W + 2 * yb, "P_wall": 1.0})
    res = predict_and_compare(dem, law, tmp_path / "cmp", model="nonlocal", nonlocal_table={"A": 0.6})
    e_nl = res["nonlocal_model"]["errors"]["u"]["all"]
    e_loc = res["errors"]["u"]["all"]
    assert e_nl["n_points"] == e_loc["n_points"] > 100
    assert e_nl["max_rel"] < 2e-3, e_nl
    assert e_loc["l2_rel"] > 0.02, e_loc
    assert res["nonlocal_model"]["nonlocal"]["A"] == 0.6
    assert any("[nonlocal model]" in line for line in error_lines(res))
    assert (tmp_path / "cmp" / "comparison.png").exists()
    # without a nonlocal block or table the default is local only
    res_loc = predict_and_compare(dem, law, tmp_path / "cmp_local")
    assert "nonlocal_model" not in res_loc


def test_compare_cli_refuses_bad_nonlocal_options(tmp_path, capsys, repo_root):
    """``--set`` takes only ``nonlocal.KEY=VALUE``, and not with ``--model local`` or a CONTINUUMRUN; each
    refusal is one line naming the option (exit code 2)."""
    from granrheo.cli import main

    law = str(repo_root / "continuum" / "laws" / "dem_reference" / "LAW.json")
    dem = _uniform_incline_run(tmp_path / "dem")
    cases = [(["--law", law, "--set", "solver.delta=1"], "nonlocal.KEY=VALUE"),
             (["--law", law, "--set", "nonlocal.A=0.5", "--model", "local"], "--model local"),
             ([str(tmp_path), "--law", law, "--model", "nonlocal"], "CONTINUUMRUN")]
    for extra, word in cases:
        assert main(["compare", str(dem), *extra, "--out", str(tmp_path / "o")]) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0], (extra, err)
