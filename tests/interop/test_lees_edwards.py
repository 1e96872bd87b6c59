"""The Lees-Edwards cell through ``granrheo measure``: our own run written as frames (npz, and LAMMPS dumps with
the triclinic box of the exported decks) gives the run's summary again, and a hand-built sheared lattice with
known bond forces, written as a triclinic LAMMPS dump, gives its known stress.

In a Lees-Edwards frame the pairs are taken with the image offset (the tilt ``xy`` of LAMMPS's box is our
offset: the image one period up at ``x + xy``) and every grain and contact counts once over the cell
``[0, Ly)`` (``observers.add_contact`` with the periodic images in y). The round trip's frames carry the
observer's forces, so only rounding is left (``rtol = 1e-9``, as tests/interop/test_roundtrip.py).
"""

import math

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.interop.frames import Frame, write_lammps_dumps, write_npz_frame
from granrheo.interop.measure import measure_frames

from .test_roundtrip import measure_npz, record

#: summary keys of a Lees-Edwards run compared (no wall friction in this cell)
KEYS = ("I", "nu", "mu_eff", "P", "S", "gamma_dot", "sigma_xx", "sigma_yy", "Z", "Z_sliding",
        "omega_over_gamma_dot", "dv_over_gamma_dot_d", "dw_over_gamma_dot", "dE_over_E", "f_T",
        "mu_eff_normal_part", "mu_eff_tangential_part", "P_wall", "H_mean")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, repo_root):
    sc = load_scene(repo_root / "dem" / "lees_edwards.toml",
                    ["geometry.n=200", "geometry.L=14", "drive.I=0.1", "run.strain=1", "run.transient_strain=0.5",
                     "run.samples_per_strain=12", "material.coulomb_normal=total", "measure.vtu=false"])
    return (sc, *record(sc, tmp_path_factory.mktemp("le_run")))


