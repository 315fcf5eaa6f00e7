"""Issue 11 for training: integrity of what the learner reads back, divergence, safe starts.

* every checkpoint and policy file is refused when a byte range is flipped, when it is
  truncated or when it holds a non-finite tensor (one line naming the file and what to do);
* the runner's train task sets a corrupt checkpoint aside and trains afresh;
* a diverging run (``dqn.lr = 1000``) stops with a failed ``metrics.json``, never "converged";
* a start destroys nothing: no checkpoint is removed without ``overwrite=True``, the previous
  outputs survive a start that fails at its first step, one lock per output folder, stale
  temporary files are cleaned, a read-only folder is refused before any work.

Every run is tiny (3-6 episodes of 2-4 aircraft per type, 8 steps), as in tests/test_train.py.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_train import tiny_config as _tiny_config

from aamrepro import files
from aamrepro.config import Config
from aamrepro.learn import dqn
from aamrepro.learn import train as train_mod
from aamrepro.learn.train import CHECKPOINT_NAME, train

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def tiny_config(**train_changes: object) -> Config:
    """test_train's tiny config, 3 episodes unless told otherwise."""
    return _tiny_config(**{"episodes": 3, **train_changes})


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One finished tiny run (its files are only read, or copied)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train(tiny_config(), 0, out, progress=False)
    finally:
        torch.set_num_threads(before)
    return out


def corrupt_error() -> type[Exception]:
    return files.CorruptFileError  # AttributeError on the code before issue 11


def with_checkpoint(folder: Path, data: bytes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / CHECKPOINT_NAME).write_bytes(data)
    return folder


def assert_refused_resume(folder: Path) -> None:
    with pytest.raises(corrupt_error()) as info:
        train(tiny_config(), 0, folder, resume=True, progress=False)
    msg = str(info.value)
    assert "\n" not in msg and str(folder / CHECKPOINT_NAME) in msg
    assert not (folder / "policy_uav.pt").exists()  # nothing was trained from it


def flipped(data: bytes, start: int, length: int, mask: int) -> bytes:
    end = min(len(data), start + length)
    return data[:start] + bytes(b ^ mask for b in data[start:end]) + data[end:]


# ------------------------------------------------------------------ checkpoint and policy files
@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0, exclude_max=True), length=st.integers(1, 64),
       mask=st.integers(1, 255))
def test_flipped_checkpoint_bytes_are_refused(finished: Path, frac: float, length: int,
                                              mask: int) -> None:
    data = (finished / CHECKPOINT_NAME).read_bytes()
    bad = flipped(data, int(frac * len(data)), length, mask)
    with tempfile.TemporaryDirectory() as tmp:
        assert_refused_resume(with_checkpoint(Path(tmp) / "r", bad))


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0, exclude_max=True), length=st.integers(1, 64),
       mask=st.integers(1, 255), kind=st.sampled_from(["uav", "evtol"]))
def test_flipped_policy_bytes_are_refused(finished: Path, frac: float, length: int, mask: int,
                                          kind: str) -> None:
    data = (finished / f"policy_{kind}.pt").read_bytes()
    bad = flipped(data, int(frac * len(data)), length, mask)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"policy_{kind}.pt"
        path.write_bytes(bad)
        with pytest.raises(corrupt_error(), match=str(path)):
            dqn.load_policy(path)


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_files_are_refused(finished: Path, tmp_path: Path, keep: float) -> None:
    data = (finished / CHECKPOINT_NAME).read_bytes()
    assert_refused_resume(with_checkpoint(tmp_path / "r", data[:int(keep * len(data))]))
    pol = (finished / "policy_uav.pt").read_bytes()
    path = tmp_path / "policy_uav.pt"
    path.write_bytes(pol[:int(keep * len(pol))])
    with pytest.raises(corrupt_error(), match="truncated|cannot be read|integrity"):
        dqn.load_policy(path)


