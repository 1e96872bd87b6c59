"""Between-run spread against the reported single-run error, per quantity (docs/accuracy.md, "Independent runs").

Independent runs of one scene (different seeds: the replica folders of ``granrheo run SCENE --replicas K``)
are re-summarized from their checkpoints (every sample is kept there), with the estimator of the code on
``PYTHONPATH`` ("after") and optionally with that of another source tree ("before", e.g. the main checkout),
so that both columns come from the same samples. The ratio ``sd / mean error`` is 1 for honest error bars,
within ``1 / sqrt(2 (K - 1))`` (the relative uncertainty of a standard deviation of K runs).

    # the runs (10 strain each; docs/accuracy.md gives the seeds)
    granrheo run dem/plane_shear.toml --replicas 8 --set drive.I=0.1 --set run.strain=10 --out RUNS/I0.1
    # the tables, written into docs/accuracy.md between the <!-- replicas:NAME --> markers
    python benchmarks/replica_table.py table --name I0.1 --before /path/to/old/src RUNS/I0.1/replica-*

``summarize DIR... --json OUT`` (what ``table`` runs in a subprocess per source tree) writes the values,
errors and reliability flags of every run. A checkpoint of an older system layout is read for its
samples and scene only (all that the summary needs).

``fits SWEEPDIR`` (docs/fitting.md, "Goodness of fit") fits the laws to a finished sweep twice, with the
point errors of its sweep.json ("before", the code that ran it) and with those of the point summaries
recomputed from the checkpoints by the code on ``PYTHONPATH``, and prints chi2/dof and p of every fit.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

KEYS = ("I", "gamma_dot", "nu", "mu_eff", "P", "S", "sigma_xx", "sigma_yy", "sigma_xx_over_sigma_yy", "Z",
        "Z_sliding", "M", "dv_over_gamma_dot_d", "dw_over_gamma_dot", "omega_over_gamma_dot", "dE_over_E",
        "E_kin_per_grain", "kinetic_pressure_fraction", "kinetic_shear_fraction", "P_wall", "mu_wall", "H_mean",
        "f_T", "mu_eff_normal_part", "mu_eff_tangential_part")
DOC = Path(__file__).resolve().parent.parent / "docs" / "accuracy.md"


def _load(folder: Path):
    """A finished run as ``granrheo.dem.summary`` reads it (samples and scene only for older layouts)."""
    from types import SimpleNamespace

    from granrheo.dem.scene import scene_from_dict
    from granrheo.dem.simulation import Samples, Simulation

    try:
        return Simulation.resume(folder)
    except Exception:  # noqa: BLE001 - another layout of the system arrays: read the samples
        pass
    with np.load(folder / "checkpoint.npz", allow_pickle=False) as z:
        d = {k: z[k] for k in z.files if not k.startswith("sys_")}
    meta = json.loads(str(d["meta"]))
    scene = scene_from_dict(meta["scene"], source=str(folder))
    state = SimpleNamespace(**meta["state"])
    return SimpleNamespace(scene=scene, samples=Samples.from_arrays({k[4:]: v for k, v in d.items()
                                                                     if k.startswith("smp_")}),
                           bins=state.bins, n=scene.geometry.n, state=state, H=meta["state"]["prep_last_H"],
                           out=folder)


def summarize(folders: list[str], out: str) -> None:
    from granrheo import __version__
    from granrheo.dem.summary import central_averages

    runs = []
    for f in folders:
        s = central_averages(_load(Path(f)))
        runs.append({"folder": str(f), "seed": None,
                     **{k: [s.get(k), s.get(k + "_err"), k not in s.get("errors_unreliable", [])] for k in KEYS},
                     "time_err": {k: s[k + "_time_err"] for k in KEYS if k + "_time_err" in s}})
        try:
            runs[-1]["seed"] = json.loads((Path(f) / "summary.json").read_text())["seed"]
        except (OSError, KeyError, ValueError):
            pass
    Path(out).write_text(json.dumps({"version": __version__, "runs": runs}, indent=1))


def _run_summarize(src: str | None, folders: list[str], out: Path) -> dict:
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src
    subprocess.run([sys.executable, __file__, "summarize", "--json", str(out), *folders], check=True, env=env)
    return json.loads(out.read_text())


def p_honest(ratio: float, K: int) -> float:
    """The two-sided probability that K runs with honest errors give a ratio sd / error at least this far
    from 1: ``(K - 1) ratio^2`` follows chi2 with K - 1 degrees of freedom (the mean error taken exact)."""
    from scipy.stats import chi2

    q = (K - 1) * ratio * ratio
    return float(min(1.0, 2.0 * min(chi2.cdf(q, K - 1), chi2.sf(q, K - 1))))


#: a ratio with p (honest) below this is called beyond chance (0.25 of 25 quantities expected for honest errors)
P_BEYOND = 0.01


def seed_ranges(seeds: list[int]) -> str:
    """``1-8, 11, 13-14``: sorted seeds with runs of consecutive ones joined."""
    parts, start = [], None
    for i, s in enumerate(seeds):
        if start is None:
            start = s
        if i + 1 == len(seeds) or seeds[i + 1] != s + 1:
            parts.append(str(start) if s == start else f"{start}-{s}")
            start = None
    return ", ".join(parts)


def inside_fraction(K: int, lo: float = 0.7, hi: float = 1.4) -> float:
    """The fraction of honest error bars whose ratio over K runs lands inside ``[lo, hi]``."""
    from scipy.stats import chi2

    return float(chi2.cdf((K - 1) * hi * hi, K - 1) - chi2.cdf((K - 1) * lo * lo, K - 1))


def ratio(runs: list[dict], key: str) -> float:
    """Between-run sd (ddof 1) of ``key`` over the mean reported error of ``runs``."""
    return float(np.std([r[key][0] for r in runs], ddof=1) / np.mean([r[key][1] for r in runs]))


def table(after: dict, before: dict | None, before_label: str = "before", first: int | None = None) -> str:
    """The markdown table of ``sd / error`` per quantity; ``first`` adds the ratio (and its p) of the
    ``first`` runs of lowest seed, the same estimator on a subset, to show what more runs decide."""
    runs = after["runs"]
    K = len(runs)
    if first is not None and not 2 <= first < K:
        raise SystemExit(f"--first {first}: must be at least 2 and below the {K} runs")
    sub = sorted(runs, key=lambda r: (r["seed"] is None, r["seed"]))[:first] if first else None
    head = ["quantity", "mean", "between-run sd"]
    if before:
        head += [f"mean error, {before_label}", f"sd / error, {before_label}"]
    head += ["mean error", f"sd / error, {K} runs" if sub else "sd / error", "p (honest)"]
    if sub:
        head += [f"sd / error, {first} runs", f"p, {first} runs"]
    head += ["flagged unreliable"]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    inside = total = sub_inside = 0
    time_only, beyond = [], []
    for k in KEYS:
        vals = [r[k][0] for r in runs]
        if any(v is None or not math.isfinite(v) for v in vals):
            continue
        sd = float(np.std(vals, ddof=1))
        row = [k, f"{np.mean(vals):.4g}", f"{sd:.3g}"]
        if before:
            eb = float(np.mean([r[k][1] for r in before["runs"]]))
            row += [f"{eb:.3g}", f"{sd / eb:.2f}"]
        ea = float(np.mean([r[k][1] for r in runs]))
        ok = 0.7 <= sd / ea <= 1.4
        inside, total = inside + ok, total + 1
        p = p_honest(sd / ea, K)
        if p < P_BEYOND:
            beyond.append(f"{k} ({sd / ea:.2f})")
        row += [f"{ea:.3g}", f"{sd / ea:.2f}" if ok else f"**{sd / ea:.2f}**", f"{p:.2g}"]
        if sub:
            rs = ratio(sub, k)
            sub_inside += 0.7 <= rs <= 1.4
            row += [f"{rs:.2f}" if 0.7 <= rs <= 1.4 else f"**{rs:.2f}**", f"{p_honest(rs, first):.2g}"]
        row.append(f"{sum(not r[k][2] for r in runs)}/{K}")
        lines.append("| " + " | ".join(row) + " |")
        te = [r.get("time_err", {}).get(k) for r in runs]
        if all(e is not None for e in te):
            time_only.append(f"{k} {sd / float(np.mean(te)):.2f}")
    seeds = sorted(r["seed"] for r in runs if r["seed"] is not None)
    lines.append("")
    lines.append(f"{K} runs (seeds {seed_ranges(seeds)}); the sd of {K} runs is uncertain by "
                 f"1/sqrt(2 x {K - 1}) = {1 / math.sqrt(2 * (K - 1)):.0%}; bold: outside 0.7-1.4; "
                 f"inside: {inside} of {total} (honest errors land inside with probability "
                 f"{inside_fraction(K):.0%} for {K} runs: {inside_fraction(K) * total:.0f} of {total} expected). "
                 + (f"The {first} runs of lowest seed: inside {sub_inside} of {total} ({inside_fraction(first):.0%}: "
                    f"{inside_fraction(first) * total:.0f} expected). " if sub else "")
                 + "p (honest): the two-sided probability of a ratio this far from 1 for honest errors; "
                 f"beyond chance (p < {P_BEYOND}, {P_BEYOND * total:.2g} of {total} expected): "
                 f"{', '.join(beyond) if beyond else 'none'}. "
                 + (f"sd / time-average error alone (the error without the preparation spread, `X_time_err`): "
                    f"{', '.join(time_only)}. " if time_only else "")
                 + f"granrheo {after['version']}.")
    return "\n".join(lines)


def write_doc(name: str, text: str, doc: Path = DOC, tag: str = "replicas") -> None:
    """Put ``text`` between the ``<!-- TAG:NAME -->`` markers of ``doc`` (appended when it has none)."""
    src = doc.read_text()
    a, b = f"<!-- {tag}:{name} -->", f"<!-- /{tag}:{name} -->"
    block = f"{a}\n{text}\n{b}"
    if a in src:
        src = re.sub(re.escape(a) + r".*?" + re.escape(b), lambda _: block, src, flags=re.S)
    else:
        src = src.rstrip("\n") + "\n\n" + block + "\n"
    doc.write_text(src)


def refit(sweep_dir: str) -> str:
    """The chi2/dof table of ``fits`` (markdown)."""
    from granrheo.dem.summary import summarize as summarize_run
    from granrheo.fit.calibrate import fit_sweep, load_sweep

    old = load_sweep(sweep_dir)
    new = []
    for p in old:
        q = dict(p)
        if not p.get("failed") and p.get("run_dir"):
            folder = Path(p["run_dir"])
            folder = folder if folder.is_absolute() and folder.exists() else Path(sweep_dir) / folder.name
            fresh = summarize_run(_load(folder))
            q.update({k: v for k, v in fresh.items() if k not in ("scene", "run_dir", "wall_time_s")})
        new.append(q)
    res = {"before": fit_sweep(old), "after": fit_sweep(new)}
    lines = ["| fit | points | chi2/dof, before | p, before | chi2/dof | p | model error |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    return "\n".join(lines + fit_rows(res["after"].fits, res["before"].fits))


def fit_rows(fits: dict, before: dict | None = None) -> list[str]:
    """Markdown rows ``fit | points | [chi2/dof, p before |] chi2/dof | p | model error`` of ParamFits."""
    rows = []
    for name, f in fits.items():
        b = before.get(name) if before is not None else None
        cells = [name, str(f.n)]
        if before is not None:
            cells += [f"{b.reduced_chi2:.2f}", f"{b.p_value:.2g}"] if b is not None else ["", ""]
        unit = " (relative)" if f.form == "power_law" and f.model_error > 0 else ""
        cells += [f"{f.reduced_chi2:.2f}", f"{f.p_value:.2g}", f"{f.model_error:.3g}{unit}"]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("summarize")
    s.add_argument("--json", required=True)
    s.add_argument("folders", nargs="+")
    t = sub.add_parser("table")
    t.add_argument("--name", required=True, help="marker name in docs/accuracy.md, e.g. I0.1")
    t.add_argument("--before", help="source tree (PYTHONPATH) of the estimator to compare with")
    t.add_argument("--before-label", default="before", help="column label of the --before estimator")
    t.add_argument("--cache", default="runs/replica_table", help="folder of the per-run JSON")
    t.add_argument("--no-doc", action="store_true", help="print only")
    t.add_argument("--first", type=int, help="add the ratio over the FIRST runs of lowest seed")
    t.add_argument("folders", nargs="+")
    fp = sub.add_parser("fits")
    fp.add_argument("sweep_dir")
    a = ap.parse_args(argv)
    if a.cmd == "fits":
        print(refit(a.sweep_dir))
        return
    if a.cmd == "summarize":
        summarize(a.folders, a.json)
        return
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    after = _run_summarize(os.environ.get("PYTHONPATH"), a.folders, cache / f"{a.name}_after.json")
    before = _run_summarize(a.before, a.folders, cache / f"{a.name}_before.json") if a.before else None
    text = table(after, before, a.before_label, a.first)
    print(text)
    if not a.no_doc:
        write_doc(a.name, text)


if __name__ == "__main__":
    main()
