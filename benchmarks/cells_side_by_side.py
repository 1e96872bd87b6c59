#!/usr/bin/env python3
"""The Lees-Edwards cell and the walled cell side by side: nu(I), mu_eff(I) and CPU time to equal error.

    python benchmarks/cells_side_by_side.py [--quick] [--I 0.01,0.1] [--out /work/runs/lecell/cells]
    python benchmarks/cells_side_by_side.py --no-run      # table and figure from the points on disk

Each point is one run of ``dem/lees_edwards.toml`` (cell ``le``) or ``dem/plane_shear.toml`` (cell
``walled``) with the same grains, the same n and L and ``run.threads = 1``, in its own process
(``--point CELL I``), one after the other. The walled cell's central shear rate is below V/H (wall
slip: measured I / target I = 0.716 at target 0.01 and 0.794 at 0.1 in the shipped reference sweep,
continuum/laws/dem_reference/sweep.json), so it is run at the target ``I / slip`` to put its measured
central I at I; the remaining mismatch is removed with the local slope of the shipped laws
(dnu/dI = -a, dmu/dI of the saturating law), and both corrections are printed. The difference's
error holds the errors of both values and of both measured I times that slope.

CPU time is ``time.process_time()`` of the point's process, split into preparation, transient and
averaging (numba kernels loaded from the cache before the clock starts). The averaging's error is the
standard error of summary.json (granrheo.stats, docs/uncertainty.md); it is also computed at half the
averaged strain, to check the scaling err ~ T^-1/2 used to convert each run to the CPU time of a common
error: ``T_avg(err*) = T_avg (err / err*)^2`` and ``T_run(err*) = T_prep + T_transient + T_avg(err*)``.

Output: one ``point ...`` line per run, one ``cost ...`` line per (I, quantity), points/<cell>_I<I>.json
under ``--out``, and the figure ``--figure`` (default docs/figures/cells_side_by_side.png).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENES = {"le": ROOT / "dem" / "lees_edwards.toml", "walled": ROOT / "dem" / "plane_shear.toml"}
REFERENCE = ROOT / "continuum" / "laws" / "dem_reference"
FULL = {"n": 1000, "L": 40.0, "exclude": 5.0, "transient": 2.0,
        "strain": {0.01: 15.0, 0.02: 10.0, 0.03: 10.0, 0.05: 10.0, 0.1: 20.0, 0.2: 10.0}}
QUICK = {"n": 300, "L": 16.0, "exclude": 3.0, "transient": 1.0,
         "strain": {0.01: 0.5, 0.02: 0.5, 0.03: 1.0, 0.05: 1.0, 0.1: 2.0, 0.2: 2.0}}
QUANTITIES = ("mu_eff", "nu")


def slip_ratio(I: float) -> float:
    """Measured central I / target I of the shipped walled sweep, interpolated in log I."""
    pts = sorted((p["I_target"], p["I"] / p["I_target"]) for p in json.loads((REFERENCE / "sweep.json").read_text()))
    x = [math.log(a) for a, _ in pts]
    y = [b for _, b in pts]
    u = min(max(math.log(I), x[0]), x[-1])
    for i in range(len(x) - 1):
        if u <= x[i + 1]:
            w = (u - x[i]) / (x[i + 1] - x[i])
            return y[i] + w * (y[i + 1] - y[i])
    return y[-1]


def law_slopes(I: float) -> dict:
    """dnu/dI and dmu_eff/dI of the shipped reference laws at I."""
    law = json.loads((REFERENCE / "LAW.json").read_text())
    f = law["friction"]
    dmu = (f["mu_2"] - f["mu_s"]) * f["I_0"] / (f["I_0"] + I) ** 2
    return {"nu": -law["dilatancy"]["a"], "mu_eff": dmu}


def run_point(cell: str, I: float, cfg: dict, out: Path) -> dict:
    """One run in this process, timed by phase; returns its record (also written as JSON)."""
    from granrheo.dem import summary
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    strain = cfg["strain"][I]
    target = I if cell == "le" else I / slip_ratio(I)
    sets = [f"geometry.n={cfg['n']}", f"geometry.L={cfg['L']}", f"drive.I={target}", f"run.strain={strain}",
            f"run.transient_strain={cfg['transient']}", "run.threads=1", "measure.vtu=false"]
    if cell == "walled":
        sets.append(f"measure.exclude={cfg['exclude']}")
    scene = load_scene(SCENES[cell], sets)
    folder = out / f"{cell}_I{I:g}"
    sim = Simulation(scene, folder)
    sim.sys.advance(1)  # load (or compile) the kernels before the clock starts
    c0 = time.process_time()
    sim.run_until("transient")
    c1 = time.process_time()
    sim.run_until("average")
    c2 = time.process_time()
    half, c_half = None, 0.0
    while sim.phase != "done":
        sim.step()
        if half is None and sim.state.strain_avg >= strain / 2:
            h0 = time.process_time()
            half = summary.central_averages(sim)
            c_half = time.process_time() - h0
            t_half = h0 - c2
    c3 = time.process_time()
    s = summary.summarize(sim)
    summary.write_outputs(sim, s)
    rec = {"cell": cell, "I": I, "I_target": target, "n": s["n"], "L": s["L"], "H_mean": s["H_mean"],
           "strain": s["strain_averaged"], "steps": s["steps"], "steady": s["steady"],
           "cpu_prepare_s": c1 - c0, "cpu_transient_s": c2 - c1, "cpu_average_s": c3 - c2 - c_half,
           "cpu_average_half_s": t_half if half is not None else float("nan"),
           "I_measured": s["I"], "I_err": s["I_err"]}
    for q in QUANTITIES:
        rec[q], rec[q + "_err"] = s[q], s[q + "_err"]
        rec[q + "_err_half"] = half[q + "_err"] if half is not None else float("nan")
        rec[q + "_reliable"] = bool(s["uncertainty"][q]["reliable"])
    (out / "points").mkdir(parents=True, exist_ok=True)
    (out / "points" / f"{cell}_I{I:g}.json").write_text(json.dumps(rec, indent=1))
    return rec


def point_line(r: dict) -> str:
    return (f"point cell={r['cell']} I={r['I']:g} I_target={r['I_target']:.4g} n={r['n']} "
            f"I_measured={r['I_measured']:.4f}+-{r['I_err']:.4f} nu={r['nu']:.4f}+-{r['nu_err']:.4f} "
            f"mu_eff={r['mu_eff']:.4f}+-{r['mu_eff_err']:.4f} strain={r['strain']:.2f} steady={r['steady']} "
            f"cpu_prepare_s={r['cpu_prepare_s']:.1f} cpu_transient_s={r['cpu_transient_s']:.1f} "
            f"cpu_average_s={r['cpu_average_s']:.1f} "
            f"half_check_mu={r['mu_eff_err_half'] / r['mu_eff_err']:.2f} "
            f"half_check_nu={r['nu_err_half'] / r['nu_err']:.2f} (sqrt(2) = 1.41 expected)")


def compare(recs: dict, I: float) -> list[str]:
    """Lines comparing the two cells at I: values at equal measured I and CPU time to a common error."""
    le, wa = recs.get(("le", I)), recs.get(("walled", I))
    if le is None or wa is None:
        return []
    out = []
    slope = law_slopes(I)
    dI = le["I_measured"] - wa["I_measured"]
    for q in QUANTITIES:
        wq = wa[q] + slope[q] * dI   # walled value moved to the Lees-Edwards cell's measured I
        diff = le[q] - wq
        # the errors of both values and of both measured I (through the slope of the law)
        sig = math.sqrt(le[q + "_err"] ** 2 + wa[q + "_err"] ** 2
                        + (slope[q] * le["I_err"]) ** 2 + (slope[q] * wa["I_err"]) ** 2)
        # common error: the larger of the two reached errors; CPU time scaled by err^2
        target = max(le[q + "_err"], wa[q + "_err"])
        t = {}
        for name, r in (("le", le), ("walled", wa)):
            avg = r["cpu_average_s"] * (r[q + "_err"] / target) ** 2
            t[name] = (avg, r["cpu_prepare_s"] + r["cpu_transient_s"] + avg)
        out.append(f"cost I={I:g} quantity={q} le={le[q]:.4f}+-{le[q + '_err']:.4f} "
                   f"walled_at_le_I={wq:.4f}+-{wa[q + '_err']:.4f} (slope correction {slope[q] * dI:+.4f}) "
                   f"diff={diff:+.4f}+-{sig:.4f} ({diff / sig:+.1f} sigma) common_err={target:.4f} "
                   f"cpu_average_le_s={t['le'][0]:.0f} cpu_average_walled_s={t['walled'][0]:.0f} "
                   f"ratio_average={t['walled'][0] / t['le'][0]:.2f} cpu_run_le_s={t['le'][1]:.0f} "
                   f"cpu_run_walled_s={t['walled'][1]:.0f} ratio_run={t['walled'][1] / t['le'][1]:.2f}")
    return out


def figure(recs: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ref = json.loads((REFERENCE / "sweep.json").read_text())
    law = json.loads((REFERENCE / "LAW.json").read_text())
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    Ic = np.logspace(-2.3, -0.6, 100)
    dil, fr = law["dilatancy"], law["friction"]
    laws = {"nu": lambda I: dil["nu_max"] - dil["a"] * I,
            "mu_eff": lambda I: fr["mu_s"] + (fr["mu_2"] - fr["mu_s"]) / (1 + fr["I_0"] / I)}
    for col, q in enumerate(("nu", "mu_eff")):
        f = laws[q]
        for row, ax in enumerate(axes[:, col]):
            base = f if row else (lambda I: 0.0 * np.asarray(I))  # bottom row: minus the shipped law
            ax.plot(Ic, f(Ic) - base(Ic), color="0.6", lw=1, label="shipped law (walled, 10 strain)")
            xs = np.array([p["I"] for p in ref])
            ax.errorbar(xs, np.array([p[q] for p in ref]) - base(xs), yerr=[p[q + "_err"] for p in ref],
                        xerr=[p["I_err"] for p in ref], fmt="o", color="0.6", ms=3, label="shipped points (walled)")
            for cell, style in (("walled", dict(fmt="s", color="C0")), ("le", dict(fmt="D", color="C3"))):
                rs = [r for (c, _), r in sorted(recs.items()) if c == cell]
                if rs:
                    xs = np.array([r["I_measured"] for r in rs])
                    ax.errorbar(xs, np.array([r[q] for r in rs]) - base(xs), yerr=[r[q + "_err"] for r in rs],
                                xerr=[r["I_err"] for r in rs], ms=5, mfc="none",
                                label={"le": "Lees-Edwards", "walled": "walled (this run)"}[cell], **style)
            ax.set_xscale("log")
        name = {"nu": "solid fraction nu", "mu_eff": "mu_eff = S / P"}[q]
        axes[0, col].set_ylabel(name)
        axes[1, col].set_ylabel(f"{q} - shipped law")
        axes[1, col].set_xlabel("measured I")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="300 grains, L = 16, short strains (a check, minutes)")
    ap.add_argument("--I", default="0.01,0.1")
    ap.add_argument("--cells", default="le,walled")
    ap.add_argument("--out", default=None, help="run folder (default runs/cells_side_by_side[_quick])")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "cells_side_by_side.png"))
    ap.add_argument("--no-run", action="store_true", help="only the table and the figure from the points on disk")
    ap.add_argument("--point", nargs=2, metavar=("CELL", "I"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    cfg = QUICK if args.quick else FULL
    out = Path(args.out or ("runs/cells_side_by_side" + ("_quick" if args.quick else "")))
    Is = [float(x) for x in args.I.split(",")]
    for I in Is:
        if I not in cfg["strain"]:
            raise SystemExit(f"--I {I:g}: the averaged strains are set for I = {', '.join(map(str, cfg['strain']))} only")
    if args.point:
        print(point_line(run_point(args.point[0], float(args.point[1]), cfg, out)), flush=True)
        return
    recs = {}
    for I in Is:
        for cell in args.cells.split(","):
            f = out / "points" / f"{cell}_I{I:g}.json"
            if not f.exists() and not args.no_run:  # the point's process prints its line
                cmd = [sys.executable, __file__, "--point", cell, str(I), "--out", str(out)]
                subprocess.run(cmd + (["--quick"] if args.quick else []), check=True, env=dict(os.environ))
            elif f.exists():
                print(point_line(json.loads(f.read_text())), flush=True)
            if f.exists():
                recs[(cell, I)] = json.loads(f.read_text())
    for I in Is:
        for line in compare(recs, I):
            print(line, flush=True)
    figure(recs, Path(args.figure))


if __name__ == "__main__":
    sys.exit(main())
