"""SIGTERM / SIGINT during a real run: a checkpoint is written, the command exits cleanly, --resume finishes."""

import json
import signal
import subprocess
import sys
import time

import pytest

SETS = ["geometry.L=16", "geometry.n=150", "measure.exclude=2", "run.strain=40", "run.transient_strain=1",
        "run.max_transient_strain=2", "measure.vtu=false",
        "run.checkpoint_every_s=1"]


def _cmd(out, *extra):
    args = [sys.executable, "-m", "granrheo.cli", "run", "dem/plane_shear.toml", "--out", str(out), "--quiet"]
    for s in SETS:
        args += ["--set", s]
    return args + list(extra)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_writes_checkpoint_and_resume_finishes(tmp_path, repo_root, sig):
    out = tmp_path / "run"
    p = subprocess.Popen(_cmd(out), cwd=repo_root, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "checkpoint.npz").exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "checkpoint written" in err and len(err.strip().splitlines()) == 1
    assert (out / "checkpoint.npz").exists() and not (out / "summary.json").exists()
    # a plain rerun refuses to overwrite the unfinished run; --resume continues it
    again = subprocess.run(_cmd(out), cwd=repo_root, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr
    done = subprocess.run(_cmd(out, "--resume", "--strain", "1"), cwd=repo_root, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["strain_averaged"] >= 1.0 - 1e-6


def test_corrupted_checkpoint_is_refused(tmp_path, repo_root):
    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(b"PK\x03\x04 truncated")
    r = subprocess.run(_cmd(out, "--resume"), cwd=repo_root, capture_output=True, text=True)
    assert r.returncode == 2
    assert "checkpoint is unreadable" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_checkpoint_of_another_layout_is_refused(tmp_path, repo_root):
    """A checkpoint whose arrays do not have this code's layout (valid checksum, a state vector of
    another length) is refused with one clear line, never resumed with the missing values made up."""
    from granrheo.config import ConfigError
    from granrheo.dem.scene import load_scene
    from granrheo.dem.simulation import Simulation, read_checkpoint, write_checkpoint

    out = tmp_path / "run"
    Simulation(load_scene(repo_root / "dem/plane_shear.toml", SETS), out).checkpoint()
    assert Simulation.resume(out).phase == "prepare"
    d = read_checkpoint(out / "checkpoint.npz")
    d["sys_sc"] = d["sys_sc"][:-1]
    write_checkpoint(out / "checkpoint.npz", d)
    with pytest.raises(ConfigError, match="checkpoint of another layout") as exc:
        Simulation.resume(out)
    assert "\n" not in str(exc.value) and "sc has shape" in str(exc.value)
