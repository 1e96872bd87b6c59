#!/usr/bin/env python3
"""Error against run time for the DEM (and the continuum solver): what each accuracy setting buys and costs.

    python benchmarks/accuracy.py integrator     # restitution, energy drift, dt bias in shear (Verlet, Gear)
    python benchmarks/accuracy.py statistics     # standard error against averaged strain, correlation times
    python benchmarks/accuracy.py systematics    # cell size, contact stiffness, excluded wall zone
    python benchmarks/accuracy.py peer           # reference scene: granrheo and LAMMPS side by side
    python benchmarks/accuracy.py continuum      # continuum work-precision and regularisation (subset)
    python benchmarks/accuracy.py report         # docs/accuracy.md tables and docs/figures/accuracy_*.png
    python benchmarks/accuracy.py all            # everything above, in this order

Every case prints one line, ``key=value`` pairs after a leading word (CONTRACT.md, "Benchmarks"),
and is cached in ``runs/accuracy/results.json``: a rerun skips finished cases (``--rerun`` redoes
them, ``--only WORD`` restricts to the cases whose key contains WORD). The run folders of the shear
cases (summary.json, profiles.npz, checkpoint.npz with every sample) are kept in
``runs/accuracy/<section>/<case>/`` for re-analysis.

Costs are CPU seconds of the process (``time.process_time()`` in-process; ``getrusage(RUSAGE_CHILDREN)``
for LAMMPS), not wall times: the machine this was measured on was shared. Run it niced
(``nice -n 5``). The whole set costs about an hour of CPU; ``report`` alone costs seconds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "dem" / "plane_shear.toml"
OUT = ROOT / "runs" / "accuracy"
CACHE = OUT / "results.json"
LAMMPS_DIR = ROOT.parent / "shared" / "anchors" / "lammps"
#: finished runs of the reference cell (n = 1000, L = 40) at several I, re-analysed by ``statistics``
REFERENCE_RUNS = ROOT / "runs" / "calibration-reference"

#: the small cell of the quick preset (L = 20 d, n = 400, H about 20 d, 4 d excluded at each wall)
SMALL = ["geometry.L=20", "geometry.n=400", "measure.exclude=4", "measure.vtu=false",
         "run.checkpoint_every_s=36000"]
#: time steps of the issue (dt / tau_c) and the largest each integrator accepts at e = 0.1
DTS = (1 / 10, 1 / 20, 1 / 50, 1 / 100, 1 / 200)
LARGEST_ADMITTED = {"verlet": 0.04, "gear": 0.03}
INTEGRATORS = ("verlet", "gear")


# --------------------------------------------------------------------------- cache and output
def load_cache() -> dict:
    if CACHE.exists():
        return json.loads(CACHE.read_text())
    return {}


def save_cache(cache: dict) -> None:
    from granrheo.io import write_json

    write_json(CACHE, cache)


def fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.5g}"
    if isinstance(v, str):
        return f'"{v}"' if (" " in v or not v) else v
    return str(v)


def line(word: str, res: dict, keys) -> str:
    return word + " " + " ".join(f"{k}={fmt(res.get(k))}" for k in keys if k in res)


class Cases:
    """The cached cases of one section: ``get(key, fn)`` computes (and stores) or reuses."""

    def __init__(self, section: str, args):
        self.section = section
        self.args = args
        self.cache = load_cache()
        self.store = self.cache.setdefault(section, {})

    def wanted(self, key: str) -> bool:
        only = getattr(self.args, "only", None)
        return not only or only in key

    def get(self, key: str, fn, force: bool = False):
        if not self.wanted(key):
            return self.store.get(key)
        if key in self.store and not self.args.rerun and not force:
            return self.store[key]
        res = fn()
        res["key"] = key
        res.setdefault("ftz", ftz_state())
        if res.get("status") in ("missing", "unavailable"):
            return res  # not cached: computed once its inputs exist
        self.cache = load_cache()  # another section may have been saved in the meantime
        self.cache.setdefault(self.section, {})[key] = res
        self.store = self.cache[self.section]
        save_cache(self.cache)
        return res


def ok_run(r) -> bool:
    return bool(r) and r.get("status") == "ok"


def dt_label(frac: float) -> str:
    return f"1/{round(1 / frac):d}"


# --------------------------------------------------------------------------- denormals
_FTZ_C = r"""
#include <xmmintrin.h>
void ftz_on(void) { _mm_setcsr(_mm_getcsr() | 0x8040); }
void ftz_off(void) { _mm_setcsr(_mm_getcsr() & ~0x8040); }
int ftz_state(void) { return (_mm_getcsr() & 0x8040) == 0x8040; }
"""
_FTZ_LIB = None


def ftz(on: bool) -> bool:
    """Set (or clear) flush-to-zero / denormals-are-zero in this thread's MXCSR; True if it could.

    Why: the Gear corrector leaves the jerk of a grain in free flight stuck at a denormal number
    (about 5e-324: acc + dt jerk underflows, so the correction no longer changes it), and every
    later step computes with denormals, 3-15x slower than with normal numbers (docs/accuracy.md).
    Flushing them changes results at the 1e-308 level only. Needs a C compiler (x86-64).
    """
    global _FTZ_LIB
    if _FTZ_LIB is None:
        import ctypes

        d = OUT / "ftz"
        so = d / "libftz.so"
        try:
            if not so.exists():
                d.mkdir(parents=True, exist_ok=True)
                (d / "ftz.c").write_text(_FTZ_C)
                subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(so), str(d / "ftz.c")], check=True,
                               capture_output=True)
            _FTZ_LIB = ctypes.CDLL(str(so))
        except (OSError, subprocess.CalledProcessError):
            _FTZ_LIB = False
    if not _FTZ_LIB:
        return False
    (_FTZ_LIB.ftz_on if on else _FTZ_LIB.ftz_off)()
    return bool(_FTZ_LIB.ftz_state()) == on


def ftz_state() -> bool:
    return bool(_FTZ_LIB and _FTZ_LIB.ftz_state())


# --------------------------------------------------------------------------- two-grain collisions, gas
def _system_params(kn, e, mu, frac, L=100.0):
    from granrheo import units
    from granrheo.dem import step as K

    prm = np.zeros(K.N_PRM)
    prm[K.P_KN] = kn
    prm[K.P_KT] = 0.5 * kn
    prm[K.P_ZF] = units.damping_factor(e) * math.sqrt(kn)
    prm[K.P_MU] = mu
    prm[K.P_DT] = frac * units.collision_time(kn, e)
    prm[K.P_L] = L
    prm[K.P_SKIN] = 0.15
    prm[K.P_P] = 1.0
    prm[K.P_GP] = math.sqrt(kn)
    prm[K.P_MAXH] = 0.5
    return prm


def collide(e, frac, integrator, gap, d=(1.0, 1.0), kn=1e4, v=1.0):
    """Restitution of a head-on collision of two free grains (as tests/dem/helpers.py)."""
    from granrheo import units
    from granrheo.dem import step as K
    from granrheo.dem.system import Features, System

    prm = _system_params(kn, e, 0.0, frac)
    rad = np.asarray(d) / 2
    mass = units.grain_density(0.2) * math.pi * rad**2
    pos = np.array([[50.0 - rad[0] - gap / 2, 5.0], [50.0 + rad[1] + gap / 2, 5.0]])
    s = System(pos, rad, mass, 2, 0, 0, prm, Features(integrator, False, False, K.WALL_NONE, False))
    s.vel[0, 0] = v * mass[1] / mass.sum()
    s.vel[1, 0] = -v * mass[0] / mass.sum()
    s.refresh_forces()
    inside = False
    for _ in range(1_000_000):
        s.advance(1)
        h = rad.sum() - (s.pos[1, 0] - s.pos[0, 0])
        if h > 0:
            inside = True
        elif inside:
            break
    s.advance(3)
    return -(s.vel[0, 0] - s.vel[1, 0]) / v, s.steps


def gas(frac, integrator, n=200, L=20.0, seed=3, v=0.5):
    """Elastic frictionless grains (e = 1, mu = 0) with random velocities between two fixed rough walls."""
    from granrheo.dem import prepare
    from granrheo.dem import step as K
    from granrheo.dem.system import Features, System

    rng = np.random.default_rng(seed)
    p = 0.2
    pos, d, top = prepare.loose_block(rng, n, L, p, 1.25, nu=0.5)
    wp, wd = prepare.wall_row(rng, L, p, 0.0)
    tp, td = prepare.wall_row(rng, L, p, top + 0.7)
    allpos = np.concatenate([pos, wp, tp])
    alld = np.concatenate([d, wd, td])
    mass = prepare.masses(alld, p)
    prm = _system_params(1e4, 1.0, 0.0, frac, L=L)
    s = System(allpos, alld / 2, mass, n, len(wd), len(td), prm,
               Features(integrator, False, False, K.WALL_DRIVEN, False), y_top=top + 0.7)
    s.vel[:n] = rng.normal(0, v, (n, 2))
    s.refresh_forces()
    return s


def total_energy(s):
    from granrheo.dem import step as K
    from granrheo.dem.observers import elastic_energy

    return s.kinetic_energy() + elastic_energy(s.pos, s.rad, s.start, s.nbr, s.delta, s.n,
                                               s.prm[K.P_L], s.prm[K.P_KN], s.prm[K.P_KT])


def integrator_code(name):
    from granrheo.dem import step as K

    return K.GEAR if name == "gear" else K.VERLET


#: impact offsets per phase average: the single-collision error is a sawtooth in the phase, so the
#: average of N offsets still carries about err_max / N
N_PHASES = 64


def section_collisions(args):
    from granrheo import units

    cases = Cases("collision", args)
    out = []
    for integ in INTEGRATORS:  # compile (or load) the kernels before timing
        collide(0.5, 0.02, integrator_code(integ), 0.01)
    for integ in INTEGRATORS:
        for e in (0.1, 0.5, 0.9):
            for frac in DTS:
                key = f"{integ}_e{e:g}_dt{dt_label(frac)}"

                def fn(integ=integ, e=e, frac=frac):
                    t = time.process_time()
                    dt = frac * units.collision_time(1e4, e)
                    # impact offsets spread over one step of approach (relative velocity 1)
                    gaps = 0.01 + dt * np.arange(N_PHASES) / N_PHASES
                    es, steps = zip(*(collide(e, frac, integrator_code(integ), g) for g in gaps))
                    rel = (np.asarray(es) - e) / e
                    return {"integrator": integ, "e": e, "dt_over_tau_c": frac, "dt": dt_label(frac),
                            "err_mean": float(rel.mean()), "err_max": float(np.abs(rel).max()),
                            "err_spread": float(rel.std(ddof=1)), "steps_per_collision": float(np.mean(steps)),
                            "cpu_s": time.process_time() - t}
                res = cases.get(key, fn)
                if res:
                    out.append(res)
                    print(line("collision", res, ("integrator", "e", "dt", "err_mean", "err_max",
                                                  "steps_per_collision", "cpu_s")), flush=True)
    return out


def section_energy(args):
    from granrheo.dem import step as K

    cases = Cases("energy", args)
    out = []
    for integ in INTEGRATORS:  # compile (or load) the kernels before timing
        gas(0.02, integrator_code(integ)).advance(2)
    for integ in INTEGRATORS:
        for frac in DTS:
            key = f"{integ}_dt{dt_label(frac)}"

            def fn(integ=integ, frac=frac, t_end=3.0):
                s = gas(frac, integrator_code(integ))
                e0 = total_energy(s)
                nsteps = int(round(t_end / s.prm[K.P_DT]))
                t = time.process_time()
                es = []
                for _ in range(20):
                    st = s.advance(nsteps // 20)
                    if st not in (K.OK, K.LIST_FULL):
                        return {"integrator": integ, "dt": dt_label(frac), "dt_over_tau_c": frac,
                                "status": "stopped", "drift": math.nan, "cpu_s": time.process_time() - t}
                    es.append(total_energy(s))
                cpu = time.process_time() - t
                es = np.asarray(es)
                return {"integrator": integ, "dt": dt_label(frac), "dt_over_tau_c": frac, "status": "ok",
                        "drift": float(np.max(np.abs(es - e0)) / e0), "final": float((es[-1] - e0) / e0),
                        "t_end": t_end, "n": s.n, "steps": int(nsteps // 20 * 20), "cpu_s": cpu}
            res = cases.get(key, fn)
            if res:
                out.append(res)
                print(line("energy", res, ("integrator", "dt", "drift", "final", "steps", "cpu_s")), flush=True)
    # observed order per integrator (fit over the three smallest steps, where the drift is asymptotic)
    orders = {}
    for integ in INTEGRATORS:
        r = sorted((x["dt_over_tau_c"], x["drift"]) for x in out
                   if x["integrator"] == integ and math.isfinite(x.get("drift", math.nan)) and x["drift"] > 0)
        if len(r) >= 3:
            f, d = np.array(r[:3]).T
            orders[integ] = float(np.polyfit(np.log(f), np.log(d), 1)[0])
            print(f"energy_order integrator={integ} order={orders[integ]:.3f} fit=dt<=1/50", flush=True)
    return out, orders


# --------------------------------------------------------------------------- shear runs
def series_of(samples, L):
    """Per-sample central nu, S, P (as granrheo.dem.summary.central_averages computes them)."""
    from granrheo.dem import observers as O

    cen = np.asarray(samples.cen)
    slab = np.asarray(samples.slab)
    A = L * (slab[:, 1] - slab[:, 0])
    nu = cen[:, O.C_AREA] / A
    sxx = (cen[:, O.C_CXX] + cen[:, O.C_KXX]) / A
    syy = (cen[:, O.C_CYY] + cen[:, O.C_KYY]) / A
    sxy = (0.5 * (cen[:, O.C_CXY] + cen[:, O.C_CYX]) + cen[:, O.C_KXY]) / A
    return nu, -sxy, 0.5 * (sxx + syy)


def correlation_strain(x, strain_per_sample):
    """Strain between independent samples, 2 tau_int dgamma, from block averaging."""
    from granrheo.stats import block_error

    _, _, tau = block_error(x)
    return 2.0 * tau * strain_per_sample if math.isfinite(tau) else math.nan


def wide_errors(samples, L) -> dict:
    """Conservative error bars of nu and mu_eff: the largest over window lengths (doubling, at least 6
    windows) of std(window means) / sqrt(windows). Block averaging (``granrheo.stats``) stops at 8 blocks
    and misses correlations longer than an eighth of the run, which nu has (docs/accuracy.md, section 2)."""
    return wide_errors_of(*series_of(samples, L))


def wide_errors_of(nu, S, P) -> dict:
    out = {"nu_err_wide": 0.0, "mu_eff_err_wide": 0.0}
    w = 1
    while len(nu) // w >= 6:
        m = len(nu) // w
        num = nu[-m * w:].reshape(m, w).mean(1)
        mum = S[-m * w:].reshape(m, w).mean(1) / P[-m * w:].reshape(m, w).mean(1)
        out["nu_err_wide"] = max(out["nu_err_wide"], float(np.std(num, ddof=1) / math.sqrt(m)))
        out["mu_eff_err_wide"] = max(out["mu_eff_err_wide"], float(np.std(mum, ddof=1) / math.sqrt(m)))
        w *= 2
    return out


def add_wide_errors(cases) -> None:
    """Add the conservative error bars to cached shear runs that lack them (re-analysis, no rerun)."""
    changed = False
    for key, r in cases.store.items():
        if ok_run(r) and "folder" in r and "nu_err_wide" not in r and (ROOT / r["folder"] / "checkpoint.npz").exists():
            sim = load_run(ROOT / r["folder"])
            r.update(wide_errors(sim.samples, sim.scene.geometry.L))
            changed = True
    if changed:
        cache = load_cache()
        cache[cases.section] = cases.store
        save_cache(cache)


SUMMARY_KEYS = ("I", "I_err", "nu", "nu_err", "mu_eff", "mu_eff_err", "mu_wall", "mu_wall_err", "Z", "P",
                "P_err", "H_mean", "strain_averaged", "steady", "intermittent", "steps", "n", "dt", "tau_c",
                "n_samples", "gamma_dot", "dE_over_E", "H_relative_fluctuation")


def run_shear(folder: Path, sets, scene_path=SCENE, extend: dict | None = None) -> dict:
    """One plane-shear run, its CPU time per phase, the summary keys and the correlation strains.

    ``extend``: the cached result of the same run with a shorter run.strain; the run continues from its
    checkpoint (bit-identically, with the samples it has) and the CPU times add up."""
    from granrheo.config import ConfigError
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import RunStopped, Simulation
    from granrheo.dem.summary import summarize, write_outputs

    try:
        scene = load_scene(scene_path, list(sets))
    except ConfigError as exc:
        return {"status": "refused", "reason": str(exc).splitlines()[0], "sets": list(sets)}
    cpu = {"prepare": 0.0, "transient": 0.0, "average": 0.0}
    steps = {"prepare": 0, "transient": 0, "average": 0}
    if extend is not None:
        sim = Simulation.resume(folder, scene)
        for ph in cpu:
            cpu[ph] = extend[f"cpu_{ph}"]
        steps["average"] = extend["steps_average"]
    else:
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        sim = Simulation(scene, folder)
    w0 = time.perf_counter()
    try:
        while sim.phase != "done":
            ph = sim.phase
            t, k = time.process_time(), sim.sys.steps
            sim.step()
            cpu[ph] += time.process_time() - t
            steps[ph] += sim.sys.steps - k
    except RunStopped as exc:
        return {"status": "stopped", "reason": str(exc).splitlines()[0], "sets": list(sets),
                "cpu_total": sum(cpu.values())}
    sim.state.wall_time = time.perf_counter() - w0 + (extend["wall_s"] if extend else 0.0)
    s = summarize(sim)
    write_outputs(sim, s)
    sim.checkpoint()
    res = {k: s.get(k) for k in SUMMARY_KEYS}
    res.update({"status": "ok", "sets": list(sets), "folder": str(folder.relative_to(ROOT)),
                "cpu_prepare": cpu["prepare"], "cpu_transient": cpu["transient"], "cpu_average": cpu["average"],
                "cpu_total": sum(cpu.values()), "steps_average": steps["average"], "wall_s": sim.wall_time,
                "N_total": int(sim.sys.N)})
    strain = res["strain_averaged"] or math.nan
    res["cpu_per_strain"] = cpu["average"] / strain
    res["ns_per_particle_step"] = 1e9 * cpu["average"] / max(steps["average"] * sim.sys.N, 1)
    nu, S, P = series_of(sim.samples, scene.geometry.L)
    dg = strain / max(len(nu), 1)
    res["corr_strain_mu"] = correlation_strain(S / P, dg)
    res["corr_strain_nu"] = correlation_strain(nu, dg)
    res.update(wide_errors(sim.samples, scene.geometry.L))
    # strain (and CPU of averaging) for a 0.01 error bar on mu_eff, from the 1/sqrt(strain) law
    if res["mu_eff_err"]:
        res["strain_for_mu_err_0.01"] = strain * (res["mu_eff_err"] / 0.01) ** 2
        res["cpu_for_mu_err_0.01"] = res["cpu_per_strain"] * res["strain_for_mu_err_0.01"]
    return res


SHEAR_LINE = ("I_target", "dt", "integrator", "status", "I", "I_err", "nu", "nu_err", "mu_eff", "mu_eff_err",
              "strain_averaged", "steady", "cpu_per_strain", "cpu_total", "corr_strain_mu", "reason")


def shear_case(cases, word, key, sets, extra, scene_path=SCENE):
    """A cached shear run; a cached run with a shorter ``run.strain`` than ``sets`` asks for is extended."""
    folder = OUT / cases.section / key
    strain = next((float(x.split("=")[1]) for x in reversed(sets) if x.startswith("run.strain=")), None)
    extra = dict(extra, strain_target=strain)
    old = cases.store.get(key)
    old_strain = None
    if ok_run(old):
        old_strain = next((float(x.split("=")[1]) for x in reversed(old.get("sets", []))
                           if x.startswith("run.strain=")), None)
    longer = (old_strain is not None and strain is not None and old_strain < strain - 1e-9
              and cases.wanted(key) and not cases.args.rerun)

    def fn():
        res = run_shear(folder, sets, scene_path, extend=old if longer else None)
        res.update(extra)
        return res
    res = cases.get(key, fn, force=longer)
    if res:
        print(line(word, res, SHEAR_LINE + tuple(k for k in extra if k not in SHEAR_LINE)), flush=True)
    return res


def section_shear_dt(args):
    cases = Cases("shear_dt", args)
    out = []
    # I = 0.1: 20 strain first, then extended to 60 (resumed from the checkpoints) to resolve the bias
    plan = {0.1: (args.strain_I01, DTS), 0.01: (8.0, DTS[:4])}
    for I, (strain, dts) in plan.items():
        for integ in INTEGRATORS:
            fracs = sorted(set(dts) | {LARGEST_ADMITTED[integ]}, reverse=True)
            for frac in fracs:
                key = f"{integ}_I{I:g}_dt{dt_label(frac)}"
                st = strain
                if I == 0.01 and integ == "verlet" and abs(frac - 0.02) < 1e-12:
                    st = 20.0  # also the small cell's long run of the statistics section
                sets = SMALL + [f"drive.I={I}", f"run.integrator=\"{integ}\"", f"run.dt_over_tau_c={frac!r}",
                                f"run.strain={st}"]
                res = shear_case(cases, "shear_dt", key, sets,
                                 {"I_target": I, "integrator": integ, "dt_over_tau_c": frac, "dt": dt_label(frac)})
                if res:
                    out.append(res)
    add_wide_errors(cases)
    return out


def section_throughput(args):
    """CPU per particle-step in steady shear of the small cell at I = 0.1, each integrator with and without
    flush-to-zero (the Gear denormal stall)."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    cases = Cases("throughput", args)
    out = []
    was = ftz_state()
    for integ in INTEGRATORS:
        for flush in (False, True):
            key = f"{integ}_ftz{int(flush)}"

            def fn(integ=integ, flush=flush):
                if not ftz(flush):
                    return {"status": "unavailable", "integrator": integ, "ftz": flush}
                sc = load_scene(SCENE, SMALL + ["drive.I=0.1", f'run.integrator="{integ}"'])
                sim = Simulation(sc)
                sim.run_until("transient")
                for _ in range(20):
                    sim.step()
                t, k = time.process_time(), sim.sys.steps
                for _ in range(40):
                    sim.step()
                ns = 1e9 * (time.process_time() - t) / ((sim.sys.steps - k) * sim.sys.N)
                return {"status": "ok", "integrator": integ, "ftz": flush, "ns_per_particle_step": ns,
                        "steps": sim.sys.steps - k}
            res = cases.get(key, fn)
            if res:
                out.append(res)
                print(line("throughput", res, ("integrator", "ftz", "status", "ns_per_particle_step", "steps")),
                      flush=True)
    ftz(was)
    return out


