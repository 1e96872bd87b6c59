"""Each run-time guard fires on a constructed bad case, says what happened in one line, and leaves
``checkpoint_failed.npz`` (readable, with its checksum) in the output folder.

The bad cases bypass the load-time checks of ``Scene.validate`` (``dataclasses.replace`` builds a
scene without validating it) or break the state of a built simulation directly; every case
stops within a few seconds of simulated time on a 120-grain cell.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from pathlib import Path

import numpy as np
import pytest

from granrheo.dem import step as K
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import RunStopped, Simulation, read_checkpoint

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "dem" / "plane_shear.toml"
SMALL = ["geometry.L=10", "geometry.n=120", "measure.exclude=2", "drive.I=0.3", "run.strain=1",
         "run.transient_strain=1", "run.max_transient_strain=2", "measure.fabric=false", "measure.vtu=false"]


def small(**changes):
    """The small cell, with ``section__key=value`` changes applied without validation."""
    sc = load_scene(SCENE, SMALL)
    secs = {}
    for k, v in changes.items():
        sec, key = k.split("__")
        secs.setdefault(sec, {})[key] = v
    return dataclasses.replace(sc, **{s: dataclasses.replace(getattr(sc, s), **kv) for s, kv in secs.items()})


def stop(scene, out: Path, mutate=None) -> tuple[str, dict, Simulation]:
    """Run until a guard stops it; return (message, failed checkpoint, simulation)."""
    sim = Simulation(scene, out)
    if mutate is not None:
        mutate(sim)
    with pytest.raises(RunStopped) as exc:
        sim.run()
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("run stopped at t = "), msg
    assert "phase " in msg
    ck = out / "checkpoint_failed.npz"
    assert ck.exists(), "no checkpoint_failed.npz"
    d = read_checkpoint(ck)  # checksum verified
    assert not (out / "summary.json").exists()
    return msg, d, sim


def finite_state(d: dict) -> bool:
    return all(np.isfinite(d[k]).all() for k in ("sys_pos", "sys_vel"))


def test_nan_in_the_state(tmp_path):
    def poison(sim):
        sim.sys.vel[3, 0] = math.nan

    msg, d, _ = stop(small(), tmp_path, poison)
    assert "NaN or Inf" in msg and "run.dt_over_tau_c" in msg


def test_failed_checkpoint_is_the_last_good_state(tmp_path):
    good = []

    def poison_later(sim):
        for _ in range(3):  # three chunks of the preparation pass every guard
            sim.step()
        good.append(sim.sys.steps)
        sim.sys.vel[3, 0] = math.nan

    msg, d, sim = stop(small(), tmp_path, poison_later)
    assert "NaN or Inf" in msg
    assert finite_state(d)  # not the poisoned state
    assert int(d["sys_ic"][K.I_STEP]) == good[0] < sim.sys.steps


@pytest.mark.parametrize("changes", [
    dict(material__kappa=5.0),                                   # far too soft for the pressure
    dict(run__dt_over_tau_c=1.0, material__e=0.9),              # time step beyond the elastic limit
    dict(run__dt_over_tau_c=0.2, material__e=0.01),             # strongly damped, explicit dashpot unstable
])
def test_overlap_guard(tmp_path, changes):
    msg, d, sim = stop(small(**changes), tmp_path)
    assert "exceeded run.max_overlap" in msg and "d exceeded" in msg
    assert sim.sys.sc[K.S_HMAX] > sim.scene.run.max_overlap
    assert finite_state(d)


def test_collapsed_packing_overflows_the_neighbour_list(tmp_path):
    def collapse(sim):
        n = sim.n
        rng = np.random.default_rng(0)
        sim.sys.pos[:n, 0] = 5.0 + rng.uniform(-0.1, 0.1, n)
        sim.sys.pos[:n, 1] = 5.0 + rng.uniform(-0.1, 0.1, n)

    msg, d, _ = stop(small(), tmp_path, collapse)
    assert "neighbour list overflowed" in msg


def test_grain_escaped_through_a_wall(tmp_path):
    def push_out(sim):
        sim.sys.pos[0, 1] = -3.0

    msg, d, _ = stop(small(), tmp_path, push_out)
    assert "escaped through a wall" in msg
    assert d["sys_pos"][0, 1] < -1.0


def test_top_wall_ran_away(tmp_path):
    def lift(sim):
        sim.sys.sc[K.S_YW] = 1e4  # far above the grains: the pressure-controlled wall has lost them

    msg, d, _ = stop(small(), tmp_path, lift)
    assert "top wall ran away" in msg and "drive.I" in msg


def test_max_steps_guard_and_the_command_line(tmp_path):
    msg, d, sim = stop(small(run__max_steps=20000), tmp_path / "api")
    assert "run.max_steps = 20000 reached" in msg
    assert sim.sys.steps >= 20000 and finite_state(d)
    # through granrheo run: exit code 3, one line naming the checkpoint. The budget check at load time
    # counts only the strain (at least 2 / (0.3 dt) = 12100 steps), the preparation takes more.
    from granrheo import cli

    out = tmp_path / "cli"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main(["run", str(SCENE), "--out", str(out), "--quiet"]
                      + [f"--set={s}" for s in SMALL + ["run.max_steps=13000"]])
    lines = err.getvalue().strip().splitlines()
    assert rc == 3 and len(lines) == 1, err.getvalue()
    assert "run.max_steps = 13000 reached" in lines[0] and "checkpoint_failed.npz" in lines[0]
    assert read_checkpoint(out / "checkpoint_failed.npz")


INCLINE = ROOT / "dem" / "inclined_plane.toml"


def _incline():
    return load_scene(INCLINE, ["geometry.L=10", "geometry.n=100", "measure.exclude=1", "run.strain=1",
                                "measure.vtu=false"])


def test_kinetic_energy_blow_up_guard(tmp_path):
    """A grain launched at 1000 sqrt(P/m) off the free surface: far beyond every velocity scale."""
    def launch(sim):
        top = int(np.argmax(sim.sys.pos[: sim.n, 1]))
        sim.sys.vel[top, 1] = 1.0e3

    msg, d, _ = stop(_incline(), tmp_path, launch)
    assert "kinetic energy blow-up" in msg and "run.dt_over_tau_c" in msg


def test_grain_lost_through_the_base_guard(tmp_path):
    def sink(sim):
        sim.sys.pos[0, 1] = -5.0

    msg, d, _ = stop(_incline(), tmp_path, sink)
    assert "escaped through a wall" in msg
