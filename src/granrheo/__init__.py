"""granrheo: dense granular flow from DEM to continuum rheology.

The public Python API (docs/api.md), one function per stage, each the library side of a command:

=============================  =========================  ==========================================
function                       command                    returns
=============================  =========================  ==========================================
``run_scene(scene, out)``      ``granrheo run``           summary.json as a dict
``sweep_points(I=, over=)``    (``--I``, ``--over``)      the list of points of a sweep
``run_sweep(scene, pts, out)`` ``granrheo sweep``         :class:`granrheo.sweep.SweepResult`
``run_replicas(sc, K, out)``   ``run --replicas K``       the combined summary.json as a dict
``combine_replicas(sums)``     (in memory)                the combined summary (dict)
``calibrate(sweep_dir)``       ``granrheo fit``           ``{"path", "law", "figures", "notes", "result"}``
``fit_sweep(summaries)``       (in memory)                :class:`granrheo.fit.FitResult`
``load_law(path)``             (LAW.json)                 :class:`granrheo.laws.Law`
``solve_case(case, law)``      ``granrheo solve``         solution.json as a dict
``compare_runs(dem, cont)``    ``granrheo compare``       comparison.json as a dict
``predict_and_compare(...)``   ``granrheo compare --law`` comparison.json as a dict
``run_pipeline(preset, out)``  ``granrheo pipeline``      pipeline.json as a dict
``export_lammps(scene, out)``  ``granrheo export lammps`` ``{"dir", "input", "data", "scene", ...}``
``measure_frames(files, sc)``  ``granrheo measure``       summary.json (dict) of another code's run
=============================  =========================  ==========================================

Bad input raises :class:`ConfigError` (one line naming the key or value). The names are loaded on
first use, so ``import granrheo`` (and ``granrheo --help``) imports no numerical library.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module defining it
_API = {
    "ConfigError": "granrheo.config",
    "run_scene": "granrheo.dem",
    "sweep_points": "granrheo.sweep",
    "run_sweep": "granrheo.sweep",
    "run_replicas": "granrheo.replicas",
    "combine_replicas": "granrheo.replicas",
    "calibrate": "granrheo.fit.calibrate",
    "fit_sweep": "granrheo.fit.calibrate",
    "load_law": "granrheo.laws",
    "solve_case": "granrheo.continuum.solve",
    "compare_runs": "granrheo.compare",
    "predict_and_compare": "granrheo.compare",
    "run_pipeline": "granrheo.pipeline",
    "export_lammps": "granrheo.interop.lammps",
    "measure_frames": "granrheo.interop.measure",
}

__all__ = ["__version__", *_API]


def lazy_exports(package: str, names: dict):
    """``__getattr__`` and ``__dir__`` (PEP 562) for a package whose ``names`` ({name: module}) are
    imported on first use and then kept in the package's namespace."""
    import sys

    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(names[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__


__getattr__, __dir__ = lazy_exports(__name__, _API)
