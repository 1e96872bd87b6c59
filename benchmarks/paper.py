"""The seed paper's remaining measurements (da Cruz et al., Phys. Rev. E 72, 021309, 2005; docs/paper.md).

Every measurement is a set of plane-shear sweeps of ``dem/plane_shear.toml`` on the quick preset's cell
(n = 400, L = 20 d, 4 layers excluded next to each wall, 5 strain averaged after 2 of transient; see
src/granrheo/presets.py), run through ``granrheo.sweep.run_sweep``: each sweep has its own folder
``OUT/<family>/<variant>/``, so a rerun skips the finished points, continues interrupted ones from
their checkpoints and retries failed ones. The six sweeps of benchmarks/parametric_study.py (mu in
{0, 0.4, 0.8}, e in {0.1, 0.9}, kappa in {1e3, 1e4, 1e5}) are run by that script's own function into
``OUT/parametric/`` (the same folders as ``parametric_study.py --out OUT/parametric``). A full run goes
through ``ORDER`` (the cheap sweeps first; kappa = 1e5 and the target I = 0.002 and 0.001 points, the costliest,
last; mono only with ``--only mono``). The families (the name is the ``--only`` argument)::

    parametric     the six sweeps of the parametric study (reference, mu = 0 / 0.8, e = 0.9, kappa = 1e3 / 1e5)
    frictionless   mu = 0: e = 0.9 over the parametric I values, and both e at target I = 0.5, 0.7
    friction       mu = 0.1, 0.2, 0.6, 1.0 at target I = 0.02, 0.05, 0.1 (quasi-static mu_s, nu_max against mu)
    soft           kappa = 40 and 100 (soft grains: localisation, Z_max against kappa); kappa = 40 at n = 200, 800
    thin           a thin layer, n = 100 (H about 5 d; 0.5 d excluded, slabs of 0.5 d)
    walls          wall grains of half and twice the flowing size (geometry.wall_d = 0.5, 2), two I
    mono           a monodisperse packing (grains.polydispersity = 0; particles.vtu kept), two I
    restitution    mu = 0.4 with e = 0.1 and 0.9 at target I = 0.5 (the top of the I range)
    replicas       seeds 1-5 of e = 0.1 and 0.9 at target I = 0.05, 0.1, 0.2 (seed 1 is the parametric
                   sweeps' point): the seed-to-seed spread of the restitution comparison
    height         n = 200 and n = 800 at two I (dE/E against the layer height; n = 100, 400 from above)
    intermittency  the reference material at target I = 0.005, 0.002, 0.001, 0.0005, 0.0001 (one sweep each, cheapest first)

Full-run cost on the quick cell: about 58 CPU-minutes of worker CPU with every family (docs/paper.md gives
each family's cost), of which the target I = 0.002 and 0.001 points take 15 and the mono family 12. ``--no-run``
analyses what is on disk (about 1 CPU-minute): ``OUT/paper.json`` (every number docs/paper.md quotes),
``OUT/timing.json`` (CPU and wall time per sweep call, accumulated over calls) and the figures
``FIGURES/paper_*.png``. The last lines printed are one ``paper <measurement> key=value ...`` line
per measurement.

Usage (from the repository root)::

    nice -n 5 python benchmarks/paper.py [--only FAMILY] [--out runs/paper] [--workers 1]
                                         [--figures docs/figures] [--no-run]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "dem" / "plane_shear.toml"


def _parametric():
    """benchmarks/parametric_study.py as a module (its cell, variants and sweep runner)."""
    spec = importlib.util.spec_from_file_location("parametric_study", ROOT / "benchmarks" / "parametric_study.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("parametric_study", mod)
    spec.loader.exec_module(mod)
    return mod


PS = _parametric()
CELL = list(PS.CELL)
REFERENCE = dict(PS.REFERENCE)
#: the targets of the quasi-static extrapolation in the friction scan (the I = 0.01 points cost 3-4 times the
#: three of them together)
I_LOW = [0.02, 0.05, 0.1]


def material(**kw) -> list[str]:
    """--set overrides of the material: the reference with ``kw`` changed (all three keys recorded)."""
    return [f"material.{k}={v!r}" for k, v in dict(REFERENCE, **kw).items()]


def _sweep(family, name, I, sets, **mat):
    return {"family": family, "name": name, "I": list(I), "sets": CELL + material(**mat) + list(sets)}


#: the targets of the replicated restitution comparison and their seeds (seed 1 is the parametric sweeps' run:
#: its own folder holds the same trajectory, summarised by the same code as the other seeds)
REPLICA_I = [0.05, 0.1, 0.2]
REPLICA_SEEDS = (1, 2, 3, 4, 5)
#: the targets below the parametric range (the measured I is 0.7-1.0 of the target)
INTERMITTENCY_I = (0.005, 0.002, 0.001, 0.0005, 0.0001)
#: family -> list of sweeps (folder OUT/<family>/<name>); the parametric family is handled by PS
SWEEPS = {
    "frictionless": [
        _sweep("frictionless", "mu=0_e=0.9", PS.I_VALUES, [], mu=0.0, e=0.9),
        _sweep("frictionless", "mu=0_e=0.1_high", [0.5, 0.7], [], mu=0.0, e=0.1),
        _sweep("frictionless", "mu=0_e=0.9_high", [0.5, 0.7], [], mu=0.0, e=0.9),
    ],
    "friction": [_sweep("friction", f"mu={m:g}", I_LOW, [], mu=float(m)) for m in (0.1, 0.2, 0.6, 1.0)],
    # soft grains overlap by several times 3/kappa during the loose preparation's impacts (0.12 d at kappa = 100):
    # run.max_overlap 0.3 lets the run go on (the overlap is then part of the physics being measured)
    "soft": [_sweep("soft", f"kappa={k:g}", [0.01, 0.05, 0.1, 0.2], ["run.max_overlap=0.3"], kappa=float(k))
             for k in (40, 100)]
            # the soft grains' localisation against the layer height (n = 100 is the thin cell of section h)
            + [_sweep("soft", f"kappa=40_n={n}", [0.01], ["run.max_overlap=0.3", f"geometry.n={n}"] + ex, kappa=40.0)
               for n, ex in ((200, ["measure.exclude=2"]), (800, []))],
    "thin": [_sweep("thin", "n=100", [0.01, 0.05, 0.1, 0.2],
                    ["geometry.n=100", "measure.exclude=0.5", "measure.bin_width=0.5"])],
    "walls": [_sweep("walls", f"wall_d={w:g}", [0.01, 0.1], [f"geometry.wall_d={w!r}"]) for w in (0.5, 2.0)],
    # the same monodisperse run at target I = 0.1 averaged over 20 strain instead of 5: its centre compacts and
    # stops shearing during the first 5 (docs/paper.md section i)
    "mono": [_sweep("mono", "polydispersity=0", [0.01, 0.1],
                    ["grains.polydispersity=0.0", "measure.vtu=true"]),
             _sweep("mono", "polydispersity=0_strain=20", [0.1],
                    ["grains.polydispersity=0.0", "measure.vtu=true", "run.strain=20"])],
    "restitution": [_sweep("restitution", f"e={e:g}_high", [0.5], [], e=float(e)) for e in (0.1, 0.9)],
    "replicas": [_sweep("replicas", f"e={e:g}_seed={k}", REPLICA_I, [f"run.seed={k}"], e=float(e))
                 for e in (0.1, 0.9) for k in REPLICA_SEEDS],
    "height": [_sweep("height", "n=200", [0.01, 0.1], ["geometry.n=200", "measure.exclude=2"]),
               _sweep("height", "n=800", [0.1, 0.01], ["geometry.n=800"])],
    "intermittency": [_sweep("intermittency", f"I={i:g}", [i], []) for i in INTERMITTENCY_I],
}
FAMILIES = ["parametric"] + list(SWEEPS)
#: the order of a full run: the cheap sweeps first, the costly ones (kappa = 1e5, the lowest I) last. The mono
#: family is not in it: its centre crystallises and barely shears, so its averaging ends only at the floor of
#: the strain count (run.strain / LOCALISED_RATE_FLOOR = 100 nominal strain, 20 times a uniform point's
#: duration; docs/paper.md section i); run it with --only mono
ORDER = (["parametric/" + v["name"] for v in PS.variants(None) if v["name"] != "kappa=100000"]
         + [f"{f}/{sw['name']}" for f in ("frictionless", "friction", "soft", "thin", "restitution", "replicas")
            for sw in SWEEPS[f]]
         + ["intermittency/I=0.005"]
         + [f"{f}/{sw['name']}" for f in ("walls", "height") for sw in SWEEPS[f]]
         + ["parametric/kappa=100000", "intermittency/I=0.002", "intermittency/I=0.001",
            "intermittency/I=0.0005", "intermittency/I=0.0001"])


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_one(sw: dict, out: Path, workers: int) -> dict:
    """One sweep through run_sweep; its CPU (the finished worker processes) and wall time."""
    from granrheo.sweep import run_sweep, sweep_points

    c0, t0 = _children_cpu(), time.monotonic()
    res = run_sweep(str(SCENE), sweep_points(I=sw["I"]), out / sw["family"] / sw["name"], workers=workers,
                    sets=sw["sets"], quiet=True, handover_min_n=None)
    return {"wall_s_this_call": time.monotonic() - t0, "cpu_s_this_call": _children_cpu() - c0,
            "skipped": list(res.skipped), "resumed": list(res.resumed), "failures": list(res.failures)}


def run_sweeps(labels: list[str], out: Path, workers: int) -> dict:
    """Run the sweeps ``labels`` (``family/name``) in order; {label: timing entry}."""
    par = {"parametric/" + v["name"]: v for v in PS.variants(None)}
    mine = {f"{sw['family']}/{sw['name']}": sw for sws in SWEEPS.values() for sw in sws}
    timing = {}
    for name in labels:
        print(f"paper: sweep {name}", flush=True)
        c0 = _children_cpu()
        try:
            if name in par:
                timing[name] = PS.run_variant(par[name], out / "parametric", workers)
            else:
                timing[name] = run_one(mine[name], out, workers)
        except Exception as exc:  # one bad sweep does not stop the others (the analysis says what is missing)
            timing[name] = {"error": f"{type(exc).__name__}: {exc}", "cpu_s_this_call": _children_cpu() - c0}
            print(f"paper: sweep {name} stopped: {exc}", flush=True)
            if type(exc).__name__ == "SweepInterrupted":
                _append_timing(out, {name: timing[name]})
                raise
        t = timing[name]
        if "error" not in t:
            print(f"paper: {name}: {t['wall_s_this_call']:.0f} s wall, {t['cpu_s_this_call']:.0f} s CPU, "
                  f"{len(t['skipped'])} skipped, {len(t['failures'])} failed", flush=True)
        _append_timing(out, {name: t})
    return timing


def _append_timing(out: Path, entry: dict):
    tpath = out / "timing.json"
    history = json.loads(tpath.read_text()) if tpath.exists() else []
    history.append({"date": time.strftime("%Y-%m-%dT%H:%M:%S"), "argv": sys.argv[1:], "sweeps": entry})
    tpath.write_text(json.dumps(history, indent=1) + "\n")



# ------------------------------------------------------------------------------------------ analysis
def points(folder: Path) -> list[dict]:
    """The finished points of a sweep folder (each point's summary.json, with its folder), in order of I."""
    out = []
    for f in sorted(Path(folder).glob("*/summary.json")):
        s = json.loads(f.read_text())
        s["run_dir"] = str(f.parent)
        out.append(s)
    return sorted(out, key=lambda s: s.get("I_target", s.get("I", 0.0)))


def col(pts: list[dict], key: str):
    """(values, errors) of ``key`` over points, NaN where missing."""
    import numpy as np

    v = np.array([p.get(key, math.nan) if p.get(key) is not None else math.nan for p in pts], dtype=float)
    e = np.array([p.get(key + "_err", 0.0) or 0.0 for p in pts], dtype=float)
    return v, e


def line_fit(x, y, sy, sx=None) -> dict:
    """Weighted straight line ``y = p0 + p1 x`` (effective variance with ``sx``, two passes); errors scaled
    by ``sqrt(max(1, chi2/dof))`` (docs/fitting.md's conservative rule)."""
    import numpy as np

    x, y, sy = (np.asarray(a, dtype=float) for a in (x, y, sy))
    sx = np.zeros_like(x) if sx is None else np.asarray(sx, dtype=float)
    p1 = 0.0
    for _ in range(2):
        w = 1.0 / np.maximum(sy ** 2 + (p1 * sx) ** 2, 1e-30)
        A = np.stack([np.ones_like(x), x], axis=1)
        cov = np.linalg.inv(A.T @ (A * w[:, None]))
        p = cov @ (A.T @ (w * y))
        p1 = p[1]
    r = y - A @ p
    dof = len(x) - 2
    chi2 = float(np.sum(w * r ** 2))
    scale = math.sqrt(max(1.0, chi2 / dof)) if dof > 0 else 1.0
    err = np.sqrt(np.diag(cov)) * scale
    return {"p0": float(p[0]), "p0_err": float(err[0]), "p1": float(p[1]), "p1_err": float(err[1]),
            "chi2_dof": chi2 / dof if dof > 0 else math.nan, "n": int(len(x)),
            "x_range": [float(x.min()), float(x.max())]}


def sweeps(out: Path) -> dict:
    """{label: points} of every sweep folder on disk (parametric/<name>, <family>/<name>)."""
    res = {}
    for v in PS.variants(None):
        res["parametric/" + v["name"]] = points(out / "parametric" / v["name"])
    for fam, sws in SWEEPS.items():
        for sw in sws:
            res[f"{fam}/{sw['name']}"] = points(out / fam / sw["name"])
    return res


def merged(S: dict, *labels) -> list[dict]:
    pts = [p for lab in labels for p in S.get(lab, [])]
    return sorted(pts, key=lambda p: p.get("I", 0.0))


def point_row(p: dict, keys=("I", "nu", "mu_eff", "Z", "dE_over_E", "f_T")) -> dict:
    r = {"run_dir": p["run_dir"], "I_target": p.get("I_target")}
    for k in keys:
        r[k] = p.get(k)
        r[k + "_err"] = p.get(k + "_err")
    for k in ("steady", "intermittent", "localised", "H_mean", "H_relative_fluctuation", "wall_time_s", "V",
              "gamma_dot"):
        r[k] = p.get(k)
    return r



def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _errbar(ax, pts, xkey, ykey, label, fmt="o", color=None, yscale=1.0):
    x, xe = col(pts, xkey)
    y, ye = col(pts, ykey)
    ax.errorbar(x, y * yscale, yerr=ye * abs(yscale), xerr=xe, fmt=fmt, color=color, ms=5, capsize=2,
                label=label)


def _log_I_axes(axes, ylabels, xlabel=r"$I$", legend=7):
    """Log-scale x axes of I with their labels, a grid and a legend."""
    for ax, yl in zip(axes, ylabels):
        ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=legend)


