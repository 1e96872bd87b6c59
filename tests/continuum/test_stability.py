"""Stiff and extreme cases: each converges to the right answer or stops with a clear message."""

import math

import numpy as np
import pytest

from granrheo.continuum.cases import build_case
from granrheo.continuum.exact import exact_for
from granrheo.continuum.flows1d import solve_layer
from granrheo.continuum.law import NoSteadyFlow, SolverError, SolverLaw
from granrheo.continuum.solve import layer_errors
from granrheo.laws import Law, LinearDilatancy, SaturatingFriction


def law_of(mu_s=0.25, mu_2=0.70, I_0=0.40):
    return Law(friction=SaturatingFriction(mu_s=mu_s, mu_2=mu_2, I_0=I_0),
               dilatancy=LinearDilatancy(nu_max=0.81, a=0.30), material={"grain_density": 1.2565})


def solve(law, flow, n=64, order=2, solver=None, density=None):
    case = build_case({"flow": flow, "mesh": {"n": n, "order": order},
                       "density": density or {"mode": "constant", "nu": 0.8}, "solver": solver or {}})
    slaw = SolverLaw(law, delta=case.solver.delta, P_floor=case.solver.P_floor)
    res = solve_layer(case, slaw)
    assert np.all(np.isfinite(res.u_dofs))
    return res, exact_for(case.kind, slaw, case.flow, case.density)


def incline(angle):
    return dict(kind="inclined_plane", depth=30.0, angle_deg=angle)


def deg(mu):
    return math.degrees(math.atan(mu))


@pytest.mark.parametrize("eps", [1e-3, 1e-5])
def test_angle_just_above_mu_s(eps):
    """I ~ (mu - mu_s): the shear rates are ~1e-6, so delta must be well below them (1e-12 here)."""
    law = law_of()
    res, ex = solve(law, incline(deg(0.25 * (1 + eps))), solver={"delta": 1e-12})
    assert layer_errors(res, ex)["u_max_rel"] < 1e-6


@pytest.mark.parametrize("eps", [1e-2, 1e-4, 1e-7])
def test_angle_just_below_mu_2(eps):
    """I = I_0 (mu - mu_s) / (mu_2 - mu) reaches 2.6e6 at eps = 1e-7: the residual is at round-off
    before the correction is (the tangent ~ mu' vanishes)."""
    law = law_of()
    res, ex = solve(law, incline(deg(0.70 * (1 - eps))))
    assert layer_errors(res, ex)["u_max_rel"] < 1e-5


def test_angle_at_or_above_mu_2_is_a_clear_error():
    with pytest.raises(NoSteadyFlow, match="mu_2"):
        solve(law_of(), incline(deg(0.70)))
    with pytest.raises(NoSteadyFlow, match="no steady flow"):
        solve(law_of(), dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=2.0))


def test_angle_below_mu_s_stays_at_rest():
    res, ex = solve(law_of(), incline(deg(0.2)), solver={"delta": 1e-10})
    assert np.max(np.abs(res.u_dofs)) < 1e-7  # rigid: creeping at O(delta) only


def test_tiny_friction_range():
    """mu_2 - mu_s = 1e-3: stiff, ill-posed (Barker) everywhere, but the steady layer flow still converges."""
    law = law_of(mu_s=0.30, mu_2=0.301)
    res, ex = solve(law, incline(deg(0.3005)))
    assert layer_errors(res, ex)["u_max_rel"] < 1e-5


@pytest.mark.parametrize("mode", ["constant", "dilatancy"])
def test_thin_shear_zones_in_the_chute(mode):
    """mu_2 - mu_s = 1e-3, wall friction 0.3004: shear zones 0.02 d thin along the walls of a 30 d chute.
    The plug edges are located from the statically admissible stress before solving and the mesh is
    fitted to them: 0.02 d zones are resolved by ~60 elements each."""
    law = law_of(mu_s=0.30, mu_2=0.301)
    nu = 0.8 if mode == "constant" else 0.81  # the plug has nu(0) = nu_max in dilatancy mode
    res, ex = solve(law, dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3004 / (1.2565 * nu * 1.5)),
                    n=128, density={"mode": mode, "nu": 0.8})
    assert ex.info["shear_zone_width"] == pytest.approx(0.02, rel=2e-3)
    err = layer_errors(res, ex)
    assert err["u_max_rel"] < 3e-6 and err["yield_point_abs"] < 1e-12


@pytest.mark.parametrize("V", [1e-3, 0.1])
def test_thin_shear_zone_under_the_top_wall(V):
    """Shear with gravity, mu_2 - mu_s = 1e-3: the shear zone under the top wall is 0.017 d (V = 1e-3) to
    0.066 d (V = 0.1, the friction at the wall within 1e-5 of mu_2: the shear rate is steep there and the
    mesh equidistributes its P2 error). The error at V = 1e-3 is the creep of the 30 d rigid zone,
    O(delta L / V)."""
    law = law_of(mu_s=0.30, mu_2=0.301)
    res, ex = solve(law, dict(kind="shear_gravity", H=30.0, V=V, P_wall=1.0, gravity=0.05), n=128)
    err = layer_errors(res, ex)
    assert err["u_max_rel"] < 5e-5 and err["S_max_rel"] < 1e-7
    assert 30.0 - res.yield_points[0] < 0.07
    with pytest.raises(NoSteadyFlow, match="mu_2"):
        solve(law, dict(kind="shear_gravity", H=30.0, V=1.0, P_wall=1.0, gravity=0.05), n=128)


