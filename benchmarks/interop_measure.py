"""Cost per frame and peak memory of ``granrheo measure`` on a long LAMMPS dump (docs/lammps.md, "Measure").

The dump is built from a LAMMPS run of an exported deck (``--from DIR``: its ``grains.dump`` and
``pairs.dump``): its frames repeated, with new step numbers, up to ``--frames`` frames. ``granrheo measure``
then runs in a child process (``--pythonpath`` chooses the granrheo it imports, e.g. another checkout to
compare), and the child's CPU time (user + system) and peak resident memory (``ru_maxrss``) are printed:

    python benchmarks/interop_measure.py --from DECK --frames 2000 --out /tmp/bench
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path


def _blocks(path: Path):
    """The text blocks (``ITEM: TIMESTEP`` to the next) of a LAMMPS dump, with their step."""
    block = []
    with open(path) as f:
        for line in f:
            if line.startswith("ITEM: TIMESTEP") and block:
                yield block
                block = []
            block.append(line)
    if block:
        yield block


def long_dump(src: Path, out: Path, frames: int) -> int:
    """Repeat the frames of ``src``'s grains.dump and pairs.dump into ``out`` up to ``frames`` frames (steps
    renumbered 1000 apart, so that each pair block meets its grain block); returns the grains per frame."""
    grains = list(_blocks(src / "grains.dump"))
    pairs = {int(b[1]): b for b in _blocks(src / "pairs.dump")}
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "grains.dump", "w") as fg, open(out / "pairs.dump", "w") as fp:
        for k in range(frames):
            b = grains[k % len(grains)]
            pb = pairs.get(int(b[1]))
            step = f"{1000 * (k + 1)}\n"
            fg.writelines([b[0], step] + b[2:])
            if pb is not None:
                fp.writelines([pb[0], step] + pb[2:])
    return int(grains[0][3])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="src", required=True, help="a deck folder after its LAMMPS run")
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--out", required=True)
    ap.add_argument("--pythonpath", default=None, help="PYTHONPATH of the measuring child (default: this one)")
    ap.add_argument("--reuse", action="store_true", help="keep an existing long dump in --out")
    ap.add_argument("--scene", default=None, help="the scene to measure with (default: the deck's scene.toml)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    src, out = Path(args.src), Path(args.out)
    if not (args.reuse and (out / "grains.dump").exists()):
        grains = long_dump(src, out, args.frames)
    else:
        with open(out / "grains.dump") as f:
            grains = int([f.readline() for _ in range(4)][3])
    env = dict(os.environ)
    if args.pythonpath:
        env["PYTHONPATH"] = args.pythonpath
    cmd = [sys.executable, "-m", "granrheo.cli", "measure", str(out / "grains.dump"), str(out / "pairs.dump"),
           "--scene", args.scene or str(src / "scene.toml"), "--out", str(out / "measured"), "--quiet"]
    for kv in args.sets:
        cmd += ["--set", kv]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = ru.ru_utime + ru.ru_stime
    size = (out / "grains.dump").stat().st_size + (out / "pairs.dump").stat().st_size
    res = {"frames": args.frames, "grains": grains, "dump_MB": round(size / 2**20, 1), "cpu_s": round(cpu, 2),
           "wall_s": round(wall, 2), "cpu_ms_per_frame": round(1e3 * cpu / args.frames, 2),
           "peak_rss_MB": round(ru.ru_maxrss / 1024, 1), "pythonpath": env.get("PYTHONPATH", ""),
           "scene": args.scene or str(src / "scene.toml"), "sets": args.sets,
           "load": os.getloadavg()[0]}
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
