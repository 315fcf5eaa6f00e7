"""Training runs and evaluation grids as Ray tasks (model §18, issue 13).

:func:`ray_session` opens Ray: a running cluster when an address is given (argument or the
``RAY_ADDRESS`` environment variable), else an embedded local Ray on this machine's cores
(``num_cpus``), shut down at exit only if this session started it. Local workers run the
driver's interpreter, so they import this package from the same venv; on a cluster the package
is shipped with ``runtime_env.py_modules`` (the cluster's Python must hold the dependencies of
``constraints.txt``). Ray's session files live in Ray's temporary folder (``/tmp/ray`` on
Linux, or ``$RAY_TMPDIR``), never in the repository.

Cluster contract (issue 30, D99; docs/pipeline.md): every path handed to a task is made
absolute on the driver, and every node must see it at that same path (a shared file system
mounted at the same place). :func:`check_shared` checks it at submission: the driver writes a
marker file into each output folder and a probe task on every alive node looks for it; a node
that does not see it stops the sweep with one line (:class:`ClusterError`) before any work
starts. An address is checked before Ray is asked (:func:`resolve_address`): a malformed one or
a port that does not answer within :data:`CONNECT_TIMEOUT_S` is one line naming the address and
where it came from. A cluster started while a Ray token exists (``~/.ray/auth_token``) runs
with token authentication; the pinned Ray only enables it on a driver that connects by an
explicit address when ``RAY_AUTH_MODE=token`` is set, so :func:`ray_session` sets it there when
a token is available and the variable is unset (``RAY_AUTH_MODE=disabled`` opts out).

:func:`train_runs` trains each distinct run key of a list of
:class:`~aamrepro.orchestration.studies.RunSpec` once, into ``runs_dir/<key>/`` with
``resume=True``; the runs that differ only in their seed train together as one stack, one Ray
task calling :func:`aamrepro.learn.train.train_stack` (:func:`plan_stacks`, D81; each seed
bit-identical to :func:`aamrepro.learn.train.train` alone):

* a finished run (``run.json`` with the same key and config, and every output of ``train``) is
  never recomputed;
* a killed sweep resumes each run from its last checkpoint (bit-identical to an uninterrupted
  run, see :mod:`aamrepro.learn.train`); a task lost with its node is retried by Ray
  (:data:`MAX_RETRIES`) and so resumes the same way, and a training worker whose raylet dies
  exits within a second (:func:`_watch_raylet`), releasing its folder's lock (D100);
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
import socket
import sys
import threading
import time
import uuid
from collections import deque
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

_LOG = logging.getLogger(__name__)

__all__ = ["RaySession", "ray_session", "train_runs", "plan_stacks", "evaluate_tasks",
           "run_finished", "RUN_FILE", "INDEX_FILE", "THREAD_ENV", "ClusterError",
           "resolve_address", "check_shared", "MAX_RETRIES", "CONNECT_TIMEOUT_S"]

RUN_FILE = "run.json"
INDEX_FILE = "index.json"
#: One thread per task for every BLAS/OpenMP pool: a task is one core's worth of work, and a
#: run's numbers must not depend on the threads (set in the workers' environment at start).
THREAD_ENV: dict[str, str] = numerics.THREAD_ENV
#: Ray retries a task lost with its node (or its worker) this many times; a training task then
#: resumes from its checkpoint (D100).
MAX_RETRIES = 3
#: Seconds for a cluster address to answer before the connection is refused with one line.
CONNECT_TIMEOUT_S = 10.0
#: Seconds for every node to answer the shared-path probe (:func:`check_shared`).
PROBE_TIMEOUT_S = 60.0
#: How long a training task waits for the lock of its run folder, held by a worker of a node
#: that was just lost (it exits within a second of its raylet, :func:`_watch_raylet`).
LOCK_WAIT_S = 30.0
_PROBE_PREFIX = ".aamrepro-probe-"


class ClusterError(ConnectionError):
    """A Ray cluster that cannot be used as given: a malformed or dead address, a refused
    connection, or a node that does not see the driver's folders at the same path. An
    ``OSError``, so command lines print it as one line."""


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


def resolve_address(address: str | None, source: str = "the address argument"
                    ) -> tuple[str | None, str]:
    """The cluster address to use and where it came from: ``address`` (named ``source``, e.g.
    ``--address``), else ``$RAY_ADDRESS``, else ``None`` (an embedded local Ray).

    ``HOST:PORT`` and ``ray://HOST:PORT`` are checked before Ray sees them: a malformed address
    or one whose port does not accept a connection within :data:`CONNECT_TIMEOUT_S` raises
    :class:`ClusterError` naming the address as given and its source (the pinned Ray would
    otherwise retry a dead address for minutes). ``auto`` is passed through.
    """
    if not address:
        address, source = os.environ.get("RAY_ADDRESS") or None, "RAY_ADDRESS"
    if address is None:
        return None, source
    source = _SOURCES.setdefault(str(address).strip(), source)  # the first caller names it
    text = str(address).strip()
    if text == "auto":
        return text, source
    rest = text.split("://", 1)[1] if text.startswith("ray://") else text
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    allowed = ("allowed: HOST:PORT (e.g. 127.0.0.1:6379, the head's GCS port), "
               "ray://HOST:PORT or auto")
    if "://" in rest or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ClusterError(f"Ray address {address!r} (from {source}) is malformed; {allowed}")
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ClusterError(f"Ray address {address!r} (from {source}) does not answer ({reason} "
                           f"within {CONNECT_TIMEOUT_S:g} s): start the cluster there (ray start "
                           f"--head --port={port}) or give the address it printed") from None
    return text, source


#: address -> where it came from, as the first :func:`resolve_address` call was told (the
#: command line checks ``--address`` before the runner opens Ray with it)
_SOURCES: dict[str, str] = {}


def _bounded_connect() -> None:
    """The pinned Ray retries a port that accepts TCP but is no GCS about once a second for
    20 s (``ray._private.node.Node._init_gcs_client``); bound it to :data:`CONNECT_TIMEOUT_S`
    attempts through Ray's own ``RAY_gcs_server_port_wait_time_s`` (unless set), so that a
    wrong address fails within 30 s."""
    os.environ.setdefault("RAY_gcs_server_port_wait_time_s", f"{CONNECT_TIMEOUT_S:.0f}")


def _token_auth_for(address: str) -> None:
    """Connect with token authentication where a Ray token is available and ``RAY_AUTH_MODE``
    is unset: the pinned Ray turns it on for a cluster started while a token exists, yet not
    for a driver that names the address (a driver in token mode also reaches a cluster without
    authentication)."""
    if os.environ.get("RAY_AUTH_MODE") is not None or address == "auto":
        return
    try:
        from ray._private.authentication.authentication_token_setup import (
            maybe_enable_token_auth_if_token_available,
        )
    except ImportError:  # another Ray: RAY_AUTH_MODE=token is documented (docs/pipeline.md)
        return
    maybe_enable_token_auth_if_token_available(warn_if_disabled=False)


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None, *,
                source: str = "the address argument") -> Iterator[RaySession]:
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
    address, source = resolve_address(address, source)
    common: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                              "configure_logging": True, "logging_level": logging.WARNING}
    with ExitStack() as stack:
        if address:
            _token_auth_for(address)
            _bounded_connect()
            try:
                ray.init(address=address, runtime_env=_runtime_env(remote=True), **common)
            except ConnectionError as err:
                raise ClusterError(f"Ray address {address!r} (from {source}) answers but Ray "
                                   f"could not connect ({' '.join(str(err).split())}); a "
                                   "cluster with token authentication needs RAY_AUTH_MODE=token "
                                   "and its token (~/.ray/auth_token or RAY_AUTH_TOKEN)"
                                   ) from None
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
    _watch_raylet()
    _one_thread()
    return fn(*args, **kwargs)


_WATCHING: list[int] = []


def _watch_raylet(period_s: float = 0.2) -> None:
    """In a Ray worker: exit at once when its raylet dies (the node is lost), instead of
    training on for seconds while Ray retries the task elsewhere; the exit releases the run
    folder's OS lock for the retry (D100). The raylet is ``$RAY_RAYLET_PID`` (set by Ray), else
    the worker's parent. One watcher per worker process; a no-op outside Ray workers."""
    if _WATCHING or "RAY_RAYLET_PID" not in os.environ:
        return
    try:
        raylet = int(os.environ["RAY_RAYLET_PID"])
    except ValueError:
        raylet = os.getppid()
    parent = os.getppid()
    _WATCHING.append(raylet)
    if parent == raylet:  # the kernel kills us with the raylet: no thread to schedule (Linux)
        _die_with_parent()

    def watch() -> None:
        while True:
            time.sleep(period_s)
            try:
                os.kill(raylet, 0)
            except ProcessLookupError:
                os._exit(75)  # the node is gone: no cleanup that could touch shared files
            except PermissionError:  # alive, another user's pid: fall back to the parent
                pass
            if os.getppid() != parent:
                os._exit(75)

    threading.Thread(target=watch, name="aamrepro-raylet-watch", daemon=True).start()


