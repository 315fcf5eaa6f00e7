"""The evaluation's process pool: one scenario a task, BLAS threads pinned, workers that die
with their parent (D25: a grid's numbers do not depend on how many workers run it).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

import pandas as pd

from aamrepro.config import (
    Config,
    EnvConfig,
)
from aamrepro.evaluation.grid import Scenario, simulator_for
from aamrepro.evaluation.scenario import run_scenario

_WORKER: dict[str, Any] = {}


def _openblas_libs() -> list[Any]:
    """The OpenBLAS libraries loaded in this process (numpy's bundled one), via ctypes."""
    import ctypes

    libs = []
    try:
        with open("/proc/self/maps") as fh:
            fields = (line.split() for line in fh)
            paths = {f[-1] for f in fields
                     if len(f) >= 6 and "openblas" in f[-1].lower() and ".so" in f[-1]}
    except OSError:
        return libs
    for path in sorted(paths):
        if not path.startswith("/"):
            continue
        try:
            libs.append(ctypes.CDLL(path))
        except OSError:
            continue
    return libs


_BLAS_SET = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
             "openblas_set_num_threads64_", "openblas_set_num_threads")
_BLAS_GET = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
             "openblas_get_num_threads64_", "openblas_get_num_threads")


def set_blas_threads(n: int | None) -> int | None:
    """Set numpy's OpenBLAS thread count (as threadpoolctl would); returns the previous count.

    The DQN forward pass is a few small matmuls per step; with one evaluation process per core,
    OpenBLAS's own threads only contend for the same cores (measured: about 10x slower on a
    loaded 2-core machine), so every worker runs single-threaded BLAS. A no-op (returning
    None) where no OpenBLAS is found.
    """
    import ctypes

    if n is None:
        return None
    previous = None
    for lib in _openblas_libs():
        for get_name in _BLAS_GET:
            fn = getattr(lib, get_name, None)
            if fn is not None:
                fn.restype = ctypes.c_int
                previous = int(fn()) if previous is None else previous
                break
        for set_name in _BLAS_SET:
            fn = getattr(lib, set_name, None)
            if fn is not None:
                fn.argtypes = [ctypes.c_int]
                fn(int(n))
                break
    return previous


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the process that started it dies (issue 11 item 8).

    On Linux the kernel sends SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``
    through ctypes); everywhere a daemon thread also polls ``os.getppid()`` (a portable
    fallback: an orphan is re-parented, so its parent pid changes) and exits the process.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before this worker got here
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.25)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="aamrepro-parent-watch", daemon=True).start()


def _init_worker(policy: Any, env: EnvConfig, surveillance: str, episodes: int, seed: int,
                 name: str, torch_threads: bool = True, parent_pid: int | None = None) -> None:
    """Per-process state: one simulator and one policy, built once (not per scenario).

    ``torch_threads``: also limit torch to one thread; not in a forked child, which must not
    call into a torch runtime inherited from its parent. ``parent_pid``: the evaluating
    process; a worker process ends when it dies (:func:`_die_with_parent`).
    """
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    set_blas_threads(1)
    if torch_threads and "torch" in sys.modules:  # a torch-based policy: one thread each
        import torch

        torch.set_num_threads(1)
    _WORKER.update(sim=simulator_for(env, surveillance), policy=policy, episodes=episodes,
                   seed=seed, name=name, surveillance=surveillance)


def _worker_run(sc: Scenario, record: bool) -> tuple[int, dict[str, pd.DataFrame]]:
    w = _WORKER
    return sc.index, run_scenario(w["sim"], w["policy"], sc, w["episodes"], w["seed"],
                                  record=record, policy_name=w["name"],
                                  surveillance=w["surveillance"])


def _mp_context(start_method: str | None) -> Any:
    """``fork`` where available (workers start at once and inherit the imported modules).

    The policies of :mod:`aamrepro.evaluation.baselines` (the DQN adapter included) run in numpy,
    so a forked worker never enters torch's OpenMP pool; pass ``start_method="spawn"`` for a policy
    that runs torch in the workers.
    """
    if start_method is None:
        start_method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    return mp.get_context(start_method)


def run_scenarios(policy: Any, cfg: Config, scenarios: Sequence[Scenario], record: set[int],
                  surveillance: str, name: str, workers: int, progress: bool,
                  start_method: str | None) -> dict[int, dict[str, pd.DataFrame]]:
    """:func:`aamrepro.evaluation.scenario.run_scenario` of each of ``scenarios`` (those whose
    index is in ``record`` with their steps), in this process (``workers`` <= 1) or in a pool
    of ``workers`` processes; returns the tables by scenario index. The numbers do not depend
    on the number of workers (D25)."""
    from tqdm.auto import tqdm

    ev = cfg.evaluate
    results: dict[int, dict[str, pd.DataFrame]] = {}
    bar = tqdm(total=len(scenarios), desc=f"evaluate {name}/{surveillance}", disable=not progress,
               unit="scenario")
    # Big scenarios first: the pool then ends with small ones and the cores finish together.
    order = sorted(scenarios, key=lambda sc: (-sc.n_agents, sc.index))
    if workers <= 1 or len(scenarios) <= 1:
        blas_before = set_blas_threads(1)
        torch_before = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None
        _init_worker(policy, cfg.env, surveillance, ev.episodes, ev.seed, name)
        try:
            for sc in order:
                idx, res = _worker_run(sc, sc.index in record)
                results[idx] = res
                bar.update()
        finally:
            _WORKER.clear()
            set_blas_threads(blas_before)  # leave the caller's thread settings as they were
            if torch_before is not None:
                sys.modules["torch"].set_num_threads(torch_before)
    else:
        ctx = _mp_context(start_method)
        pool = ProcessPoolExecutor(max_workers=min(workers, len(scenarios)), mp_context=ctx,
                                   initializer=_init_worker,
                                   initargs=(policy, cfg.env, surveillance, ev.episodes,
                                             ev.seed, name, ctx.get_start_method() != "fork",
                                             os.getpid()))
        try:
            futures = [pool.submit(_worker_run, sc, sc.index in record) for sc in order]
            for fut in as_completed(futures):
                idx, res = fut.result()
                results[idx] = res
                bar.update()
        except BaseException:
            # an error or an interrupt: stop the workers now instead of letting them finish
            # the queued scenarios (ProcessPoolExecutor has no public terminate in 3.11)
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    bar.close()
    return results

