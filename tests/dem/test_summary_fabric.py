"""The sign of zeta_T and f_T (MODEL.md: the seed paper's T, positive when it turns the grain
counterclockwise) on hand-built contacts with known forces.

The lattice of tests/interop/lattice.py: every horizontal bond (normal phi = 0) carries the force
``(f, t)`` exerted by the left grain on the right one, every vertical bond (phi = pi/2) the force
``(s, g)`` of the lower grain on the upper one. The right grain of a horizontal bond feels ``(f, t)``
at its left edge ``(-a/2, 0)``: torque ``-t a / 2``, so the paper's ``T = -t`` there; the upper grain
of a vertical bond feels ``(s, g)`` at its bottom ``(0, -a/2)``: torque ``+s a / 2``, ``T = +s``. With
``f = g`` the normal forces are isotropic, ``S = -sigma_xy = -(t + s) / 2`` and ``P = f``, so the whole
friction is carried by the tangential forces: ``zeta_T / zeta_N = -(t + s) / (2 f)`` at phi = 0 and
``+(t + s) / (2 f)`` at pi/2, i.e. ``f_T cos 2phi`` with ``f_T = mu = S / P > 0`` when the tangential
forces resist the shear. The 18 fabric bins put the two orientations at the bin centres 5 and 95
degrees, where ``cos 2phi = +-cos 10deg``: the least-squares amplitude is ``mu / cos 10deg``.
"""

import math

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.dem.summary import fabric_distributions
from granrheo.interop.measure import MeasuredRun

from ..interop.lattice import NX, NY, lattice_frame


@pytest.fixture
def scene(repo_root):
    return load_scene(repo_root / "dem" / "plane_shear.toml",
                      ["grains.polydispersity=0", f"geometry.L={NX}", f"geometry.n={NX * NY}", "measure.exclude=1",
                       "measure.vtu=false"])


@pytest.mark.parametrize("t, s", [(-0.3, -0.2), (0.25, 0.05)])
def test_f_T_has_the_sign_of_the_tangential_shear_resistance(scene, t, s):
    f = g = 1.0
    run = MeasuredRun(scene, [lattice_frame(f, t, s, g, time=float(k)) for k in range(4)])
    out = run.summary()
    mu = -(t + s) / (f + g)                      # S / P of the lattice
    assert out["sigma_xy"] == pytest.approx(0.5 * (t + s), rel=1e-12)
    half_bin = 0.5 * math.pi / 18
    assert out["f_T"] == pytest.approx(mu / math.cos(2 * half_bin), rel=1e-9)
    assert math.copysign(1.0, out["f_T"]) == math.copysign(1.0, mu)
    # the tangential part carries all of mu (normal forces isotropic); branch-weighted exactly, from the
    # binned distributions up to the bin-centre factor cos(10 deg) / sinc(10 deg)
    assert out["mu_eff_tangential_part_exact"] == pytest.approx(mu, rel=1e-12)
    sinc = math.sin(2 * half_bin) / (2 * half_bin)
    assert out["mu_eff_tangential_part"] == pytest.approx(mu * math.cos(2 * half_bin) / sinc, rel=1e-9)
    assert out["mu_eff_normal_part"] == pytest.approx(0.0, abs=1e-12)


def test_zeta_T_is_positive_for_counterclockwise_torques(scene):
    # horizontal bonds only tangentially loaded downwards (t < 0): the right grain turns counterclockwise
    run = MeasuredRun(scene, [lattice_frame(1.0, -0.3, 0.0, 1.0, time=float(k)) for k in range(2)])
    phi, p, zN, zT = fabric_distributions(np.sum(run.samples.fab, axis=0))
    dphi = phi[1] - phi[0]
    assert zT[0] * dphi == pytest.approx(+0.3 / 2.0)     # T = -t = +0.3 on half the contacts, <N> = 1
    assert np.all(zT[1:] == 0.0)
