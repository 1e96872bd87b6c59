"""The law as the continuum solver sees it.

:class:`SolverLaw` wraps a calibrated :class:`granrheo.laws.Law`, whose law forms
carry ``mu(I)``, ``mu'(I)``, the inverse ``I(mu)``, the integral ``M(I)`` and the
well-posed range, and adds only the regularisation a flow solver needs:

* the inverse ``I(mu)`` refuses a friction the law cannot sustain: ``0``
  below the static friction ``mu_s`` (no flow), :class:`NoSteadyFlow` at and
  above ``mu_2`` for the saturating law;
* a regularised effective viscosity (reduced units, ``m = 1``)::

      eta(gamma_dot, P) = mu(I) P_e / g_r,
      g_r = sqrt(|gamma_dot|^2 + delta^2),       (shear-rate regularisation)
      P_e = (P + sqrt(P^2 + 4 P_floor^2)) / 2,   (smooth pressure floor)
      I   = g_r / sqrt(P_e),

  so the shear stress ``eta * gamma_dot`` tends to ``mu(I) P sign(gamma_dot)``
  when ``delta -> 0`` and ``P >> P_floor``; a rigid zone (``|S| < mu_s P``)
  moves at a shear rate of order ``delta``. ``P_e`` is smooth, positive, and
  equal to ``P`` up to a relative ``(P_floor / P)^2``: it keeps ``I`` finite
  at a free surface where ``P -> 0``. The same formulas serve the layer flows
  (:mod:`granrheo.continuum.flows1d`) and the 2D solver
  (:mod:`granrheo.continuum.stokes2d`), where ``|gamma_dot| = sqrt(2 D:D)``;
* the Hadamard well-posedness criterion of the incompressible mu(I)
  rheology (Barker, Schaeffer, Bohorquez and Gray, J. Fluid Mech. 779, 794,
  2015; :func:`granrheo.laws.wellposedness_Q`): with ``c = I mu'(I) / mu(I)``
  the equations are well posed where::

      Q(I) = 4 c^2 - 4 c + mu^2 (1 - c / 2)^2 < 0

  and ill posed where ``Q > 0`` (:meth:`SolverLaw.well_posed_range`, of the
  law as regularised here). For the saturating law this is an interval of
  intermediate ``I`` (or nothing when ``mu_2 - mu_s`` is small); ``c -> 0`` at
  both ends makes ``Q -> mu^2 > 0``;
* optionally the partial regularisation of Barker and Gray (J. Fluid Mech.
  828, 5, 2017) of the low-``I`` branch: below a joining point ``I_1``,
  ``mu(I) = sqrt(alpha / ln(A / I))`` (well posed for ``alpha < 2`` at small
  ``I``); here ``I_1`` and ``A`` are chosen so that ``mu`` and ``mu'`` are
  continuous at ``I_1`` (the lowest ``I`` where ``c(I) = mu(I)^2 / (2 alpha)``),
  ``alpha = 1.9`` by default. The regularised law has no yield stress
  (``mu -> 0`` as ``I -> 0``): below ``mu(I_1)`` the material creeps at
  ``I = A exp(-alpha / mu^2)``.

All methods take floats or numpy arrays.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..config import ConfigError
from ..laws import Law, WellPosedness, law_from_dict, load_law


class NoSteadyFlow(ConfigError):
    """The loading asks for a friction ``mu >= mu_2``: the saturating law has no steady flow there.

    A subclass of :class:`granrheo.config.ConfigError` (hence of ``ValueError``), so the
    command line reports it as a one-line message.
    """


class SolverError(RuntimeError):
    """A solver stopped without converging (the message says where and why)."""


class SolverLaw(WellPosedness):
    """A calibrated law with the regularised viscosity (and its inverse and well-posedness).

    Parameters
    ----------
    law : granrheo.laws.Law
        The calibrated law (friction, optional dilatancy, material with ``grain_density``).
    delta : float
        Shear-rate regularisation ``delta`` (reduced units of 1/time), ``g_r = sqrt(gamma_dot^2 + delta^2)``.
    P_floor : float
        Pressure floor of ``P_e = (P + sqrt(P^2 + 4 P_floor^2)) / 2``.
    partial_regularisation : bool
        Use the Barker & Gray (2017) low-``I`` branch ``sqrt(alpha / ln(A / I))`` below ``I_1``.
    alpha : float
        Its coefficient (must be below 2 for well-posedness as ``I -> 0``).
    """

    def __init__(self, law: Law, delta: float = 1e-9, P_floor: float = 1e-9,
                 partial_regularisation: bool = False, alpha: float = 1.9):
        if not isinstance(law, Law):  # a Law has checked its I_definition, grain density and forms
            raise TypeError(f"SolverLaw needs a granrheo.laws.Law, got {type(law).__name__}")
        if not delta >= 0 or not math.isfinite(delta):
            raise ConfigError(f"delta = {delta!r} must be >= 0")
        if not P_floor > 0 or not math.isfinite(P_floor):
            raise ConfigError(f"P_floor = {P_floor!r} must be > 0")
        self.law = law
        self.friction = law.friction
        self.dilatancy = law.dilatancy
        self.delta = float(delta)
        self.P_floor = float(P_floor)
        self.grain_density = law.grain_density
        self.mu_s = float(self.friction.mu_static)
        self.mu_2 = float(self.friction.mu_limit)
        self.partial_regularisation = bool(partial_regularisation)
        self.alpha = float(alpha)
        self.I_1 = 0.0
        self.A = 0.0
        if self.partial_regularisation:
            self._setup_partial_regularisation()

    def with_delta(self, delta: float) -> "SolverLaw":
        """The same law with another shear-rate regularisation (for continuation)."""
        return SolverLaw(self.law, delta=delta, P_floor=self.P_floor,
                         partial_regularisation=self.partial_regularisation, alpha=self.alpha)

    # ------------------------------------------------------------------ mu(I)
    def _setup_partial_regularisation(self):
        if not 0 < self.alpha < 2:
            raise ConfigError(f"alpha = {self.alpha} must be in (0, 2) for the Barker-Gray regularisation")

        def g(I):  # c(I) - mu(I)^2 / (2 alpha): the slope-matching condition
            mu = self.friction.mu(I)
            return I * self.friction.dmu_dI(I) / mu - mu**2 / (2 * self.alpha)

        grid = np.logspace(-12, 3, 400)
        vals = np.array([g(I) for I in grid])
        idx = np.nonzero((vals[:-1] < 0) & (vals[1:] >= 0))[0]
        if idx.size == 0:
            raise ConfigError("partial_regularisation: the law has no point where "
                              "sqrt(alpha / ln(A/I)) joins it smoothly (c(I) never reaches mu^2/(2 alpha))")
        i = idx[0]
        from scipy.optimize import brentq

        self.I_1 = float(brentq(g, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-14))
        mu1 = float(self.friction.mu(self.I_1))
        self.A = self.I_1 * math.exp(self.alpha / mu1**2)
        self.mu_s = 0.0  # no yield stress any more

    def mu(self, I):
        """Friction coefficient ``mu(I)`` (with the low-``I`` branch when partially regularised)."""
        I = np.asarray(I, dtype=float)
        out = self.friction.mu(I)
        if self.partial_regularisation:
            low = I < self.I_1
            if np.any(low):
                Il = np.where(low & (I > 0), I, self.I_1)
                reg = np.sqrt(self.alpha / np.log(self.A / Il))
                reg = np.where(I > 0, reg, 0.0)
                out = np.where(low, reg, out)
        return out

    def dmu_dI(self, I):
        """``mu'(I)``."""
        I = np.asarray(I, dtype=float)
        out = self.friction.dmu_dI(I)
        if self.partial_regularisation:
            low = I < self.I_1
            if np.any(low):
                Il = np.where(low & (I > 0), I, self.I_1)
                L = np.log(self.A / Il)
                reg = 0.5 * np.sqrt(self.alpha) * L**-1.5 / Il
                out = np.where(low, reg, out)
        return out

    def I_of_mu(self, mu):
        """Inverse ``I(mu)``: ``0`` below ``mu_s`` (rigid), :class:`NoSteadyFlow` at and above ``mu_2``.

        Saturating law: ``I = I_0 (mu - mu_s) / (mu_2 - mu)``; linear law: ``(mu - mu_min) / b``.
        """
        mu_arr = np.asarray(mu, dtype=float)
        if np.any(~np.isfinite(mu_arr)):
            raise ValueError("I_of_mu: friction coefficient is not finite")
        if np.any(mu_arr >= self.mu_2):
            raise NoSteadyFlow(
                f"no steady flow: the loading needs a friction mu = {float(np.max(mu_arr)):.6g} >= mu_2 = "
                f"{self.mu_2:.6g}, the largest the law can sustain (the flow accelerates without bound)")
        out = np.asarray(self.friction.I_of_mu(mu_arr), dtype=float)
        if self.partial_regularisation:
            mu1 = float(self.friction.mu(self.I_1))
            low = mu_arr < mu1
            if np.any(low):
                ml = np.where(low & (mu_arr > 0), mu_arr, mu1)
                creep = self.A * np.exp(-self.alpha / ml**2)
                out = np.where(low, np.where(mu_arr > 0, creep, 0.0), out)
        return out if out.ndim else float(out)

    # ---------------------------------------------------------------- nu(I)
    def _dilatancy(self):
        if self.dilatancy is None:
            raise ConfigError("density.mode = 'dilatancy' needs a law with a dilatancy part (LAW.json 'dilatancy')")
        return self.dilatancy

    def nu(self, I):
        """Solid fraction ``nu(I) = nu_max - a I`` from the dilatancy law (ConfigError if the law has none)."""
        return self._dilatancy().nu(I)

    def dnu_dI(self, I):
        """``nu'(I) = -a`` (ConfigError if the law has no dilatancy part)."""
        return self._dilatancy().dnu_dI(I)

    #: a flow whose solid fraction from the dilatancy law would fall below this fraction of ``nu(0)`` is
    #: refused (:class:`NoSteadyFlow`, "no dense flow"): the linear law ``nu_max - a I`` reaches 0 at
    #: ``I = nu_max / a``, and a steady chute can always be balanced by a wall layer with ``nu -> 0``
    DENSE_FRACTION = 0.01

    def I_dense_max(self) -> float:
        """Largest ``I`` of a dense flow: ``nu(I) = DENSE_FRACTION nu(0)`` (inf without dilatancy or with a = 0)."""
        if self.dilatancy is None or not self.dilatancy.a > 0:
            return math.inf
        return (1.0 - self.DENSE_FRACTION) * self.dilatancy.nu_max / self.dilatancy.a

    def check_dense(self, I, where: str = "") -> None:
        """:class:`NoSteadyFlow` when the flow needs an ``I`` where the dilatancy law leaves no dense material."""
        I_max = float(np.max(I))
        if I_max > self.I_dense_max():
            raise NoSteadyFlow(f"no dense steady flow{where}: it needs I up to {I_max:.4g}, where the dilatancy law "
                               f"gives nu = {float(self.nu(I_max)):.4g} < {self.DENSE_FRACTION:g} nu_max (nu reaches 0 "
                               f"at I = {self.dilatancy.nu_max / self.dilatancy.a:.4g}); lower the loading")

    # ---------------------------------------------------- regularised stress
    def P_eff(self, P):
        """Smooth pressure floor ``P_e = (P + sqrt(P^2 + 4 P_floor^2)) / 2`` and ``dP_e/dP``."""
        P = np.asarray(P, dtype=float)
        root = np.sqrt(P * P + 4.0 * self.P_floor**2)
        return 0.5 * (P + root), 0.5 * (1.0 + P / root)

    def eta(self, gamma_dot, P):
        """Effective viscosity ``eta = mu(I) P_e / sqrt(gamma_dot^2 + delta^2)``, ``I = g_r / sqrt(P_e)``."""
        gd = np.asarray(gamma_dot, dtype=float)
        Pe, _ = self.P_eff(P)
        gr = np.sqrt(gd * gd + self.delta**2)
        with np.errstate(divide="ignore"):
            return self.mu(gr / np.sqrt(Pe)) * Pe / gr

    def eta_derivatives(self, g2, P):
        """``eta``, ``d eta / d(g^2)`` and ``d eta / dP`` at ``g^2 = |gamma_dot|^2`` and pressure ``P``.

        ``d eta/d g_r = (mu' I - mu) P_e / g_r^2``, ``d g_r / d g^2 = 1 / (2 g_r)``,
        ``d eta / d P_e = (mu - mu' I / 2) / g_r``. Arrays of any (common) shape.
        """
        g2 = np.asarray(g2, dtype=float)
        Pe, dPe = self.P_eff(P)
        gr = np.sqrt(g2 + self.delta**2)
        I = gr / np.sqrt(Pe)
        mu = self.mu(I)
        dmu = self.dmu_dI(I)
        eta = mu * Pe / gr
        deta_dg2 = (dmu * I - mu) * Pe / (2.0 * gr**3)
        deta_dP = (mu - 0.5 * dmu * I) / gr * dPe
        return eta, deta_dg2, deta_dP

    def shear_stress(self, gamma_dot, P):
        """Regularised shear stress ``tau = eta gamma_dot`` and ``d tau / d gamma_dot`` (layer flows).

        ``dtau/dgd = sqrt(P_e) mu'(I) gd^2 / g_r^2 + mu(I) P_e delta^2 / g_r^3 > 0``.
        """
        gd = np.asarray(gamma_dot, dtype=float)
        Pe, _ = self.P_eff(P)
        gr = np.sqrt(gd * gd + self.delta**2)
        sPe = np.sqrt(Pe)
        I = gr / sPe
        mu = self.mu(I)
        dmu = self.dmu_dI(I)
        tau = mu * Pe * gd / gr
        dtau = sPe * dmu * gd * gd / gr**2 + mu * Pe * self.delta**2 / gr**3
        return tau, dtau

    def M(self, I):
        """``M(I) = int_0^I mu(I') dI'``: the friction form's closed form, with the regularised low-``I`` branch."""
        I = np.asarray(I, dtype=float)
        out = self.friction.M(I)
        if self.partial_regularisation:
            # int_0^min(I, I_1) of the regularised branch by Gauss-Legendre in ln I, minus the raw law there
            Ic = np.minimum(I, self.I_1)
            xg, wg = np.polynomial.legendre.leggauss(24)
            lo = np.log(np.maximum(Ic, 1e-300) * 1e-12)
            hi = np.log(np.maximum(Ic, 1e-300))
            t = 0.5 * (hi - lo)[..., None] * xg + 0.5 * (hi + lo)[..., None]
            Ii = np.exp(t)
            reg = (0.5 * (hi - lo)[..., None] * wg * Ii * self.mu(Ii)).sum(-1)
            out = out - self.friction.M(Ic) + np.where(Ic > 0, reg, 0.0)
        return out

    def dissipation_potential(self, gamma_dot, P):
        """``Phi(gamma_dot, P) = int_0^gamma_dot tau(s, P) ds = P_e^{3/2} [M(g_r / sqrt(P_e)) - M(delta / sqrt(P_e))]``.

        ``M(I) = int_0^I mu``; ``Phi`` is convex in ``gamma_dot`` (``dtau/dgd > 0``): the layer-flow
        equations are the minimum of ``int Phi(u', P) dy - int f u``, which the line search uses.
        """
        gd = np.asarray(gamma_dot, dtype=float)
        Pe, _ = self.P_eff(P)
        sPe = np.sqrt(Pe)
        gr = np.sqrt(gd * gd + self.delta**2)
        return Pe * sPe * (self.M(gr / sPe) - self.M(self.delta / sPe))

    # -------------------------------------------------------- well-posedness
    # wellposedness(I) and well_posed_range(I_min, I_max) come from granrheo.laws.WellPosedness,
    # evaluated with mu and dmu_dI above (so with the low-I branch when partially regularised)

    def describe(self) -> dict:
        """A JSON-able summary (law parameters, regularisation, well-posed range)."""
        d = {"friction": self.friction.to_dict(), "delta": self.delta, "P_floor": self.P_floor,
             "grain_density": self.grain_density, "well_posed_I": self.well_posed_range()}
        if self.dilatancy is not None:
            d["dilatancy"] = self.dilatancy.to_dict()
        if self.partial_regularisation:
            d["partial_regularisation"] = {"alpha": self.alpha, "I_1": self.I_1, "A": self.A}
        return d


