"""``granrheo pipeline [--preset quick|paper] [--out DIR]``: sweep, fit, solve, DEM flows, compare, report.

Library: :func:`granrheo.run_pipeline` (``granrheo.pipeline``, which documents the stages). Exit code 0
when every stage ran clean, 1 when a stage reported a problem (each printed on stderr and listed under
"Problems" in OUT/report.md), 2 for bad input, 130 when interrupted (rerun the same command to resume).
"""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("pipeline", help="the main job: sweep, fit, solve, DEM flows, compare, report",
                       description="The main job end to end: a plane-shear sweep, the fitted laws, the "
                                   "shipped continuum cases solved with them, the DEM flows with gravity, "
                                   "their comparison with the continuum, and OUT/report.md. Rerunning the "
                                   "same command resumes. Exit code 1 if a stage reported a problem.")
    p.add_argument("--preset", default="quick",
                   help="quick (small cells: minutes on 2 cores) or paper (the reference cell of MODEL.md); "
                        "default quick")
    p.add_argument("--out", help="output folder (default runs/pipeline-PRESET)")
    p.add_argument("--workers", type=int, help="processes for the sweep (default: all cores)")
    p.add_argument("--dask", help="run the sweep on this Dask scheduler instead")
    p.add_argument("--model", choices=("local", "nonlocal"), default="local",
                   help="nonlocal: also fit the nonlocal amplitude A on the preset's chute and compare every "
                        "flow with local mu(I) and nonlocal fluidity side by side (default local)")
    p.add_argument("--neighbour-start", action="store_true",
                   help="start each sweep point from the steady state of a finished slower neighbour, "
                        "skipping its preparation (faster; the results then depend on the finishing order)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from ..config import ConfigError
    from ..pipeline import run_pipeline
    from ..report import percent
    from ..sweep import SweepInterrupted

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: must be at least 1")
    try:
        st = run_pipeline(args.preset, args.out, workers=args.workers, dask=args.dask, quiet=args.quiet,
                          model=args.model, neighbour_start=True if args.neighbour_start else None)
    except (KeyboardInterrupt, SweepInterrupted) as exc:
        detail = f" ({exc})" if isinstance(exc, SweepInterrupted) else ""
        print(f"granrheo pipeline: interrupted{detail}; rerun the same command to resume", file=sys.stderr)
        return 130
    report = Path(st["out"]) / "report.md"
    if not args.quiet:
        for name, c in st["comparisons"].items():
            if c.get("ok"):
                e = c["errors"]["u"]["local"]
                print(f"{name}: u error in the local zone L2 {percent(e['l2_rel'])}, max {percent(e['max_rel'])}")
        print(f"total {st['times_s']['total']:.0f} s")
    for w in st.get("warnings", []):
        print(f"granrheo pipeline: warning: {w}", file=sys.stderr)
    for p in st["problems"]:
        print(f"granrheo pipeline: problem: {p}", file=sys.stderr)
    print(f"wrote {report}")
    if st["problems"]:
        print(f"granrheo pipeline: {len(st['problems'])} stage problem(s), listed under Problems in {report}; "
              "exit code 1", file=sys.stderr)
        return 1
    return 0
