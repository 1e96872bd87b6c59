"""Calibration: a sweep of DEM plane-shear runs -> constitutive laws with uncertainties (LAW.json).

``calibrate(sweep_dir)`` is ``granrheo fit SWEEPDIR``; ``fit_sweep(summaries)``
fits a list of point summaries in memory; ``load_law(path)`` (from
:mod:`granrheo.laws`) reads LAW.json back into callable law objects.
See ``granrheo.fit.calibrate`` and ``docs/fitting.md``. The names are loaded on
first use (scipy is imported only then).
"""

from __future__ import annotations

import sys
import types

from .. import lazy_exports

_NAMES = {name: "granrheo.fit.calibrate" for name in (
    "DenseRange", "FitResult", "ParamFit", "calibrate", "choose_dense_range", "compare_forms",
    "fit_coordination", "fit_linear_dilatancy", "fit_linear_friction", "fit_power_law",
    "fit_saturating_friction", "fit_sweep", "load_sweep")}
_NAMES["load_law"] = "granrheo.laws"

__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)


class _FitPackage(types.ModuleType):
    """Keeps ``granrheo.fit.calibrate`` the function: importing the submodule of the same name binds
    the module to the package's attribute, which would hide the function."""

    def __setattr__(self, name, value):
        if name == "calibrate" and isinstance(value, types.ModuleType):
            value = value.calibrate
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _FitPackage
