"""The order in which a sweep hands its tasks to the workers (``granrheo.sweep.plan_order``), on tasks of
given costs (``point_cost`` replaced by each fake scene's ``cost``): list scheduling, as the pool does it."""

from pathlib import Path
from types import SimpleNamespace

import pytest

from granrheo import sweep
from granrheo.sweep import Point, estimated_span, plan_order


def _task(name, cost, extra=False, I=0.1):
    return Point({}, {}, name, Path(name), SimpleNamespace(cost=float(cost), drive=SimpleNamespace(I=I)), extra=extra)


@pytest.fixture(autouse=True)
def costs(monkeypatch):
    monkeypatch.setattr(sweep, "point_cost", lambda scene: scene.cost)


def test_estimated_span_is_list_scheduling_with_the_callers_work_after_the_points():
    """Two workers take 10, 1, 1 then an extra run of 10: the extra starts at 2 on the second worker and
    ends at 12; 3 of the caller's work after the points (done at 10) run beside it on the free core (done
    at 13); 4 of it on one worker, beside the extra run (10 left at 12), share the core at half speed
    each: both end at 12 + 8 = 20, then the extra's last 6 alone (26)."""
    order = [_task("a", 10), _task("b", 1), _task("c", 1), _task("x", 10, extra=True)]
    assert estimated_span(order, 2) == 12.0
    assert estimated_span(order, 2, points_done_cost=3.0) == 13.0
    assert estimated_span(order, 1) == 22.0
    assert estimated_span(order, 1, points_done_cost=4.0) == pytest.approx(26.0)


def test_a_long_extra_run_starts_among_the_points_where_that_ends_the_sweep_earlier():
    """Points 10, 1, 1 and an extra run of 10 on two workers: after the points it would end at 12, started
    with the longest point at 11 (the two short points then share the workers): ``plan_order`` merges it.
    On one worker every order ends at 22, and the points come first (the caller's work starts earliest)."""
    tasks = [_task("b", 1), _task("a", 10), _task("x", 10, extra=True), _task("c", 1)]
    assert [t.name for t in plan_order(tasks, 2, extra_last=True)] == ["a", "x", "b", "c"]
    assert estimated_span(plan_order(tasks, 2, extra_last=True), 2) == 11.0
    assert [t.name for t in plan_order(tasks, 1, extra_last=True)] == ["a", "b", "c", "x"]
    assert [t.name for t in plan_order(tasks, 2)] == ["a", "x", "b", "c"]   # costliest first, all together


def test_short_extra_runs_stay_after_the_points():
    """The quick preset's tasks (their wall times in seconds, granrheo 0.1.0, 2026-12-17: points 34, 21,
    9.3, 4.8, 3.5, 2.8; flows 24, 9.3, 8.7) with 10 of the caller's work (the fit, the solves and the
    comparisons: 10 CPU-s): the chosen order ends no later than any other of the candidates (the k
    costliest flows merged, k = 0-3), the chute (24) starts with the first point, and the two short flows
    come after every point, while the caller's work runs."""
    pts = [_task(f"p{c}", c) for c in (34, 21, 9.3, 4.8, 3.5, 2.8)]
    flows = [_task(f"f{c}", c, extra=True) for c in (24, 9.3, 8.7)]
    order = plan_order(pts + flows, 2, extra_last=True, points_done_cost=10.0)
    span = estimated_span(order, 2, 10.0)
    for k in range(4):
        merged = sorted(pts + flows[:k], key=lambda t: (-t.scene.cost, t.extra)) + flows[k:]
        assert span <= estimated_span(merged, 2, 10.0)
    names = [t.name for t in order]
    assert names[:2] == ["p34", "f24"]
    assert max(names.index(p.name) for p in pts) < min(names.index("f9.3"), names.index("f8.7"))
