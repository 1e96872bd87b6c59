"""Sweeps: one scene at several points (inertial numbers, or any scene keys), in parallel, resumable.

``run_sweep(scene, points, out)`` runs the scene once per point, each in its
own folder ``out/<point name>`` (a normal run folder, see CONTRACT.md), and
writes

* ``out/sweep_points.json``: the points, their folders and their full scenes
  (written before any run starts);
* ``out/sweep.json``: the list of the finished points' ``summary.json``
  objects plus ``run_dir`` (the point's folder), in order of ``drive.I`` then of the other swept keys;
* ``out/sweep_regime.json``: where the flow becomes intermittent, for each set of points that differ
  only in I (:func:`flow_regime`; ``.regimes``);
* ``out/failures.json``: ``[{"point", "folder", "reason"}]`` of the points
  that failed in this call (``[]`` if none).

Every point's scene is validated before anything runs. Rerunning the same
sweep skips the points whose folder holds a ``summary.json`` of the same
scene, continues the interrupted ones from their ``checkpoint.npz``
(bit-identically: ``Simulation.resume``) and retries the failed ones; a
folder holding a run of a different scene is a one-line ConfigError.

With ``replicas=K`` every point runs as K independent replicas (seeds
``run.seed + k`` in ``out/<point>/replica-k``; the tasks of all points share
the pool, costliest first) and the point's ``summary.json`` is their
combination (:mod:`granrheo.replicas`); resume and failures then work replica
by replica. :func:`run_replicated_scene` is the same for one scene
(``granrheo run --replicas K``).

Points run in worker processes (``concurrent.futures.ProcessPoolExecutor``,
"spawn" context) or on a dask cluster (``dask=ADDRESS``, optional extra).
SIGINT / SIGTERM stop the sweep cleanly: the running points write a
checkpoint, ``sweep.json`` lists what is finished, and
:class:`SweepInterrupted` is raised. Workers stop by themselves (after a
checkpoint) when the sweep process dies, so a killed sweep leaves no orphans
and loses at most ``run.checkpoint_every_s`` of work per running point.

See docs/sweep.md.
"""

from __future__ import annotations

import copy
import errno
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from .config import ConfigError, apply_overrides, first_difference, from_table, load_json, load_toml
from .io import write_json

#: summary keys that measure the machine, not the physics (they differ between identical runs)
TIMING_KEYS = ("wall_time_s", "particle_steps_per_s")

#: scene keys that may differ between a finished point and the rerun (no effect on the results)
_IGNORED_FINISHED = (("run", "checkpoint_every_s"),)
#: scene keys that Simulation.resume lets differ from the checkpoint (the length of the averaging)
_IGNORED_RESUME = (("run", "strain"), ("run", "target_error"), ("run", "max_strain"),
                   ("run", "checkpoint_every_s"))

#: how many times a point may be caught in a broken worker pool before it counts as failed
_MAX_LOST = 3

#: point keys that set how long a point averages, not which point it is: not in its folder name nor in
#: the order of sweep.json (``{"drive.I": 0.01, "run.target_error": 0.005}`` runs in ``I=0.01``), and a
#: rerun with another value extends the finished point from its checkpoint
PER_POINT = ("run.target_error",)

#: the cost model of a point (``point_cost``): the preparation lasts about 60 time units (loose packing,
#: reference cell: 60.0 at I = 0.1, 0.2, 0.3), the transient at least 4 units of strain (4 windows;
#: measured 4 at I = 0.1 and 7-16 at I = 0.2-0.3), and the central shear rate is about 0.8 of the target's
#: (the wall slip: 0.79-0.85 at I = 0.1-0.3); with a target error and no strain the averaged strain is
#: (TARGET_C / E)^2 (mu_eff_err = 0.0036 after 10 strain on the reference cell at I = 0.1)
T_PREPARE, MIN_TRANSIENT, SLIP, TARGET_C = 60.0, 4.0, 0.8, 0.0036 * 10 ** 0.5
#: the transient of a gravity flow lasts at least 16 windows (its flow-rate test compares the last 8 with
#: the 8 before); the estimate takes what the quick preset's flows took from their preparation (granrheo
#: 0.1.0, 2026-12-17, seeds 1-3, docs/calibration.md section 3): shear with gravity 22 windows, the
#: inclined plane 31-35, the vertical chute 41 (it slides down as a plug, then decelerates)
MIN_TRANSIENT_GRAVITY = 16.0
TRANSIENT_GRAVITY = {"shear": 22.0, "base": 33.0, "chute": 41.0}

#: the fewest flowing grains for which a sweep hands an idle worker's core to its last running point
#: (run.threads = 2 from a checkpoint on): two threads are 0.88x one at n = 1000 and 1.59x at n = 5000
#: (docs/dem.md; the threaded kernel's start-up costs more than half of a 30 us step below n ~ 3000)
HANDOVER_MIN_N = 3000


class SweepInterrupted(RuntimeError):
    """SIGINT / SIGTERM stopped the sweep; ``.result`` holds what was finished (sweep.json is written)."""

    def __init__(self, message: str, result: "SweepResult"):
        super().__init__(message)
        self.result = result


# --------------------------------------------------------------------------- points
def sweep_points(I=None, over=None) -> list[dict]:
    """The cartesian product of the ``over`` lists and of ``I`` (which sets ``drive.I``).

    ``over`` is a dict ``{dotted key: [values]}`` or a list of ``(key, values)``
    pairs. Each point is a dict ``{dotted key: value}`` with the ``over`` keys
    in the given order and ``drive.I`` last; the last key varies fastest::

        sweep_points(I=[0.01, 0.1], over={"material.mu": [0, 0.4]})
        -> [{"material.mu": 0, "drive.I": 0.01}, {"material.mu": 0, "drive.I": 0.1},
            {"material.mu": 0.4, "drive.I": 0.01}, {"material.mu": 0.4, "drive.I": 0.1}]
    """
    pairs = list((over or {}).items()) if isinstance(over, dict) else list(over or [])
    if I is not None:
        if isinstance(I, (int, float)):
            I = [I]
        pairs.append(("drive.I", list(I)))
    seen = set()
    for key, values in pairs:
        if key in seen:
            raise ConfigError(f"{key} is swept twice (given in --I and --over, or twice in --over)")
        seen.add(key)
        if not list(values):
            raise ConfigError(f"{'--I' if key == 'drive.I' else '--over ' + key}: no values given")
    if not pairs:
        raise ConfigError("nothing to sweep: give --I values or --over KEY=v1,v2,...")
    keys = [k for k, _ in pairs]
    return [dict(zip(keys, combo)) for combo in itertools.product(*(list(v) for _, v in pairs))]


# --------------------------------------------------------------------------- plan
@dataclass
class Point:
    values: dict            # dotted key -> value as given
    canon: dict             # dotted key -> value in the validated scene
    name: str               # folder name, e.g. "material.mu=0.4,I=0.01"
    folder: Path
    scene: object           # granrheo.dem.scene.Scene
    status: str = "new"     # new | resume | done
    summary: dict | None = None
    replica: int | None = None                     # k of a replica (seed run.seed + k), else None
    replicas: list = field(default_factory=list)   # the replica Points of a replicated point
    threads: int = 0        # > 0: the next submission resumes it with this many threads (handover)
    extra: bool = False     # a run sharing the pool, not a point of the sweep (``run_sweep(extra=...)``)
    donor: Path | None = None  # the finished neighbour it starts from (``run_sweep(neighbour_start=True)``)

    @property
    def scene_dict(self) -> dict:
        return self.scene.to_dict()

    @property
    def I(self) -> float:
        return float(self.scene.drive.I)


