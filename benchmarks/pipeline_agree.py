"""Do two pipeline (or sweep) folders measure the same material? Point by point and law by law, in joint sigmas.

    python benchmarks/pipeline_agree.py A B [--keys I,nu,mu_eff,Z,S,sigma_yy]

A and B are ``granrheo pipeline`` folders (their ``sweep/``) or sweep folders. For every sweep point both
have (``I=*/summary.json``) and every key, the difference ``(b - a) / sqrt(a_err^2 + b_err^2)``; for the
fitted laws (``LAW.json``: friction, dilatancy, the linear friction law), the same per parameter. The
last lines count the entries beyond 2 and 3 joint sigma and give the sum of squares against its number of
entries (its expectation for two measurements of one material with honest errors; the entries are
independent between points, not between the keys of one point, so the sum is a guide, not a test).
A change of numerics (time step, force loop) that leaves the material the same leaves these within chance.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

KEYS = ("I", "nu", "mu_eff", "Z", "S", "sigma_yy")
LAW_PARAMS = {"friction": ("mu_s", "mu_2", "I_0"), "dilatancy": ("nu_max", "a"),
              "friction_linear": ("mu_min", "b")}


def sweep_dir(folder: Path) -> Path:
    return folder / "sweep" if (folder / "sweep").is_dir() else folder


def points(folder: Path) -> dict[str, dict]:
    out = {}
    for p in sorted(sweep_dir(folder).glob("I=*/summary.json")):
        out[p.parent.name] = json.loads(p.read_text())
    return out


def sigma(a: float, ea: float, b: float, eb: float) -> float | None:
    e = math.hypot(ea or 0.0, eb or 0.0)
    return (b - a) / e if e > 0 else None


def row(label: str, k: str, a: dict, b: dict):
    """(label, key, a, a_err, b, b_err, joint sigma) of key ``k`` in two records with ``k`` and ``k_err``;
    None when either lacks it or both errors are zero."""
    va, vb, ea, eb = a.get(k), b.get(k), a.get(k + "_err"), b.get(k + "_err")
    if None in (va, vb, ea, eb):
        return None
    s = sigma(va, ea, vb, eb)
    return None if s is None else (label, k, va, ea, vb, eb, s)


def compare(fa: Path, fb: Path, keys=KEYS) -> list[tuple[str, str, float, float, float, float, float]]:
    """Rows (point or law, key, a, a_err, b, b_err, joint sigma)."""
    pa, pb = points(fa), points(fb)
    la, lb = (json.loads((sweep_dir(f) / "LAW.json").read_text()) for f in (fa, fb))
    pairs = [(name, pa[name], pb[name], keys)
             for name in sorted(set(pa) & set(pb), key=lambda s: float(s.split("=")[1]))]
    pairs += [(f"law.{block}", la[block], lb[block], params)
              for block, params in LAW_PARAMS.items() if block in la and block in lb]
    rows = (row(label, k, a, b) for label, a, b, ks in pairs for k in ks)
    return [r for r in rows if r is not None]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--keys", default=",".join(KEYS))
    args = ap.parse_args(argv)
    for f in (args.a, args.b):
        if not (sweep_dir(f) / "LAW.json").exists():
            print(f"pipeline_agree: {f}: no sweep/LAW.json (not a finished pipeline or fitted sweep folder)",
                  file=sys.stderr)
            return 2
    rows = compare(args.a, args.b, tuple(args.keys.split(",")))
    print("| point | key | A | B | joint sigma |")
    print("| --- | --- | --- | --- | --- |")
    for name, k, a, ea, b, eb, s in rows:
        print(f"| {name} | {k} | {a:.5g} ± {ea:.2g} | {b:.5g} ± {eb:.2g} | {s:+.2f} |")
    pts = [r for r in rows if not r[0].startswith("law.")]
    law = [r for r in rows if r[0].startswith("law.")]
    for label, rs in (("points", pts), ("laws", law)):
        if not rs:
            continue
        ss = sum(r[6] ** 2 for r in rs)
        print(f"agree {label}: entries={len(rs)} beyond_2sigma={sum(abs(r[6]) > 2 for r in rs)} "
              f"beyond_3sigma={sum(abs(r[6]) > 3 for r in rs)} sum_sq={ss:.1f} (expected {len(rs)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
