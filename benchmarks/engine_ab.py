#!/usr/bin/env python3
"""A/B timing of two versions of the engine on the same saved steady states (CPU time, interleaved).

``prepare`` shears the benchmark's frictional plane-shear cells (``dem_throughput.steady_system``: I = 0.05,
strain 3) at the given sizes and saves their states (``System.state_arrays``) as ``n<N>.npz``:

    python benchmarks/engine_ab.py prepare --sizes 1000,5000 --out /tmp/states

``time`` runs each state with each source tree (``--src``, a folder holding ``granrheo``; each with its
own numba cache, ``--cache-root``/<name of the source's parent folder>) in fresh processes, alternating the
sources ``--rounds`` times; each process loads the state, runs 50 steps untimed (compile or cache load
included there), then ``--blocks`` timed blocks of ``--steps`` steps, CPU time (``time.process_time``).
Prints the ns per particle-step of every block and, per source and size, the median over all its blocks
with min-max and the ratio to the first source:

    python benchmarks/engine_ab.py time --src /base/src --src src --states /tmp/states --sizes 1000,5000
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import sys, time, json
import numpy as np
from granrheo.dem.system import System
d = dict(np.load(sys.argv[1]))
s = System.from_state(d)
s.advance(50)
steps, blocks = int(sys.argv[2]), int(sys.argv[3])
out = []
for _ in range(blocks):
    c = time.process_time()
    s.advance(steps)
    out.append((time.process_time() - c) / steps / s.n * 1e9)
print(json.dumps(out))
"""


def prepare(args):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import numpy as np
    from dem_throughput import steady_system

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for n in map(int, args.sizes.split(",")):
        s = steady_system(n, 0.4)
        np.savez(out / f"n{n}.npz", **s.state_arrays())
        print(f"saved {out / f'n{n}.npz'} n={s.n} pairs={s.npairs}", flush=True)


def run_one(src: Path, state: Path, steps: int, blocks: int, threads: int, cache_root: Path) -> list:
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache_root / src.parent.name),
               NUMBA_NUM_THREADS=str(max(threads, 1)))
    res = subprocess.run([sys.executable, "-c", _CHILD, str(state), str(steps), str(blocks)], env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"{src}: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def time_ab(args):
    srcs = [Path(s).resolve() for s in args.src]
    sizes = list(map(int, args.sizes.split(",")))
    res = {(s, n): [] for s in srcs for n in sizes}
    for r in range(args.rounds):
        for n in sizes:
            order = srcs if r % 2 == 0 else srcs[::-1]
            for src in order:
                ns = run_one(src, Path(args.states) / f"n{n}.npz", args.steps, args.blocks, 1,
                             Path(args.cache_root))
                res[(src, n)] += ns
                print(f"round={r} n={n} src={src} ns=" + ",".join(f"{v:.1f}" for v in ns), flush=True)
    for n in sizes:
        ref = statistics.median(res[(srcs[0], n)])
        for src in srcs:
            v = res[(src, n)]
            m = statistics.median(v)
            print(f"ab n={n} src={src} median_ns={m:.2f} [{min(v):.1f}-{max(v):.1f}] blocks={len(v)} "
                  f"ratio_to_first={m / ref:.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prepare")
    p.add_argument("--sizes", default="1000,5000")
    p.add_argument("--out", required=True)
    t = sub.add_parser("time")
    t.add_argument("--src", action="append", required=True, help="a source folder (give two or more)")
    t.add_argument("--states", required=True)
    t.add_argument("--sizes", default="1000,5000")
    t.add_argument("--steps", type=int, default=2000)
    t.add_argument("--blocks", type=int, default=3)
    t.add_argument("--rounds", type=int, default=3)
    t.add_argument("--cache-root", default=str(Path(os.environ.get("TMPDIR", "/tmp")) / "engine_ab_cache"),
                   help="the numba caches of the sources go into subfolders of this one")
    args = ap.parse_args()
    prepare(args) if args.cmd == "prepare" else time_ab(args)


if __name__ == "__main__":
    main()
