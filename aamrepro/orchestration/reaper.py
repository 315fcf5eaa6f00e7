"""A process's helpers die with it: a watchdog that kills its descendants when it dies (D65).

An embedded local Ray (:func:`aamrepro.orchestration.runner.ray_session`) starts a GCS server, a
raylet, workers and agents as descendants of the driver. Ray ties the GCS server, raylet and workers
to the driver, but not its dashboard and runtime-env agents, and nothing ties them when the
driver is killed by SIGKILL (a killed ``dvc repro`` or notebook). :func:`reap_on_exit` starts
a small watchdog process (``python -I aamrepro/orchestration/reaper.py <pid>``, in its own session
so that a kill of the driver's process group spares it) that keeps a list of the driver's
descendants and, once the driver is gone without having said it finished, terminates them (SIGTERM,
then SIGKILL after :data:`GRACE_S`). The driver holds the watchdog's stdin: a normal exit writes
``done`` (nothing is killed), any death of the driver closes the pipe.
Processes are matched by PID and start time, so a reused PID is never hit.
"""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
from collections.abc import Iterator

__all__ = ["reap_on_exit", "watch", "POLL_S", "GRACE_S"]

#: How often the watchdog refreshes its list of descendants, in seconds.
POLL_S = 0.5
#: Seconds between SIGTERM and SIGKILL for the descendants of a dead driver.
GRACE_S = 3.0


def watch(driver_pid: int, poll_s: float = POLL_S, grace_s: float = GRACE_S) -> int:
    """The watchdog's loop: follow ``driver_pid``'s descendants; when the driver is gone (its
    pipe on our stdin closed, or the process vanished) without ``done``, kill them. Returns
    the number of processes it had to kill."""
    import psutil

    me = os.getpid()
    known: dict[int, psutil.Process] = {}
    while True:
        ready, _, _ = select.select([sys.stdin], [], [], poll_s)
        if ready:
            line = sys.stdin.readline()
            if line.strip() == "done":
                return 0
            if line == "":  # EOF: the driver is dead
                break
        try:
            driver = psutil.Process(driver_pid)
            for child in driver.children(recursive=True):
                if child.pid != me:
                    known.setdefault(child.pid, child)
        except psutil.NoSuchProcess:
            break
    victims: dict[int, psutil.Process] = {}
    for proc in list(known.values()):  # those alive, and what they started since
        with contextlib.suppress(psutil.Error):
            if proc.is_running():
                victims[proc.pid] = proc
                for child in proc.children(recursive=True):
                    victims.setdefault(child.pid, child)
    victims.pop(me, None)
    for proc in victims.values():
        with contextlib.suppress(psutil.Error):
            proc.terminate()
    _gone, alive = psutil.wait_procs(list(victims.values()), timeout=grace_s)
    for proc in alive:
        with contextlib.suppress(psutil.Error):
            proc.kill()
    if victims:
        print(f"aamrepro.orchestration.reaper: driver {driver_pid} died; stopped "
              f"{len(victims)} of its processes", file=sys.stderr)
    return len(victims)


@contextlib.contextmanager
def reap_on_exit() -> Iterator[subprocess.Popen[str]]:
    """For the ``with`` block: a watchdog that kills this process's descendants if this
    process dies inside the block (by any signal, SIGKILL included). A normal exit of the
    block (an exception too) stops the watchdog without killing anything."""
    # run as a file in isolated mode: the watchdog needs only the standard library and
    # psutil, whatever sys.path the driver has
    proc = subprocess.Popen([sys.executable, "-I", os.path.abspath(__file__), str(os.getpid())],
                            stdin=subprocess.PIPE, text=True, start_new_session=True,
                            close_fds=True)
    try:
        yield proc
    finally:
        with contextlib.suppress(OSError, ValueError):
            assert proc.stdin is not None
            proc.stdin.write("done\n")
            proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


if __name__ == "__main__":
    watch(int(sys.argv[1]))
