"""I, nu and mu_eff with their errors over parts of a finished run's averaging: is its start still a
transient?

    python benchmarks/pipeline_segments.py RUN_DIR A0,A1 [B0,B1 ...]

Each ``A0,A1`` is a range of averaged strain (``run.samples_per_strain`` samples per unit): the run is
read from RUN_DIR/checkpoint.npz, its averaging samples outside the range are dropped, and
``granrheo.dem.summary.summarize`` gives the segment's values and errors (nothing is written). Comparing
the first strain of the averaging with the rest tells whether a shorter transient would have averaged a
state that still relaxes (docs/calibration.md, section 3).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def segment(folder: Path, a: float, b: float) -> tuple[float, dict]:
    """(averaged strain of the whole run, the summary of its averaging samples in [a, b) strain)."""
    from granrheo.dem import summary
    from granrheo.dem.simulation import Simulation

    sim = Simulation.resume(folder)
    smp = sim.samples
    sp = sim.scene.run.samples_per_strain
    i0, i1 = int(round(a * sp)), int(round(b * sp))
    total = len(smp.cen) / sp
    phase = np.asarray(smp.ts["phase"])
    keep = np.concatenate([np.nonzero(phase < 2)[0], np.nonzero(phase == 2)[0][i0:i1]])
    smp.ts = {k: list(np.asarray(v)[keep]) for k, v in smp.ts.items()}
    smp.cen, smp.slab, smp.prof = smp.cen[i0:i1], smp.slab[i0:i1], smp.prof[i0:i1]
    smp.fab = smp.fab[i0:i1] if smp.fab else []
    return total, summary.summarize(sim)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    folder = Path(sys.argv[1])
    for arg in sys.argv[2:]:
        a, b = map(float, arg.split(","))
        total, r = segment(folder, a, b)
        print(f"{folder.name} strain [{a:g}, {b:g}) of {total:.3g}: I {r['I']:.5f} ± {r['I_err']:.5f}  "
              f"nu {r['nu']:.5f} ± {r['nu_err']:.5f}  mu_eff {r['mu_eff']:.4f} ± {r['mu_eff_err']:.4f}")


if __name__ == "__main__":
    main()