def section_integrator(args):
    section_collisions(args)
    section_energy(args)
    section_throughput(args)
    section_shear_dt(args)


# --------------------------------------------------------------------------- statistics
def load_run(folder: Path):
    """A finished run's samples, scene and bins (from its checkpoint), without rerunning."""
    from granrheo.dem.simulation import Simulation

    return Simulation.resume(folder)


def truncated(sim, k: int):
    """A view of ``sim`` with only the first ``k`` averaging samples (for central_averages)."""
    from granrheo.dem.simulation import Samples

    s = Samples()
    ph = np.asarray(sim.samples.ts["phase"])
    avg = np.flatnonzero(ph == 2)
    keep = np.ones(ph.size, bool)
    keep[avg[k:]] = False
    s.ts = {name: list(np.asarray(v)[keep]) for name, v in sim.samples.ts.items()}
    s.cen = sim.samples.cen[:k]
    s.slab = sim.samples.slab[:k]
    s.prof = sim.samples.prof[:k]
    s.fab = []
    return types.SimpleNamespace(scene=sim.scene, samples=s, bins=sim.bins, n=sim.n)


def analyse_statistics(folder: Path, label: str, cpu_per_particle_step=None) -> dict:
    """Error bars on prefixes of one run, windows of fixed strain, correlation strains."""
    from granrheo.dem.summary import central_averages

    sim = load_run(folder)
    full = central_averages(truncated(sim, len(sim.samples.cen)))
    N = len(sim.samples.cen)
    ts = sim.samples.ts
    ph = np.asarray(ts["phase"])
    t = np.asarray(ts["t"])[ph == 2]
    gd = full["gamma_dot"]
    dts = np.diff(t).mean()
    strain_of = lambda k: gd * (t[k - 1] - t[0] + dts)  # noqa: E731
    T = strain_of(N)
    prefixes = []
    for f in (1 / 16, 1 / 8, 1 / 4, 3 / 8, 1 / 2, 3 / 4, 1.0):
        k = int(round(f * N))
        if k < 16:
            continue
        r = central_averages(truncated(sim, k))
        prefixes.append({"strain": strain_of(k), "mu_eff": r["mu_eff"], "mu_eff_err": r["mu_eff_err"],
                         "nu": r["nu"], "nu_err": r["nu_err"], "samples": k})
    # scatter of the means over windows of fixed strain: the error of a run of that strain, directly
    nu, S, P = series_of(sim.samples, sim.scene.geometry.L)
    windows = []
    w = 1
    while N // w >= 6:
        m = N // w
        Sm = S[: m * w].reshape(m, w).mean(1)
        Pm = P[: m * w].reshape(m, w).mean(1)
        num = nu[: m * w].reshape(m, w).mean(1)
        windows.append({"strain": float(w * T / N), "windows": m, "mu_std": float(np.std(Sm / Pm, ddof=1)),
                        "nu_std": float(np.std(num, ddof=1))})
        w *= 2
    x = np.log([p["strain"] for p in prefixes])
    slope_mu = float(np.polyfit(x, np.log([p["mu_eff_err"] for p in prefixes]), 1)[0])
    slope_nu = float(np.polyfit(x, np.log([p["nu_err"] for p in prefixes]), 1)[0])
    dg = T / N
    res = {"label": label, "folder": str(folder), "n": int(sim.n), "L": float(sim.scene.geometry.L),
           "I_target": float(sim.scene.drive.I), "I": full["I"], "mu_eff": full["mu_eff"],
           "mu_eff_err": full["mu_eff_err"], "nu": full["nu"], "nu_err": full["nu_err"], "strain": float(T),
           "samples": N, "exclude": float(sim.scene.measure.exclude),
           "slope_mu_err": slope_mu, "slope_nu_err": slope_nu,
           "corr_strain_mu": correlation_strain(S / P, dg), "corr_strain_nu": correlation_strain(nu, dg),
           "strain_for_mu_err_0.01": float(T * (full["mu_eff_err"] / 0.01) ** 2),
           "strain_for_nu_err_0.001": float(T * (full["nu_err"] / 0.001) ** 2),
           "prefixes": prefixes, "windows": windows}
    # steps per unit strain in the averaging, for the CPU estimate of runs whose CPU time is not known
    res["steps_per_strain"] = float((t[-1] - t[0] + dts) / sim.scene.dt / T)
    res["N_total"] = int(sim.sys.N)
    return res


