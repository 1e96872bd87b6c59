"""Continuum case files (TOML) -> validated frozen dataclasses.

A case has ``[flow]`` (``kind`` and its geometry/loading), ``[density]``,
``[mesh]``, ``[solver]`` (CONTRACT.md, "Continuum case files") and, optionally, ``[nonlocal]``
(the nonlocal-fluidity keys of :class:`granrheo.laws.Nonlocal`, used with ``solver.model = "nonlocal"``). Each flow
kind has its own dataclass, so a key that does not belong to the kind
(``angle_deg`` in a plane shear, say) is refused with a message that names it.
Reduced units: ``d = m = 1``; ``gravity`` is the magnitude of g.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..config import ConfigError, apply_overrides, from_table, load_toml, param, show, to_table
from ..laws import Nonlocal


# ----------------------------------------------------------------- flows
@dataclass(frozen=True)
class PlaneShear:
    """Plane shear without gravity: walls at y = 0 (fixed) and y = H (moving at V), pressure P_wall."""

    kind: str = param("plane_shear", "flow kind", choices=["plane_shear"])
    H: float = param(30.0, "layer thickness (wall to wall)", lo=1e-3, hi=1e6)
    V: float = param(3.0, "velocity of the top wall", lo=0.0, lo_open=True, hi=1e6)
    P_wall: float = param(1.0, "normal stress imposed on the walls", lo=0.0, lo_open=True, hi=1e12)


@dataclass(frozen=True)
class ShearGravity:
    """Plane shear with gravity -g e_y normal to the walls: P(y) = P_wall + int_y^H rho g."""

    kind: str = param("shear_gravity", "flow kind", choices=["shear_gravity"])
    H: float = param(30.0, "layer thickness (wall to wall)", lo=1e-3, hi=1e6)
    V: float = param(3.0, "velocity of the top wall", lo=0.0, lo_open=True, hi=1e6)
    P_wall: float = param(1.0, "normal stress imposed by the top wall", lo=0.0, lo_open=True, hi=1e12)
    gravity: float = param(1.0, "gravity magnitude (points to -y)", lo=0.0, hi=1e6)


@dataclass(frozen=True)
class InclinedPlane:
    """Free-surface flow down a rough incline: base at y = 0, free surface at y = depth."""

    kind: str = param("inclined_plane", "flow kind", choices=["inclined_plane"])
    depth: float = param(30.0, "layer depth (normal to the base)", lo=1e-3, hi=1e6)
    angle_deg: float = param(24.0, "inclination of the base, degrees", lo=0.0, hi=90.0, lo_open=True, hi_open=True)
    gravity: float = param(1.0, "gravity magnitude", lo=0.0, lo_open=True, hi=1e6)


@dataclass(frozen=True)
class VerticalChute:
    """Vertical chute between two rough walls at y = 0 and y = W; x points down (u > 0)."""

    kind: str = param("vertical_chute", "flow kind", choices=["vertical_chute"])
    W: float = param(30.0, "width of the chute (wall to wall)", lo=1e-3, hi=1e6)
    P_wall: float = param(10.0, "normal stress on the walls (uniform across)", lo=0.0, lo_open=True, hi=1e12)
    gravity: float = param(0.3, "gravity magnitude (along +x, the flow direction)", lo=0.0, lo_open=True, hi=1e6)


@dataclass(frozen=True)
class Manufactured2D:
    """2D verification: manufactured solution on the unit square (Taylor-Hood P2/P1)."""

    kind: str = param("manufactured", "flow kind", choices=["manufactured"])
    amplitude: float = param(0.2, "velocity amplitude of the manufactured field", lo=0.0, lo_open=True, hi=10.0)


@dataclass(frozen=True)
class Strip2D:
    """A layer flow posed on a 2D periodic strip (kinds strip_inclined_plane, strip_shear_gravity, strip_plane_shear)."""

    kind: str = param("strip_inclined_plane", "flow kind",
                      choices=["strip_inclined_plane", "strip_shear_gravity", "strip_plane_shear"])
    L: float = param(4.0, "period of the strip along x", lo=1e-3, hi=1e6)
    depth: float = param(30.0, "layer thickness (depth, or H for shear)", lo=1e-3, hi=1e6)
    angle_deg: float = param(24.0, "inclination (strip_inclined_plane)", lo=0.0, hi=90.0, lo_open=True, hi_open=True)
    V: float = param(3.0, "top wall velocity (shear strips)", lo=0.0, lo_open=True, hi=1e6)
    P_wall: float = param(1.0, "top wall normal stress (shear strips)", lo=0.0, lo_open=True, hi=1e12)
    gravity: float = param(1.0, "gravity magnitude", lo=0.0, hi=1e6)


@dataclass(frozen=True)
class ShearBump:
    """Plane shear (with optional gravity) over a Gaussian bump on the rough bottom wall, periodic in x.

    Bottom wall y = b(x) = bump_height exp(-((x - L/2) / bump_width)^2) fixed, top wall y = H moving at V with
    a mean normal stress P_wall (its vertical velocity is zero, as for the DEM wall in steady state).
    """

    kind: str = param("shear_bump", "flow kind", choices=["shear_bump"])
    L: float = param(40.0, "period along x (the DEM cell length)", lo=1e-3, hi=1e6)
    H: float = param(20.0, "distance from the flat part of the bottom wall to the top wall", lo=1e-3, hi=1e6)
    V: float = param(2.0, "top wall velocity", lo=0.0, lo_open=True, hi=1e6)
    P_wall: float = param(1.0, "mean normal stress on the top wall", lo=0.0, lo_open=True, hi=1e12)
    gravity: float = param(0.0, "gravity magnitude (points to -y)", lo=0.0, hi=1e6)
    bump_height: float = param(6.0, "bump height", lo=0.0, hi=1e6)
    bump_width: float = param(5.0, "bump half-width (Gaussian)", lo=0.0, lo_open=True, hi=1e6)


FLOWS = {"plane_shear": PlaneShear, "shear_gravity": ShearGravity, "inclined_plane": InclinedPlane,
         "vertical_chute": VerticalChute, "manufactured": Manufactured2D,
         "strip_inclined_plane": Strip2D, "strip_shear_gravity": Strip2D, "strip_plane_shear": Strip2D,
         "shear_bump": ShearBump}
LAYER_KINDS = ("plane_shear", "shear_gravity", "inclined_plane", "vertical_chute")


#: ``solver.model``: the local mu(I) law, or nonlocal granular fluidity (granrheo.continuum.fluidity)
MODELS = ("local", "nonlocal")


# ------------------------------------------------------------ other sections
@dataclass(frozen=True)
class Density:
    """Bulk density ``rho_s nu``: ``nu`` constant, or ``nu(I)`` from the dilatancy law (layer flows only)."""

    mode: str = param("constant", "how the solid fraction is obtained", choices=["constant", "dilatancy"])
    nu: float = param(0.8, "solid fraction when mode = 'constant'", lo=0.0, hi=1.0, lo_open=True)


@dataclass(frozen=True)
class Mesh:
    """Mesh: ``n`` elements across the layer (2D: across; along = ``n_x``), Lagrange order, grading."""

    n: int = param(64, "number of elements across the layer (2D: cells across)", lo=4, hi=200000)
    order: int = param(2, "polynomial order of the velocity (1 or 2; 2D is always P2/P1)", choices=[1, 2])
    grading: str = param("graded", "'uniform', or 'graded': nodes on the yield points and a power-law "
                         "refinement towards a free surface", choices=["uniform", "graded"])
    power: float = param(2.5, "exponent of the power-law grading towards a free surface", lo=1.0, hi=10.0)
    n_x: int = param(0, "2D only: elements along x (0: chosen from the aspect ratio)", lo=0, hi=10000)


@dataclass(frozen=True)
class Solver:
    """Newton with the consistent tangent, backtracking line search, continuation in ``delta``."""

    delta: float = param(1e-9, "final shear-rate regularisation delta (1/time): "
                         "g_r = sqrt(gamma_dot^2 + delta^2)", lo=0.0, lo_open=True, hi=1e3)
    delta_start: float = param(0.0, "first delta of the continuation (0: from the flow's shear-rate scale)", lo=0.0,
                               hi=1e6)
    delta_factor: float = param(0.05, "delta is multiplied by this at each continuation step", lo=0.0, hi=1.0,
                                lo_open=True, hi_open=True)
    P_floor: float = param(1e-10, "pressure floor of P_e = (P + sqrt(P^2 + 4 P_floor^2)) / 2", lo=0.0, lo_open=True,
                           hi=1e3)
    rtol: float = param(1e-11, "converged when |du|_inf <= rtol |u|_inf (Newton correction)", lo=0.0, lo_open=True,
                        hi=1e-3)
    max_newton: int = param(60, "Newton iterations allowed per continuation step", lo=1, hi=10000)
    max_total: int = param(600, "Newton iterations allowed in total", lo=1, hi=100000)
    picard: int = param(6, "2D only: Picard iterations before Newton", lo=0, hi=1000)
    partial_regularisation: bool = param(False, "Barker & Gray (2017) low-I branch of mu(I)")
    alpha: float = param(1.9, "coefficient of that branch", lo=0.0, hi=2.0, lo_open=True, hi_open=True)
    equidistribute: bool = param(True, "graded meshes of the chute and shear with gravity: nodes inside each shear "
                                 "zone equidistribute the P2 error of the shear rate known before solving")
    remesh_passes: int = param(2, "graded meshes: solves with nodes moved onto the yield points found", lo=0, hi=10)
    model: str = param("local", "the rheology: 'local' mu(I), or 'nonlocal' granular fluidity (the [nonlocal] table "
                       "over the law's LAW.json nonlocal block)", choices=MODELS)


@dataclass(frozen=True)
class Case:
    flow: object
    density: Density
    mesh: Mesh
    solver: Solver
    name: str = "case"
    #: the ``[nonlocal]`` table as given (its keys checked by :class:`granrheo.laws.Nonlocal`), None when absent;
    #: each key overrides the law's LAW.json ``nonlocal`` block (:func:`granrheo.continuum.fluidity.resolve_nonlocal`)
    nonlocal_: dict | None = None

    @property
    def kind(self) -> str:
        return self.flow.kind

    def to_table(self) -> dict:
        out = {"name": self.name, "flow": to_table(self.flow), "density": to_table(self.density),
               "mesh": to_table(self.mesh), "solver": to_table(self.solver)}
        if self.nonlocal_ is not None:
            out["nonlocal"] = dict(self.nonlocal_)
        return out


def _section(table: dict, name: str, where: str):
    """A section of the case: a table, or absent (defaults); anything else is a one-line ConfigError."""
    sub = table.get(name)
    if sub is None:
        return {}
    if not isinstance(sub, dict):
        raise ConfigError(f"{where}[{name}] must be a table, got {show(sub)}")
    bad = [k for k in sub if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{where}[{name}] has a key that is not a name: {show(bad[0])}")
    return sub


#: the largest 2D mesh (cells) a case may ask for: beyond it the direct solver needs too much memory
MAX_2D_CELLS = 40000


def build_case(table: dict, *, source: str = "", name: str = "case") -> Case:
    """Validate a parsed case table (unknown keys and bad values are one-line ConfigErrors naming the key)."""
    where = f"{source}: " if source else ""
    if not isinstance(table, dict):
        raise ConfigError(f"{where or 'case: '}expected a table ([flow], [density], [mesh], [solver]), "
                          f"got {show(table)}")
    known = {"flow", "density", "mesh", "solver", "name", "nonlocal"}
    unknown = sorted((k for k in table if k not in known), key=str)
    if unknown:
        k = unknown[0]
        shown = k if isinstance(k, str) and k.isprintable() and len(k) <= 40 else show(k)
        raise ConfigError(f"{where}unknown table [{shown}] (known: {', '.join(sorted(known))})")
    if "flow" not in table:
        raise ConfigError(f"{where}[flow] is missing (flow.kind: one of {', '.join(FLOWS)})")
    flow_t = _section(table, "flow", where)
    if "kind" not in flow_t:
        raise ConfigError(f"{where}flow.kind is missing (one of {', '.join(FLOWS)})")
    kind = flow_t["kind"]
    if not isinstance(kind, str) or kind not in FLOWS:
        import difflib

        close = difflib.get_close_matches(kind, list(FLOWS), n=1) if isinstance(kind, str) else []
        raise ConfigError(f"{where}flow.kind = {show(kind)} is not allowed; choose one of "
                          + ", ".join(repr(k) for k in FLOWS) + (f" (did you mean {close[0]!r}?)" if close else ""))
    flow = from_table(FLOWS[kind], flow_t, section="flow", source=source)
    density = from_table(Density, _section(table, "density", where), section="density", source=source)
    mesh = from_table(Mesh, _section(table, "mesh", where), section="mesh", source=source)
    solver = from_table(Solver, _section(table, "solver", where), section="solver", source=source)
    if density.mode == "dilatancy" and kind not in LAYER_KINDS:
        raise ConfigError(f"{where}density.mode = 'dilatancy' is only available for the layer flows "
                          f"({', '.join(LAYER_KINDS)}); the 2D solver is incompressible")
    if kind not in LAYER_KINDS:
        nx = mesh.n_x or (2 if kind.startswith("strip_") else max(4, round(mesh.n * getattr(flow, "L", 1.0)
                                                                        / getattr(flow, "H", 1.0))))
        cells = mesh.n * (mesh.n if kind == "manufactured" else nx)
        if cells > MAX_2D_CELLS:
            raise ConfigError(f"{where}mesh.n = {mesh.n} (with mesh.n_x = {mesh.n_x}) asks for {cells} cells; "
                              f"2D cases allow at most {MAX_2D_CELLS}")
    if kind == "shear_bump" and flow.bump_height >= flow.H:
        raise ConfigError(f"{where}flow.bump_height = {flow.bump_height:g} must be below flow.H = {flow.H:g} "
                          "(the bump would touch the top wall)")
    if solver.delta_start and solver.delta_start < solver.delta:
        raise ConfigError(f"{where}solver.delta_start = {solver.delta_start:g} must be 0 (automatic) or >= "
                          f"solver.delta = {solver.delta:g}")
    nm = table.get("name", name)
    if not isinstance(nm, str):
        raise ConfigError(f"{where}name must be a string, got {show(nm)}")
    nl_table = None
    if table.get("nonlocal") is not None:
        nl_table = dict(_section(table, "nonlocal", where))
        Nonlocal.from_table(nl_table, source)  # every key and range checked here, merged with the law at solve time
        nl_table = {k: (list(v) if isinstance(v, tuple) else v) for k, v in nl_table.items()}
    return Case(flow=flow, density=density, mesh=mesh, solver=solver, name=nm, nonlocal_=nl_table)


def load_case(case, overrides=(), name: str | None = None) -> Case:
    """A :class:`Case` from a TOML path or a parsed dict, after ``--set KEY=VALUE`` overrides."""
    if isinstance(case, Case):
        if overrides:
            return build_case(apply_overrides(case.to_table(), overrides), name=case.name)
        return case
    if isinstance(case, (str, Path)):
        path = Path(case)
        table = load_toml(path)
        return build_case(apply_overrides(table, list(overrides)), source=str(path), name=name or path.stem)
    if isinstance(case, dict):
        nm = name or case.get("name", "case")
        return build_case(apply_overrides(case, list(overrides)), source="case",
                          name=nm if isinstance(nm, str) else "case")
    raise ConfigError(f"case: expected a case file (TOML), its table or a Case, got {type(case).__name__}")
