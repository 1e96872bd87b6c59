"""fit_sweep / calibrate on synthetic sweeps: laws, exclusions, Bagnold consistency, LAW.json round trip."""

import copy
import json

import numpy as np
import pytest
from fit_synth import SCENE, TRUE, make_summaries, write_sweep

from granrheo.config import ConfigError
from granrheo.fit import calibrate, fit_sweep, load_law
from granrheo.laws import LinearFriction, SaturatingFriction, law_from_dict
from granrheo.units import grain_density


@pytest.fixture(scope="module")
def summaries():
    s = make_summaries(seed=11)
    s[0]["intermittent"] = True
    s[1]["steady"] = False
    s.append({"I": 0.4, "failed": True, "error": "integration blew up", "run_dir": "I_0.4"})
    return s


def test_laws_recovered_and_exclusions_reported(summaries):
    r = fit_sweep(summaries)
    law = r.law
    assert isinstance(law.friction, SaturatingFriction)
    for name in ("mu_s", "mu_2", "I_0"):
        assert getattr(law.friction, name) == pytest.approx(TRUE[name], abs=4 * getattr(law.friction, name + "_err"))
    assert law.dilatancy.nu_max == pytest.approx(TRUE["nu_max"], abs=4 * law.dilatancy.nu_max_err)
    assert law.dilatancy.a == pytest.approx(TRUE["a"], abs=4 * law.dilatancy.a_err)
    # stored errors are the conservative ones
    assert law.dilatancy.a_err == pytest.approx(r.fits["dilatancy"].err("a", "conservative"))
    rep = law.extra["fit_report"]
    assert rep["errors_stored"] == "conservative"
    assert {e["reason"] for e in rep["points"]["excluded"]} == {"intermittent", "not steady"}
    assert rep["points"]["failed"][0]["run_dir"] == "I_0.4"
    assert len(rep["points"]["used"]) == len(summaries) - 3
    assert any("failed" in n for n in r.notes) and any("excluded" in n for n in r.notes)
    # the lowest-I point was excluded: the law ranges start above it
    assert law.dilatancy.I_range[0] > summaries[1]["I"]
    assert set(rep["fits"]) >= {"dilatancy", "friction_linear", "friction_saturating", "coordination",
                                "dv_over_gamma_dot_d", "dw_over_gamma_dot", "friction_linear_full_range"}
    fl = law.extra["fluctuations"]
    assert fl["dv_over_gamma_dot_d"]["alpha"] == pytest.approx(TRUE["alpha"], abs=4 * fl["dv_over_gamma_dot_d"]["alpha_err"])
    assert fl["dw_over_gamma_dot"]["beta"] == pytest.approx(TRUE["beta"], abs=4 * fl["dw_over_gamma_dot"]["beta_err"])
    co = law.extra["coordination"]
    assert co["gamma"] == pytest.approx(TRUE["gamma"], abs=4 * co["gamma_err"])
    assert rep["comparison"]["preferred"] == "saturating"
    assert law.material == {"grain_density": grain_density(0.2), "kappa": 1e4, "e": 0.1, "mu": 0.4,
                            "kt_over_kn": 0.5, "polydispersity": 0.2}


def test_include_unsteady(summaries):
    r = fit_sweep(summaries, include_unsteady=True)
    assert r.used.all()
    assert r.law.dilatancy.I_range[0] == summaries[0]["I"]
    assert all(e["included"] for e in r.law.extra["fit_report"]["points"]["excluded"])


@pytest.mark.parametrize("law,cls", [("linear", LinearFriction), ("saturating", SaturatingFriction),
                                     ("all", SaturatingFriction)])
def test_law_option_selects_the_friction_entry(summaries, law, cls):
    r = fit_sweep(summaries, law=law)
    d = r.law.to_dict()
    assert isinstance(r.law.friction, cls)
    assert d["dilatancy"]["form"] == "linear"
    if law == "linear":
        assert d["bagnold"]["form"] == "bagnold_linear" and "friction_linear" not in d
        assert r.comparison is None
    elif law == "saturating":
        assert "bagnold" not in d and "bagnold_linear" not in d and "friction_linear" not in d
    else:
        assert d["friction_linear"]["form"] == "linear" and "bagnold" not in d
        assert d["bagnold_linear"]["nu_star"] == pytest.approx(
            d["dilatancy"]["nu_max"] + d["dilatancy"]["a"] * d["friction_linear"]["mu_min"] / d["friction_linear"]["b"])
        assert d["bagnold_linear"]["nu_star_err"] > 0


def test_bagnold_forms_reproduce_the_fitted_laws(summaries):
    law = fit_sweep(summaries, law="linear").law
    bag = law.bagnold
    dil, fr = law.dilatancy, law.friction
    I = np.linspace(0.005, 0.1, 20)
    for P in (0.5, 1.0, 3.0):
        gd = I * np.sqrt(P)  # I = gamma_dot sqrt(m/P), m = 1
        nu = dil.nu(I)
        np.testing.assert_allclose(bag.pressure(nu, gd), P, rtol=1e-10)
        np.testing.assert_allclose(bag.shear_stress_P(P, gd) / P, fr.mu(I), rtol=1e-10)
        np.testing.assert_allclose(bag.shear_stress_nu(nu, gd) / bag.pressure(nu, gd), fr.mu(I), rtol=1e-10)
    np.testing.assert_allclose(bag.mu_eff_nu(dil.nu(I)), fr.mu(I), rtol=1e-10)
    np.testing.assert_allclose(dil.I_of_nu(dil.nu(I)), I, rtol=1e-10)
    # and on the data: P / gamma_dot^2 against a^2 / (nu_max - nu)^2 within the dense range
    pts = [p for p in summaries if not p.get("failed") and p.get("steady", True) and not p.get("intermittent")
           and p["I"] <= min(dil.I_range[1], fr.I_range[1]) and p["I"] >= 0.02]
    ratio = [bag.pressure(p["nu"], p["gamma_dot"]) / p["P"] for p in pts]
    assert np.median(ratio) == pytest.approx(1.0, rel=0.2)


