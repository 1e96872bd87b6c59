#!/usr/bin/env python3
"""The granular fluidity measured on DEM fields (granrheo.fit.fluidity): figures and table.

    python benchmarks/nonlocal_fluidity.py RUN... [--law LAW.json] [--out runs/nonlocal/fluidity.json]
                                               [--figures docs/figures]

For each DEM run (a ``granrheo run`` folder with coarse-grained profiles): g = |gamma_dot| / |mu| with its
error against the local fluidity g_loc(mu, P) of the calibrated law; the amplitude A for which the
fluidity equation of MODEL.md holds locally where the DEM resolves g'' (``local_A``); and the test of
Zhang & Kamrin (PRL 118, 058001, 2017): g d / delta_v against the solid fraction, all runs on one plot,
with the rms scatter about one curve (``collapse``) against that of g sqrt(m/P). Writes
docs/figures/nonlocal_fluidity.png and a JSON table; prints one ``fluidity run=.. A=..`` line per run.
Costs seconds (no simulation).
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
LAW = ROOT / "continuum" / "laws" / "dem_reference" / "LAW.json"


def analyse(runs, law_path, figures: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granrheo.continuum.fluidity import g_loc
    from granrheo.fit import fluidity as F
    from granrheo.laws import load_law

    t0 = time.process_time()
    law = load_law(law_path)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.8))
    groups, table = {}, []
    for k, run in enumerate(runs):
        run = Path(run)
        with np.load(run / "profiles.npz") as z:
            p = {key: z[key] for key in z.files}
        name = run.name if not run.parent.name.startswith("a") else f"incline {run.parent.name[1:]} deg {run.name}"
        fp = F.fluidity_profile(p)
        ok = (fp["nu"] > 0.5) & np.isfinite(fp["g"]) & (fp["g"] > 2 * fp["g_err"])
        col = f"C{k % 10}"
        ax[0].errorbar(fp["y"][ok][::2], fp["g"][ok][::2], yerr=fp["g_err"][ok][::2], fmt=".", color=col,
                       ms=3, lw=0.5, label=name)
        gl = g_loc(law, fp["mu"], np.maximum(fp["P"], 1e-12))
        ax[0].plot(fp["y"][fp["nu"] > 0.5], gl[fp["nu"] > 0.5], "-", color=col, lw=0.8)
        la = F.local_A(p, law)
        row = {"run": str(run), "A": la["A"], "A_err": la["A_err"], "n_points": la["n_points"],
               "chi2_dof": la["chi2_dof"]}
        if la["n_points"]:
            u = la["used"]
            ax[1].errorbar(fp["y"][u], la["A2_pointwise"][u], yerr=la["A2_pointwise_err"][u], fmt="o",
                           color=col, ms=3, label=name)
        try:
            zk = F.zhang_kamrin(p)
            groups[name] = zk
            ax[2].plot(zk["nu"], zk["gd_over_dv"], ".", color=col, ms=3, label=name)
        except Exception as exc:  # noqa: BLE001 - a run without fluctuation profiles is reported, not fatal
            row["zhang_kamrin"] = f"not available: {exc}"
        summ = json.loads((run / "summary.json").read_text())
        geo = summ["scene"]["geometry"]
        if geo["walls"] == "shear" and geo.get("gravity", 0.0) > 0:  # the creep tail below the shear zone
            row["creep"] = F.creep_tail(p, law)
            print(f"fluidity_creep run={name} decades={row['creep'].get('decades')} xi={row['creep'].get('xi')} "
                  f"A_creep={row['creep'].get('A_creep')} A_creep_err={row['creep'].get('A_creep_err')}")
        table.append(row)
        print(f"fluidity run={name} A={la['A']} A_err={la['A_err']} points={la['n_points']}", flush=True)
    col = F.collapse(groups) if groups else {}
    if col.get("coef"):
        nn = np.linspace(*col["nu_range"], 50)
        ax[2].plot(nn, 10 ** np.polyval(col["coef"], nn), "k-", lw=1,
                   label=f"one curve: rms {col['rms_decades']:.2f} decades "
                         f"(g√(m/P): {col['rms_decades_g']:.2f})")
    ax[0].set_yscale("log")
    ax[0].set_xlabel(r"$y$ ($d$)")
    ax[0].set_ylabel(r"$g = \dot\gamma/\mu$ (points: DEM; lines: local $g_{loc}(\mu, P)$)")
    ax[0].legend(fontsize=6)
    ax[1].axhline(0, color="0.6", lw=0.5)
    ax[1].set_xlabel(r"$y$ ($d$)")
    ax[1].set_ylabel(r"$A^2 = [(\mu_s-\mu) g + c g^2] / g''$ (resolved points)")
    ax[1].set_yscale("symlog", linthresh=0.1)
    ax[1].legend(fontsize=6)
    ax[2].set_yscale("log")
    ax[2].set_xlabel(r"solid fraction $\nu$")
    ax[2].set_ylabel(r"$g\,d/\delta v$")
    ax[2].set_title("Zhang & Kamrin (2017): a function of ν alone?", fontsize=9)
    ax[2].legend(fontsize=6)
    fig.tight_layout()
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "nonlocal_fluidity.png", dpi=120)
    plt.close(fig)
    res = {"law": str(law_path), "runs": table, "zhang_kamrin_collapse": col, "cpu_s": time.process_time() - t0}
    print(f"fluidity_collapse rms_decades={col.get('rms_decades')} rms_decades_g={col.get('rms_decades_g')} "
          f"points={col.get('n_points')} cpu_s={res['cpu_s']:.1f}")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--law", default=str(LAW))
    ap.add_argument("--out", default=str(ROOT / "runs" / "nonlocal" / "fluidity.json"))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    a = ap.parse_args(argv)
    res = analyse(a.runs, a.law, Path(a.figures))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
