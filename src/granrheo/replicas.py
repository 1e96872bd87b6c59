"""Replicas: K independent preparations of one scene, run in parallel, combined into one summary.

``run_replicas(scene, K, out)`` (``granrheo run SCENE --replicas K``) runs the
scene K times with the seeds ``run.seed + k`` (k = 0 ... K-1), each in its own
run folder ``out/replica-k``, on the sweep's executor (worker processes or
dask, with the sweep's resume and failure rules: a rerun skips the finished
replicas and continues the interrupted ones), and writes the combination
:func:`combine_replicas` of their summaries to ``out/summary.json``.
``run_sweep(..., replicas=K)`` does the same for every point of a sweep.
Replica 0 has the scene's own seed, so it is the run ``granrheo run`` would
make without ``--replicas``; raising K later reuses the finished replicas.

The combination (docs/sweep.md, "Replicas"), for every key ``X`` that all
replicas give with a standard error ``X_err`` (values x_k, errors e_k):

* ``X``: the plain mean of the x_k. Not the inverse-variance weighted mean:
  the e_k are themselves estimates (from block averages of one run) and
  can be too small (issue 13), and weights 1/e_k^2 would then favour the
  replicas whose error happens to be underestimated; runs of one scene and
  one length have comparable errors, for which the plain mean loses little.
* ``X_spread``: the between-replica standard deviation s (ddof = 1).
* ``X_within``: the mean single-run error, mean(e_k).
* ``X_err``: the standard error of the mean, the larger of the
  between-replica estimate s / sqrt(K) and the propagated within-run error
  sqrt(sum e_k^2) / K. The first catches what no single run sees (the
  seed-to-seed variation of the preparation and of the wall slip, error
  bars that are too small); the second guards against a small K, for which
  s is itself uncertain by about 1/sqrt(2(K-1)) (71 % at K = 2, 50 % at
  K = 3) and can come out much smaller than the true spread by chance.
* ``X_consistency_p``: the p-value of chi2 = sum ((x_k - m_w) / e_k)^2
  with K - 1 degrees of freedom, m_w the inverse-variance weighted mean
  (for which chi2 follows that distribution exactly when the x_k are
  independent normal values with standard deviations e_k). A small p says
  that the replicas scatter more than their own errors allow; the keys
  with p < ``P_INCONSISTENT`` are listed in ``inconsistent``.

The other keys come from the replicas: equal values are kept; ``steady`` and
``balance.closes`` are true only if they are for every replica,
``intermittent`` and ``localised`` are true if any replica is (``flagged``
says which replica is not steady, or is intermittent, ...); the combined
``balance.*_gap_sigma`` are the combined gaps over their combined errors; other differing numbers are averaged (lists of
numbers element by element), ``wall_time_s`` is summed (the cost of the
point), and differing notes are joined with the replica's name. ``scene``
is the replicas' common scene with the base seed, ``seed`` the base seed;
``replicas``, ``seeds``, ``replica_dirs`` and ``per_replica`` (every
statistical key's values and errors, replica by replica) are added.
"""

from __future__ import annotations

import math

from .config import ConfigError, first_difference

#: the p-value below which a key's replicas are called inconsistent with their own errors
P_INCONSISTENT = 0.01

#: boolean keys whose "bad" value wins when the replicas differ
_BAD = {"steady": False, "intermittent": True, "localised": True, "failed": True, "balance.closes": False}
#: numeric keys summed over the replicas (the cost of the point) rather than averaged
_SUMMED = ("wall_time_s",)
#: keys that the combination writes itself
_OWN = ("scene", "seed", "replicas", "seeds", "replica_dirs", "per_replica", "inconsistent", "flagged",
        "combination")

COMBINATION = ("X: mean over replicas; X_err = max(s/sqrt(K), sqrt(sum err_k^2)/K); X_spread = s "
               "(ddof 1); X_within = mean(err_k); X_consistency_p: chi2 of the K values about their "
               f"weighted mean with their own errors, K-1 dof; inconsistent: p < {P_INCONSISTENT}")


class ReplicasFailed(RuntimeError):
    """Some replicas failed; ``.result`` is the :class:`granrheo.sweep.SweepResult` (``.failures``)."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


def replica_dir(k: int) -> str:
    """The folder of replica ``k`` (0-based, seed ``run.seed + k``) inside its point's folder."""
    return f"replica-{k}"


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v) -> bool:
    return _number(v) and math.isfinite(v)


