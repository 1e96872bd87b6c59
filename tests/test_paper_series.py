"""The raw-series reading of intermittency in benchmarks/paper.py (docs/paper.md section m).

Sarle's bimodality coefficient is 1/3 for a normal distribution and 1 for two equal, well-separated
states; a stick-slip flow's central rate alternates between an arrested and a sliding state. The
relative gap fluctuation's error is checked against the exact large-N error of a standard deviation
estimated from an AR(1) series, ``sigma sqrt((1 + phi^2) / (2 N (1 - phi^2)))``.
"""

import math

import numpy as np
import pytest


def _ar1(rng, n, phi, sd):
    x = np.empty(n)
    x[0] = rng.normal(0.0, sd)
    kick = rng.normal(0.0, sd * math.sqrt(1.0 - phi * phi), n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + kick[i]
    return x


def _telegraph(rng, n, p_arrest, dwell):
    """A two-state rate: arrested (0.02 +- 0.02) a share p_arrest of the time, sliding (1.0 +- 0.2)
    otherwise, in stretches of ``dwell`` samples on average."""
    state, out = rng.random() < p_arrest, np.empty(n)
    for i in range(n):
        if rng.random() < 1.0 / dwell:
            state = rng.random() < p_arrest
        out[i] = rng.normal(0.02, 0.02) if state else rng.normal(1.0, 0.2)
    return out


def test_bimodality_coefficient(paper):
    rng = np.random.default_rng(1)
    # over 400 normal samples the coefficient scatters by 0.026 about 1/3 (200 draws): 0.45 is 4.4 sigma away
    assert paper.bimodality(rng.normal(size=400)) < 0.45
    two = np.concatenate([rng.normal(0.0, 0.05, 200), rng.normal(1.0, 0.05, 200)])
    assert paper.bimodality(two) > 0.9          # exactly 1 for two point masses
    assert math.isnan(paper.bimodality(np.ones(10)))


def test_stick_slip_is_two_state_and_noise_is_not(paper):
    rng = np.random.default_rng(2)
    n = 400
    H, E = 20.0 + _ar1(rng, n, 0.9, 0.09), np.exp(rng.normal(0.0, 0.5, n))
    noisy = paper.series_stats(H, E, rng.normal(0.75, 0.4, n), nominal=1.0)
    assert not noisy["two_state"]
    # the arrested share of one normal state is its tail below 0.1: 5.2 % for N(0.75, 0.4), whose
    # binomial error over 400 samples is 1.1 %
    assert noisy["arrested_fraction"] == pytest.approx(noisy["arrested_fraction_normal"], abs=0.035)
    stick = paper.series_stats(H, E, _telegraph(rng, n, 0.3, 20), nominal=1.0)
    assert stick["two_state"]
    assert stick["arrested_fraction"] > 0.15
    assert stick["rate_bimodality"] > paper.BIMODAL_COEFFICIENT


def test_relative_gap_fluctuation_and_its_error(paper):
    """Over 60 AR(1) gaps (phi = 0.9, sd 0.1 d, N = 2000) the mean estimate is the true 0.5 % and the
    reported errors match the exact one (3.4 % of it) and the scatter of the estimates (whose own
    uncertainty over 60 series is 9 %): within 25 %."""
    rng = np.random.default_rng(3)
    n, phi, sd, H0 = 2000, 0.9, 0.1, 20.0
    exact = sd / H0 * math.sqrt((1 + phi * phi) / (2 * n * (1 - phi * phi)))
    est, err = [], []
    for _ in range(60):
        H = H0 + _ar1(rng, n, phi, sd)
        r = paper.series_stats(H, np.ones(n) + 0.1 * rng.random(n), rng.normal(1.0, 0.1, n), nominal=1.0)
        est.append(r["H_relative_fluctuation"])
        err.append(r["H_relative_fluctuation_err"])
    assert np.mean(est) == pytest.approx(sd / H0, abs=3 * exact / math.sqrt(60))
    assert np.mean(err) == pytest.approx(exact, rel=0.25)
    assert np.std(est, ddof=1) == pytest.approx(np.mean(err), rel=0.25)


def test_only_selects_the_named_families(paper):
    """The mono family is outside the default order (its averaging lasts 20 times a uniform point's) and
    runs with --only mono; --only intermittency runs its targets from the cheapest to the costliest."""
    assert not any(lab.startswith("mono/") for lab in paper.labels_for(None))
    assert paper.labels_for(["mono"]) == ["mono/polydispersity=0", "mono/polydispersity=0_strain=20"]
    assert paper.labels_for(["intermittency"]) == ["intermittency/I=0.005", "intermittency/I=0.002",
                                                   "intermittency/I=0.001", "intermittency/I=0.0005",
                                                   "intermittency/I=0.0001"]
    assert set(paper.labels_for(["height", "replicas"])) == {"height/n=200", "height/n=800"} | {
        f"replicas/e={e}_seed={k}" for e in ("0.1", "0.9") for k in (1, 2, 3, 4, 5)}
