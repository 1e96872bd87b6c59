"""``granrheo run SCENE.toml``: one DEM simulation (library: :func:`granrheo.run_scene`)."""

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
    p.add_argument("--target-error", type=float, help="average until the error of mu_eff is below this")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--keys", action="store_true", help="list every scene key with its default and range")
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
    print(f"wrote {out}")
    return 0


def summary_line(summary: dict) -> str:
    """``I = 0.0512 ± 0.0003, nu = ..., steady = True, wall time 12.3 s, 2.4e+07 particle-steps/s``."""
    from ..report import value_with_error

    parts = [f"{k} = {value_with_error(summary[k], summary.get(k + '_err'), digits=4)}"
             for k in REPORTED if k in summary]
    parts.append(f"steady = {summary['steady']}")
    parts.append(f"wall time {summary['wall_time_s']:.1f} s")
    parts.append(f"{summary['particle_steps_per_s']:.3g} particle-steps/s")
    return ", ".join(parts)
