"""CPU time of the main process's stages of a pipeline (the fit and its figures, the solves, each flow's
comparison), redone from a finished ``granrheo pipeline`` folder into a scratch folder.

    python benchmarks/pipeline_stages.py OUT [--scratch DIR] [--repeats 3]

The fit is redone on a copy of OUT/sweep (``granrheo.fit.calibrate``, without and with its figures), the
solves of the shipped layer cases and each flow's comparison with OUT/sweep/LAW.json. The first repeat
includes the imports (matplotlib, scikit-fem); the lines give the CPU seconds (``time.process_time``) of
every repeat, so the load of the machine matters less than for wall times. These stages run in the main
process while the workers run the DEM, so their CPU time is taken from the workers' cores.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--scratch", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from granrheo import presets as PR
    from granrheo.compare import predict_and_compare
    from granrheo.continuum.solve import solve_case
    from granrheo.fit.calibrate import calibrate
    from granrheo.pipeline import LAYER_CASES

    out = Path(args.out)
    scratch = Path(args.scratch or tempfile.mkdtemp(prefix="pipeline-stages-"))
    sweep = scratch / "sweep"
    shutil.rmtree(sweep, ignore_errors=True)
    shutil.copytree(out / "sweep", sweep, ignore=shutil.ignore_patterns("figures", "checkpoint.npz"))
    law = out / "sweep" / "LAW.json"
    flows = sorted(p.name for p in (out / "flows").glob("*") if (p / "summary.json").exists())
    rows = {}

    def timed(name, fn):
        c = time.process_time()
        fn()
        rows.setdefault(name, []).append(time.process_time() - c)

    for _ in range(args.repeats):
        timed("fit without figures", lambda: calibrate(sweep, law="all", out=scratch / "LAW_nofig.json", figures=False))
        timed("fit with figures", lambda: calibrate(sweep, law="all", out=scratch / "LAW.json"))
        for case in LAYER_CASES:
            timed(f"solve {case}", lambda: solve_case(PR.resource_dir("continuum") / f"{case}.toml", law, (),
                                                      scratch / "solve" / case))
        for name in flows:
            timed(f"compare {name}", lambda: predict_and_compare(out / "flows" / name, law, scratch / "compare" / name,
                                                                 model="local"))
    for name, ts in rows.items():
        print(f"{name:28s} CPU-s " + " ".join(f"{t:5.2f}" for t in ts))
    print(f"scratch {scratch}")


if __name__ == "__main__":
    main()
