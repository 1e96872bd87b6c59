"""Stability table of the continuum solver: edge cases, each converged, refused or stopped with a message.

One line per case (CONTRACT.md, benchmarks)::

    continuum case=NAME outcome=converged|refused|stopped|FAILED error=... time_s=... [warned=1] [message="..."]

(``time_s``: the solver's wall time, without the evaluation of the exact solution.)

``converged``: the solve returned finite fields and, where an exact solution exists, the larger of the max
relative error of u and the relative error of its flux is below 1e-4, or below 3x the solver's own a
posteriori estimate and the solve warned (``warned=1``: any warning of solution.json, an extrapolation of the
law included; a layer at rest must say so); ``refused``: a one-line
ConfigError (no steady flow, no dense flow, bad input); ``stopped``: a one-line SolverError; ``FAILED``:
anything else (an exception, NaN, or an error above those bounds): there must be none.

    python benchmarks/continuum_stability.py [--quick] [--markdown]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time
import warnings
from pathlib import Path

from granrheo.config import ConfigError
from granrheo.continuum.law import SolverError
from granrheo.continuum.solve import solve_case

ROOT = Path(__file__).resolve().parents[1]
REF = json.loads((ROOT / "continuum" / "laws" / "reference_law.json").read_text())
DEM = json.loads((ROOT / "continuum" / "laws" / "dem_reference" / "LAW.json").read_text())
CASES = ROOT / "continuum"
TOL = 1e-4


def law(mu_s=0.25, mu_2=0.70, I_0=0.40, nu_max=0.81, a=0.30, form="saturating", dilatancy=True, **extra):
    d = copy.deepcopy(REF)
    if form == "saturating":
        d["friction"] = {"form": "saturating", "mu_s": mu_s, "mu_2": mu_2, "I_0": I_0}
    else:
        d["friction"] = {"form": "linear", "mu_min": mu_s, "b": extra.pop("b", 0.9)}
    if dilatancy:
        d["dilatancy"] = {"form": "linear", "nu_max": nu_max, "a": a}
    else:
        d.pop("dilatancy", None)
    d.update(extra)
    return d


#: a dilatant chute law whose wall solid fraction (0.774) is ordinary but whose nu(I) reaches 0 at I = 3.2
CHUTE_LAW = {"friction": {"form": "saturating", "mu_s": 0.38, "mu_2": 0.64, "I_0": 0.28},
             "dilatancy": {"form": "linear", "nu_max": 0.80, "a": 0.25},
             "material": {"grain_density": 1.2564863928307526}, "I_definition": "gamma_dot*sqrt(m/P)"}


def deg(mu):
    return math.degrees(math.atan(mu))


def incline(angle, depth=30.0, **kw):
    return {"kind": "inclined_plane", "depth": depth, "angle_deg": angle, **kw}


CHUTE = {"kind": "vertical_chute", "W": 30.0, "P_wall": 10.0, "gravity": 0.3}
SHEAR_G = {"kind": "shear_gravity", "H": 30.0, "V": 3.0, "P_wall": 1.0, "gravity": 0.05}
CONST = {"mode": "constant", "nu": 0.8}
DIL = {"mode": "dilatancy"}


def case(flow, density=CONST, n=64, solver=None, **mesh):
    return {"flow": flow, "density": density, "mesh": {"n": n, **mesh}, "solver": solver or {}}


def thin_chute(nu, mu_wall=0.3004):
    """W = 30, P_wall = 10, wall friction mu_wall for mu_s = 0.30: shear zones 15 (1 - 0.3 / mu_wall) thin."""
    return {"kind": "vertical_chute", "W": 30.0, "P_wall": 10.0, "gravity": mu_wall / (1.2565 * nu * 1.5)}


def cases(quick: bool):
    tiny = law(mu_s=0.30, mu_2=0.301)
    out = [
        # every layer flow, shipped cases, both density modes
        *[(f"shipped {k}", CASES / f"{k}.toml", REF, []) for k in
          ("plane_shear", "shear_gravity", "inclined_plane", "vertical_chute")],
        *[(f"dilatancy {k}", CASES / f"{k}.toml", REF, ["density.mode='dilatancy'"]) for k in
          ("plane_shear", "shear_gravity", "inclined_plane", "vertical_chute")],
        ("linear law plane_shear", CASES / "plane_shear.toml", law(0.25, form="linear"), []),
        ("linear law shear_gravity", CASES / "shear_gravity.toml", law(0.25, form="linear"), []),
        ("linear law inclined_plane", CASES / "inclined_plane.toml", law(0.25, form="linear"), []),
        ("linear law vertical_chute", CASES / "vertical_chute.toml", law(0.25, form="linear"), []),
        # tiny mu_2 - mu_s
        ("mu_2-mu_s=1e-3 incline", case(incline(deg(0.3005))), tiny, []),
        ("mu_2-mu_s=1e-3 chute, 0.02 d shear zones", case(thin_chute(0.8), n=128), tiny, []),
        ("mu_2-mu_s=1e-3 chute, 0.02 d zones, dilatancy", case(thin_chute(0.81), DIL, n=128), tiny, []),
        ("mu_2-mu_s=1e-3 shear_gravity V=1e-3 (0.017 d zone)",
         case({**SHEAR_G, "V": 1e-3}, n=128), tiny, []),
        ("mu_2-mu_s=1e-3 shear_gravity V=0.1 (mu within 1e-5 of mu_2)", case({**SHEAR_G, "V": 0.1}, n=128), tiny, []),
        ("mu_2-mu_s=1e-3 shear_gravity V=0.1 dilatancy", case({**SHEAR_G, "V": 0.1}, DIL, n=128), tiny, []),
        ("mu_2-mu_s=1e-3 shear_gravity V=1", case({**SHEAR_G, "V": 1.0}, n=128), tiny, []),
        ("mu_2-mu_s=1e-5 incline", case(incline(deg(0.300005))), law(mu_s=0.30, mu_2=0.30001), []),
        ("mu_2-mu_s=1e-5 chute, 2e-4 d shear zones", case(thin_chute(0.8, 0.300004), n=128),
         law(mu_s=0.30, mu_2=0.30001), []),
        ("mu_2-mu_s=1e-5 chute, wall friction > mu_2", case(thin_chute(0.8), n=128), law(mu_s=0.30, mu_2=0.30001), []),
        # I_0 very small / very large
        ("I_0=1e-4 incline", case(incline(24.0)), law(I_0=1e-4), []),
        ("I_0=1e-4 chute", case(CHUTE, n=128), law(I_0=1e-4), []),
        ("I_0=1e-4 shear_gravity V=3", case(SHEAR_G, n=128), law(I_0=1e-4), []),
        ("I_0=1e-4 shear_gravity V=1e-3", case({**SHEAR_G, "V": 1e-3}, n=128), law(I_0=1e-4), []),
        ("I_0=100 incline", case(incline(24.0)), law(I_0=100.0), []),
        ("I_0=100 chute", case(CHUTE, n=128), law(I_0=100.0), []),
        ("I_0=100 shear_gravity", case(SHEAR_G, n=128), law(I_0=100.0), []),
        # angles around mu_s and mu_2
        ("tan=mu_s(1+1e-3) delta=1e-12", case(incline(deg(0.25 * 1.001)), solver={"delta": 1e-12}), REF, []),
        ("tan=mu_s(1+1e-5) delta=1e-12", case(incline(deg(0.25 * 1.00001)), solver={"delta": 1e-12}), REF, []),
        ("tan=mu_s(1+1e-5) delta=1e-9 (too large)", case(incline(deg(0.25 * 1.00001))), REF, []),
        ("tan=mu_s(1-1e-3) (at rest)", case(incline(deg(0.25 * 0.999)), solver={"delta": 1e-10}), REF, []),
        ("tan=mu_2(1-1e-2)", case(incline(deg(0.70 * 0.99))), REF, []),
        ("tan=mu_2(1-1e-4)", case(incline(deg(0.70 * 0.9999))), REF, []),
        ("tan=mu_2(1-1e-6)", case(incline(deg(0.70 * 0.999999))), REF, []),
        ("tan=mu_2(1-1e-7) (I = 2.6e6)", case(incline(deg(0.70 * 0.9999999))), REF, []),
        ("tan=mu_2", case(incline(deg(0.70))), REF, []),
        ("tan=mu_2(1+1e-3)", case(incline(deg(0.70 * 1.001))), REF, []),
        ("tan>mu_2 (36 deg)", case(incline(36.0)), REF, []),
        ("chute wall friction > mu_2", case({**CHUTE, "gravity": 2.0}), REF, []),
        ("incline dilatancy, nu(I) < 1% nu_max", case(incline(deg(0.68)), DIL), law(a=0.9), []),
        ("dilatancy law with a = 0", case(CHUTE, DIL, n=128), law(a=0.0), []),
        # regularisation strength
        *[(f"delta={d:g} {name}", case(flow, n=128, solver={"delta": d}), REF, [])
          for d in (1e-6, 1e-8, 1e-10) for name, flow in (("chute", CHUTE), ("shear_gravity", SHEAR_G))],
        ("delta=1e-10 incline", case(incline(24.0), solver={"delta": 1e-10}), REF, []),
        # P -> 0 at the free surface
        ("P_floor=1e-14 incline", case(incline(24.0), solver={"P_floor": 1e-14}), REF, []),
        ("P_floor=1e-6 incline", case(incline(24.0), solver={"P_floor": 1e-6}), REF, []),
        ("P_floor=1e-14 incline dilatancy", case(incline(24.0), DIL, solver={"P_floor": 1e-14}), REF, []),
        ("P_floor=1e-14 uniform P1 incline", case(incline(24.0), n=256, order=1, grading="uniform",
                                                  solver={"P_floor": 1e-14}), REF, []),
        # partial regularisation (no yield stress: creeps)
        ("partial regularisation incline tan<mu_s", case(incline(deg(0.24)), solver={"partial_regularisation": True}),
         REF, []),
        ("partial regularisation chute", case(CHUTE, n=128, solver={"partial_regularisation": True}), REF, []),
        # input a case cannot use
        ("law without dilatancy, density from it", case(incline(24.0), DIL), law(dilatancy=False), []),
        ("law with another I definition", case(incline(24.0)), law(I_definition="gamma_dot*d*sqrt(rho_s/P)"), []),
        ("law without grain density", case(incline(24.0)), {**law(), "material": {}}, []),
        ("iteration budget of 5", case(CHUTE, solver={"max_total": 5}), REF, []),
        # dense-flow bound, extrapolated and ill-posed laws, creeping rigid zones, I ~ 1e5-1e6
        ("dilatant chute, mu_s=0.38 mu_2=0.64 (wall friction 0.451)", CASES / "vertical_chute.toml",
         {**CHUTE_LAW}, ["density.mode='dilatancy'"]),
        ("dilatant chute, linear friction mu_min=0.38 b=1", CASES / "vertical_chute.toml",
         {**CHUTE_LAW, "friction": {"form": "linear", "mu_min": 0.38, "b": 1.0}}, ["density.mode='dilatancy'"]),
        ("dilatant chute, the DEM calibration's linear friction", CASES / "vertical_chute.toml",
         {**{k: DEM[k] for k in ("dilatancy", "material", "I_definition")}, "friction": DEM["friction_linear"]},
         ["density.mode='dilatancy'"]),
        ("DEM law, incline at 30 deg (I above the calibrated range)", CASES / "inclined_plane.toml", DEM,
         ["flow.angle_deg=30"]),
        ("law ill posed everywhere (mu_2-mu_s=0.01), incline 17 deg", CASES / "inclined_plane.toml",
         law(mu_s=0.30, mu_2=0.31, I_0=0.30), ["density.mode='constant'", "flow.angle_deg=17"]),
        *[(f"mu_2-mu_s=1e-4 shear_gravity V={V:g} (creeping rigid zone)", CASES / "shear_gravity.toml",
           law(mu_s=0.30, mu_2=0.3001, I_0=0.30), [f"flow.V={V:g}"]) for V in (1e-3, 1e-6, 1e-9)],
        ("incline at 34.991993281069504 deg (tan = mu_2 (1 - 1e-6))", CASES / "inclined_plane.toml", REF,
         ["density.mode='constant'", "flow.angle_deg=34.991993281069504"]),
        *[(f"tan=mu_2(1-{eps:g}) depth={depth:g}", case(incline(deg(0.70 * (1 - eps)), depth=depth)), REF, [])
          for eps, depth in ((1e-5, 300.0), (1e-6, 1.0), (10 ** -5.5, 1000.0))],
        # 2D
        ("2D manufactured n=32 cold start", CASES / "manufactured_2d.toml", REF, ["mesh.n=32"]),
        ("2D manufactured amplitude 1 cold start", CASES / "manufactured_2d.toml", REF,
         ["mesh.n=16", "flow.amplitude=1.0"]),
        ("2D strip inclined_plane", CASES / "strip_inclined_plane.toml", REF, []),
        ("2D strip shear_gravity", {"flow": {"kind": "strip_shear_gravity", "L": 2.0, "depth": 30.0, "V": 3.0,
                                              "P_wall": 1.0, "gravity": 0.05}, "mesh": {"n": 16, "n_x": 1},
                                     "solver": {"delta": 1e-6}}, REF, []),
        ("2D strip plane_shear", {"flow": {"kind": "strip_plane_shear", "L": 2.0, "depth": 30.0, "V": 3.0},
                                  "mesh": {"n": 8, "n_x": 1}, "solver": {"delta": 1e-6}}, REF, []),
        ("2D shear over a bump", CASES / "shear_bump.toml", REF, []),
    ]
    if quick:
        out = [c for c in out if not c[0].startswith("2D") or "strip" in c[0]]
    return out


def run_one(name, table, law_d, overrides):
    t0 = time.perf_counter()
    rec = {"case": name}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve_case(table, law_d, overrides=overrides)
    except ConfigError as exc:
        rec.update(outcome="refused", message=str(exc))
    except SolverError as exc:
        rec.update(outcome="stopped", message=str(exc))
    except Exception as exc:  # noqa: BLE001 - counted as a bad failure
        rec.update(outcome="FAILED", message=f"{type(exc).__name__}: {exc}")
    else:
        err = sol.get("error", {})
        e = err.get("u_max_rel", err.get("u_L2"))
        if e is not None and err.get("flux_rel") is not None:
            e = max(e, err["flux_rel"])  # the larger of the errors of u and of its flux
        if e is None and "u_max_abs" in err:
            e = err["u_max_abs"]  # a layer at rest: absolute creep
        ee = sol.get("error_estimate") or {}
        est = max(sol.get("creep_rel") or 0.0, sol.get("regularisation_error") or 0.0,
                  ee.get("u_max_rel") or 0.0, ee.get("flux_rel") or 0.0)
        if ee.get("at_rest"):
            est = 0.0
        warns = list(sol.get("warnings") or [])
        warned = bool(warns)
        bad = e is not None and (not math.isfinite(e) or (e > TOL and not (warned and e <= 3.0 * est)))
        if ee.get("at_rest"):  # the exact layer does not move: the creep, said so in a warning
            bad = not any(w.startswith("the layer is at rest") for w in warns)
        if sol.get("dimension") == 2:
            bad = e is not None and (not math.isfinite(e) or e > 1e-2)
        rec.update(outcome="FAILED" if bad else "converged", error=e, warned=warned,
                   iterations=sol.get("iterations"), solve_s=sol.get("wall_time_s"), delta=sol.get("delta"))
        if warned:
            rec["message"] = " / ".join(warns)
        if bad:
            rec["message"] = f"error {e:.3g} above the bound (estimate {est:.3g})"
    rec["time_s"] = time.perf_counter() - t0
    return rec


def line(rec) -> str:
    s = f"continuum case={json.dumps(rec['case'])} outcome={rec['outcome']}"
    e = rec.get("error")
    s += f" error={e:.2e}" if isinstance(e, float) else " error=-"
    s += f" time_s={rec.get('solve_s', rec['time_s']):.3f}"
    if rec.get("warned"):
        s += " warned=1"
    if "message" in rec:
        s += f" message={json.dumps(rec['message'])}"
    return s


def markdown(recs) -> str:
    counts = {k: sum(r["outcome"] == k for r in recs) for k in ("converged", "refused", "stopped", "FAILED")}
    out = ["| case | outcome | max rel. error of u | time (s) | message |", "| --- | --- | --- | --- | --- |"]
    for r in recs:
        e = r.get("error")
        es = f"{e:.1e}" if isinstance(e, float) else ""
        oc = r["outcome"] + (" (warned)" if r.get("warned") else "")
        msg = r.get("message", "").replace("|", "\\|")
        out.append(f"| {r['case']} | {oc} | {es} | {r.get('solve_s', r['time_s']):.2f} | {msg} |")
    out.append("")
    out.append(f"Counts: converged {counts['converged']} (of which warned {sum(bool(r.get('warned')) for r in recs)}), "
               f"refused with a message {counts['refused']}, stopped with a message {counts['stopped']}, "
               f"failed badly {counts['FAILED']}.")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the slow 2D cases")
    ap.add_argument("--markdown", action="store_true", help="also print the table for docs/continuum.md")
    args = ap.parse_args(argv)
    recs = []
    solve_case(CASES / "inclined_plane.toml", REF, overrides=["mesh.n=16"])  # warm up imports
    for name, table, law_d, overrides in cases(args.quick):
        rec = run_one(name, table, law_d, overrides)
        recs.append(rec)
        print(line(rec), flush=True)
    counts = {k: sum(r["outcome"] == k for r in recs) for k in ("converged", "refused", "stopped", "FAILED")}
    print("continuum summary " + " ".join(f"{k.lower()}={v}" for k, v in counts.items()))
    if args.markdown:
        print()
        print(markdown(recs))
    return 1 if counts["FAILED"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
