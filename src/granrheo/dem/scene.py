"""Scenes: the validated, frozen description of one DEM simulation.

A scene file (TOML) has the tables ``[grains]``, ``[material]``,
``[geometry]``, ``[drive]``, ``[run]`` and ``[measure]``; every key, its
meaning, default and allowed range is listed by ``granrheo run --keys`` and
in docs/dem.md, "Scene keys" (both generated from the dataclasses below:
``python -m granrheo.dem.scene docs/dem.md`` rewrites the table). Reduced
units of MODEL.md: ``d = 1``, ``m = 1``, stresses in units of the imposed ``P``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..config import ConfigError, apply_overrides, describe, from_table, load_toml, param, show, to_table
from .. import units


#: most flowing grains a scene may ask for (memory and run time; the reference cells have 900-5000)
MAX_GRAINS = 2_000_000

#: limits of the explicit contact integration, found with the small cell of
#: benchmarks/dem_stability.py (docs/stability.md): the dashpot relaxes a pair's relative
#: velocity at the rate beta = -ln(e) / tau_c (two grains of mass m), so one step damps by
#: beta dt = -ln(e) run.dt_over_tau_c; sheared packings blew up from beta dt = 0.18 (Verlet)
#: and 0.14 (Gear) on; refused with a margin of about 1.8
MAX_DAMPING_PER_STEP = {"verlet": 0.10, "gear": 0.07}
#: and the smallest grain (d = 1 - p, mass (1 - p)^2 m / <d^2>) pressed on a wall oscillates at
#: sqrt(k_n / m_min): dt sqrt(k_n / m_min) reached 0.93-1.75 where runs failed (p = 0.6, 0.9)
MAX_SMALLEST_GRAIN_PHASE = {"verlet": 0.8, "gear": 0.6}

#: preparation and averaging need these in the centre of the layer (slabs of measure.bin_width)
MIN_CENTRAL_SLABS = 3


@dataclass(frozen=True)
class Grains:
    polydispersity: float = param(0.2, "half-width of the uniform diameter distribution [1-p, 1+p] (in d)",
                                  lo=0.0, hi=1.0, hi_open=True)


@dataclass(frozen=True)
class Material:
    kappa: float = param(1.0e4, "contact stiffness number k_n / P", lo=0.0, hi=1e9, lo_open=True)
    e: float = param(0.1, "normal restitution of a binary collision", lo=0.0, hi=1.0, lo_open=True)
    mu: float = param(0.4, "microscopic (Coulomb) friction coefficient; 0 = frictionless", lo=0.0)
    kt_over_kn: float = param(0.5, "tangential to normal stiffness ratio", lo=0.0, lo_open=True, hi=10.0)
    clip_attractive: bool = param(False, "clip the (viscous) attractive normal force at zero")
    coulomb_normal: str = param("elastic", "normal force of the Coulomb cap |T| <= mu N: elastic (MODEL.md, "
                                "the elastic part k_n h) or total (the whole |N|, elastic plus viscous, as "
                                "LAMMPS pair granular)", choices=("elastic", "total"))


@dataclass(frozen=True)
class Geometry:
    L: float = param(40.0, "box length along the flow (periodic), in d", lo=4.0, hi=1e4)
    n: int = param(0, "number of flowing grains (0: derived from H)", lo=0, hi=MAX_GRAINS)
    H: float = param(0.0, "target gap between the wall lines at solid fraction 0.8 (used when n = 0), in d",
                     lo=0.0, hi=1e5)
    walls: str = param("shear", "shear: fixed rough base + moving rough top wall; base: rough base only "
                       "(free surface); chute: two fixed rough walls; none: no walls; lees-edwards: no walls, "
                       "a biperiodic cell of height H sheared by Lees-Edwards images (bulk shear, the whole "
                       "cell measured)",
                       choices=("shear", "base", "chute", "none", "lees-edwards"))
    nu: float = param(0.0, "lees-edwards with drive.pressure_control = false: solid fraction of the sheared "
                      "cell (the height is brought to it after the preparation at P); 0: the prepared height",
                      lo=0.0, hi=0.95)
    wall_d: float = param(1.0, "mean diameter of the glued wall grains, in d (their diameters are "
                          "wall_d x [1-p, 1+p]; 1: the flowing grains' distribution; wall roughness)",
                          lo=0.1, hi=10.0)
    gravity: float = param(0.0, "gravity magnitude g (in units of P / (m / d)); 0 = none", lo=0.0)
    angle_deg: float = param(0.0, "angle of gravity from -y towards +x (inclined plane: slope angle; "
                             "chute: 90)", lo=-90.0, hi=90.0)

    def validate(self):
        if self.n == 0 and self.H <= 0.0:
            raise ConfigError("geometry: give geometry.n (grains) or geometry.H (gap) > 0")
        if self.n > 0 and self.H > 0.0:
            raise ConfigError(f"geometry: give geometry.n (= {self.n}) or geometry.H (= {self.H:g}), not both "
                              "(H sets n)")


@dataclass(frozen=True)
class Drive:
    I: float = param(0.0, "target inertial number I = gamma_dot sqrt(m/P) (sets V; 0: use V)", lo=0.0, hi=10.0)
    V: float = param(0.0, "top wall velocity, in sqrt(P/m) d (used when I = 0)", lo=0.0)
    P: float = param(1.0, "imposed normal stress on the top wall (force per length)", lo=1e-6, hi=1e6)
    gp: float = param(1.0, "viscosity of the pressure control, g_p / sqrt(m k_n) (top wall, or the height of "
                      "the lees-edwards cell)", lo=0.0, lo_open=True)
    I_control: str = param("nominal", "nominal: V = I sqrt(P/m) H (the measured central I is lower, by the "
                           "wall slip); central: adjust V in the transient until the measured central I "
                           "matches drive.I (slow: each change of V starts a new transient)",
                           choices=("central", "nominal"))
    wall: str = param("viscous", "law of the pressure-controlled top wall: viscous (MODEL.md, dH/dt = (P_w - P) "
                      "L / g_p) or inertial (a rigid body of drive.wall_mass pushed by P L, M d2H/dt2 = "
                      "(P_w - P) L, as LAMMPS fix rigid + addforce)", choices=("viscous", "inertial"))
    wall_mass: float = param(0.0, "mass of the inertial top wall (drive.wall = inertial), in m; 0: the mass "
                             "of its grains", lo=0.0)
    pressure_control: bool = param(True, "top wall free along y under the viscous pressure law "
                                   "(false: fixed gap, walls = shear or chute; lees-edwards: the cell height "
                                   "under pressure control, false: fixed at the prepared height)")


@dataclass(frozen=True)
class Run:
    dt_over_tau_c: float = param(0.02, "time step as a fraction of the binary collision time tau_c",
                                 lo=1e-4, hi=0.2)
    integrator: str = param("verlet", "time integrator", choices=("verlet", "gear"))
    strain: float = param(10.0, "shear strain averaged after the steady state (gamma_dot * t)", lo=0.0)
    transient_strain: float = param(2.0, "minimum strain discarded before averaging", lo=0.0)
    window_strain: float = param(1.0, "strain of one transient window: the steadiness test compares the last "
                                 "four windows, so a transient lasts at least four windows and "
                                 "run.transient_strain (docs/calibration.md, section 3: half-strain windows at "
                                 "I = 0.005 gave larger error bars)", lo=0.05, hi=10.0)
    max_transient_strain: float = param(40.0, "give up waiting for a steady state after this strain "
                                        "(the run is then flagged steady = false)", lo=0.0)
    gravity_start: str = param("prepared", "velocity field a gravity flow (walls = base or chute, or shear "
                               "with gravity) starts its transient from: prepared: the velocities the preparation "
                               "ends with (shear with gravity: the linear profile of plane shear); law: the steady "
                               "profile of local mu(I) with the shipped reference law "
                               "(continuum/laws/dem_reference/LAW.json) for the prepared layer's depth, mass and "
                               "drive (shorter chute transients; the DEM then starts from the continuum's answer "
                               "that it is compared with, docs/calibration.md)",
                               choices=("law", "prepared"))
    preparation: str = param("loose", "loose: random deposit compressed under slow shear; dense: "
                             "compaction of frictionless grains, friction switched on afterwards",
                             choices=("loose", "dense"))
    seed: int = param(1, "random seed (packing)", lo=0)
    skin: float = param(0.15, "Verlet skin of the neighbour list, in d", lo=0.01, hi=2.0)
    threads: int = param(1, "threads of one run (numba parallel mode: the force loop and the Verlet sweeps; "
                         "results differ from 1 thread at rounding level and are reproducible for the same "
                         "number); a sweep runs one point per worker instead", lo=1, hi=256)
    samples_per_strain: float = param(40.0, "measurement samples per unit strain", lo=1.0, hi=1e5)
    checkpoint_every_s: float = param(60.0, "wall-clock seconds between checkpoints", lo=1.0)
    max_overlap: float = param(0.1, "stop the run if an overlap exceeds this fraction of d", lo=1e-4, hi=1.0)
    target_error: float = param(0.0, "if > 0: after run.strain, average until the standard error of mu_eff "
                                "plus its own one-sigma uncertainty is below this, over at least 100 samples "
                                "and 50 correlation times (or run.max_strain is reached); with run.strain = 0 "
                                "the target alone sets the length (docs/uncertainty.md)", lo=0.0)
    max_strain: float = param(200.0, "upper limit of the averaged strain with run.target_error", lo=0.0)
    max_steps: int = param(0, "hard limit on the number of steps (0: none)", lo=0)


@dataclass(frozen=True)
class Measure:
    exclude: float = param(5.0, "layers (in d) excluded next to each wall from the central averages", lo=0.0,
                            hi=1e4)
    bin_width: float = param(1.0, "width of the slabs of the profiles across the layer, in d", lo=0.05,
                              hi=1e3)
    cg_width: float = param(1.0, "standard deviation of the Gaussian kernel of the coarse-grained profiles "
                            "(cg_* in profiles.npz), in d; 0: no coarse-grained profiles", lo=0.0, hi=20.0)
    profiles: bool = param(True, "profiles across the layer (profiles.npz)")
    fabric: bool = param(True, "angular distributions of contacts and forces (fabric.npz)")
    fabric_bins: int = param(18, "number of orientation bins over [0, pi)", lo=4, hi=720)
    stress: bool = param(True, "stress tensor (contact + kinetic parts)")
    vtu: bool = param(True, "write the last configuration as particles.vtu")


@dataclass(frozen=True)
class Scene:
    grains: Grains
    material: Material
    geometry: Geometry
    drive: Drive
    run: Run
    measure: Measure
    name: str = param("scene", "name of the scene (for reports)")

    def validate(self):
        g, d, r, m = self.geometry, self.drive, self.run, self.material
        _check_name(self.name)
        if g.walls == "shear" and d.I == 0.0 and d.V == 0.0:
            raise ConfigError("drive: plane shear needs drive.I or drive.V > 0")
        if d.I > 0.0 and d.V > 0.0:
            raise ConfigError(f"drive: give drive.I (= {d.I:g}) or drive.V (= {d.V:g}), not both "
                              "(V is derived from I)")
        if g.walls in ("base", "none") and (d.I > 0.0 or d.V > 0.0):
            key = "drive.I" if d.I > 0.0 else "drive.V"
            raise ConfigError(f"{key}: geometry.walls = {g.walls!r} has no top wall to drive; set {key} = 0")
        if g.walls == "chute" and (d.I > 0.0 or d.V > 0.0):
            raise ConfigError("drive: geometry.walls = 'chute' has two fixed walls; set drive.I = drive.V = 0")
        if g.walls == "base" and g.gravity == 0.0:
            raise ConfigError("geometry.gravity: a free-surface layer (walls = 'base') needs gravity > 0")
        if g.walls == "chute" and g.gravity == 0.0:
            raise ConfigError("geometry.gravity: a chute (walls = 'chute') needs gravity > 0")
        if self.measure.stress is False and self.run.target_error > 0:
            raise ConfigError("run.target_error needs measure.stress = true (it watches mu_eff)")
        if r.max_transient_strain < r.transient_strain:
            raise ConfigError(f"run.max_transient_strain = {r.max_transient_strain:g} is below "
                              f"run.transient_strain = {r.transient_strain:g}: the run could never be steady; "
                              "raise run.max_transient_strain")
        if r.target_error > 0 and r.max_strain < r.strain:
            raise ConfigError(f"run.max_strain = {r.max_strain:g} is below run.strain = {r.strain:g}; raise "
                              "run.max_strain (the limit of the averaging with run.target_error)")
        if m.e == 1.0 and m.mu == 0.0 and g.walls != "none":
            raise ConfigError("material: e = 1 with mu = 0 dissipates no energy: the work of the "
                              f"{'gravity' if g.walls == 'base' or d.I == d.V == 0.0 else 'moving wall'} "
                              "heats the grains without bound and no steady flow exists; use "
                              "material.e < 1 or material.mu > 0")
        if g.walls == "lees-edwards":
            self._check_lees_edwards()
        elif g.nu > 0.0:
            raise ConfigError(f"geometry.nu = {g.nu:g}: only the Lees-Edwards cell is held at a given solid "
                              "fraction; set geometry.nu = 0")
        n = self.n_flowing
        if n > MAX_GRAINS:
            raise ConfigError(f"geometry: {n} flowing grains (geometry.L x geometry.H at solid fraction 0.8) "
                              f"is beyond the supported {MAX_GRAINS}; lower geometry.H or geometry.L")
        self._check_time_step()
        self._check_contacts()
        self._check_cell()
        self._check_budget()

    # ------------------------------------------------------------- consistency checks
    def _check_time_step(self):
        r, m = self.run, self.material
        if m.e < 1.0:
            damp = -math.log(m.e) * r.dt_over_tau_c
            limit = MAX_DAMPING_PER_STEP[r.integrator]
            if damp > limit:
                raise ConfigError(
                    f"run.dt_over_tau_c = {r.dt_over_tau_c:g} is too large for material.e = {m.e:g}: the "
                    f"contact damping per step -ln(e) dt/tau_c = {damp:.3g} exceeds {limit:g} "
                    f"(unstable {r.integrator} integration of strongly damped contacts); use "
                    f"run.dt_over_tau_c <= {math.floor(limit / -math.log(m.e) * 1e4) / 1e4:g}")
        p = self.grains.polydispersity
        m_min = (1.0 - p) ** 2 / units.mean_d2(p)
        phase = self.dt * math.sqrt(self.kn / m_min)
        limit = MAX_SMALLEST_GRAIN_PHASE[r.integrator]
        if phase > limit:
            raise ConfigError(
                f"run.dt_over_tau_c = {r.dt_over_tau_c:g} is too large for grains.polydispersity = {p:g}: the "
                f"smallest grains (d = {1.0 - p:.3g}, mass {m_min:.3g} m) on a wall give dt sqrt(k_n / m_min) = "
                f"{phase:.3g} > {limit:g} ({r.integrator}); use run.dt_over_tau_c <= "
                f"{math.floor(r.dt_over_tau_c * limit / phase * 1e4) / 1e4:g} or a lower polydispersity")

    def _check_contacts(self):
        m, r = self.material, self.run
        # a contact carries about P d at rest, force chains several times more
        static = 3.0 / m.kappa
        if static > r.max_overlap:
            raise ConfigError(
                f"material.kappa = {m.kappa:g} is too soft: force chains (about 3 P d) overlap by about "
                f"3 / kappa = {static:.3g} d at rest, beyond run.max_overlap = {r.max_overlap:g}; raise "
                f"material.kappa to >= {math.ceil(3.0 / r.max_overlap):g} (or run.max_overlap)")

    def _check_cell(self):
        g, ms, p, r = self.geometry, self.measure, self.grains.polydispersity, self.run
        dmax = 1.0 + p
        if g.L < 2.0 * (dmax + r.skin):
            raise ConfigError(
                f"geometry.L = {g.L:g} is too short for grains up to {dmax:g} d with run.skin = {r.skin:g}: "
                f"a grain would meet two periodic images of another; use geometry.L >= "
                f"{2.0 * (dmax + r.skin):g}")
        if g.walls not in ("shear", "chute", "base"):
            return
        gap = self.dense_gap
        central = gap - 1.0 - 2.0 * ms.exclude
        need = MIN_CENTRAL_SLABS * ms.bin_width + 1.0
        if central < need:
            what = "gap" if g.walls != "base" else "layer depth"
            need_gap = need + 1.0 + 2.0 * ms.exclude
            how = f"geometry.n = {g.n}" if g.n > 0 else f"geometry.H = {g.H:g}"
            n_need = math.ceil(need_gap * 0.8 * g.L / (math.pi / 4 * units.mean_d2(p)))
            raise ConfigError(
                f"geometry: the {what} at solid fraction 0.8 is about {gap:.3g} d ({how}, geometry.L = "
                f"{g.L:g}), too thin for measure.exclude = {ms.exclude:g} d at each wall plus "
                f"{MIN_CENTRAL_SLABS} slabs of measure.bin_width = {ms.bin_width:g} (needs {need_gap:.3g} d): "
                f"raise geometry.n to >= {n_need} (or geometry.H to >= {need_gap:.3g}), or lower measure.exclude")

    def _check_lees_edwards(self):
        g, d, r = self.geometry, self.drive, self.run
        if d.I == 0.0 and d.V == 0.0:
            raise ConfigError("drive: the Lees-Edwards cell needs drive.I > 0 (or drive.V > 0, the velocity of "
                              "the image one period up: gamma_dot = V / H)")
        if g.gravity > 0.0:
            raise ConfigError("geometry.gravity: the Lees-Edwards cell is homogeneous bulk shear; set "
                              "geometry.gravity = 0")
        if r.integrator != "verlet":
            raise ConfigError("run.integrator: the Lees-Edwards cell is implemented for verlet only")
        if d.I_control == "central":
            raise ConfigError("drive.I_control = 'central' corrects for wall slip; the Lees-Edwards cell "
                              "imposes gamma_dot exactly: use 'nominal'")
        if g.nu > 0.0 and d.pressure_control:
            raise ConfigError(f"geometry.nu = {g.nu:g} fixes the height: set drive.pressure_control = false "
                              "(or geometry.nu = 0 to control the pressure)")
        cut = 1.0 + self.grains.polydispersity + r.skin
        for key, size in (("geometry.L", g.L), ("the height at solid fraction 0.8", self.dense_gap)):
            if size < 3.5 * cut:
                raise ConfigError(f"geometry: {key} = {size:.3g} d is too small for the Lees-Edwards cell: it "
                                  f"needs at least 3.5 (d_max + run.skin) = {3.5 * cut:.3g} d (three rows of "
                                  "neighbour cells with room to relax); raise geometry.n or geometry.H")

    def _check_budget(self):
        """With run.max_steps, refuse a run that cannot finish: it needs at least the transient and the
        averaged strain at the nominal shear rate (the measured central rate is lower: wall slip)."""
        r, g, d = self.run, self.geometry, self.drive
        if not r.max_steps or g.walls not in ("shear", "lees-edwards") or g.gravity > 0.0:
            return
        rate = d.I * math.sqrt(d.P) if d.I > 0 else d.V / max(self.dense_gap, 1e-9)
        if rate <= 0.0:
            return
        strain = r.transient_strain + r.strain
        need = strain / (rate * self.dt)
        if need > r.max_steps:
            which = f"drive.I = {d.I:g}" if d.I > 0 else f"drive.V = {d.V:g}"
            raise ConfigError(
                f"run.max_steps = {r.max_steps} cannot finish this run: run.transient_strain + run.strain = "
                f"{strain:g} at {which} (shear rate {rate:.3g}) with dt = {self.dt:.3g} needs at least "
                f"{need:.3g} steps; raise run.max_steps, shorten run.strain, or raise drive.I")

    # ------------------------------------------------------------- derived
    @property
    def gravity_flow(self) -> bool:
        """A flow driven by gravity, whose start ``run.gravity_start`` sets: incline, chute, or shear with
        gravity."""
        return _gravity_flow(self.geometry.walls, self.geometry.gravity)

    @property
    def has_top_wall(self) -> bool:
        return self.geometry.walls in ("shear", "chute")

    @property
    def lees_edwards(self) -> bool:
        """The biperiodic Lees-Edwards cell (no walls; ``drive.pressure_control`` acts on its height)."""
        return self.geometry.walls == "lees-edwards"

    @property
    def pressure_controlled(self) -> bool:
        return self.has_top_wall and self.drive.pressure_control

    @property
    def kn(self) -> float:
        return self.material.kappa * self.drive.P

    @property
    def tau_c(self) -> float:
        return units.collision_time(self.kn, self.material.e)

    @property
    def dt(self) -> float:
        return self.run.dt_over_tau_c * self.tau_c

    @property
    def grain_density(self) -> float:
        return units.grain_density(self.grains.polydispersity)

    @property
    def dense_gap(self) -> float:
        """Gap between the wall lines (or depth of a free-surface layer) at solid fraction 0.8, in d."""
        g = self.geometry
        if g.n == 0:
            return g.H
        return g.n * math.pi / 4 * units.mean_d2(self.grains.polydispersity) / (0.8 * g.L)

    @property
    def n_flowing(self) -> int:
        g = self.geometry
        if g.n > 0:
            return g.n
        return max(1, int(round(0.8 * g.L * g.H / (math.pi / 4 * units.mean_d2(self.grains.polydispersity)))))

    def to_dict(self) -> dict:
        return to_table(self)


def _gravity_flow(walls, gravity) -> bool:
    return walls in ("base", "chute", "shear") and gravity > 0.0


def comparable(table: dict) -> dict:
    """A copy of a scene table as comparisons of scenes see it (a run folder's or a checkpoint's scene
    against the one asked for): ``run.gravity_start`` only where it acts (``Scene.gravity_flow``), and
    ``"prepared"`` where a gravity flow's table does not set it (tables written before the key existed,
    by runs that started from the prepared velocities); ``run.window_strain`` 1 where a table does not set
    it (the one-strain windows of the runs written before the key existed)."""
    import copy

    t = copy.deepcopy(table)
    geo = t.get("geometry") if isinstance(t.get("geometry"), dict) else {}
    run = t.get("run")
    if isinstance(run, dict):
        run.setdefault("window_strain", 1.0)   # tables written before the key existed: one-strain windows
        if _gravity_flow(geo.get("walls", "shear"), float(geo.get("gravity", 0.0) or 0.0)):
            run.setdefault("gravity_start", "prepared")
        else:
            run.pop("gravity_start", None)
    return t


def _check_name(name: str) -> None:
    """The name becomes the default output folder (runs/<name>): one plain path component."""
    bad = (not name or name in (".", "..") or any(c in name for c in "/\\") or len(name) > 200
           or any(not c.isprintable() for c in name))
    if bad:
        raise ConfigError(f"name = {show(name)}: a scene name must be a plain file name (no '/', no "
                          "control characters, at most 200 characters); it names the output folder")


def _check_explicit(table: dict, source: str) -> None:
    """Checks that need to know what the file itself sets (not the defaults)."""
    geo = table.get("geometry") if isinstance(table.get("geometry"), dict) else {}
    drive = table.get("drive") if isinstance(table.get("drive"), dict) else {}
    walls = geo.get("walls", "shear")
    if drive.get("pressure_control") is True and walls in ("base", "none"):
        raise ConfigError(f"{source}: drive.pressure_control = true: geometry.walls = {walls!r} has no top "
                          "wall to control; remove drive.pressure_control")


def scene_from_dict(table: dict, source: str = "scene", overrides=None) -> Scene:
    """Build a scene from a nested dict (a parsed TOML file), after ``--set`` overrides."""
    table = apply_overrides(table, overrides)
    return from_table(Scene, table, source=source)


def load_scene(path: str | Path, overrides=None) -> Scene:
    """Read and validate a scene file; ``overrides`` are ``KEY=VALUE`` strings (``--set``)."""
    path = Path(path)
    table = load_toml(path)
    table.setdefault("name", path.stem)
    table = apply_overrides(table, overrides)
    _check_explicit(table, str(path))
    return from_table(Scene, table, source=str(path))


def with_values(scene: Scene, **sections) -> Scene:
    """A copy with some keys changed: ``with_values(s, drive={"I": 0.05})`` (validated)."""
    d = scene.to_dict()
    for sec, vals in sections.items():
        if isinstance(vals, dict):
            d.setdefault(sec, {}).update(vals)
        else:
            d[sec] = vals
    return from_table(Scene, d)


# --------------------------------------------------------------------------- the key table of the docs
KEYS_BEGIN, KEYS_END = "<!-- scene-keys -->", "<!-- /scene-keys -->"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def keys_markdown() -> str:
    """Every scene key with its type, default and meaning (with its range), as a Markdown table."""
    rows = ["| key | type | default | meaning and allowed values |", "| --- | --- | --- | --- |"]
    for key, tp, default, doc in describe(Scene):
        rows.append(f"| `{key}` | {tp} | `{_toml_value(default)}` | {doc.replace('|', chr(92) + '|')} |")
    return "\n".join(rows)


def with_keys_table(text: str) -> str:
    """``text`` with the table between the ``KEYS_BEGIN`` and ``KEYS_END`` markers regenerated."""
    a, b = text.index(KEYS_BEGIN) + len(KEYS_BEGIN), text.index(KEYS_END)
    return text[:a] + "\n" + keys_markdown() + "\n" + text[b:]


if __name__ == "__main__":  # python -m granrheo.dem.scene docs/dem.md
    import sys

    for name in sys.argv[1:]:
        p = Path(name)
        p.write_text(with_keys_table(p.read_text()))