def section_statistics(args):
    cases = Cases("statistics", args)
    out = []
    # reference cell: the finished n = 1000 runs (calibration sweep), or run them here if missing
    for I in (0.01, 0.02, 0.05, 0.1, 0.2, 0.3):
        key = f"reference_I{I:g}"
        src = REFERENCE_RUNS / f"I={I:g}"

        def fn(I=I, src=src):
            if not (src / "checkpoint.npz").exists() or not (src / "summary.json").exists():
                if I not in (0.01, 0.1) or not args.run_missing:
                    return {"status": "missing", "reason": f"{src} has no finished run (use --run-missing)"}
                src = OUT / "statistics" / f"reference_I{I:g}"
                r = run_shear(src, [f"drive.I={I}", "measure.vtu=false"])
                if r["status"] != "ok":
                    return r
            r = analyse_statistics(src, f"n=1000 L=40 I={I:g}")
            r["status"] = "ok"
            return r
        res = cases.get(key, fn)
        if res:
            out.append(res)
            print(line("statistics", res, ("label", "status", "I", "mu_eff", "mu_eff_err", "nu_err", "strain",
                                            "slope_mu_err", "slope_nu_err", "corr_strain_mu", "corr_strain_nu",
                                            "strain_for_mu_err_0.01", "reason")), flush=True)
    # small cell: the long Verlet runs at dt = tau_c/50 of the shear_dt section
    sd = load_cache().get("shear_dt", {})
    for I in (0.01, 0.1):
        key = f"small_I{I:g}"
        src_key = f"verlet_I{I:g}_dt1/50"

        def fn(I=I, src_key=src_key):
            if src_key not in sd or sd[src_key].get("status") != "ok":
                return {"status": "missing", "reason": f"run `accuracy.py integrator` first ({src_key})"}
            r = analyse_statistics(ROOT / sd[src_key]["folder"], f"n=400 L=20 I={I:g}")
            r["status"] = "ok"
            r["cpu_per_strain"] = sd[src_key]["cpu_per_strain"]
            return r
        res = cases.get(key, fn)
        if res:
            out.append(res)
            print(line("statistics", res, ("label", "status", "I", "mu_eff", "mu_eff_err", "nu_err", "strain",
                                            "slope_mu_err", "slope_nu_err", "corr_strain_mu", "corr_strain_nu",
                                            "strain_for_mu_err_0.01", "reason")), flush=True)
    return out


