"""The law as the solver sees it: the friction form plus regularisation (inverse, stress and its tangent, well-posedness)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granrheo.config import ConfigError
from granrheo.continuum.law import NoSteadyFlow, SolverLaw, load_solver_law
from granrheo.laws import Law, LinearDilatancy, LinearFriction, SaturatingFriction

SAT = Law(friction=SaturatingFriction(mu_s=0.25, mu_2=0.70, I_0=0.40),
          dilatancy=LinearDilatancy(nu_max=0.81, a=0.30), material={"grain_density": 1.2565})
LIN = Law(friction=LinearFriction(mu_min=0.25, b=0.9), material={"grain_density": 1.2565})



@settings(max_examples=60, deadline=None)
@given(st.floats(1e-6, 50.0))
def test_inverse_roundtrip_saturating(I):
    law = SolverLaw(SAT)
    assert law.I_of_mu(law.mu(I)) == pytest.approx(I, rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-6, 50.0))
def test_inverse_roundtrip_linear(I):
    law = SolverLaw(LIN)
    assert law.I_of_mu(law.mu(I)) == pytest.approx(I, rel=1e-9)


def test_no_steady_flow_above_mu2(ref_law):
    law = SolverLaw(ref_law)
    with pytest.raises(NoSteadyFlow, match="mu_2"):
        law.I_of_mu(0.70)
    with pytest.raises(ValueError):  # NoSteadyFlow is a ValueError (and a ConfigError)
        law.I_of_mu(np.array([0.3, 0.8]))
    assert law.I_of_mu(0.2) == 0.0  # below mu_s: rigid


def test_refuses_unknown_I_definition(ref_law):
    """A law the solver could be given has been checked when built: an unknown I_definition cannot reach it."""
    with pytest.raises(ConfigError, match="I_definition"):
        Law(friction=ref_law.friction, material={"grain_density": 1.2565}, I_definition="gamma_dot*d*sqrt(rho_s/P)")
    with pytest.raises(ConfigError, match="L.json: I_definition"):
        load_solver_law({"friction": ref_law.friction.to_dict(), "material": {"grain_density": 1.2565},
                         "I_definition": "gamma_dot*d*sqrt(rho_s/P)"}, source="L.json")


def test_law_without_grain_density_never_reaches_the_solver(ref_law):
    """``material.grain_density`` is required (laws.Law): no silent 4/pi, whichever way the law is made."""
    with pytest.raises(ConfigError, match=r"^material\.grain_density is missing"):
        SolverLaw(Law(friction=ref_law.friction))
    with pytest.raises(ConfigError, match=r"^L\.json: material\.grain_density is missing"):
        load_solver_law({"friction": ref_law.friction.to_dict()}, source="L.json")


def test_law_built_in_code_is_checked(ref_law):
    """A saturating law with mu_2 < mu_s, built in code, is refused before the solver sees it."""
    with pytest.raises(ConfigError, match=r"friction\.mu_2 = 0\.2 must exceed friction\.mu_s = 0\.25"):
        SolverLaw(Law(friction=SaturatingFriction(mu_s=0.25, mu_2=0.2, I_0=0.4), material={"grain_density": 1.0}))


@pytest.mark.parametrize("law", [SAT, LIN], ids=["saturating", "linear"])
def test_solver_law_without_regularisation_is_the_form(law):
    """Without partial regularisation, SolverLaw's mu, inverse, M and well-posedness are the friction form's."""
    sl = SolverLaw(law)
    I = np.geomspace(1e-6, 10.0, 30)
    np.testing.assert_array_equal(sl.mu(I), law.friction.mu(I))
    np.testing.assert_array_equal(sl.M(I), law.friction.M(I))
    np.testing.assert_array_equal(sl.wellposedness(I), law.friction.wellposedness(I))
    assert sl.well_posed_range() == law.friction.well_posed_range()
    mu = law.friction.mu(I)
    np.testing.assert_array_equal(sl.I_of_mu(mu), law.friction.I_of_mu(mu))
    assert (sl.mu_s, sl.mu_2) == (law.friction.mu_static, law.friction.mu_limit)


def test_partially_regularised_M_is_the_integral_of_mu(make_saturating):
    """``M`` with the Barker-Gray branch below ``I_1``: against adaptive quadrature of ``mu`` (rtol 1e-8)."""
    from scipy.integrate import quad

    law = SolverLaw(make_saturating(), partial_regularisation=True)
    for x in (0.3 * law.I_1, law.I_1, 3 * law.I_1, 2.0):
        pts = [law.I_1] if x > law.I_1 else None
        ref = quad(lambda t: float(law.mu(t)), 0.0, x, points=pts, epsabs=1e-15, epsrel=1e-12, limit=200)[0]
        assert float(law.M(x)) == pytest.approx(ref, rel=1e-8)


def test_tangent_and_potential_match_finite_differences(ref_law):
    law = SolverLaw(ref_law, delta=1e-3, P_floor=1e-6)
    gd = np.array([0.0, 1e-4, 2e-3, 0.05, 0.4, 3.0])
    P = np.array([1.0, 0.3, 2.0, 1e-4, 1.0, 0.02])
    h = 1e-7
    tau, dtau = law.shear_stress(gd, P)
    tp, _ = law.shear_stress(gd + h, P)
    tm, _ = law.shear_stress(gd - h, P)
    np.testing.assert_allclose(dtau, (tp - tm) / (2 * h), rtol=1e-5, atol=1e-9)
    phi = (law.dissipation_potential(gd + h, P) - law.dissipation_potential(gd - h, P)) / (2 * h)
    np.testing.assert_allclose(phi, tau, rtol=1e-6, atol=1e-9)
    # eta * gamma_dot is the stress; eta_derivatives consistent with eta
    np.testing.assert_allclose(law.eta(gd, P) * gd, tau, rtol=1e-12, atol=1e-15)
    g2 = gd**2
    eta, de_dg2, de_dP = law.eta_derivatives(g2, P)
    hg = 1e-6 * g2[1:]
    fd = (law.eta(np.sqrt(g2[1:] + hg), P[1:]) - law.eta(np.sqrt(g2[1:] - hg), P[1:])) / (2 * hg)
    np.testing.assert_allclose(fd, de_dg2[1:], rtol=1e-5)
    np.testing.assert_allclose((law.eta(gd, P + h) - law.eta(gd, P - h)) / (2 * h), de_dP, rtol=1e-5)


def test_regularised_stress_tends_to_mu_P(ref_law):
    law = SolverLaw(ref_law, delta=1e-12, P_floor=1e-12)
    gd, P = 0.3, 2.0
    tau, _ = law.shear_stress(gd, P)
    assert tau == pytest.approx(float(law.mu(gd / np.sqrt(P))) * P, rel=1e-12)
    # rigid response below yield: shear rate of order delta
    law2 = SolverLaw(ref_law, delta=1e-6)
    tau_small, _ = law2.shear_stress(1e-6, 1.0)
    assert tau_small < 0.25


def test_well_posed_range_reference_law(ref_law):
    """Barker et al. (2015): the saturating law is well posed for intermediate I only."""
    law = SolverLaw(ref_law)
    rng = law.well_posed_range()
    assert len(rng) == 1
    lo, hi = rng[0]
    assert 1e-3 < lo < 1e-2 and 1.0 < hi < 5.0
    assert law.wellposedness(lo * 0.5) > 0 and law.wellposedness(np.sqrt(lo * hi)) < 0 and law.wellposedness(2 * hi) > 0
    assert abs(law.wellposedness(lo)) < 1e-9 and abs(law.wellposedness(hi)) < 1e-9


def test_small_friction_range_is_ill_posed_everywhere(make_saturating):
    saturating = make_saturating
    law = SolverLaw(saturating(mu_s=0.25, mu_2=0.26))
    assert law.well_posed_range() == []


def test_partial_regularisation_low_I(make_saturating):
    """Barker & Gray (2017) branch: well posed down to tiny I, C1 join, creeps below mu(I_1)."""
    saturating = make_saturating
    law = SolverLaw(saturating(), partial_regularisation=True, alpha=1.9)
    raw = SolverLaw(saturating())
    I1 = law.I_1
    assert raw.well_posed_range()[0][0] < I1 < 0.05
    assert float(law.mu(I1 * (1 - 1e-9))) == pytest.approx(float(law.mu(I1 * (1 + 1e-9))), rel=1e-7)
    assert float(law.dmu_dI(I1 * (1 - 1e-9))) == pytest.approx(float(law.dmu_dI(I1 * (1 + 1e-9))), rel=1e-5)
    lo, hi = law.well_posed_range(I_min=1e-9)[0]
    assert lo == pytest.approx(1e-9) and hi == pytest.approx(raw.well_posed_range()[0][1], rel=1e-6)
    for I in (1e-8, 1e-5, 1e-3):
        assert law.I_of_mu(law.mu(I)) == pytest.approx(I, rel=1e-8)
