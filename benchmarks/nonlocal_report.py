"""Report of the nonlocal study (benchmarks/nonlocal_flows.py report): h_stop(theta) and the flow rule from
the DEM, local mu(I) and nonlocal fluidity on one figure; the fluidity measured on the DEM fields.

Library functions (used by ``nonlocal_flows.py report`` and by the tests):

* ``continuum_incline(law, h, angle, model)``: u_mean / sqrt(g h) of the continuum incline of depth h;
* ``ngf_hstop(law, angle)``: the nonlocal model's stopping depth at ``angle`` (bisection on h between a
  layer that does not flow and one that does; None when it flows at every depth);
* ``implied_A(table, mu_s)`` and ``one_A(implied)``: the A of the linearised stopping depth each DEM
  h_stop implies, and whether one A fits them all;
* ``report(out, law, figures)``: writes OUT/hstop.json and docs/figures/nonlocal_hstop.png, every
  protocol of ``nonlocal_flows.STARTS`` that has runs under OUT/<start>/.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from nonlocal_flows import STARTS, flow_rule, hstop_table, load_rows, outcome

GRAVITY = 0.05
#: the issue's target: the model's h_stop within 20 % of the DEM's
TARGET_REL = 0.2
#: how each protocol is named in the figure and the tables
PROTOCOL_NAMES = {"flow": "flowing start (steady flow at 20 deg, continued)",
                  "law": "local mu(I) start (the law's steady profile)",
                  "prepared": "deposit start"}
#: a continuum layer "flows" when its mean velocity exceeds this fraction of sqrt(g h)
FLOW_THRESHOLD = 1e-4


def continuum_incline(law, h: float, angle: float, model: str = "nonlocal") -> float:
    """u_mean / sqrt(g h) of the continuum incline of depth ``h`` (d) at ``angle`` (deg); 0 at rest."""
    from granrheo.config import ConfigError
    from granrheo.continuum.solve import solve_in_memory

    case = {"flow": {"kind": "inclined_plane", "depth": float(h), "angle_deg": float(angle), "gravity": GRAVITY},
            "density": {"mode": "dilatancy"}, "mesh": {"n": 64, "order": 2, "grading": "graded"},
            "solver": {"model": model, "delta": 1e-9}}
    try:
        _, prof = solve_in_memory(case, law)
    except ConfigError as exc:
        if "no steady flow" in str(exc) or "does not flow" in str(exc):
            return 0.0
        raise
    y, u = np.asarray(prof["y"]), np.asarray(prof["u"])
    return float(np.trapezoid(u, y) / (y[-1] - y[0]) / math.sqrt(GRAVITY * h))


def ngf_hstop(law, angle: float, h_lo: float = 0.5, h_hi: float = 80.0, rel: float = 0.01):
    """Stopping depth of the nonlocal model at ``angle``: bisection (in log h) to ``rel``."""
    flows = lambda h: continuum_incline(law, h, angle) > FLOW_THRESHOLD  # noqa: E731
    if flows(h_lo):
        return None  # flows at every depth tried
    if not flows(h_hi):
        return math.inf
    while h_hi / h_lo > 1 + rel:
        mid = math.sqrt(h_lo * h_hi)
        if flows(mid):
            h_hi = mid
        else:
            h_lo = mid
    return math.sqrt(h_lo * h_hi)


def linearised_hstop(A: float, mu_s: float, angle: float) -> float | None:
    """``h = (pi / 2) A / sqrt(tan theta - mu_s)``: the linearised stopping depth with g = 0 at the base and
    no flux at the surface (MODEL.md); None at or below atan(mu_s)."""
    x = math.tan(math.radians(angle)) - mu_s
    return (math.pi / 2) * A / math.sqrt(x) if x > 0 else None


def implied_A(table: dict, mu_s: float) -> dict:
    """angle -> the A that makes the linearised stopping depth equal the DEM's: ``A = h sqrt(tan theta -
    mu_s) / (pi / 2)``, with the error of the bracket (``A_err``), or a bound where the DEM has one side
    only (``A_min``: every layer stopped; ``A_max``: every layer flowed)."""
    out = {}
    for a, t in table.items():
        x = math.tan(math.radians(a)) - mu_s
        if x <= 0:
            continue
        k = math.sqrt(x) / (math.pi / 2)
        if t["h_stop"]:
            out[a] = {"A": t["h_stop"] * k, "A_err": t["h_stop_err"] * k}
        elif t["h_lo"] is not None:
            out[a] = {"A_min": t["h_lo"] * k}
        elif t["h_hi"] is not None:
            out[a] = {"A_max": t["h_hi"] * k}
    return out


def one_A(implied: dict) -> dict:
    """The weighted mean of the implied A (weights 1 / A_err^2) with its standard error, chi2 per degree
    of freedom of the angles about it (one A fits when it is of order 1), and whether the mean respects
    the bounds of the angles with one side only."""
    v = [(x["A"], x["A_err"]) for x in implied.values() if "A" in x and x["A_err"] > 0]
    if len(v) < 2:
        return {"A": None, "n_angles": len(v)}
    A, e = np.array(v).T
    w = 1.0 / e**2
    mean = float(np.sum(w * A) / np.sum(w))
    chi2 = float(np.sum(w * (A - mean) ** 2) / (A.size - 1))
    bounds_ok = all(mean >= x.get("A_min", -math.inf) and mean <= x.get("A_max", math.inf)
                    for x in implied.values())
    return {"A": mean, "A_err": float(1.0 / math.sqrt(np.sum(w))), "chi2_dof": chi2, "n_angles": int(A.size),
            "bounds_ok": bool(bounds_ok)}


def _within(table: dict, key: str) -> list:
    return sorted(a for a, t in table.items()
                  if t.get(f"{key}_rel_error") is not None and abs(t[f"{key}_rel_error"]) <= TARGET_REL)


def report(out: Path, law_path: Path, figures: Path) -> dict:
    """Every protocol with runs under OUT/: its bracket table, the NGF and linearised stopping depths
    against it, the implied A, the flow rule; OUT/hstop.json (``dem`` and ``flow_rule``: the first
    protocol of STARTS with runs, the one called h_stop) and the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granrheo.laws import load_law

    t0 = time.process_time()
    law = load_law(law_path)
    mu_s = law.friction.mu_static
    nl = law.nonlocal_
    protocols = {}
    for start in STARTS:
        rows = load_rows(out, start)
        if rows:
            table = hstop_table(rows)
            protocols[start] = {"name": PROTOCOL_NAMES[start], "rows": rows, "table": table,
                                "flow_rule": flow_rule(rows, table), "dem_cpu_s": sum(r["cpu_s"] for r in rows),
                                "n_runs": len(rows)}
    if not protocols:
        raise SystemExit(f"{out}: no runs under {', '.join(f'{out}/{s}' for s in STARTS)} (run the scan first)")
    primary = next(iter(protocols))
    angles = sorted({a for p in protocols.values() for a in p["table"]})
    ngf = {}
    if nl is not None and nl.A is not None:
        import dataclasses

        # the same A with g = 0 at the base (wall = fluidity, wall_fluidity = 0): the condition under which
        # the Kamrin-Henann form has a stopping depth (MODEL.md; with zero flux at the base the rest state
        # is unstable at any depth once tan(theta) > mu_s)
        law_g0 = dataclasses.replace(law, nonlocal_=dataclasses.replace(nl, wall="fluidity", wall_fluidity=0.0))
        for a in angles:
            ngf[a] = {"ngf": ngf_hstop(law, a), "ngf_g0": ngf_hstop(law_g0, a), "lin": linearised_hstop(nl.A, mu_s, a)}
    for p in protocols.values():
        for a, row in p["table"].items():
            for key, h in ngf.get(a, {}).items():
                row[f"{key}_h_stop"] = h
                if row["h_stop"]:
                    row[f"{key}_rel_error"] = (h / row["h_stop"] - 1.0) if h and math.isfinite(h) else -1.0
        p["implied_A"] = implied_A(p["table"], mu_s)
        p["one_A"] = one_A(p["implied_A"])
        p["within_20pct"] = {key: _within(p["table"], key) for key in ("ngf", "ngf_g0", "lin")}
    # the flowing runs of every protocol against the h_stop called h_stop: a steady flow does not depend on
    # how it started
    every = [r for p in protocols.values() for r in p["rows"]]
    rule_all = flow_rule(every, protocols[primary]["table"])
    if nl is not None and nl.A is not None:  # the models' u_mean / sqrt(g h) at the DEM's flowing depths
        for r in protocols[primary]["rows"]:
            if outcome(r) == "flowing":
                r["Fr_ngf"] = continuum_incline(law, r["h"], r["angle_deg"])
                r["Fr_local"] = continuum_incline(law, r["h"], r["angle_deg"], model="local")
    res = {"law": str(law_path), "mu_s": mu_s, "theta_s_deg": math.degrees(math.atan(mu_s)),
           "nonlocal": nl.to_dict() if nl is not None else None, "primary": primary,
           "dem": {str(k): v for k, v in protocols[primary]["table"].items()},
           "flow_rule": protocols[primary]["flow_rule"], "flow_rule_all_protocols": rule_all,
           "protocols": {s: {**{k: v for k, v in p.items() if k != "table"},
                             "table": {str(a): t for a, t in p["table"].items()},
                             "implied_A": {str(a): t for a, t in p["implied_A"].items()}}
                         for s, p in protocols.items()}}
    res["cpu_s"] = time.process_time() - t0
    (out / "hstop.json").write_text(json.dumps(res, indent=1, default=float))
    _figure(protocols, primary, ngf, nl, mu_s, angles, figures / "nonlocal_hstop.png", plt)
    for s, p in protocols.items():
        print(f"hstop_protocol start={s} runs={p['n_runs']} dem_cpu_s={p['dem_cpu_s']:.0f} "
              f"within20 ngf={p['within_20pct']['ngf']} ngf_g0={p['within_20pct']['ngf_g0']} "
              f"lin={p['within_20pct']['lin']} one_A={p['one_A']}")
        for a in sorted(p["table"]):
            t, ia = p["table"][a], p["implied_A"].get(a, {})
            print(f"hstop_table start={s} angle={a:g} h_lo={_f(t['h_lo'])} h_hi={_f(t['h_hi'])} "
                  f"h_stop={_f(t['h_stop'])} +- {_f(t['h_stop_err'])} bistable={t['bistable']} "
                  f"unresolved={[round(h, 2) for h in t['unresolved']]} ngf={_f(t.get('ngf_h_stop'))} "
                  f"ngf_g0={_f(t.get('ngf_g0_h_stop'))} rel_g0={_f(t.get('ngf_g0_rel_error'))} "
                  f"lin={_f(t.get('lin_h_stop'))} A_implied={ {k: round(v, 3) for k, v in ia.items()} }")
        fr = p["flow_rule"]
        print(f"flow_rule start={s} beta={_f(fr['beta'])} beta_err={_f(fr['beta_err'])} n={fr['n_runs']}")
    print(f"flow_rule all protocols against start={primary}: beta={_f(rule_all['beta'])} "
          f"beta_err={_f(rule_all['beta_err'])} n={rule_all['n_runs']} cpu_s={res['cpu_s']:.1f}")
    return res


