"""``granrheo sweep SCENE.toml --I ... --out DIR``: a scene at several points, in parallel, resumable.

Library: :func:`granrheo.run_sweep` with the points of :func:`granrheo.sweep_points` (docs/sweep.md).
This module turns ``--I 0.01,0.02`` and ``--over KEY=v1,v2`` into those points.
"""

from __future__ import annotations

import sys

from . import add_run_options, scene_overrides


def add_parser(sub):
    p = sub.add_parser(
        "sweep", help="one scene at several inertial numbers (or any scene keys), in parallel",
        description="Run a scene at every point of the cartesian product of --I and the --over lists, one "
                    "run folder per point (DIR/I=0.01, DIR/material.mu=0.4,I=0.01, ...), and write "
                    "DIR/sweep.json (the finished points' summaries, in order of I), DIR/failures.json and "
                    "DIR/sweep_points.json. Rerunning the same command skips the finished points, continues "
                    "the interrupted ones from their checkpoints and retries the failed ones. Exit code 1 if "
                    "a point failed, 130 if interrupted (rerun to resume). With --replicas K every point runs as K "
                    "independent replicas whose combination is the point's summary.json.")
    p.add_argument("scene", help="scene file, e.g. dem/plane_shear.toml")
    p.add_argument("--I", dest="I", metavar="I1,I2,...", help="inertial numbers (sets drive.I), e.g. 0.01,0.02,0.05")
    p.add_argument("--over", action="append", default=[], metavar="KEY=v1,v2,...",
                   help="also sweep a scene key (dotted; repeatable), e.g. --over material.mu=0,0.4,0.8")
    add_run_options(p)
    p.add_argument("--target-error", dest="target_errors", metavar="E[,E2,...]",
                   help="average each point until the error of mu_eff is below E (without --strain: only as "
                        "long as that needs); one value for every point, or one per --I value, in its order")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the number of CPUs)")
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run the points on a dask.distributed scheduler, e.g. tcp://host:8786 "
                        "(pip install granrheo[dask]; DIR must be visible to the workers)")
    p.add_argument("--replicas", type=int, metavar="K",
                   help="run every point as K independent replicas (seeds run.seed + k, in DIR/<point>/replica-k, "
                        "all in the same pool); the point's summary.json is their combination")
    p.add_argument("--neighbour-start", action="store_true",
                   help="start each point from the steady state of a finished slower neighbour (same other "
                        "keys) instead of a preparation; results then depend on the order points finish in")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep folder")
    p.add_argument("--quiet", action="store_true", help="no progress display and no report line")
    p.set_defaults(func=run)
    return p


# --------------------------------------------------------------------------- parse
def split_list(text: str) -> list[str]:
    """Split ``a,b,[c,d],"e,f"`` at the top-level commas."""
    items, cur, depth, quote = [], [], 0, None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    items.append("".join(cur).strip())
    return items


def parse_I(text: str) -> list[float]:
    """``--I 0.01,0.02``: a list of numbers (one-line ConfigError otherwise)."""
    from ..config import ConfigError, parse_value

    items = split_list(text or "")
    if not any(items):
        raise ConfigError("--I: no values given, e.g. --I 0.01,0.02,0.05")
    out = []
    for it in items:
        if not it:
            raise ConfigError(f"--I {text!r}: empty value")
        v = parse_value(it)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"--I: {it!r} is not a number")
        out.append(float(v))
    return out


def parse_targets(text: str | None, I: list[float] | None) -> list[float] | None:
    """``--target-error E`` or ``E1,E2,...`` (one per ``--I`` value): the positive numbers."""
    from ..config import ConfigError, parse_value

    if text is None:
        return None
    out = []
    for it in split_list(text):
        v = parse_value(it) if it else None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ConfigError(f"--target-error: {it!r} is not a positive number")
        out.append(float(v))
    if len(out) > 1 and (I is None or len(out) != len(I)):
        raise ConfigError(f"--target-error: {len(out)} values, but --I has {len(I) if I else 0}: give one value "
                          "for every point, or one per --I value")
    return out


