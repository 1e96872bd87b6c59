"""granrheo solve: files, names, errors."""

import json

import numpy as np
import pytest

from granrheo.cli import main
from granrheo.config import ConfigError
from granrheo.continuum.cases import load_case
from granrheo.continuum.solve import PROFILE_KEYS, solve_case

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "continuum"
REFERENCE_LAW = CASES / "laws" / "reference_law.json"


def test_shipped_cases_validate():
    for name in ["plane_shear", "shear_gravity", "inclined_plane", "vertical_chute"]:
        case = load_case(CASES / f"{name}.toml")
        assert case.kind == name


def test_cli_solve_writes_files(tmp_path, capsys):
    """solution.json, profiles.npz, field.vtu, and profile.png only with --figure."""
    out = tmp_path / "run"
    rc = main(["solve", str(CASES / "inclined_plane.toml"), "--law", str(REFERENCE_LAW), "--out", str(out),
               "--set", "mesh.n=32", "--figure"])
    assert rc == 0
    assert str(out) in capsys.readouterr().out
    sol = json.loads((out / "solution.json").read_text())
    for key in ("case", "law", "mesh", "iterations", "residual", "wall_time_s", "error"):
        assert key in sol
    assert sol["case"]["mesh"]["n"] == 32
    assert sol["error"]["u_max_rel"] < 1e-5
    prof = np.load(out / "profiles.npz")
    assert set(PROFILE_KEYS) <= set(prof.files)
    np.testing.assert_allclose(prof["sigma_xy"], -prof["S"])
    np.testing.assert_allclose(prof["sigma_yy"], prof["P"])
    import meshio

    m = meshio.read(out / "field.vtu")
    assert "u" in m.point_data and m.points.shape[0] == prof["y"].size
    assert (out / "profile.png").stat().st_size > 1000 and "profile.png" in sol["files"]
    bare = tmp_path / "bare"
    assert main(["solve", str(CASES / "inclined_plane.toml"), "--law", str(REFERENCE_LAW), "--out", str(bare),
                 "--set", "mesh.n=32"]) == 0
    assert not (bare / "profile.png").exists()
    assert json.loads((bare / "solution.json").read_text())["files"] == ["solution.json", "profiles.npz",
                                                                         "field.vtu"]


def test_dict_case_and_errors(tmp_path):
    table = {"flow": {"kind": "plane_shear", "H": 20.0, "V": 2.0, "P_wall": 1.0}, "mesh": {"n": 4, "order": 1}}
    sol = solve_case(table, REFERENCE_LAW)
    assert sol["error"]["u_max_rel"] < 1e-12
    with pytest.raises(ConfigError, match="flow.angle_deg"):
        solve_case(table, REFERENCE_LAW, overrides=["flow.angle_deg=20"])
    with pytest.raises(ConfigError, match="mesh.order"):
        solve_case(table, REFERENCE_LAW, overrides=["mesh.order=3"])


def test_cli_one_line_errors(tmp_path, capsys):
    rc = main(["solve", str(CASES / "inclined_plane.toml"), "--law", str(REFERENCE_LAW), "--out", str(tmp_path),
               "--set", "flow.angle_deg=40"])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "no steady flow" in err and "\n" not in err
    rc = main(["solve", str(CASES / "inclined_plane.toml"), "--law", str(REFERENCE_LAW), "--out", str(tmp_path),
               "--set", "flow.bogus=1"])
    assert rc == 2
    assert "flow.bogus" in capsys.readouterr().err


def test_2d_case_writes_files(tmp_path):
    sol = solve_case(CASES / "strip_inclined_plane.toml", REFERENCE_LAW, out_dir=tmp_path, overrides=["mesh.n=8"])
    assert sol["dimension"] == 2 and sol["error"]["u_max_rel"] < 1e-4
    assert sol["flow"]["angle_deg"] == 24.0 and sol["flow"]["grain_density"] == pytest.approx(1.2565)
    prof = np.load(tmp_path / "profiles.npz")
    assert set(PROFILE_KEYS) <= set(prof.files)
    # DEM sign conventions on the strip: u grows with y, so S = -sigma_xy > 0 and mu = S / P = tan(theta)
    inner = (prof["y"] > 1.0) & (prof["y"] < 25.0)
    assert np.all(prof["gamma_dot"][inner] > 0)
    np.testing.assert_allclose(prof["S"], -prof["sigma_xy"])
    np.testing.assert_allclose(prof["mu"][inner], np.tan(np.radians(24.0)), rtol=2e-3)
    np.testing.assert_allclose(prof["sigma_yy"][inner], prof["P"][inner], rtol=1e-6)
    import meshio

    m = meshio.read(tmp_path / "field.vtu")
    assert "velocity" in m.point_data and "triangle" in m.cells_dict


