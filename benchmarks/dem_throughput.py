#!/usr/bin/env python3
"""DEM throughput in steady plane shear (CONTRACT.md, "Benchmarks").

Prints one line per case:
``dem n=5000 threads=1 scene=plane_shear particle_steps_per_s=... ns_per_particle_step=... peak_mb=... compile_s=...``
for n = 1000 and n = 5000 (``--sizes``): the walled cell (dem/plane_shear.toml) frictional and frictionless, and the
Lees-Edwards cell (dem/lees_edwards.toml, ``scene=lees_edwards``, the same grains, n and L, with
``ratio_to_plane_shear``, its particle-steps/s over the walled frictional line of the same call), and
the cold (fresh numba cache) and warm start times. Each case: prepare and shear at I = 0.05 to a
steady state (strain ``--strain``, default 3, not timed: after shorter shearing the packing still gains
contacts, and a run costs more per step once it has them), then time ``--steps`` steps, ``--repeats``
times; the median is reported with min-max, with the mean number of contacts per grain ``Z`` of the
timed state. A particle-step of the walled cell counts its flowing grains only (the wall grains are
extra work); the Lees-Edwards cell has no wall grains.

Sizes above 5000 (``--sizes 1000,5000,100000,1000000``, walled frictional cell only) are the steady n = 5000
cell tiled ``n / 5000`` times along x (``benchmarks/engine_tile.py``: a steady state at once, without a
preparation of that size), renumbered as a large run is (``System.reorder``), run 300 steps untimed, then
timed over ``--big-steps`` steps (fewer for n = 1e6, at least 200). Their lines add ``bytes_per_grain``
(the engine's arrays over the number of grains, list included) and ``ns_vs_n1000`` (ns per particle-step
over that of n = 1000 in the same call).

``--lammps`` first runs the LAMMPS peer (``../shared/anchors/lammps/run_baseline.sh``, n = 1000 and 5000,
one process, median of 3; about 2.5 minutes; ``--lammps-dir`` for the anchor folder), prints its lines,
and adds ``ratio_to_lammps`` (particle-steps/s over LAMMPS's at the same n) to the one-thread lines.

    python benchmarks/dem_throughput.py [--steps 4000] [--repeats 3] [--cold] [--lammps] [--sizes 1000,5000,100000]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from engine_tile import tile  # noqa: E402


ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "dem" / "plane_shear.toml"
LE_SCENE = ROOT / "dem" / "lees_edwards.toml"
SCENES = ("plane_shear", "plane_shear_frictionless", "lees_edwards")
LAMMPS_DIR = ROOT.parent / "shared" / "anchors" / "lammps"
TILE_N = 5000  # the steady cell tiled for the larger sizes


def steady_system(n: int, mu: float, strain: float = 3.0, lees_edwards: bool = False):
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    L = 40.0 if n <= 1000 else 100.0
    sets = [f"geometry.n={n}", f"geometry.L={L}", "drive.I=0.05", f"material.mu={mu}"]
    scene = load_scene(LE_SCENE if lees_edwards else SCENE, sets + ([] if lees_edwards else ['drive.I_control="nominal"']))
    sim = Simulation(scene)
    sim.run_until("transient")
    # the imposed rate of the Lees-Edwards cell; the walled cell's V / H
    gd = scene.drive.I * scene.drive.P ** 0.5 if lees_edwards else sim.state.V / max(sim.H, 1.0)
    sim.advance(int(strain / gd / scene.dt))
    return sim.sys


def contacts_per_grain(s) -> float:
    """2 x (listed pairs with overlap) / n; pairs across the Lees-Edwards boundary with their shifted
    image (the nearest image of granrheo.dem.cells.le_image)."""
    import numpy as np
    from granrheo.dem import step as K
    from granrheo.dem.observers import le_geometry

    n = s.n
    i = np.repeat(np.arange(n), np.diff(s.start[:n + 1]))
    j = np.asarray(s.nbr[:s.start[n]])
    L = s.prm[K.P_L]
    Ly, off, _ = le_geometry(s)
    dx = s.pos[j, 0] - s.pos[i, 0]
    dy = s.pos[j, 1] - s.pos[i, 1]
    if Ly > 0:
        ky = np.round(dy / Ly)
        dx, dy = dx - ky * off, dy - ky * Ly
    dx -= L * np.round(dx / L)
    return 2.0 * int(np.count_nonzero(dx * dx + dy * dy < (s.rad[i] + s.rad[j]) ** 2)) / n


def run_lammps(folder: Path) -> dict:
    """{n: LAMMPS particle-steps/s} from the anchor's ``run_baseline.sh`` (its lines are printed as they are)."""
    script = folder / "run_baseline.sh"
    if not script.exists():
        raise SystemExit(f"--lammps-dir: no run_baseline.sh in {folder}")
    with tempfile.TemporaryDirectory(prefix="lammps-bench-") as out:
        res = subprocess.run(["bash", str(script)], env=dict(os.environ, OUT_DIR=out), capture_output=True,
                             text=True)
    if res.returncode != 0:
        raise SystemExit(f"--lammps: run_baseline.sh failed: {res.stderr.strip().splitlines()[-1:]}")
    rates = {}
    for line in res.stdout.splitlines():
        print(line, flush=True)
        m = re.match(r"lammps n=(\d+) particle_steps_per_s=(\S+)", line)
        if m and "nprocs=1" in line:
            rates[int(m.group(1))] = float(m.group(2))
    return rates


