#!/usr/bin/env python3
"""The DEM's stopping depth h_stop(theta) and Pouliquen's flow rule on thin inclines (dem/thin_incline.toml).

    python benchmarks/nonlocal_flows.py run [--out runs/nonlocal/hstop]      # the DEM scan (~25 CPU-min)
    python benchmarks/nonlocal_flows.py report [--out ...] [--law LAW.json]  # table + figure, seconds

``run``: for each angle of ``ANGLES`` the layer depth is raised through ``N_GRID`` (n grains on L = 20 d:
h ~ n / L d) until a layer flows; one more run at the geometric mean of the deepest stopped and the
shallowest flowing n halves the bracket; ``FLOW_RULE_FACTORS`` deeper flowing layers give the flow rule;
where every layer of the grid stopped, one of ``DEEP_N`` grains (about 39 d) is run.
A layer below h_stop decelerates from its deposition and comes to rest (``stopped: true`` in summary.json,
granrheo.dem.simulation.Simulation._has_stopped). h_stop is the geometric mean of the bracket, its error
half the bracket's log-width (in h). Every run is cached in OUT/<angle>/n<n>/ (a rerun skips finished
runs); each prints one line ``hstop angle=.. n=.. h=.. stopped=.. u_mean=.. cpu_s=..``.

``report``: the table h_stop(theta) (DEM bracket; local mu(I): none; NGF with the law's ``nonlocal``
block, bisection on the continuum incline) and the flow rule u_mean / sqrt(g h) = beta h / h_stop(theta)
fitted to the flowing runs (beta with its standard error), into OUT/hstop.json and
docs/figures/nonlocal_hstop.png. CPU seconds are ``time.process_time()`` of this process.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "dem" / "thin_incline.toml"
LAW = ROOT / "continuum" / "laws" / "dem_reference" / "LAW.json"
ANGLES = (20.0, 18.0, 17.5, 17.0, 16.5, 16.0, 15.5, 15.0)
N_GRID = (80, 110, 150, 210, 290, 400)
FLOW_RULE_FACTORS = (1.5,)
N_MAX = 420
#: an angle at which every layer of N_GRID stopped gets one layer of DEEP_N grains (about 39 d), which
#: bounds h_stop from below at twice the grid's depth (a layer that stops costs 1-2 minutes)
DEEP_N = 800


def _run_one(out: Path, angle: float, n: int) -> dict:
    """One thin-incline run (cached): its summary plus depth h and mean velocity u_mean."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    folder = out / f"a{angle:g}" / f"n{n}"
    cache = folder / "hstop_row.json"
    if cache.exists():
        return json.loads(cache.read_text())
    t0 = time.process_time()
    sc = load_scene(SCENE, [f"geometry.n={n}", f"geometry.angle_deg={angle}", "measure.vtu=false",
                            "measure.fabric=false"])
    summ = Simulation(sc, folder).run()
    row = {"angle_deg": angle, "n": n, "stopped": bool(summ["stopped"]), "steady": bool(summ["steady"]),
           "cpu_s": time.process_time() - t0, "time": summ["time"], "run": str(folder)}
    row.update(layer_measures(folder, sc.geometry.gravity))
    folder.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(row, indent=1))
    return row


def layer_measures(folder: Path, gravity: float) -> dict:
    """Depth h (flowing mass per length over grain density times the bulk solid fraction) and mean
    velocity u_mean (mass-weighted, over the averaging) of an incline run, from its slab profiles."""
    with np.load(folder / "profiles.npz") as z:
        rho, u, nu, bw = z["rho"], z["u"], z["nu"], float(z["bin_width"])
    summ = json.loads((folder / "summary.json").read_text())
    from granrheo import units

    rho_s = units.grain_density(summ["scene"]["grains"]["polydispersity"])
    mass = float(np.sum(rho) * bw)
    dense = nu > 0.5 * nu.max()
    nu_b = float(np.median(nu[dense]))
    h = mass / (rho_s * nu_b)
    ok = rho > 0
    u_mean = float(np.sum((rho * np.nan_to_num(u))[ok]) / np.sum(rho[ok]))
    return {"h": h, "nu_bulk": nu_b, "u_mean": u_mean, "Fr": u_mean / math.sqrt(gravity * h)}


