"""The shared vocabulary of constitutive laws, and LAW.json.

``granrheo.fit`` produces these objects, ``granrheo.continuum`` consumes them,
and neither imports the other. Every law form is a small frozen dataclass with
its parameters, their standard errors and the range of ``I`` it was fitted on;
the parameters are declared with :func:`granrheo.config.param` (documentation
and allowed range), and a form checks them when it is built, whether read from
LAW.json or made in code: a bad value is a one-line
:class:`~granrheo.config.ConfigError` naming the LAW.json key
(``friction.I_0 = -1 must be > 0 (...)``). Methods accept floats or numpy
arrays. ``I = gamma_dot sqrt(m/P)`` (2D), see ``granrheo.units``.

Forms (MODEL.md, "Constitutive laws to extract"; da Cruz et al. 2005):

* ``LinearDilatancy``: ``nu(I) = nu_max - a I``;
* ``LinearFriction``: ``mu(I) = mu_min + b I``;
* ``SaturatingFriction``: ``mu(I) = mu_s + (mu_2 - mu_s) / (1 + I_0 / I)``
  (Jop, Forterre and Pouliquen, Nature 441, 2006);
* ``Bagnold``: the forms built from the two linear laws,
  ``P = a^2 m gamma_dot^2 / (nu_max - nu)^2``,
  ``S(P, gamma_dot) = mu_min P + b gamma_dot sqrt(m P)``,
  ``S(nu, gamma_dot) = a b (nu* - nu) / (nu_max - nu)^2 m gamma_dot^2`` with
  ``nu* = nu_max + a mu_min / b``, and ``mu_eff(nu) = b (nu* - nu) / a``.

A friction form carries what a flow solver needs from ``mu(I)``: ``mu``,
``dmu_dI``, the inverse ``I_of_mu``, the integrals ``M(I) = int_0^I mu`` and
``int_I_dmu(mu)`` (an antiderivative of the inverse), the static and limiting
frictions, and the Hadamard well-posedness of the
incompressible mu(I) equations (Barker, Schaeffer, Bohorquez and Gray,
J. Fluid Mech. 779, 794, 2015): with ``c = I mu'(I) / mu(I)`` they are well
posed where ``Q(I) = 4 c^2 - 4 c + mu^2 (1 - c/2)^2 < 0``.

A :class:`Law` (friction, optional dilatancy, material, provenance) records the
definition of ``I`` and the grain density it was calibrated with
(``material.grain_density``, mass per area of the grains; required, since the
continuum bulk density is ``nu`` times it; CONTRACT.md, "Reduced units across
the pipeline").
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import ConfigError, did_you_mean, from_table, load_json, outside_range, param, range_text, show
from .io import write_json
from .units import INERTIAL_NUMBER_DEFINITION

#: the range of ``I`` a law holds on: ``[I_lo, I_hi]``, ``null`` in LAW.json for an open end
_I_RANGE = "range of I the law was fitted on, [I_lo, I_hi] (null for an open end)"


def _required(doc: str, **limits):
    """A parameter without a default (a LAW.json key the form needs)."""
    return param(dataclasses.MISSING, doc, **limits)


def _error(name: str):
    """The standard error of ``name``: a finite number >= 0, or null (NaN) when not estimated."""
    return param(0.0, f"standard error of {name} (null when not estimated)", lo=0.0)


def _number(v) -> float | None:
    """``v`` as a finite float, or None when it is not one (bools, strings, NaN, inf, huge ints)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        return None
    try:
        x = float(v)
    except (OverflowError, ValueError, TypeError):
        return None
    return x if math.isfinite(x) else None


def _bound_text(meta) -> str:
    """The allowed range of a parameter as a condition: ``> 0``, ``>= 0``, ``in (0, 1]``."""
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and hi is not None:
        return f"in {range_text(meta)}"
    if lo is not None:
        return f"{'>' if meta.get('lo_open') else '>='} {lo:g}"
    return f"{'<' if meta.get('hi_open') else '<='} {hi:g}"


