"""run.target_error (granrheo run --target-error): averaging stops once the error bar of mu_eff is below the
target, and goes on up to run.max_strain when it is not (docs/accuracy.md, "Statistical error").

A tiny cell (L = 10 d, n = 120, I = 0.2, 2 d excluded): a few seconds per run. Three runs of the same
scene and seed, which are identical step by step until one of them stops:

* an unreachable target: the run goes on to run.max_strain and reports an error above the target;
* a loose target: the run stops at the first sample after run.strain;
* a target between the two, read off the first run's error bars on prefixes of its samples: the run
  stops exactly at the first sample whose error bar is below it.
"""

import types

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Samples, Simulation
from granrheo.dem.summary import central_averages

SCENE = "dem/plane_shear.toml"
TINY = ["geometry.L=10", "geometry.n=120", "measure.exclude=2", "drive.I=0.2", "run.transient_strain=1",
        "run.strain=1", "run.max_strain=3", "run.samples_per_strain=20", "measure.vtu=false",
        "measure.fabric=false", "measure.profiles=false", "run.checkpoint_every_s=3600"]


def run(repo_root, target):
    scene = load_scene(repo_root / SCENE, TINY + [f"run.target_error={target!r}"])
    sim = Simulation(scene)
    return sim, sim.run()


def prefix_error(sim, k):
    """The mu_eff error bar after the first k averaging samples, as the run itself computes it."""
    s = Samples()
    s.cen, s.slab, s.prof = sim.samples.cen[:k], sim.samples.slab[:k], sim.samples.prof[:k]
    ph = np.asarray(sim.samples.ts["phase"])
    keep = np.ones(ph.size, bool)
    keep[np.flatnonzero(ph == 2)[k:]] = False
    s.ts = {name: list(np.asarray(v)[keep]) for name, v in sim.samples.ts.items()}
    view = types.SimpleNamespace(scene=sim.scene, samples=s, bins=sim.bins, n=sim.n)
    return central_averages(view)["mu_eff_err"]


@pytest.fixture(scope="module")
def unreachable(repo_root):
    return run(repo_root, 1e-6)


@pytest.fixture(scope="module")
def loose(repo_root):
    return run(repo_root, 0.5)


def test_unreachable_target_runs_to_max_strain(unreachable):
    sim, s = unreachable
    assert s["steady"]
    assert s["strain_averaged_nominal"] >= 3.0 - 1e-9          # run.max_strain
    assert s["strain_averaged_nominal"] < 3.0 + 0.2             # and not much beyond it (one sample)
    assert s["mu_eff_err"] > 1e-6


def test_loose_target_stops_at_run_strain(loose, unreachable):
    sim, s = loose
    assert s["mu_eff_err"] <= 0.5
    assert 1.0 - 1e-9 <= s["strain_averaged_nominal"] < 1.0 + 0.2   # the first check, at run.strain
    assert s["n_samples"] < unreachable[1]["n_samples"]
    assert s["steps"] < unreachable[1]["steps"]


def test_intermediate_target_stops_at_first_sample_below_it(repo_root, loose, unreachable):
    sim_a, s_a = unreachable
    k0 = loose[1]["n_samples"]          # the first sample at which the run checks the error
    n = s_a["n_samples"]
    errs = {k: prefix_error(sim_a, k) for k in range(k0, n + 1)}
    assert errs[n] == pytest.approx(s_a["mu_eff_err"], rel=1e-12)
    # record lows of the error bar after k0: a run with that target must stop exactly there
    lows, best = [], errs[k0]
    for k in range(k0 + 1, n):
        if errs[k] < best:
            lows.append(k)
            best = errs[k]
    assert lows, "the error bar never decreased between run.strain and run.max_strain"
    j = lows[len(lows) // 2]
    target = errs[j]
    sim_c, s_c = run(repo_root, target)
    assert s_c["n_samples"] == j
    assert s_c["mu_eff_err"] <= target
    assert all(errs[k] > target for k in range(k0, j))
    assert s_c["strain_averaged_nominal"] < 3.0 - 1e-9          # it stopped before run.max_strain


def test_a_failing_error_bar_stops_the_run(repo_root, monkeypatch):
    """An exception while computing the error bar of mu_eff ends the run at once with that exception;
    swallowed, it would read as 'target not reached' and the run would average on to run.max_strain."""
    from granrheo.dem import summary

    calls = []

    def broken(sim):
        calls.append(len(sim.samples.cen))
        raise ZeroDivisionError("broken error bar")

    monkeypatch.setattr(summary, "central_averages", broken)
    with pytest.raises(ZeroDivisionError, match="broken error bar"):
        run(repo_root, 0.5)
    assert len(calls) == 1   # the first check at run.strain, not every sample up to run.max_strain
