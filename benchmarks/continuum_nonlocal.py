"""Nonlocal granular fluidity in the layer flows: error against run time, and the Henann-Kamrin anchor.

Work-precision, one line per run::

    nonlocal flow=... model=... density=... n=... err_max=... estimate=... wall_s=... iterations=...

``err_max = max |u_h - u_ref| / max |u_ref|`` on 8 points per element against the same solve on 4096
elements; ``estimate`` the solver's own (``error_estimate.u_max_rel``: the difference from the mesh
refined twice); ``wall_s`` the wall time of ``solve_layer_nonlocal`` (both meshes and the estimate; best of
``--repeat``), with ``nonlocal.A = 0.6`` on the shipped cases of continuum/. Then the first mesh of each
flow whose error is below 1e-6::

    nonlocal to-1e-6 flow=... n=... wall_s=...

Anchor: the steady shear with gravity of HenannResearchGroup/NonlocalGranularRheology (ShearGrav_3D.inp:
glass beads mu_s = 0.3819, b = 0.9377, A = 0.48, solid fraction 0.62, depth 20 d, top pressure
6.67 nu rho_s g d, top plate at 1e-3 sqrt(g d), zero fluidity flux at both walls; their UEL solves the
Kamrin-Koval form with xi capped at 1000 d within (5/4 A / 1000)^2 of mu_s) in units d = rho_s = g = 1:
our finite elements (Kamrin-Koval, no cap) against an independent collocation solve of their equations
with their cap (scipy.integrate.solve_bvp, tolerance 1e-10)::

    anchor henann-shear-gravity n=... S_rel=... u_max_rel=... g_max_rel=...

    python benchmarks/continuum_nonlocal.py [--quick] [--repeat 3]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from granrheo.continuum.cases import load_case
from granrheo.continuum.law import SolverLaw
from granrheo.continuum.layer_nonlocal import solve_layer_nonlocal
from granrheo.laws import Law, LinearFriction, Nonlocal, load_law

ROOT = Path(__file__).resolve().parents[1]
LAW = ROOT / "continuum" / "laws" / "reference_law.json"
FLOWS = ("plane_shear", "shear_gravity", "inclined_plane", "vertical_chute")


def _solve(law, flow, density, n, model, repeat, wall="zero-flux"):
    sets = [f"mesh.n={n}", f"density.mode={density!r}"]
    if flow == "plane_shear":  # uniform mu: with zero flux the nonlocal solution is the local one
        wall = "fluidity"
    case = load_case(ROOT / "continuum" / f"{flow}.toml", sets)
    slaw = SolverLaw(law, delta=case.solver.delta, P_floor=case.solver.P_floor)
    nl = Nonlocal(A=0.6, model=model, wall=wall, wall_fluidity=0.1 if wall == "fluidity" else None)
    best, res = np.inf, None
    for _ in range(repeat):
        res = solve_layer_nonlocal(case, slaw, nl)
        best = min(best, res.wall_time_s)
    return res, best


def work_precision(law, ns, repeat):
    for flow in FLOWS:
        for model in ("kamrin-henann", "kamrin-koval"):
            for density in ("constant", "dilatancy"):
                ref, _ = _solve(law, flow, density, 4096, model, 1)
                done = False
                for n in ns:
                    res, wall = _solve(law, flow, density, n, model, repeat)
                    y = res.sample_points(8)
                    u_ref = ref.velocity(y)
                    err = float(np.max(np.abs(res.velocity(y) - u_ref)) / np.max(np.abs(u_ref)))
                    print(f"nonlocal flow={flow} model={model} density={density} n={n} err_max={err:.2e} "
                          f"estimate={res.error_estimate['u_max_rel']:.2e} wall_s={wall:.4f} "
                          f"iterations={res.iterations}", flush=True)
                    if err <= 1e-6 and not done:
                        print(f"nonlocal to-1e-6 flow={flow} model={model} density={density} n={n} "
                              f"wall_s={wall:.4f}", flush=True)
                        done = True


def henann_anchor(n: int = 256):
    """Henann & Kamrin's ShearGrav_3D case: our FE against solve_bvp of their equations (with their cap)."""
    from scipy.integrate import solve_bvp

    from granrheo.continuum.solve import solve_in_memory

    mus, b, A, nu, H, V = 0.3819, 0.9377, 0.48, 0.62, 20.0, 1e-3
    P_top = 6.67 * nu
    law = Law(friction=LinearFriction(mu_min=mus, b=b), material={"grain_density": 1.0})
    case = {"name": "henann_shear_gravity",
            "flow": {"kind": "shear_gravity", "H": H, "V": V, "P_wall": P_top, "gravity": 1.0},
            "density": {"mode": "constant", "nu": nu}, "mesh": {"n": n, "grading": "uniform"},
            "solver": {"model": "nonlocal"}, "nonlocal": {"model": "kamrin-koval", "A": A, "wall": "zero-flux"}}
    sol, p = solve_in_memory(case, law)

    def xi(mu):  # uel_granular_nonlocal_3D.for: xi = A d / sqrt|mu - mu_s|, a quadratic cap of 1000 d near mu_s
        xicap = 1000.0
        delmu = (1.25 * A / xicap) ** 2
        ac = 0.25 * A / ((1.25 * A / xicap) ** 5)
        dm = mu - mus
        return np.where(np.abs(dm) > delmu, A / np.sqrt(np.abs(dm) + 1e-300), xicap - ac * dm**2)

    def P(y):
        return P_top + nu * (H - y)

    def rhs(y, Y, prm):
        mu = prm[0] / P(y)
        gl = np.where(mu > mus, np.sqrt(P(y)) / b * (1 - mus / mu), 0.0)
        return np.vstack([Y[1], (Y[0] - gl) / xi(mu) ** 2, Y[0] * mu])

    def bc(Ya, Yb, prm):
        return np.array([Ya[1], Yb[1], Ya[2], Yb[2] - V])

    yy = np.linspace(0.0, H, 400)
    g0 = np.interp(yy, p["y"], p["g"])
    start = np.vstack([1.1 * g0, np.gradient(1.1 * g0, yy), np.interp(yy, p["y"], p["u"])])
    r = solve_bvp(rhs, bc, yy, start, p=[1.01 * sol["S_base"]], tol=1e-10, max_nodes=200000)
    y = p["y"]
    ub, gb = r.sol(y)[2], r.sol(y)[0]
    print(f"anchor henann-shear-gravity n={n} bvp_status={r.status} S_rel={abs(r.p[0] - sol['S_base']) / r.p[0]:.2e} "
          f"u_max_rel={np.max(np.abs(ub - p['u'])) / V:.2e} g_max_rel={np.max(np.abs(gb - p['g'])) / np.max(gb):.2e} "
          f"estimate={sol['error_estimate']['u_max_rel']:.2e} u(H/2)/V={np.interp(H / 2, y, p['u']) / V:.4e} "
          f"u(H/4)/V={np.interp(H / 4, y, p['u']) / V:.4e} wall_s={sol['wall_time_s']:.3f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer meshes (32 to 256)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    law = load_law(LAW)
    _solve(law, "inclined_plane", "constant", 16, "kamrin-henann", 1)  # warm up (imports)
    work_precision(law, [32, 64, 128, 256] if args.quick else [16, 32, 64, 128, 256, 512], args.repeat)
    for n in (256, 1024):
        henann_anchor(n)


if __name__ == "__main__":
    main()
