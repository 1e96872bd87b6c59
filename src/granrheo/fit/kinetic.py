"""Dense kinetic theory of steady simple shear of smooth inelastic disks (the collisional end of mu(I), nu(I)).

Enskog theory of identical smooth disks of diameter ``d``, material density ``rho_p`` (mass per area) and
normal restitution ``e``, with a Maxwellian velocity distribution of variance ``theta`` per component
(granular temperature) and the contact value ``chi(nu)`` of the pair correlation (the 2D form of
Jenkins & Richman, Phys. Fluids 28, 3485, 1985; Gass, J. Chem. Phys. 54, 1898, 1971 for the elastic
viscosity). In homogeneous steady shear at rate ``gamma_dot``:

* pressure ``P = rho_p nu theta (1 + (1 + e) nu chi)`` (for e = 1 the hard-disk equation of state
  ``P / (n m theta) = 1 + 2 nu chi``);
* shear stress ``S = eta gamma_dot`` with the dense-limit Enskog viscosity
  ``eta = (1 + e) / (2 sqrt(pi)) (1 + pi/8) rho_p d nu^2 chi sqrt(theta)``: the collisional transfer of
  momentum across the contact in the Maxwellian state (the ``(1 + e)/(2 sqrt pi)`` term, exact) times
  ``1 + pi/8``, the ratio of the full dense Enskog viscosity of elastic disks,
  ``eta_0 (1 + 8/pi) nu^2 chi`` with ``eta_0 = sqrt(m theta / pi) / (2 d)``, to that term; the kinetic
  (streaming) viscosity, of relative order ``1 / (nu chi)``, is left out;
* collisional dissipation ``Gamma = (4 / sqrt(pi)) (1 - e^2) rho_p nu^2 chi theta^(3/2) / d`` (the
  collision rate ``n^2 chi d sqrt(pi theta)`` per area times the mean loss ``(1 - e^2) m (g.k)^2 / 4``).

The energy balance ``eta gamma_dot^2 = Gamma`` fixes ``theta = (1 + pi/8) (gamma_dot d)^2 / (8 (1 - e))``
whatever ``nu``, so that

* ``mu = S / P = mu_dense(e) (1 + e) nu chi / (1 + (1 + e) nu chi)``, with
  ``mu_dense(e) = sqrt(2 (1 + pi/8) (1 - e) / pi)`` (0.89 at e = 0.1, 0.30 at e = 0.9), reached as
  ``nu chi`` grows;
* ``I = gamma_dot sqrt(m / P) = sqrt(8 (1 - e) m / ((1 + pi/8) rho_p d^2 nu (1 + (1 + e) nu chi)))``,
  which falls to 0 as ``chi`` diverges at the jamming fraction;
* the velocity fluctuation ``dv / (gamma_dot d) = sqrt(2 theta) / (gamma_dot d)
  = sqrt((1 + pi/8) / (4 (1 - e)))`` (both components).

``chi`` is Torquato's 2D form (Phys. Rev. E 51, 3170, 1995): Henderson's
``(1 - 7 nu / 16) / (1 - nu)^2`` below the freezing fraction ``nu_f = 0.69``, and above it the same value
times ``(nu_c - nu_f) / (nu_c - nu)``, divergent at random close packing ``nu_c`` (default 0.84, the
jamming fraction of frictionless polydisperse disks, O'Hern et al., Phys. Rev. E 68, 011306, 2003). The
theory has no correlations beyond ``chi`` (molecular chaos) and no grain friction; it is the
collisional-end reference for frictionless grains, not a fit.
"""

from __future__ import annotations

import math

import numpy as np

NU_FREEZE = 0.69
NU_JAM = 0.84
VISCOSITY_FACTOR = 1.0 + math.pi / 8.0


