"""Interoperability with other DEM codes: LAMMPS decks out, other codes' runs in.

* ``export_lammps(scene, out)`` (``granrheo export lammps``): a LAMMPS deck of a scene, with the packing
  prepared by our engine (``granrheo.interop.lammps``);
* ``measure_frames(paths, scene, out)`` (``granrheo measure``): LAMMPS custom dumps, or a per-frame npz
  or VTU sequence, measured with our estimators into summary.json, profiles.npz and fabric.npz
  (``granrheo.interop.measure``; the file formats are read by ``granrheo.interop.frames``).

Nothing heavy is imported with the package itself.
"""

from __future__ import annotations

from .. import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {"export_lammps": "granrheo.interop.lammps",
                                               "measure_frames": "granrheo.interop.measure"})
