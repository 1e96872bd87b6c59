"""granrheo.fit.fluidity: the fluidity measured on profiles, the local check of the fluidity equation,
the creep tail.

Synthetic "DEM" profiles are made from a nonlocal continuum solve of shear with gravity (A = 0.6,
Kamrin-Henann form, the shipped law) on the DEM's coarse-grained grid (0.25 d, kernel width 1 d), with
velocity errors of 1e-5 (no noise). On such profiles:

* ``fluidity_profile`` must return the solver's own ``g`` to 3 % where the layer shears (the central
  difference over +-1 d of a smooth profile; measured 2.0 / 0.9 / 0.5 % at most for A = 0.3 / 0.6 / 1);
* ``local_A`` must return the amplitude of the solve to 15 %: measured 0.339 / 0.628 / 0.958 for
  A = 0.3 / 0.6 / 1.0 (+13 / +5 / -4 %: the second difference of g over +-1 d is coarse where g varies
  over a few d, as it does for small A), and the estimates must be ordered as the amplitudes (the check
  tells them apart);
* ``creep_tail`` on an exponential creep profile ``u - u_b = u_y exp((y - y_y) / xi)`` with xi = 3 d and
  mu_s - mu = 0.04 below the yield height (20 d) must return xi to 2 % and A_creep = xi sqrt(0.04) = 0.6
  (its velocity is measured from the lowest point, which creeps too: a tail of 6.7 xi keeps that bias
  below 1 %).
"""

import math

import numpy as np
import pytest

from granrheo.fit import fluidity as F
from granrheo.laws import load_law


@pytest.fixture(scope="module")
def law(repo_root):
    return load_law(repo_root / "continuum" / "laws" / "dem_reference" / "LAW.json")


def _synthetic(law, A):
    from granrheo.continuum.solve import solve_in_memory

    case = {"flow": {"kind": "shear_gravity", "H": 20.0, "V": 1.5, "P_wall": 1.0, "gravity": 0.05},
            "density": {"mode": "dilatancy"}, "mesh": {"n": 192, "order": 2, "grading": "uniform"},
            "solver": {"model": "nonlocal", "delta": 1e-10}, "nonlocal": {"A": A}}
    _, c = solve_in_memory(case, law)
    y = np.arange(0.0, 20.0 + 1e-9, 0.25)
    p = {"cg_y": y, "cg_width": np.array(1.0)}
    for k in ("u", "mu", "P", "nu"):
        p[f"cg_{k}"] = np.interp(y, c["y"], c[k])
    p["cg_u_err"] = np.full(y.size, 1e-5)
    p["cg_mu_err"] = np.zeros(y.size)
    return p, c


def test_fluidity_profile_and_local_A_recover_the_solver(law):
    found = {}
    for A in (0.3, 0.6, 1.0):
        p, c = _synthetic(law, A)
        fp = F.fluidity_profile(p)
        g_true = np.interp(fp["y"], c["y"], c["g"])
        sel = np.isfinite(fp["g"]) & (g_true > 0.05 * g_true.max())
        assert sel.sum() > 20
        assert np.max(np.abs(fp["g"][sel] / g_true[sel] - 1)) < 0.03, A
        res = F.local_A(p, law)
        assert res["n_points"] >= 5, (A, res["n_points"])
        assert abs(res["A"] - A) < 0.15 * A, (A, res["A"])
        found[A] = res["A"]
    assert found[0.3] < found[0.6] < found[1.0]


def test_creep_tail_recovers_an_exponential_decay(law):
    mu_s = law.friction.mu_static
    y = np.arange(0.0, 26.0 + 1e-9, 0.25)
    y_y, xi, ub, uy = 20.0, 3.0, 0.01, 0.05
    u = np.where(y <= y_y, ub + uy * np.exp((y - y_y) / xi), ub + uy + 0.2 * (y - y_y))
    mu = np.where(y <= y_y, mu_s - 0.04, mu_s + 0.05)
    p = {"cg_y": y, "cg_u": u, "cg_u_err": np.full(y.size, 1e-4), "cg_mu": mu, "cg_P": np.ones(y.size),
         "cg_nu": np.full(y.size, 0.8), "cg_width": np.array(1.0)}
    t = F.creep_tail(p, law)
    assert t["resolved"] and abs(t["y_yield"] - y_y) < 0.3
    assert abs(t["xi"] / xi - 1) < 0.02, t
    assert abs(t["A_creep"] - xi * math.sqrt(0.04)) < 0.02 * 0.6
    # the noise floor is the median error, and the tail is resolved down to twice it
    assert t["noise_floor"] == pytest.approx(1e-4)
    assert t["decades"] == pytest.approx(math.log10((uy - uy * math.exp(-y_y / xi)) / 2e-4), abs=0.01)
