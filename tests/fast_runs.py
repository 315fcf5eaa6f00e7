"""The two fast-profile runs of tests/test_pipeline.py, started in the background as soon as
a test that needs them is collected (tests/conftest.py), so that they overlap the rest of the
suite: a run is mostly one notebook at a time, and the unit tests are one process, so on a
2-core CI machine the three share the cores instead of queueing (issue 31: the suite within
15 minutes). Each run is in its own session and temporary folder; the session's end stops any
still running and removes the folders."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

#: The fast profile's second report (issue 31): a two-report reports: block laid over
#: params-fast.yaml, whose second report covers the replication's studies, so the profile
#: checks two report targets sharing one lock (and policies@ over a two-study publish: list)
#: for the cost of one more report stage; no further training or evaluation.
TWO_REPORTS = {"reports": {"learner": {"studies": ["primary", "literal"],
                                       "md": "docs/learner_report.md"}},
               "publish": ["primary", "literal"]}
FAST_REPORTS = ("replication", "learner")


def start(base: Path) -> subprocess.Popen[bytes]:
    """Start scripts/fast_profile.sh into ``base/dest`` with its scratch copy kept in
    ``base/work`` and its output in ``base/log.txt``: params-fast.yaml and
    :data:`TWO_REPORTS` over params.yaml, the two reports' targets. In its own session, so
    that a failed test can stop it and everything it started."""
    over = base / "two-reports.yaml"
    over.write_text(yaml.safe_dump(TWO_REPORTS))
    env = dict(os.environ, FAST_WORKDIR=str(base / "work"),
               FAST_PARAMS=f"{ROOT / 'params-fast.yaml'} {over}",
               FAST_REPORTS=" ".join(FAST_REPORTS))
    with open(base / "log.txt", "wb") as log:
        return subprocess.Popen(["bash", str(ROOT / "scripts" / "fast_profile.sh"),
                                 str(base / "dest")], cwd=ROOT, env=env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)


def finish(proc: subprocess.Popen[bytes], base: Path, timeout_s: float = 1500) -> str:
    """Wait for a fast-profile run; its log. Fails (and stops the run) if it fails or
    overruns ``timeout_s``."""
    try:
        rc = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        stop(proc)
        pytest.fail(f"fast profile in {base} ran over {timeout_s} s")
    log = (base / "log.txt").read_text(errors="replace")
    assert rc == 0, f"fast profile in {base} failed (exit {rc}):\n{log[-8000:]}"
    return log


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()



#: The runs started in this session: (base folder, process), in the order "fast", "fast_again".
_RUNS: list[tuple[Path, subprocess.Popen[bytes]]] = []


def ensure_started() -> list[tuple[Path, subprocess.Popen[bytes]]]:
    """Start both runs unless they are already running (or done); return them."""
    if not _RUNS:
        for name in ("fast", "fast_again"):
            base = Path(tempfile.mkdtemp(prefix=f"aamrepro-{name}-"))
            _RUNS.append((base, start(base)))
    return _RUNS


def stop_all() -> None:
    """Stop the runs still running and remove their folders (the session's end)."""
    for base, proc in _RUNS:
        stop(proc)
        shutil.rmtree(base, ignore_errors=True)
    _RUNS.clear()
