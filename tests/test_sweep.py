"""granrheo sweep: points and folders, parallel runs, resume after SIGKILL / SIGINT / a dead worker, failures, dask.

The scene (tests/sweep_scene.toml) is a tiny plane-shear cell: a point takes 0.6 s (I = 0.2) to
3 s (I = 0.02) once numba's cache is loaded, so that the slow point is still running (with a
checkpoint every second) when the fast one has finished.
"""

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from granrheo import cli
from granrheo.sweep import TIMING_KEYS, plan_sweep, run_sweep, sweep_points

SLOW, FAST = "I=0.02", "I=0.2"
POINTS = sweep_points(I=[0.2, 0.02])  # given out of order on purpose: sweep.json is sorted by I


@pytest.fixture(scope="session")
def scene(repo_root):
    return repo_root / "tests" / "sweep_scene.toml"


@pytest.fixture(scope="module")
def reference(tmp_path_factory, scene):
    """An uninterrupted 2-point sweep with 2 workers."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    res = run_sweep(scene, POINTS, out, workers=2)
    return out, res


def physics(summaries):
    """The summaries without the keys that time the machine."""
    return [{k: v for k, v in s.items() if k not in TIMING_KEYS} for s in summaries]


def load(path):
    return json.loads(path.read_text())


def sweep_cmd(scene, out, *extra, I="0.2,0.02", quiet=True):
    return [sys.executable, "-m", "granrheo.cli", "sweep", str(scene), "--I", I, "--out", str(out),
            *(["--quiet"] if quiet else []), *extra]


def wait_for(cond, p, what, timeout=120):
    deadline = time.time() + timeout
    while not cond():
        if p.poll() is not None:
            raise AssertionError(f"the sweep ended (rc {p.returncode}) before {what}: {p.stderr.read()}")
        if time.time() > deadline:
            raise AssertionError(f"timeout waiting for {what}")
        time.sleep(0.05)


def running_unfinished(folder):
    return (folder / "checkpoint.npz").exists() and not (folder / "summary.json").exists()


# --------------------------------------------------------------------------- points and folders
def test_points_are_the_product_with_readable_folder_names(scene, tmp_path):
    pts = sweep_points(I=[0.01, 0.1], over={"material.mu": [0, 0.4]})
    assert pts == [{"material.mu": 0, "drive.I": 0.01}, {"material.mu": 0, "drive.I": 0.1},
                   {"material.mu": 0.4, "drive.I": 0.01}, {"material.mu": 0.4, "drive.I": 0.1}]
    plan = plan_sweep(scene, pts, tmp_path / "s", sets=["geometry.n=90"])
    assert [p.name for p in plan] == ["material.mu=0.0,I=0.01", "material.mu=0.0,I=0.1",
                                      "material.mu=0.4,I=0.01", "material.mu=0.4,I=0.1"]
    assert all(p.scene.geometry.n == 90 and p.status == "new" for p in plan)
    assert [p.scene.material.mu for p in plan] == [0.0, 0.0, 0.4, 0.4]
    # the name is made from the validated value: 1e-2 and 0.010 are the same point
    assert plan_sweep(scene, sweep_points(I=[1e-2]), tmp_path / "s")[0].name == "I=0.01"
    assert not (tmp_path / "s").exists()  # planning writes nothing


def test_two_point_sweep_in_order_of_I(reference):
    out, res = reference
    assert res.failures == [] and not res.interrupted
    sweep = load(out / "sweep.json")
    assert sweep == res.summaries
    assert [s["I_target"] for s in sweep] == [0.02, 0.2]
    # each entry is its folder's summary.json, unchanged, plus the folder's name
    assert sweep[0] == dict(load(out / SLOW / "summary.json"), run_dir=SLOW)
    assert sweep[1] == dict(load(out / FAST / "summary.json"), run_dir=FAST)
    # physics: the measured central I follows the target, and the flow is sheared and dense
    assert sweep[0]["I"] < sweep[1]["I"]
    assert all(0.5 < s["nu"] < 0.85 and s["mu_eff"] > 0.1 for s in sweep)
    pts = load(out / "sweep_points.json")
    assert [p["folder"] for p in pts["points"]] == [FAST, SLOW]  # the order given
    assert pts["points"][1]["point"] == {"drive.I": 0.02}
    assert pts["points"][1]["scene"] == sweep[0]["scene"]
    assert load(out / "failures.json") == []
    assert not (out / SLOW / ".running").exists()


def test_rerun_skips_finished_points(reference, tmp_path, scene):
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    mtime = (out / SLOW / "summary.json").stat().st_mtime_ns
    res = run_sweep(scene, POINTS, out, workers=2, sets=["run.checkpoint_every_s=30"])  # no effect on results
    assert sorted(res.skipped) == [SLOW, FAST] and res.resumed == []
    assert (out / SLOW / "summary.json").stat().st_mtime_ns == mtime
    assert load(out / "sweep.json") == reference[1].summaries


# --------------------------------------------------------------------------- no lost work
def test_sigkill_of_the_process_group_then_resume(reference, tmp_path, scene, repo_root):
    out = tmp_path / "sweep"
    p = subprocess.Popen(sweep_cmd(scene, out, "--workers", "2"), cwd=repo_root, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        wait_for(lambda: (out / FAST / "summary.json").exists() and running_unfinished(out / SLOW), p,
                 "one point finished and the other checkpointed")
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    assert running_unfinished(out / SLOW), "the slow point finished before the kill: test inconclusive"
    mtime = (out / FAST / "summary.json").stat().st_mtime_ns
    res = run_sweep(scene, POINTS, out, workers=2)
    assert res.skipped == [FAST] and res.resumed == [SLOW] and res.failures == []
    assert (out / FAST / "summary.json").stat().st_mtime_ns == mtime
    # continued from the checkpoint, bit-identically: only the timing differs from the uninterrupted sweep
    assert physics(load(out / "sweep.json")) == physics(reference[1].summaries)


def test_sigint_checkpoints_exits_130_and_resumes(reference, tmp_path, scene, repo_root):
    out = tmp_path / "sweep"
    p = subprocess.Popen(sweep_cmd(scene, out, "--workers", "2"), cwd=repo_root, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    wait_for(lambda: running_unfinished(out / SLOW), p, "a checkpoint of the slow point")
    p.send_signal(signal.SIGINT)  # to the sweep only: it stops its workers
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, stderr
    assert "rerun the same command to resume" in stderr and len(stderr.strip().splitlines()) == 1
    assert f"wrote {out / 'sweep.json'}" in stdout
    assert running_unfinished(out / SLOW)
    assert not (out / SLOW / ".running").exists()  # the worker stopped cleanly
    finished = [s["I_target"] for s in load(out / "sweep.json")]
    assert finished == ([0.2] if (out / FAST / "summary.json").exists() else [])
    res = run_sweep(scene, POINTS, out, workers=2)
    assert SLOW in res.resumed and res.failures == []
    assert physics(load(out / "sweep.json")) == physics(reference[1].summaries)


def test_dead_worker_is_a_failure_of_its_point_only(reference, tmp_path, scene, repo_root):
    """A worker killed under a point fails that point; the pool's other running point is continued."""
    out = tmp_path / "sweep"
    p = subprocess.Popen(sweep_cmd(scene, out, "--workers", "2", I="0.2,0.02,0.03", quiet=False), cwd=repo_root,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # the two slowest points (lowest I) start first
        wait_for(lambda: running_unfinished(out / SLOW) and (out / SLOW / ".running").exists()
                 and (out / "I=0.03" / ".running").exists(), p, "the two slow points running")
        assert not (out / FAST).exists()
        os.kill(int((out / SLOW / ".running").read_text()), signal.SIGKILL)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 1, stderr
    assert "point I=0.02 failed: the worker process died (killed by SIGKILL)" in stderr
    # the broken pool stopped the other running point, which checkpointed and was continued, unless that
    # (tiny, ~1 s) point finished before the pool noticed the death: both end with it finished
    assert ("2/3 points finished, 1 resumed from checkpoints (I=0.03), 1 failed" in stdout
            or "2/3 points finished, 1 failed" in stdout), stdout
    assert load(out / "failures.json") == [
        {"point": {"drive.I": 0.02}, "folder": SLOW,
         "reason": "the worker process died (killed by SIGKILL); rerun to continue from the last checkpoint"}]
    assert [s["I_target"] for s in load(out / "sweep.json")] == [0.03, 0.2]
    # a rerun retries the failed point from its checkpoint
    res = run_sweep(scene, sweep_points(I=[0.2, 0.02, 0.03]), out, workers=2)
    assert res.resumed == [SLOW] and res.failures == [] and load(out / "failures.json") == []
    sweep = load(out / "sweep.json")
    assert [s["I_target"] for s in sweep] == [0.02, 0.03, 0.2]
    assert physics([sweep[0], sweep[2]]) == physics(reference[1].summaries)


def test_workers_stop_when_the_sweep_is_killed(tmp_path, scene, repo_root):
    """SIGKILL of the sweep process alone: its worker checkpoints and exits instead of running on."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "granrheo.cli", "sweep", str(scene), "--I", "0.02", "--strain", "30",
           "--workers", "1", "--out", str(out), "--quiet"]
    p = subprocess.Popen(cmd, cwd=repo_root, stderr=subprocess.PIPE, text=True, start_new_session=True)
    wait_for(lambda: running_unfinished(out / SLOW) and (out / SLOW / ".running").exists(), p,
             "a checkpoint")
    pid = int((out / SLOW / ".running").read_text())
    p.kill()
    p.wait()
    t_kill = time.time()
    try:
        deadline = time.time() + 20
        while _alive(pid) and time.time() < deadline:
            time.sleep(0.1)
        assert not _alive(pid), "the worker survived its sweep"
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    assert not (out / SLOW / "summary.json").exists()   # it did not run the point to its end
    assert not (out / SLOW / ".running").exists()       # it left through the checkpoint path
    assert (out / SLOW / "checkpoint.npz").stat().st_mtime > t_kill - 1.5


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# --------------------------------------------------------------------------- failures and bad input
def test_failing_point_is_reported_and_the_others_finish(tmp_path, scene, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene), "--I", "0.2", "--over", "run.max_steps=0,20000", "--workers", "2",
            "--out", str(out), "--quiet"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    bad = "run.max_steps=20000,I=0.2"
    assert f"point {bad} failed: run stopped" in err and "run.max_steps = 20000 reached" in err
    fails = load(out / "failures.json")
    assert len(fails) == 1 and fails[0]["folder"] == bad
    assert fails[0]["point"] == {"run.max_steps": 20000, "drive.I": 0.2}
    assert "run.max_steps = 20000 reached" in fails[0]["reason"] and "\n" not in fails[0]["reason"]
    assert "Traceback" in (out / bad / "error.txt").read_text()
    sweep = load(out / "sweep.json")
    assert len(sweep) == 1 and sweep[0] == dict(load(out / "run.max_steps=0,I=0.2" / "summary.json"),
                                                run_dir="run.max_steps=0,I=0.2")
    # a rerun retries the failed point (and fails the same way: the run is deterministic)
    assert cli.main(argv) == 1
    assert load(out / "failures.json") == fails


def test_changed_scene_on_rerun_is_refused(reference, tmp_path, scene, capsys):
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    rc = cli.main(["sweep", str(scene), "--I", "0.2,0.02", "--set", "material.mu=0.3", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert str(out / FAST) in err and "material.mu = 0.4 there, 0.3 now" in err
    # an unfinished point of another scene: refused too, with the way out
    (out / SLOW / "summary.json").unlink()
    rc = cli.main(["sweep", str(scene), "--I", "0.02", "--strain", "2", "--set", "run.seed=7", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert str(out / SLOW) in err and "unfinished run" in err and "run.seed" in err and "delete" in err


@pytest.mark.parametrize("args, words", [
    (["--I", "0.1", "--over", "material.muu=0,1"], ["unknown key material.muu"]),
    (["--I", "0.1", "--set", "geometry.nn=3"], ["unknown key geometry.nn"]),
    (["--I", ""], ["--I", "no values"]),
    (["--I", "0.1,abc"], ["--I", "'abc' is not a number"]),
    (["--I", "0.1", "--over", "material.mu=a,b"], ["material.mu", "expected a number"]),
    (["--I", "0.1", "--over", "material.mu=-1"], ["material.mu", "out of range"]),
    (["--I", "20"], ["drive.I", "out of range"]),
    (["--I", "0.1,0.1"], ["same values"]),
    (["--I", "0.1", "--set", "drive.I=0.2"], ["drive.I", "both swept and set"]),
    (["--I", "0.1", "--over", "drive.I=0.2"], ["drive.I", "swept twice"]),
    ([], ["nothing to sweep"]),
    (["--I", "0.1", "--workers", "0"], ["--workers"]),
])
def test_bad_input_is_one_line_and_runs_nothing(tmp_path, scene, capsys, args, words):
    out = tmp_path / "sweep"
    rc = cli.main(["sweep", str(scene), "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("granrheo sweep: error:"), err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_dask_without_distributed_says_how_to_install(tmp_path, scene, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    rc = cli.main(["sweep", str(scene), "--I", "0.1", "--dask", "tcp://127.0.0.1:1", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install granrheo[dask]" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- dask
def test_dask_sweep_equals_the_process_pool_one(reference, tmp_path, scene):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:
        res = run_sweep(scene, POINTS, tmp_path / "sweep", dask=cluster.scheduler_address)
    assert res.failures == []
    assert physics(load(tmp_path / "sweep" / "sweep.json")) == physics(reference[1].summaries)


# --------------------------------------------------------------------------- order, targets, handover
def test_points_start_costliest_first(scene, tmp_path):
    """The cost model (point_cost) orders the points: the cost grows with n and with the strain, and at
    fixed strain falls with I (the strain rate); a point with a tight target error counts the strain
    that target needs."""
    from granrheo.sweep import point_cost, start_order

    pts = [{"geometry.n": n, "run.strain": e, "drive.I": I} for n in (80, 160) for e in (1.0, 4.0)
           for I in (0.2, 0.05)]
    plan = plan_sweep(scene, pts, tmp_path / "s")
    cost = {p.name: point_cost(p.scene) for p in plan}
    order = [p.name for p in start_order(plan)]
    assert order[0] == "geometry.n=160,run.strain=4.0,I=0.05" and order[-1] == "geometry.n=80,run.strain=1.0,I=0.2"
    assert [cost[n] for n in order] == sorted(cost.values(), reverse=True)
    a, b = (point_cost(p.scene) for p in plan[:2])            # n = 80, strain 1, I = 0.2 and 0.05
    assert 2.0 < b / a < 4.0                                   # 1/I at fixed strain, less the preparation
    c = point_cost(plan[4].scene)                              # n = 160, strain 1, I = 0.2
    assert c / a == pytest.approx(2.0 * plan[0].scene.dt / plan[4].scene.dt)
    tight, loose = (plan_sweep(scene, [{"drive.I": 0.1}], tmp_path / "t",
                               sets=["run.strain=0", f"run.target_error={E}"])[0] for E in (0.001, 0.1))
    assert point_cost(tight.scene) > point_cost(loose.scene)
    # equal costs: lowest I first (the order of the sweep before the cost model)
    assert [p.I for p in start_order(plan_sweep(scene, sweep_points(I=[0.2, 0.02]), tmp_path / "u"))] == [0.02, 0.2]


def test_target_error_per_point_and_resume(scene, tmp_path):
    """run.target_error as a key of each point: not in the folder names, each point averages until its
    own target; a rerun with the same targets skips both, one with a tighter target for one point
    continues that point from its checkpoint (averaging on until the new target) and skips the other."""
    sets = ["run.strain=0", "run.max_strain=6", "measure.fabric=false"]
    pts = [{"drive.I": 0.2, "run.target_error": 0.05}, {"drive.I": 0.1, "run.target_error": 0.05}]
    out = tmp_path / "sweep"
    res = run_sweep(scene, pts, out, workers=2, sets=sets)
    assert res.failures == [] and sorted(p.name for p in res.points) == ["I=0.1", "I=0.2"]
    first = {s["run_dir"]: s for s in res.summaries}
    for s in first.values():
        assert s["scene"]["run"]["target_error"] == 0.05 and s["mu_eff_err"] <= 0.05
    assert run_sweep(scene, pts, out, workers=2, sets=sets).skipped == ["I=0.2", "I=0.1"]
    tight = first["I=0.1"]["mu_eff_err"] * 0.8
    pts[1]["run.target_error"] = tight
    res = run_sweep(scene, pts, out, workers=2, sets=sets)
    assert res.skipped == ["I=0.2"] and res.resumed == ["I=0.1"]
    again = {s["run_dir"]: s for s in res.summaries}
    assert again["I=0.2"] == first["I=0.2"]
    s = again["I=0.1"]
    assert s["scene"]["run"]["target_error"] == tight
    assert s["n_samples"] > first["I=0.1"]["n_samples"]
    assert s["mu_eff_err"] <= tight or s["strain_averaged_nominal"] >= 6.0 - 1e-9


def test_command_line_targets(scene, tmp_path, capsys):
    from granrheo.commands.sweep import parse_targets, with_targets

    assert parse_targets("0.01", [0.1, 0.2]) == [0.01]
    assert with_targets(sweep_points(I=[0.1, 0.2]), [0.02, 0.01], [0.1, 0.2]) == [
        {"drive.I": 0.1, "run.target_error": 0.02}, {"drive.I": 0.2, "run.target_error": 0.01}]
    for bad, words in (("0.01,0.02,0.03", "--I has 2"), ("-1", "not a positive number"), ("x", "not a positive")):
        rc = cli.main(["sweep", str(scene), "--I", "0.1,0.2", "--target-error", bad, "--out", str(tmp_path / "s")])
        err = capsys.readouterr().err
        assert rc == 2 and words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_idle_core_is_handed_to_the_last_running_point(scene, tmp_path, monkeypatch):
    """Two points on two workers: when the fast one has finished, the slow one checkpoints, returns and
    is resumed from its checkpoint (handover_min_n = 0 lets this 80-grain cell qualify). The resumed
    point is given one thread here (``_handover_threads``): two threads on an 80-grain cell run about ten
    times slower than one (the parallel regions' start-up against a 2 us step), and far slower on a
    loaded machine; the switch to the threaded variant is the next test's."""
    from granrheo import sweep as sweep_module

    monkeypatch.setattr(sweep_module, "_handover_threads", lambda idle: 1)
    pts = sweep_points(I=[0.2, 0.02])
    res = run_sweep(scene, pts, tmp_path / "sweep", workers=2, sets=["run.strain=3"], handover_min_n=0)
    assert res.failures == [] and res.handed_over == [SLOW]
    s = {x["run_dir"]: x for x in res.summaries}
    assert 0.5 < s[SLOW]["nu"] < 0.85 and s[SLOW]["mu_eff"] > 0.1
    assert s[SLOW]["strain_averaged_nominal"] >= 3.0 - 1e-9


def test_which_point_gets_the_idle_core(scene, tmp_path):
    """The costliest running point with at least handover_min_n grains, once; none below the default
    threshold (two threads are slower than one below n ~ 3000)."""
    from granrheo.sweep import HANDOVER_MIN_N, _hand_over

    class Runner:
        def __init__(self, points, idle):
            self.running, self.idle, self.asked = {k: p for k, p in enumerate(points)}, idle, []

        def free(self):
            return self.idle

        def yield_point(self, point):
            self.asked.append(point.name)
            return True

    plan = plan_sweep(scene, sweep_points(I=[0.2, 0.02, 0.05]), tmp_path / "s")
    r, handed = Runner(plan, 1), {}
    _hand_over(r, handed, 0)
    assert r.asked == [SLOW] and handed == {SLOW: min(2, os.cpu_count() or 1)}
    _hand_over(r, handed, 0)                      # once per point: the next costliest
    assert r.asked == [SLOW, "I=0.05"]
    r = Runner(plan, 1)
    _hand_over(r, {}, HANDOVER_MIN_N)             # 80 grains: below the default threshold
    _hand_over(Runner(plan, 0), {}, 0)            # no idle core
    _hand_over(r, {}, None)                       # handover off
    assert r.asked == [] and HANDOVER_MIN_N > plan[0].scene.n_flowing


def test_a_point_resumed_with_threads_goes_on_threaded(scene, tmp_path):
    """run_point(threads=2) on a finished point extended past what it averaged (a longer run.strain): the run
    continues on the two-thread variant of its system (in its checkpoint), says so in its notes, and
    keeps its scene (run.threads = 1)."""
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import load_run
    from granrheo.sweep import run_point

    sc = load_scene(scene, ["drive.I=0.2", "run.strain=0.5", "run.transient_strain=0.5"])
    folder = tmp_path / "p"
    kind, first, how = run_point(sc.to_dict(), str(folder))
    assert kind == "ok" and how == "new" and "threads" not in first["notes"]
    # the averaging ends on a whole sample past run.strain, with the strain recounted from the measured
    # rate: a longer run.strain goes past what the first run averaged
    strain = round(first["strain_averaged"] + 0.05, 6)
    longer = load_scene(scene, ["drive.I=0.2", f"run.strain={strain}", "run.transient_strain=0.5"])
    kind, s, how = run_point(longer.to_dict(), str(folder), threads=2)
    assert kind == "ok" and how == "resumed", s
    assert s["n_samples"] > first["n_samples"] and "went on with 2 threads" in s["notes"]
    assert s["scene"]["run"]["threads"] == 1 and s["scene"]["run"]["strain"] == strain
    assert load_run(folder / "checkpoint.npz")[1].features.threads == 2


def test_points_table_has_the_momentum_balance():
    from granrheo.sweep import points_table

    bal = {"S_gap_sigma": 1.06, "P_gap_sigma": -0.41, "closes": True}
    rows = points_table([{"run_dir": "I=0.3", "I": 0.2258, "I_err": 0.0061, "nu": 0.7423, "nu_err": 0.0011,
                          "mu_eff": 0.4922, "mu_eff_err": 0.0037, "steady": True, "balance": bal},
                         {"run_dir": "I=0.4", "I": 0.3, "steady": False,
                          "balance": dict(bal, closes=False, S_gap_sigma=4.2)},
                         {"run_dir": "chute", "I": 0.1}])
    assert rows[0].split()[:7] == ["point", "I", "nu", "mu_eff", "steady", "intermittent", "momentum"]
    assert "0.2258 ± 0.0061" in rows[1] and rows[1].endswith("closes (S +1.1, P -0.4 sigma)")
    assert rows[2].endswith("OPEN (S +4.2, P -0.4 sigma)") and rows[3].endswith("-")


def test_extra_runs_share_the_pool_and_are_not_points(scene, tmp_path):
    """``run_sweep(extra=...)`` (the pipeline's gravity flows) runs other scenes in the sweep's pool: each
    one's outcome is in ``.extra`` with its end time in ``.finish_s``; it is not in sweep.json nor in
    sweep_points.json; a rerun reads it without running it; a folder holding another scene's run is that
    run's failure, not an error of the sweep; a name clash with a point is a one-line ConfigError."""
    from granrheo.config import ConfigError
    from granrheo.dem.scene import load_scene

    other = load_scene(scene, ["drive.I=0.2", "run.seed=3"])
    out = tmp_path / "s"
    res = run_sweep(scene, sweep_points(I=[0.2]), out, workers=2, extra={"other": (other, tmp_path / "other")})
    kind, summary, how = res.extra["other"]
    assert (kind, how) == ("ok", "new") and summary["scene"]["run"]["seed"] == 3
    assert load(tmp_path / "other" / "summary.json")["steps"] == summary["steps"]
    assert [s["run_dir"] for s in load(out / "sweep.json")] == ["I=0.2"]
    regime = load(out / "sweep_regime.json")
    assert len(regime) == 1 and regime[0]["keys"] == {} and regime == res.regimes
    assert [p["folder"] for p in load(out / "sweep_points.json")["points"]] == ["I=0.2"]
    assert set(res.finish_s) == {"I=0.2", "other"} and all(t > 0 for t in res.finish_s.values())
    again = run_sweep(scene, sweep_points(I=[0.2]), out, extra={"other": (other, tmp_path / "other")})
    assert again.extra["other"][0] == "ok" and again.extra["other"][2] == "done" and again.finish_s == {}
    changed = load_scene(scene, ["drive.I=0.1"])
    res3 = run_sweep(scene, sweep_points(I=[0.2]), out, extra={"other": (changed, tmp_path / "other")})
    assert res3.extra["other"][0] == "failed" and "different scene" in res3.extra["other"][1]
    assert res3.failures == [] and res3.skipped == ["I=0.2"]
    with pytest.raises(ConfigError, match="name of a sweep point"):
        run_sweep(scene, sweep_points(I=[0.2]), out, extra={"I=0.2": (other, tmp_path / "x")})


def test_a_folder_written_before_run_gravity_start_is_still_the_same_scene(scene, tmp_path):
    """``run.gravity_start`` acts on gravity flows only: a plane-shear folder whose summary.json does not
    have the key (written before it existed) is the same finished point, while a gravity flow's table
    without it reads as ``"prepared"`` (how such runs started, the default), another scene than ``"law"``."""
    from granrheo.dem.scene import comparable, load_scene

    plan = plan_sweep(scene, sweep_points(I=[0.2]), tmp_path)
    old = plan[0].scene_dict
    del old["run"]["gravity_start"]
    plan[0].folder.mkdir(parents=True)
    (plan[0].folder / "summary.json").write_text(json.dumps({"scene": old, "steps": 1}))
    assert plan_sweep(scene, sweep_points(I=[0.2]), tmp_path)[0].status == "done"
    flow = load_scene("dem/inclined_plane.toml").to_dict()
    assert flow["run"]["gravity_start"] == "prepared"
    flow["run"]["gravity_start"] = "law"
    assert comparable(flow)["run"]["gravity_start"] == "law"
    del flow["run"]["gravity_start"]
    assert comparable(flow)["run"]["gravity_start"] == "prepared"
    assert "gravity_start" not in comparable(old)["run"]


def test_extra_last_starts_the_extra_runs_after_the_points(scene, tmp_path):
    """``extra_last=True`` (the pipeline): with one worker, the costlier extra run (I = 0.02) starts only
    after the cheap point (I = 0.2), which ends first; without it, costliest first, it starts first."""
    from granrheo.dem.scene import load_scene

    slow = load_scene(scene, ["drive.I=0.02"])
    for last, first_done in ((True, "I=0.2"), (False, "slow")):
        out = tmp_path / str(last)
        res = run_sweep(scene, sweep_points(I=[0.2]), out / "s", workers=1, extra={"slow": (slow, out / "slow")},
                        extra_last=last)
        assert min(res.finish_s, key=res.finish_s.get) == first_done


def test_hooks_run_in_the_caller_while_an_extra_run_still_runs(scene, tmp_path):
    """``on_points_done`` (the pipeline's fit and solves) is called once, when every point is finished
    and an extra run (a gravity flow) still runs, with sweep.json already written; ``on_extra_done``
    after the extra run's outcome, with that outcome. The fast point (I = 0.2, about 0.6 s) ends while
    the slow extra run (I = 0.02, about 3 s) runs on the other worker. A rerun, which runs nothing,
    calls neither hook."""
    from granrheo.dem.scene import load_scene

    slow = load_scene(scene, ["drive.I=0.02"])
    out, calls = tmp_path / "s", []

    def points_done():
        running = not (tmp_path / "slow" / "summary.json").exists()
        calls.append(("points", [e["run_dir"] for e in load(out / "sweep.json")], running))

    def extra_done(name, outcome):
        calls.append(("extra", name, outcome[0], outcome[1]["steps"]))

    def go():
        return run_sweep(scene, sweep_points(I=[0.2]), out, workers=2, extra={"slow": (slow, tmp_path / "slow")},
                         on_points_done=points_done, on_extra_done=extra_done)

    res = go()
    steps = load(tmp_path / "slow" / "summary.json")["steps"]
    assert res.finish_s["I=0.2"] < res.finish_s["slow"]
    assert calls == [("points", ["I=0.2"], True), ("extra", "slow", "ok", steps)]
    assert res.extra["slow"][0] == "ok" and [s["run_dir"] for s in load(out / "sweep.json")] == ["I=0.2"]
    calls.clear()
    go()
    assert calls == []


def test_flow_regime_names_where_the_flow_becomes_intermittent():
    """The sweep table and sweep.json name the lowest-I point that is steady and not intermittent and the
    highest-I point that is intermittent (by target I), with their measured I; None where there is none."""
    from granrheo.sweep import flow_regime, points_table

    def s(I, steady, inter):
        return {"run_dir": f"I={I}", "I_target": I, "I": 0.6 * I, "steady": steady, "intermittent": inter,
                "nu": 0.8, "mu_eff": 0.3}

    pts = [s(0.001, True, True), s(0.003, False, True), s(0.01, False, False), s(0.02, True, False),
           s(0.1, True, False)]
    r = flow_regime(pts)
    assert r == {"lowest_steady_I": pytest.approx(0.012), "lowest_steady_point": "I=0.02",
                 "highest_intermittent_I": pytest.approx(0.0018), "highest_intermittent_point": "I=0.003"}
    table = points_table(pts)
    assert "intermittent" in table[0]
    assert table[-2].startswith("steady, not intermittent down to point I=0.02 (measured I = 0.012)")
    assert table[-1] == "intermittent up to point I=0.003 (measured I = 0.0018)"
    none = flow_regime([s(0.1, True, False)])
    assert none["highest_intermittent_point"] is None and points_table([s(0.1, True, False)])[-1] == \
        "no point is intermittent"
    assert flow_regime([])["lowest_steady_point"] is None


def test_gravity_flow_costs_follow_the_measured_order():
    """The cost model puts the gravity flows of both presets in the order of their measured particle-steps
    (granrheo 0.1.0, 2026-12-17, ``benchmarks/pipeline_cost.py``: quick inclined plane 2.0e8, shear with
    gravity 2.7e8, vertical chute 5.5e8; paper 6.7e8, 5.1e8, 1.32e9) and within 30 % of them (it counts
    the transient windows these flows took, ``TRANSIENT_GRAVITY``: the remaining differences are their
    seed-to-seed scatter, 31-35 windows for the quick incline, and the windows' length)."""
    from granrheo import presets
    from granrheo.dem.scene import load_scene
    from granrheo.sweep import point_cost

    for preset, measured in (("quick", {"inclined_plane": 2.02e8, "shear_gravity": 2.69e8, "vertical_chute": 5.54e8}),
                             ("paper", {"inclined_plane": 6.7e8, "shear_gravity": 5.1e8, "vertical_chute": 1.32e9})):
        cost = {name: point_cost(load_scene(*presets.gravity_scene(preset, name))) for name in measured}
        assert sorted(cost, key=cost.get) == sorted(measured, key=measured.get)
        assert all(1 / 1.3 < cost[k] / measured[k] < 1.3 for k in measured), (preset, cost)
