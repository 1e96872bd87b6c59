"""Layer flows at the edges where a wrong answer or a silent extrapolation is easy: each gives the right
answer, a warning that says what may be wrong, or a one-line refusal.

Tolerances: the solver's own target (1e-4 of u and of the flux, ``flows1d.ERROR_TARGET``) where a bound on
the error is asserted; the a posteriori estimate is compared with the real error within 10 % (the measured
ratios are 0.99-1.01); values from the exact solutions to 1e-6 (measured 5e-9 to 2e-7).
"""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from granrheo.continuum.cases import load_case
from granrheo.continuum.exact import exact_for
from granrheo.continuum.flows1d import ERROR_TARGET, solve_layer
from granrheo.continuum.solve import PROFILE_KEYS, make_solver_law, solve_case

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "continuum"
REF = json.loads((CASES / "laws" / "reference_law.json").read_text())
DEM = json.loads((CASES / "laws" / "dem_reference" / "LAW.json").read_text())
IDEF = "gamma_dot*sqrt(m/P)"


def with_friction(base, friction):
    d = copy.deepcopy(base)
    d["friction"] = friction
    return d


#: the dilatant chute law of the independent check: wall friction 0.451, wall solid fraction 0.774
CHUTE_LAW = {"friction": {"form": "saturating", "mu_s": 0.38, "mu_2": 0.64, "I_0": 0.28},
             "dilatancy": {"form": "linear", "nu_max": 0.80, "a": 0.25},
             "material": {"grain_density": 1.2564863928307526}, "I_definition": IDEF}


@pytest.mark.parametrize("friction", [CHUTE_LAW["friction"], {"form": "linear", "mu_min": 0.38, "b": 1.0}],
                         ids=["saturating", "linear"])
def test_dilatant_chute_is_solved_not_refused(friction):
    """An ordinary dilatant chute whose wall stress, integrated through nu = 0, would look unbounded ("gravity
    needs a wall friction >= mu_2"): with the dense-flow bound it is solved, wall friction 0.451."""
    sol = solve_case(CASES / "vertical_chute.toml", with_friction(CHUTE_LAW, friction),
                     overrides=["density.mode='dilatancy'"])
    assert sol["error"]["u_max_rel"] < 1e-6
    assert sol["exact"]["mu_wall"] == pytest.approx(0.451, abs=2e-3)
    assert sol["flow"]["derived"]["mu_wall"] == sol["exact"]["mu_wall"]


def test_dilatant_chute_self_check_with_the_dem_linear_law(tmp_path):
    """With the calibration's linear friction law, a self-check integrating through nu = 0 would find a wall
    friction of 9.7e5 and an error of 1; solver and exact solution share the layer's stress."""
    law = {k: DEM[k] for k in ("dilatancy", "material", "I_definition")}
    law["friction"] = DEM["friction_linear"]
    sol = solve_case(CASES / "vertical_chute.toml", law, overrides=["density.mode='dilatancy'"], out_dir=tmp_path)
    assert sol["error"]["u_max_rel"] < 1e-6
    assert 0.4 < sol["exact"]["mu_wall"] < 0.5
    prof = np.load(tmp_path / "profiles.npz")
    nu_wall = float(prof["nu"][0])
    assert nu_wall == pytest.approx(law["dilatancy"]["nu_max"] - law["dilatancy"]["a"] * float(prof["I"][0]),
                                    rel=1e-12)
    assert nu_wall > 0.01 * law["dilatancy"]["nu_max"]


