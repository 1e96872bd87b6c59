"""The threaded step (``run.threads > 1``): the same physics as one thread, reproducible, and no race.

Each thread owns a contiguous range of owners and adds forces directly only to grains no other thread
writes, spilling the rest (partners across the boundary, wall grains) into buffers added in thread
order (``granrheo.dem.step.forces_threaded``). So the forces equal the one-thread forces up to the order
of additions (rounding), a threaded run is bit-reproducible for a given number of threads, and does not
depend on where its chunks end.
"""

from dataclasses import replace

import numpy as np
import pytest

from granrheo.dem import step as K
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation
from granrheo.dem.variant import features_of

from .helpers import prepared


@pytest.fixture(scope="module")
def sheared_state(repo_root):
    """A sheared one-thread system; each test runs copies of it (``System.variant``)."""
    s = prepared(repo_root, "dem/plane_shear.toml",
                 ["geometry.L=20", "geometry.n=400", "drive.I=0.1", "measure.exclude=1"])
    s.advance(2000)
    return s


@pytest.mark.parametrize("blocked", [False, True])
@pytest.mark.parametrize("threads", [2, 3])
def test_threaded_forces_equal_one_thread(sheared_state, threads, blocked, monkeypatch):
    """Below ``step.FLAT_MIN`` flowing grains the threads run the loop over owners; ``blocked``: the blocked
    force loop of larger systems, here with ``FLAT_MIN`` lowered to 0 (one thread and threads alike)."""
    if blocked:
        monkeypatch.setattr(K, "FLAT_MIN", 0)
    one, many = sheared_state.variant(threads=1), sheared_state.variant(threads=threads)
    assert one._flags()[-1] == many._flags()[-1] == blocked
    assert many.features.threads == threads
    one.advance(1)
    many.advance(1)
    scale = np.abs(one.force).max()
    assert scale > 0
    np.testing.assert_array_equal(one.pos, many.pos)  # the drift does not depend on the forces' order
    np.testing.assert_allclose(many.force, one.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(many.torque, one.torque, rtol=0, atol=1e-12 * np.abs(one.torque).max())
    np.testing.assert_allclose(many.sc, one.sc, rtol=1e-12, atol=1e-12)  # wall sums, pressure control


def test_threaded_run_is_reproducible_and_chunking_independent(sheared_state):
    runs = []
    for chunks in ([400], [1, 7, 192, 200], [400]):
        s = sheared_state.variant(threads=2)
        for c in chunks:
            s.advance(c)
        runs.append((s.pos.copy(), s.vel.copy(), s.omega.copy(), s.force.copy(), s.delta[:s.npairs].copy()))
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            np.testing.assert_array_equal(a, b)


def test_fixed_gap_scene_runs_threaded(repo_root):
    """A fixed-gap scene is compacted with the pressure-controlled wall, then its gap is held: both
    changes of the wall switch keep every other switch, ``run.threads`` included."""
    sim = Simulation(load_scene(repo_root / "dem/plane_shear.toml",
                                ["geometry.L=16", "geometry.n=150", "measure.exclude=2", "drive.I=0.2",
                                 "drive.pressure_control=false", "run.threads=2"]))
    target = features_of(sim.scene)
    assert target.wall == K.WALL_DRIVEN and target.threads == 2
    assert sim.sys.features == replace(target, wall=K.WALL_PRESSURE)   # the preparation
    sim.run_until("transient")
    assert sim.sys.features == target                                   # the shear at a fixed gap
    H = sim.H
    sim.step()
    assert sim.H == H


def test_threads_is_a_scene_key(repo_root):
    from granrheo.config import ConfigError

    sc = load_scene(repo_root / "dem/plane_shear.toml", ["run.threads=2"])
    assert features_of(sc).threads == 2
    with pytest.raises(ConfigError, match="run.threads"):
        load_scene(repo_root / "dem/plane_shear.toml", ["run.threads=0"])
