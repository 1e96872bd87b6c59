"""Nonlocal granular fluidity in the layer flows (granrheo.continuum.layer_nonlocal): verification.

Each test asserts a property of the model (MODEL.md, "Nonlocal granular fluidity") that the solver could
fail: the local limit, the order of the finite elements on a manufactured solution, the creep tail of
shear with gravity against the linearised equation, the stopping angle of a thin incline, and the
refusals. Tolerances are stated where they are used, from the measured values (granrheo 0.1.0,
2026-12-17, these tests themselves).
"""

import math

import numpy as np
import pytest
from conftest import CASES, REFERENCE_LAW, saturating

from granrheo.config import ConfigError
from granrheo.continuum import fluidity as fl
from granrheo.continuum.cases import load_case
from granrheo.continuum.flows1d import layer_setup
from granrheo.continuum.law import SolverError
from granrheo.continuum.layer_fem import LayerFEM
from granrheo.continuum.layer_nonlocal import FluidityProblem, NonlocalLayerResult
from granrheo.continuum.solve import NONLOCAL_PROFILE_KEYS, PROFILE_KEYS, solve_case, solve_in_memory
from granrheo.laws import NONLOCAL_MODELS, Nonlocal

LAW = str(REFERENCE_LAW)  # saturating, mu_s = 0.25, mu_2 = 0.70, I_0 = 0.40
MU_S = 0.25


def _case(name):
    return str(CASES / f"{name}.toml")


def _nonlocal(name, sets, model="nonlocal"):
    return solve_in_memory(_case(name), LAW, sets, model=model)


# ------------------------------------------------------------------------------------ (a) local limit
#: flow -> (extra keys, exponent p of the approach to the local solution, max |u - u_loc| / max |u_loc| ~ A^p)
LOCAL_LIMIT = {
    # a yield point: mu - mu_s ~ k (y - y_c), inner layer of width (A^2 / k)^(1/3), g ~ g_loc there: A^(4/3)
    "vertical_chute": ([], 4.0 / 3.0),
    "shear_gravity": ([], 4.0 / 3.0),
    # g_loc ~ (depth - y)^(1/2) at the free surface: the correction A^2 g_loc'' / (mu - mu_s) integrated
    # from depth - y ~ xi ~ A: A^(3/2)
    "inclined_plane": ([], 1.5),
    # uniform mu, g = g_w at the walls: boundary layers of width xi ~ A, a velocity defect ~ A
    "plane_shear": (['nonlocal.wall="fluidity"', "nonlocal.wall_fluidity=0.2"], 1.0),
}


@pytest.mark.parametrize("name", LOCAL_LIMIT)
def test_local_limit(name):
    """A -> 0 reproduces the local solution, at the rate the boundary-layer scaling predicts.

    Measured (uniform mesh of 1024 P2 elements, constant density; the discretisation error estimate is
    below 1e-7, far below the differences): max |u - u_loc| / max |u_loc| at A = 0.05, 0.025, 0.0125 is
    4.6e-3, 1.9e-3, 8.0e-4 (chute), 1.3e-3, 5.2e-4, 2.1e-4 (shear with gravity), 1.3e-4, 4.7e-5, 1.7e-5
    (incline), 1.8e-3, 9.1e-4, 4.6e-4 (plane shear, wall fluidity 0.2); the rates over the last halving
    are 1.28, 1.32, 1.50, 0.98 against 4/3, 4/3, 3/2, 1. Tolerance 0.1 on the rate: the measured
    rates still drift towards the exponent by 0.01-0.12 per halving of A (pre-asymptotic); and A = 0 is
    the local solution to round-off.
    """
    extra, p = LOCAL_LIMIT[name]
    base = ["mesh.n=1024", 'mesh.grading="uniform"', 'density.mode="constant"'] + extra
    sol_l, loc = _nonlocal(name, base, model="local")
    scale = float(np.max(np.abs(loc["u"])))
    errs = []
    for A in (0.025, 0.0125):
        sol, prof = _nonlocal(name, base + [f"nonlocal.A={A}"])
        assert sol["model"] == "nonlocal" and not sol["at_rest"]
        errs.append(float(np.max(np.abs(np.interp(loc["y"], prof["y"], prof["u"]) - loc["u"]))) / scale)
    rate = math.log2(errs[0] / errs[1])
    assert abs(rate - p) < 0.1, (errs, rate)
    assert errs[1] < 1e-3
    sol0, prof0 = _nonlocal(name, base + ["nonlocal.A=0"])
    np.testing.assert_allclose(prof0["u"], loc["u"], rtol=0, atol=1e-12 * scale)
    assert sol0["nonlocal"]["A"] == 0.0