def _short(value, limit: int = 50) -> str:
    """A short one-line repr of a user value for an error message."""
    try:
        text = " ".join(repr(value).split())
    except Exception:  # noqa: BLE001 - e.g. an integer too long to print
        text = f"a {type(value).__name__}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_solver_law(law, source: str | None = None, **kwargs) -> SolverLaw:
    """A :class:`SolverLaw` from a SolverLaw, a Law, a LAW.json path or its parsed dict.

    Every malformed input is a one-line :class:`~granrheo.config.ConfigError` naming the file and the key
    (:mod:`granrheo.laws` checks the law when it reads it); ``kwargs`` go to :class:`SolverLaw`
    (``delta``, ``P_floor``, ``partial_regularisation``, ``alpha``).
    """
    if isinstance(law, SolverLaw):
        law = law.law
    if source is None:
        source = str(law) if isinstance(law, (str, Path)) else "LAW.json"
    try:
        base = as_law(law, source=source)
    except ConfigError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
        # a malformed value the generic loader did not anticipate: still one line naming the file
        raise ConfigError(f"{source}: not a valid law ({type(exc).__name__}: {_short(str(exc), 80)})") from None
    try:
        return SolverLaw(base, **kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def check_law_for_case(slaw: SolverLaw, case, source: str = "LAW.json") -> None:
    """A law missing a parameter the case needs is a one-line ConfigError (naming the file and the key)."""
    if case.density.mode == "dilatancy" and slaw.dilatancy is None:
        raise ConfigError(f"{source}: dilatancy is missing (nu_max, a): the case asks for density.mode = "
                          "'dilatancy'; add the dilatancy law, or use density.mode = 'constant' with density.nu")


def as_law(law, source: str | None = None) -> Law:
    """A :class:`Law` from a Law, a path to LAW.json, or a LAW.json dict."""
    if isinstance(law, SolverLaw):
        return law.law
    if isinstance(law, Law):
        return law
    if isinstance(law, dict):
        return law_from_dict(law, source=source or "LAW.json")
    if isinstance(law, (str, Path)):
        return load_law(law)
    raise ConfigError(f"{source or 'law'}: expected a LAW.json path, its object, or a Law, "
                      f"got {type(law).__name__}")


__all__ = ["SolverLaw", "NoSteadyFlow", "SolverError", "as_law", "load_solver_law", "check_law_for_case"]