def test_extrapolation_is_recorded_and_warned(capsys):
    """Outside the well-posed range, outside the calibrated I range, ill posed everywhere: a fraction of the
    depth in solution.json and one line each on stderr (unless quiet)."""
    # outside the calibrated range of the DEM reference law (I in [0.0072, 0.23]): an incline at 30 degrees
    sol = solve_case(CASES / "inclined_plane.toml", DEM, overrides=["flow.angle_deg=30"], quiet=False)
    ext = sol["extrapolation"]
    I = sol["flow"]["derived"]["I"]
    assert I > ext["I_range"][1] and ext["outside_I_range_fraction"] == pytest.approx(1.0, abs=1e-3)
    assert ext["I_range"] == pytest.approx(DEM["friction"]["I_range"])
    err = capsys.readouterr().err.strip().splitlines()
    assert any("extrapolated over 100 % of the depth" in line for line in err), err
    assert all(line.startswith("granrheo solve: warning: ") for line in err)
    # ill posed everywhere: mu_2 - mu_s = 0.01
    tiny = with_friction(REF, {"form": "saturating", "mu_s": 0.30, "mu_2": 0.31, "I_0": 0.30})
    sol = solve_case(CASES / "inclined_plane.toml", tiny, overrides=["density.mode='constant'", "flow.angle_deg=17"])
    ext = sol["extrapolation"]  # (the surface node, P = 0, stands for 1e-6 of the depth and does not flow)
    assert ext["ill_posed_everywhere"] and ext["ill_posed_fraction"] == pytest.approx(1.0, abs=1e-5)
    assert any("ill posed at every I" in w for w in sol["warnings"])
    # a shear zone partly below the well-posed range (the shipped shear with gravity: I -> 0 at the yield
    # point): the fraction is that of the depth, between 0 and 1, and the reference law records no I range
    sol = solve_case(CASES / "shear_gravity.toml", REF)
    ext = sol["extrapolation"]
    assert 0.0 < ext["ill_posed_fraction"] < 0.1 and ext["I_range"] is None and ext["outside_I_range_fraction"] == 0
    assert not ext["ill_posed_everywhere"] and len(ext["warnings"]) == 1
    # quiet: nothing printed, the same record
    solve_case(CASES / "shear_gravity.toml", REF, quiet=True)
    assert capsys.readouterr().err == ""


CREEP_LAW = with_friction(REF, {"form": "saturating", "mu_s": 0.30, "mu_2": 0.3001, "I_0": 0.30})


def flux_error(case, law, overrides):
    c = load_case(case, overrides)
    slaw = make_solver_law(law, c)
    res = solve_layer(c, slaw)
    ex = exact_for(c.kind, slaw, c.flow, c.density)
    y = res.sample_points(16)
    q_h = np.trapezoid(res.evaluate(y)[0], y)
    q_e = np.trapezoid(ex.profiles(y)["u"], y)
    return res, abs(q_h - q_e) / q_e


@pytest.mark.parametrize("V", [1e-3, 1e-6, 1e-9])
def test_creeping_layer_flux_is_bounded(V):
    """mu_2 - mu_s = 1e-4, the rigid zone close to yielding: at the case's delta = 1e-9 its creep puts the flux
    23 % off at V = 1e-3 and thousands of times off at V = 1e-6, and at V = 1e-9 the layer only creeps
    although the wall moves. The estimate (velocity of the discrete stress under the law) is the real error,
    and the solver lowers delta until it meets the target."""
    res, e_q = flux_error(CASES / "shear_gravity.toml", CREEP_LAW, [f"flow.V={V}"])
    est = res.error_estimate
    assert not est["at_rest"] and res.delta < 1e-9
    assert e_q < ERROR_TARGET and est["flux_rel"] == pytest.approx(e_q, rel=0.1)
    assert not any("rigid" in w or "at rest" in w for w in res.warnings)
    assert res.warnings == []


def test_a_thin_shear_zone_at_a_moving_wall_is_not_called_rigid():
    """V = 1e-9: the shear zone is thinner than the last element and its stress within 1e-12 of the yield
    stress; the a posteriori fields say it flows (creep of the rigid zone 1e-11 of u, not the whole layer)."""
    sol = solve_case(CASES / "shear_gravity.toml", CREEP_LAW, overrides=["flow.V=1e-9"])
    assert not sol["error_estimate"]["at_rest"] and sol["creep_rel"] < 1e-6
    assert sol["regularisation_error"] <= ERROR_TARGET and sol["error"]["flux_rel"] < ERROR_TARGET
    assert not any("rest" in w or "rigid" in w for w in sol["warnings"])


def test_a_layer_at_rest_is_called_at_rest():
    """An incline below mu_s does not move: the velocity is the creep of the regularisation, said so."""
    sol = solve_case(CASES / "inclined_plane.toml", REF,
                     overrides=["density.mode='constant'", f"flow.angle_deg={math.degrees(math.atan(0.2497))}"])
    assert sol["error_estimate"]["at_rest"]
    assert any(w.startswith("the layer is at rest") for w in sol["warnings"])


def test_dilatant_shear_at_the_dense_limit_near_mu_2():
    """mu_2 - mu_s = 1e-3, V = 0.1, dilatancy: the top wall needs nu = 0.015 (near nu = 0 at I = nu_max / a),
    where dI/dmu ~ 2e4 amplifies any error of the layer's stress; solver, exact solution and a posteriori
    estimate agree (the stress quadrature is graded onto the nearer singularity, nu -> 0)."""
    law = with_friction(REF, {"form": "saturating", "mu_s": 0.30, "mu_2": 0.301, "I_0": 0.40})
    case = {"flow": {"kind": "shear_gravity", "H": 30.0, "V": 0.1, "P_wall": 1.0, "gravity": 0.05},
            "density": {"mode": "dilatancy"}, "mesh": {"n": 128}}
    sol = solve_case(case, law)
    assert sol["error"]["u_max_rel"] < 1e-6 and sol["error_estimate"]["u_max_rel"] < ERROR_TARGET
    assert not any("a posteriori" in w for w in sol["warnings"])