# ------------------------------------------------------------------------ (b) manufactured solutions
def _manufactured(kind, model, n):
    """The fluidity equation with the source that makes ``g_ex`` exact, on a uniform mesh of ``n`` P2
    elements: returns the relative max errors of g, of u and of S_0 (on 10 points per element)."""
    law = saturating()
    rho = law.grain_density * 0.8
    if kind == "vertical_chute":
        L, P, grav = 20.0, 10.0, 0.3
        flow = {"kind": kind, "W": L, "P_wall": P, "gravity": grav}
        S0 = rho * grav * L / 2
        P_of = lambda y: np.full_like(y, P)  # noqa: E731
        S_of = lambda y: S0 - rho * grav * y  # noqa: E731
        g_ex = lambda y: 0.2 * (1 + 0.5 * np.cos(2 * np.pi * y / L))  # noqa: E731  zero flux at both walls
        g_ex2 = lambda y: -0.1 * (2 * np.pi / L) ** 2 * np.cos(2 * np.pi * y / L)  # noqa: E731
        nl = Nonlocal(A=0.7, model=model)
    else:
        L, P, grav = 20.0, 1.0, 0.05
        flow = {"kind": kind, "H": L, "V": 1.0, "P_wall": P, "gravity": grav}
        S0 = 0.3
        P_of = lambda y: P + rho * grav * (L - y)  # noqa: E731
        S_of = lambda y: np.full_like(y, S0)  # noqa: E731
        g_ex = lambda y: 0.05 + 0.3 * np.sin(np.pi * y / L)  # noqa: E731  g = 0.05 at both walls
        g_ex2 = lambda y: -0.3 * (np.pi / L) ** 2 * np.sin(np.pi * y / L)  # noqa: E731
        nl = Nonlocal(A=0.7, model=model, wall="fluidity", wall_fluidity=0.05)
    xg, wg = np.polynomial.legendre.leggauss(60)

    def u_ex(y):
        t = 0.5 * np.asarray(y)[:, None] * (xg + 1.0)
        return (0.5 * np.asarray(y)[:, None] * wg * g_ex(t) * S_of(t) / P_of(t)).sum(axis=1)

    if kind == "shear_gravity":
        flow["V"] = float(u_ex(np.array([L]))[0])
    case = load_case({"flow": flow, "density": {"nu": 0.8}, "mesh": {"n": n, "grading": "uniform"}})
    from granrheo.continuum.law import SolverLaw

    slaw = SolverLaw(law)
    fem = LayerFEM(layer_setup(case, slaw), np.linspace(0.0, L, n + 1), 2, slaw, case.density, case.solver)
    prob = FluidityProblem(fem, slaw, nl, case)
    prob.forcing = lambda y: (fl.source(slaw, model, np.abs(S_of(y)) / P_of(y), P_of(y), g_ex(y))[0]  # noqa: E731
                              - nl.A**2 * g_ex2(y))
    g, S, _, _, _ = prob.newton(1.3 * g_ex(fem.basis.doflocs[0]), 1.2 * S0, 0.8, 1e-13, 60)
    res = NonlocalLayerResult(fem, g, S, 0.8, slaw, nl, False)
    y = res.sample_points(10)
    ue = u_ex(y)
    return (float(np.max(np.abs(res.fluidity(y) - g_ex(y))) / np.max(g_ex(y))),
            float(np.max(np.abs(res.velocity(y) - ue)) / np.max(np.abs(ue))), abs(S - S0) / S0)