def scan(out: Path) -> list[dict]:
    rows = []
    for angle in ANGLES:
        seen = {}
        for n in N_GRID:
            r = _run_one(out, angle, n)
            seen[n] = r
            _print(r)
            if not r["stopped"]:
                break
        stopped = [n for n, r in seen.items() if r["stopped"]]
        flowing = [n for n, r in seen.items() if not r["stopped"]]
        if not flowing:
            r = _run_one(out, angle, DEEP_N)
            seen[DEEP_N] = r
            _print(r)
        if stopped and flowing:
            lo, hi = max(stopped), min(flowing)
            mid = int(round(math.sqrt(lo * hi)))
            if lo < mid < hi:
                r = _run_one(out, angle, mid)
                seen[mid] = r
                _print(r)
        flowing = sorted(n for n, r in seen.items() if not r["stopped"])
        if flowing:
            for f in FLOW_RULE_FACTORS:
                n = int(round(flowing[0] * f))
                if n <= N_MAX and n not in seen:
                    r = _run_one(out, angle, n)
                    seen[n] = r
                    _print(r)
        rows.extend(seen.values())
    return rows


def _print(r: dict) -> None:
    print(f"hstop angle={r['angle_deg']:g} n={r['n']} h={r['h']:.3g} stopped={r['stopped']} "
          f"steady={r['steady']} u_mean={r['u_mean']:.3g} Fr={r['Fr']:.3g} cpu_s={r['cpu_s']:.1f}", flush=True)


def load_rows(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("a*/n*/hstop_row.json"))]


def hstop_table(rows: list[dict]) -> dict:
    """angle -> {h_lo, h_hi, h_stop, h_stop_err, bistable} from the deepest stopped and the shallowest
    flowing layer. When a layer flows that is thinner than one that stopped (``bistable``: near h_stop
    the outcome depends on the deposition, the hysteresis between h_stop and h_start), the band between
    them is the bracket. h_stop is the geometric mean of the bracket, its error half the bracket."""
    out = {}
    for angle in sorted({r["angle_deg"] for r in rows}):
        rs = [r for r in rows if r["angle_deg"] == angle]
        st = [r["h"] for r in rs if r["stopped"]]
        fl = [r["h"] for r in rs if not r["stopped"]]
        a = max(st) if st else None
        b = min(fl) if fl else None
        row = {"h_lo": a, "h_hi": b, "h_stop": None, "h_stop_err": None,
               "bistable": bool(st and fl and b < a)}
        if a is not None and b is not None:
            lo, hi = min(a, b), max(a, b)
            row.update(h_lo=lo, h_hi=hi, h_stop=math.sqrt(lo * hi), h_stop_err=0.5 * (hi - lo))
        out[angle] = row
    return out


def flow_rule(rows: list[dict], table: dict) -> dict:
    """beta of u_mean / sqrt(g h) = beta h / h_stop(theta) (least squares through the origin over the
    flowing runs of the angles with a measured h_stop), with its standard error."""
    x, y = [], []
    for r in rows:
        t = table.get(r["angle_deg"])
        if r["stopped"] or not t or not t["h_stop"]:
            continue
        x.append(r["h"] / t["h_stop"])
        y.append(r["Fr"])
    x, y = np.asarray(x), np.asarray(y)
    if x.size < 2:
        return {"beta": None, "beta_err": None, "n_runs": int(x.size)}
    beta = float(np.sum(x * y) / np.sum(x * x))
    res = y - beta * x
    err = float(math.sqrt(np.sum(res**2) / (x.size - 1) / np.sum(x * x)))
    return {"beta": beta, "beta_err": err, "n_runs": int(x.size), "x": x.tolist(), "y": y.tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("run", "report"))
    ap.add_argument("--out", default=str(ROOT / "runs" / "nonlocal" / "hstop"))
    ap.add_argument("--law", default=str(LAW))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    t0 = time.process_time()
    if a.what == "run":
        scan(out)
        print(f"hstop_scan cpu_s={time.process_time() - t0:.1f}")
        return 0
    from nonlocal_report import report  # the report needs the nonlocal solver (benchmarks/nonlocal_report.py)

    report(out, Path(a.law), Path(a.figures))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