def _short(key: str) -> str:
    return "I" if key == "drive.I" else key


def _fmt(v) -> str:
    if isinstance(v, bool):
        s = "true" if v else "false"
    elif isinstance(v, float):
        s = repr(v)
    elif isinstance(v, (list, tuple)):
        s = "[" + ";".join(_fmt(x) for x in v) + "]"
    else:
        s = str(v)
    return "".join(c if c.isalnum() or c in "._+-[];" else "_" for c in s)


def point_name(canon: dict) -> str:
    """The folder name of a point: ``key=value`` for every swept key, joined by commas."""
    return ",".join(f"{_short(k)}={_fmt(v)}" for k, v in canon.items())


def _lookup(table: dict, key: str):
    node = table
    for p in key.split("."):
        node = node.get(p) if isinstance(node, dict) else None
    return node


def _set_value(table: dict, key: str, value):
    parts = key.split(".")
    node = table
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"--over {key}: {p} is a value, not a table")
        node = nxt
    node[parts[-1]] = value


def _without(d: dict, ignored) -> dict:
    """The scene table ``d`` for a comparison (``dem.scene.comparable``), without its name and the
    ``ignored`` (section, key) pairs."""
    from .dem.scene import comparable

    d = comparable(d)
    d.pop("name", None)
    for sec, key in ignored:
        if isinstance(d.get(sec), dict):
            d[sec].pop(key, None)
    return d


def _set_keys(sets) -> list[str]:
    return [s.split("=", 1)[0].strip() for s in sets if "=" in s]


def _base_table(scene) -> tuple[dict, str, str | None]:
    if isinstance(scene, (str, Path)):
        path = Path(scene)
        table = load_toml(path)
        table.setdefault("name", path.stem)
        return table, str(path), str(path.resolve())
    if isinstance(scene, dict):
        return copy.deepcopy(scene), "scene", None
    if hasattr(scene, "to_dict"):
        return scene.to_dict(), "scene", None
    raise TypeError("scene must be a path, a parsed scene table (dict) or a Scene")


def plan_sweep(scene, points: list[dict], out, sets=(), replicas: int | None = None) -> list[Point]:
    """Validate every point's scene and look at its folder; nothing is run or written.

    With ``replicas=K`` each point gets K replica Points (``.replicas``, in
    ``folder/replica-k`` with seed ``run.seed + k``). Raises a one-line
    ConfigError for a bad key or value (naming it), for two points with the
    same folder, and for a folder that holds a run of another scene (or a
    single run where replicas are asked for, and the other way round).
    """
    from .dem.scene import Scene

    out = Path(out)
    if not points:
        raise ConfigError("nothing to sweep: no points")
    base, source, _ = _base_table(scene)
    sets = list(sets or ())
    swept = list(points[0])
    for p in points:
        if list(p) != swept:
            raise ConfigError("every point must set the same keys")
    clash = sorted(set(_set_keys(sets)) & set(swept))
    if clash:
        raise ConfigError(f"{clash[0]} is both swept and set with --set (or --strain / --seed); give it once")
    _check_replicas(replicas)
    if replicas is not None and "run.seed" in swept:
        raise ConfigError("run.seed is swept and --replicas sets the seeds (run.seed + k); give one of them")
    table0 = apply_overrides(base, sets)
    plan, names = [], {}
    for values in points:
        table = copy.deepcopy(table0)
        for k, v in values.items():
            _set_value(table, k, v)
        label = ",".join(f"{_short(k)}={v!r}" for k, v in values.items())
        sc = from_table(Scene, table, source=f"{source} (point {label})")
        d = sc.to_dict()
        canon = {k: _lookup(d, k) for k in values}
        name = point_name({k: v for k, v in canon.items() if k not in PER_POINT})
        if name in names:
            raise ConfigError(f"two points have the same values ({name}); list each value once")
        names[name] = True
        plan.append(Point(dict(values), canon, name, out / name, sc))
    for p in plan:
        if replicas is None:
            _inspect_folder(p)
        else:
            _plan_replicas(p, replicas, out)
    return plan


def _check_replicas(replicas):
    if replicas is not None and (isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 1):
        raise ConfigError(f"--replicas {replicas!r}: must be a whole number of at least 1")


def _plan_replicas(p: Point, K: int, root: Path):
    """The K replica Points of ``p`` (seeds ``run.seed + k``), their folders inspected."""
    from .dem.scene import scene_from_dict
    from .replicas import replica_dir

    summary_path = p.folder / "summary.json"
    if summary_path.exists():
        s = load_json(summary_path)
        if not isinstance(s, dict) or "replicas" not in s:
            raise ConfigError(f"{p.folder} holds a single run, not replicas; use another --out or delete "
                              "its summary.json")
    elif (p.folder / "checkpoint.npz").exists():
        raise ConfigError(f"{p.folder} holds an unfinished single run, not replicas; use another --out or "
                          "finish it without --replicas")
    base = p.scene_dict
    p.replicas = []
    for k in range(K):
        table = copy.deepcopy(base)
        table["run"]["seed"] = int(base["run"]["seed"]) + k
        folder = p.folder / replica_dir(k)
        r = Point(dict(p.values), dict(p.canon), folder.relative_to(root).as_posix(), folder,
                  scene_from_dict(table, source=str(folder)), replica=k)
        _inspect_folder(r)
        p.replicas.append(r)


def _inspect_folder(p: Point):
    summary_path = p.folder / "summary.json"
    ckpt = p.folder / "checkpoint.npz"
    if summary_path.exists():
        s = load_json(summary_path)
        if not isinstance(s, dict) or not isinstance(s.get("scene"), dict):
            raise ConfigError(f"{summary_path}: not a granrheo run summary (no scene); use another --out")
        if "replicas" in s:
            raise ConfigError(f"{p.folder} holds {s['replicas']} replicas of the point; rerun with --replicas "
                              f"{s['replicas']} or use another --out")
        diff = first_difference(_without(s["scene"], _IGNORED_FINISHED), _without(p.scene_dict, _IGNORED_FINISHED))
        if diff and ckpt.exists() and _only_averaging_differs(s["scene"], p.scene_dict):
            p.status = "resume"   # another run.strain / run.target_error: continued from its checkpoint
            return
        if diff:
            key, old, new = diff
            raise ConfigError(f"{p.folder} holds a finished run of a different scene (first difference: {key} = "
                              f"{old!r} there, {new!r} now); use another --out or delete that folder")
        p.status, p.summary = "done", s
    elif (p.folder / "replica-0").is_dir():
        raise ConfigError(f"{p.folder} holds replicas of the point (replica-0, ...); rerun with --replicas or use "
                          "another --out")
    elif ckpt.exists():
        saved = _checkpoint_scene(ckpt)
        if saved is not None:
            diff = first_difference(_without(saved, _IGNORED_RESUME), _without(p.scene_dict, _IGNORED_RESUME))
            if diff:
                key, old, new = diff
                raise ConfigError(f"{p.folder} holds an unfinished run of a different scene (first difference: "
                                  f"{key} = {old!r} there, {new!r} now); delete that folder to start the point "
                                  "again, or use another --out")
        p.status = "resume"   # an unreadable checkpoint is reported by the worker, as a failure of the point
    else:
        p.status = "new"


def _only_averaging_differs(a: dict, b: dict) -> bool:
    """Whether two scenes differ at most in the length of the averaging (what Simulation.resume lets
    differ: run.strain, run.target_error, run.max_strain)."""
    return first_difference(_without(a, _IGNORED_RESUME), _without(b, _IGNORED_RESUME)) is None