@pytest.mark.parametrize("model", NONLOCAL_MODELS)
@pytest.mark.parametrize("kind", ["vertical_chute", "shear_gravity"])
def test_manufactured_solution_converges_at_the_fe_order(kind, model):
    """P2: g converges as h^3; u = int g mu and S_0 (the shear flows: the bordered unknown closed by
    u(H) = V) as h^4 (the integral of the P2 error superconverges). The chute has zero flux at both
    walls (natural condition, |mu| with its kink at the centre, a node there), shear with gravity the
    wall fluidity (Dirichlet). Measured rates over n = 16, 32, 64: g 2.99-3.00, u 3.93-4.10, S_0
    4.00-4.04 for both forms; tolerance: within 0.15 of 3 and 4 (the largest measured departure is 0.10,
    u of Kamrin-Koval in the chute)."""
    errs = np.array([_manufactured(kind, model, n) for n in (16, 32, 64)])
    rates = np.log2(errs[:-1] / errs[1:])
    assert np.all(np.abs(rates[:, 0] - 3.0) < 0.15), rates
    assert np.all(np.abs(rates[:, 1] - 4.0) < 0.15), rates
    if kind == "shear_gravity":
        assert np.all(np.abs(rates[:, 2] - 4.0) < 0.15), rates
    assert errs[-1, 0] < 1e-5


# ---------------------------------------------------------------------------- (c) the creep tail
@pytest.mark.parametrize("model", NONLOCAL_MODELS)
def test_shear_gravity_creep_tail_decays_with_the_local_cooperativity_length(model):
    """Below the yield depth (mu < mu_s) the fluidity is small, the linearised equation is
    ``A^2 g'' = (mu_s - mu) g`` and g decays downwards as ``k^(-1/2) exp(int k)``, ``k = 1 / xi =
    sqrt(mu_s - mu) / A`` (WKB), so ``d ln g / dy = k - k' / (2 k)``. A 60 d layer (the shipped shear with
    gravity, deepened: yield point at y = 40, the bottom wall's zero flux 8 d below the window, whose
    reflection is ~exp(-2 int k) < 1e-4), A = 0.6, 256 P2 elements.

    Measured over the window y in [8, 28] (mu_s - mu from 0.11 down to 0.06; g falls by 4 decades over the
    tail): the fitted slope of ln g is 0.4694 (KH; 0.4703 KK) against the mean of 1/xi 0.4539 (3.4 %) and
    of the WKB rate 0.4663 (0.7 %); pointwise ``d ln g/dy`` is within 0.34 % (KH; 0.41 % KK) of the WKB
    rate and within 0.7-3.5 % of 1/xi. Tolerances: 1.5 % on the fit against WKB, 1 % pointwise (about
    twice the measured), and the first-order rate 1/xi within 5 %.
    """
    A = 0.6
    sol, p = _nonlocal("shear_gravity", ["flow.H=60", 'density.mode="constant"', "mesh.n=256",
                                         'mesh.grading="uniform"', f"nonlocal.A={A}", f'nonlocal.model="{model}"'])
    _, loc = _nonlocal("shear_gravity", ["flow.H=60", 'density.mode="constant"', "mesh.n=256"], model="local")
    y, g, mu = p["y"], p["g"], p["mu"]
    k = np.sqrt(np.maximum(MU_S - mu, 0.0)) / A
    win = (y >= 8.0) & (y <= 28.0)
    assert np.all(mu[win] < MU_S - 0.05)
    assert g[win].max() / g[win].min() > 100  # at least two decades of creep
    # local mu(I) is rigid there (its shear rate under the law is 0; the FE u creeps by the regularisation)
    assert np.all(loc["gamma_dot"][(loc["y"] >= 8.0) & (loc["y"] <= 28.0)] == 0.0)
    assert np.all(np.diff(p["u"][win]) > 0)  # the nonlocal layer creeps
    dlng = np.gradient(np.log(g), y)
    wkb = k - np.gradient(k, y) / (2 * k)
    assert np.max(np.abs(dlng[win] / wkb[win] - 1)) < 0.01
    slope = np.polyfit(y[win], np.log(g[win]), 1)[0]
    span = y[win][-1] - y[win][0]
    assert abs(slope / (np.trapezoid(wkb[win], y[win]) / span) - 1) < 0.015
    assert abs(slope / np.mean(k[win]) - 1) < 0.05


