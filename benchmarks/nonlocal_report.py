"""Report of the nonlocal study (benchmarks/nonlocal_flows.py report): h_stop(theta) and the flow rule from
the DEM, local mu(I) and nonlocal fluidity on one figure; the fluidity measured on the DEM fields.

Library functions (used by ``nonlocal_flows.py report`` and by the tests):

* ``continuum_incline(law, h, angle, model)``: u_mean / sqrt(g h) of the continuum incline of depth h;
* ``ngf_hstop(law, angle)``: the nonlocal model's stopping depth at ``angle`` (bisection on h between a
  layer that does not flow and one that does; None when it flows at every depth);
* ``report(out, law, figures)``: writes OUT/hstop.json and docs/figures/nonlocal_hstop.png.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from nonlocal_flows import flow_rule, hstop_table, load_rows

GRAVITY = 0.05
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


def report(out: Path, law_path: Path, figures: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granrheo.laws import load_law

    t0 = time.process_time()
    law = load_law(law_path)
    mu_s = law.friction.mu_static
    rows = load_rows(out)
    table = hstop_table(rows)
    rule = flow_rule(rows, table)
    nl = law.nonlocal_
    res = {"law": str(law_path), "mu_s": mu_s, "theta_s_deg": math.degrees(math.atan(mu_s)),
           "dem": {str(k): v for k, v in table.items()}, "flow_rule": rule, "runs": rows,
           "nonlocal": nl.to_dict() if nl is not None else None}
    if nl is not None and nl.A is not None:
        import dataclasses

        # the same A with g = 0 at the base (wall = fluidity, wall_fluidity = 0): the condition under which
        # the Kamrin-Henann form has a stopping depth (MODEL.md; with zero flux at the base the rest state
        # is unstable at any depth once tan(theta) > mu_s)
        law_g0 = dataclasses.replace(law, nonlocal_=dataclasses.replace(nl, wall="fluidity", wall_fluidity=0.0))
        for a, row in table.items():
            row["ngf_h_stop"] = ngf_hstop(law, a)
            row["ngf_g0_h_stop"] = ngf_hstop(law_g0, a)
            for key in ("ngf", "ngf_g0"):
                h = row[f"{key}_h_stop"]
                if row["h_stop"]:
                    row[f"{key}_rel_error"] = (h / row["h_stop"] - 1.0) if h and math.isfinite(h) else -1.0
        # the model's flow rule: u_mean / sqrt(g h) at the DEM's flowing depths
        for r in rows:
            if not r["stopped"]:
                r["Fr_ngf"] = continuum_incline(law, r["h"], r["angle_deg"])
                r["Fr_local"] = continuum_incline(law, r["h"], r["angle_deg"], model="local")
    res["cpu_s"] = time.process_time() - t0
    (out / "hstop.json").write_text(json.dumps(res, indent=1, default=float))

    fig, ax = plt.subplots(1, 2, figsize=(11, 5.8))
    angles = sorted(table)
    for a in angles:
        t = table[a]
        if t["h_stop"]:
            ax[0].errorbar([t["h_stop"]], [a], xerr=[[t["h_stop"] - t["h_lo"]], [t["h_hi"] - t["h_stop"]]],
                           fmt="C0o", capsize=3)
        elif t["h_hi"]:  # flows at the shallowest depth run: h_stop below it
            ax[0].plot([t["h_hi"]], [a], "C0<", ms=7)
        elif t["h_lo"]:
            ax[0].plot([t["h_lo"]], [a], "C0>", ms=7)
    ax[0].plot([], [], "C0o", label="DEM (bracket: stopped / flowing)")
    ax[0].axhline(math.degrees(math.atan(mu_s)), color="C3", ls="--",
                  label=r"local $\mu(I)$: flows at any depth above atan $\mu_s$")
    if nl is not None and nl.A is not None:
        if all(table[a].get("ngf_h_stop") is None for a in angles):
            ax[0].plot([], [], " ", label=f"nonlocal, {nl.wall} base (A = {nl.A:.3g}): flows at every depth")
        hs = [(a, table[a].get("ngf_g0_h_stop")) for a in angles]
        hs = [(a, h) for a, h in hs if h and math.isfinite(h)]
        if hs:
            ax[0].plot([h for _, h in hs], [a for a, _ in hs], "C2s-", label=f"nonlocal, g = 0 at the base (A = {nl.A:.3g})")
        th = np.linspace(math.degrees(math.atan(mu_s)) + 0.2, max(angles) + 1, 100)
        hl = (math.pi / 2) * nl.A / np.sqrt(np.tan(np.radians(th)) - mu_s)
        ax[0].plot(hl, th, "C2:", label=r"linearised, g = 0 at the base: $\tan\theta = \mu_s + (\pi A / 2h)^2$")
    ax[0].set_xlabel(r"$h_{stop}$ ($d$)")
    ax[0].set_ylabel(r"$\theta$ (deg)")
    ax[0].set_xscale("log")
    ax[0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    x = np.asarray(rule.get("x") or [])
    if x.size:
        ax[1].plot(x, rule["y"], "C0o", label="DEM")
        xx = np.linspace(0, x.max() * 1.1, 10)
        ax[1].plot(xx, rule["beta"] * xx, "C0-", lw=1,
                   label=fr"$\beta h/h_{{stop}}$, $\beta$ = {rule['beta']:.3f} ± {rule['beta_err']:.3f}")
        fl = [r for r in rows if not r["stopped"] and table[r["angle_deg"]]["h_stop"] and "Fr_ngf" in r]
        if fl:
            xs = [r["h"] / table[r["angle_deg"]]["h_stop"] for r in fl]
            ax[1].plot(xs, [r["Fr_ngf"] for r in fl], "C2s", mfc="none", label="nonlocal, same h, θ")
            ax[1].plot(xs, [r["Fr_local"] for r in fl], "C3x", label=r"local $\mu(I)$, same h, θ")
    ax[1].set_xlabel(r"$h / h_{stop}(\theta)$ (DEM $h_{stop}$)")
    ax[1].set_ylabel(r"$u_{mean} / \sqrt{g h}$")
    ax[1].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "nonlocal_hstop.png", dpi=120)
    plt.close(fig)
    for a in angles:
        t = table[a]
        print(f"hstop_table angle={a:g} h_lo={t['h_lo']} h_hi={t['h_hi']} h_stop={t['h_stop']} "
              f"ngf={t.get('ngf_h_stop')} ngf_g0={t.get('ngf_g0_h_stop')} rel_g0={t.get('ngf_g0_rel_error')}")
    print(f"flow_rule beta={rule['beta']} beta_err={rule['beta_err']} n={rule['n_runs']} cpu_s={res['cpu_s']:.1f}")
    return res
