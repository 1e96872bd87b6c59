"""The law forms of granrheo.laws: their formulas, their inverses and integrals, and the checks they make when built."""

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from granrheo.config import ConfigError, describe
from granrheo.laws import (Bagnold, Law, LinearDilatancy, LinearFriction, Nonlocal, SaturatingFriction,
                           law_from_dict, wellposedness_Q)

RHO = {"grain_density": 1.2565}
FRICTIONS = [LinearFriction(mu_min=0.25, b=0.9), SaturatingFriction(mu_s=0.25, mu_2=0.70, I_0=0.40)]
VALID = {LinearFriction: dict(mu_min=0.25, b=0.9), SaturatingFriction: dict(mu_s=0.25, mu_2=0.70, I_0=0.40),
         LinearDilatancy: dict(nu_max=0.81, a=0.30), Bagnold: dict(nu_max=0.81, a=0.30, mu_min=0.25, b=0.9)}
I = np.geomspace(1e-5, 20.0, 40)


def one_line(exc) -> str:
    msg = str(exc)
    assert "\n" not in msg and msg
    return msg


@pytest.mark.parametrize("fr", FRICTIONS, ids=lambda f: f.form)
def test_inverse_and_derivative(fr):
    """``I_of_mu(mu(I)) = I`` to rounding; ``dmu_dI`` equals the central difference.

    Step ``h = 1e-4 (I + 0.01)``: truncation ``(h / (I + I_0))^2 < 1e-8`` and rounding ``1e-16 / h < 1e-9``.
    """
    np.testing.assert_allclose(fr.I_of_mu(fr.mu(I)), I, rtol=1e-9)
    h = 1e-4 * (I + 0.01)
    np.testing.assert_allclose(fr.dmu_dI(I), (fr.mu(I + h) - fr.mu(I - h)) / (2 * h), rtol=1e-7)
    assert fr.I_of_mu(fr.mu_static - 0.1) == 0.0  # below the static friction: no flow
    assert fr.mu(0.0) == fr.mu_static


def test_saturating_inverse_has_no_flow_at_or_above_mu_2():
    fr = FRICTIONS[1]
    assert np.all(np.isinf(fr.I_of_mu([0.70, 0.9]))) and fr.mu_limit == 0.70
    assert math.isinf(FRICTIONS[0].mu_limit)


@pytest.mark.parametrize("fr", FRICTIONS, ids=lambda f: f.form)
def test_integral_M_is_the_integral_of_mu(fr):
    """``M(I) = int_0^I mu``: against adaptive quadrature (relative tolerance 1e-12)."""
    assert fr.M(0.0) == 0.0
    for x in (1e-4, 0.03, 0.7, 15.0):
        assert float(fr.M(x)) == pytest.approx(quad(lambda t: float(fr.mu(t)), 0.0, x, epsrel=1e-13)[0], rel=1e-10)