def combine_values(x, err) -> dict:
    """The combination of one key: ``{"mean", "err", "spread", "within", "p"}`` (see the module docstring).

    ``x`` and ``err`` are sequences of the K replicas' values and standard
    errors. With K = 1 the spread and the p-value are None and the error is
    the run's own.
    """
    K = len(x)
    if K == 0 or len(err) != K:
        raise ValueError("combine_values: need as many errors as values, at least one")
    mean = sum(x) / K
    within = math.sqrt(sum(e * e for e in err)) / K
    out = {"mean": mean, "within": sum(err) / K, "spread": None, "p": None, "err": within}
    if K < 2:
        return out
    s = math.sqrt(sum((v - mean) ** 2 for v in x) / (K - 1))
    out["spread"] = s
    out["err"] = max(s / math.sqrt(K), within)
    if all(e > 0 for e in err):
        from scipy.stats import chi2

        w = [1.0 / (e * e) for e in err]
        m_w = sum(wi * v for wi, v in zip(w, x)) / sum(w)
        c2 = sum(wi * (v - m_w) ** 2 for wi, v in zip(w, x))
        out["p"] = float(chi2.sf(c2, K - 1))
    return out


def _mean_list(values):
    if all(isinstance(v, list) and len(v) == len(values[0]) and all(_number(a) for a in v) for v in values):
        return [sum(col) / len(col) for col in zip(*values)]
    return None


def _combine_plain(key: str, values: list, labels: list[str], flagged: dict):
    """A key without an error: kept when equal, else combined by the rules of the module docstring."""
    first = values[0]
    if key in _BAD and all(isinstance(v, bool) for v in values):
        bad = _BAD[key]
        who = [lab for lab, v in zip(labels, values) if v == bad]
        if who:
            flagged[key] = who
        return bad if who else first
    if all(v == first for v in values) and key not in _SUMMED:
        return first
    if all(_number(v) for v in values):
        return sum(values) if key in _SUMMED else sum(values) / len(values)
    mean = _mean_list(values)
    if mean is not None:
        return mean
    if all(isinstance(v, str) for v in values):
        return "; ".join(f"{lab}: {v}" for lab, v in zip(labels, values) if v)
    if all(isinstance(v, dict) for v in values):
        return None  # nested tables are combined by the caller
    return values


def _combine_table(tables: list[dict], labels: list[str], prefix: str, pvals: dict, per: dict,
                   flagged: dict) -> dict:
    keys = [k for k in tables[0] if all(k in t for t in tables)]
    keys += [k for t in tables[1:] for k in t if k not in keys]
    stat = [k for k in keys if all(_finite(t.get(k)) and _finite(t.get(k + "_err")) for t in tables)]
    errs = {k + "_err" for k in stat}
    out = {}
    for k in keys:
        if k in errs or (not prefix and k in _OWN):
            continue
        name = prefix + k
        if k in stat:
            x = [float(t[k]) for t in tables]
            e = [float(t[k + "_err"]) for t in tables]
            c = combine_values(x, e)
            out[k], out[k + "_err"] = c["mean"], c["err"]
            out[k + "_spread"], out[k + "_within"], out[k + "_consistency_p"] = c["spread"], c["within"], c["p"]
            pvals[name] = c["p"]
            per[name] = {"value": x, "err": e}
            continue
        values = [t.get(k) for t in tables]
        if all(isinstance(v, dict) for v in values):
            out[k] = _combine_table(values, labels, name + ".", pvals, per, flagged)
        else:
            out[k] = _combine_plain(name, values, labels, flagged)
    return out


def combine_replicas(summaries: list[dict], labels: list[str] | None = None) -> dict:
    """Combine the ``summary.json`` objects of K replicas of one scene into one summary (pure).

    ``labels`` name the replicas in ``flagged`` and in joined notes (default
    ``replica-0``, ``replica-1``, ...); they become ``replica_dirs``. The
    rules are those of the module docstring. Raises ConfigError when the
    summaries are not of one scene (apart from ``run.seed``) or share a seed.
    """
    if not summaries:
        raise ConfigError("combine_replicas: no summaries")
    if not all(isinstance(s, dict) for s in summaries):
        raise ConfigError("combine_replicas: every summary must be a summary.json object")
    labels = list(labels) if labels is not None else [replica_dir(k) for k in range(len(summaries))]
    if len(labels) != len(summaries):
        raise ConfigError("combine_replicas: one label per summary")
    seeds = [_seed(s) for s in summaries]
    if None not in seeds and len(set(seeds)) < len(seeds):
        raise ConfigError(f"combine_replicas: the replicas share a seed ({seeds}); they are not independent")
    scene = _common_scene(summaries, labels, seeds)
    pvals, per, flagged = {}, {}, {}
    out = _combine_table(summaries, labels, "", pvals, per, flagged)
    if scene is not None:
        out["scene"] = scene
    if None not in seeds:
        out["seed"] = seeds[0]
    _balance_sigmas(out.get("balance"))
    out.update(replicas=len(summaries), seeds=seeds, replica_dirs=labels, flagged=flagged,
               inconsistent=[k for k, p in pvals.items() if p is not None and p < P_INCONSISTENT],
               combination=COMBINATION, per_replica=per)
    return out