@pytest.mark.parametrize("kind", ["plane_shear", "shear_gravity", "inclined_plane", "vertical_chute"])
def test_layer_profiles_for_dem_comparison(tmp_path, kind):
    """profiles.npz of every layer flow: y from 0 at the base, the DEM names and signs, values against
    the exact solution; solution.json records the flow parameters used."""
    from granrheo.continuum.exact import exact_for
    from granrheo.continuum.law import SolverLaw
    from granrheo.laws import load_law

    case = load_case(CASES / f"{kind}.toml")
    sol = solve_case(CASES / f"{kind}.toml", REFERENCE_LAW, out_dir=tmp_path)
    prof = dict(np.load(tmp_path / "profiles.npz"))
    assert set(PROFILE_KEYS) <= set(prof)
    L = {"plane_shear": 30.0, "shear_gravity": 30.0, "inclined_plane": 30.0, "vertical_chute": 30.0}[kind]
    assert prof["y"][0] == 0.0 and prof["y"][-1] == pytest.approx(L) and np.all(np.diff(prof["y"]) > 0)
    assert prof["y"].size >= case.mesh.n + 1  # every node (and the P2 midpoints)
    assert sol["law_path"] == str(REFERENCE_LAW.resolve())  # granrheo compare reloads the law from it
    # flow parameters used
    rec = sol["flow"]
    assert rec["kind"] == kind and rec["density_mode"] == case.density.mode
    for key, value in json.loads(json.dumps(sol["case"]["flow"])).items():
        assert rec[key] == value
    slaw = SolverLaw(load_law(REFERENCE_LAW))
    ex = exact_for(kind, slaw, case.flow, case.density).profiles(prof["y"])
    scale = np.max(np.abs(ex["u"]))
    np.testing.assert_allclose(prof["u"], ex["u"], rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(prof["S"], np.where(prof["y"] <= 15.0, 1, -1) * np.abs(ex["S"])
                               if kind == "vertical_chute" else ex["S"], rtol=0, atol=1e-6 * np.max(np.abs(ex["S"])))
    np.testing.assert_allclose(prof["P"], ex["P"], rtol=0, atol=1e-6 * np.max(ex["P"]))
    # DEM conventions: sigma_xy = -S, sigma_yy = sigma_xx = P, mu = S / P, gamma_dot = du/dy (signed)
    np.testing.assert_array_equal(prof["sigma_xy"], -prof["S"])
    np.testing.assert_array_equal(prof["sigma_yy"], prof["P"])
    np.testing.assert_array_equal(prof["sigma_xx"], prof["P"])
    ok = prof["P"] > 0
    np.testing.assert_allclose(prof["mu"][ok], prof["S"][ok] / prof["P"][ok], rtol=1e-12)
    flowing = (prof["I"] > 1e-4 * prof["I"].max()) & ok
    assert np.all(np.sign(prof["gamma_dot"][flowing]) == np.sign(prof["S"][flowing]))
    np.testing.assert_allclose(prof["I"][ok], np.abs(prof["gamma_dot"][ok]) / np.sqrt(prof["P"][ok]), rtol=1e-9)
    if kind == "vertical_chute":  # u grows from the left wall, falls to the right one: S changes sign
        assert prof["S"][0] > 0 and prof["S"][-1] < 0 and prof["gamma_dot"][-1] < 0
    else:
        assert np.all(prof["S"][:-1] > 0) and np.all(prof["gamma_dot"][:-1] >= -1e-5 * prof["gamma_dot"].max())


def test_cli_prints_every_warning_of_the_solution(tmp_path, capsys, monkeypatch):
    """`granrheo solve` prints on stderr, even with --quiet, each warning recorded in solution.json (its
    `warnings` list, which holds the `extrapolation` ones), and not those of a solution without them."""
    import granrheo.continuum.solve as solve_mod

    real = solve_mod.solve_case
    extra = {"warnings": ["I exceeds the calibrated range on 40 % of the layer"], "ill_posed_fraction": 0.0,
             "outside_I_range_fraction": 0.4, "ill_posed_everywhere": False}

    def flagged(*args, **kwargs):
        sol = real(*args, **kwargs)
        sol["extrapolation"] = extra
        sol["warnings"] = list(sol["warnings"]) + extra["warnings"]
        return sol

    argv = ["solve", str(CASES / "inclined_plane.toml"), "--law", str(REFERENCE_LAW), "--set", "mesh.n=16"]
    assert main(argv + ["--out", str(tmp_path / "plain")]) == 0
    plain = capsys.readouterr().err
    monkeypatch.setattr(solve_mod, "solve_case", flagged)
    assert main(argv + ["--out", str(tmp_path / "flagged"), "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    recorded = [f"granrheo solve: warning: {w}" for w in extra["warnings"]]
    assert err[-len(recorded):] == recorded
    assert all(line not in plain for line in recorded)
