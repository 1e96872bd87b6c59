from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


class _GravityRuns(dict):
    """name -> (scene, summary, profiles, run folder): the quick preset's gravity flows, each run once per
    test session, when first asked for (tests/dem/test_gravity_flows.py, tests/test_validation.py)."""

    def __init__(self, factory):
        super().__init__()
        self.factory = factory

    def __missing__(self, name):
        import numpy as np

        from granrheo import presets
        from granrheo.dem.scene import load_scene
        from granrheo.dem.simulation import Simulation

        path, sets = presets.gravity_scene("quick", name)
        sc = load_scene(path, sets)
        d = self.factory.mktemp(name)
        summary = Simulation(sc, d).run()
        with np.load(d / "profiles.npz") as z:
            self[name] = (sc, summary, {k: z[k] for k in z.files}, d)
        return self[name]


@pytest.fixture(scope="session")
def gravity_runs(tmp_path_factory):
    return _GravityRuns(tmp_path_factory)


@pytest.fixture(scope="session")
def paper(repo_root):
    """benchmarks/paper.py as a module (the seed paper's measurements; tests of its analysis helpers)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("paper_benchmark", repo_root / "benchmarks" / "paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
