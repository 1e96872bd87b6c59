"""granrheo.fit.kinetic: the dense kinetic theory of sheared disks against independent results.

The collision integrals are checked by Monte Carlo over the Maxwellian pair distribution (2D, variance
``theta`` per component of each grain's velocity): the tolerances are 5 Monte Carlo standard errors
of the sampled mean (computed in the test), so a wrong prefactor (e.g. 3D's 12/sqrt(pi) for 4/sqrt(pi))
fails by far.
"""

import math

import numpy as np
import pytest

from granrheo.fit import kinetic


def test_pressure_is_the_henderson_equation_of_state_for_elastic_disks():
    """e = 1: P / (n m theta) = 1 + 2 nu chi must equal Henderson's (1 + nu^2/8) / (1 - nu)^2 below freezing."""
    nu = np.linspace(0.05, 0.69, 30)
    P, _, _ = kinetic.stresses(nu, 1.0, 1.0, 1.0, rho_p=1.0)
    assert np.allclose(P / nu, (1 + nu ** 2 / 8) / (1 - nu) ** 2, rtol=1e-12)


def test_chi_is_continuous_at_freezing_and_diverges_at_jamming():
    nf = kinetic.NU_FREEZE
    assert kinetic.chi_contact(nf - 1e-9) == pytest.approx(kinetic.chi_contact(nf + 1e-9), rel=1e-6)
    c = kinetic.chi_contact(np.array([0.8, 0.83, 0.839]))
    assert np.all(np.diff(c) > 0) and c[-1] > 100 * kinetic.chi_contact(0.5)
    with pytest.raises(ValueError, match="nu_c"):
        kinetic.chi_contact(0.85)


@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
def test_steady_temperature_closes_the_energy_balance(e):
    """At theta = temperature(e, gd), the shear work S gd equals the collisional dissipation Gamma."""
    nu = np.array([0.5, 0.7, 0.8])
    gd = 0.3
    th = kinetic.temperature(e, gd)
    _, S, Gamma = kinetic.stresses(nu, e, gd, th, rho_p=1.27)
    assert np.allclose(S * gd, Gamma, rtol=1e-12)


def _pairs(theta, n, rng):
    """Relative velocities g of Maxwellian pairs and unit normals k (uniform on the circle)."""
    g = rng.normal(0.0, math.sqrt(2 * theta), size=(n, 2))
    a = rng.uniform(0.0, 2 * math.pi, n)
    return g, np.stack([np.cos(a), np.sin(a)], axis=1)


def test_dissipation_prefactor_by_monte_carlo():
    """Gamma = (1/2) n^2 chi d * 2 pi * <(g.k)^3 Theta(g.k)> (1 - e^2) m / 4 over the pair distribution."""
    rng = np.random.default_rng(3)
    theta, e, d, nu = 0.7, 0.3, 1.0, 0.6
    chi = float(kinetic.chi_contact(nu))
    m = math.pi * d ** 2 / 4          # rho_p = 1
    n = nu / m
    g, k = _pairs(theta, 400_000, rng)
    gk = np.einsum("ij,ij->i", g, k)
    x = np.where(gk > 0, gk ** 3, 0.0)
    factor = 0.5 * n ** 2 * chi * d * 2 * math.pi * (1 - e ** 2) * m / 4
    mc, err = factor * x.mean(), factor * x.std() / math.sqrt(x.size)
    _, _, theory = kinetic.stresses(nu, e, 0.0, theta, rho_p=1.0, d=d)
    assert abs(mc - theory) < 5 * err


def test_collisional_shear_viscosity_by_monte_carlo():
    """Momentum flux across contacts in a mean shear u = gd y x: the Maxwellian collisional part of S is
    eta gd / (1 + pi/8) (the factor 1 + pi/8 is the Chapman-Enskog correction, not sampled here)."""
    rng = np.random.default_rng(5)
    # gd d / sqrt(theta) = 0.2: the next order of the flux in gd (third) is below 0.1 % of the linear one
    theta, e, d, nu, gd = 1.0, 0.4, 1.0, 0.7, 0.2
    chi = float(kinetic.chi_contact(nu))
    m = math.pi * d ** 2 / 4
    n = nu / m
    g, k = _pairs(theta, 2_000_000, rng)
    # partner at x + d k: the relative velocity gains - d (k . grad) u = - d gd k_y x
    gk = np.einsum("ij,ij->i", g, k) - d * gd * k[:, 0] * k[:, 1]
    impulse = np.where(gk > 0, (1 + e) * m / 2 * gk ** 2, 0.0)
    # Sigma_xy = (1/2) n^2 chi d^2 * 2 pi <impulse k_x k_y>; S = -Sigma_xy
    x = -impulse * k[:, 0] * k[:, 1]
    factor = 0.5 * n ** 2 * chi * d ** 2 * 2 * math.pi
    mc, err = factor * x.mean(), factor * x.std() / math.sqrt(x.size)
    _, S, _ = kinetic.stresses(nu, e, gd, theta, rho_p=1.0, d=d)
    assert abs(mc - S / kinetic.VISCOSITY_FACTOR) < 5 * err


@pytest.mark.parametrize("e", [0.1, 0.9])
def test_curve_goes_dense_towards_jamming(e):
    """Along nu, I falls to 0 at nu_c and mu rises to mu_dense(e); more elastic grains have less friction."""
    c = kinetic.curve(e, rho_p=1.27)
    assert np.all(np.diff(c["I"]) < 0) and c["I"][-1] < 0.05
    assert np.all(np.diff(c["mu"]) > 0)
    assert c["mu"][-1] == pytest.approx(kinetic.mu_dense(e), rel=0.01)
    assert kinetic.mu_dense(0.9) < kinetic.mu_dense(0.1)


def test_bad_restitution_is_refused():
    with pytest.raises(ValueError, match="restitution"):
        kinetic.steady_shear(0.7, 1.0, rho_p=1.27)