def _compare(summary, measured, prof, out, keys=KEYS):
    for k in keys:
        assert measured[k] == pytest.approx(summary[k], rel=1e-9, abs=1e-12), k
        assert measured[k + "_err"] == pytest.approx(summary[k + "_err"], rel=1e-6, abs=1e-12), k + "_err"
    with np.load(out / "profiles.npz") as z:
        for k in ("y", "u", "nu", "sigma_xx", "sigma_yy", "sigma_xy", "omega", "Z"):
            np.testing.assert_allclose(z[k], prof[k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_npz_frames_round_trip(recorded, tmp_path):
    sc, summary, prof, frames, walls = recorded
    assert all(fr.extra["ly"] > 0 for fr in frames)
    # the cell is sheared across its boundary: some recorded contacts pair a grain with an image
    fr = frames[-1]
    dy = fr.pos[fr.pairs[:, 1], 1] - fr.pos[fr.pairs[:, 0], 1]
    assert np.any(np.abs(dy) > 0.5 * fr.extra["ly"])
    m, out = measure_npz(frames, walls, sc, tmp_path)
    assert m["n_samples"] == summary["n_samples"] == len(frames)
    _compare(summary, m, prof, out)
    # V: the mean image velocity of the frames (gamma_dot Ly, following the height), in the run's summary too
    assert m["V"] == pytest.approx(np.mean([fr.extra["vle"] for fr in frames]), rel=1e-12)
    assert summary["V"] == pytest.approx(m["V"], rel=1e-9)


def test_the_summary_V_is_the_image_velocity_that_the_run_imposed(recorded):
    """The pressure-controlled cell keeps gamma_dot = V / Ly: its image moves at gamma_dot Ly(t), so the
    summary's ``V`` is the imposed rate times the mean height, not the prepared cell's velocity."""
    sc, summary, prof, frames, walls = recorded
    rate = sc.drive.I * math.sqrt(sc.drive.P)           # the imposed gamma_dot of an I-driven cell
    Ly = np.array([fr.extra["ly"] for fr in frames])
    assert np.ptp(Ly) > 0                                # the height moved during the averaging
    assert summary["V"] == pytest.approx(rate * Ly.mean(), rel=1e-9)
    assert summary["V"] == pytest.approx(rate * summary["H_mean"], rel=0.05)


def test_triclinic_dumps_round_trip(recorded, tmp_path):
    """The same through LAMMPS's text formats with the triclinic box (tilt xy = our offset), without the reference
    profiles or sliding flags (fluctuations about the mean profile of all frames, sliding from the forces), and
    without a walls file: P_wall is then each frame's sigma_yy (contact plus kinetic) over the cell."""
    sc, summary, prof, frames, walls = recorded
    write_lammps_dumps(frames, tmp_path / "grains.dump", tmp_path / "pairs.dump")
    head = (tmp_path / "grains.dump").read_text().split("ITEM: ATOMS")[0]
    assert "BOX BOUNDS xy xz yz pp pp pp" in head
    m = measure_frames([tmp_path / "grains.dump", tmp_path / "pairs.dump"], sc, out=tmp_path / "m")
    for k in ("nu", "gamma_dot", "Z"):
        assert m[k] == pytest.approx(summary[k], rel=1e-9), k
    # the kinetic stress about the final mean profile instead of the run's running mean: a fraction of a
    # per cent of P (as the walled round trip), far inside the error bars
    for k in ("mu_eff", "P", "I", "S"):
        assert m[k] == pytest.approx(summary[k], abs=0.05 * summary[k + "_err"]), k
    # sigma_yy of the sampled instants against the step's sigma_yy averaged over each interval: the same mean
    assert m["P_wall"] == pytest.approx(summary["P_wall"], abs=3 * math.hypot(m["P_wall_err"], summary["P_wall_err"]))
    # the image velocity from the offsets' rate (the dumps do not record it): V = gamma_dot Ly on average
    assert m["V"] == pytest.approx(np.mean([fr.extra["vle"] for fr in frames]), rel=1e-3)


#: the sheared lattice: NX x NY touching disks on the unit square lattice filling the cell, frames STEPS time
#: steps apart, between which the offset advances by SHIFT lattice spacings
NX, NY, STEPS, SHIFT = 8, 6, 1000, 3


def lattice_rate(dt):
    """The shear rate of the lattice frames with time step ``dt``: ``V = SHIFT / (STEPS dt) = gamma_dot NY``."""
    return SHIFT / (STEPS * dt) / NY


def sheared_lattice(f, t, s, g, k, dt):
    """Frame ``k``: every horizontal bond carries the force ``(f, t)``, every vertical one ``(s, g)`` (exerted by the
    left / lower grain); the top row's vertical bonds go to the bottom row's images one period up, shifted by
    the offset ``off = V k DT`` (a whole number of spacings, so that the images continue the lattice).
    Positions as LAMMPS dumps them: x wrapped into the sheared parallelogram (from ``off y / Ly``), and two
    bottom-row grains one period up, outside the box (LAMMPS wraps atoms only when it rebuilds its lists), at
    their image's place with their image's velocity."""
    ly = float(NY)
    GD = lattice_rate(dt)
    V = GD * ly
    off = (SHIFT * k + 0.5 * NX) % NX - 0.5 * NX  # LAMMPS's tilt, in [-L/2, L/2)
    pos = np.array([[c + 0.5, r + 0.5] for r in range(NY) for c in range(NX)])
    idx = np.arange(NX * NY).reshape(NY, NX)
    pairs, force = [], []
    for r in range(NY):
        for c in range(NX):
            pairs.append((idx[r, c], idx[r, (c + 1) % NX]))
            force.append((f, t))
            if r < NY - 1:
                pairs.append((idx[r, c], idx[r + 1, c]))
            else:  # the image of the bottom-row grain at x - off sits above (c + 0.5) one period up
                pairs.append((idx[r, c], idx[0, int(round(c - off)) % NX]))
            force.append((s, g))
    N = len(pos)
    vel = np.zeros((N, 2))
    vel[:, 0] = GD * pos[:, 1]
    shown, shown_vel = pos.copy(), vel.copy()
    lo = off * pos[:, 1] / ly
    shown[:, 0] = lo + np.mod(pos[:, 0] - lo, NX)
    for q in (1, 4):  # bottom-row grains shown one period up
        shown[q] += (off, ly)
        shown_vel[q, 0] += V
    return Frame(time=k * STEPS * dt, step=k * STEPS, kind=np.zeros(N, dtype=np.int64), rad=np.full(N, 0.5005),
                 pos=shown, vel=shown_vel, omega=np.zeros(N), pairs=np.array(pairs), force=np.array(force, float),
                 extra={"ly": ly, "off": off, "L": float(NX)})


def test_stress_of_a_sheared_lattice(repo_root, tmp_path):
    """The contact stress of a uniform lattice over the whole cell, bonds across the shifted boundary included:
    ``sigma_xx = f``, ``sigma_yy = g``, ``sigma_xy = (t + s) / 2`` (``sum l (x) F / A`` per cell of area 1, as
    tests/interop/test_stress.py), Z = 4 for every grain; the rows at the slab centres move on ``u = gd y``,
    so the fluctuations and the kinetic stress vanish (the grains dumped outside the box are brought back with
    their velocity less V, which the measure takes from the rate of the tilts)."""
    sc = load_scene(repo_root / "dem" / "lees_edwards.toml",
                    ["grains.polydispersity=0", f"geometry.L={NX}", f"geometry.n={NX * NY}", "measure.vtu=false",
                     "measure.cg_width=0"])
    rng = np.random.default_rng(3)
    f = 1.0 + 0.1 * rng.standard_normal(6)
    g = 1.2 + 0.1 * rng.standard_normal(6)
    t, s = -0.3, -0.2
    frames = [sheared_lattice(f[k], t, s, g[k], k, sc.dt) for k in range(6)]
    write_lammps_dumps(frames, tmp_path / "grains.dump", tmp_path / "pairs.dump")
    m = measure_frames([tmp_path / "grains.dump", tmp_path / "pairs.dump"], sc)
    assert m["sigma_xx"] == pytest.approx(f.mean(), rel=1e-9)
    assert m["sigma_yy"] == pytest.approx(g.mean(), rel=1e-9)
    assert m["sigma_xy"] == pytest.approx(0.5 * (t + s), rel=1e-9)
    assert m["mu_eff"] == pytest.approx(-0.5 * (t + s) / (0.5 * (f.mean() + g.mean())), rel=1e-9)
    GD = lattice_rate(sc.dt)
    assert m["Z"] == pytest.approx(4.0) and m["gamma_dot"] == pytest.approx(GD, rel=1e-9)
    assert m["V"] == pytest.approx(GD * NY, rel=1e-9)  # the offsets' rate, over the box flips
    # the solid fraction of the lattice: pi r^2 per unit cell
    assert m["nu"] == pytest.approx(math.pi * 0.5005**2, rel=1e-9)
    # no walls file: the cell's sigma_yy of each frame
    assert m["P_wall"] == pytest.approx(g.mean(), rel=1e-9)
    # a wrong offset puts the top row's partners elsewhere: their bonds no longer overlap and drop out
    bad = [sheared_lattice(f[k], t, s, g[k], k, sc.dt) for k in range(6)]
    for fr in bad:
        fr.extra["off"] = 0.0
    write_lammps_dumps(bad, tmp_path / "bad.dump", tmp_path / "badpairs.dump")
    w = measure_frames([tmp_path / "bad.dump", tmp_path / "badpairs.dump"], sc)
    assert w["Z"] < 4.0 - 1.0 / NY


def test_lees_edwards_frames_need_the_cell(repo_root, tmp_path):
    from granrheo.config import ConfigError

    sc = load_scene(repo_root / "dem" / "lees_edwards.toml",
                    ["grains.polydispersity=0", f"geometry.L={NX}", f"geometry.n={NX * NY}"])
    fr = sheared_lattice(1.0, 0.0, 0.0, 1.0, 1, sc.dt)
    fr.extra = {}
    write_npz_frame(tmp_path / "f.npz", fr)
    with pytest.raises(ConfigError, match="lees-edwards"):
        measure_frames([tmp_path / "f.npz"], sc)
