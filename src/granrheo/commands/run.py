"""``granrheo run SCENE.toml``: one DEM simulation (library: :func:`granrheo.run_scene`).

With ``--replicas K``: K independent runs of the scene (seeds run.seed + k) in parallel, combined
(library: :func:`granrheo.run_replicas`, docs/sweep.md "Replicas").
"""

from __future__ import annotations

import sys

from . import add_run_options, scene_overrides

#: the summary keys printed after a run, each with its standard error
REPORTED = ("I", "nu", "mu_eff", "P", "Z", "mu_wall")


def add_parser(sub):
    p = sub.add_parser("run", help="one DEM simulation of a scene",
                       description="Run one DEM simulation of a scene file (TOML) and write summary.json, "
                                   "profiles.npz, timeseries.npz, fabric.npz, particles.vtu, checkpoint.npz.")
    p.add_argument("scene", nargs="?", help="scene file, e.g. dem/plane_shear.toml")
    add_run_options(p)
    p.add_argument("--out", help="output folder (default runs/<scene name>)")
    p.add_argument("--target-error", type=float,
                   help="average until the error of mu_eff is below this (without --strain: only as long as "
                        "that needs; docs/uncertainty.md)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--keys", action="store_true", help="list every scene key with its default and range")
    p.add_argument("--replicas", type=int, metavar="K",
                   help="run K independent preparations (seeds run.seed + k, in OUT/replica-k) in parallel and "
                        "write their combination (mean, between-replica spread, within-run error) to "
                        "OUT/summary.json; a rerun skips the finished replicas")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N",
                   help="with --replicas: worker processes (default: the number of CPUs)")
    g.add_argument("--dask", metavar="ADDRESS", help="with --replicas: run the replicas on a dask.distributed "
                                                      "scheduler, e.g. tcp://host:8786")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from ..config import ConfigError, describe
    from ..dem import run_scene
    from ..dem.scene import Scene, load_scene
    from ..dem.simulation import Interrupted, RunStopped

    if args.keys:
        for key, tp, default, doc in describe(Scene):
            print(f"{key:28s} {tp:6s} {default!r:>12}  {doc}")
        return 0
    if not args.scene:
        raise ConfigError("a scene file is required, e.g. granrheo run dem/plane_shear.toml")
    if args.replicas is not None:
        return run_replicated(args)
    if args.workers is not None or args.dask is not None:
        raise ConfigError("--workers and --dask go with --replicas K (a single run uses run.threads)")
    scene = load_scene(args.scene, scene_overrides(args))
    out = Path(args.out) if args.out else Path("runs") / scene.name
    try:
        summary = run_scene(scene, out, resume=args.resume, quiet=args.quiet or not sys.stderr.isatty())
    except Interrupted as exc:
        print(f"granrheo run: {exc}", file=sys.stderr)
        return 130
    except RunStopped as exc:
        print(f"granrheo run: {exc}; last good state in {out / 'checkpoint_failed.npz'}", file=sys.stderr)
        return 3
    if not args.quiet:
        print(summary_line(summary))
    bal = summary.get("balance")
    if isinstance(bal, dict) and not bal.get("closes", True):
        from ..dem.summary import balance_note

        print(f"warning: {balance_note(bal)}", file=sys.stderr)
    print(f"wrote {out}")
    return 0


def summary_line(summary: dict) -> str:
    """``I = 0.0512 ± 0.0003, nu = ..., steady = True, wall time 12.3 s, 2.4e+07 particle-steps/s``."""
    from ..report import value_with_error

    parts = [f"{k} = {value_with_error(summary[k], summary.get(k + '_err'), digits=4)}"
             for k in REPORTED if k in summary]
    # a gravity flow that came to rest is a result (h_stop), not an unsteady run
    parts.append("stopped (the flow came to rest)" if summary.get("stopped") else f"steady = {summary['steady']}")
    if isinstance(summary.get("balance"), dict):
        from ..sweep import balance_cell

        parts.append(f"momentum balance {balance_cell(summary)}")
    parts.append(f"wall time {summary['wall_time_s']:.1f} s")
    parts.append(f"{summary['particle_steps_per_s']:.3g} particle-steps/s")
    return ", ".join(parts)


def run_replicated(args) -> int:
    """``--replicas K``: run, combine, print the combined keys, the warnings and the failures."""
    from ..replicas import ReplicasFailed, run_replicas, warnings
    from ..sweep import SweepInterrupted

    quiet = args.quiet
    try:
        summary = run_replicas(args.scene, args.replicas, args.out, workers=args.workers, dask=args.dask,
                               quiet=quiet, sets=scene_overrides(args))
    except SweepInterrupted as exc:
        print(f"granrheo run: {exc}; rerun the same command to resume", file=sys.stderr)
        return 130
    except ReplicasFailed as exc:
        for f in exc.result.failures:
            print(f"granrheo run: {f['folder']} failed: {f['reason']}", file=sys.stderr)
        print("granrheo run: no combined summary; rerun the same command to retry the failed replicas",
              file=sys.stderr)
        return 1
    if not quiet:
        print(replica_table(summary))
    for line in warnings(summary):
        print(f"warning: {line}", file=sys.stderr)
    print(f"wrote {summary_dir(args, summary)}")
    return 0


def summary_dir(args, summary) -> str:
    from pathlib import Path

    return str(Path(args.out) if args.out else Path("runs") / summary["scene"]["name"])


def replica_table(summary: dict) -> str:
    """One line per reported key: the mean ± its error, the between-replica spread, the mean within-run error."""
    from ..report import value_with_error

    K = summary["replicas"]
    lines = [f"{K} replicas (seeds {', '.join(str(s) for s in summary['seeds'])}), steady = {summary['steady']}"]
    for k in REPORTED:
        if k + "_within" not in summary:
            continue
        spread, within, p = summary.get(k + "_spread"), summary[k + "_within"], summary.get(k + "_consistency_p")
        ratio = spread / within if spread is not None and within > 0 else None
        lines.append(f"  {k:7s} = {value_with_error(summary[k], summary[k + '_err'], digits=4):22s}"
                     f" spread {_g(spread)}, within-run error {_g(within)}"
                     f" (spread / within {_g(ratio, 2)}, chi2 p = {_g(p, 2)})")
    return "\n".join(lines)


def _g(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"
