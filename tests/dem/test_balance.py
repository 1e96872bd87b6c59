"""Momentum balance of the walled plane-shear cell (summary key ``balance``, docs/uncertainty.md
"Momentum balance").

The time-averaged central shear stress differs from the top wall's traction by the rate of change of the
momentum stored between the central window and the wall, ``S_center - S_wall = -dK_x / (L T)``
(``granrheo.dem.summary.stored_momentum``), and so does ``sigma_yy`` from the wall's pressure. This is
exact for continuous averages; the central stresses are snapshots (one per sample), which adds their
sampling noise. In a sheared layer ``K_x`` drifts with the slow modes of the velocity profile: at the
reference cell's I = 0.23 (dem/plane_shear.toml, ``drive.I = 0.3``, seed 1, 10 strain) the central S is
0.508 against a wall traction 0.468, a gap of 0.040 that the stored momentum accounts for to 0.003.

The DEM test uses a small cell at the same target (n = 200, L = 14 d, 3 d excluded, 3 strain averaged) cut
into 6 blocks of 0.5 strain. Per block, with the snapshot noise ``std(S) / sqrt(n_block)``, measured over
seeds 1-3 of this cell, seeds 1-3 of n = 400 (L = 20 d) and the four reference-size runs at I = 0.1, 0.2 and
0.3 (seeds 1, 2): without the stored momentum (the balance as the issue checked it), the mean of
``(gap / noise)^2`` is 1.2-13.8 at I >= 0.2; with it, 0.09-0.38, and the residual's sum of squares is
0.01-0.15 of the gap's. The tolerances are 0.75 (twice the largest measured) and 0.3 (twice).
"""

import math
import types

import numpy as np
import pytest

from granrheo.dem import observers as O
from granrheo.dem import summary
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation

SMALL = ["geometry.L=14", "geometry.n=200", "measure.exclude=3", "drive.I=0.3", "run.transient_strain=2",
         "run.strain=3", "run.seed=1", "measure.vtu=false", "measure.fabric=false", "run.checkpoint_every_s=3600"]


@pytest.fixture(scope="module")
def sheared(repo_root):
    sim = Simulation(load_scene(repo_root / "dem/plane_shear.toml", SMALL))
    return sim, sim.run()


def block_gaps(sim, nblocks: int, storage: bool = True) -> np.ndarray:
    """Per block of consecutive samples: (S_center - S_wall, its part from the stored momentum (0 without
    ``storage``), the snapshot noise of the block's central S)."""
    _, _, _, _, _, S = summary._stress_series(sim)
    ts = {k: np.asarray(v) for k, v in sim.samples.ts.items()}
    avg = ts["phase"] == 2
    Pw = ts["P_wall"][avg]
    fx = np.where(Pw > 0, ts["mu_wall"][avg] * Pw, 0.0)
    t = ts["t"][avg]
    K, _ = summary.stored_momentum(sim)
    L = sim.scene.geometry.L
    edges = np.linspace(0, len(S), nblocks + 1).astype(int)
    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        a0 = max(a - 1, 0)   # the block's samples close the intervals from sample a - 1 to sample b - 1
        stored = -(K[b - 1] - K[a0]) / (L * (t[b - 1] - t[a0])) if storage else 0.0
        rows.append((S[a:b].mean() - fx[a:b].mean(), stored, S[a:b].std(ddof=1) / math.sqrt(b - a)))
    return np.array(rows)


def test_stored_momentum_accounts_for_the_gap_block_by_block(sheared):
    sim, _ = sheared
    r = block_gaps(sim, 6)
    gap, stored, noise = r.T
    assert np.mean(((gap - stored) / noise) ** 2) <= 0.75
    assert np.sum((gap - stored) ** 2) <= 0.3 * np.sum(gap ** 2)
    # the balance without the stored momentum (S_center = S_wall) does not close block by block
    r0 = block_gaps(sim, 6, storage=False)
    assert np.mean((r0[:, 0] / r0[:, 2]) ** 2) > 0.75


def test_summary_balance_of_a_steady_run(sheared):
    """The whole run: the gaps are within 3 joint errors (which include the storage term), the residual
    left by the stored momentum is within 3 snapshot errors of the central stress, and the run is steady."""
    _, s = sheared
    b = s["balance"]
    assert b["closes"] and s["steady"] and s["steady_transient"]
    for q in ("S", "P"):
        assert abs(b[f"{q}_gap"]) <= 3 * b[f"{q}_gap_err"]
        assert b[f"{q}_gap"] == pytest.approx(b[f"{q}_center"] - b[f"{q}_wall"], abs=1e-12)
        assert abs(b[f"{q}_residual"]) <= 3 * b[f"{q}_center_err"]
        assert b[f"{q}_gap_err"] >= b[f"{q}_storage_rms"] > 0
    assert b["S_center"] == s["S"] and b["P_center"] == s["sigma_yy"]
    assert b["P_wall"] == s["P_wall"]


