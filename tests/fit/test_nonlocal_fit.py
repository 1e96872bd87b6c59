"""``granrheo fit --nonlocal``: the fit of the nonlocal amplitude A recovers a known A from synthetic DEM
profiles made with the nonlocal solver.

A synthetic "DEM run" of the vertical chute (W = 15 d, the quick preset's chute) and one of plane shear
with gravity (H = 15 d) are written from nonlocal continuum solves with A = 0.6, shifted to DEM
coordinates (base on the top of the wall row, y_b = 0.5) with a wall slip. Without noise the fit must
return A to 1 % (measured: 0.6028, a bias of 0.46 %, with residuals of rms 2e-4 of the velocity: the
linear interpolation of the solver's P2 profile onto the 0.025 d "DEM" grid and back, and the wall slip
and layer width re-measured from those profiles; a wrong A by a few per cent fails);
with Gaussian noise of 0.5 % of the largest velocity on every point (the DEM's own statistical error is
0.3-0.8 %, docs/validation.md), A must be within 3 of its own standard errors of 0.6 and that error must
be below 0.1 (the fitted A is then informative), and the law written must carry the `nonlocal` block of docs/continuum.md.
"""

import json

import numpy as np
import pytest

from granrheo.cli import main
from granrheo.continuum.law import as_law
from granrheo.laws import load_law

A_TRUE = 0.6


@pytest.fixture(scope="module")
def law(repo_root):
    return repo_root / "continuum" / "laws" / "dem_reference" / "LAW.json"


def _fake_dem_run(folder, scene, y, prof, noise, rng, summary_extra=None):
    folder.mkdir(parents=True, exist_ok=True)
    summ = {"scene": scene, "n": 300, "steady": True}
    summ.update(summary_extra or {})
    (folder / "summary.json").write_text(json.dumps(summ))
    u = prof["u"] + (rng.normal(0.0, noise, y.size) if noise > 0 else 0.0)
    err = np.full(y.size, max(noise, 1e-3))
    np.savez(folder / "profiles.npz", **{f"cg_{k}": v for k, v in prof.items() if k != "u"}, cg_u=u,
             cg_y=y, cg_u_err=err, cg_width=np.array(1.0))


def _synthetic_runs(tmp_path, law, noise, seed=3):
    from granrheo.continuum.solve import solve_in_memory

    lw = as_law(law)
    rng = np.random.default_rng(seed)
    yb, rt = 0.5, 0.5
    runs = []
    cases = {
        "vertical_chute": ({"kind": "vertical_chute", "W": 15.0, "P_wall": 1.0, "gravity": 0.058},
                           {"walls": "chute", "gravity": 0.058, "angle_deg": 90.0, "L": 20.0}, 0.3),
        "shear_gravity": ({"kind": "shear_gravity", "H": 15.0, "V": 1.2, "P_wall": 1.0, "gravity": 0.085},
                          {"walls": "shear", "gravity": 0.085, "angle_deg": 0.0, "L": 20.0}, 0.05),
    }
    for name, (flow, geometry, ub) in cases.items():
        case = {"flow": flow, "density": {"mode": "dilatancy"},
                "mesh": {"n": 96, "order": 2, "grading": "graded"},
                "solver": {"model": "nonlocal", "delta": 1e-9}, "nonlocal": {"A": A_TRUE}}
        _, c = solve_in_memory(case, law)
        W = float(np.max(c["y"]))
        y = np.linspace(-1.0, W + yb + rt + 1.0, 700)
        yc = np.clip(y - yb, 0.0, W)
        inside = (y - yb >= 0) & (y - yb <= W)
        nu = np.interp(yc, c["y"], c["nu"])
        prof = {"u": np.interp(yc, c["y"], c["u"]) + ub, "nu": np.where(inside, nu, 0.0),
                "rho": np.where(inside, lw.grain_density * nu, 0.0), "mu": np.interp(yc, c["y"], c["mu"]),
                "I": np.interp(yc, c["y"], c["I"]), "P": np.interp(yc, c["y"], c["P"]),
                "sigma_yy": np.interp(yc, c["y"], c["P"]), "sigma_xy": -np.interp(yc, c["y"], c["S"])}
        scale = float(np.max(np.abs(prof["u"])))
        folder = tmp_path / name
        V_top = float(np.interp(W, c["y"], c["u"])) + ub
        _fake_dem_run(folder, {"geometry": geometry, "drive": {"P": 1.0}}, y, prof, noise * scale, rng,
                      {"H_mean": W + yb + rt, "P_wall": 1.0, "V": 1.2 * V_top})
        runs.append(folder)
    return runs


def test_fit_recovers_A_without_noise(tmp_path, law):
    from granrheo.fit.nonlocal_fit import fit_nonlocal

    runs = _synthetic_runs(tmp_path, law, noise=0.0)
    res = fit_nonlocal([str(r) for r in runs], law)
    assert abs(res["A"] - A_TRUE) < 0.01 * A_TRUE, res
    for r in res["runs"]:
        assert r["u_nonlocal"]["l2_rel"] < 2e-3
        assert r["u_local"]["l2_rel"] > 5 * r["u_nonlocal"]["l2_rel"]  # the local law is not the truth


def test_fit_recovers_A_with_dem_like_noise_and_writes_the_law(tmp_path, law):
    runs = _synthetic_runs(tmp_path, law, noise=0.005)
    out = tmp_path / "LAW_nonlocal.json"
    assert main(["fit", "--nonlocal", *map(str, runs), "--law", str(law), "--out", str(out), "--quiet"]) == 0
    lw = load_law(out)
    nl = lw.nonlocal_
    assert nl is not None and nl.model == "kamrin-henann" and nl.wall == "zero-flux"
    assert abs(nl.A - A_TRUE) < 3 * nl.A_err and nl.A_err < 0.1, nl
    assert list(nl.fitted_on) == [str(r) for r in runs]
    assert "granrheo fit" in nl.source
    # the local law is kept exactly
    ref = load_law(law)
    assert lw.friction == ref.friction and lw.dilatancy == ref.dilatancy
    assert (tmp_path / "figures" / "nonlocal_fit.png").exists()


def test_fit_nonlocal_refuses_bad_input(tmp_path, law, capsys):
    """Each mistake is refused in one line naming the option (exit code 2, nothing written)."""
    out = str(tmp_path / "x.json")
    cases = [(["fit", "--nonlocal", str(tmp_path), "--law", str(law)], "--out"),
             (["fit", "--nonlocal", str(tmp_path), "--law", str(law), "--out", out, "--wall-fluidity", "0.1"],
              "--wall-fluidity"),
             (["fit", "--nonlocal", str(tmp_path / "missing"), "--law", str(law), "--out", out], "no such"),
             (["fit", "--nonlocal", str(tmp_path), "--law", str(tmp_path / "none.json"), "--out", out], "--law")]
    for argv, word in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0], (argv, err)
    assert not (tmp_path / "x.json").exists()