# --------------------------------------------------------------------------- systematics
def exclusion_scan(folder: Path, excludes) -> list:
    """nu, mu_eff and I of the central region for several excluded widths, from the profile samples."""
    from granrheo.dem import observers as O
    from granrheo.stats import block_error, mean_and_error_of, n_blocks_for

    sim = load_run(folder)
    prof = np.asarray(sim.samples.prof)          # (samples, observation slabs, fields)
    y0, bw, nb = sim.bins
    yc = y0 + (np.arange(nb) + 0.5) * bw
    H = float(np.mean(np.asarray(sim.samples.ts["H"])[np.asarray(sim.samples.ts["phase"]) == 2]))
    L = sim.scene.geometry.L
    out = []
    for ex in excludes:
        ya, yb = 0.5 + ex, H - 0.5 - ex
        sel = (yc - bw / 2 >= ya - 1e-9) & (yc + bw / 2 <= yb + 1e-9)
        if sel.sum() * bw < 3.0:
            continue
        A = L * sel.sum() * bw
        p = prof[:, sel, :].sum(axis=1)
        nu = p[:, O.F_AREA] / A
        sxx = (p[:, O.F_CXX] + p[:, O.F_KXX]) / A
        syy = (p[:, O.F_CYY] + p[:, O.F_KYY]) / A
        S = -(0.5 * (p[:, O.F_CXY] + p[:, O.F_CYX]) + p[:, O.F_KXY]) / A
        P = 0.5 * (sxx + syy)
        nbk = n_blocks_for(S / P)
        mu, mu_err = mean_and_error_of(lambda S, P: S / P, {"S": S, "P": P}, nbk)
        nu_m, nu_err, _ = block_error(nu)

        def rate(mvx, m, P):
            ok = sel & (m > 0)
            return float(np.polyfit(yc[ok], mvx[ok] / m[ok], 1, w=np.sqrt(m[ok]))[0]) * math.sqrt(1.0 / P)
        Iv, I_err = mean_and_error_of(rate, {"mvx": prof[:, :, O.F_MVX], "m": prof[:, :, O.F_M], "P": P}, nbk)
        out.append({"exclude": float(ex), "width": float(sel.sum() * bw), "nu": float(nu_m), "nu_err": float(nu_err),
                    "mu_eff": float(mu), "mu_eff_err": float(mu_err), "I": float(Iv), "I_err": float(I_err)})
    return out


