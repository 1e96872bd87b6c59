"""``granrheo fit SWEEPDIR``: fit the laws of a sweep, write LAW.json and the figures.

Library: :func:`granrheo.calibrate` (``granrheo.fit.calibrate``; docs/fitting.md).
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
    p.add_argument("sweepdir", metavar="SWEEPDIR", help="sweep folder holding sweep.json")
    p.add_argument("--law", type=_friction_form, default="all", metavar="{linear,saturating,all}",
                   help="friction form written to LAW.json: linear, saturating, or all (default: fit both, "
                        "compare them, write the saturating law and keep the linear one as friction_linear)")
    p.add_argument("--out", metavar="LAW.json", default=None, help="output file (default: SWEEPDIR/LAW.json)")
    p.add_argument("--include-unsteady", action="store_true",
                   help="use non-steady and intermittent points in the law fits (left out by default)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--quiet", action="store_true", help="print only where the results were written")
    p.set_defaults(func=run)
    return p


def _friction_form(text: str) -> str:
    """``--law``: one of the library's ``LAW_CHOICES`` (read when the option is given, not for --help)."""
    from ..fit.calibrate import LAW_CHOICES

    if text not in LAW_CHOICES:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(LAW_CHOICES)})")
    return text


def run(args) -> int:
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
    return 0
