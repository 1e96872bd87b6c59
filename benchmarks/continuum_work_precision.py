"""Error against run time for the continuum solvers (docs/continuum.md).

One line per run: ``continuum flow=... order=... mesh=... n=... delta=... err_max=... wall_s=... iterations=...``.
Layer flows: error = max |u_h - u_exact| / max |u_exact| on 8 points per element; wall time of
``solve_layer`` (best of ``--repeat``). 2D: the manufactured solution (L2 errors) and the shear over a
bump (error of u on the vertical line x = L/2 against a much finer mesh).

    python benchmarks/continuum_work_precision.py [--quick] [--no-2d] [--figure docs/figures/continuum_work_precision.png]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from granrheo.continuum.cases import build_case
from granrheo.continuum.exact import exact_for
from granrheo.continuum.flows1d import solve_layer
from granrheo.continuum.law import SolverLaw
from granrheo.continuum.solve import layer_errors
from granrheo.laws import load_law

ROOT = Path(__file__).resolve().parents[1]
LAW = ROOT / "continuum" / "laws" / "reference_law.json"
FLOWS = {
    "plane_shear": dict(kind="plane_shear", H=30.0, V=3.0, P_wall=1.0),
    "shear_gravity": dict(kind="shear_gravity", H=30.0, V=3.0, P_wall=1.0, gravity=0.05),
    "inclined_plane": dict(kind="inclined_plane", depth=30.0, angle_deg=24.0),
    "vertical_chute": dict(kind="vertical_chute", W=30.0, P_wall=10.0, gravity=0.3),
}


def layer_run(law, flow, order, grading, n, delta, repeat):
    case = build_case({"flow": flow, "mesh": {"n": n, "order": order, "grading": grading},
                       "density": {"mode": "constant", "nu": 0.8}, "solver": {"delta": delta}})
    slaw = SolverLaw(law, delta=delta, P_floor=case.solver.P_floor)
    best = np.inf
    for _ in range(repeat):
        res = solve_layer(case, slaw)
        best = min(best, res.wall_time_s)
    ex = exact_for(case.kind, slaw, case.flow, case.density)
    return layer_errors(res, ex)["u_max_rel"], best, res.iterations


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer meshes")
    ap.add_argument("--no-2d", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "continuum_work_precision.png"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    law = load_law(LAW)
    ns = [16, 64, 256] if args.quick else [16, 32, 64, 128, 256, 512]
    rows = []
    layer_run(law, FLOWS["inclined_plane"], 2, "graded", 16, 1e-9, 1)  # warm up
    for flow, fl in FLOWS.items():
        for order in (1, 2):
            for grading in ("uniform", "graded"):
                for n in ns:
                    err, wall, it = layer_run(law, fl, order, grading, n, 1e-9, args.repeat)
                    rows.append((flow, order, grading, n, 1e-9, err, wall, it))
                    print(f"continuum flow={flow} order={order} mesh={grading} n={n} delta=1e-09 "
                          f"err_max={err:.3e} wall_s={wall:.4f} iterations={it}", flush=True)
        if flow in ("shear_gravity", "vertical_chute"):
            for delta in (1e-4, 1e-6, 1e-8, 1e-10):
                err, wall, it = layer_run(law, fl, 2, "graded", 128, delta, args.repeat)
                rows.append((flow, 2, "graded-delta", 128, delta, err, wall, it))
                print(f"continuum flow={flow} order=2 mesh=graded n=128 delta={delta:.0e} "
                      f"err_max={err:.3e} wall_s={wall:.4f} iterations={it}", flush=True)
    rows2d = []
    if not args.no_2d:
        from granrheo.continuum import stokes2d as S
        from granrheo.continuum.cases import ShearBump

        slaw = SolverLaw(law, delta=0.05, P_floor=1e-6)
        for n in ([4, 8, 16] if args.quick else [4, 8, 16, 32]):
            prob, x, err, wall = S.solve_manufactured(slaw, n)
            rows2d.append(("manufactured", n, err["u_L2"], err["p_L2"], wall, prob.iterations))
            print(f"continuum flow=manufactured order=P2/P1 mesh=uniform n={n} err_u_L2={err['u_L2']:.3e} "
                  f"err_p_L2={err['p_L2']:.3e} wall_s={wall:.4f} iterations={prob.iterations}", flush=True)
        fl = ShearBump()
        bl = SolverLaw(law, delta=1e-4, P_floor=1e-6)
        deltas = (1e-1, 1e-2, 1e-3, 1e-4)

        def line(prob, x):
            pf = S._point_fields(prob, x)
            pts = prob.mesh.p
            sel = np.isclose(pts[0], 0.5 * fl.L)
            o = np.argsort(pts[1, sel])
            return pts[1, sel][o], pf["u"][sel][o]

        ref_n = 12 if args.quick else 24
        prob, x, wref = S.solve_bump(bl, fl, ref_n, 2 * ref_n, deltas=deltas)
        yr, ur = line(prob, x)
        print(f"continuum flow=shear_bump reference n={ref_n} n_x={2 * ref_n} wall_s={wref:.3f}", flush=True)
        for n in ([3, 6] if args.quick else [3, 6, 12]):
            prob, x, wall = S.solve_bump(bl, fl, n, 2 * n, deltas=deltas)
            y, u = line(prob, x)
            err = float(np.max(np.abs(np.interp(yr, y, u) - ur)) / np.max(np.abs(ur)))
            rows2d.append(("shear_bump", n, err, np.nan, wall, prob.iterations))
            print(f"continuum flow=shear_bump order=P2/P1 mesh=mapped n={n} n_x={2 * n} err_max={err:.3e} "
                  f"wall_s={wall:.4f} iterations={prob.iterations}", flush=True)
    figure(rows, rows2d, Path(args.figure))
    print(f"continuum figure={args.figure}")


def figure(rows, rows2d, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    flows = ["shear_gravity", "inclined_plane", "vertical_chute"]
    fig, axes = plt.subplots(1, len(flows) + (1 if rows2d else 0), figsize=(4.2 * (len(flows) + 1), 4))
    styles = {(1, "uniform"): "C0o--", (1, "graded"): "C0s-", (2, "uniform"): "C1o--", (2, "graded"): "C1s-"}
    for ax, flow in zip(axes, flows):
        for (order, grading), st in styles.items():
            r = [(w, e) for f, o, g, n, d, e, w, it in rows if f == flow and o == order and g == grading]
            if r:
                w, e = zip(*r)
                ax.loglog(w, np.maximum(e, 1e-16), st, label=f"P{order} {grading}")
        r = [(w, e, d) for f, o, g, n, d, e, w, it in rows if f == flow and g == "graded-delta"]
        if r:
            w, e, d = zip(*r)
            ax.loglog(w, e, "k^:", label="P2 graded n=128, delta 1e-4..1e-10")
        ax.axhline(1e-6, color="grey", lw=0.8)
        ax.axvline(0.2, color="grey", lw=0.8)
        ax.set_title(flow)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("max relative error of u")
        ax.legend(fontsize=7)
    if rows2d:
        ax = axes[-1]
        for name, st in (("manufactured", "C2s-"), ("shear_bump", "C3o-")):
            r = [(w, e) for f, n, e, ep, w, it in rows2d if f == name]
            if r:
                w, e = zip(*r)
                ax.loglog(w, e, st, label={"manufactured": "manufactured (u L2)",
                                           "shear_bump": "bump (u on x = L/2, vs fine)"}[name])
        ax.set_title("2D Taylor-Hood")
        ax.set_xlabel("wall time (s)")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
