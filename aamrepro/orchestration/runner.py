"""Training runs and evaluation grids as Ray tasks (model §18, issue 13).

:func:`ray_session` opens Ray: a running cluster when an address is given (argument or the
``RAY_ADDRESS`` environment variable), else an embedded local Ray on this machine's cores
(``num_cpus``), shut down at exit only if this session started it. Local workers run the
driver's interpreter, so they import this package from the same venv; on a cluster the package
is shipped with ``runtime_env.py_modules`` (the cluster's Python must hold the dependencies of
``constraints.txt``) and ``runs_dir`` must be a path every node sees (shared storage). Ray's
session files live in Ray's temporary folder (``/tmp/ray`` on Linux, or ``$RAY_TMPDIR``),
never in the repository.

:func:`train_runs` trains each distinct run key of a list of
:class:`~aamrepro.orchestration.studies.RunSpec` once, into ``runs_dir/<key>/`` with
``resume=True``; the runs that differ only in their seed train together as one stack, one Ray
task calling :func:`aamrepro.learn.train.train_stack` (:func:`plan_stacks`, D81; each seed
bit-identical to :func:`aamrepro.learn.train.train` alone):

* a finished run (``run.json`` with the same key and config, and every output of ``train``) is
  never recomputed;
* a killed sweep resumes each run from its last checkpoint (bit-identical to an uninterrupted
  run, see :mod:`aamrepro.learn.train`);
* a run's numbers do not depend on the number of workers: each run is a pure function of its
  config and seed (its own RNG streams, one torch thread, one BLAS thread, deterministic torch).

Besides what ``train`` writes, ``runs_dir/<key>/run.json`` holds the key, the seed, the config
and the studies using the run; ``runs_dir/index.json`` maps study -> seed -> key (merged with an
existing index, so several blocks can share one ``runs_dir``). :func:`evaluate_tasks` runs any
list of picklable calls as Ray tasks and returns their results in input order (evaluation grids:
call :func:`aamrepro.evaluation.evaluate.evaluate` with ``workers=1`` inside a task).
"""

from __future__ import annotations

import json
import logging
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aamrepro import numerics
from aamrepro.config import Config
from aamrepro.files import atomic_write_text
from aamrepro.orchestration.reaper import reap_on_exit
from aamrepro.orchestration.studies import RunSpec, run_index, run_key, training_config, unique_runs

__all__ = ["RaySession", "ray_session", "train_runs", "plan_stacks", "evaluate_tasks",
           "run_finished",
           "RUN_FILE", "INDEX_FILE", "THREAD_ENV"]

RUN_FILE = "run.json"
INDEX_FILE = "index.json"
#: One thread per task for every BLAS/OpenMP pool: a task is one core's worth of work, and a
#: run's numbers must not depend on the threads (set in the workers' environment at start).
THREAD_ENV: dict[str, str] = numerics.THREAD_ENV


@dataclass(frozen=True)
class RaySession:
    """What :func:`ray_session` opened: the cluster address (``None``: embedded local Ray),
    whether this session started Ray, and the CPUs Ray offers."""

    address: str | None
    started: bool
    num_cpus: float