# -------------------------------------------------------------------------- (d) the stopping angle
@pytest.mark.parametrize("depth", [4.0, 16.0])
def test_thin_incline_stops_below_the_linear_stability_angle(depth):
    """g = 0 at the base (wall fluidity 0), zero flux at the surface: rest loses stability, and a flow
    appears, at ``tan theta = mu_s + (pi/2 A d / h)^2`` (the lowest mode sin(pi y / 2h) of
    ``A^2 g'' = (mu_s - mu) g``; MODEL.md). Bracketed by bisection on whether the solve flows (Newton on
    the flowing branch; at rest only where rest is stable), to 1e-7 in tan theta: the bracket must hold the
    prediction to within 1e-7 (1 + (mu - mu_s)) (measured: the brackets [-4.6e-8, +3.1e-8] about the
    prediction for depths 4, 8, 16 on 64 graded P2 elements). The flowing branch itself, independently:
    max u grows linearly from the onset (u_max at 2e-4 above it over u_max at 1e-4: 2.0009, 2.0022, 2.0074
    for depths 4, 8, 16; tolerance 1 %), and the zero of the parabola through u_max at 1, 2, 3 x 1e-4 above
    the prediction is within 1e-8 of it (measured 4.7e-10, 7.4e-11, 1.4e-9)."""
    A = 0.6
    pred = MU_S + (math.pi / 2 * A / depth) ** 2
    base = [f"flow.depth={depth}", 'density.mode="constant"', "mesh.n=64", f"nonlocal.A={A}",
            'nonlocal.wall="fluidity"', "nonlocal.wall_fluidity=0"]

    def solve(mu):
        return _nonlocal("inclined_plane", base + [f"flow.angle_deg={math.degrees(math.atan(mu))!r}"])[0]

    lo, hi = pred - 0.013, pred + 0.007
    assert solve(lo)["at_rest"] and not solve(hi)["at_rest"]
    while hi - lo > 1e-7:
        m = 0.5 * (lo + hi)
        if solve(m)["at_rest"]:
            lo = m
        else:
            hi = m
    tol = 1e-7 * (1 + (pred - MU_S))
    assert lo - tol <= pred <= hi + tol, (lo, pred, hi)
    d = np.array([1e-4, 2e-4, 3e-4])
    u = np.array([solve(pred + x)["u_max"] for x in d])
    assert u[0] > 0 and abs(u[1] / u[0] - 2) < 0.01
    roots = np.roots(np.polyfit(d, u, 2))
    onset = pred + roots[np.argmin(np.abs(roots))].real
    assert abs(onset - pred) < 1e-8
    rest = solve(pred - 1e-5)
    assert rest["at_rest"] and rest["u_max"] == 0.0 and rest["rest_eigenvalue"] > 0
    assert any("at rest" in w for w in rest["warnings"])
    # the local law flows at the same angle (it has no stopping depth)
    local = solve_in_memory(_case("inclined_plane"), LAW, base[:3] + [f"flow.angle_deg="
                            f"{math.degrees(math.atan(pred - 1e-5))!r}"], model="local")[0]
    assert local["u_max"] > 0


# --------------------------------------------------------------------------- (e) refusals and keys
def test_refusals_name_the_key():
    bad = [(["nonlocal.A=-0.5"], r"nonlocal\.A = -0\.5 is out of range"),
           (['nonlocal.model="kamrin"'], r"nonlocal\.model = 'kamrin' is not allowed"),
           (['nonlocal.wall="rough"'], r"nonlocal\.wall = 'rough' is not allowed"),
           (['nonlocal.surface="fluidity"'], r"nonlocal\.surface = 'fluidity' is not allowed"),
           (["nonlocal.Amp=0.5"], r"unknown key nonlocal\.Amp \(known keys in \[nonlocal\]: A, "),
           (['solver.model="nonloc"'], r"solver\.model = 'nonloc' is not allowed"),
           ([], r"nonlocal\.A is missing")]
    for sets, msg in bad:
        with pytest.raises(ConfigError, match=msg) as exc:
            solve_in_memory(_case("vertical_chute"), LAW, sets, model="nonlocal")
        assert "\n" not in str(exc.value) and str(exc.value).startswith(_case("vertical_chute"))
    with pytest.raises(ConfigError, match=r"--model 'nonlocl' is not allowed"):
        solve_in_memory(_case("vertical_chute"), LAW, ["nonlocal.A=0.5"], model="nonlocl")
    # where Newton cannot converge the message names the key to change
    with pytest.raises(SolverError, match=r"solver\.max_newton") as exc:
        solve_in_memory(_case("shear_gravity"), LAW, ["nonlocal.A=0.6", "solver.max_newton=1"], model="nonlocal")
    assert "\n" not in str(exc.value)