def section_systematics(args):
    cases = Cases("systematics", args)
    out = []
    base = [s for s in SMALL if not s.startswith(("geometry.n", "geometry.L"))]
    # cell height at L = 20 (n = 400 is the shear_dt run), length at H about 20 d; kappa at n = 400
    plan = []
    for I, strain in ((0.1, 20.0),):
        for n in (300, 800, 1600):
            plan.append((f"H_n{n}_I{I:g}", ["geometry.L=20", f"geometry.n={n}"], I, strain,
                         {"kind": "H", "L_cell": 20.0, "n_cell": n}))
        for L, n in ((10, 200), (40, 800)):
            plan.append((f"L{L}_n{n}_I{I:g}", [f"geometry.L={L}", f"geometry.n={n}"], I, strain,
                         {"kind": "L", "L_cell": float(L), "n_cell": n}))
    for I, strain in ((0.1, 20.0), (0.01, 8.0)):
        for kappa in (1e3, 1e5):
            plan.append((f"kappa{kappa:g}_I{I:g}", ["geometry.L=20", "geometry.n=400", f"material.kappa={kappa:g}"],
                         I, strain, {"kind": "kappa", "kappa": kappa, "L_cell": 20.0, "n_cell": 400}))
    if args.low_I_sizes:
        plan.append(("H_n800_I0.01", ["geometry.L=20", "geometry.n=800"], 0.01, 8.0,
                     {"kind": "H", "L_cell": 20.0, "n_cell": 800}))
    for key, geo, I, strain, extra in plan:
        sets = base + geo + [f"drive.I={I}", f"run.strain={strain}"]
        extra = dict(extra, I_target=I)
        res = shear_case(cases, "systematics", key, sets, extra)
        if res:
            out.append(res)
    add_wide_errors(cases)
    # the excluded wall zone, re-analysed from the profiles of single runs
    sd = load_cache().get("shear_dt", {})
    sources = {"exclude_small_I0.1": (lambda: ROOT / sd["verlet_I0.1_dt1/50"]["folder"]),
               "exclude_small_I0.01": (lambda: ROOT / sd["verlet_I0.01_dt1/50"]["folder"]),
               "exclude_H80_I0.1": (lambda: OUT / "systematics" / "H_n1600_I0.1"),
               "exclude_reference_I0.1": (lambda: OUT / "peer" / "granrheo_I0.1"),
               "exclude_reference_I0.01": (lambda: REFERENCE_RUNS / "I=0.01")}
    for key, src in sources.items():
        def fn(src=src):
            try:
                folder = src()
            except KeyError as exc:
                return {"status": "missing", "reason": f"no run {exc}"}
            if not (folder / "checkpoint.npz").exists():
                return {"status": "missing", "reason": f"{folder} has no checkpoint"}
            return {"status": "ok", "folder": str(folder), "scan": exclusion_scan(folder, (0, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 25, 30))}
        res = cases.get(key, fn)
        if res:
            for r in res.get("scan", []):
                print(line("exclude", dict(r, source=key), ("source", "exclude", "width", "nu", "nu_err", "mu_eff",
                                                            "mu_eff_err", "I", "I_err")), flush=True)
            if res.get("status") != "ok":
                print(line("exclude", dict(res, source=key), ("source", "status", "reason")), flush=True)
    return out