@pytest.mark.parametrize("eps, depth", [(1e-6, 30.0), (1e-6, 1.0), (1e-5, 300.0), (10 ** -5.5, 10.0),
                                        (10 ** -5.5, 1000.0)])
def test_incline_just_below_mu_2_converges(eps, depth):
    """tan theta = mu_2 (1 - eps), I ~ 1e5-1e6: the energy is flat to round-off there, so an energy line search
    stalls (12 of 77 angle/depth pairs); the residual decides the step there."""
    angle = math.degrees(math.atan(0.70 * (1 - eps)))
    sol = solve_case(CASES / "inclined_plane.toml", REF,
                     overrides=["density.mode='constant'", f"flow.angle_deg={angle!r}", f"flow.depth={depth}"])
    assert sol["flow"]["derived"]["I"] > 1e4 and sol["error"]["u_max_rel"] < 1e-6


def test_the_reported_angle_converges():
    sol = solve_case(CASES / "inclined_plane.toml", REF,
                     overrides=["density.mode='constant'", "flow.angle_deg=34.991993281069504"])
    assert sol["error"]["u_max_rel"] < 1e-6


def test_free_surface_profiles_are_the_solution(tmp_path):
    """The flow of an incline is uniform: I, nu and mu are the same at every node, the free-surface node
    included (the discrete shear rate over a vanishing pressure would give I of 30-1200 there)."""
    sol = solve_case(CASES / "inclined_plane.toml", REF, out_dir=tmp_path)  # dilatancy mode
    with np.load(tmp_path / "profiles.npz") as z:
        prof = {k: z[k] for k in z.files}
    I, mu = sol["flow"]["derived"]["I"], math.tan(math.radians(24.0))
    np.testing.assert_allclose(prof["I"], I, rtol=1e-9)
    np.testing.assert_allclose(prof["nu"], sol["flow"]["derived"]["nu"], rtol=1e-12)
    np.testing.assert_allclose(prof["mu"], mu, rtol=1e-9)
    assert prof["P"][-1] == 0.0 and prof["gamma_dot"][-1] == 0.0 and np.isfinite(prof["mu"]).all()


def test_one_vocabulary_for_1d_and_2d(tmp_path):
    """The same names for the same things in 1D and 2D: profiles, field.vtu point data (``P``, with the 2D
    name ``p`` kept), signed ``mu = S / P`` and ``mu_norm``, and the solution.json keys."""
    import meshio

    s1 = solve_case(CASES / "plane_shear.toml", REF, out_dir=tmp_path / "1d")
    s2 = solve_case({"flow": {"kind": "strip_plane_shear", "L": 2.0, "depth": 30.0, "V": 3.0},
                     "mesh": {"n": 8, "n_x": 1}, "solver": {"delta": 1e-6}}, REF, out_dir=tmp_path / "2d")
    common = {"case", "kind", "dimension", "flow", "law", "mesh", "iterations", "residual", "correction",
              "continuation", "wall_time_s", "u_max", "delta", "yield_points", "creep_rel", "regularisation_error",
              "error_estimate", "extrapolation", "warnings", "error", "exact", "version", "files",
              "total_time_s"}  # (and law_path when the law is given as a file)
    assert common <= set(s1) and common <= set(s2)
    assert isinstance(s1["mesh"]["elements"], int) and isinstance(s2["mesh"]["elements"], int)
    assert set(s1["extrapolation"]) == set(s2["extrapolation"])
    assert s2["error"]["P_max_rel"] == s2["error"]["p_max_rel"]
    for d in ("1d", "2d"):
        with np.load(tmp_path / d / "profiles.npz") as z:
            prof = {k: z[k] for k in z.files}
        assert set(PROFILE_KEYS) <= set(prof)
        ok = prof["P"] > 0
        np.testing.assert_allclose(prof["mu"][ok], prof["S"][ok] / prof["P"][ok], rtol=1e-12)
        assert np.all(prof["mu_norm"] >= 0)
        m = meshio.read(tmp_path / d / "field.vtu")
        assert {"P", "p", "mu", "mu_norm", "S", "I", "gamma_dot", "gamma_dot_norm", "velocity"} <= set(m.point_data)
        np.testing.assert_array_equal(m.point_data["p"], m.point_data["P"])