def _checkpoint_scene(path: Path) -> dict | None:
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["meta"]))["scene"]
    except Exception:
        return None


def point_cost(scene) -> float:
    """The estimated particle-steps of a run of ``scene`` (the order in which a sweep starts its points).

    ``n (T_PREPARE + strain / (SLIP gamma_dot)) / dt``: the preparation, then the transient (at least
    ``MIN_TRANSIENT`` or ``run.transient_strain``) and the averaged strain (``run.strain``, or with a
    target error and no strain ``(TARGET_C / E)^2`` within ``[MIN_TARGET_SAMPLES / run.samples_per_strain,
    run.max_strain]``) at the central shear rate, about ``SLIP`` of ``drive.I sqrt(P/m)`` (``drive.V / H``
    with ``H ~ n / L``; ``sqrt(g / h)`` with ``h ~ n / L`` for gravity flows without a moving wall, whose
    transient lasts ``TRANSIENT_GRAVITY`` windows; the Lees-Edwards cell imposes its rate exactly).
    On the reference cell (n = 1000) this gives 4.27e5, 2.68e5 and 2.15e5 steps at I = 0.1, 0.2, 0.3
    (measured, seed 1-2: 4.21e5, 2.95e5, 2.57e5-3.10e5; the transient is longer at high I) and 3.19e7 at
    I = 1e-3 (measured 3.15e7 in the paper preset, 2026-12-17); for the quick preset's gravity flows 2.4e8, 2.5e8 and 4.8e8
    particle-steps (inclined plane, shear with gravity, vertical chute; measured 1.97e8, 2.08e8, 5.16e8),
    for the paper preset's 6.7e8, 4.2e8 and 1.29e9 (measured 6.7e8, 5.1e8, 1.32e9).
    The cost per particle-step (contacts, threads) is taken equal for all points: the estimate orders the
    points, it does not time them.
    """
    from .dem.simulation import MIN_TARGET_SAMPLES

    d, r = scene.drive, scene.run
    if d.I > 0:
        rate = d.I * math.sqrt(d.P)
    elif d.V > 0:
        rate = d.V / max(scene.n_flowing / scene.geometry.L, 1.0)
    else:
        rate = math.sqrt(max(scene.geometry.gravity, 1e-12) / max(scene.n_flowing / scene.geometry.L, 1.0))
    if not scene.lees_edwards and (d.I > 0 or d.V > 0):
        rate *= SLIP
    averaged = r.strain
    if r.target_error > 0 and r.strain <= 0:
        averaged = min(max((TARGET_C / r.target_error) ** 2, MIN_TARGET_SAMPLES / r.samples_per_strain),
                       r.max_strain)
    least = r.window_strain * (TRANSIENT_GRAVITY.get(scene.geometry.walls, MIN_TRANSIENT_GRAVITY)
                               if scene.geometry.gravity > 0 else MIN_TRANSIENT)   # windows of run.window_strain
    strain = max(r.transient_strain, least) + averaged
    return scene.n_flowing * (T_PREPARE + strain / rate) / scene.dt


def start_order(tasks: list[Point]) -> list[Point]:
    """The order in which the points (or replicas) start: costliest first (:func:`point_cost`), so that
    no long point starts last while the other workers idle; equal costs by I."""
    return sorted(tasks, key=lambda t: (-point_cost(t.scene), t.I))


def plan_order(tasks: list[Point], workers: int, extra_last: bool = False,
               points_done_cost: float = 0.0) -> list[Point]:
    """The order in which a sweep hands its tasks (points, replicas, extra runs) to ``workers`` workers.

    Without ``extra_last``: :func:`start_order` of all of them. With it (``run_sweep(extra_last=True)``:
    the caller has work of ``points_done_cost`` particle-steps to do once every point is done, the
    pipeline's fit and solves), the points costliest first with the ``k`` costliest extra runs merged
    among them by cost and the other extra runs after them, costliest first, for the ``k`` (0 to all
    extra runs) whose estimated end (:func:`estimated_span`) is earliest, the smallest such ``k`` on a
    tie: the long extra runs then start early enough not to end last on one worker while the other
    idles, and the short ones end the sweep after the points, while the caller's work runs."""
    if not extra_last:
        return start_order(tasks)
    points = start_order([t for t in tasks if not t.extra])
    extra = start_order([t for t in tasks if t.extra])
    best = None
    for k in range(len(extra) + 1):
        merged = sorted(points + extra[:k], key=lambda t: (-point_cost(t.scene), t.extra, t.I))
        order = merged + extra[k:]
        span = estimated_span(order, workers, points_done_cost)
        if best is None or span < best[0] * (1 - 1e-9):
            best = (span, order)
    return best[1]


def estimated_span(order: list[Point], workers: int, points_done_cost: float = 0.0) -> float:
    """The particle-steps from the start to the end of the last task and of the caller's work when
    ``workers`` workers, one core each, take the tasks in ``order`` as they free (:func:`point_cost`
    each) and the caller's ``points_done_cost`` of work starts once every point is done, in its own
    process: while it runs, the ``k`` busy processes share the ``workers`` cores, each at ``min(1,
    workers / k)`` of a core (``granrheo pipeline``'s fit and solves beside two workers on two cores)."""
    workers = max(int(workers), 1)
    queue = list(order)
    left = {}                      # running task index -> particle-steps left
    n_points = sum(not t.extra for t in order)
    points_left = n_points
    hook = None                    # the caller's work left, once it has started
    t, k_next = 0.0, 0
    while True:
        while queue and len(left) < workers:
            task = queue.pop(0)
            left[k_next] = (task, point_cost(task.scene))
            k_next += 1
        busy = len(left) + (1 if hook else 0)
        if busy == 0:
            return t
        rate = min(1.0, workers / busy)
        dt = min([c for _, c in left.values()] + ([hook] if hook else [])) / rate
        t += dt
        if hook:
            hook -= dt * rate
            if hook <= 1e-9 * max(points_done_cost, 1.0):
                hook = 0.0
        for i in list(left):
            task, c = left[i]
            c -= dt * rate
            if c <= 1e-9 * max(point_cost(task.scene), 1.0):
                del left[i]
                if not task.extra:
                    points_left -= 1
                    if points_left == 0 and points_done_cost > 0:
                        hook = float(points_done_cost)
            else:
                left[i] = (task, c)


def sort_key(point: Point, plan: list[Point]):
    """sweep.json order: drive.I, then the other swept keys (numbers by value, others as listed)."""
    key = [point.I]
    for k in point.canon:
        if k == "drive.I" or k in PER_POINT:
            continue
        vals = [q.canon[k] for q in plan]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            key.append(float(point.canon[k]))
        else:
            key.append(next(i for i, q in enumerate(plan) if q.canon[k] == point.canon[k]))
    return tuple(key)


def flow_regime(summaries: list[dict]) -> dict:
    """Where the flow of a sweep becomes intermittent (issue 13 item 4), from the points' summaries
    (``steady``, ``intermittent``: the raw gap's relative fluctuation above 1 %, MODEL.md):
    ``{"lowest_steady_I", "lowest_steady_point", "highest_intermittent_I", "highest_intermittent_point"}``,
    the measured I and the folder of the lowest-I point that is steady and not intermittent, and of the
    highest-I point that is intermittent (None where there is none). Ordered by target I (drive.I)."""
    def target(s):
        return float(s.get("I_target") or _lookup(s.get("scene") or {}, "drive.I") or 0.0)

    flowing = [s for s in summaries if s.get("steady") and not s.get("intermittent")]
    jammed = [s for s in summaries if s.get("intermittent")]
    low = min(flowing, key=target) if flowing else None
    high = max(jammed, key=target) if jammed else None
    return {"lowest_steady_I": low.get("I") if low else None,
            "lowest_steady_point": low.get("run_dir") if low else None,
            "highest_intermittent_I": high.get("I") if high else None,
            "highest_intermittent_point": high.get("run_dir") if high else None}


