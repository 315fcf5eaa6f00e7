"""A Ray cluster as users reach it (issue 30): two nodes on localhost started with ``ray start``
from another folder, a sweep and the evaluation grids with relative folders through the
notebooks' ``ray_address`` path, compared with a local run; the shared-folder probe; and a node
lost mid-sweep (its raylet killed), whose task is retried from its checkpoint.

The tests that need the cluster are marked ``slow`` (``pytest -m slow tests/test_cluster.py``,
about 4-7 minutes on 2 busy cores); the watchdog test runs in the ordinary suite. The nodes (1
CPU each, 2 in all) are stopped by the PIDs of their processes (every process of
the cluster names its own temporary folder), never with ``ray stop``, which would also stop
other Ray sessions of this machine.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from aamrepro.orchestration import runner
from aamrepro.orchestration.runner import LOCK_WAIT_S, ClusterError, train_runs
from aamrepro.orchestration.studies import study_config, study_runs

ray = pytest.importorskip("ray")

TINY = {"env": {"horizon": 8, "traffic": {"train_count_min": 2, "train_count_max": 4}},
        "dqn": {"learning_starts": 16, "buffer_capacity": 300, "batch_size": 16,
                "target_sync_episodes": 2},
        "train": {"episodes": 6, "checkpoint_every": 3, "convergence_window": 2,
                  "convergence_lag": 1},
        "evaluate": {"densities": [4], "separations_m": [150.0], "episodes": 2, "workers": 2}}
STUDIES = {"primary": {"title": "Primary", "world": "v2", "seeds": [1, 2]}}
#: every file of a run that the config and seed determine (timing.json holds session facts)
RUN_FILES = ("policy_uav.pt", "policy_evtol.pt", "train_log.csv", "metrics.json", "run.json",
             "checkpoint.pt")
RAY_BIN = str(Path(sys.executable).parent / "ray")
START_TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cluster_pids(marker: str) -> list[int]:
    """PIDs of the processes whose command line names ``marker`` (the cluster's temp folder)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


def _stop(marker: str) -> None:
    """SIGTERM, then SIGKILL after 5 s, to this cluster's processes only (bounded time)."""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 2.0)):
        for pid in _cluster_pids(marker):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while _cluster_pids(marker) and time.monotonic() < deadline:
            time.sleep(0.2)


class Cluster:
    def __init__(self, address: str, temp: str, node2_port: int) -> None:
        self.address, self.temp, self.node2_port = address, temp, node2_port

    def node2_raylet(self) -> int:
        flag = f"--node_manager_port={self.node2_port}"
        pids = [p for p in _cluster_pids(self.temp) if "/raylet" in _cmd(p) and flag in _cmd(p)]
        assert len(pids) == 1, pids
        return pids[0]


