"""Work and precision of the 2D Stokes solver coupled with nonlocal granular fluidity (docs/continuum.md, "Nonlocal granular fluidity in the 2D solver").

One line per run: ``nonlocal_2d case=... n=... A=... wall_s=... cpu_s=... iterations=... <errors>``.

* ``manufactured``: the manufactured solution of the coupled system (stokes2d.manufactured_nonlocal_exact),
  cold start, L2/H1 errors of u, g and the L2 error of p, and the observed orders between successive meshes;
* ``strip``: the incline on the periodic strip (depth 30, 24 degrees, A = 0.6) for both wall conditions of
  g, max errors of u and g (relative to their maxima) against the 1D nonlocal layer solver on 256 elements;
* ``bump``: shear over the bump (continuum/shear_bump.toml) with A = 0.6, and the local solve for comparison.

    python benchmarks/nonlocal_2d.py [--quick]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from granrheo.continuum import stokes2d as S
from granrheo.continuum.cases import load_case
from granrheo.laws import Nonlocal
from granrheo.continuum.law import SolverLaw
from granrheo.continuum.solve import solve_in_memory
from granrheo.laws import load_law

ROOT = Path(__file__).resolve().parents[1]
LAW = ROOT / "continuum" / "laws" / "reference_law.json"
CASES = ROOT / "continuum"


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def line(**kw):
    print("nonlocal_2d " + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in kw.items()),
          flush=True)


def manufactured(law, ns, model):
    slaw = SolverLaw(law, delta=0.05, P_floor=1e-6)
    errs = []
    for n in ns:
        (prob, _, err, _), w, c = timed(lambda: S.solve_manufactured(slaw, n, amplitude=0.1,
                                                                     nl=Nonlocal(model=model, A=0.5)))
        errs.append(err)
        rates = {}
        if len(errs) > 1:
            rates = {f"order_{k}": float(np.log2(errs[-2][k] / err[k])) for k in err}
        line(case=f"manufactured_{model}", n=n, A=0.5, wall_s=w, cpu_s=c, iterations=prob.iterations,
             **{k: float(v) for k, v in err.items()}, **rates)


def strip(law, ns):
    slaw = SolverLaw(law, delta=1e-6, P_floor=1e-8)
    for wall in ("zero-flux", "fluidity"):
        over = ["mesh.n=256", "nonlocal.A=0.6", f"nonlocal.wall='{wall}'", "density.mode='constant'",
                "density.nu=0.8", "solver.delta=1e-6", "solver.P_floor=1e-8"]
        (sol1, ref), w1, c1 = timed(lambda: solve_in_memory(CASES / "inclined_plane.toml", LAW, over,
                                                            model="nonlocal"))
        line(case=f"layer1d_{wall}", n=256, A=0.6, wall_s=w1, cpu_s=c1, iterations=sol1["iterations"])
        for n in ns:
            (prob, x, _), w, c = timed(lambda: S.solve_strip(slaw, "strip_inclined_plane", 2.0, 30.0, n, nx=1,
                                                             grading_power=2.5, nl=Nonlocal(A=0.6, wall=wall)))
            y, ux, _, _ = S.strip_profile(prob, x, 2.0)
            yg, g = S.line_values(prob.gb, prob.split3(x)[2])
            eu = np.max(np.abs(ux - np.interp(y, ref["y"], ref["u"]))) / np.max(ref["u"])
            eg = np.max(np.abs(g - np.interp(yg, ref["y"], ref["g"]))) / np.max(ref["g"])
            line(case=f"strip_{wall}", n=n, A=0.6, wall_s=w, cpu_s=c, iterations=prob.iterations,
                 u_max_rel_vs_1d=float(eu), g_max_rel_vs_1d=float(eg))


def bump(law):
    c = load_case(CASES / "shear_bump.toml")
    slaw = SolverLaw(law, delta=c.solver.delta, P_floor=c.solver.P_floor)
    for nl in (None, Nonlocal(A=0.6)):
        (prob, x, _), w, cpu = timed(lambda: S.solve_bump(slaw, c.flow, c.mesh.n, c.mesh.n_x, deltas=S._deltas(c),
                                                          nl=nl))
        extra = {}
        if nl is not None:
            g = prob.split3(x)[2]
            extra = dict(g_min=float(g.min()), g_max=float(g.max()))
        line(case="bump_" + ("local" if nl is None else "nonlocal"), n=c.mesh.n, n_x=c.mesh.n_x,
             A=0.0 if nl is None else 0.6, wall_s=w, cpu_s=cpu, iterations=prob.iterations, dofs=prob.N, **extra)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer meshes")
    args = ap.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    law = load_law(LAW)
    manufactured(law, (4, 8, 16) if args.quick else (4, 8, 16, 32), "kamrin-henann")
    manufactured(law, (4, 8, 16), "kamrin-koval")
    strip(law, (8, 16) if args.quick else (8, 16, 32, 64))
    bump(law)


if __name__ == "__main__":
    main()
