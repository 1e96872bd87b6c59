#!/usr/bin/env python3
"""Start time of the DEM engine: what a fresh process spends before its first steps, and where.

Each repeat is a fresh Python process running the scene of ``dem_throughput.start_time`` (plane shear,
n = 200: import, compile or load the kernels, build the system, 10 steps). ``--cold`` gives every repeat
an empty numba cache (``NUMBA_CACHE_DIR`` in a new temporary folder), otherwise the cache of the
environment is used (warm: the kernels are loaded). Prints per repeat the process's CPU time
(``time.process_time`` at the end: interpreter start included) and the wall time from the first import,
then the medians:

    start cold=1 cpu_s=... wall_s=...

``--profile`` adds, for one more repeat, cProfile's self time grouped by where it is spent (numba's type
inference, its IR inlining and deep copies, LLVM, imports, the rest), and the CPU time of each compiled
kernel (numba's ``numba:compile`` events, inclusive of the kernels it compiles in turn).

    python benchmarks/engine_start.py [--cold] [--repeats 3] [--profile]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "dem" / "plane_shear.toml"

_CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
profile = sys.argv[1] == "1"
if profile:
    import cProfile, pstats
    pr = cProfile.Profile()
    pr.enable()
    from numba.core import event
    kernels = {}
    class L(event.Listener):
        def __init__(self):
            self.stack = []
        def on_start(self, ev):
            self.stack.append(time.process_time())
        def on_end(self, ev):
            c = time.process_time() - self.stack.pop()
            name = ev.data["dispatcher"].py_func.__qualname__
            kernels[name] = kernels.get(name, 0.0) + c
    lis = L()
    event.register("numba:compile", lis)
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation
s = Simulation(load_scene(sys.argv[2], ['geometry.n=200', 'geometry.L=20', 'measure.exclude=1']))
s.sys.advance(10)
out = {"cpu_s": time.process_time(), "wall_s": time.perf_counter() - t0}
if profile:
    pr.disable()
    st = pstats.Stats(pr)
    groups = {}
    for (fn, line, name), (cc, nc, tt, ct, callers) in st.stats.items():
        if "numba/core/typeinfer" in fn or "numba/core/typing" in fn or "numba/core/types" in fn:
            g = "type inference"
        elif fn.endswith("copy.py") or "inline_closurecall" in fn or "ir_utils" in fn:
            g = "IR inlining and copies"
        elif "llvmlite" in fn or "codegen" in fn or "lowering" in fn or "numba/core/base" in fn:
            g = "LLVM and lowering"
        elif "importlib" in fn or name in ("<built-in method marshal.loads>", "<built-in method builtins.exec>"):
            g = "import"
        elif "numba" in fn:
            g = "numba other"
        else:
            g = "other"
        groups[g] = groups.get(g, 0.0) + tt
    out["groups"] = groups
    out["kernels"] = kernels
print(json.dumps(out))
"""


def one(cold: bool, profile: bool = False) -> dict:
    env = dict(os.environ)
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="numba-cold-")
    res = subprocess.run([sys.executable, "-c", _CHILD, "1" if profile else "0", str(SCENE)], env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "start failed")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="an empty numba cache for every repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="one more, profiled, repeat")
    args = ap.parse_args()
    if not args.cold:
        one(False)  # fill the cache if it is empty
    runs = [one(args.cold) for _ in range(args.repeats)]
    for r in runs:
        print(f"start cold={int(args.cold)} cpu_s={r['cpu_s']:.2f} wall_s={r['wall_s']:.2f}", flush=True)
    print(f"start cold={int(args.cold)} median cpu_s={statistics.median(r['cpu_s'] for r in runs):.2f} "
          f"wall_s={statistics.median(r['wall_s'] for r in runs):.2f} repeats={len(runs)}")
    if args.profile:
        r = one(args.cold, profile=True)
        print(f"profiled cpu_s={r['cpu_s']:.2f} (cProfile inflates it)")
        for g, t in sorted(r["groups"].items(), key=lambda kv: -kv[1]):
            print(f"  self time {g}: {t:.2f} s")
        for k, t in sorted(r["kernels"].items(), key=lambda kv: -kv[1]):
            print(f"  compile {k}: {t:.2f} s (inclusive)")


if __name__ == "__main__":
    main()
