#!/usr/bin/env python3
"""The DEM's stopping depth h_stop(theta) and Pouliquen's flow rule on thin inclines (dem/thin_incline.toml).

    python benchmarks/nonlocal_flows.py run [--start flow|law|prepared] [--out runs/nonlocal/hstop] [--angles 16,17]
    python benchmarks/nonlocal_flows.py report [--out ...] [--law LAW.json]  # tables + figure, seconds

Three ways to start a layer (``--start``), each cached under OUT/<start>/:

* ``flow`` (the default; Pouliquen's h_stop, Phys. Fluids 11, 542, 1999: the depth at which a flowing
  layer comes to rest): the layer first flows steadily at ``DONOR_ANGLE`` (20 deg, from its deposition;
  cached in OUT/donor/), then gravity is turned to the angle and the flow, positions, velocities, spins
  and contacts kept, decelerates: it comes to rest below h_stop and settles to the slower steady flow
  above it (``Simulation.from_flow``);
* ``law``: the layer starts as the steady flow of local mu(I) with the reference law (``run.gravity_start
  = "law"``: every grain gets the law's velocity at its height and its spin,
  ``Simulation._start_gravity_flow``). For these thin layers the law's flow is about half as fast as the
  DEM's (docs/validation.md), so this is a weak start, not the DEM's flowing state;
* ``prepared``: the layer starts from its deposition (``run.gravity_start = "prepared"``), a loose block
  that falls onto the base and slides: the *deposit-start* bracket, a depth between h_stop and h_start
  (the hysteresis of a layer that starts from rest).

``run``: for each angle of ``ANGLES`` (or ``--angles``) the layer depth is raised through ``N_GRID`` (n
grains on L = 20 d: h ~ n / L d) until a layer flows; one more run at the geometric mean of the deepest
stopped and the shallowest flowing n halves the bracket; ``FLOW_RULE_FACTORS`` deeper flowing layers give
the flow rule; where every layer of the grid stopped, one of ``DEEP_N`` grains (about 39 d) is run, and
where its shallowest layer flowed, thinner ones (``N_THIN``) down to the first that stops. Each run ends in one of three outcomes (``outcome``): ``stopped`` (came to rest, ``stopped: true`` in
summary.json, granrheo.dem.simulation.Simulation._has_stopped), ``flowing`` (reached a steady state) or
``unresolved`` (neither within ``run.max_transient_strain``): an unresolved run is neither side of a
bracket, and the report lists it. h_stop is the geometric mean of the bracket, its error half the bracket
(in h). Every run is cached in OUT/<start>/a<angle>/n<n>/ (a rerun skips finished runs); each prints one
line ``hstop start=.. angle=.. n=.. h=.. outcome=.. u_mean=.. cpu_s=..``.

``report``: per protocol the table h_stop(theta) (DEM bracket; local mu(I): none; NGF with the law's
``nonlocal`` block, bisection on the continuum incline, with its zero-flux base and with g = 0 at the
base; the linearised ``tan theta = mu_s + (pi A / 2 h)^2``; the A each DEM h_stop implies) and the flow
rule u_mean / sqrt(g h) = beta h / h_stop(theta) fitted to the flowing runs (beta with its standard error),
into OUT/hstop.json and docs/figures/nonlocal_hstop.png. CPU seconds are ``time.process_time()``.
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
#: an angle at which the shallowest layer of N_GRID flows gets thinner layers, in this order, down to the
#: first that stops (about 3.1 d; the scene's slabs need n >= 56 with THIN_SETS): h_stop is then
#: bracketed instead of bounded from above
N_THIN = (60,)
#: the slabs of the layers thinner than N_GRID's (the scene's 0.5 d needs three within the layer: 3.5 d)
THIN_SETS = ("measure.bin_width=0.25",)
#: the start protocols (module docstring); the first is the one the report calls h_stop
STARTS = ("flow", "law", "prepared")
#: the angle at which the donor of a ``flow`` start flows steadily (every layer of N_GRID flows there)
DONOR_ANGLE = 20.0
#: the averaging of every run of the scan (the scene's run.strain is 5): a layer just above its stopping
#: depth flows intermittently and may stop long after its transient (of the runs steady by the
#: transient's test, 9 came to rest after 5 strain of averaging, at 6-27 strain, and the flowing starts of
#: 4.1 d at 17 deg and of 4.2 d at 17.5 deg between 30 and 60); only a layer that flows to the end of
#: CONFIRM_STRAIN counts as flowing
CONFIRM_STRAIN = 60.0
OUTCOMES = ("stopped", "flowing", "unresolved")
#: the end of the averaging whose rms grain speed says whether a layer is at rest at the end (``outcome``)
END_FRACTION = 0.1


def outcome(row: dict) -> str:
    """``stopped`` (came to rest), ``flowing`` (steady) or ``unresolved`` (neither: the transient reached
    ``run.max_transient_strain`` while the layer still moved, a flow decelerating too slowly to tell).

    A layer at rest at the end of its averaging (``end_speed``, the largest rms grain speed over the last
    ``END_FRACTION`` of the averaging samples, over sqrt(g h), below the simulation's ``REST_SPEED``) is
    stopped even when the run says ``steady``: the transient's steadiness test can pass while a
    decelerating layer still moves, or on the window in which it comes to rest, before the rest test has
    its two windows at rest (``Simulation._has_stopped``); such a layer then stops within its averaging
    (a 7.6 d flow start at 15.5 deg with 5 strain of averaging: u_mean 0.03 sqrt(g h), at rest at its end).
    A steady layer averaged over less than ``CONFIRM_STRAIN`` is unresolved (``scan`` continues it), and so
    is one that came to rest within its averaging and moves again at its end (``min_speed``, the smallest
    rms grain speed of the averaging, below ``REST_SPEED``: the stick-slip of a layer at its threshold,
    e.g. the 3.7 d flow start at 17.5 deg, at rest to 2e-12 sqrt(g h) and then sliding again)."""
    from granrheo.dem.simulation import REST_SPEED

    if row["stopped"] or row.get("end_speed", math.inf) < REST_SPEED:
        return "stopped"
    confirmed = row.get("strain_averaged", CONFIRM_STRAIN) >= CONFIRM_STRAIN - 1e-6
    intermittent = row.get("min_speed", math.inf) < REST_SPEED
    return "flowing" if row["steady"] and confirmed and not intermittent else "unresolved"


def _run_one(out: Path, start: str, angle: float, n: int) -> dict:
    """One thin-incline run of protocol ``start`` (cached): its summary plus depth h and mean velocity
    u_mean; ``time`` counts this run from its start (a ``flow`` run: from the end of its donor). A cached
    flowing run averaged over less than ``CONFIRM_STRAIN`` is continued to it (``Simulation.resume``)."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    folder = out / start / f"a{angle:g}" / f"n{n}"
    cache = folder / "hstop_row.json"
    scene = load_scene(SCENE, _sets(n) + [f"geometry.angle_deg={angle}", f"run.strain={CONFIRM_STRAIN:g}"]
                       + ([] if start == "flow" else [f"run.gravity_start={start}"]))
    if cache.exists():
        row = _complete({**json.loads(cache.read_text()), "run": str(folder)})
        if not (row["outcome"] == "unresolved" and row["steady"]):  # only a short steady run is continued
            return row
        t0 = time.process_time()
        summ = Simulation.resume(folder, scene).run()
        return _row(folder, start, angle, n, summ, row["t_start"], row["cpu_s"] + time.process_time() - t0)
    donor = donor_run(out, n) if start == "flow" else None  # its CPU time is its own (printed)
    t0 = time.process_time()
    sim = Simulation.from_flow(scene, folder, donor) if donor is not None else Simulation(scene, folder)
    t_start = sim.sys.time
    summ = sim.run()
    began = summ.get("gravity_start", {"from": "prepared"})
    if began["from"] != start:  # the law had no start profile for this layer: not a flowing start
        raise RuntimeError(f"{folder}: run.gravity_start = {start} but the run started from {began['from']} "
                           f"({began.get('reason', '')})")
    return _row(folder, start, angle, n, summ, t_start, time.process_time() - t0)


def _row(folder: Path, start: str, angle: float, n: int, summ: dict, t_start: float, cpu_s: float) -> dict:
    """The cached row of a finished run (hstop_row.json in its folder)."""
    row = {"angle_deg": angle, "n": n, "start": start, "stopped": bool(summ["stopped"]),
           "steady": bool(summ["steady"]), "notes": summ.get("notes", ""), "strain_averaged": summ["strain_averaged"],
           "cpu_s": cpu_s, "time": summ["time"] - t_start, "t_start": t_start, "run": str(folder)}
    row.update(layer_measures(folder, summ["scene"]["geometry"]["gravity"]))
    row["min_speed"], row["end_speed"] = averaging_speeds(folder, row["h"])
    row = _complete(row)
    (folder / "hstop_row.json").write_text(json.dumps(row, indent=1))
    return row


def _sets(n: int) -> list[str]:
    """The scene overrides of a layer of ``n`` grains (any angle, any start)."""
    return [f"geometry.n={n}", "measure.vtu=false", "measure.fabric=false", *(THIN_SETS if n < N_GRID[0] else ())]


class NoDonor(RuntimeError):
    """The layer does not flow steadily at DONOR_ANGLE: it has no ``flow`` start."""


def donor_run(out: Path, n: int) -> Path:
    """The steady flow of ``n`` grains at ``DONOR_ANGLE`` from its deposition (cached in
    OUT/donor/a<angle>/n<n>/; ``run.strain = 1``: only its final state is used)."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    folder = out / "donor" / f"a{DONOR_ANGLE:g}" / f"n{n}"
    summ_path = folder / "summary.json"
    if not summ_path.exists():
        t0 = time.process_time()
        sc = load_scene(SCENE, _sets(n) + [f"geometry.angle_deg={DONOR_ANGLE}", "run.strain=1"])
        Simulation(sc, folder).run()
        print(f"hstop donor angle={DONOR_ANGLE:g} n={n} cpu_s={time.process_time() - t0:.1f}", flush=True)
    summ = json.loads(summ_path.read_text())
    if summ["stopped"] or not summ["steady"]:
        raise NoDonor(f"{folder}: the donor of a flow start did not reach a steady flow at "
                           f"{DONOR_ANGLE:g} deg ({summ.get('notes', '')})")
    return folder


def _complete(row: dict) -> dict:
    """A cached row with its protocol (rows without one started from the deposition), its averaged
    strain, the smallest rms speed of its averaging and that at its end (``min_speed``, ``end_speed``; from
    its run folder where the row lacks them) and its outcome."""
    row.setdefault("start", "prepared")
    row.setdefault("t_start", 0.0)
    folder = Path(row.get("run", ""))
    if "strain_averaged" not in row and (folder / "summary.json").exists():
        row["strain_averaged"] = json.loads((folder / "summary.json").read_text())["strain_averaged"]
    if "min_speed" not in row and (folder / "timeseries.npz").exists():
        row["min_speed"], row["end_speed"] = averaging_speeds(folder, row["h"])
    row["outcome"] = outcome(row)
    return row


def averaging_speeds(folder: Path, h: float) -> tuple[float, float]:
    """``(min_speed, end_speed)``: the smallest rms grain speed ``sqrt(2 E_kin / M)`` over the averaging
    samples of a run and the largest over their last ``END_FRACTION``, over sqrt(g h) (E_kin of the
    flowing grains, translation and rotation; M their mass; g the scene's)."""
    with np.load(folder / "timeseries.npz") as z:
        E = z["E_kin"][z["phase"] == 2]
    with np.load(folder / "profiles.npz") as z:
        M = float(np.sum(z["rho"]) * float(z["bin_width"]))
    summ = json.loads((folder / "summary.json").read_text())
    if E.size == 0:
        return math.nan, math.nan
    scale = math.sqrt(M * summ["L"] / 2.0) * math.sqrt(summ["scene"]["geometry"]["gravity"] * h)
    v = np.sqrt(np.maximum(E, 0.0)) / scale
    return float(v.min()), float(v[int((1.0 - END_FRACTION) * v.size):].max())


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


def scan(out: Path, start: str = STARTS[0], angles=ANGLES) -> list[dict]:
    """The runs of ``start`` at ``angles`` (module docstring): the grid up to the first flowing layer
    (an unresolved layer does not end the grid), the bisection of the bracket, the flow-rule layers."""
    rows = []
    for angle in angles:
        seen = {}

        def run(n):
            seen[n] = _run_one(out, start, angle, n)
            _print(seen[n])

        for n in N_GRID:
            run(n)
            if seen[n]["outcome"] == "flowing":
                break
        if seen[N_GRID[0]]["outcome"] == "flowing":
            for n in N_THIN:
                try:
                    run(n)
                except NoDonor as exc:
                    print(f"hstop skip start={start} angle={angle:g} n={n}: {exc}", flush=True)
                    break
                if seen[n]["outcome"] == "stopped":
                    break
        stopped = [n for n, r in seen.items() if r["outcome"] == "stopped"]
        flowing = [n for n, r in seen.items() if r["outcome"] == "flowing"]
        if not flowing:
            run(DEEP_N)
        if stopped and flowing:
            lo, hi = max(stopped), min(flowing)
            mid = int(round(math.sqrt(lo * hi)))
            if lo < mid < hi:
                run(mid)
        flowing = sorted(n for n, r in seen.items() if r["outcome"] == "flowing")
        if flowing:
            for f in FLOW_RULE_FACTORS:
                n = int(round(flowing[0] * f))
                if n <= N_MAX and n not in seen:
                    run(n)
        rows.extend(seen.values())
    # the cached flowing runs the grid did not visit (e.g. of another grid) are continued to CONFIRM_STRAIN
    for r in load_rows(out, start):
        if r["angle_deg"] in angles and r["outcome"] == "unresolved" and r["steady"]:
            rows.append(_run_one(out, start, r["angle_deg"], r["n"]))
            _print(rows[-1])
    return rows


def _print(r: dict) -> None:
    print(f"hstop start={r['start']} angle={r['angle_deg']:g} n={r['n']} h={r['h']:.3g} outcome={r['outcome']} "
          f"u_mean={r['u_mean']:.3g} Fr={r['Fr']:.3g} t={r['time']:.0f} cpu_s={r['cpu_s']:.1f}", flush=True)


def load_rows(out: Path, start: str) -> list[dict]:
    """The cached rows of protocol ``start`` under OUT/<start>/."""
    return [_complete(json.loads(p.read_text())) for p in sorted((out / start).glob("a*/n*/hstop_row.json"))]


def hstop_table(rows: list[dict]) -> dict:
    """angle -> {h_lo, h_hi, h_stop, h_stop_err, bistable, unresolved} from the deepest stopped and the
    shallowest flowing layer. When a layer flows that is thinner than one that stopped (``bistable``: the
    outcome depends on how the layer started, the hysteresis between h_stop and h_start), the band
    between them is the bracket. h_stop is the geometric mean of the bracket, its error half the bracket.
    ``unresolved`` lists the depths of the runs that neither stopped nor became steady: no side of the
    bracket; ``unresolved_in_bracket`` says whether one lies inside it or beyond its open end (the
    bracket then rests on the resolved runs only)."""
    out = {}
    for angle in sorted({r["angle_deg"] for r in rows}):
        rs = [r for r in rows if r["angle_deg"] == angle]
        st = [r["h"] for r in rs if outcome(r) == "stopped"]
        fl = [r["h"] for r in rs if outcome(r) == "flowing"]
        un = sorted(r["h"] for r in rs if outcome(r) == "unresolved")
        a = max(st) if st else None
        b = min(fl) if fl else None
        row = {"h_lo": a, "h_hi": b, "h_stop": None, "h_stop_err": None,
               "bistable": bool(st and fl and b < a), "n_runs": len(rs), "unresolved": un}
        if a is not None and b is not None:
            lo, hi = min(a, b), max(a, b)
            row.update(h_lo=lo, h_hi=hi, h_stop=math.sqrt(lo * hi), h_stop_err=0.5 * (hi - lo))
        lo = row["h_lo"] if row["h_lo"] is not None else -math.inf
        hi = row["h_hi"] if row["h_hi"] is not None else math.inf
        row["unresolved_in_bracket"] = any(lo < h < hi for h in un)
        out[angle] = row
    return out


def flow_rule(rows: list[dict], table: dict) -> dict:
    """beta of u_mean / sqrt(g h) = beta h / h_stop(theta) (least squares through the origin over the
    flowing runs of the angles with a measured h_stop in ``table``), with its standard error."""
    x, y = [], []
    for r in rows:
        t = table.get(r["angle_deg"])
        if outcome(r) != "flowing" or not t or not t["h_stop"]:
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
    ap.add_argument("--start", choices=STARTS, default=STARTS[0],
                    help="run: the start protocol (run.gravity_start) of the layers (default: %(default)s)")
    ap.add_argument("--angles", help="run: comma-separated angles in deg (default: %s)" % ",".join(map(str, ANGLES)))
    ap.add_argument("--law", default=str(LAW))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    t0 = time.process_time()
    if a.what == "run":
        try:
            angles = tuple(float(x) for x in a.angles.split(",")) if a.angles else ANGLES
        except ValueError:
            ap.error(f"--angles {a.angles!r}: comma-separated numbers (deg)")
        scan(out, a.start, angles)
        print(f"hstop_scan start={a.start} cpu_s={time.process_time() - t0:.1f}")
        return 0
    from nonlocal_report import report  # the report needs the nonlocal solver (benchmarks/nonlocal_report.py)

    report(out, Path(a.law), Path(a.figures))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