def _I_range(v, key: str) -> tuple[float, float]:
    """``[I_lo, I_hi]`` with ``0 <= I_lo < I_hi``; ``null`` stands for 0 (low end) and inf (high end)."""
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ConfigError(f"{key} must be [I_lo, I_hi], got {show(v)}")
    lo = 0.0 if v[0] is None else _number(v[0])
    hi = math.inf if v[1] is None else _number(v[1])
    if hi is None and isinstance(v[1], numbers.Real) and float(v[1]) == math.inf:
        hi = math.inf
    if lo is None or hi is None:
        raise ConfigError(f"{key} must be two numbers [I_lo, I_hi] (null for an open end), got {show(v)}")
    if not 0.0 <= lo < hi:
        raise ConfigError(f"{key} = [{lo:g}, {hi:g}] must satisfy 0 <= I_lo < I_hi")
    return (lo, hi)


def _checked(role: str, f: dataclasses.Field, v):
    """The value of parameter ``f`` of a ``role`` form (``friction``, ...), checked against its ``param`` range."""
    key = f"{role}.{f.name}"
    if f.name == "I_range":
        return _I_range(v, key)
    if f.name.endswith("_err"):
        if v is None or (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isnan(v)):
            return math.nan  # not estimated (null in LAW.json)
        x = _number(v)
        if x is None or x < 0:
            raise ConfigError(f"{key} = {show(v)} must be a standard error: a finite number >= 0 "
                              "(or null when unknown)")
        return x
    x = _number(v)
    if x is None:
        raise ConfigError(f"{key} must be a finite number, got {show(v)}")
    if outside_range(x, f.metadata):
        raise ConfigError(f"{key} = {x:g} must be {_bound_text(f.metadata)} ({f.metadata['doc']})")
    return x


class _Form:
    """A law form: checks its parameters (types, ``param`` ranges, :meth:`validate`) when it is built.

    ``role`` is the LAW.json section the form lives in (it names the keys in messages), ``form`` the
    value of its ``form`` key.
    """

    role = ""
    form = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _checked(self.role, f, getattr(self, f.name)))
        self.validate()

    def validate(self) -> None:
        """Conditions linking several parameters (none by default); a ConfigError naming the key."""

    def to_dict(self) -> dict:
        """The LAW.json object: ``form`` and every parameter (``I_range`` as a list)."""
        d = {"form": self.form}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, tuple) else v
        return d


def wellposedness_Q(mu, c):
    """Barker et al. (2015) ``Q = 4 c^2 - 4 c + mu^2 (1 - c/2)^2``, ``c = I mu'/mu``; well posed iff ``Q < 0``."""
    mu = np.asarray(mu, dtype=float)
    c = np.asarray(c, dtype=float)
    return 4.0 * c**2 - 4.0 * c + mu**2 * (1.0 - 0.5 * c) ** 2


