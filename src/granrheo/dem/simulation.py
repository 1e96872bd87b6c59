"""One DEM run of a scene: preparation, transient, steady-state averaging, outputs.

``Simulation(scene, out_dir).run()`` goes through the phases

1. ``prepare``: loose (random deposit compressed by the pressure-controlled
   wall under slow shear) or dense (compaction of frictionless grains, friction
   switched on afterwards) preparation, until the gap stops moving;
2. ``transient``: shear at the target; with ``drive.I_control = "central"``
   the wall velocity is corrected once per window so that the measured
   central inertial number matches ``drive.I``; the state is steady when the
   gap and the kinetic energy do not drift over the last four windows
   (``run.window_strain`` of strain each, one by default) beyond what their
   window-to-window scatter allows (and, in gravity flows, the flow rate over
   the last sixteen): ``_is_steady``;
3. ``average``: samples every ``1 / run.samples_per_strain`` of strain, over
   ``run.strain``; with ``run.target_error`` on from there until the error bar
   of mu_eff is below the target (``target_reached``; ``run.strain = 0``: the
   target alone sets the length), up to ``run.max_strain``.

Work is never lost: a checkpoint is written atomically every
``run.checkpoint_every_s`` seconds and on SIGINT / SIGTERM, and
``Simulation.resume(out_dir)`` continues bit-identically.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import ConfigError, first_difference
from ..io import atomic_write_bytes
from . import observers as O
from . import prepare
from . import step as K
from .scene import Scene, comparable, scene_from_dict
from . import summary
from .summary import rate_from_profile
from .system import System
from .variant import features_of, parameters


#: least number of averaging samples before run.target_error may stop a run (2.5 strain at the default
#: run.samples_per_strain = 40): below it the correlation time of mu_eff (about one sample) is not known
#: (40 samples gave tau_int = 0.5-0.7 where 384 give 0.84 on the reference cell, and their error bars
#: were 0.75-0.9 of the scatter of 40-sample means), and the first strain after the transient, where
#: mu_eff of the reference cell is still up to 0.02 above its 10-strain mean, would weigh too much
MIN_TARGET_SAMPLES = 100


#: central shear rate floor, as a fraction of the nominal V / H, with which a plane-shear run counts its
#: strain: a flow localised at the walls still ends its transient and its averaging
LOCALISED_RATE_FLOOR = 0.05
#: a gravity flow without a moving wall is "stopped" when the rms grain speed of REST_WINDOWS transient
#: windows in a row is below REST_SPEED sqrt(g h) (``Simulation._has_stopped`` says why these values)
REST_SPEED = 1e-3
REST_WINDOWS = 2
#: the bulk rate counting the strain of an incline or chute is floored at REST_RATE_FLOOR sqrt(g / h):
#: a decelerating flow's windows then last at most 1 / (REST_RATE_FLOOR sqrt(g / h)) (10 sqrt(h / g));
#: the flowing scenes' bulk rates are 0.2-1 sqrt(g / h), above it
REST_RATE_FLOOR = 0.1


def at_rest(E_kin, mass: float, v_scale: float) -> np.ndarray:
    """Which kinetic energies ``E_kin`` (of a window or a sample) are those of a layer at rest: the rms
    grain speed ``sqrt(2 E / M)`` below ``REST_SPEED v_scale`` (``v_scale = sqrt(g h)``)."""
    E = np.maximum(np.asarray(E_kin, dtype=float), 0.0)
    return np.sqrt(2.0 * E / mass) < REST_SPEED * v_scale


def rest_in_averaging(E_kin, phase, mass: float, v_scale: float) -> tuple[int | None, bool]:
    """(index among the averaging samples of the first one at rest, or None; whether the last is at rest)
    of a gravity flow's time series (``phase`` 2 = averaging): a layer judged steady can still come to
    rest later (near h_stop a flow decelerates over tens of strain), or stop and slide again."""
    E = np.asarray(E_kin, dtype=float)[np.asarray(phase) == 2]
    if E.size == 0:
        return None, False
    rest = at_rest(E, mass, v_scale)
    first = int(np.argmax(rest)) if rest.any() else None
    return first, bool(rest[-1])


#: the kinetic energy of the last four transient windows drifts when the change of their least-squares
#: line exceeds 15 % of their mean plus DRIFT_SIGMAS standard errors of that change (``window_trend``). At
#: low I the window-to-window scatter of E is itself 20-40 % of E (quick cell at I = 0.01: windows of
#: 1.6-5.6 around 3; the central I of the windows scatters by 23 %), so a change of 15 % is below what four
#: windows can resolve: without the error term the transient ended only on a window that happened to
#: lie on a line (19 windows at I = 0.01 against 4-5 at I >= 0.02), which selects a chance window, not a
#: steadier state. A real relaxation is a smooth ramp, whose scatter about its line is small: it still
#: fails the test (the gravity flows' E ramps, the gap H, whose test is unchanged)
DRIFT_SIGMAS = 2.0


def window_trend(values) -> tuple[float, float]:
    """``(change, error)``: the change over the windows of the least-squares line through ``values`` (one
    average per transient window), ``|slope| (k - 1)``, and its standard error from the scatter about the
    line (``inf`` with fewer than three values)."""
    y = np.asarray(values, dtype=float)
    x = np.arange(y.size, dtype=float)
    span = max(y.size - 1, 0)
    if y.size < 2:
        return 0.0, math.inf
    slope, icpt = np.polyfit(x, y, 1)
    if y.size < 3:
        return abs(float(slope)) * span, math.inf
    resid = y - (slope * x + icpt)
    se = math.sqrt(float(resid @ resid) / (y.size - 2) / float(((x - x.mean()) ** 2).sum()))
    return abs(float(slope)) * span, se * span


#: the law whose steady profile a gravity flow starts its transient from (``run.gravity_start = "law"``),
#: under the shipped ``continuum/`` folder
START_LAW = ("laws", "dem_reference", "LAW.json")


def law_start_profile(scene: Scene, system: System, V: float) -> tuple[np.ndarray | None, np.ndarray | None, dict]:
    """``(u, du_dy, info)``: the steady velocity of each flowing grain (and the shear rate at it) that
    local mu(I) with the reference law (``START_LAW``) predicts for the prepared layer of a gravity flow.

    The layer is the continuum one of ``granrheo.compare``: its base on the top of the bottom wall row
    (the mean radius of its grains), a top wall on the bottom of the top row, an incline's free surface
    where the law's solid fraction at ``I(tan theta)`` holds the flowing mass, and the density of a walled
    layer the prepared packing's (its mass over the gap), so that the hydrostatic pressure is the DEM's;
    the profile is the exact one of :mod:`granrheo.continuum.exact` at that constant density (the
    regularised solver is not needed for a starting guess). The top wall of shear with gravity moves at
    ``V``; gravity counts by its component along the flow (chute) or across it (the others). Where the
    law has no steady flow for the layer (e.g. a slope beyond ``mu_2``) or the law
    cannot be read, ``u`` is None and ``info["reason"]`` says why: the run starts from the prepared
    velocities.
    """
    from ..continuum import exact
    from ..continuum.law import load_solver_law
    from ..presets import resource_dir

    g = scene.geometry
    n, nb = system.n, system.nb
    rad = system.rad
    r_b = float(rad[n:n + nb].mean()) if nb else 0.0
    r_t = float(rad[n + nb:].mean()) if system.nt else 0.0
    M_per_L = float(system.mass[:n].sum()) / g.L
    info = {"from": "law"}
    try:
        path = resource_dir("continuum").joinpath(*START_LAW)
        slaw = load_solver_law(path, delta=0.0)
        info["law"] = str(path)
        th = math.radians(g.angle_deg)
        if g.walls == "base":
            I = float(slaw.I_of_mu(math.tan(th)))
            nu = float(slaw.nu(I)) if slaw.dilatancy is not None else 0.8
            depth = M_per_L / (slaw.grain_density * nu)
            ex = exact.inclined_plane(slaw, depth, g.angle_deg, g.gravity, "constant", nu)
        else:
            width = system.y_top - r_t - r_b
            nu = M_per_L / (width * slaw.grain_density)
            if g.walls == "chute":
                ex = exact.vertical_chute(slaw, width, scene.drive.P, g.gravity * math.sin(th), "constant", nu)
            else:
                ex = exact.shear_gravity(slaw, width, V, scene.drive.P, g.gravity * math.cos(th), "constant", nu)
    except ConfigError as exc:   # NoSteadyFlow is one, and so is a missing or malformed law
        return None, None, {"from": "prepared", "reason": str(exc).splitlines()[0]}
    grid = np.linspace(0.0, ex.L, 401)
    u_grid = ex.u(grid)
    yc = np.clip(system.pos[:n, 1] - r_b, 0.0, ex.L)
    u = np.interp(yc, grid, u_grid)
    du = np.interp(yc, grid, np.gradient(u_grid, grid))
    info.update(kind=ex.kind, thickness=float(ex.L), u_max=float(u_grid.max()))
    return u, du, info


class RunStopped(RuntimeError):
    """A run-time guard stopped the run (overlap, NaN, runaway wall, lost grains)."""


class Interrupted(RuntimeError):
    """SIGINT / SIGTERM: a checkpoint was written, the run can be resumed."""


_GUARD_MESSAGES = {
    K.BAD_NUMBER: "NaN or Inf in the state (time step too large for the stiffness? try a smaller "
                  "run.dt_over_tau_c)",
    K.OVERLAP: "an overlap of {hmax:.3g} d exceeded run.max_overlap = {maxh:g} (contacts too soft for the "
               "pressure or the impact speeds: raise material.kappa or lower drive.I; or a time step too "
               "large for the collisions: lower run.dt_over_tau_c)",
    K.LIST_OVERFLOW: "the neighbour list overflowed (grains piled into one another: an exploding state; "
                     "lower run.dt_over_tau_c or raise material.kappa)",
}


def build_lees_edwards(scene: Scene) -> System:
    """The Lees-Edwards cell of ``scene``: a loose packing at rest filling ``[0, L) x [0, H)``, with the
    height under pressure control for the compaction (``_prepare_step`` fixes it afterwards if
    ``drive.pressure_control = false``)."""
    rng = np.random.default_rng(scene.run.seed)
    p = scene.grains.polydispersity
    try:
        pos, d, height = prepare.loose_block(rng, scene.n_flowing, scene.geometry.L, p, 0.0)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    feats = replace(features_of(scene), wall=K.WALL_LE_P)
    return System(pos, d / 2, prepare.masses(d, p), len(d), 0, 0, parameters(scene), feats, y_top=height)


def build_system(scene: Scene) -> System:
    """Walls and a loose packing of ``scene``, at rest (MODEL.md, "Preparation")."""
    if scene.lees_edwards:
        return build_lees_edwards(scene)
    rng = np.random.default_rng(scene.run.seed)
    p = scene.grains.polydispersity
    L = scene.geometry.L
    walls = scene.geometry.walls
    dmax = 1.0 + p
    parts_pos, parts_d = [], []
    n = scene.n_flowing
    wall_d = scene.geometry.wall_d
    y0 = (wall_d * dmax + dmax) / 2 + 0.05 if walls != "none" else 0.0
    try:
        pos, d, ytop_grains = prepare.loose_block(rng, n, L, p, y0)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    parts_pos.append(pos)
    parts_d.append(d)
    nb = nt = 0
    if walls != "none":
        wp, wd = prepare.wall_row(rng, L, p, 0.0, wall_d)
        parts_pos.append(wp)
        parts_d.append(wd)
        nb = len(wd)
    y_top = 0.0
    if walls in ("shear", "chute"):
        y_top = ytop_grains + wall_d * dmax / 2 + 0.05
        tp, td = prepare.wall_row(rng, L, p, y_top, wall_d)
        parts_pos.append(tp)
        parts_d.append(td)
        nt = len(td)
    pos = np.concatenate(parts_pos)
    d = np.concatenate(parts_d)
    mass = prepare.masses(d, p)
    feats = features_of(scene)
    if feats.wall == K.WALL_DRIVEN:  # compacted by a pressure-controlled wall first, then held fixed
        feats = replace(feats, wall=K.WALL_PRESSURE)
    return System(pos, d / 2, mass, n, nb, nt, parameters(scene), feats, y_top=y_top)


# --------------------------------------------------------------------------- samples
@dataclass
class Samples:
    """Per-sample measurements (lists of arrays; stacked on output)."""

    ts: dict = field(default_factory=dict)      # name -> list of floats (every sample, all phases)
    cen: list = field(default_factory=list)     # averaging phase: (NC,) per sample
    slab: list = field(default_factory=list)    # averaging phase: (ya, yb) per sample
    prof: list = field(default_factory=list)    # averaging phase: (nb, NF) per sample
    fab: list = field(default_factory=list)     # averaging phase: (nphi, 3) per sample

    def add_ts(self, **vals):
        for k, v in vals.items():
            self.ts.setdefault(k, []).append(float(v))

    def arrays(self) -> dict:
        d = {f"ts_{k}": np.asarray(v) for k, v in self.ts.items()}
        d["cen"] = np.asarray(self.cen).reshape(-1, O.NC)
        d["slab"] = np.asarray(self.slab).reshape(-1, 2)
        if self.prof:
            d["prof"] = np.asarray(self.prof)
        if self.fab:
            d["fab"] = np.asarray(self.fab)
        return d

    @classmethod
    def from_arrays(cls, d: dict) -> "Samples":
        s = cls()
        s.ts = {k[3:]: list(map(float, d[k])) for k in d if k.startswith("ts_")}
        s.cen, s.slab = list(d["cen"]), list(d["slab"])
        s.prof = list(d["prof"]) if "prof" in d else []
        s.fab = list(d["fab"]) if "fab" in d else []
        return s


# --------------------------------------------------------------------------- run state
@dataclass
class RunState:
    """Where a run stands, besides its :class:`System` and its :class:`Samples`: everything the run
    loop carries from one sampling interval to the next, and so everything a checkpoint keeps of it.

    Arrays are stored as checkpoint arrays, everything else as JSON (floats round-trip exactly).
    """

    phase: str = "prepare"          # prepare, transient, average, done
    V: float = 0.0                  # top-wall velocity
    gd_est: float = 0.0             # shear-rate estimate (central or bulk) that counts the strain
    strain_tr: float = 0.0          # strain sheared in the transient
    strain_avg: float = 0.0         # strain averaged so far
    steady: bool = False            # the transient ended in a steady state
    stopped: bool = False           # a gravity flow came to rest in the transient (``_has_stopped``)
    stop_reason: str = ""           # why the run ended otherwise (a note in summary.json)
    start: dict | None = None       # started from a neighbour's steady state (``from_neighbour``): its
                                    # folder, I and the velocity factor; None after a preparation
    gravity_start: dict | None = None  # a gravity flow's start of the transient (``law_start_profile``)
    t_prepare_end: float = 0.0      # time at which the preparation ended
    prep_last_H: float | None = None  # gap (or mean height) at the end of the last preparation chunk
    wall_time: float = 0.0          # seconds spent in run(), summed over resumes
    bins: list | None = None        # observation slabs [y0, width, count] (bin_factor per profile slab)
    bin_factor: int = 1
    u_ref: np.ndarray | None = None  # running mean velocity and rotation per slab (reference of the
    w_ref: np.ndarray | None = None  # fluctuations)
    windows: list = field(default_factory=list)  # closed transient windows (dicts: H, E, I, V, Q, adjusted)
    # the open transient window (run.window_strain of strain): number of samples and sums of H, E, m vx, m per slab
    win_n: int = 0
    win_H: float = 0.0
    win_E: float = 0.0
    win_mvx: np.ndarray | None = None
    win_m: np.ndarray | None = None

    def split(self) -> tuple[dict, dict]:
        """(JSON-serialisable values, arrays)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        arrays = {k: v for k, v in values.items() if isinstance(v, np.ndarray)}
        return {k: v for k, v in values.items() if k not in arrays}, arrays

    @classmethod
    def join(cls, values: dict, arrays: dict) -> "RunState":
        return cls(**values, **{k: np.array(v) for k, v in arrays.items()})


