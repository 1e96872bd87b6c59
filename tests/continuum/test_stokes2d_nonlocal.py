"""2D Stokes solver coupled with nonlocal granular fluidity (stokes2d.NonlocalStokes2D).

Manufactured solution orders, the exactness of the Newton tangent, the local limit A -> 0, the periodic
strip against the 1D nonlocal layer solver, and the case outputs. Reference law: mu_s = 0.25, mu_2 = 0.7,
I_0 = 0.4 (continuum/laws/reference_law.json).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from granrheo.config import ConfigError
from granrheo.continuum import stokes2d as S
from granrheo.laws import Nonlocal
from granrheo.continuum.law import SolverError, SolverLaw
from granrheo.continuum.solve import solve_case, solve_in_memory

CASES = Path(__file__).resolve().parents[2] / "continuum"
REFERENCE_LAW = CASES / "laws" / "reference_law.json"


def orders(ns, errs):
    return {k: -np.polyfit(np.log(ns), np.log([e[k] for e in errs]), 1)[0] for k in errs[0]}


def test_manufactured_orders_kamrin_henann(ref_law):
    """Cold start (local solve, its fluidity, Newton on (u, p, g)) on n = 3, 6, 12, 24: P2 velocity and fluidity
    converge at order 3 in L2 and 2 in H1, the P1 pressure at order 2. Measured (n = 4..32): u_L2 3.07, 3.03, 3.01;
    u_H1 1.96-2.00; p_L2 2.29, 2.06, 2.01; g_L2 2.97-3.00; g_H1 1.97-2.00 per refinement; the fitted rates are
    within 0.1 of these, so the tolerance is 0.2 on the velocity/fluidity orders."""
    law = SolverLaw(ref_law, delta=0.05, P_floor=1e-6)
    nl = Nonlocal(model="kamrin-henann", A=0.5)
    ns = [3, 6, 12, 24]
    runs = [S.solve_manufactured(law, n, amplitude=0.1, nl=nl) for n in ns]
    o = orders(ns, [r[2] for r in runs])
    assert o["u_L2"] == pytest.approx(3.0, abs=0.2)
    assert o["g_L2"] == pytest.approx(3.0, abs=0.2)
    assert o["u_H1"] == pytest.approx(2.0, abs=0.2)
    assert o["g_H1"] == pytest.approx(2.0, abs=0.2)
    assert o["p_L2"] >= 1.9
    for prob, *_ in runs:
        assert prob.log[-1]["correction"] < 1e-10 and prob.log[-1]["A"] == 0.5


def test_manufactured_orders_kamrin_koval(ref_law):
    """The Kamrin-Koval form (``A^2 lap g = |mu - mu_s| (g - g_loc)``, mu crossing mu_s inside the square): the
    same orders; measured g_L2 3.04, 3.02 per refinement (n = 4, 8, 16)."""
    law = SolverLaw(ref_law, delta=0.05, P_floor=1e-6)
    nl = Nonlocal(model="kamrin-koval", A=0.5)
    ns = [4, 8, 16]
    o = orders(ns, [S.solve_manufactured(law, n, amplitude=0.1, nl=nl)[2] for n in ns])
    assert o["u_L2"] == pytest.approx(3.0, abs=0.2) and o["g_L2"] == pytest.approx(3.0, abs=0.2)


def test_tangent_is_exact(ref_law):
    """The assembled Jacobian against a central finite difference of the residual, at a perturbed manufactured
    state (all blocks: u, p, g): the relative difference is the O(eps^2) truncation and round-off, measured
    ~1e-8 at eps = 1e-5 (a missing term of the tangent gives O(1)); and Newton from the exact interpolant
    converges quadratically (|R_{k+1}| <= C |R_k|^2; measured C < 10 until round-off)."""
    law = SolverLaw(ref_law, delta=0.05, P_floor=1e-6)
    prob, x, _, _ = S.solve_manufactured(law, 4, amplitude=0.1, nl=Nonlocal(A=0.5), warm=True)
    hist = np.array(prob.history)
    big = hist[hist > 1e-11]
    assert big.size >= 3 and np.all(big[1:] <= 10.0 * big[:-1] ** 2 + 1e-13)
    rng = np.random.default_rng(1)
    x1 = x * (1 + 0.05 * rng.standard_normal(x.size))
    J = prob.jacobian(prob._fields(x1))
    v = rng.standard_normal(x.size) * np.abs(x1)
    eps = 1e-5
    fd = (prob.residual(x1 + eps * v)[0] - prob.residual(x1 - eps * v)[0]) / (2 * eps)
    Jv = J @ v
    assert np.linalg.norm(fd - Jv) <= 1e-6 * np.linalg.norm(Jv)


def test_local_limit_strip(ref_law):
    """A -> 0 reproduces the local 2D solution: A = 0 exactly (the local solution and its fluidity); on the
    incline the difference falls with A (measured max |du| / max |u| = 3.6e-4, 5.9e-5, 1.2e-5 at A = 0.1, 0.03,
    0.01: about A^1.45, the zero-flux surface layer of width ~A); in plane shear (mu uniform) g = g_loc solves
    the nonlocal equation for any A, and the solutions agree to round-off."""
    law = SolverLaw(ref_law, delta=1e-6, P_floor=1e-8)
    kw = dict(L=2.0, H=30.0, n=16, nx=1, grading_power=2.5)
    pl, xl, _ = S.solve_strip(law, "strip_inclined_plane", **kw)
    ul = pl.split(xl)[0]
    diffs = []
    for A in (0.1, 0.03, 0.01, 0.0):
        p, x, _ = S.solve_strip(law, "strip_inclined_plane", nl=Nonlocal(A=A), **kw)
        diffs.append(np.max(np.abs(p.split(x)[0] - ul)) / np.max(np.abs(ul)))
    assert diffs[-1] < 1e-12
    assert diffs[0] < 1e-3 and diffs[2] < 3e-5
    rates = np.log(np.array(diffs[:2]) / np.array(diffs[1:3])) / np.log([0.1 / 0.03, 0.03 / 0.01])
    assert np.all(rates > 1.2)
    ps, xs, _ = S.solve_strip(law, "strip_plane_shear", L=2.0, H=30.0, n=8, nx=1)
    pn, xn, _ = S.solve_strip(law, "strip_plane_shear", L=2.0, H=30.0, n=8, nx=1, nl=Nonlocal(A=0.3))
    assert np.max(np.abs(pn.split(xn)[0] - ps.split(xs)[0])) < 1e-12 * np.max(np.abs(ps.split(xs)[0]))


def layer_1d(wall):
    """The 1D nonlocal incline (layer_nonlocal) on 256 graded P2 elements: its own error estimate (the mesh
    refined twice) is ~7e-7 in u, 1e-5-4e-5 in g, negligible against the 2D errors below."""
    over = ["mesh.n=256", "nonlocal.A=0.6", f"nonlocal.wall='{wall}'", "density.mode='constant'", "density.nu=0.8",
            "solver.delta=1e-6", "solver.P_floor=1e-8"]
    return solve_in_memory(CASES / "inclined_plane.toml", REFERENCE_LAW, over, model="nonlocal")[1]


@pytest.mark.parametrize("wall, bound_u, bound_g", [("zero-flux", 1e-4, 1.6e-3), ("fluidity", 1.3e-3, 2.5e-2)])
def test_strip_matches_1d_nonlocal_incline(ref_law, wall, bound_u, bound_g):
    """The incline on the periodic strip (n = 16, 32 cells across, graded towards the surface) against the 1D
    nonlocal layer solver: the difference is the 2D discretisation error and falls with the mesh. Measured max
    errors relative to max u, max g at n = 16, 32: zero flux u 1.2e-4, 5.0e-5, g 2.6e-3, 7.9e-4 (the free
    surface, where c ~ P^(-1/2) is integrated by Gauss points); g = 0 at the base u 9.0e-3, 6.5e-4, g 6.9e-2, 1.3e-2 (the base layer of width
    xi = A / sqrt(mu - mu_s) = 1.4 d is resolved only at n = 32). Bounds: twice the n = 32 values."""
    law = SolverLaw(ref_law, delta=1e-6, P_floor=1e-8)
    ref = layer_1d(wall)
    errs = []
    for n in (16, 32):
        prob, x, _ = S.solve_strip(law, "strip_inclined_plane", L=2.0, H=30.0, n=n, nx=1, grading_power=2.5,
                                   nl=Nonlocal(A=0.6, wall=wall))
        y, ux, _, _ = S.strip_profile(prob, x, 2.0)
        yg, g = S.line_values(prob.gb, prob.split3(x)[2])
        errs.append((np.max(np.abs(ux - np.interp(y, ref["y"], ref["u"]))) / np.max(ref["u"]),
                     np.max(np.abs(g - np.interp(yg, ref["y"], ref["g"]))) / np.max(ref["g"])))
    assert errs[1][0] < bound_u and errs[1][1] < bound_g
    assert errs[1][0] < 0.5 * errs[0][0] and errs[1][1] < 0.6 * errs[0][1]


def test_case_outputs(tmp_path):
    """solve_case of the shipped nonlocal strip: solution.json ``model``, ``nonlocal`` (with where each key came
    from), profiles.npz and field.vtu with ``g`` and ``g_loc``; g = 0 at the base (the wall fluidity). In the
    middle of the layer (11 xi from both ends) g follows g_loc ~ sqrt(H - y) up to the first nonlocal
    correction of ``A^2 g'' = (mu - mu_s) g (g / g_loc - 1)``: ``g / g_loc - 1 = -A^2 / (4 (mu - mu_s) (H - y)^2)``
    = -2.05e-3 at y = 15; measured -2.27e-3 (g_loc from the nodal projection of the stress), hence rel = 0.25."""
    sol = solve_case(CASES / "strip_inclined_plane_nonlocal.toml", REFERENCE_LAW, out_dir=tmp_path, figure=False)
    assert sol["model"] == "nonlocal" and sol["nonlocal"]["A"] == 0.6
    assert sol["nonlocal"]["origin"]["A"] == "case" and sol["nonlocal"]["wall"] == "fluidity"
    assert json.loads((tmp_path / "solution.json").read_text())["model"] == "nonlocal"
    with np.load(tmp_path / "profiles.npz") as z:
        y, g, gl = z["y"], z["g"], z["g_loc"]
    assert g[0] == 0.0
    mid = np.argmin(np.abs(y - 15.0))
    dmu = np.tan(np.radians(24.0)) - 0.25
    assert g[mid] / gl[mid] - 1 == pytest.approx(-0.6**2 / (4 * dmu * (30.0 - y[mid]) ** 2), rel=0.25)
    import meshio

    assert {"g", "g_loc"} <= set(meshio.read(tmp_path / "field.vtu").point_data)


def test_refusals(ref_law):
    """No A anywhere: one line naming nonlocal.A; Newton that cannot converge: a SolverError naming the keys to
    change (nonlocal.A, solver.delta, mesh.n)."""
    with pytest.raises(ConfigError, match="nonlocal.A"):
        solve_case(CASES / "strip_inclined_plane.toml", REFERENCE_LAW, model="nonlocal")
    law = SolverLaw(ref_law, delta=1e-6, P_floor=1e-8)
    prob, x, _ = S.solve_strip(law, "strip_inclined_plane", L=2.0, H=30.0, n=8, nx=1, grading_power=2.5,
                               nl=Nonlocal(A=0.6))
    with pytest.raises(SolverError) as exc:  # one Newton iteration from a perturbed solution cannot converge
        prob.solve(x0=x * 1.5, max_newton=1, max_refinements=0)
    msg = str(exc.value)
    assert "\n" not in msg and "nonlocal.A" in msg and "solver.delta" in msg and "mesh.n" in msg


def test_bump_rigid_zones_creep(tmp_path):
    """Shear over the bump (continuum/shear_bump.toml, delta = 1e-4), A = 0.6: where the local solution is rigid
    (mu_norm < mu_s) within 2.5 d of the flat base, the local velocity is the creep of the regularisation while
    the nonlocal fluidity is set by its diffusion from the shear band, far above delta. Measured there (30
    nodes): g from 3.6e-3 (36 delta) up, u_nonlocal / u_local from 6.1 to 24 at the nodes off the wall. Bounds:
    g > 20 delta, ratio > 3. The periodic copies (x = 0 and x = L) of g agree exactly: the projected fluidity of
    the cold start is made periodic before Newton (without it the corner node kept g = 2.4e-4 at x = L against
    9.8e-3 at x = 0)."""
    import meshio

    fields = {}
    for model, over in (("local", []), ("nonlocal", ["nonlocal.A=0.6"])):
        solve_case(CASES / "shear_bump.toml", REFERENCE_LAW, over, out_dir=tmp_path / model, figure=False,
                   model=model)
        fields[model] = meshio.read(tmp_path / model / "field.vtu")
    loc, nl = fields["local"], fields["nonlocal"]
    x, y = loc.points[:, 0], loc.points[:, 1]
    g = nl.point_data["g"]
    left, right = np.flatnonzero(x == 0.0), np.flatnonzero(x == 40.0)
    np.testing.assert_array_equal(g[left[np.argsort(y[left])]], g[right[np.argsort(y[right])]])
    rigid = (loc.point_data["mu_norm"] < 0.25) & (y <= 2.5)
    assert rigid.sum() >= 20
    assert np.min(g[rigid]) > 20 * 1e-4
    off = rigid & (loc.point_data["u"] > 0)
    assert off.sum() >= 10
    assert np.min(nl.point_data["u"][off] / loc.point_data["u"][off]) > 3.0


def test_thin_incline_stops_below_the_linearised_stopping_angle(ref_law):
    """A layer of depth h = 8 d with g = 0 at the base and zero flux at the surface: linearised about rest the
    Kamrin-Henann equation flows only if ``tan theta > mu_s + (pi A / (2 h))^2`` (MODEL.md), theta_stop = 14.78
    degrees for A = 0.6. On the strip (n = 16): 0.1 degree below, the solve ends at rest (g = 0 to round-off,
    u the creep of delta = 1e-6: measured 2.1e-6); 0.1 degree above, it flows (measured max g = 7.2e-3, u max =
    9.9e-3). Bounds: at rest g < 10 delta, flowing g > 1e-3."""
    law = SolverLaw(ref_law, delta=1e-6, P_floor=1e-8)
    h, A = 8.0, 0.6
    th_stop = np.degrees(np.arctan(0.25 + (np.pi * A / (2 * h)) ** 2))
    g_max = []
    for th in (th_stop - 0.1, th_stop + 0.1):
        prob, x, _ = S.solve_strip(law, "strip_inclined_plane", 2.0, h, 16, nx=1, angle_deg=th, grading_power=2.5,
                                   nl=Nonlocal(A=A, wall="fluidity"))
        g_max.append(float(np.max(prob.split3(x)[2])))
    assert g_max[0] < 10 * 1e-6 and g_max[1] > 1e-3
