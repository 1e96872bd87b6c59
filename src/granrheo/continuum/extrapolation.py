"""Where a solution uses the law outside what it can vouch for: ill-posed ``I`` and ``I`` outside the calibration.

Two ranges of ``I`` qualify a calibrated law:

* the well-posed range of the incompressible mu(I) equations (Barker, Schaeffer, Bohorquez and
  Gray, J. Fluid Mech. 779, 794, 2015; :meth:`SolverLaw.wellposedness` ``Q(I) < 0``): where the flow
  has ``Q(I) >= 0`` the equations are ill posed (short waves grow without bound), and a law with
  no well-posed ``I`` at all (a saturating law with a small ``mu_2 - mu_s``) is ill posed everywhere;
* the range the law was calibrated on (LAW.json ``friction.I_range``, and ``dilatancy.I_range``
  when the solid fraction comes from the dilatancy law): beyond it the law is an extrapolation.

:func:`extrapolation_record` measures both on the points of a solution, as fractions of the layer
depth (1D) or of the domain area (2D), counting only the points that flow (``|S| > mu_s P``: a rigid
zone has ``I = 0`` and uses only the yield criterion), and words one warning per finding. The record
is solution.json's ``extrapolation`` (docs/continuum.md, "solution.json").
"""

from __future__ import annotations

import math

import numpy as np

from .law import SolverLaw


def calibrated_range(slaw: SolverLaw, density_mode: str) -> tuple[float, float] | None:
    """The ``I`` range the law was calibrated on: the friction's ``I_range``, intersected with the
    dilatancy's when the density comes from it; None when the law records no range (``[0, inf)``)."""
    ranges = [getattr(slaw.friction, "I_range", None)]
    if density_mode == "dilatancy" and slaw.dilatancy is not None:
        ranges.append(getattr(slaw.dilatancy, "I_range", None))
    lo, hi = 0.0, math.inf
    for r in ranges:
        if r is None:
            continue
        a, b = (float(x) if x is not None else None for x in r)
        lo = max(lo, a or 0.0)
        hi = min(hi, b if b is not None else math.inf)
    if lo <= 0.0 and not math.isfinite(hi):
        return None
    return lo, hi


def _ranges_text(intervals) -> str:
    return ", ".join(f"[{a:.3g}, {b:.3g}]" for a, b in intervals) if intervals else "none"


def extrapolation_record(slaw: SolverLaw, I, flowing, weights, density_mode: str, where: str = "depth") -> dict:
    """The ``extrapolation`` record of one flow (keys as in solution.json).

    ``I``: the inertial number at the points; ``flowing``: which points flow; ``weights``: the length
    (1D) or area (2D) each point stands for; ``where``: "depth" or "area", for the warnings.
    """
    I = np.asarray(I, dtype=float)
    flowing = np.asarray(flowing, dtype=bool) & np.isfinite(I)
    w = np.asarray(weights, dtype=float)
    total = float(w.sum())
    well = slaw.well_posed_range()
    everywhere = not well
    with np.errstate(all="ignore"):
        ill = flowing & ~(np.asarray(slaw.wellposedness(np.where(flowing, I, 1.0)), dtype=float) < 0)
    rng = calibrated_range(slaw, density_mode)
    outside = np.zeros_like(flowing)
    if rng is not None:
        outside = flowing & ((I < rng[0]) | (I > rng[1]))
    f_ill = float(w[ill].sum()) / total if total > 0 else 0.0
    f_out = float(w[outside].sum()) / total if total > 0 else 0.0
    warnings = []
    if everywhere:
        warnings.append(f"the law is ill posed at every I (Barker et al. 2015: Q(I) >= 0 for all I; mu_2 - mu_s = "
                        f"{slaw.mu_2 - slaw.mu_s:.3g} is too small): the regularised solution exists, the mu(I) "
                        "equations have none that is stable to short waves")
    elif f_ill > 0:
        warnings.append(f"the mu(I) equations are ill posed (Barker et al. 2015) over {100 * f_ill:.3g} % of the "
                        f"{where}: I from {float(I[ill].min()):.3g} to {float(I[ill].max()):.3g} there, the "
                        f"well-posed range is I in {_ranges_text(well)}")
    if f_out > 0:
        warnings.append(f"the law is extrapolated over {100 * f_out:.3g} % of the {where}: I from "
                        f"{float(I[outside].min()):.3g} to {float(I[outside].max()):.3g} there, the law was "
                        f"calibrated on I in [{rng[0]:.3g}, {rng[1]:.3g}]")
    return {"ill_posed_fraction": f_ill, "outside_I_range_fraction": f_out, "ill_posed_everywhere": everywhere,
            "I_range": None if rng is None else [rng[0], rng[1] if math.isfinite(rng[1]) else None],
            "warnings": warnings}


def layer_extrapolation(res, density_mode: str) -> dict:
    """:func:`extrapolation_record` of a layer solution: ``I = I(|S| / P)`` of its statically admissible
    stress (exact for the discrete equilibrium, and free of the creep of rigid zones) on 8 points per
    element, each standing for half the distance to its neighbours."""
    y = res.sample_points(8)
    P = res.pressure(y)
    gd = res.recovered_shear_rate(y)
    S = res.shear_stress(y)
    with np.errstate(all="ignore"):
        I = np.where(P > 0, np.abs(gd) / np.sqrt(np.where(P > 0, P, 1.0)), 0.0)
    flowing = (np.abs(S) > res.slaw.mu_s * P) & (P > 0) & (I > 0)
    w = np.zeros_like(y)
    dy = np.diff(y)
    w[:-1] += 0.5 * dy
    w[1:] += 0.5 * dy
    return extrapolation_record(res.slaw, I, flowing, w, density_mode, "depth")


def nonlocal_extrapolation(res, density_mode: str) -> dict:
    """:func:`extrapolation_record` of a nonlocal layer solution: the law enters the fluidity equation
    through ``g_loc(mu, P)`` and ``c(mu, P)``, i.e. at ``I = I(|mu|)`` of the stress, which is what is
    checked, on the points where ``|mu| > mu_s`` (below ``mu_s`` the law is used only through the secant
    slope of ``c``, its smooth continuation below yield); 8 points per element as :func:`layer_extrapolation`."""
    y = res.sample_points(8)
    P = res.pressure(y)
    m = np.abs(res.friction(y))
    slaw = res.slaw
    flowing = (m > slaw.mu_s) & (P > 0)
    top = np.nextafter(slaw.mu_2, 0.0) if math.isfinite(slaw.mu_2) else np.inf
    I = np.where(flowing, np.asarray(slaw.friction.I_of_mu(np.minimum(m, top)), dtype=float), 0.0)
    w = np.zeros_like(y)
    dy = np.diff(y)
    w[:-1] += 0.5 * dy
    w[1:] += 0.5 * dy
    return extrapolation_record(slaw, I, flowing, w, density_mode, "depth")
