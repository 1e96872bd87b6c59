"""Replicas (``granrheo run/sweep --replicas K``): the combination rule, real replicated runs, resume, fit.

The pure combination (granrheo.replicas.combine_replicas) is checked on synthetic summaries whose
spread is known; the real runs use the tiny cell of tests/sweep_scene.toml (80 grains) at I >= 0.15
with half a unit of strain, a few seconds per replica once numba's cache is loaded.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import chi2

from granrheo.config import ConfigError
from granrheo.replicas import P_INCONSISTENT, combine_replicas, combine_values, run_replicas
from granrheo.sweep import TIMING_KEYS, plan_sweep, run_replicated_scene, run_sweep, sweep_points

#: a tiny, short run: a replica of the 80-grain cell takes seconds
TINY = ["drive.I=0.2", "run.strain=0.5", "run.transient_strain=0.5", "run.max_transient_strain=1"]


def fake(seed, x, err, **extra):
    """A summary.json of a run with seed ``seed`` and statistical keys ``x`` (dict) with errors ``err``."""
    s = {"scene": {"name": "cell", "run": {"seed": seed, "strain": 1.0}, "material": {"mu": 0.4}},
         "seed": seed, "n": 80, "steady": True, "intermittent": False, "localised": False,
         "wall_time_s": 2.0, "notes": "", "central_region": [1.0, 8.0 + 0.1 * seed]}
    for k, v in x.items():
        s[k], s[k + "_err"] = v, err[k]
    s.update(extra)
    return s


# --------------------------------------------------------------------------- the combination (pure)
def test_mean_errors_and_p_value_of_known_values():
    """K = 4 values 1, 2, 3, 4 with errors 0.5: every number of the rule, worked by hand."""
    sums = [fake(1 + k, {"mu_eff": v}, {"mu_eff": 0.5}) for k, v in enumerate([1.0, 2.0, 3.0, 4.0])]
    c = combine_replicas(sums)
    s = math.sqrt(5.0 / 3.0)                      # sample std (ddof 1) of 1, 2, 3, 4
    assert c["mu_eff"] == pytest.approx(2.5)
    assert c["mu_eff_spread"] == pytest.approx(s)
    assert c["mu_eff_within"] == pytest.approx(0.5)
    # between-replica s/sqrt(K) = 0.645 beats the propagated within-run sqrt(4 * 0.25) / 4 = 0.25
    assert c["mu_eff_err"] == pytest.approx(s / 2)
    # chi2 = sum (x - 2.5)^2 / 0.25 = 20 with 3 dof
    assert c["mu_eff_consistency_p"] == pytest.approx(chi2.sf(20.0, 3))
    assert c["inconsistent"] == ["mu_eff"]
    assert c["replicas"] == 4 and c["seeds"] == [1, 2, 3, 4] and c["seed"] == 1
    assert c["replica_dirs"] == ["replica-0", "replica-1", "replica-2", "replica-3"]
    assert c["per_replica"]["mu_eff"] == {"value": [1.0, 2.0, 3.0, 4.0], "err": [0.5] * 4}
    assert "mu_eff_err_err" not in c and "mu_eff_err_spread" not in c


def test_within_run_error_wins_when_the_replicas_agree_by_chance():
    """Two replicas with equal values: s = 0, so the error is the propagated sqrt(e1^2 + e2^2) / 2."""
    c = combine_values([0.3, 0.3], [0.03, 0.04])
    assert c["spread"] == 0.0
    assert c["err"] == pytest.approx(0.05 / 2)
    assert c["within"] == pytest.approx(0.035)
    assert c["p"] == pytest.approx(1.0)


def test_single_replica_keeps_its_own_error():
    c = combine_values([0.3], [0.03])
    assert c == {"mean": 0.3, "err": 0.03, "within": 0.03, "spread": None, "p": None}


def test_p_value_is_uniform_for_honest_errors_and_small_for_underestimated_ones():
    """Monte Carlo: K = 6 normal values with standard deviation sigma, reported errors sigma (honest) or
    sigma / 3 (the 3x underestimate issue 13 found for I at I = 0.01).

    With 4000 trials the fraction of p < 0.05 for honest errors has a binomial standard deviation
    sqrt(0.05 * 0.95 / 4000) = 0.0034: the band 0.05 +- 0.015 is 4.4 of them. The mean combined
    error (at least the within-run error, at most the larger estimate) is checked against the true
    standard error of the mean sigma / sqrt(6) = 0.408 sigma.
    """
    rng = np.random.default_rng(13)
    K, n, sigma = 6, 4000, 1.0
    honest = [combine_values(list(x), [sigma] * K) for x in rng.normal(0.0, sigma, size=(n, K))]
    p = np.array([c["p"] for c in honest])
    assert abs(np.mean(p < 0.05) - 0.05) < 0.015
    assert abs(np.mean(p < P_INCONSISTENT) - P_INCONSISTENT) < 0.006   # sd 0.0016
    err = np.array([c["err"] for c in honest])
    assert np.all(err >= sigma / math.sqrt(K) - 1e-12)
    # max(s/sqrt K, sigma/sqrt K) averages to 1.10 sigma/sqrt K for K = 6 (E max(s, sigma) = 1.102 sigma
    # from 2e5 samples; the mean of 4000 has a standard deviation of 0.003)
    assert abs(np.mean(err) / (sigma / math.sqrt(K)) - 1.102) < 0.015
    # the between-replica variance estimates sigma^2 without bias (sd of the mean of s^2: 0.01)
    assert abs(np.mean([c["spread"] ** 2 for c in honest]) - sigma**2) < 0.05

    under = [combine_values(list(x), [sigma / 3] * K) for x in rng.normal(0.0, sigma, size=(400, K))]
    p_under = np.array([c["p"] for c in under])
    # chi2 = 9 * chi2_5 there: P(9 chi2_5 < chi2_5's 1 % point 15.1) = P(chi2_5 < 1.68) = 0.11
    assert 0.8 < np.mean(p_under < P_INCONSISTENT) < 0.97
    # and the error bar follows the spread, 3x the reported error
    assert np.mean([c["err"] for c in under]) > 2.5 * (sigma / 3) / math.sqrt(K)


def test_other_keys_and_flags():
    sums = [fake(1, {"I": 0.1}, {"I": 0.01}, steady=True, notes=""),
            fake(2, {"I": 0.11}, {"I": 0.01}, steady=False, notes="no steady state"),
            fake(3, {"I": 0.12}, {"I": 0.01}, steady=True, intermittent=True, notes="")]
    c = combine_replicas(sums)
    assert c["steady"] is False and c["intermittent"] is True and c["localised"] is False
    assert c["flagged"] == {"steady": ["replica-1"], "intermittent": ["replica-2"]}
    assert c["n"] == 80                               # equal everywhere: kept
    assert c["wall_time_s"] == pytest.approx(6.0)     # the cost of the point: summed
    assert c["central_region"] == pytest.approx([1.0, 8.2])   # numeric lists: element by element
    assert c["notes"] == "replica-1: no steady state"
    assert c["scene"]["run"]["seed"] == 1 and c["scene"]["material"] == {"mu": 0.4}
    assert c["combination"].startswith("X: mean over replicas")


def test_nested_tables_are_combined_with_dotted_names():
    sums = [fake(1, {}, {}, balance={"S_gap": 0.0, "S_gap_err": 0.01}),
            fake(2, {}, {}, balance={"S_gap": 0.1, "S_gap_err": 0.01})]
    c = combine_replicas(sums)
    assert c["balance"]["S_gap"] == pytest.approx(0.05)
    assert c["balance"]["S_gap_err"] == pytest.approx(0.05)    # s / sqrt 2 = 0.0707 / 1.414
    assert c["inconsistent"] == ["balance.S_gap"]             # chi2 = 50 with 1 dof


def test_an_open_momentum_balance_in_one_replica_opens_the_point():
    """balance.closes is true only if it is in every replica (flagged by name, warned about), and the
    combined gap is expressed in the combined joint error, not as the mean of the replicas' sigmas."""
    from granrheo.replicas import warnings

    def bal(gap, closes):
        return {"S_gap": gap, "S_gap_err": 0.02, "S_gap_sigma": gap / 0.02, "P_gap": 0.0, "P_gap_err": 0.03,
                "P_gap_sigma": 0.0, "closes": closes, "sigmas": 3.0}

    c = combine_replicas([fake(1, {}, {}, balance=bal(0.01, True)), fake(2, {}, {}, balance=bal(0.09, False))])
    b = c["balance"]
    assert b["closes"] is False and b["sigmas"] == 3.0
    assert c["flagged"] == {"balance.closes": ["replica-1"]}
    assert b["S_gap"] == pytest.approx(0.05) and b["S_gap_err"] == pytest.approx(0.04)   # s / sqrt 2
    assert b["S_gap_sigma"] == pytest.approx(0.05 / b["S_gap_err"])      # not the mean sigma 2.5
    assert "replica-1 is without a closed momentum balance" in warnings(c)
    both = combine_replicas([fake(1, {}, {}, balance=bal(0.01, True)), fake(2, {}, {}, balance=bal(0.02, True))])
    assert both["balance"]["closes"] is True and "balance.closes" not in both["flagged"]


