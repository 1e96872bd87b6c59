"""LAMMPS-backed tests: our exported decks run in the installed LAMMPS (Debian ``lammps``, ``lmp``) and are
measured by ``granrheo measure``. Skipped, with the reason, when ``lmp`` is not installed (.ci/run installs
it with apt-get)."""

import math
import shutil
import subprocess

import pytest

from granrheo import units
from granrheo.interop.lammps import export_lammps, tsuji_input
from granrheo.interop.measure import measure_frames

from ..dem.test_contact import discretisation_bound

LMP = shutil.which("lmp")
MPIRUN = shutil.which("mpirun")
pytestmark = pytest.mark.skipif(LMP is None, reason="LAMMPS (lmp) is not installed: apt-get install lammps")

#: a small plane-shear cell (150 grains between walls 14 d apart), sheared at I = 0.1 for 15 time units
SMALL = ["geometry.n=150", "geometry.L=10", "measure.exclude=2", "drive.I=0.1", "run.transient_strain=1",
         "run.strain=5", "run.samples_per_strain=20", "measure.vtu=false"]


def lammps(deck, *extra, np_=1):
    cmd = [LMP, "-in", "in.granrheo", "-log", "log.lammps", "-screen", "none", *extra]
    if np_ > 1:
        cmd = [MPIRUN, "--allow-run-as-root", "--oversubscribe", "-np", str(np_), *cmd]
    subprocess.run(cmd, cwd=deck, check=True, timeout=300)


@pytest.fixture(scope="module")
def deck(tmp_path_factory, repo_root):
    d = tmp_path_factory.mktemp("deck")
    export_lammps(repo_root / "dem" / "plane_shear.toml", d, sets=SMALL)
    return d


def measure(deck, out):
    return measure_frames([deck / "grains.dump", deck / "pairs.dump"], deck / "scene.toml", out=out,
                          walls=deck / "walls.txt")


@pytest.fixture(scope="module")
def serial(deck, tmp_path_factory):
    """The deck run on one rank, measured."""
    lammps(deck)
    return measure(deck, tmp_path_factory.mktemp("serial"))


def test_exported_deck_runs_and_measures(deck, serial):
    header = (deck / "in.granrheo").read_text().split("\n\n")[0]
    assert "Coulomb cap" in header and "top wall" in header and "velocities of the damping" in header
    m = serial
    # LAMMPS's wall holds the imposed pressure, and the grains' contact stress balances the wall forces:
    # the central P and mu_eff equal the wall's P_wall and mu_wall within the errors (momentum balance)
    assert m["P_wall"] == pytest.approx(1.0, abs=4 * m["P_wall_err"] + 0.01)
    assert m["P"] == pytest.approx(m["P_wall"], abs=4 * math.hypot(m["P_err"], m["P_wall_err"]))
    assert m["mu_eff"] == pytest.approx(m["mu_wall"], abs=4 * math.hypot(m["mu_eff_err"], m["mu_wall_err"]))
    # a dense sheared packing of the reference material
    assert 0.70 < m["nu"] < 0.85 and 0.2 < m["mu_eff"] < 0.6
    # the top wall moves at the scene's V = I sqrt(P/m) H of the prepared gap (sheared, the gap dilates: 3.7 %)
    assert m["V"] / m["H_mean"] == pytest.approx(0.1, rel=0.1)
    assert m["source"]["contact_forces"] is True and m["n_samples"] >= 10


def test_a_pair_listed_twice_is_counted_once():
    """MPI ranks may each dump a pair that crosses their boundary, in either order: ``attach_pair_block``
    keeps one copy per unordered pair, with the force the first grain of the kept copy exerts on the other."""
    import numpy as np

    from granrheo.interop.frames import Frame, attach_pair_block

    fr = Frame(time=0.0, kind=np.zeros(4, dtype=np.int64), rad=np.full(4, 0.5), pos=np.zeros((4, 2)),
               vel=np.zeros((4, 2)), omega=np.zeros(4), step=0, extra={"ids": np.array([1, 2, 3, 4])})
    ids = np.array([[1, 2], [2, 3], [2, 1], [3, 2], [3, 4]])
    f = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, 0.0], [0.0, -2.0], [3.0, 3.0]])
    attach_pair_block(fr, ids, f)
    key = np.sort(fr.pairs, axis=1)
    assert sorted(map(tuple, key)) == [(0, 1), (1, 2), (2, 3)]
    for (a, b), force in zip(fr.pairs, fr.force):   # the copy kept, either order: -force on its first grain
        k = [q for q, (x, y) in enumerate(ids - 1) if (x, y) == (a, b)][0]
        assert np.array_equal(force, -f[k])