# --------------------------------------------------------------------------- checkpoints
def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        if k == "checksum":
            continue
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_checkpoint(path: Path, arrays: dict) -> None:
    arrays = dict(arrays)
    arrays["checksum"] = np.array(_checksum(arrays))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: Path) -> dict:
    """Load and verify a checkpoint; a truncated or corrupted file is refused with a clear message."""
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ConfigError(f"{path}: no checkpoint to resume from") from None
    except Exception as exc:  # zipfile.BadZipFile, ValueError, EOFError, ...
        raise ConfigError(f"{path}: checkpoint is unreadable (truncated or corrupted: {exc}); "
                          "delete it to start again") from None
    if "checksum" not in d or str(d["checksum"]) != _checksum(d):
        raise ConfigError(f"{path}: checkpoint checksum mismatch (corrupted file); delete it to start again")
    return d


def save_run(path: Path, scene: Scene, sys_state: dict, samples: Samples, state: RunState) -> None:
    """The checkpoint of a run: system arrays ``sys_*``, samples ``smp_*``, run-state arrays ``run_*``,
    and ``meta`` (JSON: the rest of the run state, the scene, the version)."""
    values, arrays = state.split()
    out = {f"sys_{k}": v for k, v in sys_state.items()}
    out.update({f"smp_{k}": v for k, v in samples.arrays().items()})
    out.update({f"run_{k}": v for k, v in arrays.items()})
    out["meta"] = np.array(json.dumps({"state": values, "scene": scene.to_dict(), "version": __version__}))
    write_checkpoint(path, out)