def _bisect(f, a: float, b: float, rtol: float = 1e-13) -> float:
    """The root of ``f`` in ``[a, b]`` (0 < a < b, ``f(a)`` and ``f(b)`` of opposite signs) by bisection
    in ``log I``, to a relative ``rtol``."""
    fa = f(a)
    while b - a > rtol * b:
        m = math.sqrt(a * b)
        fm = f(m)
        if (fm < 0) == (fa < 0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


class WellPosedness:
    """Barker et al. (2015) well-posedness of a friction law with methods ``mu(I)`` and ``dmu_dI(I)``."""

    def wellposedness(self, I):
        """``Q(I)`` of :func:`wellposedness_Q` (well posed where ``Q < 0``)."""
        I = np.asarray(I, dtype=float)
        mu = self.mu(I)
        return wellposedness_Q(mu, I * self.dmu_dI(I) / mu)

    def well_posed_range(self, I_min: float = 1e-9, I_max: float = 1e3) -> list[tuple[float, float]]:
        """The intervals of ``I`` in ``[I_min, I_max]`` where the law is well posed (Barker et al. 2015).

        Returns a list of ``(I_lo, I_hi)`` (empty when the law is ill posed everywhere, e.g. a
        saturating law with a small ``mu_2 - mu_s``); an end equal to ``I_min`` or ``I_max`` means
        "at least down/up to there". The sign of ``Q`` is sampled on 2001 logarithmic points and
        each change of sign is located by bisection to a relative 1e-13 (no scipy.optimize import:
        every solve evaluates this range, and the import is most of a small solve's start-up).
        """
        grid = np.logspace(np.log10(I_min), np.log10(I_max), 2001)
        good = self.wellposedness(grid) < 0
        f = lambda x: float(self.wellposedness(x))  # noqa: E731
        out = []
        i, n = 0, grid.size
        while i < n:
            if not good[i]:
                i += 1
                continue
            j = i
            while j + 1 < n and good[j + 1]:
                j += 1
            lo = grid[i] if i == 0 else _bisect(f, grid[i - 1], grid[i])
            hi = grid[j] if j == n - 1 else _bisect(f, grid[j], grid[j + 1])
            out.append((float(lo), float(hi)))
            i = j + 1
        return out


class _Friction(_Form, WellPosedness):
    """What every friction form offers: ``mu``, ``dmu_dI``, ``I_of_mu``, ``M``, ``int_I_dmu``, ``mu_static``,
    ``mu_limit``, and (from :class:`WellPosedness`) ``wellposedness`` and ``well_posed_range``."""

    role = "friction"

    def bagnold(self, dilatancy: "LinearDilatancy | None") -> "Bagnold | None":
        """The Bagnold forms of this friction law with ``dilatancy`` (only the linear pair has them)."""
        return None


@dataclass(frozen=True)
class LinearDilatancy(_Form):
    """``nu(I) = nu_max - a I``."""

    nu_max: float = _required("solid fraction at I = 0", lo=0.0, hi=1.0, lo_open=True)
    a: float = _required("dilatancy slope, nu must not grow with I", lo=0.0)
    nu_max_err: float = _error("nu_max")
    a_err: float = _error("a")
    I_range: tuple[float, float] = param((0.0, math.inf), _I_RANGE)
    role = "dilatancy"
    form = "linear"

    def nu(self, I):
        return self.nu_max - self.a * np.asarray(I, dtype=float)

    def dnu_dI(self, I):
        """``nu'(I) = -a``."""
        return np.full_like(np.asarray(I, dtype=float), -self.a)

    def I_of_nu(self, nu):
        """Inverse, ``I = (nu_max - nu) / a``."""
        return (self.nu_max - np.asarray(nu, dtype=float)) / self.a


@dataclass(frozen=True)
class LinearFriction(_Friction):
    """``mu(I) = mu_min + b I`` (unbounded: every ``mu >= mu_min`` has a steady flow)."""

    mu_min: float = _required("friction at I = 0", lo=0.0)
    b: float = _required("slope of mu(I), mu must grow with I", lo=0.0, lo_open=True)
    mu_min_err: float = _error("mu_min")
    b_err: float = _error("b")
    I_range: tuple[float, float] = param((0.0, math.inf), _I_RANGE)
    form = "linear"

    @property
    def mu_static(self) -> float:
        return self.mu_min

    @property
    def mu_limit(self) -> float:
        return np.inf

    def mu(self, I):
        return self.mu_min + self.b * np.asarray(I, dtype=float)

    def dmu_dI(self, I):
        return np.full_like(np.asarray(I, dtype=float), self.b)

    def I_of_mu(self, mu):
        """Inverse ``I = (mu - mu_min) / b``, 0 below ``mu_min`` (no flow)."""
        return np.maximum(np.asarray(mu, dtype=float) - self.mu_min, 0.0) / self.b

    def M(self, I):
        """``M(I) = int_0^I mu = mu_min I + b I^2 / 2``."""
        I = np.asarray(I, dtype=float)
        return self.mu_min * I + 0.5 * self.b * I * I

    def int_I_dmu(self, mu):
        """An antiderivative of ``I(mu)`` for ``mu >= mu_min``: ``(mu - mu_min)^2 / (2 b)``."""
        return (np.asarray(mu, dtype=float) - self.mu_min) ** 2 / (2 * self.b)

    def bagnold(self, dilatancy):
        if dilatancy is None:
            return None
        return Bagnold(dilatancy.nu_max, dilatancy.a, self.mu_min, self.b)


@dataclass(frozen=True)
class SaturatingFriction(_Friction):
    """``mu(I) = mu_s + (mu_2 - mu_s) / (1 + I_0 / I)``; steady flow exists for ``mu_s <= mu < mu_2``."""

    mu_s: float = _required("static friction, mu(I -> 0)", lo=0.0)
    mu_2: float = _required("limiting friction, mu(I -> inf), above mu_s")
    I_0: float = _required("the width of the rise of mu(I)", lo=0.0, lo_open=True)
    mu_s_err: float = _error("mu_s")
    mu_2_err: float = _error("mu_2")
    I_0_err: float = _error("I_0")
    I_range: tuple[float, float] = param((0.0, math.inf), _I_RANGE)
    form = "saturating"

    def validate(self) -> None:
        if not self.mu_2 > self.mu_s:
            raise ConfigError(f"friction.mu_2 = {self.mu_2:g} must exceed friction.mu_s = {self.mu_s:g} "
                              "(the friction saturates at mu_2)")

    @property
    def mu_static(self) -> float:
        return self.mu_s

    @property
    def mu_limit(self) -> float:
        return self.mu_2

    def mu(self, I):
        I = np.asarray(I, dtype=float)
        return self.mu_s + (self.mu_2 - self.mu_s) * I / (I + self.I_0)

    def dmu_dI(self, I):
        I = np.asarray(I, dtype=float)
        return (self.mu_2 - self.mu_s) * self.I_0 / (I + self.I_0) ** 2

    def I_of_mu(self, mu):
        """Inverse ``I = I_0 (mu - mu_s) / (mu_2 - mu)``: 0 below ``mu_s``, inf at and above ``mu_2``."""
        mu = np.asarray(mu, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.I_0 * np.maximum(mu - self.mu_s, 0.0) / (self.mu_2 - mu)
        return np.where(mu >= self.mu_2, np.inf, out)

    def M(self, I):
        """``M(I) = int_0^I mu = mu_s I + (mu_2 - mu_s) (I - I_0 ln(1 + I / I_0))``."""
        I = np.asarray(I, dtype=float)
        return self.mu_s * I + (self.mu_2 - self.mu_s) * (I - self.I_0 * np.log1p(I / self.I_0))

    def int_I_dmu(self, mu):
        """An antiderivative of ``I(mu)`` for ``mu_s <= mu < mu_2``: ``I_0 [-(mu - mu_s) - (mu_2 - mu_s) ln(mu_2 - mu)]``."""
        mu = np.asarray(mu, dtype=float)
        return self.I_0 * (-(mu - self.mu_s) - (self.mu_2 - self.mu_s) * np.log(self.mu_2 - mu))


@dataclass(frozen=True)
class Bagnold(_Form):
    """Bagnold forms from a linear dilatancy and a linear friction law (reduced units, ``m = 1``)."""

    nu_max: float = _required("solid fraction at I = 0", lo=0.0, hi=1.0, lo_open=True)
    a: float = _required("dilatancy slope", lo=0.0)
    mu_min: float = _required("friction at I = 0", lo=0.0)
    b: float = _required("slope of mu(I)", lo=0.0, lo_open=True)
    m: float = param(1.0, "grain mass", lo=0.0, lo_open=True)
    role = "bagnold"
    form = "bagnold_linear"

    @property
    def nu_star(self) -> float:
        """``nu* = nu_max + a mu_min / b``, where ``S(nu, gamma_dot)`` would vanish."""
        return self.nu_max + self.a * self.mu_min / self.b

    def pressure(self, nu, gamma_dot):
        """``P = a^2 m gamma_dot^2 / (nu_max - nu)^2``."""
        return self.a**2 * self.m * np.asarray(gamma_dot) ** 2 / (self.nu_max - np.asarray(nu)) ** 2

    def shear_stress_P(self, P, gamma_dot):
        """``S = mu_min P + b gamma_dot sqrt(m P)``."""
        P = np.asarray(P, dtype=float)
        return self.mu_min * P + self.b * np.asarray(gamma_dot) * np.sqrt(self.m * P)

    def shear_stress_nu(self, nu, gamma_dot):
        """``S = a b (nu* - nu) / (nu_max - nu)^2 m gamma_dot^2``."""
        nu = np.asarray(nu, dtype=float)
        return self.a * self.b * (self.nu_star - nu) / (self.nu_max - nu) ** 2 * self.m * np.asarray(gamma_dot) ** 2

    def mu_eff_nu(self, nu):
        """``mu_eff(nu) = b (nu* - nu) / a``."""
        return self.b * (self.nu_star - np.asarray(nu, dtype=float)) / self.a

    def to_dict(self) -> dict:
        return {"form": self.form, "nu_max": self.nu_max, "a": self.a, "mu_min": self.mu_min,
                "b": self.b, "nu_star": self.nu_star, "m": self.m}


#: the forms of the nonlocal fluidity equation (``nonlocal.model``; granrheo.continuum.fluidity)
NONLOCAL_MODELS = ("kamrin-henann", "kamrin-koval")
#: boundary conditions of the fluidity at rough walls and the base (``nonlocal.wall``)
NONLOCAL_WALL_CONDITIONS = ("zero-flux", "fluidity")
#: boundary conditions of the fluidity at a free surface (``nonlocal.surface``): no flux only, since a free
#: surface is traction-free and exchanges no agitation with anything (Kamrin & Henann 2015 use the same)
NONLOCAL_SURFACE_CONDITIONS = ("zero-flux",)


@dataclass(frozen=True)
class Nonlocal:
    """The ``nonlocal`` table: the form of the fluidity equation, its amplitude and boundary conditions.

    ``A = None`` means "not given here" (a case table that takes ``A`` from LAW.json); a solve refuses
    it (:func:`resolve_nonlocal`). ``A = 0`` is the local limit: the equation is then algebraic and its
    stable root is ``g = g_loc`` where ``mu > mu_s``, ``g = 0`` elsewhere (the local law).
    ``wall_fluidity`` is used only with ``wall = "fluidity"``, where a missing value means ``g = 0`` at
    the wall (a wall that produces no agitation of its own). :attr:`given` lists the keys the table had.
    """

    model: str = param("kamrin-henann", "form of the fluidity equation", choices=NONLOCAL_MODELS)
    A: float | None = param(None, "dimensionless nonlocal amplitude, xi = A d / sqrt|mu - mu_s|", lo=0.0)
    A_err: float | None = param(None, "standard error of A (null when not estimated)", lo=0.0)
    wall: str = param("zero-flux", "g at rough walls and the base: zero-flux (dg/dn = 0) or fluidity "
                      "(g = wall_fluidity)", choices=NONLOCAL_WALL_CONDITIONS)
    wall_fluidity: float | None = param(None, "g at the walls with wall = fluidity, 1/time in sqrt(P/m)/d",
                                        lo=0.0)
    surface: str = param("zero-flux", "g at a free surface: zero-flux only", choices=NONLOCAL_SURFACE_CONDITIONS)
    fitted_on: tuple[str, ...] = param((), "the runs A was fitted on")
    source: str = param("", "the command that produced the table")

    def __post_init__(self):
        if self.wall == "fluidity" and self.wall_fluidity is None:
            object.__setattr__(self, "wall_fluidity", 0.0)

    @property
    def given(self) -> tuple[str, ...]:
        """The keys the table was built from (empty for a table made in code)."""
        return getattr(self, "_given", ())

    def _with_given(self, keys) -> "Nonlocal":
        object.__setattr__(self, "_given", tuple(keys))
        return self

    @classmethod
    def from_table(cls, table: dict | None, source: str = "") -> "Nonlocal":
        """The table checked key by key (a :class:`ConfigError` naming ``nonlocal.KEY`` and ``source``)."""
        where = f"{source}: " if source else ""
        if table is None:
            table = {}
        if not isinstance(table, dict):
            raise ConfigError(f"{where}nonlocal must be a table of keys (model, A, wall, ...), got {show(table)}")
        table = {k: v for k, v in table.items()
                 if not (v is None and k in ("A", "A_err", "wall_fluidity"))}  # null: not given
        obj = from_table(cls, table, section="nonlocal", source=source)
        return obj._with_given(table)

    def to_dict(self) -> dict:
        """The LAW.json / solution.json object (every key; None as null, tuples as lists)."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in dataclasses.fields(self) for v in [getattr(self, f.name)]}

    @property
    def wall_value(self) -> float | None:
        """The Dirichlet value of ``g`` at the walls, or None for zero flux."""
        return float(self.wall_fluidity) if self.wall == "fluidity" else None



#: the forms LAW.json may name, by section and ``form`` key
FRICTION_FORMS = {"linear": LinearFriction, "saturating": SaturatingFriction}
DILATANCY_FORMS = {"linear": LinearDilatancy}


@dataclass(frozen=True)
class Law:
    """A calibrated rheology: friction law, dilatancy law (optional), Bagnold forms, provenance.

    Checked when built: ``I_definition`` must be granrheo's, ``material.grain_density`` must be a
    finite number > 0 (the forms check themselves). ``nonlocal_`` is the nonlocal-fluidity block of
    LAW.json (``"nonlocal"``, a :class:`Nonlocal`), None when the law has none; the trailing underscore
    because ``nonlocal`` is a Python keyword (``getattr(law, "nonlocal")`` gives the same object).
    """

    friction: LinearFriction | SaturatingFriction
    dilatancy: LinearDilatancy | None = None
    material: dict = field(default_factory=dict)
    I_definition: str = INERTIAL_NUMBER_DEFINITION
    source: str = ""
    extra: dict = field(default_factory=dict)
    nonlocal_: Nonlocal | None = None

    def __post_init__(self):
        if self.nonlocal_ is not None and not isinstance(self.nonlocal_, Nonlocal):
            raise ConfigError(f"nonlocal must be a nonlocal-fluidity table (model, A, wall, ...), "
                              f"got {type(self.nonlocal_).__name__}")
        if not isinstance(self.friction, _Friction):
            raise ConfigError(f"friction must be a friction law ({', '.join(FRICTION_FORMS)}), "
                              f"got {type(self.friction).__name__}")
        if self.dilatancy is not None and not isinstance(self.dilatancy, tuple(DILATANCY_FORMS.values())):
            raise ConfigError(f"dilatancy must be a dilatancy law ({', '.join(DILATANCY_FORMS)}), "
                              f"got {type(self.dilatancy).__name__}")
        if self.I_definition != INERTIAL_NUMBER_DEFINITION:
            raise ConfigError(f"I_definition = {show(self.I_definition)} is not known; granrheo uses "
                              f"{INERTIAL_NUMBER_DEFINITION!r}")
        if not isinstance(self.material, dict):
            raise ConfigError(f"material must be an object with grain_density, got {show(self.material)}")
        if "grain_density" not in self.material:
            raise ConfigError("material.grain_density is missing: the solver needs the grain density the law was "
                              "calibrated with (mass per area, 4/(pi <d^2>): 1.2565 for +-20 % polydispersity)")
        rho = _number(self.material["grain_density"])
        if rho is None or rho <= 0:
            raise ConfigError(f"material.grain_density = {show(self.material['grain_density'])} must be "
                              "a finite number > 0 (mass per area of the grains)")

    @property
    def grain_density(self) -> float:
        """Mass per area of the grains the law was calibrated with (``material.grain_density``)."""
        return float(self.material["grain_density"])

    @property
    def bagnold(self) -> Bagnold | None:
        return self.friction.bagnold(self.dilatancy)

    def to_dict(self) -> dict:
        d = {"friction": self.friction.to_dict()}
        if self.dilatancy is not None:
            d["dilatancy"] = self.dilatancy.to_dict()
        bag = self.bagnold
        if bag is not None:
            d["bagnold"] = bag.to_dict()
        d["material"] = dict(self.material)
        d["I_definition"] = self.I_definition
        d["source"] = self.source
        if self.nonlocal_ is not None:
            d["nonlocal"] = self.nonlocal_.to_dict()
        d.update(self.extra)
        return d


# ``Law.nonlocal`` (the name of the LAW.json block); ``nonlocal`` is a keyword, so only getattr reaches it
setattr(Law, "nonlocal", property(lambda self: self.nonlocal_,
                                  doc="The LAW.json nonlocal block (same as ``nonlocal_``)."))


def _form_from_dict(table, kinds: dict, what: str, source: str):
    """The form named by ``table["form"]`` in section ``what``, built from the keys it knows."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: {what} must be an object with a form and its parameters, got {show(table)}")
    form = table.get("form")
    if not isinstance(form, str) or form not in kinds:
        if "form" not in table:
            raise ConfigError(f"{source}: {what}.form is missing; choose one of {', '.join(kinds)}")
        raise ConfigError(f"{source}: {what}.form = {show(form)} is not known; choose one of "
                          f"{', '.join(kinds)}{did_you_mean(form, kinds)}")
    cls = kinds[form]
    names = {f.name: f for f in dataclasses.fields(cls)}
    others = [k for k in table if k not in names and k != "form"]
    for name, f in names.items():
        if name not in table and f.default is dataclasses.MISSING:
            raise ConfigError(f"{source}: {what}.{name} is missing (needed by the {form} form)"
                              f"{did_you_mean(name, others)}")
    try:
        return cls(**{name: table[name] for name in names if name in table})
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def law_from_dict(d: dict, source: str = "LAW.json") -> Law:
    """Build a :class:`Law` from the LAW.json object; errors name the file and the key."""
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected a JSON object (with friction, dilatancy, ...), got {show(d)}")
    if "friction" not in d:
        raise ConfigError(f"{source}: friction is missing{did_you_mean('friction', d)}")
    friction = _form_from_dict(d["friction"], FRICTION_FORMS, "friction", source)
    dil = d.get("dilatancy")
    dilatancy = _form_from_dict(dil, DILATANCY_FORMS, "dilatancy", source) if dil is not None else None
    material = d.get("material", {})
    if material is None:
        material = {}
    nl = d.get("nonlocal")
    nonlocal_ = Nonlocal.from_table(nl, source) if nl is not None else None
    known = {"friction", "dilatancy", "bagnold", "material", "I_definition", "source", "nonlocal"}
    extra = {k: v for k, v in d.items() if k not in known}
    try:
        return Law(friction=friction, dilatancy=dilatancy, nonlocal_=nonlocal_,
                   material=dict(material) if isinstance(material, dict) else material,
                   I_definition=d.get("I_definition", INERTIAL_NUMBER_DEFINITION),
                   source=str(d.get("source", "")), extra=extra)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_law(path: str | Path) -> Law:
    """Read LAW.json into callable law objects (``law.friction.mu(I)``, ``law.dilatancy.nu(I)``, ...)."""
    return law_from_dict(load_json(path), source=str(path))


def save_law(law: Law, path: str | Path) -> Path:
    """Write LAW.json atomically."""
    return write_json(path, law.to_dict())