def test_replicas_of_different_scenes_or_the_same_seed_are_refused():
    a = fake(1, {"I": 0.1}, {"I": 0.01})
    b = fake(2, {"I": 0.1}, {"I": 0.01})
    b["scene"]["material"]["mu"] = 0.5
    with pytest.raises(ConfigError, match="material.mu"):
        combine_replicas([a, b])
    with pytest.raises(ConfigError, match="share a seed"):
        combine_replicas([a, fake(1, {"I": 0.1}, {"I": 0.01})])
    with pytest.raises(ConfigError, match="no summaries"):
        combine_replicas([])


# --------------------------------------------------------------------------- planning (nothing runs)
def test_plan_gives_each_replica_its_seed_and_folder(repo_root, tmp_path):
    scene = repo_root / "tests" / "sweep_scene.toml"
    plan = plan_sweep(scene, sweep_points(I=[0.2, 0.3]), tmp_path / "s", sets=["run.seed=7"], replicas=3)
    assert [r.name for r in plan[0].replicas] == ["I=0.2/replica-0", "I=0.2/replica-1", "I=0.2/replica-2"]
    assert [r.scene.run.seed for r in plan[1].replicas] == [7, 8, 9]
    assert all(r.status == "new" for p in plan for r in p.replicas)
    with pytest.raises(ConfigError, match="run.seed is swept"):
        plan_sweep(scene, sweep_points(over={"run.seed": [1, 2]}), tmp_path / "s", replicas=2)
    with pytest.raises(ConfigError, match="--replicas 0"):
        plan_sweep(scene, sweep_points(I=[0.2]), tmp_path / "s", replicas=0)