def regime_lines(regime: dict) -> list[str]:
    """The sweep table's footer: where the flow is steady and where it becomes intermittent."""
    lines = []
    if regime.get("lowest_steady_point"):
        lines.append(f"steady, not intermittent down to point {regime['lowest_steady_point']} "
                     f"(measured I = {regime['lowest_steady_I']:.4g})")
    else:
        lines.append("no point is steady and not intermittent")
    if regime.get("highest_intermittent_point"):
        lines.append(f"intermittent up to point {regime['highest_intermittent_point']} "
                     f"(measured I = {regime['highest_intermittent_I']:.4g})")
    else:
        lines.append("no point is intermittent")
    return lines


def balance_cell(summary: dict) -> str:
    """The sweep table's momentum balance of one point: ``closes (S +1.1, P -0.4 sigma)``, ``OPEN (...)``
    when it does not close, ``-`` without one (scenes other than plane shear without gravity)."""
    bal = summary.get("balance")
    if not isinstance(bal, dict) or "closes" not in bal:
        return "-"
    gaps = ", ".join(f"{q} {bal.get(q + '_gap_sigma', float('nan')):+.1f}" for q in ("S", "P"))
    return f"{'closes' if bal['closes'] else 'OPEN'} ({gaps} sigma)"


def points_table(summaries: list[dict]) -> list[str]:
    """The finished points of a sweep (sweep.json entries), one line each under a header: the point's
    folder, the measured I, nu and mu_eff with their errors, steady, intermittent, and the momentum
    balance (:func:`balance_cell`: the central stresses against the top wall's, in joint standard
    errors); then where the flow becomes intermittent (:func:`regime_lines` of :func:`flow_regime`)."""
    from .report import value_with_error

    head = ("point", "I", "nu", "mu_eff", "steady", "intermittent", "momentum balance")
    rows = [head] + [(str(s.get("run_dir", "")),
                      *(value_with_error(s.get(k), s.get(k + "_err"), digits=4) for k in ("I", "nu", "mu_eff")),
                      str(s.get("steady")), str(s.get("intermittent")), balance_cell(s)) for s in summaries]
    width = [max(len(r[c]) for r in rows) for c in range(len(head))]
    return (["  ".join(cell.ljust(w) for cell, w in zip(r, width)).rstrip() for r in rows]
            + regime_lines(flow_regime(summaries)))


# --------------------------------------------------------------------------- one point (in a worker)
def _one_line(exc: BaseException) -> str:
    from .config import ConfigError as CE
    from .dem.simulation import RunStopped

    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, (CE, RunStopped)):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class _FolderLock:
    """An exclusive flock on the point folder, so that two processes never run the same point."""

    def __init__(self, folder: Path, wait_s: float = 60.0):
        self.folder, self.wait_s, self.fd = folder, wait_s, None

    def __enter__(self):
        import fcntl

        try:
            self.fd = os.open(self.folder, os.O_RDONLY)
        except OSError:
            return self
        t0 = time.monotonic()
        while True:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return self
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                    return self  # no locking on this file system: go ahead
                if time.monotonic() - t0 > self.wait_s:
                    os.close(self.fd)
                    self.fd = None
                    raise ConfigError(f"{self.folder} is being run by another process") from None
                time.sleep(0.2)

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)  # releases the lock
            self.fd = None


def run_point(scene_dict: dict, folder: str, register=None, stopped=None, threads: int = 0,
              donor: str = "") -> tuple:
    """Run (or resume, or just read) one point; never raises.

    ``register(sim)`` is called with the Simulation before it runs (so that a
    stop request can set its interrupt flag); ``stopped()`` says whether the
    sweep is stopping. ``threads > 0``: a resumed point goes on with that many
    threads (``System.variant``; the sweep's handover of an idle core). A
    finished point whose scene differs only in the length of the averaging
    (``run.strain``, ``run.target_error``, ``run.max_strain``) is continued
    from its checkpoint (``Simulation.resume``). ``donor``: a new point starts
    from the steady state in that folder (``Simulation.from_neighbour``; a
    donor it cannot start from is passed over: the point is prepared as
    usual). Returns ``("ok", summary, how)`` with ``how`` one of ``"done"``
    (already finished), ``"resumed"``, ``"new"``, ``"neighbour"``;
    ``("interrupted", message)``; or ``("failed", one-line reason)`` (with the
    traceback in ``folder/error.txt``).
    """
    from .dem.scene import scene_from_dict
    from .dem.simulation import Interrupted, Simulation

    folder = Path(folder)
    marker = folder / ".running"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _FolderLock(folder):
            marker.write_text(f"{os.getpid()}\n")
            try:
                if stopped is not None and stopped():
                    return ("interrupted", "not started")
                scene = scene_from_dict(scene_dict, source=str(folder))
                summary_path = folder / "summary.json"
                if summary_path.exists():
                    s = load_json(summary_path)
                    if first_difference(_without(s.get("scene", {}), _IGNORED_FINISHED),
                                   _without(scene.to_dict(), _IGNORED_FINISHED)) is None:
                        return ("ok", s, "done")
                    if not ((folder / "checkpoint.npz").exists()
                            and _only_averaging_differs(s.get("scene", {}), scene.to_dict())):
                        raise ConfigError(f"{folder} holds a finished run of a different scene")
                (folder / "error.txt").unlink(missing_ok=True)
                if (folder / "checkpoint.npz").exists():
                    sim, how = Simulation.resume(folder, scene, quiet=True), "resumed"
                    if threads > 0 and sim.sys.features.threads != threads:
                        sim.sys = sim.sys.variant(threads=threads)
                else:
                    sim, how = _new_simulation(scene, folder, donor)
                if register is not None:
                    register(sim)
                sim.run()
                return ("ok", load_json(summary_path), how)
            finally:
                marker.unlink(missing_ok=True)
    except Interrupted as exc:
        return ("interrupted", str(exc))
    except Exception as exc:
        reason = _one_line(exc)
        try:
            (folder / "error.txt").write_text(f"{reason}\n\n{traceback.format_exc()}")
        except OSError:
            pass
        return ("failed", reason)


def _new_simulation(scene, folder: Path, donor: str):
    """A new run of ``scene`` in ``folder``: from the neighbour ``donor`` if it is one, else prepared."""
    from .dem.simulation import Simulation

    if donor:
        try:
            return Simulation.from_neighbour(scene, folder, donor, quiet=True), "neighbour"
        except ConfigError:
            pass
    return Simulation(scene, folder, quiet=True), "new"


# process-pool workers: signal handling and the parent watchdog
_W = {"stop": None, "sim": None, "busy": False, "wakeup": None}
#: the signal that asks a worker to checkpoint its point and return it (the sweep then resumes it with
#: more threads); the worker itself goes on
_HANDOVER_SIGNAL = signal.SIGUSR1


def _worker_signal(signum, frame):
    sim = _W["sim"]
    if signum == _HANDOVER_SIGNAL:   # checkpoint and give the point back (it resumes with more threads)
        if sim is not None:
            sim.request_stop(signum)
        return
    if _W["stop"] != signal.SIGTERM:
        _W["stop"] = signum
    if sim is not None:
        sim.request_stop(signum)   # the Simulation checkpoints and raises Interrupted at its next check
    elif not _W["busy"] and signum == signal.SIGTERM:
        os._exit(128 + signum)    # idle worker: nothing to save