# ----------------------------------------------------------------------------- synthetic samples
def fake_run(bias: float = 0.0, n: int = 400, seed: int = 0):
    """A stand-in for a Simulation whose central S is the wall traction minus the rate of change of a
    slowly drifting stored momentum (AR(1), 40 samples correlation) plus white snapshot noise 0.05, and
    ``bias`` (a central stress that does not balance)."""
    rng = np.random.default_rng(seed)
    L, dt, nb, bw = 10.0, 0.1, 20, 1.0
    t = dt * np.arange(1, n + 1)
    K = np.zeros(n)
    for q in range(1, n):
        K[q] = 0.975 * K[q - 1] + rng.normal(0.0, 0.5)
    fx = 0.4 + rng.normal(0.0, 0.02, n)
    Pw = 1.0 + rng.normal(0.0, 0.03, n)
    S = fx - np.gradient(K, dt) / L + rng.normal(0.0, 0.05, n) + bias
    syy = Pw + rng.normal(0.0, 0.05, n)
    prof = np.zeros((n, nb, O.NF))
    prof[:, nb - 1, O.F_MVX] = K          # all the stored momentum above the window (w = 1, no mass in it)
    cen = np.zeros((n, O.NC))
    slab = np.tile([5.0, 15.0], (n, 1))
    A = L * 10.0
    cen[:, O.C_CXY] = cen[:, O.C_CYX] = -S * A
    cen[:, O.C_CYY] = syy * A
    cen[:, O.C_CXX] = syy * A
    ts = {"t": t, "phase": np.full(n, 2), "P_wall": Pw, "mu_wall": fx / Pw}
    samples = types.SimpleNamespace(prof=list(prof), slab=list(slab), cen=list(cen), ts=ts)
    scene = types.SimpleNamespace(geometry=types.SimpleNamespace(L=L))
    return types.SimpleNamespace(scene=scene, samples=samples, bins=(0.0, bw, nb)), S, syy, ts


def test_balance_of_synthetic_series():
    sim, S, syy, ts = fake_run()
    b = summary.momentum_balance(sim, S, syy, ts, ts["phase"] == 2)
    K, _ = summary.stored_momentum(sim)
    assert b["S_storage"] == pytest.approx(-(K[-1] - K[0]) / (10.0 * (ts["t"][-1] - ts["t"][0])), rel=1e-12)
    # the central-difference derivative of K sums to the storage up to its end terms and the noise
    assert abs(b["S_residual"]) < 3 * b["S_center_err"]
    assert abs(b["P_storage"]) == 0.0 and b["closes"]
    assert summary.balance_note(b) == ""


def test_a_central_stress_that_does_not_balance_is_flagged():
    sim, S, syy, ts = fake_run(bias=0.2)
    b = summary.momentum_balance(sim, S, syy, ts, ts["phase"] == 2)
    assert not b["closes"] and b["S_gap_sigma"] > summary.BALANCE_SIGMAS
    note = summary.balance_note(b)
    assert note.startswith("momentum balance does not close: S ") and "P " not in note.split(":", 1)[1]


def test_storage_term_of_a_trend_and_of_a_constant():
    change, rms = summary.storage_term(np.linspace(0.0, 10.0, 200), 5.0, 20.0)
    assert change == pytest.approx(0.1)
    # a ramp's variance is change^2 / 12: a trend gives a change larger than the expected size
    assert rms < change
    assert summary.storage_term(np.full(50, 3.0), 5.0, 20.0) == (0.0, 0.0)
    assert all(math.isnan(x) for x in summary.storage_term(np.ones(1), 5.0, 20.0))


def test_window_drift():
    """The relative change between the last n window averages and the n before (a stationarity test of
    the transient's central I for simulation._is_steady)."""
    assert summary.window_drift([1.0] * 8) == 0.0
    assert summary.window_drift([1.0] * 4 + [1.1] * 4) == pytest.approx(0.1 / 1.05)
    assert summary.window_drift([5.0, 1.0, 1.0, 1.0, 1.0, 1.1, 1.1, 1.1, 1.1]) == pytest.approx(0.1 / 1.05)
    assert math.isnan(summary.window_drift([1.0] * 7)) and math.isnan(summary.window_drift([1.0, math.nan] * 4))