def test_A_from_the_law_and_the_case_and_what_a_solve_writes(tmp_path):
    """A from LAW.json's nonlocal block unless the case gives it; solution.json records the resolved table
    and each key's origin; profiles.npz gains g and g_loc, with gamma_dot = g mu."""
    import json

    law = json.loads(REFERENCE_LAW.read_text())
    law["nonlocal"] = {"model": "kamrin-henann", "A": 0.5, "A_err": 0.04, "wall": "zero-flux",
                       "wall_fluidity": None, "surface": "zero-flux", "fitted_on": ["runs/x"], "source": "test"}
    sol, prof = solve_in_memory(_case("vertical_chute"), law, [], model="nonlocal")
    assert sol["nonlocal"]["A"] == 0.5 and sol["nonlocal"]["origin"]["A"] == "LAW.json"
    sol2, _ = solve_in_memory(_case("vertical_chute"), law, ["nonlocal.A=0.7"], model="nonlocal")
    assert sol2["nonlocal"]["A"] == 0.7 and sol2["nonlocal"]["origin"]["A"] == "case"
    assert sol2["nonlocal"]["A_err"] == 0.04 and sol2["nonlocal"]["origin"]["A_err"] == "LAW.json"
    assert set(prof) == set(PROFILE_KEYS) | set(NONLOCAL_PROFILE_KEYS)
    np.testing.assert_allclose(prof["gamma_dot"], prof["g"] * prof["mu"], rtol=1e-14)
    # a local solve of the same law ignores the block and keeps its keys
    sol_l, prof_l = solve_in_memory(_case("vertical_chute"), law, [])
    assert sol_l["model"] == "local" and "nonlocal" not in sol_l and "g" not in prof_l
    out = tmp_path / "chute"
    sol3 = solve_case(_case("vertical_chute"), law, ["solver.model='nonlocal'"], out_dir=out, figure=False)
    written = json.loads((out / "solution.json").read_text())
    assert written["model"] == "nonlocal" and written["nonlocal"]["origin"]["model"] == "LAW.json"
    with np.load(out / "profiles.npz") as z:
        assert "g" in z.files and "g_loc" in z.files
        np.testing.assert_allclose(z["u"], prof["u"], rtol=1e-12, atol=1e-14)
    assert sol3["error_estimate"]["u_max_rel"] < 1e-6
    # the chute is symmetric: u(W) = 0 as at the base, and the flux is int u
    assert abs(prof["u"][-1]) < 1e-12 * np.max(prof["u"])
    assert sol["flux"] == pytest.approx(np.trapezoid(prof["u"], prof["y"]), rel=1e-3)