def _watch_parent(parent_pid: int):
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:   # the sweep died: checkpoint and stop, never run on as an orphan
            _W["stop"] = signal.SIGTERM
            sim = _W["sim"]
            if sim is not None:
                sim.request_stop(signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGTERM)  # wakes an idle worker, which then exits
            return


def _init_worker(parent_pid: int, report):
    """Worker start: our signal handlers, the parent watchdog, then the pid reported to the sweep.

    The pid is sent after the handlers are installed, so that a stop signal the sweep sends to a
    reported worker always reaches ``_worker_signal`` (never Python's default SIGINT handler).
    ``report`` is the write end of a pipe shared by the workers; a message this small is written
    in one ``write``, which the OS keeps whole.
    """
    signal.signal(signal.SIGINT, _worker_signal)
    signal.signal(signal.SIGTERM, _worker_signal)
    signal.signal(_HANDOVER_SIGNAL, _worker_signal)
    r, w = os.pipe()
    os.set_blocking(r, False)
    os.set_blocking(w, False)
    signal.set_wakeup_fd(w)
    _W["wakeup"] = r
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    report.send(os.getpid())
    report.close()


def _signals_received() -> set:
    """The signals delivered to this worker since the last call, whichever Python handler ran.

    During a point the Simulation's own handlers replace ours; ``signal.set_wakeup_fd`` (set in
    :func:`_init_worker`) writes every delivered signal's number to a pipe regardless.
    """
    got = set()
    while True:
        try:
            data = os.read(_W["wakeup"], 512)
        except BlockingIOError:
            break
        if not data:
            break
        got.update(data)
    return got


def _pool_task(scene_dict: dict, folder: str, threads: int = 0, donor: str = "") -> tuple:
    _W["busy"] = True

    def register(sim):
        _W["sim"] = sim
        if _W["stop"] is not None:
            sim.request_stop(_W["stop"])

    try:
        return run_point(scene_dict, folder, register, lambda: _W["stop"] is not None, threads, donor)
    finally:
        _W["sim"] = None
        _W["busy"] = False
        if signal.SIGTERM in _signals_received():  # perhaps caught by the Simulation's own handler
            _W["stop"] = signal.SIGTERM
        if _W["stop"] == signal.SIGTERM:
            # terminated (the pool broke, or the sweep is gone): the checkpoint is written; nobody
            # will collect a result, and an idle worker would block the pool's shutdown
            os._exit(128 + signal.SIGTERM)


def _dask_task(scene_dict: dict, folder: str, var_name: str, stale_s: float = 60.0) -> tuple:
    """A point on a dask worker: the sweep's Variable says "stop", or stops changing if the sweep died."""
    from distributed import Variable

    var = Variable(var_name)
    state = {"stop": False, "sim": None}
    done = threading.Event()

    def stop():
        state["stop"] = True
        if state["sim"] is not None:
            state["sim"].request_stop(signal.SIGINT)

    def watch():
        last, t_last = None, time.monotonic()
        while not done.wait(1.0):
            try:
                v = var.get(timeout=5)
            except Exception:
                v = last
            if v == "stop":
                return stop()
            if v != last:
                last, t_last = v, time.monotonic()
            elif time.monotonic() - t_last > stale_s:
                return stop()

    try:
        if var.get(timeout=30) == "stop":
            return ("interrupted", "not started")
    except Exception:
        pass
    threading.Thread(target=watch, daemon=True).start()

    def register(sim):
        state["sim"] = sim
        if state["stop"]:
            sim.request_stop(signal.SIGINT)

    try:
        return run_point(scene_dict, folder, register, lambda: state["stop"])
    finally:
        done.set()


