"""The momentum balance and the goodness of fit of finished sweeps (docs/accuracy.md, "Momentum balance at every point" and
"Goodness of fit with these errors").

    # the momentum balance of every point: central S and sigma_yy against the top wall, in joint sigmas
    python benchmarks/errors_closing.py balance --name paper SWEEPDIR
    # the fits' chi2/dof and model error, refitted by the code on PYTHONPATH with the points' errors
    python benchmarks/errors_closing.py fits --name paper SWEEPDIR

Both read only the point summaries (``SWEEPDIR/I=*/summary.json`` for the balance, as ``granrheo run``
wrote them; ``SWEEPDIR/sweep.json`` for the fits, what ``granrheo fit SWEEPDIR`` reads) and write their
table into docs/accuracy.md between the ``<!-- balance:NAME -->`` / ``<!-- fits:NAME -->`` markers
(``--no-doc``: print only).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from replica_table import DOC, fit_rows, write_doc


def _pm(v, e, digits: int = 4) -> str:
    if v is None or e is None or not (math.isfinite(v) and math.isfinite(e)):
        return "–"
    return f"{v:.{digits}f} ± {e:.{digits}f}"


def _target(s: dict) -> float:
    drive = (s.get("scene") or {}).get("drive") or {}
    return float(drive.get("I", math.nan))


def point_summaries(sweep_dir: str) -> list[tuple[str, dict]]:
    """(folder name, summary) of every finished plane-shear point of a sweep, by target I."""
    out = []
    for f in sorted(Path(sweep_dir).glob("*/summary.json")):
        s = json.loads(f.read_text())
        if isinstance(s.get("balance"), dict):
            out.append((f.parent.name, s))
    if not out:
        raise SystemExit(f"{sweep_dir}: no point summary with a momentum balance (*/summary.json)")
    return sorted(out, key=lambda p: _target(p[1]))


def balance_table(sweep_dir: str) -> str:
    """One row per point: the shear and normal balance (``summary.json`` ``balance``), steady and closes."""
    head = ["point", "measured I", "S centre", "S wall", "S gap / joint sigma", "sigma_yy centre", "P wall",
            "P gap / joint sigma", "closes", "steady"]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    worst, n_open = 0.0, 0
    points = point_summaries(sweep_dir)
    for name, s in points:
        b = s["balance"]
        sig = [b.get("S_gap_sigma"), b.get("P_gap_sigma")]
        worst = max([worst] + [abs(x) for x in sig if x is not None and math.isfinite(x)])
        n_open += not b.get("closes")
        lines.append("| " + " | ".join([
            name, f"{s['I']:.4g}", _pm(b.get("S_center"), b.get("S_center_err")),
            _pm(b.get("S_wall"), b.get("S_wall_err")), f"{b.get('S_gap', math.nan):+.4f} ({sig[0]:+.2f})",
            _pm(b.get("P_center"), b.get("P_center_err")), _pm(b.get("P_wall"), b.get("P_wall_err")),
            f"{b.get('P_gap', math.nan):+.4f} ({sig[1]:+.2f})", "yes" if b.get("closes") else "**no**",
            "yes" if s.get("steady") else "**no**"]) + " |")
    version = points[0][1].get("granrheo_version") or points[0][1].get("version") or "?"
    lines += ["", f"{len(points)} points; the balance closes at {len(points) - n_open} of them "
              f"(within {points[0][1]['balance'].get('sigmas', 3):g} joint sigma); the largest gap is "
              f"{worst:.2f} joint sigma. granrheo {version}."]
    return "\n".join(lines)


def fits_table(sweep_dir: str) -> str:
    """The fits of ``granrheo fit SWEEPDIR`` (steady points, the points' own errors): chi2/dof, p, model error."""
    from granrheo import __version__
    from granrheo.fit.calibrate import fit_sweep, load_sweep

    res = fit_sweep(load_sweep(sweep_dir))
    head = "| fit | points | chi2/dof | p | model error |\n| --- | --- | --- | --- | --- |"
    return "\n".join([head, *fit_rows(res.fits), "",
                      f"Fitted by granrheo {__version__} to the steady points (the linear laws to their dense range)."])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("balance", "fits"))
    ap.add_argument("sweep_dir")
    ap.add_argument("--name", required=True, help="marker name in docs/accuracy.md, e.g. paper")
    ap.add_argument("--no-doc", action="store_true", help="print only")
    a = ap.parse_args(argv)
    text = balance_table(a.sweep_dir) if a.what == "balance" else fits_table(a.sweep_dir)
    print(text)
    if not a.no_doc:
        write_doc(a.name, text, DOC, tag=a.what)


if __name__ == "__main__":
    main()