def test_single_runs_and_replicas_are_not_mixed_in_one_folder(repo_root, tmp_path):
    scene = repo_root / "tests" / "sweep_scene.toml"
    single = tmp_path / "a" / "I=0.2"
    single.mkdir(parents=True)
    (single / "summary.json").write_text(json.dumps({"scene": {"name": "x"}, "I": 0.2}))
    with pytest.raises(ConfigError, match="holds a single run"):
        plan_sweep(scene, sweep_points(I=[0.2]), tmp_path / "a", replicas=2)
    combined = tmp_path / "b" / "I=0.2"
    combined.mkdir(parents=True)
    (combined / "summary.json").write_text(json.dumps({"scene": {"name": "x"}, "replicas": 2}))
    with pytest.raises(ConfigError, match="holds 2 replicas"):
        plan_sweep(scene, sweep_points(I=[0.2]), tmp_path / "b")


# --------------------------------------------------------------------------- real runs
def physics(s):
    return {k: v for k, v in s.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def replicated_run(tmp_path_factory, repo_root):
    out = tmp_path_factory.mktemp("rep") / "run"
    summary = run_replicas(repo_root / "tests" / "sweep_scene.toml", 2, out, workers=2, sets=TINY)
    return out, summary


def test_replicas_are_independent_runs_and_combine(replicated_run):
    out, summary = replicated_run
    reps = [json.loads((out / f"replica-{k}" / "summary.json").read_text()) for k in range(2)]
    assert [r["scene"]["run"]["seed"] for r in reps] == [1, 2] == summary["seeds"]
    # different preparations: different trajectories, hence different measured values
    with np.load(out / "replica-0" / "timeseries.npz") as a, np.load(out / "replica-1" / "timeseries.npz") as b:
        key = next(k for k in a.files if a[k].dtype.kind == "f" and a[k].size > 1 and k != "t")
        assert not np.array_equal(a[key], b[key])
    assert reps[0]["mu_eff"] != reps[1]["mu_eff"]
    on_disk = json.loads((out / "summary.json").read_text())
    assert physics(on_disk) == physics(json.loads(json.dumps(combine_replicas(reps))))
    for k in ("I", "nu", "mu_eff", "Z"):
        assert summary[k] == pytest.approx((reps[0][k] + reps[1][k]) / 2)
        assert summary[k + "_err"] >= summary[k + "_within"] / math.sqrt(2) * (1 - 1e-12)
        assert summary[k + "_spread"] == pytest.approx(abs(reps[0][k] - reps[1][k]) / math.sqrt(2))
        assert 0.0 <= summary[k + "_consistency_p"] <= 1.0
    assert summary["replica_dirs"] == ["replica-0", "replica-1"]
    assert summary["steady"] == (reps[0]["steady"] and reps[1]["steady"])


def test_rerun_skips_finished_replicas_and_more_replicas_reuse_them(replicated_run, repo_root):
    out, summary = replicated_run
    scene = repo_root / "tests" / "sweep_scene.toml"
    before = (out / "replica-0" / "summary.json").stat().st_mtime_ns
    res = run_replicated_scene(scene, 2, out, workers=1, sets=TINY)
    assert res.skipped == ["replica-0", "replica-1"] and not res.resumed and not res.failures
    assert (out / "replica-0" / "summary.json").stat().st_mtime_ns == before
    assert physics(res.summaries[0]) == physics(summary)
    # K = 3 later: only the new replica runs, with the next seed
    res3 = run_replicated_scene(scene, 3, out, workers=1, sets=TINY)
    assert res3.skipped == ["replica-0", "replica-1"]
    assert res3.summaries[0]["seeds"] == [1, 2, 3] and res3.summaries[0]["replicas"] == 3


def test_cli_run_replicas_prints_spread_and_within_error(replicated_run, repo_root):
    out, _ = replicated_run
    cmd = [sys.executable, "-m", "granrheo.cli", "run", str(repo_root / "tests" / "sweep_scene.toml"),
           "--replicas", "3", "--workers", "1", "--out", str(out), *[a for s in TINY for a in ("--set", s)]]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "3 replicas (seeds 1, 2, 3)" in p.stdout
    assert "spread" in p.stdout and "within-run error" in p.stdout and "chi2 p" in p.stdout
    assert f"wrote {out}" in p.stdout
    bad = subprocess.run(cmd[:-len(TINY) * 2] + ["--replicas", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--replicas 0" in bad.stderr


def test_replicated_sweep_feeds_the_fit(tmp_path, repo_root):
    """3 points x 2 replicas: every point folder holds the combination, sweep.json lists them, and
    granrheo fit reads I, I_err, nu, nu_err, mu_eff, mu_eff_err from them."""
    from granrheo.fit.calibrate import fit_sweep

    out = tmp_path / "sweep"
    sets = [s for s in TINY if not s.startswith("drive.I")]
    res = run_sweep(repo_root / "tests" / "sweep_scene.toml", sweep_points(I=[0.15, 0.2, 0.3]), out,
                    workers=2, sets=sets, replicas=2)
    assert res.ok and len(res.summaries) == 3
    listed = json.loads((out / "sweep.json").read_text())
    assert [s["run_dir"] for s in listed] == ["I=0.15", "I=0.2", "I=0.3"]
    for s in listed:
        assert s["replicas"] == 2 and s["seeds"] == [1, 2]
        point = json.loads((out / s["run_dir"] / "summary.json").read_text())
        assert physics(point) == physics({k: v for k, v in s.items() if k != "run_dir"})
        assert (out / s["run_dir"] / "replica-1" / "summary.json").exists()
    # three points: the linear laws (the saturating form needs four)
    fit = fit_sweep(listed, include_unsteady=True, law="linear")
    used = [p for p, u in zip(fit.points, fit.used) if u]
    assert [p["nu_err"] for p in used] == [s["nu_err"] for s in sorted(listed, key=lambda s: s["I"])]
    # the command on the finished sweep: nothing runs, the same sweep.json
    p = subprocess.run([sys.executable, "-m", "granrheo.cli", "sweep", str(repo_root / "tests" / "sweep_scene.toml"),
                        "--I", "0.15,0.2,0.3", "--replicas", "2", "--workers", "2", "--out", str(out),
                        *[a for s in sets for a in ("--set", s)]], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "3/3 points finished (2 replicas each), 6 replicas already done" in p.stdout
    assert [physics(s) for s in json.loads((out / "sweep.json").read_text())] == [physics(s) for s in listed]
    p = subprocess.run([sys.executable, "-m", "granrheo.cli", "fit", str(out), "--include-unsteady",
                        "--law", "linear", "--no-figures"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    law = json.loads((out / "LAW.json").read_text())
    assert law["dilatancy"]["nu_max"] == pytest.approx(fit.law.dilatancy.nu_max)


def test_failed_replicas_leave_no_combined_summary(tmp_path, repo_root):
    """run.max_steps = 10000 (the least it accepts is 9080) stops both replicas: neither is steady after
    0.5 strain, so both run their transient to run.max_transient_strain = 1 and need 13600 steps."""
    from granrheo.replicas import ReplicasFailed

    out = tmp_path / "run"
    with pytest.raises(ReplicasFailed, match="2 of 2 replicas failed") as info:
        run_replicas(repo_root / "tests" / "sweep_scene.toml", 2, out, workers=2, sets=[*TINY, "run.max_steps=10000"])
    assert [f["folder"] for f in info.value.result.failures] == ["replica-0", "replica-1"]
    assert [f["replica"] for f in info.value.result.failures] == [0, 1]
    assert all("run.max_steps = 10000 reached" in f["reason"] for f in info.value.result.failures)
    assert (out / "replica-1" / "error.txt").exists() and not (out / "summary.json").exists()