def engine_bytes(s) -> int:
    """Bytes of the arrays a System holds (particles, list, scratch)."""
    import numpy as np

    seen = {}
    for v in vars(s).values():
        if isinstance(v, np.ndarray):
            b = v if v.base is None else v.base
            seen[id(b)] = b.nbytes
    return sum(seen.values())


def tiled_case(base, n, steps, repeats):
    """``base`` (steady, n = TILE_N) tiled to ``n`` grains, renumbered, 300 steps untimed; the timed rates."""
    k = max(1, round(n / base.n))
    c = time.process_time()
    s = tile(base, k)
    s.reorder()
    s.advance(300)
    prep = time.process_time() - c
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        s.advance(steps)
        rates.append(steps * s.n / (time.perf_counter() - t))
    return rates, s, prep


def time_case(n, mu, steps, repeats, strain=3.0, lees_edwards=False):
    s = steady_system(n, mu, strain, lees_edwards)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        s.advance(steps)
        rates.append(steps * s.n / (time.perf_counter() - t))
    return rates, s


def variant(s, **changes):
    """A copy of system ``s`` (same state and list) compiled as another variant, compiled or loaded."""
    t = s.variant(**changes)
    t.advance(50)
    return t


def variant_ratio(s, steps: int = 1000, repeats: int = 3) -> tuple[float, float]:
    """ns per particle-step of the frictional and the frictionless compiled variants on the same state
    (same packing and list): what compiling only what a scene needs buys, at equal work otherwise."""
    out = {}
    for fr in (True, False) * repeats:
        t = variant(s, friction=fr)
        c = time.process_time()
        t.advance(steps)
        out.setdefault(fr, []).append((time.process_time() - c) / steps / t.n * 1e9)
    return statistics.median(out[True]), statistics.median(out[False])


def threaded_rates(s, threads: int, steps: int, repeats: int) -> list:
    """Wall-clock particle-steps/s of the same state run with ``threads`` threads (numba parallel mode)."""
    t = variant(s, threads=threads)
    rates = []
    for _ in range(repeats):
        c = time.perf_counter()
        t.advance(steps)
        rates.append(steps * t.n / (time.perf_counter() - c))
    return rates