# --------------------------------------------------------------------------- backends
class _PoolRunner:
    """Points in spawn-started worker processes, at most ``workers`` at a time.

    The workers are known from their own reports: each one's initializer sends its pid through a
    pipe (:func:`_init_worker`). The parent keeps the ``multiprocessing.Process`` object of every
    child it has seen (``multiprocessing.active_children()``), so that a dead worker's exit code
    (the signal that killed it) can still be read after the pool has reaped it, and so that a stop
    signal goes only to live workers of this pool.
    """

    def __init__(self, workers: int):
        import multiprocessing

        self.workers = workers
        self.ctx = multiprocessing.get_context("spawn")
        self.ex = None
        self.running = {}       # future -> Point
        self.children = {}      # pid -> multiprocessing.Process of every child seen (exit codes, liveness)
        self.worker_pids = []   # pids reported by the workers, in order
        self.signalled = {}     # pid -> the last signal sent to it
        self.reports, self.report_end = self.ctx.Pipe(duplex=False)

    def free(self) -> int:
        """Idle cores: the workers less the threads of the running points (one each, more when handed over)."""
        return self.workers - sum(max(p.threads, 1) for p in self.running.values())

    def busy(self) -> bool:
        return bool(self.running)

    def yield_point(self, point: Point) -> bool:
        """Ask the worker running ``point`` (its pid in the point folder's ``.running`` marker) to write a
        checkpoint and return the point (``_HANDOVER_SIGNAL``); False if the worker is not known yet."""
        try:
            pid = int((point.folder / ".running").read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return False
        self._track()
        proc = self.children.get(pid)
        if proc is None or proc.exitcode is not None:
            return False
        try:
            os.kill(pid, _HANDOVER_SIGNAL)
        except OSError:
            return False
        return True

    def _track(self):
        """Read the workers' pid reports; remember the Process object of every live child."""
        import multiprocessing

        while self.reports.poll():
            self.worker_pids.append(self.reports.recv())
        for proc in multiprocessing.active_children():
            self.children.setdefault(proc.pid, proc)

    def submit(self, point: Point):
        from concurrent.futures import ProcessPoolExecutor

        from concurrent.futures.process import BrokenProcessPool

        for _ in range(2):
            if self.ex is None:
                self.ex = ProcessPoolExecutor(self.workers, mp_context=self.ctx, initializer=_init_worker,
                                              initargs=(os.getpid(), self.report_end))
            try:
                fut = self.ex.submit(_pool_task, point.scene_dict, str(point.folder.resolve()), point.threads,
                                     str(point.donor.resolve()) if point.donor else "")
            except BrokenProcessPool:
                if self.running:
                    return False       # wait() sorts out the running points of the broken pool
                self.ex.shutdown(wait=True)  # broke while idle (a worker was killed): start a new one
                self.ex = None
                continue
            self.running[fut] = point
            self._track()
            return True
        raise RuntimeError("cannot start the worker processes")

    def wait(self, timeout: float) -> list:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        if not self.running:
            time.sleep(timeout)
            return []
        self._track()
        done, _ = wait(list(self.running), timeout=timeout, return_when=FIRST_COMPLETED)
        results, broken = [], []
        for fut in done:
            point = self.running.pop(fut)
            try:
                results.append((point, fut.result()))
            except BrokenProcessPool:
                broken.append(point)
            except Exception as exc:  # e.g. the task could not be sent to the worker
                results.append((point, ("failed", _one_line(exc))))
        if broken:
            # one worker died: the pool terminates the others (they checkpoint on SIGTERM) and fails
            # every running future; wait for that, then tell the dead point from the others
            self.ex.shutdown(wait=True)
            self.ex = None
            broken.extend(self.running.values())
            self.running.clear()
            for point in broken:
                results.append((point, self._lost_or_dead(point)))
        return results

    def _lost_or_dead(self, point: Point) -> tuple:
        marker = point.folder / ".running"
        try:
            pid = int(marker.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return ("lost", "the worker pool broke while this point ran")
        marker.unlink(missing_ok=True)
        proc = self.children.get(pid)
        code = proc.exitcode if proc is not None else None
        how = ""
        if code is not None and code < 0:
            try:
                how = f" (killed by {signal.Signals(-code).name})"
            except ValueError:
                how = f" (killed by signal {-code})"
        elif code is not None:
            how = f" (exit code {code})"
        return ("died", f"the worker process died{how}; rerun to continue from the last checkpoint")

    def _signal_workers(self, signum: int):
        """Send ``signum`` once to every live reported worker (call again to reach workers reported since)."""
        self._track()
        for pid in self.worker_pids:
            proc = self.children.get(pid)
            if proc is None or proc.exitcode is not None or self.signalled.get(pid) == signum:
                continue
            try:
                os.kill(pid, signum)
            except OSError:
                pass
            self.signalled[pid] = signum

    def interrupt(self):
        self._signal_workers(signal.SIGINT)

    def kill(self):
        self._signal_workers(signal.SIGKILL)

    def close(self):
        if self.ex is not None:
            self.ex.shutdown(wait=True, cancel_futures=True)
            self.ex = None
        self.reports.close()
        self.report_end.close()


class _DaskRunner:
    """Points on a dask.distributed cluster; the cluster queues them (costliest first, by priority)."""

    def __init__(self, address: str):
        try:
            import distributed
        except ImportError:
            raise ConfigError("--dask needs the distributed package: pip install granrheo[dask]") from None
        try:
            self.client = distributed.Client(address, set_as_default=False, timeout="20s")
        except Exception as exc:
            raise ConfigError(f"--dask {address}: cannot connect to the scheduler ({_one_line(exc)})") from None
        self.var_name = f"granrheo-sweep-{uuid.uuid4().hex}"
        self.var = distributed.Variable(self.var_name, client=self.client)
        self.beat = 0
        self.t_beat = 0.0
        self.stopped = False
        self._heartbeat()
        self.running = {}
        self.n_submitted = 0

    def _heartbeat(self):
        now = time.monotonic()
        if now - self.t_beat > 2.0:
            self.beat += 1
            self.var.set(self.beat)
            self.t_beat = now

    def free(self) -> int:
        return 1 << 30

    def busy(self) -> bool:
        return bool(self.running)

    def submit(self, point: Point):
        self.n_submitted += 1
        fut = self.client.submit(_dask_task, point.scene_dict, str(point.folder.resolve()), self.var_name, pure=False,
                                 priority=-self.n_submitted,
                                 key=f"granrheo-point-{point.name.replace('/', ':')}-{uuid.uuid4().hex}")
        self.running[fut] = point
        return True

    def wait(self, timeout: float) -> list:
        t_end = time.monotonic() + timeout
        results = []
        while not results:
            for fut in [f for f in self.running if f.done()]:
                point = self.running.pop(fut)
                try:
                    results.append((point, fut.result()))
                except Exception as exc:  # KilledWorker, CancelledError, unpicklable, ...
                    results.append((point, ("failed", _one_line(exc))))
            if results or time.monotonic() >= t_end:
                break
            time.sleep(0.1)
        if not self.stopped:
            self._heartbeat()
        return results

    def interrupt(self):
        if not self.stopped:
            self.stopped = True
            self.var.set("stop")

    def kill(self):
        if self.running:
            self.client.cancel(list(self.running))

    def close(self):
        try:
            self.var.delete()
        except Exception:
            pass
        self.client.close()


# --------------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    out: Path
    summaries: list = field(default_factory=list)   # sweep.json
    failures: list = field(default_factory=list)    # failures.json
    points: list = field(default_factory=list)      # Point, in the order given
    skipped: list = field(default_factory=list)     # folder names already finished
    resumed: list = field(default_factory=list)     # folder names continued from a checkpoint
    unfinished: list = field(default_factory=list)  # folder names left by an interruption
    interrupted: bool = False
    forced: bool = False    # a second signal killed the workers without their final checkpoint
    handed_over: list = field(default_factory=list)   # folder names resumed with more threads (idle cores)
    replicas: int | None = None   # K when every point ran as K replicas (skipped, ... then name replicas)
    extra: dict = field(default_factory=dict)   # name -> run_point outcome of each run_sweep(extra=...) run
    finish_s: dict = field(default_factory=dict)  # task name -> seconds from the start of the runs to its end
    neighbour_started: dict = field(default_factory=dict)  # point -> the point whose steady state it started from
    regimes: list = field(default_factory=list)   # sweep_regime.json: flow_regime per set of other swept values

    @property
    def ok(self) -> bool:
        return not self.failures and not self.interrupted


class _Lock:
    """``out/.sweep.lock``: one sweep at a time per folder."""

    def __init__(self, out: Path):
        self.path, self.fd = out / ".sweep.lock", None

    def __enter__(self):
        import fcntl

        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self.fd)
            self.fd = None
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise ConfigError(f"{self.path.parent}: another granrheo sweep is running in this folder") from None
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)


def run_sweep(scene, points: list[dict], out, workers: int | None = None, dask: str | None = None,
              quiet: bool = True, sets=(), progress: bool | None = None, replicas: int | None = None,
              handover_min_n: int | None = HANDOVER_MIN_N, extra: dict | None = None,
              neighbour_start: bool = False, on_points_done=None, on_extra_done=None,
              extra_last: bool = False, points_done_cost: float = 0.0) -> SweepResult:
    """Run ``scene`` at every point (see the module docstring); returns a :class:`SweepResult`.

    ``scene`` is a scene file, a parsed scene table (dict) or a Scene;
    ``points`` is a list of ``{dotted key: value}`` (:func:`sweep_points`);
    ``sets`` are ``KEY=VALUE`` overrides applied to every point. With
    ``replicas=K`` every point runs as K replicas (seeds ``run.seed + k``, in
    ``<point>/replica-k``, all in the same pool) and the point's
    ``summary.json`` (and its ``sweep.json`` entry) is their combination
    (:func:`granrheo.replicas.combine_replicas`). Bad input is a ConfigError
    raised before anything runs. Points (or replicas) that fail are in
    ``.failures`` (and failures.json); an interruption raises
    :class:`SweepInterrupted` after writing sweep.json.

    A point may carry ``run.target_error`` (``PER_POINT``): its own target, not part of its folder
    name. The points start costliest first (:func:`point_cost`). Once nothing is left to start, an
    idle worker's core goes to the costliest running point with at least ``handover_min_n`` flowing
    grains (default ``HANDOVER_MIN_N``; ``None``: never): it checkpoints and goes on with more threads
    (``.handed_over``; process pool only).

    ``extra = {name: (scene, folder)}``: other runs (a Scene or scene dict each, in its own folder) that
    share the pool with the points, in the same costliest-first order, so that no core idles while one
    of them runs after the sweep (``granrheo pipeline``'s gravity flows). They are not points: not in
    sweep.json, sweep_points.json or failures.json; ``.extra[name]`` holds each one's outcome
    (:func:`run_point`'s tuple), a finished one is read, not run again.

    ``neighbour_start=True`` (process pool, no replicas): a point that has not started yet starts from
    the steady state of the finished point at a lower I, nearest in log I, whose other swept keys are equal
    (:func:`neighbour_of`, ``Simulation.from_neighbour``) instead of a preparation, when there is one
    at the time it is handed to a worker (``.neighbour_started``: point -> donor). Which points find a
    donor depends on the order in which points finish, so the results are not bit-identical between
    sweeps that ran on different numbers of workers; off by default.

    Hooks for work of the calling process while extra runs still occupy the pool (``granrheo
    pipeline``: the fit and the solves while the gravity flows run, each flow's comparison as soon as
    it ends): ``on_points_done()`` is called once, when every point has an outcome while an extra run
    is still running, after sweep.json, sweep_regime.json and failures.json have been written (they are
    rewritten, identically, at the end); ``on_extra_done(name, outcome)`` after each extra run's outcome
    (``.extra[name]``). Both run in the calling process between two polls of the pool, so the workers
    go on meanwhile; neither is called for a sweep stopped by a signal. ``.finish_s`` is when the
    sweep collected an outcome, which a hook that runs long may delay. ``extra_last=True``: the points
    end before the last extra runs, so that ``on_points_done`` has their time to work in; the costliest
    extra runs may start among the points where that ends the sweep earlier (:func:`plan_order`, with
    ``points_done_cost`` the particle-steps that ``on_points_done``'s work is worth; 0: none).
    """
    out = _check_out(out, workers)
    plan = plan_sweep(scene, points, out, sets, replicas)
    extra_tasks = _extra_tasks(extra)
    clash = sorted({p.name for p in plan} & {t.name for t in extra_tasks})
    if clash:
        raise ConfigError(f"extra run {clash[0]!r} has the name of a sweep point; name it otherwise")
    _, _, scene_path = _base_table(scene)
    header = {"scene": scene_path, "sets": list(sets or ()), "keys": list(plan[0].canon),
              **({"replicas": replicas} if replicas is not None else {}),
              "points": [{"point": p.canon, "folder": p.name, "scene": p.scene_dict} for p in plan]}
    res = _run_plan(out, plan, replicas, workers, dask, quiet, progress, header, handover_min_n, extra_tasks,
                    neighbour_start and replicas is None and not dask, (on_points_done, on_extra_done), extra_last,
                    points_done_cost)
    if res.interrupted:
        how = ("the running ones were killed: they continue from their last periodic checkpoint" if res.forced
               else "the running ones wrote a checkpoint")
        what = "points" if replicas is None else "points (replicas)"
        raise SweepInterrupted(f"interrupted: {len(res.summaries)} of {len(plan)} {what} finished, "
                               f"{len(res.unfinished)} unfinished ({how})", res)
    return res


