"""Error bars of granrheo.dem.summary that follow from the cell's physics rather than from a series alone:
the pressure-controlled wall's P_wall and the grain-size part of the gap's seed-to-seed spread."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.dem.summary import preparation_sd_of_height, wall_pressure_estimate
from granrheo.stats import estimate


@pytest.fixture(scope="module")
def scene(repo_root):
    return load_scene(repo_root / "dem" / "plane_shear.toml", [])


def controlled_wall(rng, m, n=400, relax=0.05, sigma=0.05, L=40.0, gp=100.0, dt=0.3):
    """m realisations of the viscous law ``g_p dH/dt = (P_w - P) L`` (P = 1) with a layer that answers a
    higher gap by a lower pressure, ``P_w = 1 - k (H - H0) + sigma xi``, ``k dt L / g_p = relax``: the
    gap relaxes in 1/relax samples and ``mean(P_w) - 1 = g_p (H_end - H_start) / (L T)`` exactly."""
    k = relax * gp / (dt * L)
    H = np.zeros((m, n + 1))
    Pw = np.zeros((m, n))
    for t in range(n):
        Pw[:, t] = 1.0 - k * H[:, t] + sigma * rng.standard_normal(m)
        H[:, t + 1] = H[:, t] + dt * (Pw[:, t] - 1.0) * L / gp
    return H[:, 1:], Pw, dt, L, gp


def test_wall_pressure_error_from_the_control_law(scene, repo_root):
    """Over 300 realisations (400 samples each, gap relaxation 20 samples) the means of P_w scatter by
    0.73-0.75 of the control-law error sqrt(2 var H) g_p / (L T) (seeds 5-7; below 1 because it is an
    upper bound: var(Delta H) = 2 var(H) (1 - rho(T)), and the gap starts at rest), while the
    autocorrelation estimate of the P_w series is 6x too large (sd / error 0.16: the feedback's
    negative tail lies beyond its window). Bounds 0.55-1.0 and below 0.3: the sd of 300 means is
    uncertain by 4 %, far less than these margins."""
    rng = np.random.default_rng(5)
    H, Pw, dt, L, gp = controlled_wall(rng, 300)
    n = Pw.shape[1]
    sc = load_scene(repo_root / "dem" / "plane_shear.toml", [f"geometry.L={L}", f"drive.gp={gp / math.sqrt(scene.kn)}"])
    avg = np.ones(n, bool)
    errs, sokal = [], []
    for r in range(Pw.shape[0]):
        ts = {"t": np.arange(n) * dt, "H_raw": H[r], "H": H[r], "P_wall": Pw[r]}
        e = wall_pressure_estimate(SimpleNamespace(scene=sc), Pw[r], ts, avg)
        assert e.mean == pytest.approx(Pw[r].mean())
        errs.append(e.err)
        sokal.append(estimate(Pw[r]).err)
    sd = Pw.mean(axis=1).std()
    assert 0.55 < sd / np.mean(errs) < 1.0
    assert sd / np.mean(sokal) < 0.3


def test_the_height_spread_of_the_grain_size_draw(scene):
    """The formula against 4000 draws of 1000 diameters uniform in [0.8, 1.2]: the relative sd of their
    sum of d^2 is 0.00722 (exact to the draws' own scatter, 1/sqrt(2 x 3999) = 1.1 %: bound 5 %)."""
    rng = np.random.default_rng(6)
    d = rng.uniform(0.8, 1.2, size=(4000, 1000))
    s = (d**2).sum(axis=1)
    assert preparation_sd_of_height(scene, 1.0) == pytest.approx(s.std() / s.mean(), rel=0.05)
    assert preparation_sd_of_height(scene, 26.5) == pytest.approx(26.5 * 0.00722, rel=0.01)


def test_an_error_for_the_material_adds_the_preparation_spread():
    """``with_preparation``: ``X_err`` becomes the time-average error and the predicted spread of the
    preparation in quadrature; the time-only error stays under ``X_time_err`` and the spread under
    ``X_preparation_sd`` (summary.json and ``uncertainty.X.preparation_sd``)."""
    from granrheo.dem.summary import with_preparation

    out, info = {"H_mean": 26.5, "H_mean_err": 0.024}, {"H_mean": {"reliable": True}}
    with_preparation(out, info, "H_mean", 0.19)
    assert out["H_mean_time_err"] == 0.024
    assert out["H_mean_preparation_sd"] == 0.19
    assert out["H_mean_err"] == pytest.approx(math.hypot(0.024, 0.19), rel=1e-12)
    assert info["H_mean"]["preparation_sd"] == 0.19


def test_quantities_that_move_with_a_short_shear_rate_are_flagged():
    """A slow shear-rate series (AR(1), phi = 0.99, 400 samples: 2 correlation times of 100 samples), a
    quantity that follows it (-0.5 g plus noise of the same size: block correlation about -0.9) and one
    that does not (independent noise): only the follower inherits the flag, and only while the shear
    rate's own error is flagged."""
    from granrheo.dem.summary import slow_mode_followers

    rng = np.random.default_rng(8)
    n = 400
    g = np.zeros(n)
    for t in range(1, n):
        g[t] = 0.99 * g[t - 1] + rng.standard_normal()
    series = {"gamma_dot": g, "Z": -0.5 * g + rng.standard_normal(n) * g.std() * 0.5,
              "mu_eff": rng.standard_normal(n)}
    gd = estimate(g)
    assert not gd.ok
    info = {"gamma_dot": gd.info(), "Z": {"reliable": True}, "mu_eff": {"reliable": True}}
    assert slow_mode_followers(series, info) == ["Z"]
    info["gamma_dot"]["reliable"] = True
    assert slow_mode_followers(series, info) == []


def test_central_normal_stress_next_to_the_controlled_wall():
    """sigma_yy = P_w + a snapshot residual (white, sd 0.02) and sigma_xx = sigma_yy + an unpinned normal
    stress difference (AR(1), phi = 0.5, innovations 0.01), on the controlled walls above (no stored
    momentum): the means over 300 realisations scatter by 0.89-0.99 (sigma_yy) and 0.93-1.05 (sigma_xx)
    of pinned_estimate's error (seeds 9-11), but by 0.37-0.55 of the series' own autocorrelation error,
    which misses the feedback. Bounds 0.75-1.2 (the sd of 300 means: 4 %, plus the seeds' spread) and
    below 0.65."""
    from granrheo.dem.summary import pinned_estimate

    rng = np.random.default_rng(9)
    H, Pw, dt, L, gp = controlled_wall(rng, 300)
    m, n = Pw.shape
    syy = Pw + 0.02 * rng.standard_normal((m, n))
    f = np.zeros((m, n))
    for t in range(1, n):
        f[:, t] = 0.5 * f[:, t - 1] + 0.01 * rng.standard_normal(m)
    sxx = syy + f
    t = np.arange(n) * dt
    errs = {"yy": [], "xx": []}
    own = {"yy": [], "xx": []}
    for r in range(m):
        wall = SimpleNamespace(err=float(np.sqrt(2 * H[r].var()) * gp / (L * n * dt)))
        for key, x in (("yy", syy[r]), ("xx", sxx[r])):
            e = pinned_estimate(x, syy[r], Pw[r], np.zeros(n), t, L, wall)
            assert e.mean == pytest.approx(x.mean())
            errs[key].append(e.err)
            own[key].append(estimate(x).err)
    for key, x in (("yy", syy), ("xx", sxx)):
        sd = x.mean(axis=1).std()
        assert 0.75 < sd / np.mean(errs[key]) < 1.2, key
        assert sd / np.mean(own[key]) < 0.65, key


def test_an_anticorrelated_snapshot_residual_is_not_floored():
    """sigma_yy = P_w + a snapshot residual that is anticorrelated as a snapshot against an interval mean is
    (MA(1) ``0.03 (e_k - 0.3 e_{k-1})``: lag-1 autocorrelation -0.28, tau_int 0.225, as on the reference
    cell: -0.25 and 0.08-0.29), on the controlled walls above: the means over 300 realisations scatter by
    0.94-1.01 of pinned_estimate's error (seeds 12-14), where the residual's error floored at the
    uncorrelated one gives 0.66-0.71. Bounds 0.8-1.2 (the sd of 300 means: 4 %, 4 standard deviations
    around the measured values) and below 0.8, between the two."""
    from granrheo.dem.summary import pinned_estimate

    rng = np.random.default_rng(12)
    H, Pw, dt, L, gp = controlled_wall(rng, 300)
    m, n = Pw.shape
    e = rng.standard_normal((m, n + 1))
    syy = Pw + 0.03 * (e[:, 1:] - 0.3 * e[:, :-1])
    t = np.arange(n) * dt
    errs, floored = [], []
    for r in range(m):
        wall = SimpleNamespace(err=float(np.sqrt(2 * H[r].var()) * gp / (L * n * dt)))
        errs.append(pinned_estimate(syy[r], syy[r], Pw[r], np.zeros(n), t, L, wall).err)
        floored.append(math.hypot(wall.err, estimate(syy[r] - Pw[r]).err))
    sd = syy.mean(axis=1).std()
    assert 0.8 < sd / np.mean(errs) < 1.2
    assert sd / np.mean(floored) < 0.8


def test_shear_stress_next_to_the_controlled_wall_is_friction_times_pressure():
    """S = mu P with a white friction (0.36 + 0.01 xi) and the central pressure of the controlled walls above
    (P_w, the anticorrelated snapshot residual and half the AR(1) normal-stress difference): over 300
    realisations the means of S scatter by 0.88-1.01 of product_estimate's error (mu_eff's error and the
    pinned P error in quadrature; seeds 15-17), but by 0.50-0.59 of the S series' own autocorrelation
    error, which carries the pressure's fast fluctuations without their pinning. Bounds 0.75-1.2 (the sd
    of 300 means: 4 %, 4 standard deviations around the measured values) and below 0.7."""
    from granrheo.dem.summary import pinned_estimate, product_estimate
    from granrheo.stats import derived

    rng = np.random.default_rng(15)
    H, Pw, dt, L, gp = controlled_wall(rng, 300)
    m, n = Pw.shape
    e = rng.standard_normal((m, n + 1))
    syy = Pw + 0.03 * (e[:, 1:] - 0.3 * e[:, :-1])
    f = np.zeros((m, n))
    for t in range(1, n):
        f[:, t] = 0.5 * f[:, t - 1] + 0.01 * rng.standard_normal(m)
    P = syy + 0.5 * f
    S = (0.36 + 0.01 * rng.standard_normal((m, n))) * P
    t = np.arange(n) * dt
    errs, own_errs = [], []
    for r in range(m):
        wall = SimpleNamespace(err=float(np.sqrt(2 * H[r].var()) * gp / (L * n * dt)))
        own = estimate(S[r])
        est = product_estimate(own, derived(lambda S, P: S / P, {"S": S[r], "P": P[r]}),
                               pinned_estimate(P[r], syy[r], Pw[r], np.zeros(n), t, L, wall))
        assert est.mean == own.mean
        errs.append(est.err)
        own_errs.append(own.err)
    sd = S.mean(axis=1).std()
    assert 0.75 < sd / np.mean(errs) < 1.2
    assert sd / np.mean(own_errs) < 0.7


def test_the_wall_damping_that_the_integration_realises(scene, repo_root):
    """A controlled wall whose recorded pressure answers the gap's rate with 1.5 g_p (as the step's implicit
    treatment of the wall contacts gives at I = 0.01, dem/step.py) while the scene says g_p: the
    measured damping is 1.5 g_p to the regression's scatter (below 1e-9 here: the law holds exactly per
    interval), and the means of P_w over 300 realisations scatter by 0.73-0.75 of the control-law error
    with it (seeds 5-7, as with the nominal damping above), by 1.10-1.12 of it with the nominal g_p. Bounds
    0.55-1.0 and above 1.0. Without the instantaneous gap H_raw the nominal g_p is used."""
    from granrheo.dem.summary import effective_wall_damping

    rng = np.random.default_rng(5)
    H, Pw, dt, L, g = controlled_wall(rng, 300, gp=150.0)
    n = Pw.shape[1]
    gp = g / 1.5
    sc = load_scene(repo_root / "dem" / "plane_shear.toml", [f"geometry.L={L}", f"drive.gp={gp / math.sqrt(scene.kn)}"])
    avg = np.ones(n, bool)
    errs, nominal = [], []
    for r in range(Pw.shape[0]):
        ts = {"t": np.arange(n) * dt, "H_raw": H[r], "H": H[r], "P_wall": Pw[r]}
        assert effective_wall_damping(ts, avg, L, 1.0) == pytest.approx(g, rel=1e-9)
        errs.append(wall_pressure_estimate(SimpleNamespace(scene=sc), Pw[r], ts, avg).err)
        del ts["H_raw"]
        nominal.append(wall_pressure_estimate(SimpleNamespace(scene=sc), Pw[r], ts, avg).err)
    sd = Pw.mean(axis=1).std()
    assert 0.55 < sd / np.mean(errs) < 1.0
    assert sd / np.mean(nominal) > 1.0