def start_time(cold: bool) -> float:
    """Seconds for a fresh process to import, compile or load the kernels and run 10 steps."""
    env = dict(os.environ)
    code = ("import time; t=time.perf_counter(); "
            "from granrheo.dem.scene import load_scene; from granrheo.dem.simulation import Simulation; "
            f"s=Simulation(load_scene(r'{SCENE}', ['geometry.n=200','geometry.L=20','measure.exclude=1'])); s.sys.advance(10); "
            "print(time.perf_counter()-t)")
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="numba-cold-")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--big-steps", type=int, default=400, help="timed steps above n = 5000 (halved at 1e6)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", default="1000,5000")
    ap.add_argument("--strain", type=float, default=3.0, help="shear strain before timing")
    ap.add_argument("--threads", default="1,2", help="thread counts to time (the frictional case)")
    ap.add_argument("--cold", action="store_true", help="also measure a cold start (empty numba cache)")
    ap.add_argument("--lammps", action="store_true", help="run the LAMMPS peer first, add ratio_to_lammps")
    ap.add_argument("--lammps-dir", type=Path, default=LAMMPS_DIR)
    ap.add_argument("--scenes", default=",".join(SCENES), help=f"cases to time, of {', '.join(SCENES)}")
    args = ap.parse_args()
    scenes = args.scenes.split(",")
    for name in scenes:
        if name not in SCENES:
            raise SystemExit(f"--scenes: unknown case {name!r} (one of {', '.join(SCENES)})")
    try:
        sizes = [int(float(v)) for v in args.sizes.split(",")]
    except ValueError:
        raise SystemExit(f"--sizes: not a list of integers: {args.sizes!r}") from None
    lammps = run_lammps(args.lammps_dir) if args.lammps else {}
    compile_s = start_time(cold=True) if args.cold else float("nan")
    start_time(cold=False)   # fills the default numba cache if the sources changed since it was written
    warm_s = start_time(cold=False)
    print(f"start cold_s={compile_s:.2f} warm_s={warm_s:.2f}")
    ns_1000 = None
    base = None  # the steady n = TILE_N frictional system, tiled for the larger sizes

    def ratio(n, rate):
        return f" ratio_to_lammps={rate / lammps[n]:.2f}" if n in lammps else ""

    def big_line(n, T, rates, s, extra=""):
        med = statistics.median(rates)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        vs = f" ns_vs_n1000={1e9 / med / ns_1000:.2f}" if ns_1000 and T == 1 else ""
        print(f"dem n={s.n} threads={T} scene=plane_shear particle_steps_per_s={med:.4g} "
              f"[{min(rates):.3g}-{max(rates):.3g}] ns_per_particle_step={1e9 / med:.1f} peak_mb={peak:.0f} "
              f"bytes_per_grain={engine_bytes(s) / s.N:.0f} compile_s={compile_s:.1f} "
              f"listed_pairs_per_grain={s.npairs / s.n:.2f} Z={contacts_per_grain(s):.2f}{vs}{extra}", flush=True)

    for n in sizes:
        if n > TILE_N:
            if "plane_shear" not in scenes:
                continue
            if base is None:
                base = steady_system(TILE_N, 0.4, args.strain)
            steps = max(200, args.big_steps if n <= 200000 else args.big_steps // 2)
            rates, s, prep = tiled_case(base, n, steps, args.repeats)
            big_line(n, 1, rates, s, f" prepare_cpu_s={prep:.1f}")
            for T in map(int, args.threads.split(",")):
                if T > 1:
                    tr = threaded_rates(s, T, steps, args.repeats)
                    big_line(n, T, tr, s, f" speedup_over_1_thread={statistics.median(tr) / statistics.median(rates):.2f}")
            del s
            continue
        walled = None
        for mu, scene in ((0.4, "plane_shear"), (0.0, "plane_shear_frictionless"), (0.4, "lees_edwards")):
            if scene not in scenes:
                continue
            le = scene == "lees_edwards"
            rates, s = time_case(n, mu, args.steps, args.repeats, args.strain, lees_edwards=le)
            med = statistics.median(rates)
            walled = med if scene == "plane_shear" else walled
            ratio_le = f" ratio_to_plane_shear={med / walled:.2f}" if le and walled else ""
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"dem n={n} threads=1 scene={scene} particle_steps_per_s={med:.4g} "
                  f"[{min(rates):.3g}-{max(rates):.3g}] ns_per_particle_step={1e9 / med:.1f} "
                  f"peak_mb={peak:.0f} compile_s={compile_s:.1f} warm_start_s={warm_s:.2f} "
                  f"listed_pairs_per_grain={s.npairs / s.n:.2f} Z={contacts_per_grain(s):.2f}{ratio_le}"
                  f"{ratio(n, med) if scene == 'plane_shear' else ''}", flush=True)
            if scene == "plane_shear":
                if n == 1000:
                    ns_1000 = 1e9 / med
                if n == TILE_N:
                    base = s
                for T in map(int, args.threads.split(",")):
                    if T > 1:
                        tr = threaded_rates(s, T, args.steps, args.repeats)
                        tm = statistics.median(tr)
                        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                        print(f"dem n={n} threads={T} scene={scene} particle_steps_per_s={tm:.4g} "
                              f"[{min(tr):.3g}-{max(tr):.3g}] ns_per_particle_step={1e9 / tm:.1f} "
                              f"peak_mb={peak:.0f} compile_s={compile_s:.1f} speedup_over_1_thread={tm / med:.2f}"
                              f"{ratio(n, tm)}", flush=True)
                a, b = variant_ratio(s)
                print(f"dem n={n} same_state frictional_ns={a:.1f} frictionless_ns={b:.1f} speedup={a / b:.2f}",
                      flush=True)


if __name__ == "__main__":
    main()