def with_targets(points: list[dict], targets: list[float], I: list[float]) -> list[dict]:
    """Each point with the target of its ``drive.I`` (the per-point key ``run.target_error``)."""
    of = dict(zip(I, targets))
    return [dict(p, **{"run.target_error": of[p["drive.I"]]}) for p in points]


def parse_over(item: str) -> tuple[str, list]:
    """``--over KEY=v1,v2``: the dotted key and its values (TOML syntax, as ``--set``)."""
    from ..config import ConfigError, parse_value

    if "=" not in item:
        raise ConfigError(f"--over {item!r}: expected KEY=v1,v2,..., e.g. --over material.mu=0,0.4")
    key, text = item.split("=", 1)
    key = key.strip()
    if not key or not all(key.split(".")):
        raise ConfigError(f"--over {item!r}: malformed key {key!r}")
    values = split_list(text)
    if not any(values):
        raise ConfigError(f"--over {key}: no values given")
    if not all(values):
        raise ConfigError(f"--over {key}={text}: empty value")
    return key, [parse_value(v) for v in values]


# --------------------------------------------------------------------------- call, report
def run(args) -> int:
    from ..sweep import SweepInterrupted, points_table, run_sweep, sweep_points

    I = parse_I(args.I) if args.I is not None else None
    points = sweep_points(I=I, over=[parse_over(item) for item in args.over])
    targets = parse_targets(args.target_errors, I)
    args.target_error = targets[0] if targets and len(targets) == 1 else None
    sets = scene_overrides(args)
    if targets and len(targets) > 1:
        points = with_targets(points, targets, I)
        if args.strain is None and not any(x.replace(" ", "").startswith("run.strain=") for x in args.sets):
            sets.append("run.strain=0")   # as scene_overrides does for one target: the target sets the length
    try:
        res = run_sweep(args.scene, points, args.out, workers=args.workers, dask=args.dask, quiet=args.quiet,
                        sets=sets, replicas=args.replicas, neighbour_start=args.neighbour_start)
    except SweepInterrupted as exc:
        _report_failures(exc.result)
        print(f"granrheo sweep: {exc}; rerun the same command to resume", file=sys.stderr)
        print(f"wrote {exc.result.out / 'sweep.json'}")
        return 130
    if not args.quiet:
        each = f" ({res.replicas} replicas each)" if res.replicas is not None else ""
        parts = [f"{len(res.summaries)}/{len(res.points)} points finished{each}"]
        if res.skipped:
            noun = "replicas " if res.replicas is not None else ""
            parts.append(f"{len(res.skipped)} {noun}already done")
        if res.resumed:
            parts.append(f"{len(res.resumed)} resumed from checkpoints ({', '.join(res.resumed)})")
        if res.neighbour_started:
            parts.append(f"{len(res.neighbour_started)} started from a neighbour ("
                         + ", ".join(f"{k} from {v}" for k, v in res.neighbour_started.items()) + ")")
        if res.handed_over:
            parts.append(f"{len(res.handed_over)} given an idle core ({', '.join(res.handed_over)})")
        parts.append(f"{len(res.failures)} failed")
        print("sweep: " + ", ".join(parts))
    _report_failures(res)
    if not args.quiet and res.summaries:
        print("\n".join(points_table(res.summaries)))
    for summary in res.summaries:
        note = _balance_warning(summary)
        if note:
            print(f"warning: point {summary['run_dir']}: {note}", file=sys.stderr)
    if res.replicas is not None:
        from ..replicas import warnings

        for summary in res.summaries:
            for line in warnings(summary):
                print(f"warning: point {summary['run_dir']}: {line}", file=sys.stderr)
    print(f"wrote {res.out / 'sweep.json'}")
    return 1 if res.failures else 0


def _balance_warning(summary: dict) -> str:
    """The summary's warning when its momentum balance does not close ('' otherwise)."""
    from ..dem.summary import balance_note

    bal = summary.get("balance")
    return balance_note(bal) if isinstance(bal, dict) and "closes" in bal else ""


def _report_failures(res):
    for f in res.failures:
        err = res.out / f["folder"] / "error.txt"
        see = f" (traceback in {err})" if err.exists() else ""
        print(f"granrheo sweep: point {f['folder']} failed: {f['reason']}{see}", file=sys.stderr)