def chi_contact(nu, nu_c: float = NU_JAM, nu_f: float = NU_FREEZE):
    """Contact value of the pair correlation of hard disks at solid fraction ``nu`` (Torquato's 2D form)."""
    nu = np.asarray(nu, dtype=float)
    if not 0.0 < nu_f < nu_c < 1.0:
        raise ValueError(f"chi_contact: need 0 < nu_f < nu_c < 1 (got nu_f = {nu_f:g}, nu_c = {nu_c:g})")
    if np.any((nu < 0.0) | (nu >= nu_c)):
        raise ValueError(f"chi_contact: solid fraction outside [0, nu_c = {nu_c:g})")
    henderson = (1.0 - 7.0 * nu / 16.0) / (1.0 - nu) ** 2
    at_f = (1.0 - 7.0 * nu_f / 16.0) / (1.0 - nu_f) ** 2
    dense = at_f * (nu_c - nu_f) / np.maximum(nu_c - nu, 1e-300)
    return np.where(nu <= nu_f, henderson, dense)


def _check_e(e: float):
    if not 0.0 <= e < 1.0:
        raise ValueError(f"restitution e = {e:g}: the steady shear of kinetic theory needs 0 <= e < 1")


def mu_dense(e: float) -> float:
    """S/P of the dense limit ``nu chi -> infinity``: ``sqrt(2 (1 + pi/8) (1 - e) / pi)``."""
    _check_e(e)
    return math.sqrt(2.0 * VISCOSITY_FACTOR * (1.0 - e) / math.pi)


def temperature(e: float, gamma_dot=1.0, d: float = 1.0):
    """Granular temperature (velocity variance per component) of steady shear, from ``eta gd^2 = Gamma``."""
    _check_e(e)
    return VISCOSITY_FACTOR * (np.asarray(gamma_dot, dtype=float) * d) ** 2 / (8.0 * (1.0 - e))


def stresses(nu, e: float, gamma_dot, theta, rho_p: float, d: float = 1.0, nu_c: float = NU_JAM):
    """(P, S, Gamma): pressure, shear stress and dissipation rate per area at ``nu``, ``gamma_dot``, ``theta``."""
    nu = np.asarray(nu, dtype=float)
    chi = chi_contact(nu, nu_c)
    P = rho_p * nu * theta * (1.0 + (1.0 + e) * nu * chi)
    eta = (1.0 + e) / (2.0 * math.sqrt(math.pi)) * VISCOSITY_FACTOR * rho_p * d * nu ** 2 * chi * np.sqrt(theta)
    Gamma = 4.0 / math.sqrt(math.pi) * (1.0 - e ** 2) * rho_p * nu ** 2 * chi * theta ** 1.5 / d
    return P, eta * gamma_dot, Gamma


def steady_shear(nu, e: float, rho_p: float, m: float = 1.0, d: float = 1.0, nu_c: float = NU_JAM) -> dict:
    """The steady-shear state at solid fraction ``nu``: ``{"nu", "I", "mu", "dv_over_gamma_dot_d"}``
    (arrays like ``nu``). ``I = gamma_dot sqrt(m / P)`` as everywhere in granrheo (MODEL.md)."""
    _check_e(e)
    nu = np.asarray(nu, dtype=float)
    th = temperature(e, 1.0, d)                       # theta / gamma_dot^2
    P, S, _ = stresses(nu, e, 1.0, th, rho_p, d, nu_c)  # per gamma_dot^2
    return {"nu": nu, "I": np.sqrt(m / P), "mu": S / P,
            "dv_over_gamma_dot_d": np.full_like(nu, math.sqrt(2.0 * th) / d)}


def curve(e: float, rho_p: float, m: float = 1.0, d: float = 1.0, nu_c: float = NU_JAM,
          nu_min: float = 0.5, n: int = 400) -> dict:
    """:func:`steady_shear` on ``n`` solid fractions from ``nu_min`` to just below ``nu_c`` (I decreasing)."""
    if not 0.0 < nu_min < nu_c:
        raise ValueError(f"curve: nu_min = {nu_min:g} must lie in (0, nu_c = {nu_c:g})")
    nu = np.linspace(nu_min, nu_c * (1.0 - 1e-4), n)
    return steady_shear(nu, e, rho_p, m, d, nu_c)
