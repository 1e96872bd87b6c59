"""Where a pipeline's DEM time goes: per sweep point and flow, the steps of the preparation, the transient
and the averaging, in particle-steps (independent of the machine's load), and the stage times.

    python benchmarks/pipeline_cost.py OUT [BASELINE_OUT]

OUT is a ``granrheo pipeline`` folder; with BASELINE_OUT each run's particle-steps are also given as a
ratio to the baseline's. The phases are counted from timeseries.npz (``phase`` 0, 1, 2 per sample; the
time spent in each phase over ``dt``); a run started from a neighbour has no preparation samples. ``start``:
the neighbour a sweep point started from, ``law`` for a gravity flow started from the reference law's
profile (``run.gravity_start``), else ``prepared``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def run_cost(folder: Path) -> dict | None:
    """Steps per phase and particle-steps of one run folder (None without a summary)."""
    if not (folder / "summary.json").exists():
        return None
    s = json.loads((folder / "summary.json").read_text())
    with np.load(folder / "timeseries.npz") as z:
        t, ph = z["t"], z["phase"]
    t0 = float(t[0]) - (float(t[1]) - float(t[0]) if t.size > 1 else 0.0)
    ends = {k: float(t[ph == k].max()) if (ph == k).any() else None for k in (0, 1, 2)}
    prev, steps = t0, {}
    for k, name in ((0, "prepare"), (1, "transient"), (2, "average")):
        if ends[k] is None:
            steps[name] = 0
            continue
        steps[name] = int(round((ends[k] - prev) / s["dt"]))
        prev = ends[k]
    start = (s.get("start") or {}).get("from")
    how = Path(start).name if start else (s.get("gravity_start") or {}).get("from", "prepared")
    return {"steps": s["steps"], "particle_steps": s["steps"] * s["n"], "wall_time_s": s["wall_time_s"],
            "transient_windows": s.get("strain_transient"), "start": how,
            **steps}


def table(out: Path, base: Path | None = None) -> list[str]:
    rows = []
    for sub in ("sweep", "flows"):
        for folder in sorted((out / sub).glob("*")):
            c = run_cost(folder)
            if c is None:
                continue
            ratio = ""
            if base is not None:
                b = run_cost(base / sub / folder.name)
                ratio = f"{c['particle_steps'] / b['particle_steps']:.2f}" if b else ""
            rows.append((f"{sub}/{folder.name}", c, ratio))
    total = sum(c["particle_steps"] for _, c, _ in rows)
    lines = [f"{'run':28s} {'start':10s} {'prepare':>9s} {'transient':>10s} {'average':>9s} {'steps':>9s} "
             f"{'p-steps':>9s} {'vs base':>7s} {'wall s':>7s}"]
    for name, c, ratio in rows:
        lines.append(f"{name:28s} {c['start']:10s} {c['prepare']:9d} {c['transient']:10d} {c['average']:9d} "
                     f"{c['steps']:9d} {c['particle_steps']:9.3g} {ratio:>7s} {c['wall_time_s']:7.1f}")
    lines.append(f"total particle-steps {total:.3g}")
    pj = out / "pipeline.json"
    if pj.exists():
        times = json.loads(pj.read_text())["times_s"]
        lines.append("times_s " + ", ".join(f"{k} {v:.1f}" for k, v in times.items()))
    return lines


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    print("\n".join(table(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) == 3 else None)))