@pytest.mark.parametrize("fr", FRICTIONS, ids=lambda f: f.form)
def test_int_I_dmu_is_an_antiderivative_of_the_inverse(fr):
    """``int_I_dmu(b) - int_I_dmu(a) = int_a^b I(mu) dmu`` on the flowing range (adaptive quadrature, rtol 1e-10)."""
    top = min(fr.mu_limit, 1.5)
    for lo, hi in ((fr.mu_static, fr.mu_static + 0.01), (fr.mu_static + 0.05, top - 0.02), (0.3, top - 1e-6)):
        ref = quad(lambda t: float(fr.I_of_mu(t)), lo, hi, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
        assert float(fr.int_I_dmu(hi) - fr.int_I_dmu(lo)) == pytest.approx(ref, rel=1e-10)


def test_well_posed_range_of_the_saturating_form():
    """Barker et al. (2015): Q < 0 on one interval of intermediate I, Q = 0 at its ends (Brent, xtol 1e-15)."""
    fr = FRICTIONS[1]
    ((lo, hi),) = fr.well_posed_range()
    assert 1e-3 < lo < 1e-2 and 1.0 < hi < 5.0
    assert abs(fr.wellposedness(lo)) < 1e-9 and abs(fr.wellposedness(hi)) < 1e-9
    assert fr.wellposedness(0.5 * lo) > 0 > fr.wellposedness(math.sqrt(lo * hi)) and fr.wellposedness(2 * hi) > 0
    mu = fr.mu(0.1)
    assert fr.wellposedness(0.1) == pytest.approx(float(wellposedness_Q(mu, 0.1 * fr.dmu_dI(0.1) / mu)), rel=1e-14)
    # a narrow friction range is ill posed everywhere
    assert SaturatingFriction(mu_s=0.25, mu_2=0.26, I_0=0.4).well_posed_range() == []


def test_dilatancy_form():
    dil = LinearDilatancy(nu_max=0.81, a=0.30)
    np.testing.assert_allclose(dil.I_of_nu(dil.nu(I)), I, rtol=1e-9)
    np.testing.assert_array_equal(dil.dnu_dI(I), -0.30)


def test_bagnold_only_for_the_linear_pair():
    dil = LinearDilatancy(nu_max=0.81, a=0.30)
    bag = Law(friction=FRICTIONS[0], dilatancy=dil, material=RHO).bagnold
    assert bag == Bagnold(0.81, 0.30, 0.25, 0.9)
    assert bag.nu_star == pytest.approx(0.81 + 0.30 * 0.25 / 0.9)
    # mu_eff(nu(I)) is the linear friction law
    np.testing.assert_allclose(bag.mu_eff_nu(dil.nu(I)), FRICTIONS[0].mu(I), rtol=1e-12)
    assert Law(friction=FRICTIONS[1], dilatancy=dil, material=RHO).bagnold is None
    assert Law(friction=FRICTIONS[0], material=RHO).bagnold is None


def _bad_values(f: dataclasses.Field):
    """Values outside the param range of ``f`` (from its metadata), and non-numbers."""
    m = f.metadata
    out = [float("nan"), "0.3", True, None] if not f.name.endswith("_err") else [-0.1, "x", math.inf]
    if m.get("lo") is not None and not f.name.endswith("_err"):
        out.append(m["lo"] - 0.5)
        if m.get("lo_open"):
            out.append(m["lo"])
    if m.get("hi") is not None:
        out.append(m["hi"] + 0.5)
    return out


CASES = [(cls, f, v) for cls in VALID for f in dataclasses.fields(cls) if f.name != "I_range"
         for v in _bad_values(f)]


@pytest.mark.parametrize("cls,f,value", CASES, ids=lambda x: getattr(x, "__name__", getattr(x, "name", repr(x))))
def test_every_parameter_is_checked_against_its_range(cls, f, value):
    """Built in code or read from LAW.json, a value outside the param range is one line naming the key."""
    key = f"{cls.role}.{f.name}"
    with pytest.raises(ConfigError) as info:
        cls(**{**VALID[cls], f.name: value})
    assert key in one_line(info.value)
    if cls in (LinearFriction, SaturatingFriction, LinearDilatancy):
        section = {"form": cls.form, **VALID[cls], f.name: value}
        d = {"friction": section} if cls.role == "friction" else {"friction": VALID_LIN, "dilatancy": section}
        with pytest.raises(ConfigError) as info:
            law_from_dict({**d, "material": RHO}, source="L.json")
        assert one_line(info.value).startswith(f"L.json: {key}")


VALID_LIN = {"form": "linear", "mu_min": 0.25, "b": 0.9}


def test_range_messages_state_the_range():
    with pytest.raises(ConfigError, match=r"friction\.I_0 = -1 must be > 0 \(the width of the rise of mu\(I\)\)"):
        SaturatingFriction(mu_s=0.25, mu_2=0.7, I_0=-1)
    with pytest.raises(ConfigError, match=r"dilatancy\.nu_max = 1\.2 must be in \(0, 1\]"):
        LinearDilatancy(nu_max=1.2, a=0.3)
    with pytest.raises(ConfigError, match=r"friction\.mu_2 = 0\.2 must exceed friction\.mu_s = 0\.25"):
        SaturatingFriction(mu_s=0.25, mu_2=0.2, I_0=0.4)
    with pytest.raises(ConfigError, match=r"friction\.I_range = \[0\.3, 0\.1\] must satisfy"):
        LinearFriction(mu_min=0.25, b=0.9, I_range=(0.3, 0.1))


def test_parameters_are_documented_through_config_param():
    rows = {key: doc for key, _, _, doc in describe(SaturatingFriction)}
    assert set(rows) == {"mu_s", "mu_2", "I_0", "mu_s_err", "mu_2_err", "I_0_err", "I_range"}
    assert rows["I_0"].startswith("the width of the rise of mu(I) (0.0, inf")
    assert rows["mu_s_err"].startswith("standard error of mu_s (null when not estimated) [0.0, inf")


def test_errors_and_ranges_as_written_in_law_json():
    """``null`` standard errors are NaN (not estimated); ``null`` ends of I_range are 0 and inf."""
    law = law_from_dict({"friction": {**VALID_LIN, "b_err": None, "I_range": [None, 0.3]}, "material": RHO})
    assert math.isnan(law.friction.b_err) and law.friction.I_range == (0.0, 0.3)
    again = law_from_dict(json.loads(json.dumps(law.to_dict())))
    assert again.friction.I_range == (0.0, 0.3) and math.isnan(again.friction.b_err)
    assert again.to_dict()["friction"] == {"form": "linear", "mu_min": 0.25, "b": 0.9, "mu_min_err": 0.0,
                                           "b_err": again.friction.b_err, "I_range": [0.0, 0.3]}


def test_grain_density_is_required_once_everywhere():
    """A law records the grain density it was calibrated with: missing, it is refused when read or built."""
    with pytest.raises(ConfigError) as info:
        law_from_dict({"friction": VALID_LIN}, source="L.json")
    assert one_line(info.value).startswith("L.json: material.grain_density is missing")
    with pytest.raises(ConfigError, match=r"^material\.grain_density is missing"):
        Law(friction=FRICTIONS[0])
    for bad in (0.0, -1.0, "heavy", float("nan"), None):
        with pytest.raises(ConfigError, match=r"material\.grain_density = .* must be a finite number > 0"):
            Law(friction=FRICTIONS[0], material={"grain_density": bad})
    with pytest.raises(ConfigError, match=r"^material must be an object"):
        Law(friction=FRICTIONS[0], material=[1.2565])
    assert Law(friction=FRICTIONS[0], material={"grain_density": 1.3}).grain_density == 1.3


def test_I_definition_checked_when_built():
    with pytest.raises(ConfigError, match=r"^L\.json: I_definition = 'gamma_dot\*d\*sqrt\(rho_s/P\)' is not known"):
        law_from_dict({"friction": VALID_LIN, "material": RHO, "I_definition": "gamma_dot*d*sqrt(rho_s/P)"},
                      source="L.json")
    with pytest.raises(ConfigError, match="I_definition"):
        Law(friction=FRICTIONS[0], material=RHO, I_definition="gamma_dot*d*sqrt(rho_s/P)")


def test_law_refuses_what_is_not_a_law_form():
    with pytest.raises(ConfigError, match="^friction must be a friction law"):
        Law(friction=LinearDilatancy(nu_max=0.8, a=0.3), material=RHO)
    with pytest.raises(ConfigError, match="^dilatancy must be a dilatancy law"):
        Law(friction=FRICTIONS[0], dilatancy=FRICTIONS[1], material=RHO)


NONLOCAL_BLOCK = {"model": "kamrin-henann", "A": 0.62, "A_err": 0.05, "wall": "zero-flux", "wall_fluidity": None,
                  "surface": "zero-flux", "fitted_on": ["runs/incline_12"], "source": "granrheo fit runs --nonlocal"}


def test_law_json_nonlocal_block():
    """LAW.json's "nonlocal" block is read into ``Law.nonlocal`` (None when absent), checked key by key, and
    written back unchanged; a law without it reads and writes as before."""
    plain = law_from_dict({"friction": VALID_LIN, "material": RHO})
    assert getattr(plain, "nonlocal") is None and plain.nonlocal_ is None and "nonlocal" not in plain.to_dict()
    law = law_from_dict({"friction": VALID_LIN, "material": RHO, "nonlocal": NONLOCAL_BLOCK}, source="L.json")
    nl = getattr(law, "nonlocal")
    assert isinstance(nl, Nonlocal) and (nl.A, nl.A_err, nl.fitted_on) == (0.62, 0.05, ("runs/incline_12",))
    assert "nonlocal" not in law.extra
    assert law.to_dict()["nonlocal"] == NONLOCAL_BLOCK
    assert law_from_dict(json.loads(json.dumps(law.to_dict()))) == law
    for key, bad in (("A", -0.5), ("A", "0.6"), ("model", "kamrin"), ("wall", "rough"), ("A_err", -1.0),
                     ("surface", "fluidity"), ("wall_fluidity", -2.0), ("Amplitude", 1.0)):
        with pytest.raises(ConfigError) as info:
            law_from_dict({"friction": VALID_LIN, "material": RHO, "nonlocal": {**NONLOCAL_BLOCK, key: bad}},
                          source="L.json")
        assert one_line(info.value).startswith("L.json: ") and f"nonlocal.{key}" in str(info.value)
    with pytest.raises(ConfigError, match=r"^L\.json: nonlocal must be a table"):
        law_from_dict({"friction": VALID_LIN, "material": RHO, "nonlocal": 0.6}, source="L.json")
    with pytest.raises(ConfigError, match="^nonlocal must be a nonlocal-fluidity table"):
        Law(friction=FRICTIONS[0], material=RHO, nonlocal_={"A": 0.6})