@pytest.mark.parametrize("I_0", [1e-4, 100.0])
def test_extreme_I_0(I_0):
    law = law_of(I_0=I_0)
    res, ex = solve(law, incline(24.0))
    assert layer_errors(res, ex)["u_max_rel"] < 1e-5
    res, ex = solve(law, dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3), n=128)
    assert layer_errors(res, ex)["u_max_rel"] < 1e-5


def test_wall_velocity_beyond_the_law_is_a_clear_error():
    """I_0 = 1e-4: the friction saturates so fast that V = 3 needs S within e^-1000 of mu_2 P_wall."""
    with pytest.raises(NoSteadyFlow, match="mu_2"):
        solve(law_of(I_0=1e-4), dict(kind="shear_gravity", H=30.0, V=3.0, P_wall=1.0, gravity=0.05), n=128)


def test_regularisation_down_to_1e_10():
    law = law_of()
    res, ex = solve(law, dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3), n=128,
                    solver={"delta": 1e-10})
    assert layer_errors(res, ex)["u_max_rel"] < 1e-6


def test_free_surface_pressure_floor():
    """P -> 0 at the free surface: a tiny floor and a strongly graded mesh still give the Bagnold profile."""
    res, ex = solve(law_of(), incline(24.0), n=64, solver={"P_floor": 1e-14})
    assert layer_errors(res, ex)["u_max_rel"] < 1e-6
    prof = res.profiles()
    assert np.all(np.isfinite(prof["I"])) and np.all(np.isfinite(prof["mu"][:-1]))


def test_budget_exhausted_is_a_clear_error():
    with pytest.raises(SolverError, match="budget|did not converge"):
        solve(law_of(), dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3),
              solver={"max_total": 5})


def test_regularisation_error_is_estimated_and_delta_tightened(tmp_path, capsys):
    """Close to mu_s the default delta = 1e-9 is too large (shear rates ~ 1e-6; the error was 1e-3 at
    delta = 1e-9): the solver lowers delta itself until the a posteriori estimate is below 1e-4, and the
    estimate is the real error (within 5 %: it is the velocity of the discrete stress under the law)."""
    from pathlib import Path

    from granrheo.cli import main
    from granrheo.continuum.solve import solve_case
    from granrheo.report import regularisation_warning

    law = Path(__file__).resolve().parents[2] / "continuum" / "laws" / "reference_law.json"
    case = {"flow": incline(deg(0.25 * (1 + 1e-5))), "mesh": {"n": 64}, "density": {"mode": "constant", "nu": 0.8}}
    sol = solve_case(case, law)
    err = sol["error"]["u_max_rel"]
    assert sol["delta"] < 1e-10 and err < 1e-6 and regularisation_warning(sol) == ""
    # the one warning left is physics: I = 2e-6 is below the well-posed range of the law
    assert len(sol["warnings"]) == 1 and "ill posed" in sol["warnings"][0]
    assert sol["error_estimate"]["u_max_rel"] == pytest.approx(err, rel=0.05)
    # a rigid zone close to yielding everywhere (P nearly uniform): the creep, O(delta L / sqrt(1 - S/mu_s P)),
    # was 1e-3 of u at delta = 1e-7
    flow = dict(kind="shear_gravity", H=2.73, V=0.005, P_wall=42.0, gravity=0.0022)
    tight = {"flow": flow, "mesh": {"n": 64}, "density": {"mode": "constant", "nu": 0.75},
             "solver": {"delta": 1e-7}}
    s2 = solve_case(tight, law_of(mu_s=0.2297, mu_2=0.2320, I_0=0.65))
    assert s2["delta"] < 1e-8 and s2["error"]["u_max_rel"] < 1e-4
    assert not any("a posteriori" in w for w in s2["warnings"]), s2["warnings"]
    path = tmp_path / "case.toml"
    path.write_text('[flow]\nkind = "inclined_plane"\nangle_deg = %r\n[density]\nnu = 0.8\n[mesh]\nn = 64\n'
                    % deg(0.25 * (1 + 1e-5)))
    assert main(["solve", str(path), "--law", str(law), "--out", str(tmp_path / "o")]) == 0
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 1 and "warning" in err_lines[0] and "ill posed" in err_lines[0], err_lines


def test_shear_zone_with_the_wall_friction_at_the_edge_of_mu_2():
    """Shear with strong gravity (g = 1, V = 3): S = 0.699994 P_wall, I ~ 3e4 at the top wall and the shear
    rate ~ 1 / (distance to a point 8e-6 d above the wall): the mesh equidistributing the P2 error of the
    shear rate known before solving converges (a uniform mesh of the shear zone had 40 % error at n = 64)."""
    law = law_of()
    flow = dict(kind="shear_gravity", H=30.0, V=3.0, P_wall=1.0, gravity=1.0)
    errs = [layer_errors(*solve(law, flow, n=n))["u_max_rel"] for n in (32, 64)]
    assert errs[1] < 3e-4 and errs[0] / errs[1] > 6.0, errs
