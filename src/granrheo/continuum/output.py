"""The files a continuum solve writes, for 1D and 2D flows alike (CONTRACT.md, "What a continuum solve writes").

One writer, :func:`write_outputs`: ``profiles.npz`` (the profile names of docs/continuum.md,
"Profiles"), ``field.vtu`` (meshio; opens in ParaView), ``profile.png`` and ``solution.json``, each
written atomically (:mod:`granrheo.io`: a temporary file in the same folder, then a rename), the
solution last so that a folder with a solution.json holds every file it lists.
"""

from __future__ import annotations

import io
import tempfile
import time
from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes, save_npz, write_json

FILES = ["solution.json", "profiles.npz", "field.vtu", "profile.png"]


def write_vtu(path: Path, points, cells, point_data: dict) -> Path:
    """A meshio ``.vtu`` file written atomically (meshio writes a private temporary file, whose bytes
    then replace ``path`` in one rename)."""
    import meshio

    pts = np.asarray(points, dtype=float)
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(pts.shape[0])])
    mesh = meshio.Mesh(pts, cells, point_data={k: np.asarray(v, dtype=float) for k, v in point_data.items()})
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "field.vtu"
        meshio.write(str(f), mesh)
        return atomic_write_bytes(path, f.read_bytes())


def save_figure(path: Path, fig) -> Path:
    """A matplotlib figure as PNG, written atomically, and closed."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def write_outputs(out_dir, sol: dict, profiles: dict, vtu: tuple, figure, t0: float) -> dict:
    """Write the four files of a solve into ``out_dir``; returns ``sol`` with ``files`` and ``total_time_s``.

    ``profiles``: name -> array for profiles.npz; ``vtu``: ``(points, cells, point_data)`` for field.vtu;
    ``figure``: a callable returning the matplotlib figure of profile.png, or None for no figure (it
    costs the import of matplotlib, most of a small solve's time); ``t0``: the start of the solve
    (``time.perf_counter()``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_npz(out / "profiles.npz", **{k: np.asarray(v, dtype=float) for k, v in profiles.items()})
    write_vtu(out / "field.vtu", *vtu)
    if figure is not None:
        save_figure(out / "profile.png", figure())
    sol["files"] = [f for f in FILES if figure is not None or f != "profile.png"]
    sol["total_time_s"] = time.perf_counter() - t0
    write_json(out / "solution.json", sol)
    return sol


def figure_backend():
    """pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
