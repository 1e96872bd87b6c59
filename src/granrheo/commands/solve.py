"""``granrheo solve CASE.toml --law LAW.json [--model local|nonlocal] [--set KEY=VALUE ...] [--out DIR] [--quiet]``.

Library: :func:`granrheo.solve_case` (``granrheo.continuum.solve``; docs/continuum.md). The command
prints on stderr the warnings of the solution (:func:`granrheo.report.solution_warnings`): a
regularisation error above ``WARN_REGULARISATION``, and the extrapolations recorded in solution.json.
"""

from __future__ import annotations

import sys


def add_parser(subparsers):
    p = subparsers.add_parser(
        "solve", help="a continuum flow with a calibrated mu(I) law (scikit-fem)",
        description="Solve a continuum case (continuum/*.toml) with a law (LAW.json). Writes solution.json, "
                    "profiles.npz and field.vtu (and profile.png with --figure) in --out (default "
                    "runs/solve-<case stem>).")
    p.add_argument("case", help="case file (TOML), e.g. continuum/inclined_plane.toml")
    p.add_argument("--law", required=True, help="LAW.json (from granrheo fit, or continuum/laws/reference_law.json)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case key (dotted, TOML value), e.g. --set mesh.n=128 --set flow.angle_deg=25")
    p.add_argument("--model", choices=["local", "nonlocal"], default=None,
                   help="the rheology: local mu(I) or nonlocal granular fluidity (default: the case's solver.model, "
                        "itself 'local' by default); nonlocal takes A and its boundary conditions from the case's "
                        "[nonlocal] table over the law's LAW.json nonlocal block")
    p.add_argument("--out", default=None, help="output folder (default runs/solve-<case stem>)")
    p.add_argument("--figure", action="store_true",
                   help="also draw profile.png (matplotlib: about a second of start-up)")
    p.add_argument("--quiet", action="store_true", help="print only where the results went")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from ..config import ConfigError
    from ..continuum.law import SolverError
    from ..continuum.solve import solve_case
    from ..report import solution_warnings

    out = Path(args.out) if args.out else Path("runs") / f"solve-{Path(args.case).stem}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    try:
        sol = solve_case(args.case, args.law, overrides=args.overrides, out_dir=out, quiet=True,
                         figure=args.figure, model=args.model)
    except SolverError as exc:
        raise ConfigError(f"{args.case}: the solver stopped: {exc}") from None
    except OSError as exc:  # the output folder cannot be written
        raise ConfigError(f"--out {out}: cannot write the results ({exc.strerror or exc})") from None
    for warn in solution_warnings(sol):
        print(f"granrheo solve: warning: {warn}", file=sys.stderr)
    if not args.quiet:
        err = sol.get("error", {})
        msg = f"{sol['kind']}: {sol['iterations']} Newton iterations, {sol['wall_time_s']:.3f} s"
        if sol.get("model") == "nonlocal":
            msg = f"{sol['kind']} (nonlocal, A = {sol['nonlocal']['A']:g}): " + msg.split(": ", 1)[1]
            if sol.get("at_rest"):
                msg += ", the layer is at rest"
        if err.get("u_max_rel") is not None:
            msg += f", max relative error against the exact solution {err['u_max_rel']:.2e}"
        print(msg)
    print(f"wrote {out}")
    return 0