def run_replicated_scene(scene, replicas: int, out=None, workers: int | None = None, dask: str | None = None,
                         quiet: bool = True, sets=(), progress: bool | None = None) -> SweepResult:
    """``granrheo run SCENE --replicas K``: K replicas in ``out/replica-k``, combined in ``out/summary.json``.

    Returns the :class:`SweepResult` (``.summaries`` is ``[combined summary]``
    once every replica has finished); :func:`granrheo.replicas.run_replicas`
    is the public face. Interruption raises :class:`SweepInterrupted`.
    """
    from .dem.scene import Scene

    _check_replicas(replicas)
    if replicas is None:
        raise ConfigError("--replicas: give the number of replicas")
    base, source, _ = _base_table(scene)
    sc = from_table(Scene, apply_overrides(base, list(sets or ())), source=source)
    out = _check_out(Path(out) if out is not None else Path("runs") / sc.name, workers)
    point = Point({}, {}, out.name, out, sc)
    _plan_replicas(point, replicas, out)
    res = _run_plan(out, [point], replicas, workers, dask, quiet, progress, None)
    if res.interrupted:
        how = ("the running ones were killed: they continue from their last periodic checkpoint" if res.forced
               else "the running ones wrote a checkpoint")
        raise SweepInterrupted(f"interrupted: {replicas - len(res.unfinished) - len(res.failures)} of {replicas} "
                               f"replicas finished, {len(res.unfinished)} unfinished ({how})", res)
    return res


def _extra_tasks(extra: dict | None) -> list[Point]:
    """The ``run_sweep(extra=...)`` runs as Points (``extra=True``); a folder that holds a finished run
    of another scene makes that run's outcome a failure, not an error of the sweep."""
    from .dem.scene import Scene, scene_from_dict

    tasks = []
    for name, (scene, folder) in (extra or {}).items():
        sc = scene if isinstance(scene, Scene) else scene_from_dict(scene, source=str(name))
        t = Point({}, {}, str(name), Path(folder), sc, extra=True)
        try:
            _inspect_folder(t)
        except ConfigError as exc:
            t.status, t.summary = "done", ("failed", str(exc))
        else:
            if t.status == "done":
                t.summary = ("ok", t.summary, "done")
        tasks.append(t)
    return tasks


def _check_out(out, workers) -> Path:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: not a folder")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1")
    return out


def _run_plan(out: Path, plan: list[Point], replicas, workers, dask, quiet, progress, header,
              handover_min_n: int | None = HANDOVER_MIN_N, extra_tasks=(), neighbour_start=False,
              hooks=(None, None), extra_last: bool = False, points_done_cost: float = 0.0) -> SweepResult:
    """Run the tasks of a plan (its points, or their replicas) and collect the summaries.

    ``header`` (the sweep_points.json object) makes this a sweep: sweep_points.json, sweep.json and
    failures.json are written. Without it (one replicated run) only the point's summary.json is.
    ``hooks``: ``(on_points_done, on_extra_done)``, ``extra_last`` and ``points_done_cost`` those of
    :func:`run_sweep`.
    """
    if progress is None:
        progress = not quiet and sys.stderr.isatty()
    out.mkdir(parents=True, exist_ok=True)
    res = SweepResult(out=out, points=plan, replicas=replicas)
    tasks = plan if replicas is None else [r for p in plan for r in p.replicas]
    stop = {"sig": None, "count": 0}

    def on_signal(signum, frame):
        stop["sig"] = signum
        stop["count"] += 1

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, on_signal)
    try:
        with _Lock(out):
            if header is not None:
                write_json(out / "sweep_points.json", header)
            todo = [t for t in [*tasks, *extra_tasks] if t.status != "done"]
            n_workers = min(workers or os.cpu_count() or 1, len(todo)) if todo else 1
            todo = plan_order(todo, len(todo) if dask else n_workers, extra_last, points_done_cost)
            res.skipped = [t.name for t in tasks if t.status == "done"]
            finished = {t.name: t.summary for t in tasks if t.status == "done"}
            res.extra = {t.name: t.summary for t in extra_tasks if t.status == "done"}
            failures = []

            def collect():
                """res.summaries, .regimes, .failures of what has finished; the sweep's files written."""
                summaries = finished if replicas is None else _combine_points(plan, finished)
                # each entry is the point's summary.json plus "run_dir", its folder (relative to the sweep)
                res.summaries = [dict(summaries[p.name], run_dir=p.name)
                                 for p in sorted(plan, key=lambda p: sort_key(p, plan)) if p.name in summaries]
                res.regimes = _regimes(plan, res.summaries)
                order = {t.name: i for i, t in enumerate(tasks)}
                res.failures = sorted(failures, key=lambda f: order[f["folder"]])
                if header is not None:
                    write_json(out / "sweep.json", res.summaries)
                    write_json(out / "sweep_regime.json", res.regimes)
                    write_json(out / "failures.json", res.failures)
                else:
                    res.summaries = [summaries[p.name] for p in plan if p.name in summaries]

            on_points_done, on_extra_done = hooks

            def points_done():
                collect()
                on_points_done()

            if todo and stop["sig"] is None:
                runner = _DaskRunner(dask) if dask else _PoolRunner(n_workers)
                try:
                    _drive(runner, todo, [*tasks, *extra_tasks], finished, failures, res, progress, stop,
                           handover_min_n, neighbour_start, points_done if on_points_done else None,
                           on_extra_done)
                finally:
                    runner.close()
            if stop["sig"] is not None:
                res.interrupted = True
                done = set(finished) | {f["folder"] for f in failures} | set(res.unfinished) | set(res.extra)
                res.unfinished.extend(t.name for t in todo if t.name not in done)
            collect()
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)
    return res