def _save(fig, fig_dir: Path, name: str, written: list):
    fig.tight_layout()
    path = fig_dir / f"paper_{name}.png"
    fig.savefig(path, dpi=120)
    _plt().close(fig)
    written.append(str(path))



def _finish_laws_and_profiles(fig, axes, xlabel, title, fig_dir, name, written):
    """Labels of a three-panel figure (nu(I), mu_eff(I), velocity profiles at target I = 0.01), then save."""
    for ax, yl in zip(axes[:2], (r"$\nu$", r"$\mu_{eff}$")):
        ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(yl)
    axes[2].set_xlabel("y / H")
    axes[2].set_ylabel("u / V")
    axes[2].set_title("velocity profiles at target I = 0.01", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    _save(fig, fig_dir, name, written)

def _interp_log(I, y, ye, at):
    """Linear interpolation in log I of (y, ye) at ``at`` (NaN outside the measured range)."""
    import numpy as np

    o = np.argsort(I)
    lx, y, ye = np.log(I[o]), y[o], ye[o]
    la = np.log(at)
    inside = (la >= lx[0]) & (la <= lx[-1])
    return (np.where(inside, np.interp(la, lx, y), np.nan), np.where(inside, np.interp(la, lx, ye), np.nan))


def _compare(a_pts, b_pts, key):
    """``b`` minus ``a`` interpolated (log I) at b's measured I, with the combined error and sigmas."""
    Ia, _ = col(a_pts, "I")
    ya, yae = col(a_pts, key)
    Ib, _ = col(b_pts, "I")
    yb, ybe = col(b_pts, key)
    if len(Ia) < 2 or not len(Ib):
        return []
    yi, yie = _interp_log(Ia, ya, yae, Ib)
    out = []
    for k in range(len(Ib)):
        if not math.isfinite(yi[k]):
            continue
        d, e = yb[k] - yi[k], math.hypot(ybe[k], yie[k])
        out.append({"I": float(Ib[k]), "a": float(yi[k]), "b": float(yb[k]), "diff": float(d), "err": float(e),
                    "sigmas": float(d / e) if e > 0 else math.nan})
    return out


def profile(p: dict) -> dict | None:
    f = Path(p["run_dir"]) / "profiles.npz"
    if not f.exists():
        return None
    with __import__("numpy").load(f) as z:
        return {k: z[k] for k in z.files}


def localisation(p: dict) -> float:
    """Central shear rate over the nominal V / H: 1 for uniform shear, small when the shear localises."""
    return p.get("gamma_dot", math.nan) / (p.get("V", math.nan) / p.get("H_mean", math.nan))


# ---- a) frictionless grains against kinetic theory
def m_frictionless(S, fig_dir, written):
    from granrheo import units
    from granrheo.fit import kinetic

    plt = _plt()
    rho_p = units.grain_density(0.2)
    groups = {0.1: merged(S, "parametric/mu=0", "frictionless/mu=0_e=0.1_high"),
              0.9: merged(S, "frictionless/mu=0_e=0.9", "frictionless/mu=0_e=0.9_high")}
    res = {"theory": "dense Enskog theory of smooth inelastic disks (granrheo.fit.kinetic), rho_p = "
                     f"{rho_p:.4f}, d = 1, chi of Torquato with nu_f = {kinetic.NU_FREEZE}, nu_c = {kinetic.NU_JAM}",
           "e": {}}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    colors = {0.1: "tab:blue", 0.9: "tab:red"}
    for e, pts in groups.items():
        kt = kinetic.curve(e, rho_p, nu_min=0.5)
        lab = f"e = {e:g}"
        axes[0].plot(kt["I"], kt["nu"], "-", color=colors[e], lw=1, label=f"kinetic theory, {lab}")
        axes[1].plot(kt["I"], kt["mu"], "-", color=colors[e], lw=1, label=f"kinetic theory, {lab}")
        axes[2].axhline(kt["dv_over_gamma_dot_d"][0], color=colors[e], lw=1, label=f"kinetic theory, {lab}")
        if not pts:
            continue
        for ax, key in zip(axes, ("nu", "mu_eff", "dv_over_gamma_dot_d")):
            _errbar(ax, pts, "I", key, f"DEM, mu = 0, {lab}", color=colors[e])
        rows = []
        for p in pts:
            nu = p["nu"]
            if not nu < kinetic.NU_JAM:
                continue
            k = kinetic.steady_shear(nu, e, rho_p)
            rows.append({"I": p["I"], "I_err": p["I_err"], "nu": nu, "nu_err": p["nu_err"], "mu_eff": p["mu_eff"],
                         "mu_eff_err": p["mu_eff_err"], "dv": p["dv_over_gamma_dot_d"],
                         "I_kt_at_nu": float(k["I"]), "mu_kt_at_nu": float(k["mu"]),
                         "dv_kt": float(k["dv_over_gamma_dot_d"]),
                         # P_kt / P_dem at the same nu and gamma_dot: (I_dem / I_kt)^2
                         "pressure_ratio_kt_over_dem": float((p["I"] / k["I"]) ** 2),
                         "steady": p.get("steady"), "intermittent": p.get("intermittent"),
                         "run_dir": p["run_dir"]})
        res["e"][str(e)] = {"points": rows, "mu_dense_kt": kinetic.mu_dense(e)}
    _log_I_axes(axes, (r"solid fraction $\nu$", r"$\mu_{eff} = S/P$", r"$\delta v/(\dot\gamma d)$"),
                xlabel=r"$I$ (measured, central region)")
    axes[0].set_xlim(5e-3, 1.5)
    axes[1].set_xlim(5e-3, 1.5)
    axes[2].set_yscale("log")
    fig.suptitle("Frictionless disks (mu = 0): DEM (n = 400, L = 20 d, 5 strain) and dense kinetic theory "
                 "(Enskog, disks)", fontsize=10)
    _save(fig, fig_dir, "frictionless", written)
    lines = []
    for e, r in res["e"].items():
        top = [q for q in r["points"] if q["I"] >= 0.1]
        if top:
            q = top[-1]
            lines.append(f"paper frictionless e={e} I={q['I']:.3g} nu={q['nu']:.4f} mu={q['mu_eff']:.3f} "
                         f"mu_kt={q['mu_kt_at_nu']:.3f} I_kt={q['I_kt_at_nu']:.3g} "
                         f"P_kt_over_P={q['pressure_ratio_kt_over_dem']:.2f} dv={q['dv']:.3g} dv_kt={q['dv_kt']:.3g}")
    return res, lines


# ---- b, c, d) grain friction: curves, quasi-static mu_s and nu_max, mu_eff against nu
MU_SWEEPS = {0.0: ["parametric/mu=0"], 0.1: ["friction/mu=0.1"], 0.2: ["friction/mu=0.2"],
             0.4: ["parametric/reference"], 0.6: ["friction/mu=0.6"], 0.8: ["parametric/mu=0.8"],
             1.0: ["friction/mu=1"]}


def m_friction(S, fig_dir, written, rows_par):
    import numpy as np

    plt = _plt()
    cmap = plt.get_cmap("viridis")
    res = {"quasi_static": {}, "laws": {}, "collapse": {}}
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.3))
    fig2, (b1, b2) = plt.subplots(1, 2, figsize=(11, 4.3))
    fig3, (c1, c2) = plt.subplots(1, 2, figsize=(11, 4.3))
    lines = []
    xs, qs = [], []
    for mu, labs in MU_SWEEPS.items():
        pts = merged(S, *labs)
        if not pts:
            continue
        c = cmap(mu / 1.0 * 0.9)
        for ax, key in ((a1, "nu"), (a2, "mu_eff")):
            _errbar(ax, pts, "I", key, f"mu = {mu:g}", color=c)
        low = [p for p in pts if any(abs(p.get("I_target", 1.0) - t) < 1e-12 for t in I_LOW)]
        if len(low) >= 3:
            I, Ie = col(low, "I")
            nu, nue = col(low, "nu")
            m, me = col(low, "mu_eff")
            fn = line_fit(I, nu, nue, Ie)
            fm = line_fit(I, m, me, Ie)
            q = {"nu_max": fn["p0"], "nu_max_err": fn["p0_err"], "a": -fn["p1"], "a_err": fn["p1_err"],
                 "chi2_dof_nu": fn["chi2_dof"], "mu_s": fm["p0"], "mu_s_err": fm["p0_err"], "b": fm["p1"],
                 "b_err": fm["p1_err"], "chi2_dof_mu": fm["chi2_dof"], "I_range": fm["x_range"], "n": fm["n"]}
            res["quasi_static"][str(mu)] = q
            xs.append(mu)
            qs.append(q)
            lines.append(f"paper friction mu={mu:g} mu_s={q['mu_s']:.4f}+-{q['mu_s_err']:.4f} "
                         f"nu_max={q['nu_max']:.4f}+-{q['nu_max_err']:.4f} I={fm['x_range'][0]:.3g}..{fm['x_range'][1]:.3g}")
        # mu_eff against nu (d): all points, and the distance to this mu's nu_max
        _errbar(c1, pts, "nu", "mu_eff", f"mu = {mu:g}", color=c)
        if str(mu) in res["quasi_static"]:
            q = res["quasi_static"][str(mu)]
            nu, nue = col(pts, "nu")
            m, me = col(pts, "mu_eff")
            c2.errorbar(q["nu_max"] - nu, m - q["mu_s"], xerr=nue, yerr=me, fmt="o", color=c, ms=5, capsize=2,
                        label=f"mu = {mu:g}")
            dense = [p for p in pts if p.get("I_target", 1.0) <= 0.1 + 1e-12]
            nu_d, nue_d = col(dense, "nu")
            m_d, me_d = col(dense, "mu_eff")
            fl = line_fit(nu_d, m_d, me_d, nue_d)   # mu_eff = A + B nu on I <= 0.1
            res["collapse"][str(mu)] = {"slope_dmu_dnu": fl["p1"], "slope_err": fl["p1_err"],
                                        "chi2_dof": fl["chi2_dof"], "n": fl["n"], "nu_range": fl["x_range"],
                                        "mu_at_nu_0.80": fl["p0"] + fl["p1"] * 0.80}
    # one line mu_eff = A + B nu through the dense points (target I <= 0.1) of every mu: how well the raw
    # curves collapse, and each mu's mean offset from the common line
    dense_all = [(mu, p) for mu, labs in MU_SWEEPS.items() for p in merged(S, *labs)
                 if p.get("I_target", 1.0) <= 0.1 + 1e-12]
    if len(dense_all) >= 3:
        pts_all = [p for _, p in dense_all]
        nu, nue = col(pts_all, "nu")
        m, me = col(pts_all, "mu_eff")
        fl = line_fit(nu, m, me, nue)
        r = m - (fl["p0"] + fl["p1"] * nu)
        offs = {}
        for mu in MU_SWEEPS:
            sel = np.array([q == mu for q, _ in dense_all])
            if sel.any():
                offs[str(mu)] = float(np.mean(r[sel]))
        res["collapse_common_line"] = dict(fl, rms_residual=float(np.sqrt(np.mean(r ** 2))),
                                           mean_offset_per_mu=offs, n_points=int(len(r)))
        lines.append(f"paper collapse common_slope={fl['p1']:.2f}+-{fl['p1_err']:.2f} chi2_dof={fl['chi2_dof']:.2f} "
                     f"rms={res['collapse_common_line']['rms_residual']:.4f} n={len(r)}")
    _log_I_axes((a1, a2), (r"$\nu$", r"$\mu_{eff}$"))
    fig.suptitle("Grain friction mu from 0 to 1 (e = 0.1, kappa = 1e4; n = 400, L = 20 d)", fontsize=10)
    _save(fig, fig_dir, "friction_curves", written)
    if qs:
        x = np.array(xs)
        for ax, k, yl in ((b1, "mu_s", r"quasi-static friction $\mu_s$"), (b2, "nu_max", r"$\nu_{max}$")):
            ax.errorbar(x, [q[k] for q in qs], yerr=[q[k + "_err"] for q in qs], fmt="o-", capsize=3)
            ax.set_xlabel(r"grain friction $\mu$")
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
        b1.set_title(f"intercept of mu_eff = mu_s + b I on target I = {I_LOW}", fontsize=9)
        b2.set_title(f"intercept of nu = nu_max - a I on target I = {I_LOW}", fontsize=9)
        _save(fig2, fig_dir, "mu_s_nu_max", written)
    else:
        plt.close(fig2)
    c1.set_xlabel(r"$\nu$")
    c1.set_ylabel(r"$\mu_{eff}$")
    c2.set_xlabel(r"$\nu_{max}(\mu) - \nu$")
    c2.set_ylabel(r"$\mu_{eff} - \mu_s(\mu)$")
    for ax in (c1, c2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig3.suptitle(r"$\mu_{eff}$ against $\nu$ across grain frictions (left: raw; right: shifted by each "
                  r"$\mu$'s quasi-static $\nu_{max}$, $\mu_s$)", fontsize=10)
    _save(fig3, fig_dir, "collapse", written)
    for name in ("mu=0", "reference", "mu=0.8"):
        r = rows_par.get(name)
        if r and "params" in r:
            res["laws"][name] = {k: r["params"][k] for k in ("nu_max", "a", "mu_s", "mu_2", "I_0", "mu_min", "b")
                                 if k in r["params"]}
            res["laws"][name]["fits"] = r.get("fits")
    return res, lines



# ---- e) restitution at mu = 0.4
def m_restitution(S, fig_dir, written):
    plt = _plt()
    a = merged(S, "parametric/reference", "restitution/e=0.1_high")
    b = merged(S, "parametric/e=0.9", "restitution/e=0.9_high")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for pts, lab, c in ((a, "e = 0.1 (reference)", "tab:blue"), (b, "e = 0.9", "tab:red")):
        for ax, key in zip(axes, ("nu", "mu_eff")):
            if pts:
                _errbar(ax, pts, "I", key, lab, color=c)
    _log_I_axes(axes, (r"$\nu$", r"$\mu_{eff}$"), legend=8)
    fig.suptitle("Restitution at mu = 0.4, kappa = 1e4 (n = 400, L = 20 d, 5 strain)", fontsize=10)
    _save(fig, fig_dir, "restitution", written)
    res = {k: _compare(a, b, k) for k in ("nu", "mu_eff", "Z", "dv_over_gamma_dot_d")}
    lines = [f"paper restitution I={r['I']:.3g} dnu={r['diff']:+.4f}({r['sigmas']:+.1f}s) "
             f"dmu={m['diff']:+.4f}({m['sigmas']:+.1f}s)" for r, m in zip(res["nu"], res["mu_eff"])]
    return res, lines


def _log_slope(pts, key, at: float) -> float:
    """d key / d ln I of the curve ``pts`` at ``at`` (the segment of the measured points around it)."""
    import numpy as np

    I, _ = col(pts, "I")
    y, _ = col(pts, key)
    o = np.argsort(I)
    lx, y = np.log(I[o]), y[o]
    k = int(np.clip(np.searchsorted(lx, math.log(at)), 1, len(lx) - 1))
    return float((y[k] - y[k - 1]) / (lx[k] - lx[k - 1]))


def m_soft_height(S):
    """The soft grains' (kappa = 40) central rate over V / H at target I = 0.01 against the layer height,
    beside the rigid reference material's at the same n."""
    rows = {}
    for lab, name in (("kappa = 40", {200: "soft/kappa=40_n=200", 400: "soft/kappa=40", 800: "soft/kappa=40_n=800"}),
                      ("kappa = 1e4", {200: "height/n=200", 400: "parametric/reference", 800: "height/n=800"})):
        out = []
        for n, sw in name.items():
            for p in S.get(sw, []):
                if abs(p.get("I_target", 0) - 0.01) < 1e-12:
                    out.append({"n": n, "H": p["H_mean"], "I": p["I"], "rate_over_nominal": localisation(p),
                                "nu": p["nu"], "mu_eff": p["mu_eff"], "mu_eff_err": p["mu_eff_err"],
                                "localised": p.get("localised"), "run_dir": p["run_dir"]})
        rows[lab] = out
    lines = [f"paper soft_height {lab.replace(' ', '')} " + " ".join(
        f"n={r['n']}:H={r['H']:.1f},I={r['I']:.3g},rate/(V/H)={r['rate_over_nominal']:.2f}" for r in rs)
        for lab, rs in rows.items()]
    return rows, lines


def m_replicas(S):
    """The seed-to-seed spread of the restitution comparison (section e): at each target I of REPLICA_I,
    the runs of REPLICA_SEEDS for e = 0.1 and 0.9. Each seed's difference
    e = 0.9 minus e = 0.1 is taken at the e = 0.9 run's measured I (the e = 0.1 value moved along the seed-1
    curve's local slope in log I, as the interpolation of section e does); its mean over the seeds has
    the error ``sd / sqrt(K)``; ``spread_over_err`` compares the between-seed standard deviation of each
    quantity at one target (moved to the seeds' mean I in the same way) with the mean within-run error."""
    import numpy as np

    curves = {0.1: merged(S, "parametric/reference"), 0.9: merged(S, "parametric/e=0.9")}
    res = {"targets": {}}
    for It in REPLICA_I:
        runs = {}
        for e, curve in curves.items():
            seeds = []
            for k in REPLICA_SEEDS:
                seeds += [p for p in S.get(f"replicas/e={e:g}_seed={k}", [])
                          if abs(p.get("I_target", 0) - It) < 1e-12]
            runs[e] = seeds
        if len(runs[0.1]) < 2 or len(runs[0.1]) != len(runs[0.9]):
            continue
        t = {"n_seeds": len(runs[0.1]), "I": {str(e): [p["I"] for p in r] for e, r in runs.items()}}
        for key in ("nu", "mu_eff"):
            diffs, errs = [], []
            for a, b in zip(runs[0.1], runs[0.9]):
                ya = a[key] + _log_slope(curves[0.1], key, b["I"]) * (math.log(b["I"]) - math.log(a["I"]))
                diffs.append(b[key] - ya)
                errs.append(math.hypot(a[key + "_err"], b[key + "_err"]))
            d = np.array(diffs)
            sd = float(np.std(d, ddof=1))
            q = {"diffs": d.tolist(), "within_run_errs": errs, "mean": float(d.mean()),
                 "err_of_mean_from_spread": sd / math.sqrt(len(d)), "between_seed_sd": sd,
                 "mean_within_run_err": float(np.mean(errs)), "spread_over_err": sd / float(np.mean(errs)),
                 "sigmas_from_spread": float(d.mean() / (sd / math.sqrt(len(d)))) if sd > 0 else math.nan}
            for e, r in runs.items():
                Im = math.exp(np.mean([math.log(p["I"]) for p in r]))
                v = np.array([p[key] + _log_slope(curves[e], key, Im) * (math.log(Im) - math.log(p["I"])) for p in r])
                q[f"e={e:g}"] = {"values_at_mean_I": v.tolist(), "mean_I": Im,
                                 "between_seed_sd": float(np.std(v, ddof=1)),
                                 "mean_within_run_err": float(np.mean([p[key + "_err"] for p in r])),
                                 "spread_over_err": float(np.std(v, ddof=1) / np.mean([p[key + "_err"] for p in r]))}
            t[key] = q
        res["targets"][str(It)] = t
    lines = []
    for It, t in res["targets"].items():
        for key in ("nu", "mu_eff"):
            q = t[key]
            lines.append(f"paper replicas I_target={It} {key} diff={q['mean']:+.4f}+-{q['err_of_mean_from_spread']:.4f} "
                         f"(seeds {t['n_seeds']}, sd {q['between_seed_sd']:.4f} against within-run "
                         f"{q['mean_within_run_err']:.4f}; e=0.1 sd/err {q['e=0.1']['spread_over_err']:.2f}, "
                         f"e=0.9 sd/err {q['e=0.9']['spread_over_err']:.2f})")
    return res, lines


# ---- f, k) stiffness: laws, soft grains' velocity profiles, Z at the lowest I
KAPPA_SWEEPS = {40.0: "soft/kappa=40", 100.0: "soft/kappa=100", 1e3: "parametric/kappa=1000",
                1e4: "parametric/reference", 1e5: "parametric/kappa=100000"}


def _u_profile(ax, p, label, color, style="-"):
    pr = profile(p)
    if pr is None:
        return
    H, V = p.get("H_mean", 1.0), p.get("V", 1.0)
    ax.plot(pr["y"] / H, pr["u"] / V, style, color=color, lw=1.2, label=label)


def m_stiffness(S, fig_dir, written):
    plt = _plt()
    cmap = plt.get_cmap("plasma")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    res = {"points": {}, "Z_lowest_I": {}}
    for k, (kappa, lab) in enumerate(KAPPA_SWEEPS.items()):
        pts = S.get(lab, [])
        if not pts:
            continue
        c = cmap(k / len(KAPPA_SWEEPS))
        for ax, key in zip(axes[:2], ("nu", "mu_eff")):
            _errbar(ax, pts, "I", key, f"kappa = {kappa:g}", color=c)
        res["points"][f"{kappa:g}"] = [dict(point_row(p), localisation=localisation(p)) for p in pts]
        low = min(pts, key=lambda p: p["I"])
        res["Z_lowest_I"][f"{kappa:g}"] = {"I": low["I"], "Z": low["Z"], "Z_err": low["Z_err"]}
        p01 = [p for p in pts if abs(p.get("I_target", 0) - 0.01) < 1e-9]
        if p01:
            _u_profile(axes[2], p01[0], f"kappa = {kappa:g}, I = {p01[0]['I']:.3g}", c)
    _finish_laws_and_profiles(fig, axes, r"$I$", "Contact stiffness kappa = k_n / P from 40 to 1e5 (mu = 0.4, "
                              "e = 0.1)", fig_dir, "stiffness", written)
    z = res["Z_lowest_I"]
    if z:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        ks = sorted(z, key=float)
        ax.errorbar([float(k) for k in ks], [z[k]["Z"] for k in ks], yerr=[z[k]["Z_err"] for k in ks], fmt="o-",
                    capsize=3)
        for k in ks:
            ax.annotate(f"I = {z[k]['I']:.3g}", (float(k), z[k]["Z"]), fontsize=7, xytext=(4, 4),
                        textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel(r"$\kappa = k_n/P$")
        ax.set_ylabel("Z at the lowest I measured")
        ax.grid(alpha=0.3, which="both")
        _save(fig, fig_dir, "Z_max_kappa", written)
    lines = [f"paper stiffness kappa={k} I={z[k]['I']:.3g} Z={z[k]['Z']:.3f}+-{z[k]['Z_err']:.3f}" for k in z]
    for k, rows in res["points"].items():
        lines.append(f"paper localisation kappa={k} " + " ".join(
            f"I={r['I']:.3g}:{r['localisation']:.2f}" for r in rows))
    return res, lines


# ---- g, h) wall roughness and a thin layer, against the reference on the same I
def m_geometry(S, fig_dir, written, which: str):
    plt = _plt()
    ref = S.get("parametric/reference", [])
    if which == "walls":
        variants = {"wall_d = 0.5": S.get("walls/wall_d=0.5", []), "wall_d = 2": S.get("walls/wall_d=2", [])}
        title = "Wall roughness: wall grains of 0.5 and 2 times the flowing grains' size (n = 400, L = 20 d)"
    else:
        variants = {"n = 100 (H ~ 5 d)": S.get("thin/n=100", [])}
        title = "A thin layer: n = 100, L = 20 d (H ~ 5 d; 0.5 d excluded at each wall, 0.5 d slabs)"
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    colors = ["tab:green", "tab:red", "tab:purple"]
    res = {}
    allv = {"reference (wall_d = 1, n = 400)": ref, **variants}
    for c, (lab, pts) in zip(["tab:blue"] + colors, allv.items()):
        if not pts:
            continue
        for ax, key in zip(axes[:2], ("nu", "mu_eff")):
            _errbar(ax, pts, "I", key, lab, color=c)
        p01 = [p for p in pts if abs(p.get("I_target", 0) - 0.01) < 1e-9]
        if p01:
            _u_profile(axes[2], p01[0], f"{lab}, I = {p01[0]['I']:.3g}", c)
        if pts is not ref:
            res[lab] = {"points": [dict(point_row(p), slip=p["I"] / p["I_target"], localisation=localisation(p))
                                   for p in pts],
                        "vs_reference": {k: _compare(ref, pts, k) for k in ("nu", "mu_eff", "Z")}}
    res["reference_slip"] = [{"I_target": p["I_target"], "slip": p["I"] / p["I_target"]} for p in ref]
    _finish_laws_and_profiles(fig, axes, r"$I$ (measured)", title, fig_dir, which, written)
    lines = []
    for lab, r in res.items():
        if lab == "reference_slip":
            continue
        for p in r["points"]:
            lines.append(f"paper {which} {lab.split(' (')[0].replace(' ', '')} I_target={p['I_target']:g} "
                         f"I={p['I']:.3g} slip={p['slip']:.2f} nu={p['nu']:.4f} mu={p['mu_eff']:.3f}")
    return res, lines



# ---- i) a monodisperse packing: hexatic order and the velocity profile of the last configuration
def psi6_per_grain(pos, rad, L: float):
    """(|psi_6| per grain, neighbour count): neighbours are centres closer than 1.2 (r_i + r_j), x periodic."""
    import numpy as np

    dx = pos[None, :, 0] - pos[:, None, 0]
    dx -= L * np.round(dx / L)
    dy = pos[None, :, 1] - pos[:, None, 1]
    near = (np.hypot(dx, dy) < 1.2 * (rad[:, None] + rad[None, :])) & ~np.eye(len(pos), dtype=bool)
    cnt = near.sum(axis=1)
    return np.abs(np.where(near, np.exp(6j * np.arctan2(dy, dx)), 0).sum(axis=1)) / np.maximum(cnt, 1), cnt


def snapshot(run_dir: Path, n: int, L: float) -> dict | None:
    """The configuration in a run's checkpoint.npz (finished or not): the bond-orientational order
    ``|psi_6|`` of the flowing grains (neighbours closer than 1.2 (r_i + r_j), x periodic; 1 for a
    triangular crystal, 0 for a square lattice), and 1 d slab profiles of |psi_6| and of the grains' mean
    x velocity over the wall velocity; plus the time, the wall velocity and the raw gap's relative
    fluctuation over the samples of the averaging phase so far."""
    import numpy as np

    f = Path(run_dir) / "checkpoint.npz"
    if not f.exists():
        return None
    with np.load(f) as z:
        pos, rad, vel = z["sys_pos"][:n], z["sys_rad"][:n], z["sys_vel"][:n]
        t, V, ph = z["smp_ts_t"], z["smp_ts_V"], z["smp_ts_phase"]
        Hraw = z["smp_ts_H_raw"] if "smp_ts_H_raw" in z.files else z["smp_ts_H"]
        H = z["smp_ts_H"]
    q, cnt = psi6_per_grain(pos, rad, L)
    edges = np.arange(0.0, float(H[-1]) + 1.0, 1.0)
    k = np.digitize(pos[:, 1], edges) - 1
    yc, u, psi = [], [], []
    for b in range(len(edges) - 1):
        m = k == b
        if m.sum() >= 3:
            yc.append(0.5 * (edges[b] + edges[b + 1]))
            u.append(float(vel[m, 0].mean() / V[-1]))
            psi.append(float(q[m].mean()))
    avg = ph == 2
    return {"t": float(t[-1]), "V": float(V[-1]), "H": float(H[-1]), "psi6_mean": float(q[cnt > 0].mean()),
            "psi6_fraction_above_0.8": float(np.mean(q[cnt > 0] > 0.8)),
            "y": yc, "u_over_V": u, "psi6_slab": psi,
            "H_relative_fluctuation_raw": float(np.std(Hraw[avg]) / np.mean(Hraw[avg])) if avg.sum() > 1 else None}


def psi6(p: dict) -> dict | None:
    """|psi_6| of a finished point's last configuration, over all flowing grains and over the central region."""
    import numpy as np

    f = Path(p["run_dir"]) / "checkpoint.npz"
    if not f.exists():
        return None
    with np.load(f) as z:
        pos, rad = z["sys_pos"][: p["n"]], z["sys_rad"][: p["n"]]
    q, cnt = psi6_per_grain(pos, rad, p["L"])
    ya, yb = p.get("central_region", [-np.inf, np.inf])
    cen = (pos[:, 1] >= ya) & (pos[:, 1] < yb) & (cnt > 0)
    return {"psi6_all": float(q[cnt > 0].mean()), "psi6_central": float(q[cen].mean()),
            "psi6_central_fraction_above_0.8": float(np.mean(q[cen] > 0.8))}


MONO_KEYS = ("I", "nu", "mu_eff", "Z", "gamma_dot", "mu_wall")


def m_mono(S, fig_dir, out: Path, written):
    """Monodisperse (mono/polydispersity=0) against the polydisperse reference at target I = 0.01 and 0.1: the
    last configuration of each run (finished or not: see ORDER), and a finished run's time averages with
    its flags, its central rate over V / H and the |psi_6| of its central grains."""
    plt = _plt()
    n, L = 400, 20.0
    res = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for It, style in (("0.01", "o-"), ("0.1", "s--"), ("0.1", "^:")):
        if style == "^:":   # the target I = 0.1 run averaged over 20 strain
            runs = {"monodisperse, 20 strain": (out / "mono" / "polydispersity=0_strain=20" / f"I={It}", "tab:purple")}
        else:
            runs = {"polydisperse (±20 %)": (out / "parametric" / "reference" / f"I={It}", "tab:blue"),
                    "monodisperse": (out / "mono" / "polydispersity=0" / f"I={It}", "tab:red")}
        for lab, (d, c) in runs.items():
            snap = snapshot(d, n, L)
            if snap is None:
                continue
            r = dict(snap, run_dir=str(d), finished=(d / "summary.json").exists())
            if r["finished"]:
                p = dict(json.loads((d / "summary.json").read_text()), run_dir=str(d))
                r["summary"] = {k: p.get(k) for k in MONO_KEYS + tuple(k + "_err" for k in MONO_KEYS)
                                + ("steady", "intermittent", "localised", "strain_averaged", "time",
                                   "errors_unreliable", "notes")}
                r["summary"]["rate_over_nominal"] = localisation(p)
                r["summary"].update(psi6(p) or {})
                raw = raw_series(d) or {}
                r["summary"].update({k: raw.get(k) for k in ("rate_quarters", "nu_quarters")})
            res[f"{lab}, target I = {It}"] = r
            axes[0].plot(snap["y"], snap["u_over_V"], style, color=c, ms=3,
                         label=f"{lab}, target I = {It}, t = {snap['t']:.0f}")
            axes[1].plot(snap["y"], snap["psi6_slab"], style, color=c, ms=3, label=f"{lab}, target I = {It}")
    axes[0].set_ylabel("u / V (grains' mean x velocity, last configuration)")
    axes[1].set_ylabel(r"$|\psi_6|$ (slab mean, last configuration)")
    for ax in axes:
        ax.set_xlabel("y / d")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Monodisperse against polydisperse grains (mu = 0.4, e = 0.1, kappa = 1e4; n = 400, L = 20 d)",
                 fontsize=10)
    _save(fig, fig_dir, "monodisperse", written)
    lines = []
    for lab, r in res.items():
        line = (f"paper mono {lab.replace(' ', '')} t={r['t']:.0f} psi6={r['psi6_mean']:.3f} "
                f"frac_above_0.8={r['psi6_fraction_above_0.8']:.2f} finished={r['finished']}")
        sm = r.get("summary")
        if sm:
            line += (f" I={sm['I']:.3g} nu={sm['nu']:.4f}+-{sm['nu_err']:.4f} mu={sm['mu_eff']:.3f}+-"
                     f"{sm['mu_eff_err']:.3f} localised={sm['localised']} rate/(V/H)={sm['rate_over_nominal']:.2f} "
                     f"psi6_central={sm.get('psi6_central', math.nan):.3f}")
        lines.append(line)
    return res, lines


# ---- j) kinetic-energy fluctuations against the layer height
HEIGHT_SWEEPS = {100: "thin/n=100", 200: "height/n=200", 400: "parametric/reference", 800: "height/n=800"}


def m_height(S, fig_dir, written):
    import numpy as np

    plt = _plt()
    res = {}
    fig, ax = plt.subplots(figsize=(6, 4.3))
    for It, c in ((0.01, "tab:blue"), (0.1, "tab:red")):
        rows = []
        for n, lab in HEIGHT_SWEEPS.items():
            for p in S.get(lab, []):
                if abs(p.get("I_target", 0) - It) < 1e-9:
                    rows.append({"n": n, "H": p["H_mean"], "I": p["I"], "dE_over_E": p["dE_over_E"],
                                 "dE_over_E_err": p["dE_over_E_err"], "run_dir": p["run_dir"]})
        if rows:
            ax.errorbar([r["H"] for r in rows], [r["dE_over_E"] for r in rows],
                        yerr=[r["dE_over_E_err"] for r in rows], fmt="o-", color=c, capsize=3,
                        label=f"target I = {It:g} (measured " + ", ".join(f"{r['I']:.3g}" for r in rows) + ")")
        res[str(It)] = rows
        if len(rows) >= 3:   # dE/E ~ H^k: the slope in log-log, weighted by the relative errors
            H = np.log([r["H"] for r in rows])
            y = np.log([r["dE_over_E"] for r in rows])
            sy = np.array([r["dE_over_E_err"] / r["dE_over_E"] for r in rows])
            fit = line_fit(H, y, sy)
            res[f"exponent_{It:g}"] = {"k": fit["p1"], "k_err": fit["p1_err"], "chi2_dof": fit["chi2_dof"],
                                       "H_range": [float(math.exp(v)) for v in fit["x_range"]]}
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("layer height H / d")
    ax.set_ylabel(r"$\delta E / \langle E \rangle$ (whole layer, time series)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("Kinetic-energy fluctuations against layer height (L = 20 d)", fontsize=9)
    _save(fig, fig_dir, "energy_height", written)
    lines = [f"paper height I_target={It} " + " ".join(f"H={r['H']:.1f}:{r['dE_over_E']:.3f}" for r in rows)
             for It, rows in res.items() if not It.startswith("exponent")]
    lines += [f"paper height {k} k={v['k']:.2f}+-{v['k_err']:.2f} chi2_dof={v['chi2_dof']:.2f}"
              for k, v in res.items() if k.startswith("exponent")]
    return res, lines


# ---- l) tangential-force anisotropy against the rotation-fluctuation estimate
def f_T_paper(p: dict) -> float:
    """``f_T`` of a summary in the paper's convention (a positive ``zeta_T`` turns the grain counterclockwise),
    whichever sign convention the granrheo that wrote the summary used.

    Both ``f_T`` and ``mu_eff_tangential_part`` come from the same fabric sums
    (``granrheo.dem.summary.fabric_parts``): ``mu_T = A / sinc(dphi)`` and ``f_T = A / D`` with
    ``A = int zeta_T cos 2phi dphi`` and ``D = int zeta_N cos^2 2phi dphi > 0``, so in the paper's convention
    ``f_T`` has the sign of ``mu_T``. ``mu_T`` is the tangential forces' part of the shear stress, whose sign
    does not depend on the convention of ``zeta_T``; a summary written with ``T = +F.t`` (``f_T`` opposite
    to ``mu_T``) is turned round. Without ``mu_eff_tangential_part`` the value is returned as it is."""
    ft = p.get("f_T")
    if ft is None or not math.isfinite(ft):
        return math.nan
    muT = p.get("mu_eff_tangential_part")
    if muT is None or not math.isfinite(muT) or muT == 0.0 or ft == 0.0:
        return float(ft)
    return float(math.copysign(abs(ft), muT))


def ft_estimate(mu: float, I):
    """f_T ~ (sqrt 2 / pi) mu I^(1/3) (the seed paper's estimate from the rotation fluctuations)."""
    return math.sqrt(2.0) / math.pi * mu * I ** (1.0 / 3.0)


def m_ft(S, fig_dir, written):
    import numpy as np

    plt = _plt()
    res = {"sign": "f_T in the paper's convention (T = -F.t_ij, positive when it turns the grain counterclockwise; "
                   "granrheo.dem.summary.fabric_distributions), read by f_T_paper whatever the summary's "
                   "version", "groups": {}}
    fig, ax = plt.subplots(figsize=(6, 5))
    cmap = plt.get_cmap("viridis")
    groups = {f"mu = {mu:g}": (mu, merged(S, *labs)) for mu, labs in MU_SWEEPS.items() if mu > 0}
    groups["mu = 0.4, e = 0.9"] = (0.4, merged(S, "parametric/e=0.9", "restitution/e=0.9_high"))
    for lab in ("parametric/kappa=1000", "parametric/kappa=100000", "soft/kappa=40"):
        groups[f"mu = 0.4, {lab.split('/')[1]}"] = (0.4, S.get(lab, []))
    for k, (name, (mu, pts)) in enumerate(groups.items()):
        pts = [p for p in pts if math.isfinite(f_T_paper(p))]
        if not pts:
            continue
        I = np.array([p["I"] for p in pts])
        ft = np.array([f_T_paper(p) for p in pts])
        fte = np.array([p.get("f_T_err", 0.0) for p in pts])
        est = ft_estimate(mu, I)
        ax.errorbar(est, ft, yerr=fte, fmt="o", color=cmap(k / len(groups)), ms=5, capsize=2, label=name)
        res["groups"][name] = {"I": I.tolist(), "f_T_paper": ft.tolist(), "f_T_err": fte.tolist(),
                               "estimate": est.tolist(), "ratio": (ft / est).tolist(),
                               "ratio_mean": float(np.mean(ft / est))}
    lim = [1e-3, 0.2]
    ax.plot(lim, lim, "k--", lw=0.8, label="equality")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"estimate $(\sqrt{2}/\pi)\,\mu\,I^{1/3}$")
    ax.set_ylabel(r"measured $f_T$ (paper's sign: counterclockwise positive)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    _save(fig, fig_dir, "f_T", written)
    lines = [f"paper f_T {name.replace(' ', '')} ratio_mean={g['ratio_mean']:.2f} "
             f"ratio_range={min(g['ratio']):.2f}..{max(g['ratio']):.2f}" for name, g in res["groups"].items()]
    return res, lines


# ---- m) where the flow becomes intermittent (MODEL.md: raw gap fluctuations above 1 %)
#: Sarle's bimodality coefficient (skewness^2 + 1) / kurtosis is 1/3 for a normal distribution and 5/9 for a
#: uniform one; above 5/9 a distribution is read as bimodal (two states, as a stick-slip flow's rate)
BIMODAL_COEFFICIENT = 5.0 / 9.0
#: a sample whose central shear rate is below this fraction of the nominal V / H counts as arrested
ARREST_RATE = 0.1


def bimodality(x) -> float:
    """Sarle's bimodality coefficient ``(g^2 + 1) / (k + 3 (n - 1)^2 / ((n - 2)(n - 3)))`` with ``g`` and ``k`` the
    bias-corrected sample skewness and excess kurtosis (NaN below 4 samples or for a constant series)."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4 or not np.std(x) > 0:
        return math.nan
    z = (x - x.mean()) / np.std(x)
    g1, k1 = float(np.mean(z ** 3)), float(np.mean(z ** 4) - 3.0)
    g = g1 * math.sqrt(n * (n - 1)) / (n - 2)
    k = (n - 1) / ((n - 2) * (n - 3)) * ((n + 1) * k1 + 6.0)
    return (g * g + 1.0) / (k + 3.0 * (n - 1) ** 2 / ((n - 2) * (n - 3)))


def series_stats(H, E, rate, nominal: float) -> dict:
    """What the raw series of one run say about intermittency.

    ``H`` the instantaneous gap of each averaging sample, ``E`` the layer's kinetic energy, ``rate`` the
    central shear rate of each sample's own velocity profile and ``nominal`` = V / H. The relative gap
    fluctuation (MODEL.md's 1 % criterion) gets its standard error by the delta method on the series of
    ``H - <H>`` and its square (``granrheo.stats.derived``: their correlation time, which is tens of
    samples for the gap). A stick-slip flow alternates between an arrested and a sliding state: its rate
    distribution is bimodal (``bimodality`` above ``BIMODAL_COEFFICIENT``) and arrested samples (rate below
    ``ARREST_RATE`` V / H) are far more frequent than the tail of one normal state of the same mean and
    spread would give (``arrested_fraction_normal``); ``two_state`` is both. Bursts of the kinetic energy
    show as its skewness, excess kurtosis and largest sample over its mean."""
    import numpy as np
    from granrheo import stats

    H, E, rate = (np.asarray(a, dtype=float) for a in (H, E, rate))
    ok = np.isfinite(rate)
    x = H - H.mean()
    est = stats.derived(lambda x, x2: math.sqrt(max(x2 - x * x, 0.0)), {"x": x, "x2": x * x})
    r = rate[ok] / nominal
    zE = (E - E.mean()) / E.std() if E.std() > 0 else np.zeros_like(E)
    m, sd = float(r.mean()), float(r.std())
    arrested_normal = 0.5 * math.erfc((m - ARREST_RATE) / (sd * math.sqrt(2.0))) if sd > 0 else 0.0
    arrested = float(np.mean(r < ARREST_RATE))
    bc = bimodality(r)
    return {"n_samples": int(H.size), "H_mean": float(H.mean()), "H_sd": est.mean,
            "H_relative_fluctuation": est.mean / float(H.mean()), "H_relative_fluctuation_err": est.err / float(H.mean()),
            "H_tau_int_samples": stats.estimate(H).tau, "H_bimodality": bimodality(H),
            "E_relative_fluctuation": float(E.std() / E.mean()), "E_skewness": float(np.mean(zE ** 3)),
            "E_excess_kurtosis": float(np.mean(zE ** 4) - 3.0), "E_max_over_mean": float(E.max() / E.mean()),
            "rate_mean_over_nominal": m, "rate_sd_over_nominal": sd, "rate_bimodality": bc,
            "arrested_fraction": arrested, "arrested_fraction_normal": float(arrested_normal),
            "corr_H_E": float(np.corrcoef(H, E)[0, 1]),
            "two_state": bool(bc > BIMODAL_COEFFICIENT and arrested > 2.0 * arrested_normal + 0.02)}


def raw_series(run_dir) -> dict | None:
    """``series_stats`` of a finished run from its checkpoint (the per-sample velocity profiles give the
    central rate of each sample; the time series the raw gap and the kinetic energy); ``rate`` keeps the
    per-sample rates over V / H for the histograms."""
    import numpy as np
    from granrheo.dem import observers as O
    from granrheo.dem.simulation import load_run
    from granrheo.dem.summary import rate_from_profile

    f = Path(run_dir) / "checkpoint.npz"
    if not f.exists():
        return None
    sc, _, smp, st = load_run(f)
    ts = {k: np.asarray(v, dtype=float) for k, v in smp.ts.items()}
    avg = ts["phase"] == 2
    H = ts.get("H_raw", ts["H"])[avg]
    if len(smp.prof) != avg.sum() or avg.sum() < 4:
        return None
    y0, bw, nb = st.bins
    yc = y0 + (np.arange(nb) + 0.5) * bw
    rate = np.array([rate_from_profile(pr[:, O.F_MVX], pr[:, O.F_M], yc, sl[0], sl[1])
                     for pr, sl in zip(smp.prof, smp.slab)])
    nominal = float(np.mean(ts["V"][avg])) / float(H.mean())
    out = series_stats(H, ts["E_kin"][avg], rate, nominal)
    out["rate"] = (rate / nominal).tolist()
    # the drift over the averaging: the central rate and solid fraction (grain area in the central slabs
    # over their area) of each quarter of the samples
    prof = np.asarray(smp.prof)
    sel = np.array([(yc > a) & (yc < b) for a, b in smp.slab])
    nu = (prof[:, :, O.F_AREA] * sel).sum(axis=1) / (sc.geometry.L * bw * np.maximum(sel.sum(axis=1), 1))
    q = np.array_split(np.arange(len(nu)), 4)
    out["rate_quarters"] = [float(np.nanmean(rate[k]) / nominal) for k in q]
    out["nu_quarters"] = [float(nu[k].mean()) for k in q]
    return out


def m_intermittency(S, fig_dir, written):
    import numpy as np

    plt = _plt()
    labels = ["parametric/reference"] + [f"intermittency/I={i:g}" for i in INTERMITTENCY_I]
    groups = {"n = 400 (H ~ 21 d)": merged(S, *labels), "n = 100 (H ~ 6 d)": merged(S, "thin/n=100")}
    res = {"threshold": 0.01, "groups": {}}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for (name, pts), c in zip(groups.items(), ("tab:blue", "tab:red")):
        rows, n_hist = [], 0
        for p in pts:
            raw = raw_series(p["run_dir"]) or {}
            rows.append({"I_target": p["I_target"], "I": p["I"], "I_err": p.get("I_err"),
                         "H_relative_fluctuation": p["H_relative_fluctuation"],
                         "H_relative_fluctuation_interval": p.get("H_relative_fluctuation_interval"),
                         "intermittent": p["intermittent"], "steady": p["steady"], "run_dir": p["run_dir"],
                         "raw": {k: v for k, v in raw.items() if k != "rate"}})
            thin = name.startswith("n = 100")
            if raw and (p["I_target"] <= 0.01 + 1e-12 or thin):
                shade = plt.get_cmap("Reds" if thin else "Blues")(0.35 + 0.65 * n_hist / 3.0)
                n_hist += 1
                ax2.hist(raw["rate"], bins=np.linspace(-1.0, 2.5, 36), histtype="step", density=True,
                         color=shade, lw=1.3, ls="-" if thin else "--",
                         label=f"{name.split(' (')[0]}, I = {p['I']:.2g}")
        g = {"points": rows}
        if len(rows) >= 3:
            low = sorted(rows, key=lambda r: r["I"])[:3]
            x, y = np.log([r["I"] for r in low]), np.log([r["H_relative_fluctuation"] for r in low])
            slope, icpt = np.polyfit(x, y, 1)
            g["power_law_lowest_3"] = {"exponent": float(slope), "I_range": [low[0]["I"], low[-1]["I"]],
                                       "I_at_threshold": float(math.exp((math.log(0.01) - icpt) / slope))
                                       if slope < 0 else math.nan}
        flagged = [r["I"] for r in rows if r["intermittent"]]
        g["highest_flagged_I"] = max(flagged) if flagged else None
        g["two_state_I"] = [r["I"] for r in rows if r["raw"].get("two_state")]
        res["groups"][name] = g
        if rows:
            e = [r["raw"].get("H_relative_fluctuation_err", math.nan) for r in rows]
            ax.errorbar([r["I"] for r in rows], [r["H_relative_fluctuation"] for r in rows], yerr=e, fmt="o-",
                        color=c, capsize=2, label=f"{name}: raw gap H(t)")
            ax.plot([r["I"] for r in rows], [r["H_relative_fluctuation_interval"] for r in rows], "s:", color=c,
                    mfc="none", label=f"{name}: gap averaged over each sampling interval")
    ax.axhline(0.01, color="k", lw=0.8, label="threshold 1 % (MODEL.md)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$I$ (measured)")
    ax.set_ylabel(r"$\delta H / \langle H \rangle$")
    ax.set_title("Reference material, L = 20 d: gap fluctuations against I", fontsize=9)
    ax2.axvline(ARREST_RATE, color="k", lw=0.8, label=f"arrested below {ARREST_RATE:g} V/H")
    ax2.set_xlabel(r"central shear rate of each sample / (V/H)")
    ax2.set_ylabel("probability density")
    ax2.set_title("per-sample central rate (thin layer; thick layer at target I <= 0.01)", fontsize=9)
    for a in (ax, ax2):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=6)
    _save(fig, fig_dir, "intermittency", written)
    lines = []
    for name, g in res["groups"].items():
        lines.append(f"paper intermittency {name.split(' (')[0].replace(' ', '')} " + " ".join(
            f"I={r['I']:.3g}:{r['H_relative_fluctuation']:.4f}{'(int)' if r['intermittent'] else ''}"
            f"{'(2state)' if r['raw'].get('two_state') else ''}" for r in g["points"]))
    return res, lines


def costs(out: Path) -> dict:
    """CPU and wall seconds per sweep, summed over the calls in timing.json, and per family."""
    tpath = out / "timing.json"
    history = json.loads(tpath.read_text()) if tpath.exists() else []
    per = {}
    for h in history:
        for lab, t in h.get("sweeps", {}).items():
            e = per.setdefault(lab, {"cpu_s": 0.0, "wall_s": 0.0})
            e["cpu_s"] += t.get("cpu_s_this_call", 0.0)
            e["wall_s"] += t.get("wall_s_this_call", 0.0)
    fam = {}
    for lab, e in per.items():
        f = fam.setdefault(lab.split("/")[0], {"cpu_s": 0.0, "wall_s": 0.0})
        f["cpu_s"] += e["cpu_s"]
        f["wall_s"] += e["wall_s"]
    return {"sweeps": per, "families": fam, "total_cpu_s": sum(e["cpu_s"] for e in per.values())}


def analyse(out: Path, fig_dir: Path) -> dict:
    """Every measurement from the sweeps on disk: paper.json's content (and the figures)."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    S = sweeps(out)
    rows_par = {}
    for v in PS.variants(None):
        if (out / "parametric" / v["name"] / "sweep.json").exists():
            rows_par[v["name"]] = PS.analyse(v, out / "parametric")
    written, lines = [], []
    result = {"granrheo_version": __import__("granrheo").__version__, "date": time.strftime("%Y-%m-%d"),
              "command": "python benchmarks/paper.py " + " ".join(sys.argv[1:]), "cell": CELL,
              "reference": REFERENCE, "points_on_disk": {k: len(v) for k, v in S.items()}}
    measurements = [
        ("frictionless", lambda: m_frictionless(S, fig_dir, written)),
        ("friction", lambda: m_friction(S, fig_dir, written, rows_par)),
        ("restitution", lambda: m_restitution(S, fig_dir, written)),
        ("replicas", lambda: m_replicas(S)),
        ("soft_height", lambda: m_soft_height(S)),
        ("stiffness", lambda: m_stiffness(S, fig_dir, written)),
        ("walls", lambda: m_geometry(S, fig_dir, written, "walls")),
        ("thin", lambda: m_geometry(S, fig_dir, written, "thin")),
        ("mono", lambda: m_mono(S, fig_dir, out, written)),
        ("height", lambda: m_height(S, fig_dir, written)),
        ("f_T", lambda: m_ft(S, fig_dir, written)),
        ("intermittency", lambda: m_intermittency(S, fig_dir, written)),
    ]
    for name, fn in measurements:
        try:
            res, ls = fn()
        except Exception as exc:  # a measurement whose sweeps are not on disk yet
            res, ls = {"error": f"{type(exc).__name__}: {exc}"}, [f"paper {name} not available: {exc}"]
        result[name] = res
        lines += ls
    result["figures"] = written
    result["cost"] = costs(out)
    result["notes"] = {lab: [p.get("notes") for p in pts if p.get("notes")] for lab, pts in S.items()}
    result["unsteady_or_intermittent"] = [p["run_dir"] for pts in S.values() for p in pts
                                          if not p.get("steady", True) or p.get("intermittent")]
    (out / "paper.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    for fam, c in sorted(result["cost"]["families"].items()):
        lines.append(f"paper cost family={fam} cpu_s={c['cpu_s']:.0f} wall_s={c['wall_s']:.0f}")
    lines.append(f"paper cost total_cpu_s={result['cost']['total_cpu_s']:.0f}")
    for line in lines:
        print(line)
    return result


def labels_for(only) -> list[str]:
    """The sweeps a run goes through: ``ORDER`` without ``--only``, else every sweep of the named families
    in ``ORDER``'s order (the mono family, outside ``ORDER``, last)."""
    if not only:
        return list(ORDER)
    everything = ORDER + [f"mono/{sw['name']}" for sw in SWEEPS["mono"]]
    return [lab for lab in everything if lab.split("/")[0] in only]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=FAMILIES, action="append",
                    help="run this family only (repeatable); the analysis covers everything on disk")
    ap.add_argument("--out", default="runs/paper", help="the measurement folder (default runs/paper)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes per sweep (default 1)")
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"),
                    help="where paper_*.png go (default docs/figures of the repository)")
    ap.add_argument("--no-run", action="store_true", help="analyse the sweeps on disk, run nothing")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_run:
        labels = labels_for(args.only)
        try:
            run_sweeps(labels, out, args.workers)
        except Exception as exc:
            if type(exc).__name__ == "SweepInterrupted":
                return 130
            raise
    analyse(out, Path(args.figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
