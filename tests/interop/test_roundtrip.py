"""Our own run, written as frames (npz, and LAMMPS dumps) and measured again by ``granrheo measure``, gives
the run's own summary and profiles: the importer applies the same estimators to the same observations.

The frames carry the observer's contact forces and sliding flags and the reference profiles of the velocity
fluctuations; what remains are rounding differences (the masses rho pi r^2 against rho pi d^2 / 4, the
top wall's height as the mean of its grains), hence ``rtol = 1e-9``.
"""

import math

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import Simulation
from granrheo.interop.frames import frame_of_system, write_lammps_dumps, write_npz_frame
from granrheo.interop.measure import measure_frames

#: summary keys compared (the statistical averages with their errors)
KEYS = ("I", "nu", "mu_eff", "P", "S", "gamma_dot", "sigma_xx", "sigma_yy", "mu_wall", "Z", "Z_sliding",
        "omega_over_gamma_dot", "dv_over_gamma_dot_d", "dw_over_gamma_dot", "dE_over_E", "f_T",
        "mu_eff_normal_part", "mu_eff_tangential_part", "P_wall", "H_mean")


class Recording(Simulation):
    """A run that keeps every averaging sample as a frame, and the wall forces of its interval."""

    frames: list
    walls: list

    def _observe(self):
        out = super()._observe()
        if self.phase == "average":
            st = self.state
            ts = self.samples.ts
            self.frames.append(frame_of_system(self.sys, u_ref=st.u_ref.copy(), w_ref=st.w_ref.copy(),
                                               bins=np.array(st.bins, dtype=float), L=self.scene.geometry.L))
            fy = ts["P_wall"][-1] * self.scene.geometry.L
            self.walls.append([self.sys.steps, self.sys.time, ts["H"][-1], -ts["mu_wall"][-1] * fy, fy, 0.0,
                               -fy])
        return out


def record(sc, d):
    """Run ``sc`` in ``d`` as a Recording: ``(summary, profiles, frames, wall rows)``."""
    sim = Recording(sc, d)
    sim.frames, sim.walls = [], []
    summary = sim.run()
    with np.load(d / "profiles.npz") as z:
        prof = {k: z[k] for k in z.files}
    return summary, prof, sim.frames, np.array(sim.walls)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, repo_root):
    sc = load_scene(repo_root / "dem" / "plane_shear.toml",
                    ["geometry.n=300", "geometry.L=20", "measure.exclude=2", "drive.I=0.1", "run.strain=1.5",
                     "run.transient_strain=1", "run.samples_per_strain=10", "measure.vtu=false"])
    d = tmp_path_factory.mktemp("run")
    return (sc, *record(sc, d), d)


def _walls_file(path, walls):
    np.savetxt(path, walls, header="Time-averaged data for fix walls\nTimeStep v_tt v_ytop v_fxt v_fyt v_fxb v_fyb",
               comments="# ")


def _compare(summary, measured, prof, out):
    for k in KEYS:
        assert measured[k] == pytest.approx(summary[k], rel=1e-9, abs=1e-12), k
        assert measured[k + "_err"] == pytest.approx(summary[k + "_err"], rel=1e-6, abs=1e-12), k + "_err"
    with np.load(out / "profiles.npz") as z:
        for k in ("y", "u", "nu", "sigma_xx", "sigma_yy", "sigma_xy", "omega", "dv", "Z", "cg_nu", "cg_sigma_xy"):
            np.testing.assert_allclose(z[k], prof[k], rtol=1e-9, atol=1e-12, err_msg=k)
    with np.load(out / "fabric.npz") as z:
        assert z["p"].shape == (18,)


def measure_npz(frames, walls, sc, tmp_path):
    """Write the frames as npz files and the walls as text, measure them: (measured summary, out folder)."""
    paths = []
    for q, fr in enumerate(frames):
        paths.append(tmp_path / f"frame_{q:04d}.npz")
        write_npz_frame(paths[-1], fr)
    _walls_file(tmp_path / "walls.txt", walls)
    out = tmp_path / "measured"
    return measure_frames(paths + [tmp_path / "walls.txt"], sc, out=out), out


def test_npz_frames_round_trip(recorded, tmp_path):
    sc, summary, prof, frames, walls, d = recorded
    m, out = measure_npz(frames, walls, sc, tmp_path)
    assert m["n_samples"] == summary["n_samples"] == len(frames)
    _compare(summary, m, prof, out)