# --------------------------------------------------------------------------- peer: LAMMPS
#: the LAMMPS anchor's published point at low I (../shared/anchors/lammps/README.md, "Rheology"; n = 1000,
#: central region 5.5 d from each wall line, mu_eff = -sigma_xy / sigma_yy, blocking errors)
LAMMPS_ANCHOR_LOW_I = {"I": 0.0072, "strain": 11.5, "nu": 0.8134, "nu_err": 0.0008, "mu_eff": 0.2571,
                       "mu_eff_err": 0.0016, "source": "anchors/lammps/README.md (not rerun)"}


def run_lammps(folder: Path, Inum: float, tavg: float, ttrans: float = 60.0, Hest: float = 26.0) -> dict:
    if shutil.which("lmp") is None:
        return {"status": "missing", "reason": "lmp not found"}
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(LAMMPS_DIR / "in.shear", folder / "in.shear")
    subprocess.run([sys.executable, str(LAMMPS_DIR / "gen.py"), "1000", "40", "1", "data.n1000"], cwd=folder,
                   check=True, capture_output=True)
    tag = "acc"
    cmd = ["lmp", "-in", "in.shear", "-var", "data", "data.n1000", "-var", "tag", tag, "-var", "Inum", f"{Inum}",
           "-var", "Hest", f"{Hest}", "-var", "ttrans", f"{ttrans}", "-var", "tbench", "2", "-var", "tavg",
           f"{tavg}", "-log", f"log.{tag}", "-screen", "none"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    subprocess.run(cmd, cwd=folder, check=True, capture_output=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    res = analyse_lammps(folder, tag)
    res.update({"status": "ok", "Inum": Inum, "cpu_total": cpu, "wall_s": time.perf_counter() - w0})
    loops = res.pop("loops")
    frac3 = loops[-1][0] / sum(lp[0] for lp in loops)
    res["cpu_average"] = cpu * frac3
    res["steps_average"] = loops[-1][2]
    res["cpu_per_strain"] = res["cpu_average"] / res["strain_averaged"]
    res["ns_per_particle_step"] = 1e9 * res["cpu_average"] / (loops[-1][2] * loops[-1][3])
    res["N_total"] = loops[-1][3]
    res["strain_for_mu_err_0.01"] = res["strain_averaged"] * (res["mu_eff_err"] / 0.01) ** 2
    res["cpu_for_mu_err_0.01"] = res["cpu_per_strain"] * res["strain_for_mu_err_0.01"]
    return res


def analyse_lammps(folder: Path, tag: str) -> dict:
    """The LAMMPS run's central averages with granrheo's own block averaging (mu_eff = S / P as ours)."""
    from granrheo.stats import block_error, mean_and_error_of, n_blocks_for

    log = (folder / f"log.{tag}").read_text()
    loops = [(float(a), int(b), int(c), int(d)) for a, b, c, d in
             re.findall(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", log)]
    ylo, yhi, V = map(float, re.search(r"^CENTRAL tag=\S+ ylo=(\S+) yhi=(\S+) V=(\S+)", log, re.M).groups())
    dt = float(re.search(r"^timestep\s+([\d.eE+-]+)", log, re.M).group(1))
    rows = np.array([list(map(float, ln.split())) for ln in (folder / f"ts2_{tag}.txt").read_text().splitlines()
                     if ln.strip() and not ln.startswith("#")])
    # columns: step t H Pw muw nu sxx syy sxy mui syyk sxyk mub vflow
    t, H, Pw, muw, nu, sxx, syy, sxy, mui = rows[:, 1:10].T
    S, P = -sxy, 0.5 * (sxx + syy)
    nbk = n_blocks_for(S / P)
    mu, mu_err = mean_and_error_of(lambda S, P: S / P, {"S": S, "P": P}, nbk)
    mu_yy, mu_yy_err = mean_and_error_of(lambda S, P: S / P, {"S": S, "P": syy}, nbk)
    nu_m, nu_err, _ = block_error(nu)
    muw_m, muw_err, _ = block_error(muw)
    lines = [ln for ln in (folder / f"prof_{tag}.txt").read_text().splitlines() if not ln.startswith("#")]
    nch = int(lines[0].split()[1])
    prof = np.array([list(map(float, ln.split())) for ln in lines[1:1 + nch]])
    y, cnt, vx = prof[:, 1], prof[:, 2], prof[:, 3]
    sel = (y > ylo) & (y < yhi) & (cnt > 0)
    gd = float(np.polyfit(y[sel], vx[sel], 1)[0])
    Pm = float(P.mean())
    T = float(t[-1] - t[0] + (t[1] - t[0]))
    dg = gd * (t[1] - t[0])
    return {"I": gd / math.sqrt(Pm), "gamma_dot": gd, "V": V, "H_mean": float(H.mean()), "nu": float(nu_m),
            "nu_err": float(nu_err), "mu_eff": float(mu), "mu_eff_err": float(mu_err),
            "mu_eff_syy": float(mu_yy), "mu_eff_syy_err": float(mu_yy_err), "mu_wall": float(muw_m),
            "mu_wall_err": float(muw_err), "P": Pm, "P_wall": float(Pw.mean()), "strain_averaged": gd * T,
            "H_relative_fluctuation": float(H.std() / H.mean()), "dt": dt, "central_region": [ylo, yhi],
            "corr_strain_mu": correlation_strain(S / P, dg), "corr_strain_nu": correlation_strain(nu, dg),
            "samples": int(len(t)), "loops": loops, **wide_errors_of(nu, S, P)}


PEER_LINE = ("code", "I_target", "status", "I", "nu", "nu_err", "mu_eff", "mu_eff_err", "strain_averaged",
             "cpu_per_strain", "ns_per_particle_step", "strain_for_mu_err_0.01", "cpu_for_mu_err_0.01",
             "corr_strain_mu", "source", "reason")


def section_peer(args):
    cases = Cases("peer", args)
    out = []
    res = shear_case(cases, "peer", "granrheo_I0.1", ["drive.I=0.1", "measure.vtu=false",
                                                        "run.checkpoint_every_s=36000"],
                     {"code": "granrheo", "I_target": 0.1, "source": "run here"})
    out.append(res)
    add_wide_errors(cases)

    def ours_throughput_low():
        """CPU per particle-step of the reference cell in shear at I = 0.01 (more contacts than at 0.1)."""
        from granrheo.dem.scene import load_scene
        from granrheo.dem.simulation import Simulation

        sim = Simulation(load_scene(SCENE, ["drive.I=0.01", "measure.vtu=false"]))
        sim.run_until("transient")
        for _ in range(8):
            sim.step()
        t, k = time.process_time(), sim.sys.steps
        for _ in range(8):
            sim.step()
        return {"status": "ok", "code": "granrheo", "I_target": 0.01, "steps": sim.sys.steps - k,
                "ns_per_particle_step": 1e9 * (time.process_time() - t) / ((sim.sys.steps - k) * sim.sys.N)}
    res = cases.get("granrheo_I0.01_throughput", ours_throughput_low)
    if res:
        print(line("peer_throughput", res, ("code", "I_target", "ns_per_particle_step", "steps")), flush=True)

    def ours_low():
        src = REFERENCE_RUNS / "I=0.01"
        if not (src / "summary.json").exists():
            return {"status": "missing", "reason": f"{src}: no finished run"}
        s = json.loads((src / "summary.json").read_text())
        r = {k: s.get(k) for k in SUMMARY_KEYS}
        ns = cases.store.get("granrheo_I0.01_throughput", {}).get("ns_per_particle_step", math.nan)
        how = "ns/particle-step of a short run at I = 0.01"
        sd = load_cache().get("shear_dt", {})
        a, b = sd.get("verlet_I0.01_dt1/50"), sd.get("verlet_I0.1_dt1/50")
        ref = cases.store.get("granrheo_I0.1", {})
        if ok_run(a) and ok_run(b) and ok_run(ref):
            # the averaging phase of granrheo_I0.1, scaled by the small cell's cost ratio I = 0.01 / 0.1
            ns = ref["ns_per_particle_step"] * a["ns_per_particle_step"] / b["ns_per_particle_step"]
            how = "ns/particle-step of granrheo_I0.1 x the small cell's ratio (I = 0.01) / (I = 0.1)"
        st = analyse_statistics(src, "reference I=0.01")
        sim = load_run(src)
        r.update(wide_errors(sim.samples, sim.scene.geometry.L))
        r.update({"status": "ok", "code": "granrheo", "I_target": 0.01, "ns_per_particle_step": ns,
                  "source": f"{src.relative_to(ROOT)}; CPU = steps x N x {how}",
                  "corr_strain_mu": st["corr_strain_mu"], "corr_strain_nu": st["corr_strain_nu"]})
        r["cpu_per_strain"] = st["steps_per_strain"] * st["N_total"] * ns * 1e-9
        r["strain_for_mu_err_0.01"] = r["strain_averaged"] * (r["mu_eff_err"] / 0.01) ** 2
        r["cpu_for_mu_err_0.01"] = r["cpu_per_strain"] * r["strain_for_mu_err_0.01"]
        return r
    res = cases.get("granrheo_I0.01", ours_low)
    if res:
        out.append(res)
        print(line("peer", res, PEER_LINE), flush=True)

    def lmp_fn():
        r = run_lammps(OUT / "peer" / "lammps_I0.1", Inum=0.105, tavg=args.lammps_tavg)
        r.update({"code": "lammps", "I_target": 0.1, "source": "run here"})
        return r
    res = cases.get("lammps_I0.1", lmp_fn)
    if res:
        out.append(res)
        print(line("peer", res, PEER_LINE), flush=True)
    if args.lammps_low_I:
        def lmp_low():
            r = run_lammps(OUT / "peer" / "lammps_I0.01", Inum=0.0105, tavg=args.lammps_low_I_tavg, ttrans=200.0)
            r.update({"code": "lammps", "I_target": 0.01, "source": "run here"})
            return r
        res = cases.get("lammps_I0.01_run", lmp_low)
        if res:
            out.append(res)
            print(line("peer", res, PEER_LINE), flush=True)

    def lmp_throughput_low():
        r = run_lammps(OUT / "peer" / "lammps_I0.01_throughput", Inum=0.0105, tavg=20.0)
        return {"status": r["status"], "code": "lammps", "I_target": 0.01, "dt": r.get("dt"), "N_total": r.get("N_total"),
                "ns_per_particle_step": r.get("ns_per_particle_step"), "steps": r.get("steps_average"),
                "reason": r.get("reason", "")}
    res = cases.get("lammps_I0.01_throughput", lmp_throughput_low)
    if res:
        print(line("peer_throughput", res, ("code", "I_target", "ns_per_particle_step", "steps")), flush=True)

    def lmp_anchor():
        r = dict(LAMMPS_ANCHOR_LOW_I)
        lo = cases.store.get("lammps_I0.01_throughput", {})
        if ok_run(cases.store.get("lammps_I0.01_run")):
            lo = cases.store["lammps_I0.01_run"]
        ns = lo.get("ns_per_particle_step", math.nan)
        dt = lo.get("dt") or 4e-4
        steps_per_strain = 1.0 / (r["I"] * dt)
        r.update({"status": "ok", "code": "lammps", "I_target": 0.01, "strain_averaged": r["strain"],
                  "ns_per_particle_step": ns, "cpu_per_strain": steps_per_strain * lo.get("N_total", 1081) * ns * 1e-9, "dt": dt})
        r["source"] += "; CPU = steps x N x ns/particle-step of LAMMPS at I = 0.01"
        r["strain_for_mu_err_0.01"] = r["strain"] * (r["mu_eff_err"] / 0.01) ** 2
        r["cpu_for_mu_err_0.01"] = r["cpu_per_strain"] * r["strain_for_mu_err_0.01"]
        return r
    if cases.store.get("lammps_I0.01_throughput", {}).get("status") == "ok":
        res = cases.get("lammps_I0.01_anchor", lmp_anchor)
        if res:
            out.append(res)
            print(line("peer", res, PEER_LINE), flush=True)
    return out


# --------------------------------------------------------------------------- continuum
def section_continuum(args):
    """The shipped layer-flow meshes and the regularisation sweep of docs/continuum.md, rerun (seconds)."""
    cases = Cases("continuum", args)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import warnings

        warnings.simplefilter("ignore")
        from continuum_work_precision import FLOWS, LAW, layer_run
        from granrheo.laws import load_law
        law = load_law(LAW)
    except Exception as exc:  # the continuum code is being edited: fall back on docs/continuum.md
        print(f"continuum status=unavailable reason=\"{type(exc).__name__}: {exc}\"", flush=True)
        return []
    out = []
    plan = [(f, o, g, n, 1e-9) for f in ("shear_gravity", "inclined_plane", "vertical_chute")
            for (o, g, ns) in ((1, "uniform", (64, 512)), (2, "graded", (32, 64, 128, 256))) for n in ns]
    plan += [(f, 2, "graded", 128, d) for f in ("shear_gravity", "vertical_chute") for d in (1e-4, 1e-6, 1e-8)]
    layer_run(law, FLOWS["inclined_plane"], 2, "graded", 16, 1e-9, 1)  # warm up
    for flow, order, grading, n, delta in plan:
        key = f"{flow}_P{order}_{grading}_n{n}_delta{delta:.0e}"

        def fn(flow=flow, order=order, grading=grading, n=n, delta=delta):
            t = time.process_time()
            err, wall, it = layer_run(law, FLOWS[flow], order, grading, n, delta, 3)
            return {"flow": flow, "order": order, "mesh": grading, "n": n, "delta": delta, "err_max": err,
                    "wall_s": wall, "cpu_s": (time.process_time() - t) / 3, "iterations": it}
        res = cases.get(key, fn)
        if res:
            out.append(res)
            print(line("continuum", res, ("flow", "order", "mesh", "n", "delta", "err_max", "cpu_s", "iterations")),
                  flush=True)
    return out


# --------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("what", choices=("integrator", "collision", "energy", "throughput", "shear_dt", "statistics", "systematics",
                                     "peer", "continuum", "report", "all"))
    ap.add_argument("--rerun", action="store_true", help="redo the cached cases (with --only: those matching)")
    ap.add_argument("--only", help="only the cases whose key contains this string")
    ap.add_argument("--run-missing", action="store_true",
                    help="statistics: run the reference-cell points (I = 0.01, 0.1) if runs/calibration-reference lacks them")
    ap.add_argument("--no-low-I-sizes", dest="low_I_sizes", action="store_false",
                    help="systematics: skip the taller cell at I = 0.01 (about 2.5 CPU min)")
    ap.add_argument("--lammps-tavg", type=float, default=200.0, help="LAMMPS averaging time at I = 0.1")
    ap.add_argument("--no-lammps-low-I", dest="lammps_low_I", action="store_false",
                    help="peer: skip the LAMMPS run at I = 0.01 (about 8 CPU min; the published anchor point stays)")
    ap.add_argument("--lammps-low-I-tavg", type=float, default=1400.0)
    ap.add_argument("--strain-I01", type=float, default=60.0, help="shear_dt: averaged strain at I = 0.1")
    ap.add_argument("--no-ftz", action="store_true",
                    help="run with denormal numbers (by default flush-to-zero is set: see ftz())")
    args = ap.parse_args(argv)
    if not args.no_ftz:
        args.ftz = ftz(True)
        print(f"setup ftz={str(args.ftz).lower()}", flush=True)
    else:
        args.ftz = False
    steps = {"integrator": [section_integrator], "collision": [section_collisions], "energy": [section_energy],
             "throughput": [section_throughput],
             "shear_dt": [section_shear_dt], "statistics": [section_statistics],
             "systematics": [section_systematics], "peer": [section_peer], "continuum": [section_continuum],
             "report": [], "all": [section_integrator, section_peer, section_statistics, section_systematics,
                                   section_continuum]}[args.what]
    for fn in steps:
        fn(args)
    if args.what in ("report", "all"):
        from accuracy_report import write_report

        sys.path.insert(0, str(ROOT / "benchmarks"))
        write_report(load_cache())


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