@pytest.mark.skipif(MPIRUN is None, reason="mpirun (openmpi-bin) is not installed")
def test_two_ranks_measure_like_one(deck, tmp_path):
    """The same deck on one and on two MPI ranks over the same 40 frames: every pair of a two-rank frame is
    counted once, and the two runs measure the same packing: Z within 3 joint standard errors (the flows
    differ chaotically; measured on this deck: 1.385 ± 0.137 on one rank, 1.401 ± 0.256 on two, granrheo
    0.1.0, 2026-12-18), and the two-rank run's central P balances its wall within 4 joint errors."""
    import numpy as np

    from granrheo.interop.frames import attach_pairs, read_atoms_dump, read_local_dump

    window = ("-var", "tavg", "4", "-var", "nevery", "180")   # the same transient, 40 frames
    lammps(deck, *window)
    one = measure(deck, tmp_path / "one")
    lammps(deck, *window, np_=2)
    frames = read_atoms_dump(deck / "grains.dump")
    attach_pairs(frames, read_local_dump(deck / "pairs.dump"))
    with_pairs = [fr for fr in frames if fr.pairs is not None]
    assert len(with_pairs) >= 40
    for fr in with_pairs:
        key = np.sort(fr.pairs, axis=1)
        assert len(np.unique(key, axis=0)) == len(key) > 0
    two = measure(deck, tmp_path / "two")
    assert two["Z"] == pytest.approx(one["Z"], abs=3 * math.hypot(one["Z_err"], two["Z_err"]))
    assert two["P"] == pytest.approx(two["P_wall"], abs=4 * math.hypot(two["P_err"], two["P_wall_err"]))


@pytest.mark.parametrize("e", [0.1, 0.5])
def test_tsuji_input_gives_the_restitution(tmp_path, e):
    """A head-on collision of two unequal disks in LAMMPS with our tsuji input: restitution e, within the
    discretisation bound of one collision (tests/dem/test_contact.py: the dashpot's force at the end of the
    contact switches off within a step; 6.6 % at e = 0.1 and dt = tau_c / 70 of this pair)."""
    rho = 1.2565
    m1, m2 = (rho * math.pi * (d / 2) ** 2 for d in (0.9, 1.2))
    frac = 4e-4 / units.collision_time(1e4, e, 2 * m1 * m2 / (m1 + m2))  # tau_c of this pair
    deck = tmp_path
    (deck / "in.granrheo").write_text(f"""dimension 2
units lj
atom_style sphere
atom_modify map array
boundary p p p
comm_modify vel yes
region box block -10 10 -10 10 -0.5 0.5
create_box 1 box
create_atoms 1 single -1.0 0 0
create_atoms 1 single 1.0 0 0
set atom 1 diameter 0.9
set atom 2 diameter 1.2
set group all density/disc 1.2565
set atom 1 vx 0.5
set atom 2 vx -0.5
pair_style granular
pair_coeff * * hooke 1.0e4 {tsuji_input(e):.17g} tangential linear_history 5.0e3 0.0 0.4 damping tsuji
fix 1 all nve/sphere disc
fix 2 all enforce2d
timestep 4e-4
run 10000
variable v1 equal vx[1]
variable v2 equal vx[2]
print "RESULT $(-(v_v1-v_v2))"
""")
    lammps(deck)
    line = [l for l in (deck / "log.lammps").read_text().splitlines() if l.startswith("RESULT")][0]
    assert float(line.split()[1]) == pytest.approx(e, rel=discretisation_bound(e, frac))


#: a small Lees-Edwards cell (120 grains, about 11 d x 11 d) sheared at I = 0.1 for 25 time units
SMALL_LE = ["geometry.n=120", "geometry.L=11", "drive.I=0.1", "run.transient_strain=0.5", "run.strain=2.5",
            "run.samples_per_strain=20", "material.coulomb_normal=total", "measure.vtu=false"]


@pytest.fixture(scope="module")
def le_run(tmp_path_factory, repo_root):
    """The exported Lees-Edwards deck run on one rank, measured."""
    d = tmp_path_factory.mktemp("le_deck")
    export_lammps(repo_root / "dem" / "lees_edwards.toml", d, sets=SMALL_LE)
    lammps(d)
    return d, measure(d, tmp_path_factory.mktemp("le_measured"))


def test_lees_edwards_deck_runs_and_measures(le_run):
    """The triclinic deck: LAMMPS shears the periodic cell (the tilt moves at V and flips), our height law holds
    the imposed sigma_yy, and the contact stress measured from the dumped pair forces is LAMMPS's own virial
    stress (walls.txt: its pressure tensor averaged over each frame interval) within the errors."""
    import numpy as np

    from granrheo.interop.frames import read_walls

    deck, m = le_run
    header = (deck / "in.granrheo").read_text().split("\n\n")[0]
    assert "Lees-Edwards cell" in header and "height control" in header
    assert "xy xz yz" in (deck / "data.granrheo").read_text()[:600]
    assert m["source"]["contact_forces"] is True and m["n_samples"] >= 40
    # the height control: <sigma_yy> = P (LAMMPS's P_yy over the averaging)
    assert m["P_wall"] == pytest.approx(1.0, abs=4 * m["P_wall_err"] + 0.02)
    # our contact stress (plus kinetic) of the dumped frames against LAMMPS's pressure tensor
    assert m["P"] == pytest.approx(m["P_wall"], abs=4 * math.hypot(m["P_err"], m["P_wall_err"]))
    w = read_walls(deck / "walls.txt")
    mu_lmp = -np.mean(w[:, 3]) / np.mean(w[:, 4])  # -sigma_xy / sigma_yy of LAMMPS (fxt = L sigma_xy)
    assert m["mu_eff"] == pytest.approx(mu_lmp, abs=4 * m["mu_eff_err"])
    # the image velocity from the tilts is the deck's V = gamma_dot Ly; the cell shears at about that rate
    assert m["V"] / m["H_mean"] == pytest.approx(0.1, rel=0.05)
    assert m["gamma_dot"] == pytest.approx(m["V"] / m["H_mean"], abs=4 * m["gamma_dot_err"])
    assert 0.70 < m["nu"] < 0.85 and 0.2 < m["mu_eff"] < 0.6
