"""The importer's contact stress, coordination and fabric against hand-built frames with known forces.

A square lattice of touching monodisperse disks (spacing a = 1, radius 0.5005) between two wall rows,
every horizontal bond carrying the force (f, t) and every vertical bond (s, g) exerted by the lower/left
grain on the other: the contact stress of a uniform lattice is, in any slab, ``sigma_xx = f / a``,
``sigma_yy = g / a``, ``sigma_xy = (t + s) / (2 a)`` (symmetrised ``sum l (x) F / A`` per cell of area
``a^2``); the grains move on the linear profile ``u = GD y`` that the frames give as the reference of
the fluctuations (no kinetic part); every grain has Z = 4 contacts.
"""

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.interop.measure import MeasuredRun

from .lattice import GD, NX, NY, lattice_frame

@pytest.fixture
def scene(repo_root):
    return load_scene(repo_root / "dem" / "plane_shear.toml",
                      ["grains.polydispersity=0", f"geometry.L={NX}", f"geometry.n={NX * NY}", "measure.exclude=1",
                       "measure.vtu=false"])


def test_stress_of_a_lattice_with_known_forces(scene):
    rng = np.random.default_rng(2)
    f = 1.0 + 0.1 * rng.standard_normal(8)
    g = 1.2 + 0.1 * rng.standard_normal(8)
    t, s = -0.3, -0.2
    frames = [lattice_frame(f[k], t, s, g[k], time=float(k)) for k in range(8)]
    out = MeasuredRun(scene, frames).summary()
    # compressive positive: a repulsive bond pushes j away along l, so l . F > 0
    assert out["sigma_xx"] == pytest.approx(f.mean(), rel=1e-12)
    assert out["sigma_yy"] == pytest.approx(g.mean(), rel=1e-12)
    assert out["sigma_xy"] == pytest.approx(0.5 * (t + s), rel=1e-12)
    P = 0.5 * (f.mean() + g.mean())
    assert out["P"] == pytest.approx(P, rel=1e-12)
    assert out["mu_eff"] == pytest.approx(-0.5 * (t + s) / P, rel=1e-12)
    assert out["Z"] == pytest.approx(4.0) and out["Z_sliding"] == 0.0
    assert out["gamma_dot"] == pytest.approx(GD, rel=1e-12)
    assert out["I"] == pytest.approx(GD / np.sqrt(P), rel=1e-12)
    # the error of sigma_xx is that of the mean of the 8 independent frame values
    assert out["sigma_xx_err"] == pytest.approx(f.std(ddof=1) / np.sqrt(8), rel=0.5)
    # the top wall carries the vertical bonds of the last row: P_wall = g (force per length over L = NX)
    assert out["P_wall"] == pytest.approx(g.mean(), rel=1e-12)


def test_sliding_and_fabric(scene):
    frames = [lattice_frame(1.0, -0.3, 0.0, 1.0, time=float(k), slide=1) for k in range(4)]
    out = MeasuredRun(scene, frames).summary()
    assert out["Z_sliding"] == pytest.approx(4.0) and out["M"] == pytest.approx(1.0)
    # sliding from the forces when the source does not say: |T| = 0.3 < mu N_e = 0.4 x 1e4 x 0.001
    for fr in frames:
        fr.sliding = None
    assert MeasuredRun(scene, frames).summary()["Z_sliding"] == 0.0
    # the fabric: half the contacts at phi = 0, half at pi/2, with the tangential forces at phi = 0 only
    with np.errstate(all="ignore"):
        from granrheo.dem.summary import fabric_distributions

    phi, p, zN, zT = fabric_distributions(np.sum(MeasuredRun(scene, frames).samples.fab, axis=0))
    assert p[0] * (phi[1] - phi[0]) == pytest.approx(0.5)
    assert zT[0] * (phi[1] - phi[0]) == pytest.approx(+0.3 / 2.0)