def _die_with_parent() -> None:
    """``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel sends SIGKILL when the parent dies,
    however busy the machine (the watcher thread of :func:`_watch_raylet` may wait seconds for
    the GIL on a loaded host); a no-op where the call is missing."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return


def _probe(markers: list[str], token: str) -> tuple[str, list[str]]:
    """In a task on one node: the markers of :func:`check_shared` it cannot see."""
    missing = []
    for m in markers:
        try:
            if Path(m).read_text() != token:
                missing.append(m)
        except OSError:
            missing.append(m)
    return socket.gethostname(), missing


def check_shared(folders: Iterable[str | Path], address: str | None) -> None:
    """Check the cluster contract (D99): every alive node sees each of ``folders`` (absolute
    paths on the driver) at the same path. The driver writes a marker file into each and one
    probe task per node (no CPU, pinned to the node) reads them back; a node that does not see
    one raises :class:`ClusterError` naming the node, the folder and the contract. The markers
    are removed again."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    token = uuid.uuid4().hex
    markers: list[Path] = []
    try:
        for d in dict.fromkeys(Path(f) for f in folders):
            d.mkdir(parents=True, exist_ok=True)
            marker = d / f"{_PROBE_PREFIX}{token}"
            marker.write_text(token)
            markers.append(marker)
        probe = ray.remote(num_cpus=0, max_retries=0)(_probe)
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        refs = {probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
            n["NodeID"], soft=False)).remote([str(m) for m in markers], token): n for n in nodes}
        ready, late = ray.wait(list(refs), num_returns=len(refs), timeout=PROBE_TIMEOUT_S)
        where = f"the Ray cluster at {address}" if address else "Ray"
        contract = ("cluster mode needs the repository on a file system shared at the same "
                    "path on every node (docs/pipeline.md, 'Running on a Ray cluster')")
        for ref in ready:
            host, missing = ray.get(ref)
            if missing:
                node = refs[ref].get("NodeManagerAddress", "?")
                raise ClusterError(f"node {node} ({host}) of {where} does not see "
                                   f"{Path(missing[0]).parent} (the marker file the driver "
                                   f"wrote there is not there): {contract}")
        if late:
            node = refs[late[0]].get("NodeManagerAddress", "?")
            raise ClusterError(f"node {node} of {where} did not answer the shared-folder probe "
                               f"within {PROBE_TIMEOUT_S:g} s; {contract}")
    finally:
        for m in markers:
            m.unlink(missing_ok=True)