def _runtime_env(remote: bool) -> dict[str, Any]:
    # the threads and the driver's numerics mode (portable unless AAMREPRO_PORTABLE=0), set
    # before a worker's Python starts, so before it loads numpy or torch (issue 18)
    env: dict[str, Any] = {"env_vars": {**numerics.settings(), numerics.MODE_VAR:
                                        "1" if numerics.portable_requested() else "0"}}
    if remote:  # ship the package; the cluster's Python holds the dependencies
        import aamrepro

        env["py_modules"] = [str(Path(aamrepro.__file__).resolve().parent)]
    return env


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[RaySession]:
    """Open Ray for the ``with`` block (model §18).

    ``address`` (or ``$RAY_ADDRESS``): connect to that running cluster. Otherwise start an
    embedded local Ray with ``num_cpus`` (default: ``os.cpu_count()``) CPUs, no dashboard and
    no worker logs on the driver; a watchdog (:func:`aamrepro.orchestration.reaper.reap_on_exit`)
    stops its processes, agents included, if the driver is killed (D65). An already initialised
    Ray is reused as it is. Ray is shut down at exit only if this call started or connected
    it.
    """
    import ray

    if ray.is_initialized():
        yield RaySession(address=None, started=False,
                         num_cpus=float(ray.cluster_resources().get("CPU", 0)))
        return
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports from a replication
    address = address or os.environ.get("RAY_ADDRESS") or None
    common: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                              "configure_logging": True, "logging_level": logging.WARNING}
    with ExitStack() as stack:
        if address:
            ray.init(address=address, runtime_env=_runtime_env(remote=True), **common)
        else:
            n = int(num_cpus) if num_cpus else (os.cpu_count() or 1)
            if n < 1:
                raise ValueError(f"num_cpus = {num_cpus} must be >= 1")
            stack.enter_context(reap_on_exit())  # a local Ray dies with its driver (D65)
            ray.init(num_cpus=n, runtime_env=_runtime_env(remote=False), **common)
        try:
            yield RaySession(address=address, started=True,
                             num_cpus=float(ray.cluster_resources().get("CPU", 0)))
        finally:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# Generic task loop