@pytest.mark.parametrize("model", NONLOCAL_MODELS)
@pytest.mark.parametrize("name", ["shear_gravity", "vertical_chute", "inclined_plane"])
def test_newton_tangent_is_exact(name, model):
    """The assembled tangent (the bordered one with S_0 for shear with gravity) equals the central
    difference of the residual, step 1e-6 relative: agreement to 1e-7 of the largest entry (truncation
    1e-12, round-off 1e-10 relative)."""
    case = load_case(_case(name), ['density.mode="constant"', "mesh.n=8"])
    from granrheo.continuum.law import SolverLaw
    from granrheo.laws import load_law

    slaw = SolverLaw(load_law(REFERENCE_LAW))
    setup = layer_setup(case, slaw)
    fem = LayerFEM(setup, np.linspace(0.0, setup.L, 9), 2, slaw, case.density, case.solver)
    prob = FluidityProblem(fem, slaw, Nonlocal(A=0.6, model=model), case)
    rng = np.random.default_rng(3)
    g = 0.2 + 0.3 * rng.random(fem.basis.N)
    S0 = prob.chute_S0(fem.fields(0.8)[3]) if name == "vertical_chute" else 0.45
    P_q, mu_q, _ = prob.stress(0.8, S0)
    r = prob.residual(g, S0, P_q, mu_q)
    J = prob._matrix(r["K"]).toarray()
    h = 1e-6
    fd = np.zeros_like(J)
    for j, dof in enumerate(prob.free):
        e = np.zeros_like(g)
        e[dof] = h * g[dof]
        rp = prob.residual(g + e, S0, P_q, mu_q, with_tangent=False)["R"][prob.free]
        rm = prob.residual(g - e, S0, P_q, mu_q, with_tangent=False)["R"][prob.free]
        fd[:, j] = (rp - rm) / (2 * h * g[dof])
    assert np.max(np.abs(J - fd)) < 1e-7 * np.max(np.abs(J))
    if prob.has_S0:
        dS = 1e-6 * S0

        def at(S):
            Pq, mq, _ = prob.stress(0.8, S)
            return prob.residual(g, S, Pq, mq, with_tangent=False)

        rp, rm = at(S0 + dS), at(S0 - dS)
        col = (rp["R"] - rm["R"]) / (2 * dS)
        np.testing.assert_allclose(r["b"][prob.free], col[prob.free], rtol=0, atol=1e-7 * np.max(np.abs(col)))
        assert r["d"] == pytest.approx((rp["rc"] - rm["rc"]) / (2 * dS), rel=1e-7)
        row = np.array([(prob.residual(g + h * g[d] * (np.arange(g.size) == d), S0, P_q, mu_q, False)["rc"]
                         - prob.residual(g - h * g[d] * (np.arange(g.size) == d), S0, P_q, mu_q, False)["rc"])
                        / (2 * h * g[d]) for d in prob.free])
        np.testing.assert_allclose(r["c"][prob.free], row, rtol=0, atol=1e-7 * np.max(np.abs(row)))


@pytest.mark.parametrize("name, model", [("inclined_plane", "kamrin-henann"), ("vertical_chute", "kamrin-koval"),
                                         ("shear_gravity", "kamrin-koval")])
def test_shipped_layers_converge_at_the_fe_order_and_the_estimate_tracks_the_error(name, model):
    """The shipped cases (graded meshes, constant density, A = 0.6) against the same solve on 1024 elements.

    The incline's Kamrin-Henann coefficient ``c ~ 1/sqrt(P)`` is singular at the free surface: Gauss
    points integrate it to O(h^(1/2)) of the surface element (measured with them: rate 1.3, 2.4e-6 at
    n = 256, the estimate three times too small); the mapped quadrature of the surface element keeps the
    order. Kamrin-Koval has kinks at |mu| = mu_s (its |mu - mu_s| and g_loc): nodes there (graded meshes)
    keep the order in the chute and in shear with gravity (measured 1.3-2.7 without them).
    Measured rates over n = 32, 64, 128: 3.2-4.0; errors at n = 128: 1.0e-7, 3.0e-7, 1.2e-7; estimate /
    error 1.001-1.016. Tolerances: rate > 3 (P2 with its u superconvergent as int g mu: 3 to 4), estimate
    within 20 % of the error (it is the difference from the mesh refined twice, error (1 - 2^-p) for
    rate p >= 3: within 13 %)."""
    import warnings

    from granrheo.continuum.law import SolverLaw
    from granrheo.continuum.layer_nonlocal import solve_layer_nonlocal
    from granrheo.laws import load_law

    slaw = SolverLaw(load_law(REFERENCE_LAW))
    nl = Nonlocal(A=0.6, model=model)

    def run(n):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return solve_layer_nonlocal(load_case(_case(name), [f"mesh.n={n}", 'density.mode="constant"']), slaw, nl)

    ref = run(1024)
    errs, ests = [], []
    for n in (32, 64, 128):
        r = run(n)
        y = r.sample_points(8)
        u_ref = ref.velocity(y)
        errs.append(float(np.max(np.abs(r.velocity(y) - u_ref)) / np.max(np.abs(u_ref))))
        ests.append(r.error_estimate["u_max_rel"])
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 3.0), (errs, rates)
    assert np.all(np.abs(np.array(ests) / np.array(errs) - 1) < 0.2), (ests, errs)


