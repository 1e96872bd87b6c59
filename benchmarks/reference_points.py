#!/usr/bin/env python3
"""nu and mu_eff of the reference scene at a few inertial numbers, with errors and wall times.

    python benchmarks/reference_points.py --I 0.01,0.05,0.1,0.2 [--strain 10] [--out runs/reference]

One line per point: ``point I_target=... I=...+-... nu=...+-... mu_eff=...+-... ... balance=closes
S_gap_sigma=... P_gap_sigma=... wall_s=...`` (the momentum balance of summary.json, docs/uncertainty.md).
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--I", default="0.01,0.05,0.1,0.2")
    ap.add_argument("--strain", type=float, default=10.0)
    ap.add_argument("--out", default="runs/reference")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    args = ap.parse_args()
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    for I in map(float, args.I.split(",")):
        scene = load_scene(ROOT / "dem" / "plane_shear.toml",
                           [f"drive.I={I}", f"run.strain={args.strain}"] + args.sets)
        out = Path(args.out) / f"I{I:g}"
        s = Simulation(scene, out).run()
        b = s["balance"]
        print(f"point I_target={I:g} I={s['I']:.4f}+-{s['I_err']:.4f} nu={s['nu']:.4f}+-{s['nu_err']:.4f} "
              f"mu_eff={s['mu_eff']:.4f}+-{s['mu_eff_err']:.4f} Z={s['Z']:.3f} mu_wall={s['mu_wall']:.4f} "
              f"steady={s['steady']} balance={'closes' if b['closes'] else 'open'} "
              f"S_gap_sigma={b['S_gap_sigma']:+.2f} P_gap_sigma={b['P_gap_sigma']:+.2f} "
              f"strain={s['strain_averaged']:.1f} steps={s['steps']} "
              f"wall_s={s['wall_time_s']:.1f} psps={s['particle_steps_per_s']:.3g}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
