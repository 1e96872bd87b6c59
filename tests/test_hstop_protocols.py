"""The h_stop(theta) scan of benchmarks/nonlocal_flows.py: outcomes, brackets, implied A (issue 12, item 4).

On synthetic rows (no DEM): a run is ``stopped``, ``flowing`` or ``unresolved``; an unresolved run is no
side of a bracket; a layer at rest at the end of its averaging is stopped even when the simulation called
it steady, and a steady layer averaged over less than ``CONFIRM_STRAIN`` is unresolved; a thinner flowing layer below a stopped one makes the band between them the bracket (bistable);
the A implied by the linearised stopping depth inverts ``linearised_hstop``; one A fits angles that agree
and not angles that do not. The DEM side (a flowing start that stops and one that keeps flowing) is
``test_flow_start_stops_below_and_flows_above``.
"""

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import nonlocal_flows as nf  # noqa: E402
import nonlocal_report as nr  # noqa: E402


def row(angle, h, what, start="flow", end_speed=None):
    r = {"angle_deg": angle, "n": int(20 * h), "h": h, "start": start, "stopped": what == "stopped",
         "steady": what in ("flowing", "steady at rest"), "Fr": 0.25 * h / 5.0, "cpu_s": 1.0}
    if what == "steady at rest":
        r["end_speed"] = 1e-6
    elif end_speed is not None:
        r["end_speed"] = end_speed
    return r


def test_outcomes():
    assert nf.outcome(row(17, 5, "stopped")) == "stopped"
    assert nf.outcome(row(17, 5, "flowing", end_speed=0.3)) == "flowing"
    assert nf.outcome(row(17, 5, "unresolved")) == "unresolved"
    # the transient called it steady on the window it came to rest in; its averaging is at rest
    assert nf.outcome(row(17, 5, "steady at rest")) == "stopped"
    # steady but averaged over less than CONFIRM_STRAIN: not yet a flow that persists
    assert nf.outcome({**row(17, 5, "flowing"), "strain_averaged": 5.0}) == "unresolved"
    assert nf.outcome({**row(17, 5, "flowing"), "strain_averaged": nf.CONFIRM_STRAIN}) == "flowing"


def test_bracket_and_unresolved_runs():
    rows = [row(17, 4, "stopped"), row(17, 4.7, "steady at rest"), row(17, 5.7, "flowing"), row(17, 8.5, "flowing"),
            row(16, 10, "stopped"), row(16, 14, "unresolved"), row(16, 20, "flowing"),
            row(15, 20, "stopped"), row(15, 39, "unresolved")]
    t = nf.hstop_table(rows)
    assert (t[17]["h_lo"], t[17]["h_hi"]) == (4.7, 5.7)
    assert t[17]["h_stop"] == pytest.approx(math.sqrt(4.7 * 5.7))
    assert t[17]["h_stop_err"] == pytest.approx(0.5)
    assert not t[17]["bistable"] and t[17]["unresolved"] == []
    # the unresolved 14 d layer is inside the bracket, which rests on the resolved runs
    assert (t[16]["h_lo"], t[16]["h_hi"]) == (10, 20) and t[16]["unresolved"] == [14]
    assert t[16]["unresolved_in_bracket"]
    # every resolved layer stopped; the unresolved 39 d one is no flowing side: no h_stop, flagged
    assert t[15]["h_stop"] is None and t[15]["h_lo"] == 20 and t[15]["h_hi"] is None
    assert t[15]["unresolved_in_bracket"]
    # the flow rule takes the flowing runs only (5.7 and 8.5 d at 17 deg, 20 d at 16 deg)
    assert nf.flow_rule(rows, t)["n_runs"] == 3


def test_bistable_band_is_the_bracket():
    t = nf.hstop_table([row(17.5, 4.2, "flowing", "prepared"), row(17.5, 5.9, "stopped", "prepared")])[17.5]
    assert t["bistable"] and (t["h_lo"], t["h_hi"]) == (4.2, 5.9)


def test_implied_A_inverts_the_linearised_depth_and_one_A_tests_consistency():
    mu_s, A = 0.246, 0.5
    angles = (16.0, 17.0, 18.0)
    hs = {a: nr.linearised_hstop(A, mu_s, a) for a in angles}
    table = {a: {"h_lo": 0.9 * h, "h_hi": 1.1 * h, "h_stop": h, "h_stop_err": 0.05 * h} for a, h in hs.items()}
    table[15.0] = {"h_lo": 30.0, "h_hi": None, "h_stop": None, "h_stop_err": None}
    table[13.0] = {"h_lo": 30.0, "h_hi": None, "h_stop": None, "h_stop_err": None}  # below atan(mu_s)
    imp = nr.implied_A(table, mu_s)
    assert 13.0 not in imp
    for a in angles:
        assert imp[a]["A"] == pytest.approx(A)
    assert imp[15.0]["A_min"] == pytest.approx(30.0 * math.sqrt(math.tan(math.radians(15)) - mu_s) / (math.pi / 2))
    one = nr.one_A(imp)
    assert one["A"] == pytest.approx(A) and one["chi2_dof"] < 1e-12
    # the 30 d layer that stopped at 15 deg asks for A >= 1.4: the common A of the others violates it
    assert not one["bounds_ok"]
    # h_stop growing twice as fast as the linearised form towards low angles: no common A
    table[16.0] = dict(table[16.0], h_stop=2 * hs[16.0], h_stop_err=0.1 * hs[16.0])
    assert nr.one_A(nr.implied_A(table, mu_s))["chi2_dof"] > 10


def test_flow_start_stops_below_and_flows_above(tmp_path):
    """A 4.2 d layer (n = 80) flowing steadily at 20 deg, continued at 15 deg, comes to rest; continued at
    18 deg it keeps flowing through CONFIRM_STRAIN. Both are far from their stopping depth (granrheo 0.1.0,
    2026-12-18, ``python benchmarks/nonlocal_flows.py run --start flow``): at 15 deg the flowing starts of
    every depth up to 39 d stop, at 18 deg a 3.2 d layer still flows through 60 strain; the 4.2 d one at
    u_mean / sqrt(g h) = 0.34, far above the rest threshold (REST_SPEED = 1e-3). A continuation that kept
    the donor's 20 deg gravity would not stop at 15 deg, so the test fails when the angle is not turned."""
    r15 = nf._run_one(tmp_path, "flow", 15.0, 80)
    r18 = nf._run_one(tmp_path, "flow", 18.0, 80)
    assert r15["outcome"] == "stopped", r15
    assert r18["outcome"] == "flowing" and r18["Fr"] > 0.1, r18
    assert r18["strain_averaged"] >= nf.CONFIRM_STRAIN - 1e-6
    # the continued run starts from the donor's steady state, not from a deposit
    import json

    summ = json.loads((tmp_path / "flow" / "a18" / "n80" / "summary.json").read_text())
    assert summ["gravity_start"]["from"] == "flow" and summ["gravity_start"]["donor_angle_deg"] == nf.DONOR_ANGLE
    # Simulation.from_flow refuses a donor that is not the same flow at another angle, naming the key
    import pytest

    from granrheo.config import ConfigError
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation

    other = load_scene(nf.SCENE, nf._sets(110) + ["geometry.angle_deg=18"])
    with pytest.raises(ConfigError, match="geometry"):
        Simulation.from_flow(other, None, tmp_path / "donor" / "a20" / "n80")