def test_non_finite_tensors_are_refused(finished: Path, tmp_path: Path) -> None:
    ck = torch.load(finished / CHECKPOINT_NAME, weights_only=True)
    ck["learner"]["params"][0, 3] = float("nan")
    folder = tmp_path / "r"
    folder.mkdir()
    dqn.atomic_torch_save(ck, folder / CHECKPOINT_NAME)  # a well-formed file holding a NaN
    with pytest.raises(corrupt_error(), match="non-finite"):
        train(tiny_config(), 0, folder, resume=True, progress=False)
    payload = torch.load(finished / "policy_uav.pt", weights_only=True)
    next(v for v in payload["state_dict"].values() if v.is_floating_point()).view(-1)[0] = \
        float("inf")
    dqn.atomic_torch_save(payload, tmp_path / "p.pt")
    with pytest.raises(corrupt_error(), match="non-finite"):
        dqn.load_policy(tmp_path / "p.pt")
    net = dqn.load_policy(finished / "policy_uav.pt")
    with torch.no_grad():
        net.linears[0].weight[0, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):  # nor is such a policy ever saved
        dqn.save_policy(tmp_path / "q.pt", net)
    assert not (tmp_path / "q.pt").exists()


def test_runner_sets_a_corrupt_checkpoint_aside_and_retrains(
        finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from aamrepro.orchestration.runner import _report_set_aside, _train_task, run_finished
    from aamrepro.orchestration.studies import run_key

    cfg = tiny_config()
    key = run_key(cfg)
    run_dir = tmp_path / key
    bad = flipped((finished / CHECKPOINT_NAME).read_bytes(), 1000, 8, 0x5A)
    with_checkpoint(run_dir, bad)
    facts = _train_task(cfg.to_dict(), 0, str(run_dir), key, ["primary"])
    assert facts["resumed_from_episode"] == 0 and facts["episodes"] == 3
    assert (run_dir / "checkpoint.corrupt-1.pt").read_bytes() == bad  # kept, renamed
    # the driver prints one line per run set aside, with the reason (issue 30)
    _report_set_aside(facts)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"run {key}: checkpoint set aside as" in err[0], err
    assert "checkpoint.corrupt-1.pt" in err[0] and "retrained from episode 0" in err[0]
    assert "SHA-256" in err[0] or "CRC" in err[0] or "damaged" in err[0], err[0]
    for name in ("policy_uav.pt", "policy_evtol.pt", "train_log.csv"):  # as a clean run
        assert (run_dir / name).read_bytes() == (finished / name).read_bytes()
    assert run_finished(run_dir, key, cfg.to_dict())
    # a finished run whose policy file is damaged is no longer finished
    pol = run_dir / "policy_evtol.pt"
    pol.write_bytes(flipped(pol.read_bytes(), 200, 4, 0xFF))
    assert not run_finished(run_dir, key, cfg.to_dict())


# ------------------------------------------------------------------------------- divergence
def test_divergence_is_not_convergence(tmp_path: Path) -> None:
    cfg = tiny_config(episodes=6, checkpoint_every=6)
    cfg = cfg.replace(dqn=cfg.dqn.replace(lr=1000.0))
    out = tmp_path / "d"
    with pytest.raises(train_mod.TrainingDiverged, match="diverged") as info:
        train(cfg, 0, out, progress=False)
    assert "\n" not in str(info.value)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["converged"] is False
    assert metrics["episodes"] < 6  # stopped early
    assert not (out / "policy_uav.pt").exists() and not (out / "policy_evtol.pt").exists()
    ok = train(tiny_config(), 0, tmp_path / "ok", progress=False).metrics
    assert ok["status"] == "completed"
    assert all(0 <= v <= train_mod.DIVERGENCE_LOSS for v in ok["max_loss"].values())


# ------------------------------------------------------------------------ starts that destroy
def test_resume_false_keeps_the_checkpoint_unless_overwrite(finished: Path,
                                                            tmp_path: Path) -> None:
    out = tmp_path / "r"
    train(tiny_config(), 0, out, progress=False)
    first = (out / CHECKPOINT_NAME).read_bytes()
    train(tiny_config(), 0, out, resume=False, progress=False)
    assert (out / "checkpoint.prev-1.pt").read_bytes() == first  # set aside, not deleted
    train(tiny_config(), 0, out, resume=False, overwrite=True, progress=False)
    assert sorted(p.name for p in out.glob("checkpoint*")) == ["checkpoint.prev-1.pt",
                                                               CHECKPOINT_NAME]


def test_a_start_failing_at_its_first_step_deletes_nothing(finished: Path, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    out = tmp_path / "r"
    train(tiny_config(), 0, out, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("first step failed")

    monkeypatch.setattr(train_mod.Simulator, "step", broken)
    with pytest.raises(RuntimeError, match="first step"):
        train(tiny_config(), 0, out, resume=False, overwrite=True, progress=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


_HOLD_LOCK = ("import sys, time\nfrom aamrepro import files\nwith files.folder_lock(sys.argv[1]):"
              "\n    print('held', flush=True)\n    time.sleep(60)\n")


def test_a_locked_folder_is_refused_and_a_stale_lock_taken_over(tmp_path: Path) -> None:
    """The lock is an OS lock (issue 20, D64): a live holder refuses, a killed one does not."""
    out = tmp_path / "r"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(out)],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        with pytest.raises(files.FolderLocked, match=str(proc.pid)) as info:
            train(tiny_config(), 0, out, progress=False)
        assert "\n" not in str(info.value) and not (out / CHECKPOINT_NAME).exists()
    finally:
        proc.kill()
        proc.wait()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / files.LOCK_NAME).write_text(f"{dead.pid} {socket.gethostname()}\n")
    train(tiny_config(), 0, out, progress=False)  # a dead run's lock file does not block


def test_stale_temporary_files_are_cleaned(tmp_path: Path) -> None:
    out = tmp_path / "r"
    out.mkdir()
    stale = [out / ".checkpoint.pt.x1y2.tmp", out / ".policy_uav.pt.abc.tmp",
             out / ".train_log.partial.csv.q.tmp"]
    for p in stale:
        p.write_bytes(b"half a file")
    other = out / "notes.tmp"
    other.write_text("not ours")
    train(tiny_config(), 0, out, progress=False)
    assert not any(p.exists() for p in stale) and other.exists()


@contextlib.contextmanager
def read_only(folder: Path) -> Iterator[None]:
    folder.chmod(0o555)
    immutable = False
    try:
        probe = folder / ".probe"
        try:
            probe.touch()
        except PermissionError:
            pass
        else:  # root writes through 0555: make the folder immutable instead
            probe.unlink()
            immutable = subprocess.run(["chattr", "+i", str(folder)],
                                       capture_output=True).returncode == 0
            if not immutable:
                pytest.skip("cannot make a folder read-only here (root without chattr)")
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        folder.chmod(0o755)


def test_a_read_only_folder_is_refused_before_any_work(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "ro"
    out.mkdir()
    built = []
    real = train_mod.Simulator

    def spy(*args: object, **kwargs: object) -> object:
        built.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(train_mod, "Simulator", spy)
    with read_only(out):
        with pytest.raises(files.FolderNotWritable, match=str(out)) as info:
            train(tiny_config(), 0, out, progress=False)
    assert "\n" not in str(info.value) and not built


def test_cli_reports_a_diverged_run_in_one_line(tmp_path: Path,
                                               capsys: pytest.CaptureFixture) -> None:
    """`python -m aamrepro train` on a diverging config exits 3 with one line (a result, not
    a usage error), and leaves the failed metrics.json."""
    import yaml

    from aamrepro.orchestration.cli import main

    cfg = tiny_config(episodes=6, checkpoint_every=6)
    cfg = cfg.replace(dqn=cfg.dqn.replace(lr=1000.0))
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(cfg.to_dict()))
    rc = main(["train", "--params", str(params), "--out", str(tmp_path / "run"),
               "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 3 and err.startswith("aamrepro: training diverged:") and "\n" not in err
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["status"] == "diverged"