def _f(x) -> str:
    return "None" if x is None else f"{x:.4g}"


MARKERS = {"flow": ("C0", "o"), "law": ("C1", "s"), "prepared": ("C4", "^")}


def _figure(protocols, primary, ngf, nl, mu_s, angles, path: Path, plt) -> None:
    """Left: the DEM brackets of every protocol (bars: stopped / flowing; arrows: one side only), local
    mu(I) and NGF; right: the flow rule of the primary protocol's h_stop."""
    fig, ax = plt.subplots(1, 2, figsize=(11, 6.2))
    for k, (s, p) in enumerate(protocols.items()):
        c, m = MARKERS[s]
        dy = 0.08 * (k - 1)  # the protocols side by side at each angle
        for a, t in p["table"].items():
            if t["h_stop"]:
                ax[0].errorbar([t["h_stop"]], [a + dy], xerr=[[t["h_stop"] - t["h_lo"]], [t["h_hi"] - t["h_stop"]]],
                               fmt=c + m, capsize=3, mfc=c if s == primary else "none")
            elif t["h_hi"]:  # flows at the shallowest depth run: h_stop below it
                ax[0].plot([t["h_hi"]], [a + dy], c + "<", ms=7)
            elif t["h_lo"]:  # stops at the deepest depth run: h_stop above it
                ax[0].plot([t["h_lo"]], [a + dy], c + ">", ms=7)
        ax[0].plot([], [], c + m, mfc=c if s == primary else "none", label=f"DEM, {p['name']}")
    ax[0].axhline(math.degrees(math.atan(mu_s)), color="C3", ls="--",
                  label=r"local $\mu(I)$: flows at any depth above atan $\mu_s$")
    if nl is not None and nl.A is not None:
        if all(ngf[a]["ngf"] is None for a in angles):
            ax[0].plot([], [], " ", label=f"nonlocal, {nl.wall} base (A = {nl.A:.3g}): flows at every depth")
        hs = [(a, ngf[a]["ngf_g0"]) for a in angles if ngf[a]["ngf_g0"] and math.isfinite(ngf[a]["ngf_g0"])]
        if hs:
            ax[0].plot([h for _, h in hs], [a for a, _ in hs], "C2s-", label=f"nonlocal, g = 0 at the base (A = {nl.A:.3g})")
        th = np.linspace(math.degrees(math.atan(mu_s)) + 0.2, max(angles) + 1, 100)
        hl = (math.pi / 2) * nl.A / np.sqrt(np.tan(np.radians(th)) - mu_s)
        ax[0].plot(hl, th, "C2:", label=r"linearised, g = 0 at the base: $\tan\theta = \mu_s + (\pi A / 2h)^2$")
        one = protocols[primary].get("one_A", {})
        if one.get("A"):
            ax[0].plot((math.pi / 2) * one["A"] / np.sqrt(np.tan(np.radians(th)) - mu_s), th, "C0:",
                       label=fr"linearised, the one A fitted to the DEM's $h_{{stop}}$ (A = {one['A']:.3g}, "
                             fr"$\chi^2$/dof = {one['chi2_dof']:.0f})")
    ax[0].set_xlabel(r"$h_{stop}$ ($d$)")
    ax[0].set_ylabel(r"$\theta$ (deg)")
    ax[0].set_xscale("log")
    ax[0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    p = protocols[primary]
    rule = p["flow_rule"]
    x = np.asarray(rule.get("x") or [])
    if x.size:
        ax[1].plot(x, rule["y"], "C0o", label=f"DEM, {p['name']}")
        xx = np.linspace(0, x.max() * 1.1, 10)
        ax[1].plot(xx, rule["beta"] * xx, "C0-", lw=1,
                   label=fr"$\beta h/h_{{stop}}$, $\beta$ = {rule['beta']:.3f} ± {rule['beta_err']:.3f}")
        fl = [r for r in p["rows"] if outcome(r) == "flowing" and p["table"][r["angle_deg"]]["h_stop"] and "Fr_ngf" in r]
        if fl:
            xs = [r["h"] / p["table"][r["angle_deg"]]["h_stop"] for r in fl]
            ax[1].plot(xs, [r["Fr_ngf"] for r in fl], "C2s", mfc="none", label="nonlocal, same h, θ")
            ax[1].plot(xs, [r["Fr_local"] for r in fl], "C3x", label=r"local $\mu(I)$, same h, θ")
    ax[1].set_xlabel(r"$h / h_{stop}(\theta)$ (DEM $h_{stop}$, " + p["name"].split(" (")[0] + ")")
    ax[1].set_ylabel(r"$u_{mean} / \sqrt{g h}$")
    ax[1].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