@pytest.mark.parametrize("law", ["linear", "saturating", "all"])
def test_law_json_round_trip(tmp_path, summaries, law):
    write_sweep(tmp_path, summaries, with_fabric=False)
    out = calibrate(tmp_path, law=law, figures=False)
    assert out["path"] == tmp_path / "LAW.json"
    loaded = load_law(out["path"])
    r = out["result"]
    fits = r.fits
    assert loaded.dilatancy.nu_max == fits["dilatancy"]["nu_max"]
    assert loaded.dilatancy.a == fits["dilatancy"]["a"]
    assert loaded.dilatancy.a_err == fits["dilatancy"].err("a")
    assert loaded.dilatancy.I_range == fits["dilatancy"].I_range
    key = "friction_linear" if law == "linear" else "friction_saturating"
    for name in fits[key].names:
        assert getattr(loaded.friction, name) == fits[key][name]
        assert getattr(loaded.friction, name + "_err") == fits[key].err(name)
    assert loaded.friction == r.law.friction and loaded.dilatancy == r.law.dilatancy
    assert loaded.material == r.law.material
    assert str(tmp_path.resolve()) in loaded.source and "granrheo fit" in loaded.source
    # the file and the loaded law's dict agree
    on_disk = json.loads(out["path"].read_text())
    assert json.loads(json.dumps(loaded.to_dict(), default=float)) == on_disk
    # callable objects
    assert float(loaded.friction.mu(0.05)) == pytest.approx(float(r.law.friction.mu(0.05)))
    assert float(loaded.dilatancy.nu(0.05)) == pytest.approx(TRUE["nu_max"] - TRUE["a"] * 0.05, abs=0.01)


def test_custom_out(tmp_path, summaries):
    write_sweep(tmp_path / "sw", summaries, with_fabric=False)
    out = calibrate(tmp_path / "sw", out=tmp_path / "x" / "law.json", figures=False)
    assert out["path"] == tmp_path / "x" / "law.json" and out["path"].exists()
    assert not (tmp_path / "sw" / "LAW.json").exists()


def test_missing_optional_quantities_are_skipped(summaries):
    bare = make_summaries(seed=2, extras=False)
    r = fit_sweep(bare)
    assert "coordination" not in r.fits and "coordination" not in r.law.extra
    assert "fluctuations" not in r.law.extra
    assert any("coordination" in n for n in r.notes)
    law_from_dict(json.loads(json.dumps(r.law.to_dict(), default=float)))


def test_bad_sweeps_are_config_errors():
    with pytest.raises(ConfigError, match="usable point"):
        fit_sweep(make_summaries(I=[0.01, 0.02]))
    with pytest.raises(ConfigError, match="list"):
        fit_sweep({"I": 0.1})
    with pytest.raises(ConfigError, match="--law"):
        fit_sweep(make_summaries(), law="quadratic")
    mixed = make_summaries()
    mixed[3] = copy.deepcopy(mixed[3])
    mixed[3]["scene"] = {**SCENE, "material": {**SCENE["material"], "mu": 0.0}}
    with pytest.raises(ConfigError, match="material.mu"):
        fit_sweep(mixed)
    flat = make_summaries(friction="linear", true={"b": -0.5})
    with pytest.raises(ConfigError, match="b = "):
        fit_sweep(flat, law="linear")


def test_sweep_without_polydispersity_is_refused():
    """LAW.json records the grain density it was calibrated with: without scene.grains.polydispersity, no LAW.json."""
    s = make_summaries()
    for p in s:
        p["scene"] = {"material": SCENE["material"]}
    with pytest.raises(ConfigError, match=r"grains\.polydispersity.*material\.grain_density"):
        fit_sweep(s)


def test_inadmissible_linear_friction_is_noted_not_written():
    """``--law all``: a linear friction with b < 0 on the dense range is left out (with a note), as is its Bagnold form.

    Friction data ``0.30 - 0.5 I`` up to ``I = 0.04``, then rising with slope 1.5: the dense range stops at
    the kink (b = -0.5), the saturating fit over all points is admissible.
    """
    s = make_summaries(seed=3, mu_err=0.002)
    for p in s:
        p["mu_eff"] = 0.30 - 0.5 * p["I"] if p["I"] <= 0.04 else 0.28 + 1.5 * (p["I"] - 0.04)
        p["S"] = p["mu_eff"] * p["P"]
    r = fit_sweep(s, law="all")
    assert r.fits["friction_linear"]["b"] < 0
    assert isinstance(r.law.friction, SaturatingFriction)
    assert "friction_linear" not in r.law.extra and "bagnold_linear" not in r.law.extra
    assert any(n.startswith("friction_linear not written") and "friction.b = " in n for n in r.notes)
