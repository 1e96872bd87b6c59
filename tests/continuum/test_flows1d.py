"""Layer flows on MeshLine against the exact solutions: agreement, observed orders, density modes."""

import math

import numpy as np
import pytest

from granrheo.continuum.cases import build_case
from granrheo.continuum.exact import exact_for
from granrheo.continuum.flows1d import solve_layer
from granrheo.continuum.law import SolverLaw
from granrheo.continuum.solve import layer_errors

FLOWS = {
    "plane_shear": dict(kind="plane_shear", H=30.0, V=3.0, P_wall=1.0),
    "shear_gravity": dict(kind="shear_gravity", H=30.0, V=3.0, P_wall=1.0, gravity=0.05),
    "inclined_plane": dict(kind="inclined_plane", depth=30.0, angle_deg=24.0),
    "vertical_chute": dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3),
}


def run(law, flow, n, order, grading="graded", density=None, solver=None):
    case = build_case({"flow": flow, "density": density or {"mode": "constant", "nu": 0.8},
                       "mesh": {"n": n, "order": order, "grading": grading}, "solver": solver or {}})
    slaw = SolverLaw(law, delta=case.solver.delta, P_floor=case.solver.P_floor)
    res = solve_layer(case, slaw)
    ex = exact_for(case.kind, slaw, case.flow, case.density)
    return res, ex, layer_errors(res, ex)


def observed_order(ns, errs):
    return -np.polyfit(np.log(ns), np.log(errs), 1)[0]


def test_plane_shear_recovers_mu_of_I(ref_law):
    res, ex, err = run(ref_law, FLOWS["plane_shear"], 8, 1, "uniform")
    I = 3.0 / 30.0
    law = SolverLaw(ref_law)
    assert err["u_max_rel"] < 1e-12
    np.testing.assert_allclose(res.tau_nodes, float(law.mu(I)) * 1.0, rtol=1e-12)
    prof = res.profiles()
    np.testing.assert_allclose(prof["I"], I, rtol=1e-10)
    np.testing.assert_allclose(prof["mu"], float(law.mu(I)), rtol=1e-12)


@pytest.mark.parametrize("order,grading,expected", [
    (1, "uniform", 1.5),   # u ~ (depth - y)^{3/2} at the free surface: h^{3/2} in max norm
    (2, "uniform", 1.5),
    (1, "graded", 2.0),    # power grading p = 2.5 restores the optimal orders
    (2, "graded", 3.0),
])
def test_inclined_plane_orders(ref_law, order, grading, expected):
    ns = [16, 32, 64]
    errs = [run(ref_law, FLOWS["inclined_plane"], n, order, grading)[2]["u_max_rel"] for n in ns]
    p = observed_order(ns, errs)
    assert p == pytest.approx(expected, abs=0.25), (errs, p)


@pytest.mark.parametrize("kind", ["shear_gravity", "vertical_chute"])
@pytest.mark.parametrize("order,grading,expected", [
    (1, "uniform", 2.0),
    (2, "uniform", None),  # u'' jumps at the yield point inside an element: P2 limited to ~h^2, erratic
    (1, "graded", 2.0),
    (2, "graded", 3.0),    # a node on the yield point: optimal h^3
])
def test_yield_flows_orders(ref_law, kind, order, grading, expected):
    ns = [32, 64, 128]
    errs = [run(ref_law, FLOWS[kind], n, order, grading)[2]["u_max_rel"] for n in ns]
    p = observed_order(ns, errs)
    if expected is None:
        assert p > 1.4, (errs, p)
    else:
        assert p == pytest.approx(expected, abs=0.35), (errs, p)


def test_yield_point_and_stress_exact(ref_law):
    res, ex, err = run(ref_law, FLOWS["vertical_chute"], 64, 2)
    assert err["yield_point_abs"] < 1e-6
    assert err["S_max_rel"] < 1e-9  # the stress is statically determined
    prof = res.profiles()
    mid = np.abs(prof["y"] - 15.0) < 8.0
    assert np.max(np.abs(prof["gamma_dot"][mid])) < 1e-7  # the plug does not shear (up to delta)


@pytest.mark.parametrize("kind", ["plane_shear", "inclined_plane", "vertical_chute", "shear_gravity"])
def test_dilatancy_mode(ref_law, kind):
    """density.mode = "dilatancy" (nu = nu(I) at every quadrature point, P integrated from it) against the
    exact solutions (closed form for plane shear and the incline, ODE/quadrature for the other two)."""
    res, ex, err = run(ref_law, FLOWS[kind], 64, 2, density={"mode": "dilatancy"})
    assert err["u_max_rel"] < 2e-6
    assert err["P_max_rel"] < 1e-6
    assert err["S_max_rel"] < 1e-6
    prof = res.profiles()
    law = SolverLaw(ref_law)
    # the solid fraction is the law's at the local I (up to the regularisation)
    inner = (prof["y"] < 25) & (prof["I"] > 1e-6)
    np.testing.assert_allclose(prof["nu"][inner], law.nu(prof["I"][inner]), atol=1e-10)
    if kind == "inclined_plane":
        I = law.I_of_mu(math.tan(math.radians(24.0)))
        np.testing.assert_allclose(prof["nu"][inner], 0.81 - 0.30 * I, atol=2e-5)
    if kind == "plane_shear":
        I = 3.0 / 30.0
        np.testing.assert_allclose(prof["nu"], 0.81 - 0.30 * I, rtol=1e-12)
        assert err["u_max_rel"] < 1e-12
    if kind in ("vertical_chute", "shear_gravity"):  # the plug / rigid zone is at nu(0) = nu_max
        rigid = prof["I"] < 1e-8
        assert rigid.sum() >= 3
        np.testing.assert_allclose(prof["nu"][rigid], 0.81, atol=1e-6)


@pytest.mark.parametrize("kind", ["shear_gravity", "inclined_plane", "vertical_chute"])
def test_target_accuracy(ref_law, kind):
    """Relative max error below 1e-6 on the shipped mesh sizes (P2, graded). The time of these solves is
    measured in benchmarks/continuum_work_precision.py (docs/continuum.md), not here."""
    n = {"shear_gravity": 128, "inclined_plane": 64, "vertical_chute": 128}[kind]
    res, ex, err = run(ref_law, FLOWS[kind], n, 2)
    assert err["u_max_rel"] < 1e-6
