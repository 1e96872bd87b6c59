"""``granrheo fit SWEEPDIR``: fit the laws of a sweep, write LAW.json and the figures;
``granrheo fit --nonlocal RUN... --law LAW.json``: fit the nonlocal amplitude A on DEM flows (the local
law kept); ``granrheo fit SWEEPDIR --nonlocal RUN...``: both, A on the law just fitted.

Library: :func:`granrheo.calibrate` (``granrheo.fit.calibrate``) and
:func:`granrheo.fit.nonlocal_fit.fit_nonlocal`; docs/fitting.md.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "fit", help="fit dilatancy, friction and Bagnold laws to a sweep (LAW.json + figures)",
        description=("Fit the constitutive laws of a sweep of plane-shear runs by weighted least squares "
                     "(the points' standard errors): linear dilatancy nu = nu_max - a I and friction "
                     "mu = mu_min + b I on the dense range, the saturating mu(I), the Bagnold forms, "
                     "Z(I) and the fluctuation exponents; compare the friction forms (chi2/dof, AIC, BIC). "
                     "Writes LAW.json and SWEEPDIR/figures/ (PNG and PDF)."))
    p.add_argument("sweepdir", metavar="SWEEPDIR", nargs="?", default=None,
                   help="sweep folder holding sweep.json (optional with --nonlocal and a LAW.json as --law)")
    p.add_argument("--law", default="all", metavar="{linear,saturating,all} | LAW.json",
                   help="friction form written to LAW.json: linear, saturating, or all (default: fit both, "
                        "compare them, write the saturating law and keep the linear one as friction_linear); "
                        "with --nonlocal and no SWEEPDIR: the LAW.json whose local law is kept")
    p.add_argument("--out", metavar="LAW.json", default=None,
                   help="output file (default: SWEEPDIR/LAW.json; --nonlocal without SWEEPDIR: required)")
    p.add_argument("--nonlocal", nargs="+", metavar="RUN", default=None, dest="nonlocal_runs",
                   help="DEM flow run folders (granrheo run) to fit the nonlocal amplitude A on "
                        "(docs/fitting.md, 'Nonlocal amplitude'); writes the LAW.json 'nonlocal' block")
    p.add_argument("--model", choices=("kamrin-henann", "kamrin-koval"), default="kamrin-henann",
                   help="form of the fluidity equation fitted with --nonlocal (default kamrin-henann)")
    p.add_argument("--wall", choices=("zero-flux", "fluidity"), default="zero-flux",
                   help="fluidity condition at rough walls with --nonlocal (default zero-flux)")
    p.add_argument("--wall-fluidity", type=float, default=None, metavar="G",
                   help="with --wall fluidity: g at the walls (default: fitted with A)")
    p.add_argument("--include-unsteady", action="store_true",
                   help="use non-steady and intermittent points in the law fits (left out by default)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--quiet", action="store_true", help="print only where the results were written")
    p.set_defaults(func=run)
    return p


def _friction_form(text: str) -> str:
    """``--law`` with SWEEPDIR: one of the library's ``LAW_CHOICES``."""
    from ..config import ConfigError
    from ..fit.calibrate import LAW_CHOICES

    if text not in LAW_CHOICES:
        raise ConfigError(f"--law {text!r}: with SWEEPDIR choose from {', '.join(LAW_CHOICES)}")
    return text


def run(args) -> int:
    from ..config import ConfigError

    if args.sweepdir is None:
        if not args.nonlocal_runs:
            raise ConfigError("give SWEEPDIR (fit the local laws) or --nonlocal RUN... --law LAW.json")
        if args.out is None:
            raise ConfigError("--nonlocal without SWEEPDIR: give --out NEW_LAW.json (the input LAW.json is "
                              "not overwritten)")
        return _run_nonlocal(args, args.law, args.out)
    _friction_form(args.law)
    path = _run_local(args)
    if args.nonlocal_runs:
        return _run_nonlocal(args, path, path)
    return 0


def _run_nonlocal(args, law_path, out) -> int:
    import shlex
    import sys
    from pathlib import Path

    from ..config import ConfigError
    from ..fit.nonlocal_fit import figure, fit_nonlocal, nonlocal_block, write_law
    from ..report import value_with_error

    if not Path(law_path).is_file():
        raise ConfigError(f"--law {law_path}: no such LAW.json")
    if args.wall_fluidity is not None and args.wall != "fluidity":
        raise ConfigError("--wall-fluidity is used only with --wall fluidity")
    res = fit_nonlocal(args.nonlocal_runs, law_path, model=args.model, wall=args.wall,
                       wall_fluidity=args.wall_fluidity)
    source = "granrheo fit " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    path = write_law(law_path, nonlocal_block(res, source), out)
    if not args.quiet:
        print(f"granrheo fit --nonlocal: {args.model}, wall {args.wall}: A = "
              f"{value_with_error(res['A'], res['A_err'])} (chi2/dof {res['chi2_dof']:.3g}, "
              f"{res['n_points']} points, {res['n_solves']} solves)")
        if "wall_fluidity_err" in res:
            print(f"  wall_fluidity = {value_with_error(res['wall_fluidity'], res['wall_fluidity_err'])}")
        for r in res["runs"]:
            print(f"  {r['run']}: u L2 nonlocal {100 * r['u_nonlocal']['l2_rel']:.2f} % "
                  f"(local {100 * r['u_local']['l2_rel']:.2f} %), max {100 * r['u_nonlocal']['max_rel']:.2f} % "
                  f"(local {100 * r['u_local']['max_rel']:.2f} %)")
    if not args.no_figures:
        fig = figure(res, law_path, Path(path).parent / "figures" / "nonlocal_fit.png")
        print(f"granrheo fit: figure {fig}")
    print(f"granrheo fit: wrote {path}")
    return 0


def _run_local(args):
    import math
    from pathlib import Path

    from ..fit.calibrate import calibrate
    from ..report import fit_table, value_with_error

    out = calibrate(args.sweepdir, law=args.law, out=args.out, figures=not args.no_figures,
                    include_unsteady=args.include_unsteady)
    result = out["result"]
    if not args.quiet:
        n_used = int(result.used.sum())
        print(f"granrheo fit: {n_used} point(s) used of {len(result.points) + len(result.failed)} "
              f"(errors: sqrt(max(1, chi2/dof)) x covariance)")
        for line in fit_table(result):
            print(line)
        bag = out["law"].get("bagnold") or out["law"].get("bagnold_linear")
        if bag:
            err = bag.get("nu_star_err", math.nan)
            print(f"  {'bagnold':<22} nu* = nu_max + a mu_min / b = {value_with_error(bag['nu_star'], err)}")
        c = result.comparison
        if c:
            print(f"  friction forms: {c['preferred']} preferred (delta BIC = {c['delta_bic']:.1f}, "
                  f"{c['evidence']}; chi2/dof linear {c['forms']['linear']['chi2_dof']:.2f}, "
                  f"saturating {c['forms']['saturating']['chi2_dof']:.2f})")
        for note in out["notes"]:
            print(f"  note: {note}")
    print(f"granrheo fit: wrote {out['path']}")
    if out["figures"]:
        print(f"granrheo fit: figures in {Path(out['figures'][0]).parent}")
    return out["path"]
