"""The cluster recipe of docs/scale.md on one machine: a ``dask scheduler`` and ``dask worker`` processes
started from the command line (as on separate machines sharing the output folder), and ``granrheo sweep
--dask ADDRESS`` sending its points to them. Each point gives the same summary as the same run made
locally (the runs are deterministic), and the sweep's folder is the usual one."""

import json
import os
import shutil
import socket
import subprocess
import time

import pytest

from granrheo import cli, run_scene

pytest.importorskip("distributed")
DASK = shutil.which("dask")
pytestmark = pytest.mark.skipif(DASK is None, reason="the dask command (dask[distributed]) is not installed")

SMALL = ["geometry.n=80", "geometry.L=10", "run.strain=0.5", "run.transient_strain=0.5", "run.max_transient_strain=2",
         "measure.exclude=1", "measure.vtu=false"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    port = free_port()
    env = dict(os.environ)
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    address = f"tcp://127.0.0.1:{port}"
    time.sleep(2.0)
    procs.append(subprocess.Popen([DASK, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                                   "--local-directory", str(tmp_path / "dask-worker")],
                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    import distributed

    with distributed.Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
    yield address
    for p in reversed(procs):
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()


def test_sweep_on_a_command_line_cluster(cluster, tmp_path, repo_root):
    scene = repo_root / "dem" / "plane_shear.toml"
    out = tmp_path / "sweep"
    args = ["sweep", str(scene), "--I", "0.1,0.2", "--dask", cluster, "--out", str(out), "--quiet"]
    for s in SMALL:
        args += ["--set", s]
    assert cli.main(args) == 0
    points = json.loads((out / "sweep.json").read_text())
    assert [round(p["scene"]["drive"]["I"], 6) for p in points] == [0.1, 0.2]
    local = run_scene(scene, out=tmp_path / "local", sets=SMALL + ["drive.I=0.2"])
    remote = points[1]
    for k in ("I", "nu", "mu_eff", "Z", "steps"):
        assert remote[k] == local[k], k