def _cmd(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _token_available() -> bool:
    return bool(os.environ.get("RAY_AUTH_TOKEN")) or Path(
        os.environ.get("RAY_AUTH_TOKEN_PATH") or Path.home() / ".ray" / "auth_token").is_file()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """Head and a second node, 1 CPU each, started from a scratch folder as cwd."""
    if ray.is_initialized():
        ray.shutdown()
    cwd = tmp_path_factory.mktemp("nodes_cwd")
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths are limited
    port, nm1, nm2 = _free_port(), _free_port(), _free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RAY_AUTH_MODE")}
    env.update(RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", "--object-store-memory=80000000",
              "--disable-usage-stats"]
    try:
        subprocess.run([RAY_BIN, "start", "--head", f"--port={port}", "--include-dashboard=false",
                        f"--temp-dir={temp}", f"--node-manager-port={nm1}", *common], cwd=cwd,
                       env=env, check=True, capture_output=True, timeout=START_TIMEOUT_S)
        # a head started while a Ray token exists runs with token authentication, and the
        # pinned Ray's `ray start --address` of a further node then needs RAY_AUTH_MODE=token
        # (docs/pipeline.md); the driver below is left without it (ray_session sets it)
        node_env = {**env, "RAY_AUTH_MODE": "token"} if _token_available() else env
        subprocess.run([RAY_BIN, "start", f"--address=127.0.0.1:{port}",
                        f"--node-manager-port={nm2}", *common], cwd=cwd, env=node_env,
                       check=True, capture_output=True, timeout=START_TIMEOUT_S)
        yield Cluster(f"127.0.0.1:{port}", temp, nm2)
    finally:
        if ray.is_initialized():
            ray.shutdown()
        _stop(temp)
        leftover = _cluster_pids(temp)
        if not leftover:
            shutil.rmtree(temp, ignore_errors=True)
        assert not leftover, f"cluster processes still alive: {leftover}"


@pytest.fixture
def clean_env() -> Iterator[None]:
    """The driver's environment as a user's (no RAY_ADDRESS, RAY_AUTH_MODE unset), restored
    after (ray_session may set RAY_AUTH_MODE=token)."""
    saved = dict(os.environ)
    for k in ("RAY_ADDRESS", "RAY_AUTH_MODE"):
        os.environ.pop(k, None)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _params(tmp: Path, train: dict | None = None) -> Path:
    p = tmp / "params.yaml"
    data = json.loads(json.dumps(TINY))
    data["train"].update(train or {})
    p.write_text(yaml.safe_dump({**data, "studies": STUDIES}, sort_keys=False))
    return p


def _same_payload(a: object, b: object) -> bool:
    import torch

    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_payload(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_payload(x, y) for x, y in zip(a, b))
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        # bit for bit (a log's loss columns are NaN before the first update)
        return a.dtype == b.dtype and a.shape == b.shape and torch.equal(
            a.flatten().contiguous().view(torch.uint8), b.flatten().contiguous().view(torch.uint8))
    return type(a) is type(b) and a == b


def _same_run(a: Path, b: Path) -> list[str]:
    """The files of run folder ``a`` that differ from ``b``'s: the text files byte for byte,
    the torch files by their content (every tensor and entry equal; a Ray worker's pickle may
    lay out its memo differently from this process's, as tests/test_runner.py notes)."""
    import torch

    bad = []
    for name in RUN_FILES:
        if name.endswith(".pt"):
            same = _same_payload(torch.load(a / name, weights_only=False),
                                 torch.load(b / name, weights_only=False))
        else:
            same = (a / name).read_bytes() == (b / name).read_bytes()
        if not same:
            bad.append(name)
    return bad


@pytest.mark.slow  # the cluster's start (30-80 s) and 4 runs + 6 grids: 2-4 minutes on 2 busy cores
def test_relative_folders_on_a_cluster_match_a_local_run(cluster: Cluster, clean_env: None,
                                                         tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """Notebook 02's and 03's calls with ray_address and relative folders, from a working
    directory that is not the nodes': every file lands in the driver's folder and is byte for
    byte the local run's."""
    from aamrepro.orchestration.study_eval import evaluate_study

    params = _params(tmp_path)
    specs = study_runs(params)
    local = train_runs(specs, tmp_path / "local_runs", local=True, progress=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    remote = train_runs(specs, "runs", address=cluster.address, progress=False)
    assert sorted(remote) == sorted(local) and len(remote) == 2
    for key in local:
        assert remote[key] == work / "runs" / key
        assert _same_run(remote[key], local[key]) == [], key
    assert not list(work.glob("runs/.aamrepro-probe-*"))  # the probe's markers are removed

    cfg = study_config(params, "primary", 1)
    runs = {sd: Path("runs") / sp.key for sd, sp in ((s.seed, s) for s in specs)}
    got = evaluate_study(cfg, runs, "eval", baselines=["maintain"], dqn_ideal=False,
                         address=cluster.address)
    want = evaluate_study(cfg, {sd: local[Path(r).name] for sd, r in runs.items()},
                          tmp_path / "local_eval", baselines=["maintain"], dqn_ideal=False,
                          local=True)
    assert sorted(got) == sorted(want) == ["dqn_s1", "dqn_s2", "maintain"]
    for name in want:
        for f in ("scenarios.parquet", "episodes.parquet", "events.parquet"):
            assert (work / "eval" / name / f).read_bytes() == \
                (tmp_path / "local_eval" / name / f).read_bytes(), (name, f)


@pytest.mark.slow  # needs the cluster (its start alone: 30-80 s)
def test_a_node_that_does_not_see_the_folder_is_refused(cluster: Cluster, clean_env: None,
                                                        tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The probe's verdict on the driver (a node of this localhost cluster always shares the
    file system, so the probe is made to report the marker missing): one line naming the
    node, the folder and the contract, before any run starts."""
    monkeypatch.setattr(runner, "_probe", lambda markers, token: ("nodeX", list(markers)))
    params = _params(tmp_path)
    with pytest.raises(ClusterError) as info:
        train_runs(study_runs(params), tmp_path / "runs", address=cluster.address,
                   progress=False)
    msg = str(info.value)
    assert "\n" not in msg and "does not see" in msg and str(tmp_path / "runs") in msg
    assert "shared at the same path on every node" in msg
    assert not list((tmp_path / "runs").glob("*/checkpoint.pt"))


def _holder_of(run_dirs: list[Path], pids: list[int]) -> tuple[int, Path] | None:
    """(pid, run folder) of a process among ``pids`` that holds a run folder's lock open."""
    locks = {str(d / ".lock"): d for d in run_dirs}
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target in locks:
                return pid, locks[target]
    return None


def _running(pid: int) -> bool:
    """Whether ``pid`` still runs (an exited process whose parent has not reaped it yet, a
    zombie, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def test_a_worker_exits_when_its_raylet_dies(tmp_path: Path) -> None:
    """The watchdog alone, without Ray: a process running a long loop after
    ``_watch_raylet()`` exits with the watcher's code 75, not at the end of its 30 s loop, after
    the death of the process named by ``RAY_RAYLET_PID`` (the 10 s wait is the bound: a
    wall-clock bound near the watcher's period would fail on a loaded host)."""
    raylet = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    code = ("from aamrepro.orchestration.runner import _watch_raylet\n"
            "_watch_raylet()\nimport time\nprint('watching', flush=True)\n"
            "t = time.monotonic()\nwhile time.monotonic() - t < 30: sum(range(10000))\n")
    env = {**os.environ, "RAY_RAYLET_PID": str(raylet.pid),
           "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    worker = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              text=True)
    try:
        assert worker.stdout is not None and worker.stdout.readline().strip() == "watching"
        raylet.kill()
        raylet.wait(timeout=10)
        assert worker.wait(timeout=10) == 75
    finally:
        for proc in (worker, raylet):
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)


def test_a_worker_is_killed_by_the_kernel_when_its_parent_dies(tmp_path: Path) -> None:
    """``_watch_raylet()`` in a worker whose parent is its raylet, with the watcher thread
    disabled: the grandchild, looping for 120 s, is gone within 10 s of its parent's SIGKILL,
    so it was the kernel's ``PR_SET_PDEATHSIG`` (``_die_with_parent``) that ended it."""
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    pid_file = tmp_path / "grandchild.pid"
    grandchild = ("import os, threading, time\n"
                  "os.environ['RAY_RAYLET_PID'] = str(os.getppid())\n"
                  "threading.Thread.start = lambda self: None  # no watcher thread\n"
                  "from aamrepro.orchestration.runner import _watch_raylet\n_watch_raylet()\n"
                  f"open({str(pid_file)!r} + '.tmp', 'w').write(str(os.getpid()))\n"
                  f"os.replace({str(pid_file)!r} + '.tmp', {str(pid_file)!r})\n"
                  "t = time.monotonic()\nwhile time.monotonic() - t < 120: sum(range(10000))\n")
    parent = ("import subprocess, sys, time\n"
              f"subprocess.Popen([sys.executable, '-c', {grandchild!r}])\ntime.sleep(180)\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    env.pop("RAY_RAYLET_PID", None)
    proc = subprocess.Popen([sys.executable, "-c", parent], env=env)
    pid = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not pid_file.is_file():
            time.sleep(0.05)
        pid = int(pid_file.read_text())  # written whole: renamed into place
        assert _running(pid)
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _running(pid):
            time.sleep(0.05)
        assert not _running(pid), "the grandchild outlived its parent"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if pid is not None and _running(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.slow  # 96 s measured on 2 busy cores: a 40-episode sweep, a node lost, a retry
def test_a_node_lost_mid_sweep_is_retried_from_its_checkpoint(cluster: Cluster,
                                                              clean_env: None,
                                                              tmp_path: Path) -> None:
    """The second node's raylet is killed while it trains a run past its first checkpoint:
    its worker exits before the retry's lock wait runs out, Ray retries the task on the head,
    the run resumes from the checkpoint and the sweep ends with the files of an undisturbed
    (local) sweep. Last in this module: the cluster has one node after it."""
    params = _params(tmp_path, {"episodes": 40, "checkpoint_every": 4})
    specs = study_runs(params)
    runs_dir = tmp_path / "runs"
    run_dirs = [runs_dir / s.key for s in specs]
    result: dict[str, object] = {}

    def sweep() -> None:
        try:
            result["out"] = train_runs(specs, runs_dir, address=cluster.address,
                                       progress=False)
        except BaseException as err:  # noqa: BLE001 - reported by the test below
            result["error"] = err

    thread = threading.Thread(target=sweep, daemon=True)
    thread.start()
    raylet = cluster.node2_raylet()
    deadline = time.monotonic() + 90
    held = None
    while time.monotonic() < deadline and thread.is_alive():
        held = _holder_of(run_dirs, _children(raylet))
        if held is not None and (held[1] / "checkpoint.pt").is_file():
            break
        time.sleep(0.1)
    assert held is not None and thread.is_alive(), "the second node never trained a run"
    worker, lost = held
    os.kill(raylet, signal.SIGKILL)
    killed = time.monotonic()
    raylet_gone = worker_gone = None
    while (time.monotonic() - killed < LOCK_WAIT_S
           and (raylet_gone is None or worker_gone is None)):
        now = time.monotonic() - killed
        if raylet_gone is None and not _running(raylet):
            raylet_gone = now
        if worker_gone is None and not _running(worker):
            worker_gone = now
        time.sleep(0.02)
    # The contract (D100) is that the lost worker is gone before the retried task's wait for
    # its folder lock (LOCK_WAIT_S) runs out (a worker that ran on would also make the retry
    # raise FolderLocked, caught below); the kernel's PR_SET_PDEATHSIG makes that "at once"
    # (0.0-0.1 s on an idle host), but a SIGKILLed torch process takes a loaded host over a
    # second to tear down (1.2 s and 1.6 s in CI), so that figure is printed, not bounded.
    assert raylet_gone is not None and worker_gone is not None, \
        f"the lost node's raylet ({raylet_gone}) or worker ({worker_gone}) was still running " \
        f"{LOCK_WAIT_S} s after the kill, the retry's lock wait"
    stopped_after = worker_gone - raylet_gone
    thread.join(timeout=240)
    assert not thread.is_alive(), "the sweep did not finish after the node was lost"
    assert "error" not in result, result.get("error")
    timing = json.loads((lost / "timing.json").read_text())
    assert timing["resumed_from_episode"] > 0  # resumed from its checkpoint, not from 0
    undisturbed = train_runs(specs, tmp_path / "local", local=True, progress=False)
    for s in specs:
        assert _same_run(runs_dir / s.key, undisturbed[s.key]) == [], s.key
    print(f"node lost: run {lost.name} resumed from episode {timing['resumed_from_episode']};"
          f" the raylet exited {raylet_gone:.2f} s after SIGKILL, its worker "
          f"{stopped_after:.2f} s after the raylet")