def _balance_sigmas(bal) -> None:
    """The combined momentum balance's gaps in its combined joint errors (the replicas' gap sigmas are
    not averaged); ``closes`` stays false when one replica's balance is open (``flagged``)."""
    if not isinstance(bal, dict):
        return
    for q in ("S", "P"):
        gap, err = bal.get(q + "_gap"), bal.get(q + "_gap_err")
        if _finite(gap) and _finite(err) and err > 0:
            bal[q + "_gap_sigma"] = gap / err


def _seed(s: dict):
    scene = s.get("scene")
    if isinstance(scene, dict) and isinstance(scene.get("run"), dict) and _number(scene["run"].get("seed")):
        return int(scene["run"]["seed"])
    return int(s["seed"]) if _number(s.get("seed")) else None


def _common_scene(summaries, labels, seeds):
    import copy

    scenes = [s.get("scene") for s in summaries]
    if not all(isinstance(sc, dict) for sc in scenes):
        return None
    from .dem.scene import comparable

    def unseeded(sc):   # the scene as comparisons see it (keys that act only in other flows dropped)
        sc = comparable(sc)
        sc.pop("name", None)
        if isinstance(sc.get("run"), dict):
            sc["run"].pop("seed", None)
            sc["run"].pop("checkpoint_every_s", None)
        return sc

    base = unseeded(scenes[0])
    for lab, sc in zip(labels[1:], scenes[1:]):
        diff = first_difference(base, unseeded(sc))
        if diff:
            key, a, b = diff
            raise ConfigError(f"combine_replicas: {lab} is a run of another scene ({key} = {b!r} there, "
                              f"{a!r} in {labels[0]}); replicas differ only in run.seed")
    return copy.deepcopy(scenes[0])


def warnings(summary: dict) -> list[str]:
    """The warning lines of a combined summary: inconsistent keys, replicas not steady or intermittent."""
    out = []
    bad = summary.get("inconsistent") or []
    if bad:
        out.append(f"the replicas scatter more than their errors allow (chi2 p < {P_INCONSISTENT}) in: "
                   + ", ".join(f"{k} (p = {_p(summary, k):.2g})" for k in bad))
    for key, what in (("steady", "not steady"), ("intermittent", "intermittent"), ("localised", "localised"),
                      ("balance.closes", "without a closed momentum balance")):
        who = (summary.get("flagged") or {}).get(key)
        if who:
            out.append(f"{', '.join(who)} {'is' if len(who) == 1 else 'are'} {what}"
                       + (" (the point is not steady)" if key == "steady" else ""))
    return out


def _p(summary: dict, dotted: str) -> float:
    node = summary
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.get(p, {})
    v = node.get(parts[-1] + "_consistency_p")
    return float(v) if _number(v) else math.nan


def run_replicas(scene, replicas: int, out=None, workers: int | None = None, dask: str | None = None,
                 quiet: bool = True, sets=(), progress: bool | None = None) -> dict:
    """Run ``replicas`` independent copies of ``scene`` and return the combined summary (also ``out/summary.json``).

    ``scene`` and ``sets`` as for :func:`granrheo.run_scene` (``out`` defaults
    to ``runs/<scene name>``); ``workers`` / ``dask`` as for
    :func:`granrheo.run_sweep`. Raises ConfigError on bad input before
    anything runs, :class:`ReplicasFailed` when a replica failed (the others
    are kept: rerun to retry it) and :class:`granrheo.sweep.SweepInterrupted`
    on SIGINT / SIGTERM.
    """
    from .sweep import run_replicated_scene

    res = run_replicated_scene(scene, replicas, out, workers=workers, dask=dask, quiet=quiet, sets=sets,
                               progress=progress)
    if res.failures:
        raise ReplicasFailed(f"{len(res.failures)} of {replicas} replicas failed: "
                             + "; ".join(f"{f['folder']}: {f['reason']}" for f in res.failures), res)
    return res.summaries[0]