def test_lammps_dumps_round_trip(recorded, tmp_path):
    """The same through the LAMMPS text formats (custom and local dumps in full precision)."""
    sc, summary, prof, frames, walls, d = recorded
    write_lammps_dumps(frames, tmp_path / "grains.dump", tmp_path / "pairs.dump")
    _walls_file(tmp_path / "walls.txt", walls)
    out = tmp_path / "measured"
    # the dumps carry no reference profiles nor sliding flags: fluctuations about the mean profile of all
    # frames, sliding from |T| against mu N_e
    m = measure_frames([tmp_path / "grains.dump", tmp_path / "pairs.dump"], sc, out=out, walls=tmp_path / "walls.txt")
    for k in ("nu", "gamma_dot", "Z", "mu_wall", "P_wall", "H_mean"):
        assert m[k] == pytest.approx(summary[k], rel=1e-9), k
    # the reference profile of the fluctuations (the run's running mean, the final mean here) moves the
    # kinetic stress, a fraction of a per cent of P: mu_eff moved by 1.6e-4 relative, 0.6 % of its error bar
    for k in ("mu_eff", "P", "I", "f_T"):
        assert m[k] == pytest.approx(summary[k], abs=0.05 * summary[k + "_err"]), k
    # and the fluctuations themselves by 0.8 % (the running mean of the run's first samples is off)
    assert m["dv_over_gamma_dot_d"] == pytest.approx(summary["dv_over_gamma_dot_d"], rel=0.02)
    assert m["Z_sliding"] == pytest.approx(summary["Z_sliding"], abs=3 * summary["Z_sliding_err"])


def test_without_forces_says_what_it_left_out(recorded, tmp_path, capsys):
    sc, summary, prof, frames, walls, d = recorded
    write_lammps_dumps(frames, tmp_path / "grains.dump")
    m = measure_frames([tmp_path / "grains.dump"], sc, out=tmp_path / "m")
    assert math.isnan(m["mu_eff"]) and math.isnan(m["P"]) and "mu_eff" in m["source"]["left_out"]
    assert "no contact forces" in m["notes"] and "no contact forces" in capsys.readouterr().err
    # what needs no forces is still measured: nu and the shear rate exactly, Z from the overlaps
    assert m["nu"] == pytest.approx(summary["nu"], rel=1e-9)
    assert m["gamma_dot"] == pytest.approx(summary["gamma_dot"], rel=1e-9)
    assert m["Z"] == pytest.approx(summary["Z"], rel=1e-9)
    assert math.isnan(m["P_wall"])


def test_vtu_frames(recorded, tmp_path):
    """VTU frames (our particles.vtu layout, the time as field data) measure as the npz frames without forces."""
    import meshio

    sc, summary, prof, frames, walls, d = recorded
    paths = []
    for q, fr in enumerate(frames):
        pts = np.zeros((len(fr.kind), 3))
        pts[:, :2] = fr.pos
        vel = np.zeros((len(fr.kind), 3))
        vel[:, :2] = fr.vel
        mesh = meshio.Mesh(pts, [("vertex", np.arange(len(fr.kind)).reshape(-1, 1))],
                           point_data={"radius": fr.rad, "velocity": vel, "omega": fr.omega, "kind": fr.kind},
                           field_data={"time": np.array([fr.time])})
        paths.append(tmp_path / f"f{q:04d}.vtu")
        meshio.write(paths[-1], mesh)
    m = measure_frames(paths, sc)
    assert m["n_samples"] == len(frames) and math.isnan(m["mu_eff"])
    assert m["nu"] == pytest.approx(summary["nu"], rel=1e-9)
    assert m["gamma_dot"] == pytest.approx(summary["gamma_dot"], rel=1e-9)


def test_frames_are_streamed(recorded, tmp_path, monkeypatch):
    """``granrheo measure`` reads the frames one at a time: while it measures LAMMPS dumps no more than three
    frames are alive at once (the first, kept for the run's setup, the one being observed and the one the loop
    lets go), however many the dumps hold; and the summary is that of the frames held in memory."""
    import weakref

    from granrheo.interop import frames as F
    from granrheo.interop.measure import MeasuredRun

    sc, summary, prof, frames, walls, d = recorded
    write_lammps_dumps(frames, tmp_path / "grains.dump", tmp_path / "pairs.dump")
    paths = [tmp_path / "grains.dump", tmp_path / "pairs.dump"]
    alive, most = [], [0]
    load = F.FrameSource._load

    def counting(self, *a, **k):
        fr = load(self, *a, **k)
        alive[:] = [r for r in alive if r() is not None] + [weakref.ref(fr)]
        most[0] = max(most[0], len(alive))
        return fr

    monkeypatch.setattr(F.FrameSource, "_load", counting)
    streamed = MeasuredRun(sc, F.FrameSource(paths, dt=sc.dt)).summary()
    assert len(frames) >= 12 and most[0] <= 3
    held, _ = F.read_frames(paths, dt=sc.dt)
    in_memory = MeasuredRun(sc, held).summary()
    for k in KEYS:
        assert streamed[k] == in_memory[k] or (math.isnan(streamed[k]) and math.isnan(in_memory[k])), k
