"""``granrheo compare DEMRUN [CONTINUUMRUN] [--law LAW.json] [--out DIR] [--model local|nonlocal]``.

Library: :func:`granrheo.compare_runs` (with a continuum solve) and :func:`granrheo.predict_and_compare`
(sets up and solves the continuum case of the DEM run first); ``granrheo.compare``.
"""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("compare", help="DEM profiles against the continuum prediction",
                       description="Compare the profiles of a finished DEM run with a continuum solve. With "
                                   "CONTINUUMRUN, compare with that solve; without it, --law is required and "
                                   "the continuum case is set up from the DEM run's own parameters (angle, "
                                   "pressure, mass, wall speed) and solved into OUT/continuum. Writes "
                                   "OUT/comparison.json and OUT/comparison.png.")
    p.add_argument("dem_run", help="a finished `granrheo run` folder (with profiles.npz)")
    p.add_argument("continuum_run", nargs="?", help="a `granrheo solve` folder (optional)")
    p.add_argument("--law", help="LAW.json (required without CONTINUUMRUN)")
    p.add_argument("--out", help="output folder (default DEMRUN/compare)")
    p.add_argument("--wall-zone", type=float, default=3.0,
                   help="distance (d) from walls and free surface counted as outside the local zone")
    p.add_argument("--model", choices=("local", "nonlocal"), default=None,
                   help="without CONTINUUMRUN: local = local mu(I) only; nonlocal = local mu(I) and the nonlocal "
                        "fluidity model side by side (errors of both, one figure). Default: nonlocal when the "
                        "law has a 'nonlocal' block, else local")
    p.add_argument("--set", action="append", default=[], metavar="nonlocal.KEY=VALUE", dest="sets",
                   help="a [nonlocal] key of the nonlocal solve (e.g. nonlocal.A=0.6); implies --model nonlocal")
    p.add_argument("--quiet", action="store_true", help="print only where the results went")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from ..compare import compare_runs, error_lines, predict_and_compare
    from ..config import ConfigError

    out = Path(args.out) if args.out else Path(args.dem_run) / "compare"
    if args.wall_zone < 0:
        raise ConfigError(f"--wall-zone = {args.wall_zone}: must be >= 0")
    if args.continuum_run and (args.model or args.sets):
        raise ConfigError("--model and --set set up the solves; they are not used with CONTINUUMRUN")
    if args.continuum_run:
        res = compare_runs(args.dem_run, args.continuum_run, out, law=args.law, wall_zone=args.wall_zone)
    else:
        if not args.law:
            raise ConfigError("give CONTINUUMRUN or --law LAW.json (to set up and solve the matching case)")
        if not Path(args.law).exists():
            raise ConfigError(f"--law {args.law}: no such file")
        table = _nonlocal_sets(args.sets)
        if table and args.model == "local":
            raise ConfigError("--set nonlocal.* needs the nonlocal model (drop --model local)")
        res = predict_and_compare(args.dem_run, args.law, out, wall_zone=args.wall_zone,
                                  model="nonlocal" if table else args.model, nonlocal_table=table)
    if not args.quiet:
        for line in error_lines(res):
            print(line)
    for w in res.get("warnings") or []:
        print(f"granrheo compare: warning: {w}", file=sys.stderr)
    print(f"wrote {out / 'comparison.json'}")
    return 0


def _nonlocal_sets(sets) -> dict:
    """``--set nonlocal.KEY=VALUE`` -> {KEY: value} (numbers as floats, null as None)."""
    from ..config import ConfigError

    out = {}
    for item in sets:
        key, eq, val = item.partition("=")
        if not eq or not key.startswith("nonlocal.") or len(key) <= len("nonlocal."):
            raise ConfigError(f"--set {item!r}: expected nonlocal.KEY=VALUE (only [nonlocal] keys here)")
        v: object = val
        if val in ("null", "none", "None"):
            v = None
        else:
            try:
                v = float(val)
            except ValueError:
                pass
        out[key[len("nonlocal."):]] = v
    return out