def _regimes(plan: list[Point], entries: list[dict]) -> list[dict]:
    """sweep_regime.json: for each set of points that differ only in drive.I (the whole sweep when I is
    the only swept key), its other swept values (``"keys"``) and :func:`flow_regime` of its points."""
    def others(p):
        return {k: v for k, v in p.canon.items() if k != "drive.I" and k not in PER_POINT}

    groups = {}
    for p in plan:
        groups.setdefault(json.dumps(others(p), sort_keys=True, default=str), (others(p), []))[1].append(p.name)
    out = []
    for keys, names in groups.values():
        members = [e for e in entries if e["run_dir"] in names]
        out.append({"keys": keys, **flow_regime(members)})
    return out


def _combine_points(plan: list[Point], finished: dict) -> dict:
    """The combined summary of every point whose replicas have all finished (written to its summary.json)."""
    from .replicas import combine_replicas, replica_dir

    out = {}
    for p in plan:
        if not all(r.name in finished for r in p.replicas):
            continue
        combined = combine_replicas([finished[r.name] for r in p.replicas],
                                    [replica_dir(r.replica) for r in p.replicas])
        write_json(p.folder / "summary.json", combined)
        out[p.name] = combined
    return out


def neighbour_of(point: Point, tasks: list[Point], summaries: dict) -> Path | None:
    """The folder a new point may start from (``run_sweep(neighbour_start=True)``): of the finished
    points at a lower I with the same values of the other swept keys, steady and not intermittent, with
    a checkpoint, the one nearest in ``|log I|``; None for a point that has a checkpoint of its own, a
    replica, an extra run, or when there is none.

    Only slower neighbours: their denser packing dilates to the faster point's within the first
    windows, while a packing started from a faster neighbour has to compact, which is slow (n = 200,
    L = 10 d: from I = 0.2 to 0.1, 8 transient windows against 4 from a preparation, and nu still
    0.0045 = 2.2 joint sigma below the fresh run's after 4 strain)."""
    if (point.status != "new" or point.extra or point.replica is not None or point.I <= 0
            or (point.folder / "checkpoint.npz").exists()):
        return None

    def others(p):
        return {k: v for k, v in p.canon.items() if k != "drive.I" and k not in PER_POINT}

    best = None
    for q in tasks:
        s = summaries.get(q.name)
        if (q is point or q.extra or q.replica is not None or s is None or not 0 < q.I < point.I
                or others(q) != others(point) or not s.get("steady") or s.get("intermittent")
                or not (q.folder / "checkpoint.npz").exists()):
            continue
        d = abs(math.log(q.I / point.I))
        if best is None or d < best[0]:
            best = (d, q.folder)
    return best[1] if best else None


def _hand_over(runner, handed: dict, min_n: int | None) -> None:
    """With nothing left to start and a core idle, give it to the costliest running point that has not
    had one (its own scene's run.threads = 1, at least ``min_n`` flowing grains): the point checkpoints
    and is resumed with ``1 + idle`` threads (at most the machine's CPUs) when it comes back."""
    if min_n is None or not hasattr(runner, "yield_point"):
        return
    idle = runner.free()
    if idle < 1:
        return
    cands = [p for p in runner.running.values()
             if p.name not in handed and p.scene.run.threads == 1 and p.scene.n_flowing >= min_n]
    if not cands:
        return
    point = max(cands, key=lambda p: point_cost(p.scene))
    if runner.yield_point(point):
        handed[point.name] = _handover_threads(idle)


def _handover_threads(idle: int) -> int:
    """The threads of a point handed ``idle`` more cores: its own and theirs, at most the CPUs."""
    return min(1 + idle, os.cpu_count() or 1)


def _drive(runner, todo, plan, summaries, failures, res, progress, stop, handover_min_n=None,
           neighbour_start=False, points_done=None, extra_done=None):
    """Submit the points as workers free up, collect the outcomes, stop on a signal; with
    ``handover_min_n`` give idle cores to the last running points (:func:`_hand_over`); call
    ``points_done()`` once when every point has an outcome while an extra run still runs, and
    ``extra_done(name, outcome)`` after each extra run's outcome (:func:`run_sweep`'s hooks)."""
    bar = None
    if progress:
        from tqdm import tqdm

        unit = "point" if res.replicas is None else "replica"
        bar = tqdm(total=len(plan), initial=len(plan) - len(todo), unit=unit, desc="sweep", file=sys.stderr,
                   dynamic_ncols=True)
        bar.set_postfix_str("failed 0", refresh=True)
    pending = deque(todo)
    t_start = time.monotonic()
    lost = {}
    handed = {}     # point name -> the threads it is to resume with (once per point)
    killed = False
    try:
        while pending or runner.busy():
            if stop["sig"] is not None:
                res.interrupted = True
                res.unfinished.extend(p.name for p in pending)
                pending.clear()
                # each call reaches the workers not reached yet (one still starting when the signal came)
                runner.interrupt()       # the running points checkpoint and stop
                if stop["count"] > 1:
                    runner.kill()        # a second signal: do not wait (lose at most one checkpoint interval)
                    killed = res.forced = True
            while pending and runner.free() > 0:
                point = pending.popleft()
                if neighbour_start:
                    point.donor = neighbour_of(point, plan, summaries)
                if not runner.submit(point):
                    pending.appendleft(point)  # the pool just broke: wait() collects its points first
                    break
            if not pending and stop["sig"] is None:
                _hand_over(runner, handed, handover_min_n)
            for point, outcome in runner.wait(0.5):
                kind = outcome[0]
                res.finish_s[point.name] = time.monotonic() - t_start
                if kind == "interrupted" and stop["sig"] is None and point.name in handed and point.threads == 0:
                    point.threads = handed[point.name]   # it yielded to the handover: resume it threaded
                    res.handed_over.append(point.name)
                    pending.appendleft(point)
                    continue
                if kind == "ok" and point.extra:
                    res.extra[point.name] = outcome    # not a point of the sweep: the caller's to judge
                elif kind == "ok":
                    summaries[point.name] = outcome[1]
                    if outcome[2] == "resumed":
                        res.resumed.append(point.name)
                    elif outcome[2] == "neighbour":
                        res.neighbour_started[point.name] = point.donor.name
                elif kind == "lost" and stop["sig"] is None and lost.get(point.name, 0) < _MAX_LOST:
                    lost[point.name] = lost.get(point.name, 0) + 1
                    pending.appendleft(point)
                    continue
                elif stop["sig"] is not None and (kind in ("interrupted", "lost", "died") or killed):
                    res.unfinished.append(point.name)
                else:
                    reason = outcome[1]
                    if kind == "interrupted":
                        reason = f"interrupted ({reason}); rerun to continue from the checkpoint"
                    if point.extra:
                        res.extra[point.name] = ("failed", reason)
                    else:
                        failures.append({"point": point.canon, "folder": point.name, "reason": reason,
                                         **({"replica": point.replica} if point.replica is not None else {})})
                if bar is not None and point.name not in res.unfinished:
                    bar.set_postfix_str(f"failed {len(failures)}", refresh=False)
                    bar.update(1)
                if point.extra and extra_done is not None and stop["sig"] is None and point.name in res.extra:
                    extra_done(point.name, res.extra[point.name])
            if (points_done is not None and stop["sig"] is None and not pending
                    and not any(not p.extra for p in runner.running.values())
                    and any(p.extra for p in runner.running.values())):
                points_done()
                points_done = None
    finally:
        if bar is not None:
            bar.close()