# --------------------------------------------------------------------------------------------
def _one_thread() -> None:
    """In a task: one torch thread (torch is already imported by then, or it reads
    OMP_NUM_THREADS = 1 from :data:`THREAD_ENV` when it is)."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _call(fn: Callable[..., Any], args: Sequence[Any], kwargs: dict[str, Any]) -> Any:
    _one_thread()
    return fn(*args, **kwargs)


def _run_remote(remote_fn: Any, arg_lists: list[tuple[Any, ...]], *, max_parallel: int | None,
                progress: bool, desc: str,
                on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
    """Submit ``remote_fn.remote(*args)`` for each entry (at most ``max_parallel`` in flight),
    collect the results in input order; a failed task raises once the others have finished."""
    import ray

    results: list[Any] = [None] * len(arg_lists)
    errors: list[tuple[int, BaseException]] = []
    limit = len(arg_lists) if not max_parallel else max(1, int(max_parallel))
    pending: dict[Any, int] = {}
    next_i = 0
    bar = None
    if progress and arg_lists:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(arg_lists), desc=desc, unit="task")
    try:
        while next_i < len(arg_lists) or pending:
            while next_i < len(arg_lists) and len(pending) < limit:
                pending[remote_fn.remote(*arg_lists[next_i])] = next_i
                next_i += 1
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    results[i] = ray.get(ref)
                    if on_done is not None:
                        on_done(i, results[i])
                except Exception as err:  # noqa: BLE001 - reported below, after the others
                    errors.append((i, err))
                if bar is not None:
                    bar.update(1)
    except BaseException:
        for ref in pending:  # interrupted: stop what is still running (checkpoints remain)
            ray.cancel(ref, force=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    if errors:
        i, err = errors[0]
        raise RuntimeError(f"{len(errors)} of {len(arg_lists)} {desc} task(s) failed; the first "
                           f"(input {i}): {err}") from err
    return results


def evaluate_tasks(calls: Iterable[Callable[[], Any] | tuple[Any, ...]], *,
                   address: str | None = None, num_cpus: int | None = None,
                   max_parallel: int | None = None, progress: bool = True,
                   desc: str = "tasks", local: bool = False) -> list[Any]:
    """Run each call as one Ray task (one CPU, one thread) and return the results in input
    order (model §18).

    A call is a picklable zero-argument callable, ``(fn, args)`` or ``(fn, args, kwargs)``.
    For evaluation grids, call :func:`aamrepro.evaluation.evaluate.evaluate` with ``workers=1``
    (the parallelism is Ray's) and ``progress=False``. Opens :func:`ray_session` unless Ray is
    already initialised; ``local=True`` calls them here one after the other instead (the same
    results: a call's numbers do not depend on where it runs).
    """
    arg_lists: list[tuple[Any, ...]] = []
    for c in calls:
        if callable(c):
            arg_lists.append((c, (), {}))
        elif isinstance(c, tuple) and len(c) in (2, 3) and callable(c[0]):
            arg_lists.append((c[0], tuple(c[1]), dict(c[2]) if len(c) == 3 else {}))
        else:
            raise TypeError(f"a call must be a callable, (fn, args) or (fn, args, kwargs); got "
                            f"{c!r}")
    if local or not arg_lists:
        return [fn(*args, **kwargs) for fn, args, kwargs in arg_lists]
    import ray

    with ray_session(address, num_cpus):
        remote = ray.remote(num_cpus=1)(_call)
        return _run_remote(remote, arg_lists, max_parallel=max_parallel, progress=progress,
                           desc=desc)


# --------------------------------------------------------------------------------------------
# Training runs
# --------------------------------------------------------------------------------------------
def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def run_finished(run_dir: str | Path, key: str, config: dict[str, Any] | None = None) -> bool:
    """Whether ``run_dir`` holds the finished run ``key``: its ``run.json`` names that key
    (and ``config``, if given), every output of :func:`aamrepro.learn.train.train` exists, its
    ``metrics.json`` does not mark it diverged and its policy files pass their integrity seal
    (a damaged one makes the run unfinished: the train task rewrites it from the checkpoint)."""
    from aamrepro.config import with_later_defaults
    from aamrepro.files import CorruptFileError, read_sealed
    from aamrepro.learn.train import OUTPUT_FILES

    run_dir = Path(run_dir)
    meta = _read_json(run_dir / RUN_FILE)
    if meta is None or meta.get("key") != key or not meta.get("finished"):
        return False
    # a run recorded before a field of config.LATER_FIELDS existed was made at its default
    if config is not None and (not isinstance(meta.get("config"), dict)
                               or with_later_defaults(meta["config"])
                               != with_later_defaults(config)):
        return False
    if not all((run_dir / name).is_file() for name in OUTPUT_FILES.values()):
        return False
    metrics = _read_json(run_dir / OUTPUT_FILES["metrics"])
    if metrics is None or metrics.get("status", "completed") != "completed":
        return False
    try:
        for name in ("policy_uav", "policy_evtol"):
            read_sealed(run_dir / OUTPUT_FILES[name])  # opt-in: D63
    except (CorruptFileError, OSError):
        return False
    return True


def _run_meta(key: str, seed: int, config: dict[str, Any], studies: list[str],
              result: dict[str, Any] | None = None) -> dict[str, Any]:
    meta: dict[str, Any] = {"key": key, "seed": seed, "studies": sorted(studies),
                            "finished": True, "config": config}
    if result is not None:
        meta["training"] = result
    return meta


def _train_task(cfg_dict: dict[str, Any], seed: int, out_dir: str, key: str,
                studies: list[str]) -> dict[str, Any]:
    """One keyed run (inside a Ray task): train with resume, then write run.json.

    A damaged checkpoint (:class:`~aamrepro.learn.train.CorruptCheckpoint`) is set aside as
    ``checkpoint.corrupt-<n>.pt`` (kept, for inspection) and the run trains afresh; run.json
    records the file set aside. A diverged run raises
    :class:`~aamrepro.learn.train.TrainingDiverged` (its metrics.json says so)."""
    _one_thread()
    from aamrepro.files import set_aside
    from aamrepro.learn.train import CorruptCheckpoint, train

    cfg = Config.from_dict(cfg_dict)
    if run_key(cfg) != key:  # the key is recomputed where the run is made
        raise RuntimeError(f"run {key}: the config sent to the worker has key {run_key(cfg)}")
    aside = None
    try:
        result = train(cfg, seed, out_dir, resume=True, progress=False)
    except CorruptCheckpoint as err:
        aside = set_aside(err.path, "corrupt")
        print(f"run {key}: {err}; set aside as {aside.name}, training afresh", file=sys.stderr)
        result = train(cfg, seed, out_dir, resume=True, progress=False)
    m = result.metrics
    facts: dict[str, Any] = {"episodes": m["episodes"],
                             "resumed_from_episode": m["resumed_from_episode"],
                             "wall_time_s": m["wall_time_s"]}
    if aside is not None:
        facts["corrupt_checkpoint_set_aside"] = aside.name
    atomic_write_text(Path(out_dir) / RUN_FILE,
                      json.dumps(_run_meta(key, seed, cfg_dict, studies, facts), indent=2) + "\n")
    return {"key": key, **facts}


def train_runs(specs: Sequence[RunSpec], runs_dir: str | Path, *, address: str | None = None,
               num_cpus: int | None = None, max_parallel: int | None = None,
               progress: bool = True, local: bool = False,
               stack_seeds: int | None = None) -> dict[str, Path]:
    """Train every distinct run of ``specs`` into ``runs_dir/<key>/`` and write
    ``runs_dir/index.json``; return key -> run folder (model §18).

    Finished runs are skipped; unfinished ones resume from their checkpoints. Each run trains
    with :func:`~aamrepro.orchestration.studies.training_config` of its first spec (one torch
    thread). The runs still to train are grouped into stacks (:func:`plan_stacks`, D81): the
    runs that differ only in their seed train as one stack, one Ray task
    (:func:`aamrepro.learn.train.train_stack`; each seed bit-identical to training alone, its
    outputs in its own folder), split into sub-stacks while Ray has more workers than stacks;
    ``stack_seeds`` caps the seeds of one stack (1: every run alone, as before D81).
    ``max_parallel`` caps the stacks in flight (default: as many as Ray schedules, one CPU
    each); ``local=True`` trains them here one after the other, without Ray (the smoke study).
    """
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    groups = unique_runs(specs)
    index = _merged_index(runs_dir, specs)
    users = _users(index)
    todo: list[RunTask] = []
    out: dict[str, Path] = {}
    for key, group in groups.items():
        first = group[0]
        cfg = training_config(first.cfg)
        if run_key(cfg) != key:
            raise RuntimeError(f"run {key} of study {first.study!r}: the spec's key does not "
                               f"match its config (key {run_key(cfg)})")
        cfg_dict = cfg.to_dict()
        run_dir = runs_dir / key
        out[key] = run_dir
        studies = users.get(key, sorted({s.study for s in group}))
        if run_finished(run_dir, key, cfg_dict):
            _update_studies(run_dir, studies)
        else:
            todo.append((cfg_dict, first.seed, str(run_dir), key, studies))
    if todo and local:
        for stack in plan_stacks(todo, 1, stack_seeds):
            _train_stack_task(stack)
    elif todo:
        import ray

        with ray_session(address, num_cpus) as session:
            workers = max(1, int(session.num_cpus))
            if max_parallel:
                workers = min(workers, max(1, int(max_parallel)))
            stacks = plan_stacks(todo, workers, stack_seeds)
            remote = ray.remote(num_cpus=1, max_retries=0)(_train_stack_task)
            _run_remote(remote, [(st,) for st in stacks], max_parallel=max_parallel,
                        progress=progress,
                        desc=f"stacks of runs ({len(groups) - len(todo)} of {len(groups)} "
                             f"done before)")
    atomic_write_text(runs_dir / INDEX_FILE, json.dumps(index, indent=2, sort_keys=True) + "\n")
    return out


#: One run still to train: (config dict, seed, run folder, key, studies using it).
RunTask = tuple[dict[str, Any], int, str, str, list[str]]


def _stack_group(cfg_dict: dict[str, Any]) -> str:
    """Runs stack together when their configs agree but for ``train.seed``."""
    return json.dumps({**cfg_dict, "train": {k: v for k, v in cfg_dict["train"].items()
                                             if k != "seed"}}, sort_keys=True)


def plan_stacks(todo: Sequence[RunTask], workers: int, stack_seeds: int | None = None
                ) -> list[list[RunTask]]:
    """Group the runs still to train into stacks (D81): the runs of one config but for the
    seed form one stack, in input order, cut into pieces of at most ``stack_seeds`` seeds.
    The largest stack is then halved while there are fewer stacks than ``workers`` (a study's
    three seeds on two workers: two seeds and one) or while it holds more than a worker's fair
    share of the runs, ceil(runs / workers): a stack trains its seeds at about the per-seed
    speed of single runs on one core (docs/performance.md), so a worker must not be handed
    more seeds than the others (three seeds and the literal run on two workers: 2 + 1 + 1).
    ``stack_seeds = 1`` trains every run alone."""
    if stack_seeds is not None and stack_seeds < 1:
        raise ValueError(f"stack_seeds = {stack_seeds}; allowed: an integer >= 1 or None")
    groups: dict[str, list[RunTask]] = {}
    for task in todo:
        groups.setdefault(_stack_group(task[0]), []).append(task)
    size = stack_seeds or max([len(g) for g in groups.values()], default=1)
    stacks = [g[i:i + size] for g in groups.values() for i in range(0, len(g), size)]
    share = -(-len(todo) // max(1, workers))  # ceil(runs / workers)

    def too_few_or_too_big() -> bool:
        biggest = max((len(st) for st in stacks), default=0)
        return biggest > 1 and (len(stacks) < workers or biggest > share)

    while too_few_or_too_big():
        big = max(range(len(stacks)), key=lambda i: len(stacks[i]))
        st = stacks.pop(big)
        half = (len(st) + 1) // 2
        stacks[big:big] = [st[:half], st[half:]]
    return stacks


def _train_stack_task(stack: list[RunTask]) -> list[dict[str, Any]]:
    """One stack of keyed runs (inside a Ray task): :func:`~aamrepro.learn.train.train_stack`
    with resume, then each run's run.json. A damaged checkpoint
    (:class:`~aamrepro.learn.train.CorruptCheckpoint`) is set aside as
    ``checkpoint.corrupt-<n>.pt`` and the stack starts again (that seed afresh, the others
    from their checkpoints). A stack of one is :func:`_train_task`."""
    if len(stack) == 1:
        return [_train_task(*stack[0])]
    _one_thread()
    from aamrepro.files import set_aside
    from aamrepro.learn.train import CorruptCheckpoint, train_stack

    cfg = Config.from_dict(stack[0][0])
    for cfg_dict, _seed, _out, key, _studies in stack:
        if run_key(Config.from_dict(cfg_dict)) != key:  # recomputed where the run is made
            raise RuntimeError(f"run {key}: the config sent to the worker has another key")
    seeds, dirs = [t[1] for t in stack], [t[2] for t in stack]
    aside: dict[str, str] = {}
    for _ in range(len(stack) + 1):
        try:
            results = train_stack(cfg, seeds, dirs, resume=True, progress=False)
            break
        except CorruptCheckpoint as err:
            moved = set_aside(err.path, "corrupt")
            aside[str(Path(err.path).parent)] = moved.name
            print(f"stack {seeds}: {err}; set aside as {moved.name}, that seed trains afresh",
                  file=sys.stderr)
    else:
        raise RuntimeError(f"stack {seeds}: checkpoints kept failing to load")
    out = []
    for (cfg_dict, seed, out_dir, key, studies), result in zip(stack, results):
        m = result.metrics
        facts: dict[str, Any] = {"episodes": m["episodes"],
                                 "resumed_from_episode": m["resumed_from_episode"],
                                 "wall_time_s": m["wall_time_s"], "stack_seeds": seeds}
        if out_dir in aside:
            facts["corrupt_checkpoint_set_aside"] = aside[out_dir]
        atomic_write_text(Path(out_dir) / RUN_FILE, json.dumps(
            _run_meta(key, seed, cfg_dict, studies, facts), indent=2) + "\n")
        out.append({"key": key, **facts})
    return out


def _merged_index(runs_dir: Path, specs: Sequence[RunSpec]) -> dict[str, dict[str, str]]:
    """The existing index.json with the studies of ``specs`` replaced by theirs."""
    old = _read_json(runs_dir / INDEX_FILE) or {}
    new = run_index(specs)
    return {**{k: v for k, v in old.items() if isinstance(v, dict)}, **new}


def _users(index: dict[str, dict[str, str]]) -> dict[str, list[str]]:
    users: dict[str, set[str]] = {}
    for study, seeds in index.items():
        for key in seeds.values():
            users.setdefault(key, set()).add(study)
    return {k: sorted(v) for k, v in users.items()}


def _update_studies(run_dir: Path, studies: list[str]) -> None:
    meta = _read_json(run_dir / RUN_FILE)
    if meta is not None and meta.get("studies") != sorted(studies):
        meta["studies"] = sorted(studies)
        atomic_write_text(run_dir / RUN_FILE, json.dumps(meta, indent=2) + "\n")
