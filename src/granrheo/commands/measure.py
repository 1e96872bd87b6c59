"""``granrheo measure DUMPS... --scene SCENE.toml --out DIR``: another code's run measured with our estimators
(library: :func:`granrheo.measure_frames`, docs/dem.md "LAMMPS")."""

from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("measure", help="measure another code's run (LAMMPS dumps, npz or VTU frames)",
                       description="Read LAMMPS custom dumps (id type radius x y vx vy omegaz), their pair forces "
                                   "(dump local of compute pair/local), or per-frame npz / VTU files, and write "
                                   "summary.json, profiles.npz, fabric.npz and timeseries.npz as granrheo run "
                                   "does. Without contact forces the summary says what was left out.")
    p.add_argument("dumps", nargs="+", help="dump, npz or vtu files (any order; a deck's walls.txt may be among "
                                            "them)")
    p.add_argument("--scene", required=True, help="the scene of the run (a deck's scene.toml)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set measure.exclude=3")
    p.add_argument("--walls", help="the deck's walls.txt (wall forces averaged over each frame interval)")
    p.add_argument("--skip", type=float, default=0.0, help="leave out this much time at the start (a transient)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--sweep", metavar="SWEEPDIR",
                   help="also add the point to SWEEPDIR/sweep.json, so that granrheo fit SWEEPDIR calibrates "
                        "from measured runs")
    p.add_argument("--quiet", action="store_true", help="print only where the results went")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..interop.measure import measure_frames
    from ..report import value_with_error
    from .run import REPORTED

    s = measure_frames(args.dumps, args.scene, out=args.out, walls=args.walls, sets=args.sets, skip=args.skip,
                       sweep=args.sweep)
    if not args.quiet:
        parts = [f"{k} = {value_with_error(s[k], s.get(k + '_err'), digits=4)}" for k in REPORTED if k in s]
        print(", ".join(parts + [f"{s['source']['frames']} frames", f"measured in {s['measure_time_s']:.1f} s"]))
    print(f"wrote {args.out}")
    return 0
