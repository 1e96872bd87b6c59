"""Results as text for people: the one ``value ± error`` formatter, the fit table, and the warnings
a continuum solution carries.

Used by the commands (what they print), by the pipeline's report.md and by the benchmarks, so that a
number reads the same everywhere and a solution warns the same way wherever it is shown.
"""

from __future__ import annotations

import math


def value_with_error(value: float, error: float | None = None, digits: int = 5) -> str:
    """``value ± error`` with the error to two significant digits and the value to the same decimal.

    ``value_with_error(0.37123, 0.0021) == "0.3712 ± 0.0021"``. Without a usable error
    (None, NaN, zero or negative) the value alone, to ``digits`` significant digits;
    ``"n/a"`` for a missing or non-finite value.
    """
    if value is None or not math.isfinite(value):
        return "n/a"
    if error is None or not (math.isfinite(error) and error > 0):
        return f"{value:.{digits}g}"
    decimals = max(0, 1 - math.floor(math.log10(error)))
    return f"{value:.{decimals}f} ± {error:.{decimals}f}"


def fit_table(result) -> list[str]:
    """One line per fitted law of a :class:`granrheo.fit.FitResult`: parameters ± errors, chi2/dof, I range."""
    rows = []
    for name, fit in result.fits.items():
        if name == "friction_linear_full_range":
            continue
        label = {"exponent": fit.extra.get("exponent_name", "exponent")}
        params = ", ".join(f"{label.get(n, n)} = {value_with_error(fit[n], fit.err(n))}" for n in fit.names)
        lo, hi = fit.I_range
        rows.append(f"  {name:<22} {params}   [chi2/dof = {fit.reduced_chi2:.2f}, I in {lo:.3g}..{hi:.3g}]")
    return rows


def percent(x) -> str:
    """A fraction as a percentage, ``percent(0.0123) == "1.2 %"``; ``"n/a"`` for None."""
    return "n/a" if x is None else f"{100 * x:.1f} %"


#: a solve whose a posteriori error estimate (creep of rigid zones, the change of u or of its flux with
#: delta) exceeds this relative to max |u| is reported with a warning (the layer solver's target)
WARN_REGULARISATION = 1e-4


def regularisation_warning(sol: dict) -> str:
    """The warning for a solve whose a posteriori error estimates exceed WARN_REGULARISATION, or ''.

    A layer that does not move in the exact solution (``error_estimate.at_rest``: ``|S| <= mu_s P``
    everywhere, which a moving wall excludes) is "at rest"; otherwise the estimate of u and its flux is
    quoted (the solver has already lowered delta as far as it could, and says why in ``warnings``)."""
    est = sol.get("error_estimate") or {}
    if est.get("at_rest"):
        return next((w for w in sol.get("warnings", []) if w.startswith("the layer is at rest")), "")
    vals = [sol.get("creep_rel") or 0.0, sol.get("regularisation_error") or 0.0]
    vals += [est.get("u_max_rel") or 0.0, est.get("flux_rel") or 0.0]
    big = max(vals)
    if big <= WARN_REGULARISATION:
        return ""
    return (f"the a posteriori error estimate of u or of its flux is {big:.1e} (solver.delta = "
            f"{sol.get('delta', 0.0):.2g}): see the warnings of solution.json")


def extrapolation(sol: dict) -> dict:
    """The ``extrapolation`` record of a solution (``{}`` when the solution has none).

    ``{"warnings": [str, ...], "ill_posed_fraction": ..., "outside_I_range_fraction": ...,
    "ill_posed_everywhere": bool}``: how much of the layer lies outside the law's well-posed range and
    outside the I range it was calibrated on.
    """
    rec = sol.get("extrapolation")
    if rec is None and isinstance(sol.get("flow"), dict):
        rec = sol["flow"].get("extrapolation")
    return rec if isinstance(rec, dict) else {}


def solution_warnings(sol: dict) -> list[str]:
    """Every warning a solution carries, once each: the regularisation one (if any), then its ``warnings``
    (the extrapolation ones for a solution.json without that list)."""
    warns = [regularisation_warning(sol)]
    warns += [str(w) for w in sol.get("warnings") or extrapolation(sol).get("warnings") or ()]
    return [w for w in dict.fromkeys(warns) if w]
