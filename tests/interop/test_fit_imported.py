"""``granrheo fit`` calibrates, unchanged, from a sweep-shaped folder of measured points
(``granrheo measure ... --sweep DIR``): hand-built lattice frames whose stresses, solid fraction and shear
rate follow ``nu = 0.85 - 0.3 I`` and ``mu_eff = 0.25 + 1.1 I`` (P = 1, scatter 0.005 in the bond forces)
give back those laws within their errors.
"""

import math

import numpy as np
import pytest

from granrheo.dem.scene import load_scene
from granrheo.fit.calibrate import calibrate
from granrheo.interop.frames import write_npz_frame
from granrheo.interop.measure import measure_frames

from .lattice import NX, NY, lattice_frame


def test_fit_from_measured_points(repo_root, tmp_path):
    sc = load_scene(repo_root / "dem" / "plane_shear.toml",
                    ["grains.polydispersity=0", f"geometry.L={NX}", f"geometry.n={NX * NY}", "measure.exclude=1",
                     "measure.vtu=false"])
    rng = np.random.default_rng(4)
    sweep = tmp_path / "sweep"
    for I in (0.02, 0.05, 0.08, 0.12, 0.16, 0.2):
        nu = 0.85 - 0.3 * I
        rad = math.sqrt(nu / math.pi)  # one disk per unit cell
        mu = 0.25 + 1.1 * I
        paths = []
        for k in range(12):
            f, g = 1.0 + 0.005 * rng.standard_normal(2)
            t = -mu * (1.0 + 0.005 * rng.standard_normal())
            fr = lattice_frame(f, t, t, g, time=float(k), rad=rad, gd=I)
            paths.append(tmp_path / f"I{I}_{k:02d}.npz")
            write_npz_frame(paths[-1], fr)
        measure_frames(paths, sc, out=sweep / f"I{I}", sweep=sweep)
    res = calibrate(sweep, law="linear", figures=False)
    law = res["law"]
    dil, fr = law["dilatancy"], law["friction"]
    assert dil["nu_max"] == pytest.approx(0.85, abs=3 * dil["nu_max_err"] + 1e-6)
    assert dil["a"] == pytest.approx(0.3, abs=3 * dil["a_err"] + 1e-5)
    assert fr["mu_min"] == pytest.approx(0.25, abs=3 * fr["mu_min_err"])
    assert fr["b"] == pytest.approx(1.1, abs=3 * fr["b_err"])
