"""The seed paper's remaining measurements (da Cruz et al., Phys. Rev. E 72, 021309, 2005; docs/paper.md).

Every measurement is a set of plane-shear sweeps of ``dem/plane_shear.toml`` on the quick preset's cell
(n = 400, L = 20 d, 4 layers excluded next to each wall, 5 strain averaged after 2 of transient; see
src/granrheo/presets.py), run through ``granrheo.sweep.run_sweep``: each sweep has its own folder
``OUT/<family>/<variant>/``, so a rerun skips the finished points, continues interrupted ones from
their checkpoints and retries failed ones. The six sweeps of benchmarks/parametric_study.py (mu in
{0, 0.4, 0.8}, e in {0.1, 0.9}, kappa in {1e3, 1e4, 1e5}) are run by that script's own function into
``OUT/parametric/`` (the same folders as ``parametric_study.py --out OUT/parametric``). Families, in
the order they run (the name is the ``--only`` argument)::

    parametric     the six sweeps of the parametric study (reference, mu = 0 / 0.8, e = 0.9, kappa = 1e3 / 1e5)
    frictionless   mu = 0: e = 0.9 over the parametric I values, and both e at target I = 0.5, 0.7
    soft           kappa = 40 and 100 (soft grains: localisation, Z_max against kappa)
    thin           a thin layer, n = 100 (H about 5 d; 0.5 d excluded, slabs of 0.5 d)
    walls          wall grains of half and twice the flowing size (geometry.wall_d = 0.5, 2)
    mono           a monodisperse packing (grains.polydispersity = 0; particles.vtu kept for the order)
    friction       mu = 0.1, 0.2, 0.6, 1.0 at the three lowest I (quasi-static mu_s, nu_max against mu)
    height         n = 200 and 800 at two I (dE/E against the layer height; n = 100, 400 from above)
    restitution    mu = 0.4 with e = 0.1 and 0.9 at target I = 0.5 (the top of the I range)
    intermittency  the reference material at target I = 0.005, 0.002, 0.001 (one sweep each, cheapest first)

``--no-run`` analyses what is on disk: ``OUT/paper.json`` (every number docs/paper.md quotes),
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
I_LOW = [0.01, 0.02, 0.05]


def material(**kw) -> list[str]:
    """--set overrides of the material: the reference with ``kw`` changed (all three keys recorded)."""
    return [f"material.{k}={v!r}" for k, v in dict(REFERENCE, **kw).items()]


def _sweep(family, name, I, sets, **mat):
    return {"family": family, "name": name, "I": list(I), "sets": CELL + material(**mat) + list(sets)}


#: family -> list of sweeps (folder OUT/<family>/<name>); the parametric family is handled by PS
SWEEPS = {
    "frictionless": [
        _sweep("frictionless", "mu=0_e=0.9", PS.I_VALUES, [], mu=0.0, e=0.9),
        _sweep("frictionless", "mu=0_e=0.1_high", [0.5, 0.7], [], mu=0.0, e=0.1),
        _sweep("frictionless", "mu=0_e=0.9_high", [0.5, 0.7], [], mu=0.0, e=0.9),
    ],
    "soft": [_sweep("soft", f"kappa={k:g}", [0.01, 0.05, 0.1, 0.2], [], kappa=float(k)) for k in (40, 100)],
    "thin": [_sweep("thin", "n=100", [0.01, 0.05, 0.1, 0.2],
                    ["geometry.n=100", "measure.exclude=0.5", "measure.bin_width=0.5"])],
    "walls": [_sweep("walls", f"wall_d={w:g}", [0.01, 0.05, 0.2], [f"geometry.wall_d={w!r}"]) for w in (0.5, 2.0)],
    "mono": [_sweep("mono", "polydispersity=0", [0.01, 0.05, 0.2],
                    ["grains.polydispersity=0.0", "measure.vtu=true"])],
    "friction": [_sweep("friction", f"mu={m:g}", I_LOW, [], mu=float(m)) for m in (0.1, 0.2, 0.6, 1.0)],
    "height": [_sweep("height", "n=200", [0.01, 0.1], ["geometry.n=200", "measure.exclude=2"]),
               _sweep("height", "n=800", [0.01, 0.1], ["geometry.n=800"])],
    "restitution": [_sweep("restitution", f"e={e:g}_high", [0.5], [], e=float(e)) for e in (0.1, 0.9)],
    "intermittency": [_sweep("intermittency", f"I={i:g}", [i], []) for i in (0.005, 0.002, 0.001)],
}
FAMILIES = ["parametric"] + list(SWEEPS)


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


def run_family(family: str, out: Path, workers: int) -> dict:
    """Run one family's sweeps in order; {sweep name: timing entry}."""
    timing = {}
    jobs = ([("parametric/" + v["name"], lambda v=v: PS.run_variant(v, out / "parametric", workers))
             for v in PS.variants(None)] if family == "parametric" else
            [(f"{family}/{sw['name']}", lambda sw=sw: run_one(sw, out, workers)) for sw in SWEEPS[family]])
    for name, job in jobs:
        print(f"paper: sweep {name}", flush=True)
        c0 = _children_cpu()
        try:
            timing[name] = job()
        except Exception as exc:  # one bad sweep does not stop the others (the analysis says what is missing)
            timing[name] = {"error": f"{type(exc).__name__}: {exc}", "cpu_s_this_call": _children_cpu() - c0}
            print(f"paper: sweep {name} stopped: {exc}", flush=True)
            if type(exc).__name__ == "SweepInterrupted":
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
        for fam in [f for f in FAMILIES if not args.only or f in args.only]:
            try:
                run_family(fam, out, args.workers)
            except Exception as exc:
                if type(exc).__name__ == "SweepInterrupted":
                    return 130
                raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
