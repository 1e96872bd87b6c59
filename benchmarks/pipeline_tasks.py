"""Where a pipeline's DEM stage spends the time of its workers: a timeline per task.

    python benchmarks/pipeline_tasks.py OUT [--preset quick] [--workers 2]

Runs ``granrheo pipeline --preset PRESET --out OUT`` with every task of the pool timed, and prints, per
task, in seconds from the start of the pipeline: ``submit`` (handed to the pool), ``start`` (a worker
begins it), ``ready`` (its Simulation is built: scene, packing, neighbour list, kernel variant),
``step1`` (its first chunk of steps is done: the first call of its kernel variant), ``ran`` (the run
loop and its last checkpoint end), ``end`` (summary and outputs written); ``pid`` is the worker. ``overhead`` is the time of
the task outside its run loop, plus its first chunk; ``run`` its run loop (``wall_time_s``). The last
lines give the pipeline's stage times and the workers' idle time. Timings are wall-clock: run on an idle
machine, or compare only the CPU-bound parts.

The timing is added by replacing ``granrheo.sweep._pool_task`` with :func:`timed_task` (the pool pickles
the task function by name, so the workers run this module's function) and, inside each worker, wrapping
``Simulation.__init__``, ``Simulation.advance`` and ``Simulation.run``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

_LOG = {"path": None}


def _instrument_worker(times: dict):
    """Wrap the Simulation methods of this worker process so that they stamp ``times``."""
    from granrheo.dem import simulation as S

    if getattr(S.Simulation, "_timed", False):
        S.Simulation._times = times
        return
    advance, run, attach = S.Simulation.advance, S.Simulation.run, S.Simulation._attach

    def t_attach(self, *a, **k):
        attach(self, *a, **k)
        S.Simulation._times.setdefault("ready", time.time())

    def t_advance(self, steps):
        out = advance(self, steps)
        S.Simulation._times.setdefault("step1", time.time())
        return out

    def t_run(self):
        S.Simulation._times["run_start"] = time.time()
        return run(self)

    def t_summarize(sim, *a, **k):
        S.Simulation._times.setdefault("ran", time.time())
        return summarize(sim, *a, **k)

    summarize = S.summary.summarize
    S.summary.summarize = t_summarize
    S.Simulation._attach, S.Simulation.advance, S.Simulation.run = t_attach, t_advance, t_run
    S.Simulation._timed = True
    S.Simulation._times = times


def timed_task(scene_dict, folder, threads=0, donor="", log=None):
    from granrheo import sweep

    times = {"start": time.time(), "pid": os.getpid(), "task": Path(folder).name}
    _instrument_worker(times)
    try:
        return sweep._pool_task(scene_dict, folder, threads, donor)   # the worker's own, unreplaced
    finally:
        times["end"] = time.time()
        with open(log, "a") as f:
            f.write(json.dumps(times) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    import functools
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))   # the workers import this module by name
    import pipeline_tasks as me
    from granrheo import sweep
    from granrheo.pipeline import run_pipeline

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "tasks.jsonl"
    log.unlink(missing_ok=True)
    submits = {}
    task = functools.partial(me.timed_task, log=str(log))
    sweep._pool_task = task
    submit = sweep._PoolRunner.submit

    def t_submit(self, point):
        submits.setdefault(point.folder.name, time.time())
        return submit(self, point)

    sweep._PoolRunner.submit = t_submit
    t0 = time.time()
    c0 = time.process_time()
    st = run_pipeline(args.preset, out, workers=args.workers)
    t_all, c_main = time.time() - t0, time.process_time() - c0
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    rows.sort(key=lambda r: r["start"])
    print(f"{'task':18s} {'pid':>7s} {'submit':>7s} {'start':>7s} {'ready':>7s} {'step1':>7s} {'ran':>7s} "
          f"{'end':>7s} {'overhead':>8s} {'run':>6s}")
    busy = {}
    for r in rows:
        rel = {k: r[k] - t0 for k in ("start", "ready", "step1", "run_start", "ran", "end") if k in r}
        sub = submits.get(r["task"], r["start"]) - t0
        run = rel.get("ran", rel["end"]) - rel.get("run_start", rel["start"])
        first = rel.get("step1", rel["start"]) - rel.get("run_start", rel["start"])
        over = (rel["end"] - rel["start"]) - run + first
        busy[r["pid"]] = busy.get(r["pid"], 0.0) + rel["end"] - rel["start"]
        print(f"{r['task']:18s} {r['pid']:7d} {sub:7.1f} {rel['start']:7.1f} {rel.get('ready', float('nan')):7.1f} "
              f"{rel.get('step1', float('nan')):7.1f} {rel.get('ran', float('nan')):7.1f} {rel['end']:7.1f} "
              f"{over:8.2f} {run:6.1f}")
    dem = st["times_s"]["dem"]
    print("times_s " + ", ".join(f"{k} {v:.1f}" for k, v in st["times_s"].items()))
    print(f"total {t_all:.1f} s; main process CPU {c_main:.1f} s; workers busy "
          + ", ".join(f"{pid}: {b:.1f} s of {dem:.1f}" for pid, b in busy.items()))


if __name__ == "__main__":
    main()
