#!/usr/bin/env python3
"""The cost of one parallel region (numba ``prange`` fork and join) under each threading layer.

For each layer (``--layers``, numba's ``NUMBA_THREADING_LAYER``; ``omp`` also with the OpenMP wait policy
``OMP_WAIT_POLICY=active`` and ``passive``) a fresh process compiles a function that opens ``--regions``
parallel regions of ``NUMBA_NUM_THREADS=2`` threads in a loop, each thread doing ``--work`` iterations of a
dependent floating-point chain (0: an empty region; about 1 ns per iteration), and prints the wall time and
the process's CPU time per region, median of ``--repeats``. A time step of ``run.threads = 2`` opens two
regions (the force loop and the Verlet sweep, ``step.forces_threaded``, ``step.verlet_pass_threaded``):
at n = 1000 and 30 ns per particle-step one step is 30 us, so a region's overhead of ``x`` us costs
``2 x / 30`` of the step.

With another job on the second core the wall times measure that job as much as the layer; the CPU time per
region (both threads, spinning included) is the figure that does not depend on it.

    python benchmarks/engine_threads.py [--regions 20000] [--work 0,5000] [--layers omp,workqueue]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

#: argv: regions, work, repeats, parallel (1: ``prange`` regions, 0: the same loop on one thread, timed by
#: CPU time alone)
_CHILD = r"""
import json, statistics, sys, time
import numpy as np
from numba import njit, prange, threading_layer

R, work, repeats, PAR = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
rng = prange if PAR else range

@njit(parallel=PAR, cache=False)
def regions(a, R, work):
    s = 0.0
    for r in range(R):
        for t in rng(2):
            x = a[t]
            for q in range(work):
                x = x * 0.999999 + 1e-9
            a[t] = x
        s += a[0]
    return s

a = np.ones(2)
regions(a, 10, work)
wall, cpu = [], []
for _ in range(repeats):
    w, c = time.perf_counter(), time.process_time()
    regions(a, R, work)
    wall.append((time.perf_counter() - w) / R * 1e6)
    cpu.append((time.process_time() - c) / R * 1e6)
if not PAR:
    wall = cpu
print(json.dumps(dict(layer=threading_layer() if PAR else "serial", wall_us=statistics.median(wall),
                      cpu_us=statistics.median(cpu), wall_min=min(wall), wall_max=max(wall))))
"""


def run(layer: str, policy: str, regions: int, work: int, repeats: int) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    env.pop("OMP_WAIT_POLICY", None)
    if layer != "serial":
        env["NUMBA_THREADING_LAYER"] = layer
    if policy:
        env["OMP_WAIT_POLICY"] = policy
    res = subprocess.run([sys.executable, "-c", _CHILD, str(regions), str(work), str(repeats),
                          "0" if layer == "serial" else "1"], env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"{layer}: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regions", type=int, default=20000)
    ap.add_argument("--work", default="0,5000", help="iterations per thread per region, comma-separated")
    ap.add_argument("--layers", default="omp,omp:active,omp:passive,workqueue")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    for work in map(int, args.work.split(",")):
        for spec in ["serial"] + args.layers.split(","):
            layer, _, policy = spec.partition(":")
            r = run(layer, policy, args.regions if work == 0 else max(args.regions // 10, 100), work, args.repeats)
            print(f"region layer={r['layer']} wait_policy={policy or 'default'} work={work} "
                  f"wall_us={r['wall_us']:.2f} [{r['wall_min']:.2f}-{r['wall_max']:.2f}] cpu_us={r['cpu_us']:.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