def _absolute(value: Any) -> Any:
    """A path argument made absolute on the driver (a task resolves a relative one in its
    raylet's working directory; issue 30): ``Path`` values, and strings under keys that name
    a folder or file (``*_dir``, ``*_path``, ``*_file``)."""
    return str(Path(value).resolve()) if isinstance(value, str) else Path(value).resolve()


def _absolute_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    return {k: _absolute(v) if isinstance(v, Path) or (
        isinstance(v, str) and k.endswith(("_dir", "_path", "_file"))) else v
        for k, v in kwargs.items()}


def _output_folders(arg_lists: Sequence[tuple[Any, ...]]) -> list[Path]:
    """The folders the tasks of :func:`evaluate_tasks` write into (parents of their
    ``out_dir``), for :func:`check_shared`."""
    out = []
    for _, _, kwargs in arg_lists:
        if kwargs.get("out_dir") is not None:
            out.append(Path(kwargs["out_dir"]).parent)
    return out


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
            arg_lists.append((c[0], tuple(c[1]), _absolute_kwargs(dict(c[2]))
                              if len(c) == 3 else {}))
        else:
            raise TypeError(f"a call must be a callable, (fn, args) or (fn, args, kwargs); got "
                            f"{c!r}")
    if local or not arg_lists:
        return [fn(*args, **kwargs) for fn, args, kwargs in arg_lists]
    import ray

    with ray_session(address, num_cpus) as session:
        if session.address:  # a cluster: every node must see the output folders (D99)
            check_shared(_output_folders(arg_lists), session.address)
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_call)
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
    """One keyed run (inside a Ray task, or in this process): train with resume, then write
    run.json.

    A damaged or unsealed checkpoint (:class:`~aamrepro.learn.train.CorruptCheckpoint`) is set
    aside as ``checkpoint.corrupt-<n>.pt`` (kept, for inspection) and the run trains afresh; the
    returned facts say so (``set_aside``, ``set_aside_reason``) and the driver prints one line
    per such run. A diverged run raises :class:`~aamrepro.learn.train.TrainingDiverged` (its
    metrics.json says so). run.json holds only what the config and seed determine; the session
    facts (wall time, the episode resumed from) are in the returned dict and timing.json."""
    _one_thread()
    from aamrepro.files import set_aside
    from aamrepro.learn.train import CorruptCheckpoint

    cfg = Config.from_dict(cfg_dict)
    if run_key(cfg) != key:  # the key is recomputed where the run is made
        raise RuntimeError(f"run {key}: the config sent to the worker has key {run_key(cfg)}")
    aside = reason = None
    try:
        result = _train_when_free(cfg, seed, out_dir)
    except CorruptCheckpoint as err:
        aside, reason = set_aside(err.path, "corrupt"), err.problem
        result = _train_when_free(cfg, seed, out_dir)
    m = result.metrics
    facts: dict[str, Any] = {"episodes": m["episodes"]}
    if aside is not None:
        facts["corrupt_checkpoint_set_aside"] = aside.name
    atomic_write_text(Path(out_dir) / RUN_FILE,
                      json.dumps(_run_meta(key, seed, cfg_dict, studies, facts), indent=2) + "\n")
    out = {"key": key, **facts, "resumed_from_episode": m["resumed_from_episode"],
           "wall_time_s": m["wall_time_s"]}
    if aside is not None:
        out.update(set_aside=str(aside), set_aside_reason=reason)
    return out


