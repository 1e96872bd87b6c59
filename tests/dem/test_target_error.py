"""run.target_error (granrheo run --target-error): after run.strain, averaging stops at the first sample
where the error bar of mu_eff plus its own one-sigma uncertainty is below the target and the mu_eff series
spans granrheo.stats.MIN_TAUS correlation times (Simulation.target_reached), and goes on up to
run.max_strain when that never happens; with run.strain = 0 the target alone sets the length
(docs/uncertainty.md, "Asking for an error bar").

A tiny cell (L = 10 d, n = 120, I = 0.2, 2 d excluded, 40 samples per strain). Runs of the same scene,
seed and run.strain are identical step by step until one of them stops, so the error bar a run sees at
each sample can be read off the prefixes of a longer run:

* an unreachable target: the run goes on to run.max_strain;
* with run.strain = 0, a loose target: the run stops at the first sample at which the criterion holds
  on the prefixes of the unreachable run, which is the first at which the series is long enough, far
  before run.max_strain; a target between the two stops exactly at the first sample whose criterion
  holds for it;
* with run.strain = 3.5, a loose target: the run averages at least run.strain.
"""

import types

import numpy as np
import pytest

from granrheo.dem import summary
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import MIN_TARGET_SAMPLES, Simulation
from granrheo.stats import MIN_TAUS

SCENE = "dem/plane_shear.toml"
TINY = ["geometry.L=10", "geometry.n=120", "measure.exclude=2", "drive.I=0.2", "run.transient_strain=1",
        "run.max_strain=5", "run.samples_per_strain=40", "measure.vtu=false",
        "measure.fabric=false", "measure.profiles=false", "run.checkpoint_every_s=3600"]


def run(repo_root, target, strain=0.0):
    scene = load_scene(repo_root / SCENE, TINY + [f"run.strain={strain!r}", f"run.target_error={target!r}"])
    sim = Simulation(scene)
    return sim, sim.run()


def prefix_estimate(sim, k):
    """The mu_eff estimate after the first k averaging samples, as the run itself computes it."""
    view = types.SimpleNamespace(scene=sim.scene,
                                 samples=types.SimpleNamespace(cen=sim.samples.cen[:k], slab=sim.samples.slab[:k]))
    return summary.mu_eff_estimate(view)


def reached(est, target):
    return est.n >= MIN_TARGET_SAMPLES and est.ok and est.err_upper <= target


@pytest.fixture(scope="module")
def unreachable(repo_root):
    return run(repo_root, 1e-6)


@pytest.fixture(scope="module")
def prefixes(unreachable):
    sim, s = unreachable
    return {k: prefix_estimate(sim, k) for k in range(2, s["n_samples"] + 1)}


def test_unreachable_target_runs_to_max_strain(unreachable, prefixes):
    sim, s = unreachable
    assert s["steady"]
    assert s["strain_averaged_nominal"] >= 5.0 - 1e-9          # run.max_strain
    assert s["strain_averaged_nominal"] < 5.0 + 0.1             # and not much beyond it (one sample)
    assert s["mu_eff_err"] > 1e-6
    n = s["n_samples"]
    assert prefixes[n].err == pytest.approx(s["mu_eff_err"], rel=1e-12)   # the summary's own error bar


def test_target_alone_stops_once_the_error_bar_is_sound(repo_root, unreachable, prefixes):
    """A loose target with run.strain = 0: the error bar is below it from the start, so the run stops at
    the first sample where the series spans MIN_TAUS correlation times and MIN_TARGET_SAMPLES samples,
    well before run.max_strain."""
    sim, s = run(repo_root, 0.5)
    k = s["n_samples"]
    first = min(j for j, e in prefixes.items() if reached(e, 0.5))
    assert k == first
    assert k >= MIN_TARGET_SAMPLES
    assert s["uncertainty"]["mu_eff"]["reliable"]
    assert k >= MIN_TAUS * s["uncertainty"]["mu_eff"]["tau_int"]
    assert s["steps"] < unreachable[1]["steps"]
    assert s["strain_averaged_nominal"] < 5.0 - 1.0


def test_intermediate_target_stops_at_first_sample_that_meets_it(repo_root, unreachable, prefixes):
    sim_a, s_a = unreachable
    up = {k: e.err_upper for k, e in prefixes.items() if e.ok}
    assert up, "the mu_eff series never became long enough to trust its error bar"
    ks = sorted(up)
    # record lows of the upper error bar among the sound estimates: a run with that target stops there
    lows, best = [], up[ks[0]]
    for k in ks[1:]:
        if up[k] < best:
            lows.append(k)
            best = up[k]
    assert lows, "the error bar never decreased"
    j = lows[len(lows) // 2]
    target = up[j]
    sim_c, s_c = run(repo_root, target)
    assert s_c["n_samples"] == j
    assert s_c["mu_eff_err"] <= target
    assert not any(reached(prefixes[k], target) for k in range(2, j))
    assert s_c["strain_averaged_nominal"] < 5.0 - 1e-9          # it stopped before run.max_strain


def test_run_strain_is_the_least_averaged_strain(repo_root):
    """A loose target with run.strain = 3.5 averages at least 3.5 strain (140 samples), then stops as soon
    as the criterion holds (at once here: 140 samples span 50 correlation times when tau_int < 2.8
    samples, measured 0.5-0.9 on this cell)."""
    sim, s = run(repo_root, 0.5, strain=3.5)
    assert 3.5 - 1e-9 <= s["strain_averaged_nominal"] < 3.5 + 0.1
    assert reached(prefix_estimate(sim, s["n_samples"]), 0.5)


def test_a_failing_error_bar_stops_the_run(repo_root, monkeypatch):
    """An exception while computing the error bar of mu_eff ends the run at once with that exception;
    swallowed, it would read as 'target not reached' and the run would average on to run.max_strain."""
    calls = []

    def broken(sim):
        calls.append(len(sim.samples.cen))
        raise ZeroDivisionError("broken error bar")

    monkeypatch.setattr(summary, "mu_eff_estimate", broken)
    with pytest.raises(ZeroDivisionError, match="broken error bar"):
        run(repo_root, 0.5, strain=3.0)
    assert len(calls) == 1   # the first check, at run.strain (120 samples), not every sample after it


def test_the_command_line_target_alone_sets_the_length():
    """`--target-error` without `--strain` (or `--set run.strain=...`) averages only as long as the
    target needs (run.strain = 0); an explicit strain is kept as the minimum."""
    import argparse

    from granrheo.commands import scene_overrides

    def sets(**kw):
        base = dict(sets=[], strain=None, seed=None, target_error=None)
        base.update(kw)
        return scene_overrides(argparse.Namespace(**base))

    assert sets(target_error=0.01) == ["run.target_error=0.01", "run.strain=0"]
    assert sets(target_error=0.01, strain=3.0) == ["run.strain=3.0", "run.target_error=0.01"]
    assert sets(target_error=0.01, sets=["run.strain = 5"]) == ["run.strain = 5", "run.target_error=0.01"]
    assert sets(strain=3.0) == ["run.strain=3.0"]
