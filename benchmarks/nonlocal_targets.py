#!/usr/bin/env python3
"""The targets of the nonlocal model (issue 12, item 6), each with local mu(I)'s number beside it.

    python benchmarks/nonlocal_targets.py --law LAW_nonlocal.json --chute RUN --deep RUN --incline RUN
                                          [--hstop runs/nonlocal/hstop/hstop.json] [--out DIR]

* chute (``--chute``, a run A was not fitted on): u L2 over the whole layer (wall to wall), local and
  nonlocal, relative to the DEM's largest velocity (``granrheo compare``'s "all" zone);
* shear with gravity (``--deep``): the creep tail below the DEM's yield height (``granrheo.fit.fluidity.
  creep_tail``: the decades resolved above the noise floor of the averaged velocity), and on it the share
  of points where the prediction is within 2 DEM standard errors of the DEM velocity, and the rms of
  ``(u_model - u_dem) / sigma``, for both models;
* h_stop (``--hstop``, written by ``nonlocal_flows.py report``): the angles with a DEM bracket and the
  relative error of the model's h_stop there (local mu(I): none);
* the thin incline (``--incline``, the quick preset's): u L2 over the layer, both models.

Prints one ``target name=.. local=.. nonlocal=..`` line each and writes OUT/targets.json. Costs the
continuum solves only (seconds).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np


def creep_target(run: Path, cmp: dict, law) -> dict:
    from granrheo.fit.fluidity import creep_tail

    with np.load(run / "profiles.npz") as z:
        p = {k: z[k] for k in z.files}
    tail = creep_tail(p, law)
    out = {"tail": tail}
    if not tail.get("resolved"):
        return out
    y0, y1 = tail["y_resolved_down_to"], tail["y_yield"]
    yd = np.asarray(p["cg_y"])
    sel = (yd >= y0) & (yd <= y1)
    u, ue = np.asarray(p["cg_u"])[sel], np.asarray(p["cg_u_err"])[sel]
    yb = cmp["geometry"]["y_base"]
    for label, crun in (("local", cmp["continuum_run"]),
                        ("nonlocal", (cmp.get("nonlocal_model") or {}).get("continuum_run"))):
        if crun is None:
            continue
        with np.load(Path(crun) / "profiles.npz") as z:
            uc = np.interp(yd[sel] - yb, z["y"], z["u"]) + cmp["geometry"]["u_base"]
            fig_y = yd[(yd >= yb) & (yd < y1 + 8)]
            fig_u = np.interp(fig_y - yb, z["y"], z["u"]) + cmp["geometry"]["u_base"] - tail["u_base"]
        z_ = (uc - u) / ue
        out.setdefault("curves", {})[label] = (fig_y, fig_u)  # DEM heights
        out[label] = {"within_2sigma": float(np.mean(np.abs(z_) < 2.0)), "rms_z": float(np.sqrt(np.mean(z_**2))),
                      "n_points": int(sel.sum()),
                      "ratio_at_yield": float((uc[-1] - tail["u_base"]) / max(u[-1] - tail["u_base"], 1e-30)),
                      "ratio_at_bottom": float((uc[0] - tail["u_base"]) / max(u[0] - tail["u_base"], 1e-30))}
    return out


def creep_figure(run: Path, cr: dict, path: Path) -> None:
    """u - u_base against depth below the shear zone, log scale: DEM (+-2 sigma), local, nonlocal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with np.load(run / "profiles.npz") as z:
        y, u, ue, nu = z["cg_y"], z["cg_u"], z["cg_u_err"], z["cg_nu"]
    t = cr["tail"]
    ok = (nu > 0.5) & (y < t["y_yield"] + 8)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    du = u[ok] - t["u_base"]
    ax.fill_between(y[ok], np.maximum(du - 2 * ue[ok], 1e-5), du + 2 * ue[ok], color="C0", alpha=0.3, lw=0)
    ax.plot(y[ok], du, "C0-", label=r"DEM $u - u_{base}$ (±2σ)")
    for label, style in (("local", "C3--"), ("nonlocal", "C2-")):
        if label in cr.get("curves", {}):
            yy, uu = cr["curves"][label]
            ax.plot(yy, np.maximum(uu, 1e-6), style,
                    label=f"{'local μ(I)' if label == 'local' else 'nonlocal'}: "
                          f"{100 * cr[label]['within_2sigma']:.0f} % of points within 2σ")
    ax.axhline(2 * t["noise_floor"], color="0.5", ls=":", label=f"twice the noise floor {t['noise_floor']:.2g}")
    ax.axvline(t["y_yield"], color="0.7", lw=0.8)
    ax.set_yscale("log")
    ax.set_ylim(1e-4, None)
    ax.set_xlabel(r"DEM $y$ ($d$; $S/P < \mu_s$ left of the grey line)")
    ax.set_ylabel(r"$u - u_{base}$ ($d\sqrt{P/m}$)")
    ax.set_title(f"creep below the shear zone: {t['decades']:.2f} decades resolved", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--law", required=True)
    ap.add_argument("--chute")
    ap.add_argument("--deep")
    ap.add_argument("--incline")
    ap.add_argument("--hstop")
    ap.add_argument("--out", default="runs/nonlocal/targets")
    ap.add_argument("--figures", default=None, help="folder for nonlocal_creep.png (default: none)")
    a = ap.parse_args(argv)
    from granrheo.compare import predict_and_compare
    from granrheo.laws import load_law

    t0 = time.process_time()
    law = load_law(a.law)
    out = Path(a.out)
    res = {"law": a.law, "A": law.nonlocal_.A if law.nonlocal_ else None,
           "fitted_on": list(law.nonlocal_.fitted_on) if law.nonlocal_ else []}
    for key, run in (("chute", a.chute), ("incline", a.incline), ("deep", a.deep)):
        if not run:
            continue
        c = predict_and_compare(run, a.law, out / key, model="nonlocal")
        e_l, e_n = c["errors"]["u"]["all"], c["nonlocal_model"]["errors"]["u"]["all"]
        res[key] = {"run": run, "u_all_local": e_l, "u_all_nonlocal": e_n,
                    "u_local_zone_local": c["errors"]["u"]["local"],
                    "u_local_zone_nonlocal": c["nonlocal_model"]["errors"]["u"]["local"]}
        print(f"target name={key} u_L2_all local={e_l['l2_rel']:.4f} nonlocal={e_n['l2_rel']:.4f} "
              f"max local={e_l['max_rel']:.4f} nonlocal={e_n['max_rel']:.4f}", flush=True)
        if key == "deep":
            cr = creep_target(Path(run), c, law)
            if a.figures:
                creep_figure(Path(run), cr, Path(a.figures) / "nonlocal_creep.png")
            cr.pop("curves", None)
            res["creep"] = cr
            print(f"target name=creep decades={cr['tail'].get('decades')} floor={cr['tail'].get('noise_floor')} "
                  f"within2sigma local={cr.get('local', {}).get('within_2sigma')} "
                  f"nonlocal={cr.get('nonlocal', {}).get('within_2sigma')} rms_z local="
                  f"{cr.get('local', {}).get('rms_z')} nonlocal={cr.get('nonlocal', {}).get('rms_z')}", flush=True)
    if a.hstop and Path(a.hstop).exists():
        h = json.loads(Path(a.hstop).read_text())
        rows = {k: v for k, v in h["dem"].items() if v.get("h_stop")}
        res["hstop"] = {"angles_with_dem_h_stop": sorted(rows, key=float)}
        for key in ("ngf", "ngf_g0"):  # the law's own base condition; g = 0 at the base with the same A
            rel = {k: v.get(f"{key}_rel_error") for k, v in rows.items()}
            ok = [k for k, r in rel.items() if r is not None and abs(r) <= 0.2]
            res["hstop"][key] = {"within_20pct": ok, "rel_errors": rel}
            print(f"target name=hstop_{key} angles={len(rows)} within20={len(ok)} rel={rel}")
    res["cpu_s"] = time.process_time() - t0
    out.mkdir(parents=True, exist_ok=True)
    (out / "targets.json").write_text(json.dumps(res, indent=1, default=float))
    print(f"targets cpu_s={res['cpu_s']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
