"""Nonlocal granular fluidity on the calibrated law: the pointwise model and the ``nonlocal`` table.

The fluidity ``g = gamma_dot / mu`` (1/time) obeys, in steady state (MODEL.md, "Nonlocal granular
fluidity"; Kamrin & Henann, Soft Matter 11, 179, 2015, with the ``g^2`` term)::

    A^2 d^2 laplacian(g) = f(g; mu, P),
    kamrin-henann:  f = (mu_s - mu) g + c(mu, P) g^2,
    kamrin-koval:   f = |mu - mu_s| (g - g_loc(mu, P))      (xi^2 laplacian(g) = g - g_loc,
                                                             Kamrin & Koval, PRL 108, 178301, 2012)

with, in reduced units (``d = 1``, grain mass ``m = 1``, ``I = gamma_dot sqrt(m / P)``):

* ``g_loc(mu, P) = I(mu) sqrt(P / m) / mu``: the local fluidity, ``I(mu)`` the inverse of the
  calibrated friction law (``law.friction.I_of_mu``), 0 below ``mu_s`` (no local flow);
* ``c(mu, P) = (mu - mu_s) / g_loc = mu s(mu) sqrt(m / P)``, ``s(mu) = (mu - mu_s) / I(mu)`` the secant
  slope of ``mu(I)`` from ``I = 0``: ``s = b`` for the linear law ``mu = mu_s + b I`` and
  ``s = (mu_2 - mu) / I_0`` for the saturating one. Both are polynomials in ``mu``: ``c`` is smooth
  through ``mu_s`` (no ``0/0``), positive below it, and the homogeneous solutions of the
  Kamrin-Henann form are ``g = 0`` and ``g = g_loc`` (the local law exactly);
* ``xi(mu) = A d / sqrt(|mu - mu_s|)``: the cooperativity length, infinite at ``mu_s``. The equations
  above are written multiplied by ``|mu - mu_s|``, so nothing divides by it and no cap of ``xi`` is
  needed; ``xi`` serves the predictions (creep decay length, stopping depth) and the reports.

Near ``g = g_loc`` the two forms agree to first order: ``df/dg = mu - mu_s`` for both
(:func:`source`). Every function is vectorised over numpy arrays; the ``*_derivatives`` functions give
the partial derivatives with respect to ``mu`` and ``P`` that exact Newton tangents need.

:class:`granrheo.laws.Nonlocal` is the ``nonlocal`` table (case ``[nonlocal]``, LAW.json
``"nonlocal"``), checked key by key; it lives with the rest of LAW.json (the fit writes it without
importing the continuum solver). :func:`resolve_nonlocal` merges a case table over the law's block and records where each key came from.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import ConfigError, show
from ..laws import NONLOCAL_MODELS, LinearFriction, Nonlocal, SaturatingFriction

__all__ = ["resolve_nonlocal", "friction_of", "secant_slope", "g_loc", "g_loc_derivatives", "c_coef", "c_coef_derivatives", "xi", "xi_derivative",
           "source"]


def friction_of(law):
    """The calibrated friction form of ``law`` (a :class:`granrheo.laws.Law`, a ``SolverLaw`` or the form)."""
    fr = getattr(law, "friction", law)
    if not isinstance(fr, (LinearFriction, SaturatingFriction)):
        raise TypeError(f"the fluidity model needs a linear or saturating friction law, got {type(fr).__name__}")
    return fr


def secant_slope(law, mu):
    """``s(mu) = (mu - mu_s) / I(mu)`` continued smoothly through ``mu_s``, and ``ds/dmu``.

    Linear ``mu = mu_s + b I``: ``s = b``; saturating ``mu = mu_s + (mu_2 - mu_s) I / (I + I_0)``:
    ``s = (mu_2 - mu) / I_0`` (the secant slope of ``mu(I)`` from ``I = 0``; at ``mu_s`` it is
    ``mu'(0)``).
    """
    fr = friction_of(law)
    mu = np.asarray(mu, dtype=float)
    if isinstance(fr, LinearFriction):
        return np.full_like(mu, fr.b), np.zeros_like(mu)
    return (fr.mu_2 - mu) / fr.I_0, np.full_like(mu, -1.0 / fr.I_0)


def g_loc(law, mu, P):
    """Local fluidity ``g_loc = I(mu) sqrt(P) / mu`` (``m = 1``): 0 below ``mu_s``, inf at and above ``mu_2``."""
    mu = np.asarray(mu, dtype=float)
    P = np.asarray(P, dtype=float)
    return np.asarray(friction_of(law).I_of_mu(mu), dtype=float) * np.sqrt(P) / mu


def g_loc_derivatives(law, mu, P):
    """``(d g_loc / d mu, d g_loc / d P)``; below ``mu_s`` both are 0 (at ``mu_s`` the left derivative)."""
    fr = friction_of(law)
    mu = np.asarray(mu, dtype=float)
    P = np.asarray(P, dtype=float)
    I = np.asarray(fr.I_of_mu(mu), dtype=float)
    flowing = I > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        dI = np.where(flowing, 1.0 / fr.dmu_dI(np.where(flowing, I, 0.0)), 0.0)
        sq = np.sqrt(P)
        d_mu = sq * (dI / mu - I / mu**2)
        d_P = np.where(flowing, I / (2.0 * sq * mu), 0.0)
    return d_mu, d_P


def c_coef(law, mu, P):
    """The ``g^2`` coefficient ``c = (mu - mu_s) / g_loc = mu s(mu) / sqrt(P)`` (smooth through ``mu_s``)."""
    mu = np.asarray(mu, dtype=float)
    s, _ = secant_slope(law, mu)
    with np.errstate(divide="ignore"):
        return mu * s / np.sqrt(np.asarray(P, dtype=float))


def c_coef_derivatives(law, mu, P):
    """``(dc/dmu, dc/dP) = ((s + mu s') / sqrt(P), -c / (2 P))``."""
    mu = np.asarray(mu, dtype=float)
    P = np.asarray(P, dtype=float)
    s, ds = secant_slope(law, mu)
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(P)
        return (s + mu * ds) / sq, -mu * s / (2.0 * P * sq)


def xi(law, mu, A):
    """Cooperativity length ``xi = A d / sqrt(|mu - mu_s|)`` in units of ``d`` (inf at ``mu_s``)."""
    dm = np.abs(np.asarray(mu, dtype=float) - friction_of(law).mu_static)
    with np.errstate(divide="ignore"):
        return A / np.sqrt(dm)


def xi_derivative(law, mu, A):
    """``d xi / d mu = -sign(mu - mu_s) A / (2 |mu - mu_s|^(3/2))``."""
    dm = np.asarray(mu, dtype=float) - friction_of(law).mu_static
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.sign(dm) * 0.5 * A / np.abs(dm) ** 1.5


def source(law, model: str, mu, P, g):
    """The right-hand side ``f`` of ``A^2 d^2 laplacian(g) = f`` and ``(f, df/dg, df/dmu, df/dP)``.

    ``model`` is ``"kamrin-henann"`` (``f = (mu_s - mu) g + c g^2``) or ``"kamrin-koval"``
    (``f = |mu - mu_s| (g - g_loc)``).
    """
    mu = np.asarray(mu, dtype=float)
    P = np.asarray(P, dtype=float)
    g = np.asarray(g, dtype=float)
    mu_s = friction_of(law).mu_static
    if model == "kamrin-henann":
        c = c_coef(law, mu, P)
        c_mu, c_P = c_coef_derivatives(law, mu, P)
        return ((mu_s - mu) * g + c * g * g, (mu_s - mu) + 2.0 * c * g, -g + c_mu * g * g, c_P * g * g)
    if model == "kamrin-koval":
        dm = mu - mu_s
        gl = g_loc(law, mu, P)
        gl_mu, gl_P = g_loc_derivatives(law, mu, P)
        a = np.abs(dm)
        return a * (g - gl), a, np.sign(dm) * (g - gl) - a * gl_mu, -a * gl_P
    raise ConfigError(f"nonlocal.model = {show(model)} is not allowed; choose one of "
                      + ", ".join(repr(m) for m in NONLOCAL_MODELS))


def resolve_nonlocal(case_table: dict | None, law_nonlocal: Nonlocal | None, source: str = "case"):
    """The nonlocal table of a solve: each key of the case ``[nonlocal]`` over LAW.json's ``nonlocal``.

    Returns ``(Nonlocal, origin)`` with ``origin[key]`` one of ``"case"``, ``"LAW.json"``, ``"default"``.
    Refuses, in one line naming ``nonlocal.A``, a solve with no ``A`` in either place.
    """
    case_nl = Nonlocal.from_table(case_table, source)
    merged, origin = {}, {}
    law_keys = ()
    if law_nonlocal is not None:  # a table made in code gives every key that differs from its default
        law_keys = law_nonlocal.given or tuple(f.name for f in dataclasses.fields(Nonlocal)
                                               if getattr(law_nonlocal, f.name) != f.default)
    for name in (f.name for f in dataclasses.fields(Nonlocal)):
        if name in case_nl.given:
            merged[name], origin[name] = getattr(case_nl, name), "case"
        elif name in law_keys:
            merged[name], origin[name] = getattr(law_nonlocal, name), "LAW.json"
        else:
            origin[name] = "default"
    if merged.get("wall") == "zero-flux" and origin.get("wall_fluidity") == "LAW.json" and origin["wall"] == "case":
        merged.pop("wall_fluidity")  # the law's wall fluidity belongs to its own wall condition
        origin["wall_fluidity"] = "default"
    if merged.get("A") is None:
        raise ConfigError(f"{source}: nonlocal.A is missing: a nonlocal solve needs the amplitude A, from the "
                          "case [nonlocal] table, --set nonlocal.A=..., or the law's LAW.json \"nonlocal\" block "
                          "(granrheo fit ... --nonlocal)")
    return Nonlocal(**merged)._with_given(merged), origin