def load_run(path: Path) -> tuple[Scene, System, Samples, RunState]:
    """What ``save_run`` wrote; a checkpoint of another layout is refused with a clear message."""
    d = read_checkpoint(path)
    meta: dict = {}

    def part(prefix):
        return {k[len(prefix):]: v for k, v in d.items() if k.startswith(prefix)}

    try:
        meta = json.loads(str(d["meta"]))
        scene_table = comparable(meta["scene"])  # a gravity flow's table without run.gravity_start: prepared
        parts = (System.from_state(part("sys_")), Samples.from_arrays(part("smp_")),
                 RunState.join(meta["state"], part("run_")))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: checkpoint of another layout (written by granrheo "
                          f"{meta.get('version', '?')}: {exc!r}); "
                          "delete it to start again") from None
    return (scene_from_dict(scene_table, source=str(path)),) + parts


# --------------------------------------------------------------------------- the run
class Simulation:
    """One run of a scene. See the module docstring for the phases.

    A run is its scene, its :class:`System`, its :class:`Samples` and its
    :class:`RunState`; ``checkpoint`` writes the last three and ``resume``
    reads them back. ``run()`` goes to the end; to drive a run by hand
    (benchmarks, tests) use ``step()`` (one unit of the current phase),
    ``run_until(phase)`` and ``advance(steps)``.
    """

    def __init__(self, scene: Scene, out_dir: str | Path | None = None, quiet: bool = True,
                 progress: bool | None = None):
        self._attach(scene, out_dir, quiet, progress, build_system(scene), Samples(), RunState())

    def _attach(self, scene, out_dir, quiet, progress, system: System, samples: Samples, state: RunState):
        self.scene = scene
        self.out = Path(out_dir) if out_dir is not None else None
        self.quiet = quiet
        self.progress = (not quiet and sys.stderr.isatty()) if progress is None else progress
        self.sys = system
        self.samples = samples
        self.state = state
        # derived, not state: rebuilt from the above after a resume
        self._psum = None          # running sums of samples.prof (see _profile_sums)
        self._good_state = None    # the last system state that passed every guard
        self._interrupt = None     # the signal that asked the run to stop

    @classmethod
    def resume(cls, out_dir: str | Path, scene: Scene | None = None, quiet: bool = True,
               progress: bool | None = None) -> "Simulation":
        """Continue the run stored in ``out_dir/checkpoint.npz``.

        If ``scene`` is given it must equal the checkpoint's scene except for
        the length of the averaging (``run.strain``, ``run.target_error``,
        ``run.max_strain``, ``run.checkpoint_every_s``), which may be extended: a finished run
        goes back to averaging for a longer ``run.strain`` or a ``run.target_error`` it has not met
        (up to ``run.max_strain``).
        """
        out = Path(out_dir)
        saved, system, samples, state = load_run(out / "checkpoint.npz")
        if scene is not None:
            a, b = comparable(saved.to_dict()), comparable(scene.to_dict())
            for k in ("strain", "target_error", "max_strain", "checkpoint_every_s"):
                a["run"].pop(k, None)
                b["run"].pop(k, None)
            a.pop("name", None)
            b.pop("name", None)
            if a != b:
                diff = (first_difference(a, b) or ("(top)",))[0]
                raise ConfigError(f"--resume: the scene differs from the checkpoint's at {diff}; "
                                  "resume with the same scene or start a new run")
        else:
            scene = saved
        self = cls.__new__(cls)
        self._attach(scene, out, quiet, progress, system, samples, state)
        r = scene.run
        if state.phase == "done" and (r.strain > state.strain_avg + 1e-9 or (
                r.target_error > 0 and state.strain_avg < r.max_strain - 1e-9 and not self.target_reached())):
            state.phase = "average"  # extend a finished run: a longer run.strain or an unmet run.target_error
        return self

    @classmethod
    def from_neighbour(cls, scene: Scene, out_dir: str | Path | None, donor: str | Path, quiet: bool = True,
                       progress: bool | None = None) -> "Simulation":
        """A run of ``scene`` that starts from the steady state of a neighbouring point instead of a
        preparation: the last state of ``donor/checkpoint.npz``, a run of the same scene at another
        ``drive.I`` (plane shear, ``drive.I`` set) whose transient ended in a steady state.

        Every grain velocity and rotation rate is multiplied by ``drive.I / donor's drive.I`` (the
        inertial scaling: at fixed structure the velocity field scales with the shear rate), the top
        wall moves at the new target velocity, and the run goes through the usual transient (its steady
        state is judged by ``_is_steady`` as after a preparation) and averaging. The contact network,
        positions, gap and packing are the donor's; only the solid-fraction change between the two I
        (about 0.005 between neighbouring points of the quick sweep) has to relax. ``summary.json``
        records ``start = {"from": donor folder, "I": donor's drive.I, "velocity_factor": ...}``; its
        ``steps`` and ``wall_time_s`` count this run only. A ConfigError names the first difference when
        the donor is not such a run.
        """
        donor = Path(donor)
        saved, system, _, dstate = load_run(donor / "checkpoint.npz")
        a, b = comparable(saved.to_dict()), comparable(scene.to_dict())
        for t in (a, b):
            t.pop("name", None)
            t["drive"].pop("I", None)
            for k in ("strain", "target_error", "max_strain", "checkpoint_every_s"):
                t["run"].pop(k, None)
        if a != b:
            diff = (first_difference(a, b) or ("(top)",))[0]
            raise ConfigError(f"{donor}: not a neighbour of this point (its scene differs at {diff})")
        if not (scene.geometry.walls == "shear" and scene.geometry.gravity == 0.0 and scene.drive.I > 0
                and saved.drive.I > 0):
            raise ConfigError(f"{donor}: a neighbour start needs plane shear without gravity driven at drive.I")
        if dstate.phase not in ("average", "done") or not dstate.steady:
            raise ConfigError(f"{donor}: its run has not reached a steady state (phase {dstate.phase})")
        factor = float(scene.drive.I / saved.drive.I)
        n = system.n
        for arr in (system.vel, system.vp, system.omega, system.wp):
            arr[:n] *= factor
        self = cls._continued(scene, out_dir, quiet, progress, system)
        self.state.start = {"from": str(donor), "I": float(saved.drive.I), "velocity_factor": factor}
        self._set_V(self._target_V())
        self.state.gd_est = self._nominal_rate()
        self._setup_bins()
        return self

    @classmethod
    def from_flow(cls, scene: Scene, out_dir: str | Path | None, donor: str | Path, quiet: bool = True,
                  progress: bool | None = None) -> "Simulation":
        """A run of an incline or chute that starts from the last state of ``donor/checkpoint.npz``, a
        steady flow of the same scene at another ``geometry.angle_deg``: positions, velocities, spins and
        contacts kept, gravity turned to the scene's angle (the protocol of Pouliquen's h_stop: a flow
        that is left to decelerate or to settle at the new angle). ``summary.json`` records ``start =
        {"from": donor folder, "angle_deg": the donor's}`` and ``gravity_start = {"from": "flow", ...}``;
        ``steps`` and ``wall_time_s`` count this run only. A ConfigError names the first difference when
        the donor is not such a run."""
        from .variant import parameters

        donor = Path(donor)
        saved, system, _, dstate = load_run(donor / "checkpoint.npz")
        a, b = comparable(saved.to_dict()), comparable(scene.to_dict())
        for t in (a, b):
            t.pop("name", None)
            t["geometry"].pop("angle_deg", None)
            t.pop("run", None)
        if a != b:
            diff = (first_difference(a, b) or ("(top)",))[0]
            raise ConfigError(f"{donor}: not the same flow at another angle (its scene differs at {diff})")
        if scene.geometry.walls not in ("base", "chute") or scene.geometry.gravity <= 0.0:
            raise ConfigError(f"{donor}: a flow start needs an incline or a chute (geometry.walls = base or chute)")
        if dstate.phase not in ("average", "done") or not dstate.steady or dstate.stopped:
            raise ConfigError(f"{donor}: its run is not a steady flow (phase {dstate.phase})")
        prm = parameters(scene)
        system.prm[K.P_GX], system.prm[K.P_GY] = prm[K.P_GX], prm[K.P_GY]
        self = cls._continued(scene, out_dir, quiet, progress, system)
        angle = float(saved.geometry.angle_deg)
        self.state.start = {"from": str(donor), "angle_deg": angle}
        self.state.gravity_start = {"from": "flow", "donor": str(donor), "donor_angle_deg": angle}
        self._set_V(0.0)
        self.state.gd_est = self._nominal_rate()
        self._setup_bins()
        return self

    @classmethod
    def _continued(cls, scene, out_dir, quiet, progress, system) -> "Simulation":
        """A run of ``scene`` whose transient starts from a donor's ``system`` (its velocities and
        parameters already set by the caller): its neighbour list rebuilt, its step count from zero (the
        donor's steps are the donor's cost), no preparation."""
        self = cls.__new__(cls)
        self._attach(scene, out_dir, quiet, progress, system, Samples(), RunState())
        s, st = self.sys, self.state
        s.rebuild()   # the neighbour list's affine velocity profile, of the donor's (rescaled) velocities
        steps0 = s.steps
        s.ic[K.I_STEP] -= steps0
        s.ic[K.I_SB] -= steps0
        st.phase = "transient"
        st.t_prepare_end = s.time
        return self

    # ------------------------------------------------------------ properties
    @property
    def phase(self) -> str:
        """prepare, transient, average or done."""
        return self.state.phase

    @property
    def bins(self):
        """The observation slabs ``(y0, width, count)``, set at the end of the preparation."""
        return self.state.bins

    @property
    def wall_time(self) -> float:
        """Seconds spent in ``run()``, summed over resumes."""
        return self.state.wall_time

    @property
    def n(self) -> int:
        return self.sys.n

    @property
    def H(self) -> float:
        return self.sys.y_top

    @property
    def shear_only(self) -> bool:
        """Plane shear without gravity: the uniform flow whose central rate counts the strain."""
        return self.scene.geometry.walls in ("shear", "lees-edwards") and self.scene.geometry.gravity == 0.0

    def _set_V(self, V: float):
        self.state.V = float(V)
        self.sys.sc[K.S_V] = self.state.V

    # ------------------------------------------------------------ sampling
    def _setup_bins(self):
        sc, st = self.scene, self.state
        # observation slabs: bin_factor per profile slab, fine enough for the Gaussian kernel
        cg = sc.measure.cg_width
        st.bin_factor = min(max(int(math.ceil(4.0 * sc.measure.bin_width / cg - 1e-9)), 1), 8) if cg > 0 else 1
        bw = sc.measure.bin_width / st.bin_factor
        if sc.has_top_wall or sc.lees_edwards:
            ymax = 1.25 * self.H + 2.0
        else:
            ymax = 1.3 * float(self.sys.pos[: self.n, 1].max()) + 2.0
        nb = int(math.ceil(ymax / bw))
        st.bins = [0.0, bw, nb]
        st.u_ref = np.zeros(nb)
        st.w_ref = np.zeros(nb)
        if sc.has_top_wall or sc.lees_edwards:  # linear start so that the first fluctuations are sensible
            yc = (np.arange(nb) + 0.5) * bw
            st.u_ref[:] = np.clip(yc / max(self.H, 1e-9), 0.0, 1.0) * st.V

    def _central_slab(self) -> tuple[float, float]:
        ex = self.scene.measure.exclude
        if self.scene.lees_edwards:  # the whole cell: no walls, no excluded zone
            return 0.0, self.H
        if self.scene.has_top_wall:
            return 0.5 + ex, self.H - 0.5 - ex
        top = float(np.percentile(self.sys.pos[: self.n, 1], 99)) if self.n else 0.0
        return 0.5 + ex, top - ex

    def _observe(self):
        s, sc, st = self.sys, self.scene, self.state
        y0, bw, nb = st.bins
        ya, yb = self._central_slab()
        prof, cen, fab = O.observe(s, y0, bw, nb, ya, yb, st.u_ref, st.w_ref, sc.measure.fabric_bins)
        return prof, cen, fab, (ya, yb)

    def _record_ts(self, wall: dict):
        L = self.scene.geometry.L
        fy = wall["Fy_top"]
        self.samples.add_ts(t=self.sys.time, H=wall["y_top"], H_raw=self.sys.y_top, P_wall=fy / L,
                            P_bottom=-wall["Fy_bot"] / L,
                            mu_wall=(-wall["Fx_top"] / fy) if fy > 0 else math.nan,
                            mu_bottom=(wall["Fx_bot"] / -wall["Fy_bot"]) if wall["Fy_bot"] < 0 else math.nan,
                            E_kin=self.sys.kinetic_energy(), V=self.state.V,
                            phase={"prepare": 0, "transient": 1, "average": 2}.get(self.phase, 3))

    def _update_refs(self, prof):
        """Running mean velocity / rotation profiles (reference for the fluctuations)."""
        st = self.state
        m = prof[:, O.F_M]
        c = prof[:, O.F_COUNT]
        ok = m > 0
        a = 0.1 if st.phase == "transient" else None
        if a is None:  # averaging: cumulative mean over all averaging samples
            k = len(self.samples.prof) + 1
            a = 1.0 / k if k > 1 else 0.2
        st.u_ref[ok] += a * (prof[ok, O.F_MVX] / m[ok] - st.u_ref[ok])
        okc = c > 0
        st.w_ref[okc] += a * (prof[okc, O.F_W] / c[okc] - st.w_ref[okc])

    # ------------------------------------------------------------ stepping
    def advance(self, steps: int):
        """Advance the system by ``steps`` time steps (fewer if ``run.max_steps`` comes first), without
        sampling, then apply the run-time guards: RunStopped if the state is bad (NaN, overlap, lost
        grains, runaway wall, kinetic-energy blow-up, ``run.max_steps`` reached)."""
        sc = self.scene
        if sc.run.max_steps:
            steps = max(1, min(steps, sc.run.max_steps - self.sys.steps))
        st = self.sys.advance(steps)
        if st not in (K.OK, K.LIST_FULL):
            msg = _GUARD_MESSAGES.get(st, f"guard {st}")
            raise RunStopped(msg.format(hmax=self.sys.sc[K.S_HMAX], maxh=sc.run.max_overlap))
        n = self.n
        if n and sc.geometry.walls != "none":
            y = self.sys.pos[:n, 1]
            top = self.H + 1.0 if sc.has_top_wall else math.inf
            if y.min() < -1.0 or y.max() > top:
                raise RunStopped("grains escaped through a wall (time step too large or contacts too soft: "
                                 "lower run.dt_over_tau_c or raise material.kappa)")
        if n:
            # kinetic-energy blow-up: a grain far faster than every velocity scale of the scene
            vmax = float(np.sqrt((self.sys.vel[:n] ** 2).sum(axis=1).max()))
            g = sc.geometry.gravity
            depth = self.H if sc.has_top_wall else n / max(sc.geometry.L, 1.0)
            scale = abs(self.state.V) + math.sqrt(sc.drive.P) + math.sqrt(g * max(depth, 1.0))
            if not vmax < 50.0 * scale:
                raise RunStopped(f"kinetic energy blow-up: a grain moves at {vmax:.3g} sqrt(P/m), 50 times the "
                                 "scene's velocity scale (an accelerating flow with no steady state, e.g. a "
                                 "slope above the material's friction, or an unstable integration: lower "
                                 "run.dt_over_tau_c)")
        if sc.pressure_controlled and self.H > 50.0 * max(self.scene.geometry.L, 1.0) + 10 * n:
            raise RunStopped("the top wall ran away: the pressure-controlled wall lost the grains (dilute "
                             "limit; lower drive.I or raise drive.gp)")
        if sc.run.max_steps and self.sys.steps >= sc.run.max_steps:
            raise RunStopped(f"run.max_steps = {self.scene.run.max_steps} reached")
        # the state passed every guard: keep it as the last good one (a copy of ~100 B per grain,
        # once per sampling interval), written as checkpoint_failed.npz if a later chunk goes wrong
        self._good_state = self.sys.state_arrays()

    def step(self) -> str:
        """One unit of the current phase: a preparation chunk of 2 time units, or one sampling
        interval (``1 / run.samples_per_strain`` of strain) of the transient or the averaging, with
        its phase change; returns the phase after it. The run loop is ``step()`` until done."""
        if self.phase == "done":
            raise ValueError("the run is done: nothing to step (extend it with Simulation.resume and a "
                             "longer run.strain)")
        {"prepare": self._prepare_step, "transient": self._transient_step,
         "average": self._average_step}[self.phase]()
        return self.phase

    def run_until(self, phase: str) -> None:
        """``step()`` until the run is in ``phase`` (``"transient"``: a prepared packing, sheared at the
        target; ``"average"``: a steady state); ValueError if the run has gone past it."""
        order = ("prepare", "transient", "average", "done")
        if phase not in order:
            raise ValueError(f"phase {phase!r}: one of {', '.join(order)}")
        while order.index(self.phase) < order.index(phase):
            self.step()
        if self.phase != phase:
            raise ValueError(f"the run is in phase {self.phase!r}, past {phase!r}")

    def _prepare_step(self):
        """Compaction by the walls (or settling under gravity) until the packing stops moving."""
        sc, s, st = self.scene, self.sys, self.state
        chunk = max(1, int(round(2.0 / sc.dt)))  # 2 time units
        if s.steps == 0:
            if sc.run.preparation == "dense":
                s.prm[K.P_MU] = 0.0
                self._set_V(0.0)
            elif sc.geometry.walls in ("shear", "lees-edwards"):
                V_slow = 0.01 * math.sqrt(sc.drive.P) * self.H
                target = self._target_V()
                self._set_V(min(V_slow, target) if target > 0 else V_slow)
        s.reset_wall_sums()
        self.advance(chunk)
        wall = s.wall_means()
        self._record_ts(wall)
        H = self.H if sc.has_top_wall or sc.lees_edwards else float(np.mean(s.pos[: self.n, 1]))
        done = False
        if st.prep_last_H is not None:
            touching = (not sc.has_top_wall) or wall["Fy_top"] > 0.5 * sc.drive.P * sc.geometry.L
            # sheared or gravity-driven packings never come to rest: their height must stop changing
            calm = (s.kinetic_energy() / max(self.n, 1) < 1e-3 * sc.drive.P
                    or sc.geometry.walls in ("shear", "lees-edwards")
                    or sc.geometry.gravity > 0.0)
            done = touching and calm and abs(H - st.prep_last_H) < 1e-3 * max(H, 1.0)
        st.prep_last_H = H
        if done or s.time > 400.0 + 0.5 * self.n:
            s.prm[K.P_MU] = sc.material.mu
            if sc.lees_edwards:  # the gain of the height control, checked on the prepared packing's stiffness
                s.prm[K.P_GP] = s.le_pressure_gain()
            fixed = features_of(sc).wall
            if fixed in (K.WALL_DRIVEN, K.WALL_LE) and s.features.wall != fixed:
                # hold the gap fixed from now on
                s.features = replace(s.features, wall=fixed)
                s.sc[K.S_HDOT] = 0.0
                if sc.lees_edwards and sc.geometry.nu > 0.0:
                    self._hold_solid_fraction(sc.geometry.nu)
            st.t_prepare_end = s.time
            st.phase = "transient"
            self._set_V(self._target_V())
            if sc.geometry.walls in ("shear", "lees-edwards"):
                # start from the linear velocity profile of the target flow (momentum would
                # otherwise take ~H^2 / (mu P / (rho gamma_dot)) to diffuse across the layer)
                y = s.pos[: self.n, 1]
                s.vel[: self.n, 0] = st.V * np.clip(y / max(self.H, 1e-9), 0.0, 1.0)
                s.vp[: self.n, 0] = s.vel[: self.n, 0]
            if sc.gravity_flow:
                self._start_gravity_flow()
            st.gd_est = self._nominal_rate()
            self._setup_bins()

    def _start_gravity_flow(self):
        """``run.gravity_start = "law"``: the grains of a gravity flow start the transient from the steady
        profile of the reference law (:func:`law_start_profile`) instead of the velocities of the
        preparation, which accelerates (incline), overshoots (chute: the loose packing slides down as a
        plug, about 15 times the steady kinetic energy) or shears the whole gap (shear with gravity,
        whose steady flow is localised under the top wall). Each grain gets ``u(y)`` along the flow and
        the spin ``-du/dy / 2`` of the mean flow's rotation; its velocity across the flow is kept. The
        transient still ends on ``_is_steady`` alone."""
        s, n, st = self.sys, self.n, self.state
        if self.scene.run.gravity_start != "law":
            st.gravity_start = {"from": "prepared"}
            return
        u, du, info = law_start_profile(self.scene, s, st.V)
        st.gravity_start = info
        if u is None:
            return
        s.vel[:n, 0] = u
        s.vp[:n, 0] = u
        s.omega[:n] = -0.5 * du
        s.wp[:n] = s.omega[:n]
        s.rebuild()   # the neighbour list's affine velocity profile, of the new velocities

    def _hold_solid_fraction(self, nu: float):
        """Lees-Edwards cell at fixed height: remap it to the solid fraction ``nu`` (``geometry.nu``)."""
        s = self.sys
        area = float(np.sum(np.pi * s.rad[: self.n] ** 2))
        status = s.remap_height(area / (nu * self.scene.geometry.L))
        if status not in (K.OK, K.LIST_FULL):
            raise RunStopped(_GUARD_MESSAGES.get(status, f"guard {status}").format(
                hmax=s.sc[K.S_HMAX], maxh=self.scene.run.max_overlap) + " (while bringing the cell to geometry.nu)")

    def _target_V(self) -> float:
        d = self.scene.drive
        if d.I > 0:
            return d.I * math.sqrt(d.P) * self.H
        return d.V

    def _nominal_rate(self) -> float:
        """Shear rate used to count strain: the target (I-driven) or V/H; gravity flows without a moving
        wall: sqrt(g/d) until the first window's bulk rate (``_bulk_rate``) replaces it."""
        sc = self.scene
        if sc.geometry.walls in ("shear", "lees-edwards"):
            if sc.drive.I > 0 and sc.drive.I_control == "central":
                return sc.drive.I * math.sqrt(sc.drive.P)
            return self.state.V / max(self.H, 1e-9)
        return math.sqrt(max(sc.geometry.gravity, 1e-12))

    def _steps_per_sample(self) -> int:
        rate = max(self.state.gd_est, 1e-9)
        return max(1, int(round(1.0 / (self.scene.run.samples_per_strain * rate * self.scene.dt))))

    def _central_rate(self, mvx, m) -> float:
        """Slope of the mean velocity over the central slabs (weighted least squares)."""
        y0, bw, nb = self.state.bins
        ya, yb = self._central_slab()
        return rate_from_profile(mvx, m, y0 + (np.arange(nb) + 0.5) * bw, ya, yb)

    def _bulk_rate(self, mvx, m) -> float:
        """Bulk shear rate of a non-uniform flow, which counts its strain: V / H with a moving wall,
        the velocity difference across the layer over its depth (free surface) or over the half-width
        (chute)."""
        sc = self.scene
        if sc.geometry.walls == "shear":
            return self.state.V / max(self.H, 1e-9)
        ok = m > 0.3 * np.median(m[m > 0]) if (m > 0).any() else m > 0
        if ok.sum() < 3:
            return math.nan
        y0, bw, nb = self.state.bins
        yc = y0 + (np.arange(nb) + 0.5) * bw
        u = mvx[ok] / m[ok]
        if sc.geometry.walls == "chute":
            extent = 0.5 * self.H
        else:
            extent = max(float(yc[ok].max() - yc[ok].min()), bw)
        return float((u.max() - u.min()) / max(extent, 1e-9))

    def _sample_interval(self):
        """Advance one sampling interval, record the time series, observe; returns what was seen."""
        s = self.sys
        nsps = self._steps_per_sample()
        s.reset_wall_sums()
        self.advance(nsps)
        wall = s.wall_means()
        self._record_ts(wall)
        prof, cen, fab, slab = self._observe()
        self._update_refs(prof)
        return nsps, wall, prof, cen, fab, slab

    def _transient_step(self):
        sc, s, st = self.scene, self.sys, self.state
        nsps, wall, prof, cen, fab, slab = self._sample_interval()
        if st.win_n == 0:  # open a window
            st.win_H, st.win_E = 0.0, 0.0
            st.win_mvx, st.win_m = np.zeros(st.bins[2]), np.zeros(st.bins[2])
        st.win_H += wall["y_top"]
        st.win_E += s.kinetic_energy()
        st.win_n += 1
        st.win_mvx += prof[:, O.F_MVX]
        st.win_m += prof[:, O.F_M]
        st.strain_tr += nsps * sc.dt * st.gd_est
        if st.win_n >= max(1, round(sc.run.samples_per_strain * sc.run.window_strain)):  # run.window_strain
            self._close_window()

    def _close_window(self):
        sc, st = self.scene, self.state
        n, mvx, m = st.win_n, st.win_mvx, st.win_m
        win = {"H": st.win_H / n, "E": st.win_E / n}
        st.win_n, st.win_mvx, st.win_m = 0, None, None
        gd = self._central_rate(mvx, m) if sc.has_top_wall or sc.lees_edwards else math.nan
        I_meas = gd * math.sqrt(1.0 / sc.drive.P) if math.isfinite(gd) else math.nan
        win.update(I=I_meas, V=st.V, Q=float(mvx.sum() / m.sum()) if m.sum() > 0 else math.nan)
        st.windows.append(win)
        adjusted = False
        if sc.geometry.walls == "shear" and sc.drive.I > 0 and sc.drive.I_control == "central" \
                and math.isfinite(I_meas) and I_meas > 0:
            ratio = sc.drive.I / I_meas
            V_nom = sc.drive.I * math.sqrt(sc.drive.P) * win["H"]
            if abs(ratio - 1.0) > 0.02 and len(st.windows) >= 2:
                # damped correction, bounded so that wall slip can never make V run away
                V = st.V * min(max(ratio, 0.8), 1.25) ** 0.8
                self._set_V(min(max(V, 0.8 * V_nom), 3.0 * V_nom))
                adjusted = True
        win["adjusted"] = adjusted
        if self.shear_only and not (sc.drive.I > 0 and sc.drive.I_control == "central"):
            # floored: a shear localised at the walls leaves the centre still, and the transient
            # (counted in central strain) must still end at run.max_transient_strain
            nominal = self._nominal_rate()
            st.gd_est = max(gd, LOCALISED_RATE_FLOOR * nominal) if math.isfinite(gd) and gd > 0 else nominal
        elif not self.shear_only:
            gb = self._bulk_rate(mvx, m)
            st.gd_est = gb if math.isfinite(gb) and gb > 0 else self._nominal_rate()
            if sc.geometry.walls in ("base", "chute"):
                # a decelerating flow: its bulk rate falls towards the noise of a packing at rest, and the
                # windows (one unit of bulk strain each) would grow without bound
                st.gd_est = max(st.gd_est, REST_RATE_FLOOR * self._rest_scale()[1])
        if self._has_stopped():
            st.stopped = True
            st.stop_reason = (f"stopped: the flow came to rest in the transient (rms grain speed below "
                              f"{REST_SPEED:g} sqrt(g h) in {REST_WINDOWS} windows in a row)")
            self._start_averaging(steady=False)
            st.gd_est = self._nominal_rate()  # the averaging of a packing at rest lasts run.strain / sqrt(g/d)
        elif self._is_steady() and not self._window_at_rest(win):
            # a decelerating layer can pass the steadiness tests on the window in which it comes to rest
            self._start_averaging()
        elif st.strain_tr >= sc.run.max_transient_strain:
            st.stop_reason = "no steady state within run.max_transient_strain"
            self._start_averaging(steady=False)

    def _rest_scale(self) -> tuple[float, float]:
        """(sqrt(g h), sqrt(g / h)) of a gravity flow: h the depth (chute: its width), about n / L for a
        free-surface layer at solid fraction ~0.8 of grains of mean area ~0.8 d^2."""
        sc = self.scene
        g = max(sc.geometry.gravity, 1e-12)
        h = self.H if sc.has_top_wall else max(self.n / max(sc.geometry.L, 1.0), 1.0)
        return math.sqrt(g * h), math.sqrt(g / h)

    def _has_stopped(self) -> bool:
        """A gravity flow without a moving wall (incline, chute) that has come to rest: the rms grain
        speed ``sqrt(2 E / M)`` of each of the last ``REST_WINDOWS`` transient windows is below
        ``REST_SPEED sqrt(g h)`` (``_rest_scale``).

        Why this threshold: a flowing layer moves at ``u_mean / sqrt(g h) = beta h / h_stop >= beta``
        (Pouliquen's flow rule, beta ~ 0.1-0.6; a steady flow does not exist slower than at h_stop), and
        its rms speed is at least u_mean; a layer that jams loses its kinetic energy within a few collision
        times (e = 0.1), down to the elastic vibrations of the packing, orders of magnitude below 1e-3.
        Two windows in a row (each one unit of bulk strain: ``1 / (REST_RATE_FLOOR sqrt(g / h)) = 10
        sqrt(h / g)`` once the bulk rate has fallen to its floor, several times the time a grain takes to
        fall its own depth), so that a flow passing through a slow instant is not taken for one at rest.
        Incline and chute only: a moving wall drives its layer, which cannot come to rest."""
        windows = self.state.windows
        if len(windows) < REST_WINDOWS:
            return False
        return all(self._window_at_rest(w) for w in windows[-REST_WINDOWS:])

    def _can_stop(self) -> bool:
        """Incline and chute: gravity flows without a moving wall."""
        sc = self.scene
        return sc.geometry.walls in ("base", "chute") and sc.geometry.gravity > 0.0

    def _window_at_rest(self, w: dict) -> bool:
        """A window (or sample) of an incline or chute whose rms grain speed is that of a layer at rest."""
        return self._can_stop() and bool(at_rest(w["E"], *self._rest_threshold()))

    def _rest_threshold(self) -> tuple[float, float]:
        """(flowing mass, ``sqrt(g h)``): what ``at_rest`` compares a kinetic energy with."""
        return float(np.sum(self.sys.mass[: self.n])), self._rest_scale()[0]

    def _check_rest_in_averaging(self):
        """A steady incline or chute that came to rest during its averaging (``rest_in_averaging``): at
        rest at its end, it is ``stopped`` (what it averaged is not a steady flow); at rest at some sample
        and moving again at the end (stick-slip), it is not steady. Either way the summary's note says when."""
        st, ts = self.state, self.samples.ts
        if not (self._can_stop() and st.steady and not st.stopped) or not ts.get("E_kin"):
            return
        first, at_end = rest_in_averaging(ts["E_kin"], ts["phase"], *self._rest_threshold())
        if first is None:
            return
        t_avg = np.asarray(ts["t"])[np.asarray(ts["phase"]) == 2]
        when = f"at t = {t_avg[first]:.4g}, {first + 1} of {t_avg.size} averaging samples in"
        st.steady = False
        if at_end:
            st.stopped = True
            st.stop_reason = (f"stopped: the flow came to rest during the averaging ({when}; rms grain speed "
                              f"below {REST_SPEED:g} sqrt(g h)): the averages are not those of a steady flow")
        else:
            st.stop_reason = (f"not steady: the flow came to rest during the averaging ({when}) and moved again "
                              "(stick-slip near h_stop)")

    def _is_steady(self) -> bool:
        """The transient is over: at least ``run.transient_strain`` and four windows, no wall-velocity
        correction in the last three, and over the last four windows the gap drifts by less than 0.3 %
        + 0.02 d and the kinetic energy by less than 15 % + ``DRIFT_SIGMAS`` of its trend's error
        (``window_trend``); gravity flows also need a stationary flow rate over sixteen windows
        (``_flow_rate_steady``)."""
        sc, windows = self.scene, self.state.windows
        if self.state.strain_tr < sc.run.transient_strain or len(windows) < 4:
            return False
        last = windows[-4:]
        if any(w["adjusted"] for w in last[1:]):
            return False
        H = np.array([w["H"] for w in last])
        E = np.array([w["E"] for w in last])
        dH = window_trend(H)[0]
        dE, dE_err = window_trend(E)
        ok = dH < 0.003 * H.mean() + 0.02 and dE < 0.15 * E.mean() + DRIFT_SIGMAS * dE_err
        if ok and not self.shear_only:
            ok = self._flow_rate_steady(windows)
        return ok

    def _flow_rate_steady(self, windows) -> bool:
        """Gravity flows approach their steady state slowly (momentum diffuses over the depth in
        ~h^2 rho gamma_dot / (mu P)): over the last 16 windows the mean velocity Q must not drift. The
        drift is that of the least-squares line through the 16 values of Q, as the difference of its
        means over the last 8 and the 8 before (its slope times 8: ``window_trend``'s change times
        8 / 15); it must be below 1 % of Q + 1e-3 sqrt(P) plus ``DRIFT_SIGMAS`` of its standard
        error. The error term is what the window-to-window scatter of Q allows: 10-15 % in the quick
        chute (8-window means differing by 0-20 % in a flow that reached its level within two
        windows), where the bare 1 % ended the transient only when two 8-window means happened to agree
        (44-70 windows); a real relaxation, a smooth drift of Q with little scatter about its line,
        still fails (the chute started from its preparation: Q from 2.2 to 0.55 over 20 windows)."""
        if len(windows) < 16:
            return False
        Q = np.array([w["Q"] for w in windows[-16:]])
        if not np.isfinite(Q).all():
            return False
        change, err = window_trend(Q)
        scale = 8.0 / 15.0
        tol = 0.01 * abs(Q.mean()) + 1e-3 * math.sqrt(self.scene.drive.P)
        return bool(change * scale < tol + DRIFT_SIGMAS * err * scale)

    def _start_averaging(self, steady: bool = True):
        sc, st = self.scene, self.state
        st.steady = steady
        st.phase = "average"
        if sc.geometry.walls == "shear" and sc.drive.I > 0 and sc.drive.I_control == "central":
            I_last = st.windows[-1]["I"] if st.windows else math.nan
            if math.isfinite(I_last) and I_last > 0:
                st.gd_est = I_last * math.sqrt(sc.drive.P)

    def _average_step(self):
        sc, st = self.scene, self.state
        nsps, wall, prof, cen, fab, slab = self._sample_interval()
        smp = self.samples
        smp.cen.append(cen)
        smp.slab.append(np.asarray(slab))
        if sc.measure.profiles:
            smp.prof.append(prof)
        else:  # the central shear rate needs the velocity profile: keep only what it uses
            keep = np.zeros_like(prof)
            keep[:, [O.F_M, O.F_MVX, O.F_COUNT]] = prof[:, [O.F_M, O.F_MVX, O.F_COUNT]]
            smp.prof.append(keep)
        if sc.measure.fabric:
            smp.fab.append(fab)
        st.strain_avg += nsps * sc.dt * st.gd_est
        every = max(int(sc.run.samples_per_strain), 1)
        if self.shear_only and (st.strain_avg >= sc.run.strain - 1e-9 or len(smp.prof) % every == 0):
            # count the strain with the shear rate measured so far (once per unit of strain, so that
            # run.strain is not overshot when the transient's estimate was off), not the estimate
            mvx, m = self._profile_sums()
            # floored as in the transient: a centre that barely shears (a crystallised block sliding at
            # the walls) ends its averaging after at most run.strain / LOCALISED_RATE_FLOOR nominal
            # strain, and the summary flags it localised
            gd = max(self._central_rate(mvx, m), LOCALISED_RATE_FLOOR * self._nominal_rate())
            if math.isfinite(gd) and gd > 0:
                st.strain_avg *= gd / st.gd_est
                st.gd_est = gd
        if st.strain_avg >= sc.run.strain - 1e-9:
            if sc.run.target_error > 0 and st.strain_avg < sc.run.max_strain:
                if not self.target_reached():
                    return
            st.phase = "done"

    def _profile_sums(self):
        """Running sums of the averaging samples' momentum and mass per slab (added one sample at a
        time, in order, so that a resumed run gets the same sums bit for bit)."""
        if self._psum is None:
            self._psum = [0, np.zeros(self.state.bins[2]), np.zeros(self.state.bins[2])]
        acc = self._psum
        for q in range(acc[0], len(self.samples.prof)):
            pr = self.samples.prof[q]
            acc[1] += pr[:, O.F_MVX]
            acc[2] += pr[:, O.F_M]
        acc[0] = len(self.samples.prof)
        return acc[1], acc[2]

    def target_reached(self) -> bool:
        """Whether the averaging so far meets ``run.target_error`` (checked after ``run.strain``).

        The error bar of mu_eff plus its own one-sigma uncertainty must be below the target, the
        mu_eff series must span at least ``granrheo.stats.MIN_TAUS`` of its correlation times (its
        error bar is then uncertain by at most about 35 %), and at least ``MIN_TARGET_SAMPLES``
        samples: a run stops neither on an error bar that is low by chance nor before its correlation
        time is known. With ``run.strain = 0`` this alone sets the length of the averaging.
        """
        if len(self.samples.cen) < MIN_TARGET_SAMPLES:
            return False
        est = summary.mu_eff_estimate(self)
        return bool(est.ok and est.err_upper <= self.scene.run.target_error)

    # ------------------------------------------------------------ driver
    def _on_signal(self, signum, frame):
        self._interrupt = signum

    def request_stop(self, signum: int = signal.SIGINT):
        """Ask a running (or about to run) simulation to checkpoint and raise Interrupted at its next
        check (within one sampling interval); safe from another thread or a signal handler."""
        self._interrupt = signum

    def run(self) -> dict:
        """Run to the end (or to an interruption); write the outputs; return the summary."""
        st = self.state
        handlers = {}
        if _main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, self._on_signal)
        t0 = time.perf_counter()
        t_ckpt = t0
        bar = self._progress_bar()
        steps0 = self.sys.steps
        try:
            while self.phase != "done":
                self.step()
                now = time.perf_counter()
                if bar is not None:
                    self._update_bar(bar, now - t0, self.sys.steps - steps0)
                if self._interrupt is not None:
                    st.wall_time += now - t0
                    t0 = now
                    self.checkpoint()
                    raise Interrupted(f"interrupted by signal {self._interrupt}; checkpoint written to "
                                      f"{self.out / 'checkpoint.npz' if self.out else '(no folder)'}; "
                                      "continue with --resume")
                if self.out is not None and now - t_ckpt > self.scene.run.checkpoint_every_s:
                    st.wall_time += now - t0
                    t0 = now
                    self.checkpoint()
                    t_ckpt = time.perf_counter()
        except RunStopped as exc:
            st.wall_time += time.perf_counter() - t0
            if self.out is not None:  # the last state that passed the guards (or the bad one if none did)
                self.checkpoint(name="checkpoint_failed.npz", sys_state=self._good_state)
            raise RunStopped(f"run stopped at t = {self.sys.time:.4g} (step {self.sys.steps}, phase "
                             f"{self.phase}): {exc}") from None
        finally:
            if bar is not None:
                bar.close()
            for sig, h in handlers.items():
                signal.signal(sig, h)
        st.wall_time += time.perf_counter() - t0
        self._check_rest_in_averaging()
        if self.out is not None:
            self.checkpoint()  # first, so that nothing is lost if the summary fails
        result = summary.summarize(self)
        result["stopped"] = bool(st.stopped)  # a gravity flow that came to rest (``_has_stopped``)
        result["start"] = st.start or {"from": None}  # the neighbour it started from (``from_neighbour``)
        if st.gravity_start is not None:  # a gravity flow: the velocity field of its transient's start
            result["gravity_start"] = st.gravity_start
        if self.out is not None:
            summary.write_outputs(self, result)
        return result

    # ------------------------------------------------------------ progress
    def _progress_bar(self):
        if not self.progress:
            return None
        from tqdm import tqdm

        return tqdm(total=self._strain_goal(), unit="strain", desc=self.scene.name,
                    bar_format="{desc} {percentage:3.0f}%|{bar}| strain {n:.2f}/{total:.2f} "
                               "[{elapsed}<{remaining}{postfix}]", file=sys.stderr, leave=False)

    def _strain_goal(self) -> float:
        """The averaged strain the progress bar counts to (run.max_strain when a target alone decides)."""
        r = self.scene.run
        return float(r.max_strain if r.target_error > 0 and r.strain <= 0 else r.strain)

    def _update_bar(self, bar, elapsed, steps):
        bar.n = min(self.state.strain_avg, self._strain_goal())
        rate = steps / elapsed if elapsed > 0 else 0.0
        bar.set_postfix_str(f"{self.phase}, {rate:,.0f} steps/s", refresh=False)
        bar.refresh()

    # ------------------------------------------------------------ checkpoints
    def checkpoint(self, name: str = "checkpoint.npz", sys_state: dict | None = None):
        """Write the run to ``out_dir/name`` (atomically; nothing without an output folder)."""
        if self.out is None:
            return
        save_run(self.out / name, self.scene, self.sys.state_arrays() if sys_state is None else sys_state,
                 self.samples, self.state)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
