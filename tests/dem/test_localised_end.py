"""A plane-shear run whose centre does not shear (a crystallised block sliding at the walls, e.g. the
monodisperse packing of docs/paper.md) still ends: its strain is counted with the central rate floored
at ``LOCALISED_RATE_FLOOR`` times the nominal V / H, in the averaging as in the transient (the summary
then flags it ``localised`` from its profiles). The still centre is imposed here by a central rate of 1e-6 V / H on a
small cell (n = 200, L = 10 d; a few seconds once numba's cache is loaded)."""

import pytest

from granrheo.dem import simulation as S
from granrheo.dem.scene import load_scene
from granrheo.dem.summary import time_series

SETS = ["geometry.L=10", "geometry.n=200", "measure.exclude=2", "measure.vtu=false", "drive.I=0.1",
        "run.strain=0.1", "run.transient_strain=0.05", "run.max_transient_strain=0.1"]


def test_a_still_centre_ends_its_averaging(tmp_path, monkeypatch, repo_root):
    """Without the floor the averaging would count no strain and never end (run.max_steps turns that
    into a RunStopped failure here instead of a hang)."""
    monkeypatch.chdir(repo_root)
    monkeypatch.setattr(S.Simulation, "_central_rate", lambda self, mvx, m: 1e-6 * self._nominal_rate())
    sim = S.Simulation(load_scene("dem/plane_shear.toml", SETS + ["run.max_steps=2000000"]), tmp_path / "run")
    summary = sim.run()
    counted = summary["strain_averaged_nominal"]  # run.strain, overshot by the last sample interval
    assert sim.state.phase == "done" and 0.1 <= counted < 0.2
    # the averaging lasted the counted strain / floor in nominal strain: its samples, one per
    # 1 / run.samples_per_strain of counted strain, span one interval less
    ts = time_series(sim)
    t = ts["t"][ts["phase"] == 2]
    rate = S.LOCALISED_RATE_FLOOR * sim._nominal_rate()
    interval = 1.0 / sim.scene.run.samples_per_strain / rate
    assert t[-1] - t[0] == pytest.approx(counted / rate - interval, rel=0.05)
