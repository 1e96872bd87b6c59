"""The DEM stage: scenes (``dem/*.toml``) -> run folders (CONTRACT.md, "What a DEM run writes").

``run_scene(scene, out)`` is ``granrheo run``; the pieces are ``scene`` (the
validated scene), ``simulation`` (the run loop), ``system`` and ``step`` (the
compiled time step), ``observers`` and ``summary`` (what is measured and written).
Nothing heavy is imported with the package itself.
"""

from __future__ import annotations

from pathlib import Path


def run_scene(scene, out=None, sets=(), resume: bool = False, quiet: bool = True) -> dict:
    """Run one DEM simulation and write its folder; return ``summary.json`` as a dict.

    ``scene`` is a scene file (``dem/plane_shear.toml``), a parsed scene table
    (dict) or a :class:`granrheo.dem.scene.Scene`; ``sets`` are ``KEY=VALUE``
    overrides as for ``--set`` (``"drive.I=0.05"``); ``out`` defaults to
    ``runs/<scene name>``. ``resume=True`` continues ``out/checkpoint.npz``
    (bit-identically); without it a folder holding an unfinished run is refused.

    Raises :class:`~granrheo.config.ConfigError` on bad input (one line naming
    the key), :class:`~granrheo.dem.simulation.Interrupted` after SIGINT / SIGTERM
    (a checkpoint is written) and :class:`~granrheo.dem.simulation.RunStopped`
    when a guard stops the run (the last good state is in
    ``out/checkpoint_failed.npz``).
    """
    from ..config import ConfigError
    from . import simulation
    from .scene import Scene, load_scene, scene_from_dict

    sets = list(sets or ())
    if isinstance(scene, (str, Path)):
        sc = load_scene(scene, sets)
    elif isinstance(scene, dict):
        sc = scene_from_dict(scene, overrides=sets)
    elif isinstance(scene, Scene):
        sc = scene_from_dict(scene.to_dict(), overrides=sets) if sets else scene
    else:
        raise TypeError("scene must be a scene file, a parsed scene table (dict) or a Scene")
    out = Path(out) if out is not None else Path("runs") / sc.name
    if resume:
        sim = simulation.Simulation.resume(out, sc, quiet=quiet)
    else:
        if (out / "checkpoint.npz").exists() and not (out / "summary.json").exists():
            raise ConfigError(f"{out} holds an unfinished run; add --resume to continue it or choose "
                              "another --out")
        sim = simulation.Simulation(sc, out, quiet=quiet)
    return sim.run()