def _when_free(call: Callable[[], Any]) -> Any:
    """``call()``; a run folder still locked by the worker of a node just lost (it exits within
    a second, :func:`_watch_raylet`) is waited for up to :data:`LOCK_WAIT_S`, so that Ray's
    retry of the lost task resumes it (D100)."""
    from aamrepro.files import FolderLocked

    deadline = time.monotonic() + LOCK_WAIT_S
    while True:
        try:
            return call()
        except FolderLocked:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.5)


def _train_when_free(cfg: Config, seed: int, out_dir: str) -> Any:
    """:func:`aamrepro.learn.train.train` with resume, once its folder is free."""
    from aamrepro.learn.train import train

    return _when_free(lambda: train(cfg, seed, out_dir, resume=True, progress=False))


def _report_set_aside(facts: dict[str, Any]) -> None:
    """One line per run whose checkpoint was set aside (the driver's terminal, not only
    run.json): retraining from episode 0 can cost a paper-scale run's time."""
    if facts.get("set_aside"):
        print(f"aamrepro: notice: run {facts['key']}: checkpoint set aside as "
              f"{facts['set_aside']} ({facts['set_aside_reason']}); retrained from episode 0",
              file=sys.stderr, flush=True)


def train_runs(specs: Sequence[RunSpec], runs_dir: str | Path, *, address: str | None = None,
               num_cpus: int | None = None, max_parallel: int | None = None,
               progress: bool = True, local: bool = False,
               stack_seeds: int | None = None, split_stacks: bool = True) -> dict[str, Path]:
    """Train every distinct run of ``specs`` into ``runs_dir/<key>/`` and write
    ``runs_dir/index.json``; return key -> run folder (model §18).

    Finished runs are skipped; unfinished ones resume from their checkpoints. Each run trains
    with :func:`~aamrepro.orchestration.studies.training_config` of its first spec (one torch
    thread). The runs still to train are grouped into stacks (:func:`plan_stacks`, D81): the
    runs that differ only in their seed train as one stack, one Ray task
    (:func:`aamrepro.learn.train.train_stack`; each seed bit-identical to training alone, its
    outputs in its own folder), split into sub-stacks while Ray has more workers than stacks;
    ``stack_seeds`` caps the seeds of one stack (1: every run alone, as before D81);
    ``split_stacks`` lets the sweep split a stack when a worker would idle (D113; False: the
    scheduler before it, for benchmarks/bench_split.py).
    ``max_parallel`` caps the stacks in flight (default: as many as Ray schedules, one CPU
    each); ``local=True`` trains them here one after the other, without Ray (the smoke study).
    """
    runs_dir = Path(runs_dir).resolve()  # tasks get absolute paths (a cluster, issue 30)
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
            (run_dir / SPLIT_FLAG).unlink(missing_ok=True)  # a killed sweep's request
            todo.append((cfg_dict, first.seed, str(run_dir), key, studies))
    if todo and local:
        for stack in plan_stacks(todo, 1, stack_seeds):
            for facts in _train_stack_task(stack):
                _report_set_aside(facts)
    elif todo:
        import ray

        with ray_session(address, num_cpus) as session:
            workers = max(1, int(session.num_cpus))
            if max_parallel:
                workers = min(workers, max(1, int(max_parallel)))
            stacks = plan_stacks(todo, workers, stack_seeds)
            if session.address:  # a cluster: every node must see runs_dir (D99)
                check_shared([runs_dir], session.address)
            remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_train_stack_remote)
            _run_stacks(remote, stacks, workers=workers, progress=progress, split=split_stacks,
                        desc=f"runs ({len(groups) - len(todo)} of {len(groups)} done before)")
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
    ``stack_seeds = 1`` trains every run alone. Runs of unequal length still leave a worker
    idle beside a stack; :func:`_run_stacks` then splits the stack at its checkpoints (D113)."""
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


#: A file in a stacked run's folder by which the sweep asks the run's stack to stop right after
#: its next checkpoint, so that its seeds go on alone on the workers that went idle (D113).
SPLIT_FLAG = ".split-requested"


class _SplitRequested(Exception):
    """A stacked seed stopped right after a checkpoint: its stack is to be split (D113)."""


def _run_stacks(remote_fn: Any, stacks: list[list[RunTask]], *, workers: int, progress: bool,
                desc: str, split: bool = True) -> None:
    """Train the planned stacks on ``workers`` Ray workers, never leaving one idle while a
    stack could be split (D113, issue 27 item 3).

    :func:`plan_stacks` balances the seeds, but runs of unequal length (a 2-seed stack of
    primary beside seed 44 and the short literal run) still leave a worker idle for the stack's
    second half. Once no stack is waiting and a worker is free, the largest stack in flight is
    asked (:data:`SPLIT_FLAG`) to stop each seed right after its next checkpoint; its seeds
    then resume alone (bit-identical: a seed's checkpoint is that of its lone run, D81), one
    per free worker. A failed task raises once the others have finished."""
    import ray

    queue = deque(stacks)
    pending: dict[Any, list[RunTask]] = {}
    asked: set[Any] = set()
    how: dict[str, dict[str, Any]] = {}  # run folder -> how its stack was split
    errors: list[BaseException] = []
    bar = None
    if progress and stacks:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(len(st) for st in stacks), desc=desc, unit="run")
    try:
        while queue or pending:
            while queue and len(pending) < workers:
                st = queue.popleft()
                pending[remote_fn.remote(st)] = st
            splittable = [r for r, st in pending.items() if len(st) > 1 and r not in asked]
            if split and not queue and len(pending) < workers and splittable:
                ref = max(splittable, key=lambda r: len(pending[r]))
                for task in pending[ref]:
                    atomic_write_text(Path(task[2]) / SPLIT_FLAG, "split at the next "
                                      "checkpoint: a worker is idle\n")
                asked.add(ref)
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                st = pending.pop(ref)
                if ref in asked:  # a stack that finished before it could split keeps no flag
                    asked.discard(ref)
                    for task in st:
                        (Path(task[2]) / SPLIT_FLAG).unlink(missing_ok=True)
                try:
                    facts = ray.get(ref)
                except Exception as err:  # noqa: BLE001 - reported below, after the others
                    errors.append(err)
                    continue
                if facts and all(f.get("split") for f in facts):
                    queue.extend([task] for task in st)  # each seed alone, from its checkpoint
                    for task, f in zip(st, facts):
                        how[task[2]] = {"split_from_stack": f["stack_seeds"],
                                        "split_after_episode": f["after_episode"]}
                    # not printed: a notebook's output is hashed, and a split depends on timing
                    _LOG.info("stack of seeds %s split after episode %s: a worker was idle",
                              facts[0]["stack_seeds"], min(f["after_episode"] for f in facts))
                    continue
                for task, f in zip(st, facts):
                    if task[2] in how:  # a session fact, beside the run (D98)
                        _add_timing(Path(task[2]), how.pop(task[2]))
                    _report_set_aside(f)
                if bar is not None:
                    bar.update(len(facts))
    except BaseException:
        for ref in pending:  # interrupted: stop what is still running (checkpoints remain)
            ray.cancel(ref, force=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    if errors:
        raise RuntimeError(f"{len(errors)} training task(s) failed; the first: {errors[0]}"
                           ) from errors[0]


def _split_watch(cfg: Config, seeds: Sequence[int], dirs: Sequence[str]
                 ) -> Callable[[dict[str, Any]], None]:
    """``train_stack``'s ``on_episode``: raise :class:`_SplitRequested` in a seed's thread at
    the first episode after one of its checkpoints once its folder holds :data:`SPLIT_FLAG`
    (its batch is then flown again on resume; nothing written after the checkpoint is kept)."""
    pe, ce = cfg.train.parallel_episodes, cfg.train.checkpoint_every
    flags = {int(s): Path(d) / SPLIT_FLAG for s, d in zip(seeds, dirs)}

    def on_episode(info: dict[str, Any]) -> None:
        before = int(info["episode"]) - 1  # batches end on multiples of parallel_episodes
        if before % pe == 0 and before // ce > (before - pe) // ce \
                and flags[int(info["seed"])].exists():
            raise _SplitRequested(f"seed {info['seed']}: split after episode {before}")

    return on_episode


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
    from aamrepro.learn.train import CorruptCheckpoint, TrainingDiverged

    cfg = Config.from_dict(stack[0][0])
    for cfg_dict, _seed, _out, key, _studies in stack:
        if run_key(Config.from_dict(cfg_dict)) != key:  # recomputed where the run is made
            raise RuntimeError(f"run {key}: the config sent to the worker has another key")
    seeds, dirs = [t[1] for t in stack], [t[2] for t in stack]
    aside: dict[str, tuple[str, str]] = {}  # run folder -> (set-aside name, reason)
    for _ in range(len(stack) + 1):
        try:
            results = _train_stack_when_free(cfg, seeds, dirs)
            break
        except CorruptCheckpoint as err:
            moved = set_aside(err.path, "corrupt")
            aside[str(Path(err.path).parent)] = (str(moved), err.problem)
        except TrainingDiverged:
            # as lone runs: a finished seed resumes at its last checkpoint (bit-identical) and
            # gets its run.json; the diverged one raises after the others
            return _each_alone(stack)
        except _SplitRequested:  # the sweep runs each seed alone from here (D113)
            from aamrepro.learn.train import TIMING_NAME

            for d in dirs:
                (Path(d) / SPLIT_FLAG).unlink(missing_ok=True)
            return [{"key": t[3], "split": True, "stack_seeds": seeds, "after_episode":
                     (_read_json(Path(t[2]) / TIMING_NAME) or {}).get("checkpoint_episode", 0)}
                    for t in stack]
    else:
        raise RuntimeError(f"stack {seeds}: checkpoints kept failing to load")
    out = []
    for (cfg_dict, seed, out_dir, key, studies), result in zip(stack, results):
        m = result.metrics
        facts: dict[str, Any] = {"episodes": m["episodes"]}  # run.json: config and seed only
        if out_dir in aside:
            facts["corrupt_checkpoint_set_aside"] = Path(aside[out_dir][0]).name
        atomic_write_text(Path(out_dir) / RUN_FILE, json.dumps(
            _run_meta(key, seed, cfg_dict, studies, facts), indent=2) + "\n")
        entry = {"key": key, **facts, "resumed_from_episode": m["resumed_from_episode"],
                 "wall_time_s": m["wall_time_s"], "stack_seeds": seeds}
        _add_timing(Path(out_dir), {"stack_seeds": seeds})  # a session fact, beside the run
        if out_dir in aside:
            entry.update(set_aside=aside[out_dir][0], set_aside_reason=aside[out_dir][1])
        out.append(entry)
    return out


def _add_timing(run_dir: Path, facts: dict[str, Any]) -> None:
    """Add session facts to the run's timing.json (outside the DVC hash, D98)."""
    from aamrepro.learn.train import TIMING_NAME

    path = run_dir / TIMING_NAME
    old = _read_json(path) or {}
    atomic_write_text(path, json.dumps({**old, **facts}, indent=2) + "\n")


def _each_alone(stack: list[RunTask]) -> list[dict[str, Any]]:
    """Every run of ``stack`` as :func:`_train_task`; the first divergence raised last."""
    from aamrepro.learn.train import TrainingDiverged

    out: list[dict[str, Any]] = []
    first: TrainingDiverged | None = None
    for task in stack:
        try:
            out.append(_train_task(*task))
        except TrainingDiverged as err:
            first = first or err
    if first is not None:
        raise first
    return out


def _train_stack_when_free(cfg: Config, seeds: list[int], dirs: list[str]) -> Any:
    """:func:`~aamrepro.learn.train.train_stack` with resume, once its folders are free."""
    from aamrepro.learn.train import train_stack

    return _when_free(lambda: train_stack(cfg, seeds, dirs, resume=True, progress=False,
                                          on_episode=_split_watch(cfg, seeds, dirs)))


def _train_stack_remote(stack: list[RunTask]) -> list[dict[str, Any]]:
    """:func:`_train_stack_task` in a Ray worker, which exits with its raylet."""
    _watch_raylet()
    return _train_stack_task(stack)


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