def test_command_line_model_switch(tmp_path, capsys):
    """``granrheo solve --model nonlocal`` solves the case's flow with the fluidity and says so; a bad
    ``--model`` is refused by argparse (exit 2); a nonlocal case file solves nonlocal without the flag and
    local with ``--model local``."""
    import json

    from granrheo.cli import main

    out = tmp_path / "nl"
    assert main(["solve", _case("vertical_chute"), "--law", LAW, "--model", "nonlocal", "--set", "nonlocal.A=0.6",
                 "--out", str(out)]) == 0
    assert "nonlocal, A = 0.6" in capsys.readouterr().out
    sol = json.loads((out / "solution.json").read_text())
    assert sol["model"] == "nonlocal" and sol["nonlocal"]["origin"]["A"] == "case"
    with pytest.raises(SystemExit) as exc:
        main(["solve", _case("vertical_chute"), "--law", LAW, "--model", "nonlocl", "--out", str(out)])
    assert exc.value.code == 2
    for flag, model in (([], "nonlocal"), (["--model", "local"], "local")):
        o = tmp_path / model
        assert main(["solve", _case("thin_incline_nonlocal"), "--law", LAW, "--out", str(o), "--quiet"] + flag) == 0
        assert json.loads((o / "solution.json").read_text())["model"] == model


def test_random_nonlocal_layers_solve_or_refuse_in_one_line():
    """40 random nonlocal layer cases (seeded: flows, loadings over decades, both densities, P1/P2, coarse
    meshes, A from 0 to 10, both forms and wall conditions): each is a solve with finite u and g, one-line
    warnings and a flux, or a one-line ConfigError / SolverError; never another exception. (Measured
    on seeds 0 and 1, 60 cases each: 3 SolverErrors, all on meshes of 5-48 elements against boundary
    layers of xi ~ 0.01-0.1 d.)"""
    rng = np.random.default_rng(7)
    outcomes = {"solved": 0, "refused": 0}
    for _ in range(40):
        kind = str(rng.choice(["plane_shear", "shear_gravity", "inclined_plane", "vertical_chute"]))
        flow = {"kind": kind}
        if kind in ("plane_shear", "shear_gravity"):
            flow.update(H=float(rng.uniform(1, 200)), V=float(10 ** rng.uniform(-3, 3)),
                        P_wall=float(10 ** rng.uniform(-3, 3)))
            if kind == "shear_gravity":
                flow["gravity"] = float(rng.uniform(0, 10))
        elif kind == "inclined_plane":
            flow.update(depth=float(rng.uniform(1, 200)), angle_deg=float(rng.uniform(0.5, 40)),
                        gravity=float(10 ** rng.uniform(-2, 1)))
        else:
            flow.update(W=float(rng.uniform(1, 200)), P_wall=float(10 ** rng.uniform(-3, 3)),
                        gravity=float(10 ** rng.uniform(-3, 1)))
        wall = str(rng.choice(["zero-flux", "fluidity"]))
        nl = {"A": float(rng.choice([0.0, 1e-3, 0.1, 0.6, 2.0, 10.0])),
              "model": str(rng.choice(list(NONLOCAL_MODELS))), "wall": wall}
        if wall == "fluidity":
            nl["wall_fluidity"] = float(rng.choice([0.0, 0.01, 1.0]))
        case = {"name": "random", "flow": flow,
                "density": [{"mode": "constant", "nu": 0.8}, {"mode": "dilatancy"}][int(rng.integers(2))],
                "mesh": {"n": int(rng.choice([4, 5, 16, 32, 48])), "order": int(rng.choice([1, 2])),
                         "grading": str(rng.choice(["uniform", "graded"]))},
                "solver": {"model": "nonlocal"}, "nonlocal": nl}
        try:
            sol, prof = solve_in_memory(case, LAW)
        except (ConfigError, SolverError) as exc:
            assert "\n" not in str(exc) and str(exc)
            outcomes["refused"] += 1
            continue
        assert np.all(np.isfinite(prof["u"])) and np.all(np.isfinite(prof["g"])), case
        assert all("\n" not in w for w in sol["warnings"]) and math.isfinite(sol["flux"])
        assert sol["at_rest"] or sol["u_max"] > 0
        outcomes["solved"] += 1
    assert outcomes["solved"] >= 20, outcomes
