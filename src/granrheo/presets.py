"""The pipeline's presets: which sweep, which gravity flows, at which sizes.

``quick``: a handful of inertial numbers on a small plane-shear cell with short averaging, and small
gravity flows; the whole pipeline in about a minute on 2 idle cores (README's main command).
``paper``: inertial numbers from 1e-3 to 0.3 on the reference cell of MODEL.md (n = 1000, L = 40 d)
with 10 units of strain averaged after the steady state, at dt = tau_c/40, and the shipped gravity scenes
at full size (their shipped dt = tau_c/50). tau_c/40 lies between the shipped default tau_c/50 and tau_c/25,
between which no bias of nu or mu_eff is resolved (docs/accuracy.md, "Bias of mu_eff and nu in steady
shear"); at e = 0.1 its contact damping per step, -ln(e) dt/tau_c = 0.058, is 1.7x below the refusal limit
0.1 and 3x below the blow-ups of sheared packings (0.18). The nine points' agreement with a tau_c/50 run
is in docs/calibration.md, section 3.

A preset only adds ``--set`` overrides to the shipped scene files of ``dem/``; the resolved scenes are
recorded in every run folder. Measured wall times are in docs/calibration.md and docs/validation.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .config import ConfigError


@dataclass(frozen=True)
class Preset:
    name: str
    sweep_scene: str                       # a scene of dem/
    sweep_sets: tuple = ()                  # --set overrides of the sweep points
    I: tuple = ()                           # drive.I of the sweep points
    flows: dict = field(default_factory=dict)   # gravity scene -> --set overrides
    fit_law: str = "all"
    fit_include_unsteady: bool = False      # fit non-steady / intermittent points too (tiny test cells)
    nonlocal_fit: tuple = ("vertical_chute",)  # flows the nonlocal amplitude A is fitted on (--model nonlocal)
    neighbour_start: bool = False           # sweep points start from a finished slower neighbour's steady state
                                            # (off: the donors depend on the finishing order, so results would
                                            # differ between runs; granrheo pipeline --neighbour-start)
    description: str = ""


PRESETS = {
    "quick": Preset(
        "quick", "plane_shear.toml",
        sweep_sets=("geometry.L=20", "geometry.n=400", "measure.exclude=4", "run.strain=5",
                    "run.transient_strain=2", "measure.vtu=false"),
        I=(0.01, 0.02, 0.05, 0.1, 0.2, 0.3),
        flows={"inclined_plane": ("geometry.n=200",),
               "shear_gravity": ("geometry.n=300", "geometry.gravity=0.085"),
               "vertical_chute": ("geometry.n=300", "geometry.gravity=0.058")},
        description="small cells (plane shear n = 400, L = 20 d; gravity flows 10-15 d deep), 5 strain "
                    "averaged: about a minute on 2 idle cores"),
    "paper": Preset(
        "paper", "plane_shear.toml",
        sweep_sets=("run.strain=10", "run.dt_over_tau_c=0.025", "measure.vtu=false"),
        I=(0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3),
        flows={"inclined_plane": (), "shear_gravity": (), "vertical_chute": ()},
        description="the reference cell of MODEL.md (n = 1000, L = 40 d), 10 strain averaged after the "
                    "steady state at dt = tau_c/40, I from 1e-3 to 0.3; gravity flows 20-25 d deep"),
}


def preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"--preset {name!r}: unknown preset (choose from {', '.join(PRESETS)})") from None


def resource_dir(kind: str) -> Path:
    """The shipped ``dem/`` or ``continuum/`` folder: in the current directory, else in the source tree."""
    here = Path.cwd() / kind
    if here.is_dir():
        return here
    src = Path(__file__).resolve().parents[2] / kind
    if src.is_dir():
        return src
    raise ConfigError(f"cannot find the shipped {kind}/ folder (run from the granrheo repository)")


def scene_path(name: str) -> Path:
    p = resource_dir("dem") / name
    if not p.exists():
        raise ConfigError(f"{p}: no such scene")
    return p


def gravity_scene(preset_name: str, flow: str) -> tuple[Path, list[str]]:
    """(scene file, --set overrides) of a gravity flow of a preset."""
    pr = preset(preset_name)
    if flow not in pr.flows:
        raise ConfigError(f"preset {preset_name!r} has no flow {flow!r} (has {', '.join(pr.flows)})")
    return scene_path(f"{flow}.toml"), list(pr.flows[flow])
