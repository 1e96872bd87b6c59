"""The pointwise nonlocal-fluidity model on the calibrated law (granrheo.continuum.fluidity).

Derivatives are checked against central differences with step ``h = 1e-6`` (relative to the
variable): the truncation error is ``O(h^2) ~ 1e-12`` and the round-off ``~ 1e-16 / h = 1e-10``
relative, so a relative tolerance of 1e-7 is three orders above both and far below any wrong
derivative (a missing term changes the result at order 1).
"""

import math

import numpy as np
import pytest
from conftest import linear, saturating

from granrheo.config import ConfigError
from granrheo.continuum import fluidity as fl
from granrheo.continuum.fluidity import resolve_nonlocal
from granrheo.laws import NONLOCAL_MODELS, Nonlocal

LAWS = {"linear": linear(mu_min=0.26, b=0.8), "saturating": saturating(mu_s=0.26, mu_2=0.68, I_0=0.35)}
RTOL_FD = 1e-7


def _fd(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def _mu_grid(law, above=True):
    mu_s = law.friction.mu_static
    top = min(law.friction.mu_limit, 1.2) - 0.02
    return np.linspace(mu_s + 0.01, top, 23) if above else np.linspace(0.05, mu_s - 0.01, 11)


@pytest.mark.parametrize("name", LAWS)
def test_g_loc_is_the_inverse_law_over_mu(name):
    """g_loc mu / sqrt(P) is I(mu): mu(I) of the law gives back mu (to 1e-13, round-off); 0 below mu_s."""
    law = LAWS[name]
    mu = _mu_grid(law)
    P = np.linspace(0.2, 3.0, mu.size)
    I = fl.g_loc(law, mu, P) * mu / np.sqrt(P)
    assert np.all(I > 0)
    np.testing.assert_allclose(law.friction.mu(I), mu, rtol=1e-13)
    below = _mu_grid(law, above=False)
    assert np.all(fl.g_loc(law, below, 1.0) == 0.0)


@pytest.mark.parametrize("name", LAWS)
def test_derivatives_match_finite_differences(name):
    law = LAWS[name]
    mu = _mu_grid(law)
    P = np.linspace(0.3, 2.5, mu.size)
    h_mu, h_P = 1e-6 * mu, 1e-6 * P
    gl_mu, gl_P = fl.g_loc_derivatives(law, mu, P)
    np.testing.assert_allclose(gl_mu, _fd(lambda m: fl.g_loc(law, m, P), mu, h_mu), rtol=RTOL_FD)
    np.testing.assert_allclose(gl_P, _fd(lambda p: fl.g_loc(law, mu, p), P, h_P), rtol=RTOL_FD)
    mu_all = np.concatenate([_mu_grid(law, above=False), mu])
    P_all = np.linspace(0.3, 2.5, mu_all.size)
    c_mu, c_P = fl.c_coef_derivatives(law, mu_all, P_all)
    np.testing.assert_allclose(c_mu, _fd(lambda m: fl.c_coef(law, m, P_all), mu_all, 1e-6 * mu_all),
                               rtol=RTOL_FD, atol=1e-12)
    np.testing.assert_allclose(c_P, _fd(lambda p: fl.c_coef(law, mu_all, p), P_all, 1e-6 * P_all), rtol=RTOL_FD)
    for A in (0.3, 1.1):
        np.testing.assert_allclose(fl.xi_derivative(law, mu_all, A),
                                   _fd(lambda m: fl.xi(law, m, A), mu_all, 1e-6 * mu_all), rtol=RTOL_FD)


@pytest.mark.parametrize("model", NONLOCAL_MODELS)
@pytest.mark.parametrize("name", LAWS)
def test_source_derivatives_match_finite_differences(name, model):
    """The Newton tangent of the fluidity equation: df/dg, df/dmu, df/dP of ``source`` (mu on both sides of
    mu_s for Kamrin-Henann; above it for Kamrin-Koval, whose g_loc has a kink at mu_s)."""
    law = LAWS[name]
    mu = _mu_grid(law) if model == "kamrin-koval" else np.concatenate([_mu_grid(law, False), _mu_grid(law)])
    P = np.linspace(0.3, 2.5, mu.size)
    g = np.linspace(0.05, 0.9, mu.size)
    f, f_g, f_mu, f_P = fl.source(law, model, mu, P, g)
    scale = np.abs(f) + np.abs(g)  # f crosses zero: compare at the scale of its terms
    for d, var, x in ((f_g, "g", g), (f_mu, "mu", mu), (f_P, "P", P)):
        h = 1e-6 * x

        def f_of(v, var=var):
            args = {"mu": mu, "P": P, "g": g} | {var: v}
            return fl.source(law, model, args["mu"], args["P"], args["g"])[0]

        np.testing.assert_allclose(d * x / scale, _fd(f_of, x, h) * x / scale, rtol=0, atol=RTOL_FD, err_msg=var)


@pytest.mark.parametrize("name", LAWS)
def test_homogeneous_roots_and_the_kamrin_koval_limit(name):
    """Kamrin-Henann has the roots g = 0 and g = g_loc (the local law), and near g_loc it is the
    Kamrin-Koval form: equal value (0) and equal slope df/dg = mu - mu_s; the difference of the two is
    second order, (mu - mu_s) (g - g_loc)^2 / g_loc, checked to round-off."""
    law = LAWS[name]
    mu = _mu_grid(law)
    P = np.linspace(0.3, 2.5, mu.size)
    gl = fl.g_loc(law, mu, P)
    for model in NONLOCAL_MODELS:
        f, f_g, _, _ = fl.source(law, model, mu, P, gl)
        np.testing.assert_allclose(f, 0.0, atol=1e-14)
        np.testing.assert_allclose(f_g, mu - law.friction.mu_static, rtol=1e-12)
    assert np.all(fl.source(law, "kamrin-henann", mu, P, 0.0 * mu)[0] == 0)
    for eps in (1e-2, 1e-3):
        g = gl * (1 + eps)
        kh = fl.source(law, "kamrin-henann", mu, P, g)[0]
        kk = fl.source(law, "kamrin-koval", mu, P, g)[0]
        np.testing.assert_allclose(kh - kk, (mu - law.friction.mu_static) * (g - gl) ** 2 / gl, rtol=1e-8)


@pytest.mark.parametrize("name", LAWS)
def test_c_is_smooth_through_mu_s(name):
    """c = (mu - mu_s) / g_loc above mu_s (from the law's own inverse), continued through mu_s with its
    value and slope continuous: at mu_s it is mu_s mu'(0) / sqrt(P), and one-sided differences of c on
    either side of mu_s agree with dc/dmu there (to the O(h) of one-sided differences, h = 1e-5)."""
    law = LAWS[name]
    fr = law.friction
    mu_s = fr.mu_static
    mu = _mu_grid(law)
    P = 1.7
    np.testing.assert_allclose(fl.c_coef(law, mu, P), (mu - mu_s) / fl.g_loc(law, mu, P), rtol=1e-12)
    assert math.isclose(float(fl.c_coef(law, mu_s, P)), mu_s * float(fr.dmu_dI(0.0)) / math.sqrt(P), rel_tol=1e-14)
    h = 1e-5
    c0 = float(fl.c_coef(law, mu_s, P))
    right = (float(fl.c_coef(law, mu_s + h, P)) - c0) / h
    left = (c0 - float(fl.c_coef(law, mu_s - h, P))) / h
    slope = float(fl.c_coef_derivatives(law, mu_s, P)[0])
    assert abs(right - slope) < 1e-4 * abs(slope) + 1e-9 and abs(left - slope) < 1e-4 * abs(slope) + 1e-9
    assert np.all(fl.c_coef(law, _mu_grid(law, above=False), P) > 0)


def test_xi_is_the_cooperativity_length():
    law = LAWS["saturating"]
    assert float(fl.xi(law, 0.26 + 0.04, 0.6)) == pytest.approx(0.6 / 0.2, rel=1e-14)
    assert float(fl.xi(law, 0.26 - 0.01, 0.5)) == pytest.approx(5.0, rel=1e-12)
    assert math.isinf(float(fl.xi(law, 0.26, 0.5)))


def test_nonlocal_table_keys_are_checked():
    nl = Nonlocal.from_table({"model": "kamrin-koval", "A": 0.7, "wall": "fluidity"}, "c.toml")
    assert (nl.model, nl.A, nl.wall_value, nl.surface) == ("kamrin-koval", 0.7, 0.0, "zero-flux")
    assert set(nl.given) == {"model", "A", "wall"}
    assert Nonlocal.from_table({"A": 0.5}).wall_value is None
    bad = [({"A": -0.1}, "nonlocal.A"), ({"A": "big"}, "nonlocal.A"), ({"A": math.inf}, "nonlocal.A"),
           ({"model": "kamrin"}, "nonlocal.model"), ({"wall": "noslip"}, "nonlocal.wall"),
           ({"surface": "fluidity"}, "nonlocal.surface"), ({"Amp": 1.0}, "nonlocal.Amp"),
           ({"wall_fluidity": -1.0}, "nonlocal.wall_fluidity"), ({"A_err": -0.2}, "nonlocal.A_err"),
           ({"fitted_on": "run1"}, "nonlocal.fitted_on"), ([1, 2], "nonlocal")]
    for table, key in bad:
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as exc:
            Nonlocal.from_table(table, "c.toml")
        assert "\n" not in str(exc.value) and str(exc.value).startswith("c.toml: ")
    with pytest.raises(ConfigError, match=r"did you mean nonlocal\.A\?"):
        Nonlocal.from_table({"a": 1.0})


def test_resolve_takes_case_keys_over_the_law_block_and_refuses_no_A():
    law_nl = Nonlocal.from_table({"model": "kamrin-henann", "A": 0.62, "A_err": 0.05, "wall": "zero-flux",
                                  "wall_fluidity": None, "surface": "zero-flux", "fitted_on": ["runs/a"],
                                  "source": "granrheo fit x --nonlocal"}, "LAW.json")
    nl, origin = resolve_nonlocal({"A": 0.7}, law_nl)
    assert nl.A == 0.7 and origin["A"] == "case"
    assert nl.A_err == 0.05 and origin["A_err"] == "LAW.json" and nl.fitted_on == ("runs/a",)
    assert origin["wall_fluidity"] == "default" and nl.wall_value is None
    nl, origin = resolve_nonlocal(None, law_nl)
    assert nl.A == 0.62 and origin["A"] == "LAW.json"
    nl, _ = resolve_nonlocal(None, Nonlocal(A=0.4))  # a law block made in code
    assert nl.A == 0.4
    no_A = Nonlocal.from_table({"wall": "fluidity"})
    for case, law_block in (({"wall": "fluidity"}, None), (None, None), ({}, no_A)):
        with pytest.raises(ConfigError, match=r"nonlocal\.A is missing") as exc:
            resolve_nonlocal(case, law_block)
        assert "\n" not in str(exc.value)
    assert Nonlocal.from_table(law_nl.to_dict(), "again") == law_nl  # to_dict round-trips
