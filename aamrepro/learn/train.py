"""Two-policy DQN training at paper scale (model §12, paper §Training Procedure).

``train(config, seed, out_dir)`` runs the paper's protocol: episode after episode, draw the
traffic (N_eVTOL, N_UAV ~ U_Z(4, 18), per-type D_min ~ U(150, 350) m), fly T = 50 steps in which
every active aircraft observes, acts epsilon-greedily with its type's policy and writes its
transition to its type's replay buffer; after every environment step each policy whose buffer
holds >= ``learning_starts`` transitions takes one gradient step; the target networks are
synced every ``target_sync_episodes`` episodes and epsilon decays per episode
(eq:epsilon_decay).

Outputs in ``out_dir`` (each written atomically: temporary file in the same directory, then
``os.replace``; nothing half-written is ever where a later stage reads):

* ``policy_uav.pt``, ``policy_evtol.pt`` -- :func:`aamrepro.learn.dqn.save_policy` files
  (state_dict, obs_scale, architecture, the config dict they were trained under);
* ``train_log.csv`` -- one row per episode (:data:`LOG_COLUMNS`);
* ``metrics.json`` -- convergence check of model §12 (relative change of the 100-episode moving
  average between episodes E - 10 and E), wall time, throughput;
* ``checkpoint.pt`` -- everything needed to continue bit-identically: networks, targets, Adam
  states, replay buffers, every RNG state, the episode index and the log so far.

While training runs, the log grows in ``train_log.partial.csv`` (appended and flushed every
episode, for watching progress); ``train_log.csv`` appears only when training has finished.

Integrity and safe starts (issue 11): checkpoint and policy files carry a SHA-256 seal
(:func:`aamrepro.files.seal_zip`); a checkpoint with flipped bytes, truncated or holding a
non-finite tensor is refused (:class:`CorruptCheckpoint`). A loss that is not finite or exceeds
:data:`DIVERGENCE_LOSS` stops the run (:class:`TrainingDiverged`) with ``metrics.json`` marking
it ``"status": "diverged"``, ``"converged": false`` and no policy files. ``train`` holds the
folder's lock (:func:`aamrepro.files.folder_lock`, which also checks that it is writable),
removes stale temporary files of killed runs, builds the simulator and takes one probe step
before it touches any previous output, and never deletes a checkpoint unless ``overwrite=True``
(``resume=False`` sets it aside as ``checkpoint.prev-<n>.pt``).

Randomness: one ``numpy.random.SeedSequence(seed)`` spawns independent Generators for the
scenario draws (counts, thresholds, traffic), the flight (observation and process noise),
exploration and replay sampling, plus the seed of the torch Generator that initialises the
networks. No global RNG is used; torch runs with deterministic algorithms.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aamrepro import numerics
from aamrepro.config import Config, ConfigError, apply_surveillance, without_later_defaults
from aamrepro.convergence import convergence_check, moving_average
from aamrepro.files import (
    CorruptFileError,
    FolderNotWritable,
    clean_stale_temps,
    folder_lock,
    set_aside,
)
from aamrepro.learn.collect import TransitionWriter
from aamrepro.learn.dqn import (
    DQNLearner,
    ReplayBuffer,
    atomic_torch_save,
    atomic_write_bytes,
    denormals_flushed,
    epsilon,
    load_checked,
    save_policy,
)
from aamrepro.learn.seam import Learner, LearnerFactory, ready_policies
from aamrepro.learn.stack import StackedLearner
from aamrepro.sim import traffic
from aamrepro.sim.core import (
    CONTROLLED_LANDED,
    EMERGENCY_LANDED,
    EVTOL,
    TYPE_NAMES,
    UAV,
    VALID_EXIT,
    Simulator,
)
from aamrepro.sim.rollout import pair_event_counts, rollout, stepwise_sum

__all__ = ["train", "train_stack", "TrainResult", "PhaseTimer", "LOG_COLUMNS", "OUTPUT_FILES",
           "CHECKPOINT_NAME", "rng_streams", "CheckpointMismatch", "CorruptCheckpoint",
           "TrainingDiverged", "DIVERGENCE_LOSS", "load_checkpoint"]

#: Per-episode log columns. Rewards are summed over the episode's agents and steps; LOS events
#: and collisions are pair events (maximal runs of consecutive steps, model §9 [A]); losses are
#: the mean squared TD error over the episode's gradient steps (NaN before learning starts).
LOG_COLUMNS: tuple[str, ...] = (
    "episode", "n_agents", "n_uav", "n_evtol", "steps", "total_reward", "reward_uav",
    "reward_evtol", "los_events", "los_agent_steps", "collisions", "landings", "valid_exits",
    "epsilon", "loss_uav", "loss_evtol", "updates_uav", "updates_evtol",
)
_INT_COLUMNS = {"episode", "n_agents", "n_uav", "n_evtol", "steps", "los_events",
                "los_agent_steps", "collisions", "landings", "valid_exits", "updates_uav",
                "updates_evtol"}

CHECKPOINT_NAME = "checkpoint.pt"
PARTIAL_LOG_NAME = "train_log.partial.csv"
OUTPUT_FILES: dict[str, str] = {"policy_uav": "policy_uav.pt", "policy_evtol": "policy_evtol.pt",
                                "log": "train_log.csv", "metrics": "metrics.json"}
_CHECKPOINT_FORMAT = 1
#: Config fields that may differ between a checkpoint and the run that resumes it: they do not
#: change the trajectory of the episodes already run (``episodes`` may be raised to extend).
_RESUMABLE_CHANGES = {"episodes", "checkpoint_every"}
#: Divergence bound on the loss of one gradient step (the mean squared TD error of a
#: mini-batch). With |r| of at most ~1e3 per step and gamma = 0.99, |Q| stays below ~1e5, so a
#: squared TD error above 1e12 (a TD error of 1e6) means the learner has diverged; a NaN or
#: inf loss always does (docs/deviations.md D43).
DIVERGENCE_LOSS = 1e12
_LOSS_COLUMNS = ("loss_uav", "loss_evtol")
_REWARD = LOG_COLUMNS.index("total_reward")


class CheckpointMismatch(ConfigError):
    """``resume=True`` found a checkpoint that this run cannot continue: another checkpoint
    format, seed or config, or more episodes already run than ``train.episodes``."""


class CorruptCheckpoint(CorruptFileError, CheckpointMismatch):
    """The checkpoint is damaged (flipped bytes, truncated, a non-finite tensor). A
    :class:`CheckpointMismatch` too, so callers that train afresh on a mismatch do so here; the
    pipeline's runner sets the file aside as ``checkpoint.corrupt-<n>.pt`` first."""


class TrainingDiverged(RuntimeError):
    """A loss was not finite or exceeded :data:`DIVERGENCE_LOSS`: training stopped, and
    ``metrics.json`` in the output folder says ``"status": "diverged"``."""

    def __init__(self, message: str, metrics: dict[str, Any]) -> None:
        super().__init__(message)
        self.metrics = metrics


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------
class PhaseTimer:
    """Optional profiler: wall seconds accumulated per phase of the training loop.

    ``lap(name)`` charges the time since the previous lap to ``name``. Phases: ``reset``,
    ``observe``, ``act``, ``env_step``, ``buffer``, ``learn``, ``log``. ``clock`` may be
    ``time.thread_time`` (CPU time of the training thread) to profile on a busy machine.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.seconds: dict[str, float] = {}
        self.clock = clock
        self._last = clock()

    def start(self) -> None:
        self._last = self.clock()

    def lap(self, name: str) -> None:
        now = self.clock()
        self.seconds[name] = self.seconds.get(name, 0.0) + (now - self._last)
        self._last = now

    def shares(self) -> dict[str, float]:
        total = sum(self.seconds.values())
        return {k: v / total for k, v in self.seconds.items()} if total > 0 else {}


class _NoTimer:
    def start(self) -> None:
        pass

    def lap(self, name: str) -> None:
        pass


def _format_value(col: str, v: float) -> str:
    # repr of a float round-trips exactly, so a resumed log is byte-identical
    if col in _INT_COLUMNS:
        return str(int(v))
    return repr(float(v))


def _csv_text(rows: list[tuple[float, ...]], header: bool = True) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(LOG_COLUMNS)
    for row in rows:
        w.writerow([_format_value(c, v) for c, v in zip(LOG_COLUMNS, row)])
    return buf.getvalue()


def rng_streams(seed: int) -> dict[str, Any]:
    """Independent random streams derived from ``seed`` (numpy SeedSequence.spawn).

    ``scenario``: counts, thresholds and traffic at reset; ``flight``: observation and process
    noise; ``explore``: epsilon-greedy; ``replay``: mini-batch sampling; ``torch``: network
    initialisation. Separate streams keep, for example, the sequence of training scenarios
    independent of how often the learner samples.
    """
    ss = np.random.SeedSequence(seed)
    scenario, flight, explore, replay, init = ss.spawn(5)
    gen = torch.Generator()
    gen.manual_seed(int(init.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)))
    return {"scenario": np.random.default_rng(scenario), "flight": np.random.default_rng(flight),
            "explore": np.random.default_rng(explore), "replay": np.random.default_rng(replay),
            "torch": gen}


@contextmanager
def _torch_settings(threads: int) -> Iterator[None]:
    """Deterministic algorithms, ``threads`` intra-op threads and flushed subnormals for the
    duration of training; the caller's settings are restored afterwards."""
    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    try:
        with denormals_flushed():
            yield
    finally:
        torch.use_deterministic_algorithms(prev_det)
        torch.set_num_threads(prev_threads)


def _config_diff(saved: dict[str, Any], now: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(saved) | set(now)):
        a, b = saved.get(key), now.get(key)
        name = f"{prefix}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += _config_diff(a, b, name + ".")
        elif a != b:
            out.append(f"{name}: checkpoint {a!r}, now {b!r}")
    return out


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What :func:`train` produced; paths point into ``out_dir``."""

    out_dir: Path
    episodes: int
    metrics: dict[str, Any]
    paths: dict[str, Path]
    learner: Learner = field(repr=False)
    timer: PhaseTimer | None = field(default=None, repr=False)

    def read_log(self) -> Any:
        """The per-episode log as a pandas DataFrame."""
        import pandas as pd

        return pd.read_csv(self.paths["log"])


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------
def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and check a checkpoint written by :func:`train`: its seal, that it unpickles, that
    every tensor is finite (the log's loss columns may be NaN: no update yet), and its shape.
    Raises :class:`CorruptCheckpoint` naming the file, else returns the checkpoint dict.
    Checkpoints written before the seals existed are refused unless the user opts in
    (``--allow-unsealed`` / ``AAMREPRO_ALLOW_UNSEALED=1``; D63)."""
    hint = (f"it was not used; train with resume=False (which sets it aside as "
            f"{Path(path).stem}.prev-<n>.pt) or move it away to train afresh")
    try:
        ck = load_checked(path, "checkpoint", finite_skip=("log",))
    except CorruptFileError as err:
        raise CorruptCheckpoint(err.path, err.problem, hint) from None
    log = ck.get("log") if isinstance(ck, dict) else None
    if not isinstance(log, torch.Tensor) or log.ndim != 2 or log.shape[1] != len(LOG_COLUMNS):
        raise CorruptCheckpoint(path, "it holds no training log of this package", hint)
    loss_cols = [LOG_COLUMNS.index(c) for c in _LOSS_COLUMNS]
    other = [i for i in range(len(LOG_COLUMNS)) if i not in loss_cols]
    if not bool(torch.isfinite(log[:, other]).all()) or bool(log[:, loss_cols].isinf().any()):
        raise CorruptCheckpoint(path, "non-finite values (NaN or inf) in log", hint)
    return ck


def train(config: Config, seed: int | None = None, out_dir: str | Path = "runs/train",
          resume: bool = False, *, overwrite: bool = False, progress: bool = True,
          profiler: PhaseTimer | None = None,
          on_episode: Callable[[dict[str, Any]], None] | None = None,
          learner: LearnerFactory = DQNLearner) -> TrainResult:
    """Train the UAV and eVTOL DQN policies together (model §12) and write the outputs.

    Parameters
    ----------
    config : the full :class:`~aamrepro.config.Config` (``env``, ``dqn``, ``train`` are used).
    seed : master seed; ``None`` uses ``config.train.seed`` (the paper's 42).
    out_dir : output directory; created if missing (its parent must exist).
    resume : continue from ``out_dir/checkpoint.pt`` if there is one; the result is then
        bit-identical to an uninterrupted run. Without a checkpoint, training starts afresh.
        A damaged checkpoint raises :class:`CorruptCheckpoint` (nothing is touched).
        ``resume=False`` starts afresh: an existing checkpoint is set aside as
        ``checkpoint.prev-<n>.pt`` (kept) and the other previous outputs are removed.
    overwrite : with a fresh start, delete an existing checkpoint instead of setting it aside.
    progress : show a tqdm bar with the 100-episode moving-average reward.
    profiler : a :class:`PhaseTimer` that accumulates wall time per phase (benchmarks).
    on_episode : called after each episode with ``{"episode", "row", "learner", "seed"}``
        (tests, notebooks); an exception raised there stops training like a kill would.
    learner : the learner seam (:class:`aamrepro.learn.seam.Learner`): a factory
        ``(obs_scales, dqn_config, torch_generator) -> Learner``. The default is the fused
        :class:`~aamrepro.learn.dqn.DQNLearner`; :class:`~aamrepro.learn.reference.
        ReferenceLearner` trains the same run with the textbook update.

    Before anything of a previous run is touched: the seed is checked, the folder's lock is
    taken, stale temporary files are removed, and the simulator, learner and buffers are built
    and one probe step is taken at the largest training traffic. A loss that is not finite or
    above :data:`DIVERGENCE_LOSS` raises :class:`TrainingDiverged` after writing
    ``metrics.json``. Several seeds train together with :func:`train_stack`.
    """
    config, seed = _with_seed(config, seed)
    out, paths = _open_folder(out_dir)
    with folder_lock(out):
        clean_stale_temps(out, [p.name for p in paths.values()])
        with _torch_settings(config.train.torch_threads):
            run = _prepare(config, seed, out, paths, resume, overwrite, progress, learner)
            _episodes(run, profiler, progress, on_episode)
            return _finish(run, profiler)


def train_stack(config: Config, seeds: Sequence[int], out_dirs: Sequence[str | Path],
                resume: bool = False, *, overwrite: bool = False, progress: bool = True,
                profilers: Sequence[PhaseTimer | None] | None = None,
                on_episode: Callable[[dict[str, Any]], None] | None = None,
                stack_out: list[StackedLearner] | None = None) -> list[TrainResult]:
    """Train ``seeds`` (one run each, into ``out_dirs``) as one stack (D81).

    Every seed's outputs, checkpoints and numbers are those of :func:`train` with the same
    config, seed and folder -- bit for bit (tests/test_stack.py): the seeds share only the
    batched gradient step of :class:`aamrepro.learn.stack.StackedLearner`. Each seed flies its
    own episodes in its own thread; ``resume`` continues each from its own checkpoint, even at
    different episodes. A seed that fails (divergence, a damaged checkpoint, an exception in
    ``on_episode``) stops only itself; the first failure is raised once the others finish.
    ``stack_out``, if given, receives the stacked learner (benchmarks read its step time).
    """
    seeds = [int(s) for s in seeds]
    if len(seeds) != len(out_dirs) or not seeds:
        raise ConfigError(f"train_stack: {len(seeds)} seeds for {len(out_dirs)} folders; give "
                          "one folder per seed (at least one)")
    folders = [_open_folder(d) for d in out_dirs]
    if len({p for p, _ in folders}) != len(folders):
        raise ConfigError(f"train_stack: out_dirs {list(map(str, out_dirs))} repeat a folder")
    timers = list(profilers) if profilers is not None else [None] * len(seeds)
    with ExitStack() as locks, _torch_settings(config.train.torch_threads):
        runs = []
        for s, (out, paths) in zip(seeds, folders):
            locks.enter_context(folder_lock(out))
            clean_stale_temps(out, [p.name for p in paths.values()])
            cfg, s = _with_seed(config, s)
            runs.append(_prepare(cfg, s, out, paths, resume, overwrite, progress, DQNLearner))
        stack = StackedLearner([r.learner for r in runs], config.dqn)
        for i, r in enumerate(runs):
            r.learner = stack.seed(i)
        if stack_out is not None:
            stack_out.append(stack)
        return _run_threads(runs, timers, progress, on_episode)


def _run_threads(runs: list[_Run], timers: list[PhaseTimer | None], progress: bool,
                 on_episode: Callable[[dict[str, Any]], None] | None) -> list[TrainResult]:
    """One thread per seed of a stack; results in seed order, the first failure raised."""
    results: list[TrainResult | None] = [None] * len(runs)
    errors: list[BaseException | None] = [None] * len(runs)

    def one(i: int) -> None:
        run = runs[i]
        try:
            with denormals_flushed():  # a per-thread CPU flag (learn/stack.py)
                try:
                    _episodes(run, timers[i], progress, on_episode)
                finally:
                    run.learner.leave()  # type: ignore[attr-defined]
                results[i] = _finish(run, timers[i])
        except BaseException as err:  # noqa: BLE001 - raised in the caller's thread below
            errors[i] = err

    # daemon: a driver interrupted while it waits here exits (the files are written atomically)
    threads = [threading.Thread(target=one, args=(i,), name=f"seed-{r.seed}", daemon=True)
               for i, r in enumerate(runs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for err in errors:
        if err is not None:
            raise err
    return [r for r in results if r is not None]


def _with_seed(config: Config, seed: int | None) -> tuple[Config, int]:
    """The run's seed (``None``: ``train.seed``), checked, and the config recording it."""
    seed = config.train.seed if seed is None else int(seed)
    if seed < 0:
        raise ConfigError(f"seed = {seed} is out of range; allowed range [0, inf)")
    if seed != config.train.seed:  # the saved config then records the seed actually used
        config = config.replace(train=config.train.replace(seed=seed))
    return config, seed


def _open_folder(out_dir: str | Path) -> tuple[Path, dict[str, Path]]:
    """Create the output folder (its parent must exist) and name its files."""
    out = Path(out_dir)
    if not out.parent.exists():
        raise FileNotFoundError(f"the parent directory of out_dir {out} does not exist: "
                                f"{out.parent}")
    try:
        out.mkdir(exist_ok=True)
    except PermissionError as err:
        raise FolderNotWritable(f"output folder {out} cannot be created ({err.strerror}); fix "
                                f"the permissions of {out.parent} or choose another folder"
                                ) from None
    paths = {k: out / v for k, v in OUTPUT_FILES.items()}
    paths["checkpoint"] = out / CHECKPOINT_NAME
    paths["partial_log"] = out / PARTIAL_LOG_NAME
    return out, paths


def _first_step(sim: Simulator, config: Config) -> None:
    """One reset, observation and step at the largest training traffic and batch, on a
    throwaway Generator (the training streams are not touched): a config that cannot fly
    fails here, before any previous output is touched."""
    rng = np.random.default_rng(0)
    b, n = config.train.parallel_episodes, sim.cfg.traffic.train_count_max
    state = sim.reset(rng, np.full(b, n), np.full(b, n), separation_m=None)
    sim.observe(state, rng)
    action = int(config.dqn.allowed_actions[0])
    sim.step(state, np.full(state.shape, action, dtype=np.int64), rng)


@dataclass
class _Run:
    """Everything one seed's training holds between episodes (what a checkpoint stores)."""

    config: Config
    seed: int
    out: Path
    paths: dict[str, Path]
    sim: Simulator
    rngs: dict[str, Any]
    learner: Learner
    buffers: list[ReplayBuffer]
    cfg_dict: dict[str, Any]
    rows: list[tuple[float, ...]] = field(default_factory=list)
    start_episode: int = 0
    wall_before: float = 0.0
    peak: np.ndarray = field(default_factory=lambda: np.zeros(2))  # largest loss per policy
    t0: float = field(default_factory=time.perf_counter)
    last_checkpoint: int = -1

    def elapsed(self) -> float:
        """Wall time of every session of this run so far."""
        return self.wall_before + (time.perf_counter() - self.t0)


def _prepare(config: Config, seed: int, out: Path, paths: dict[str, Path], resume: bool,
             overwrite: bool, progress: bool, make_learner: LearnerFactory) -> _Run:
    """Build the simulator, streams, learner and buffers, take the probe step, then restore
    the checkpoint (``resume``) or clear the previous outputs; the partial log restarts from
    what the checkpoint knows."""
    tc, dc = config.train, config.dqn
    sim = Simulator(apply_surveillance(config.env, tc.surveillance))
    kinds = (UAV, EVTOL)  # learner row k serves aircraft type k (0 = UAV, 1 = eVTOL)
    scales = np.stack([sim.obs_scale(k) for k in kinds])
    rngs = rng_streams(seed)
    learner = make_learner(scales, dc, rngs["torch"])
    buffers = [ReplayBuffer(dc.buffer_capacity, sim.obs_dim, dc.n_step) for _ in kinds]
    _first_step(sim, config)
    # recorded in checkpoints and policy files; the later fields only where they are used
    # (config.LATER_FIELDS), so a run without them writes the files of the code before them
    run = _Run(config, seed, out, paths, sim, rngs, learner, buffers,
               without_later_defaults(config.to_dict()))
    if resume and paths["checkpoint"].exists():
        _restore(run, load_checkpoint(paths["checkpoint"]))
        if progress:  # a resumed run says so (its bar starts at start_episode)
            print(f"train: resuming {out} from its checkpoint at episode "
                  f"{run.start_episode:,} of {tc.episodes:,}", flush=True)
        run.last_checkpoint = run.start_episode
    else:
        if paths["checkpoint"].exists():  # never deleted without overwrite=True
            if overwrite:
                paths["checkpoint"].unlink()
            else:
                set_aside(paths["checkpoint"], "prev")
        for key in ("partial_log", *OUTPUT_FILES):
            paths[key].unlink(missing_ok=True)  # never mix files of two runs
    atomic_write_bytes(paths["partial_log"], _csv_text(run.rows).encode())
    run.t0 = time.perf_counter()
    return run


def _restore(run: _Run, ck: dict[str, Any]) -> None:
    """Continue ``run`` from checkpoint ``ck`` after checking that it is this run's."""
    paths, tc = run.paths, run.config.train
    if ck.get("format") != _CHECKPOINT_FORMAT or ck["seed"] != run.seed:
        raise CheckpointMismatch(f"checkpoint {paths['checkpoint']} is for seed "
                                 f"{ck.get('seed')} (format {ck.get('format')}); this "
                                 f"run has seed {run.seed}")

    def fixed(cfg: dict[str, Any]) -> dict[str, Any]:
        return {**cfg, "train": {k: v for k, v in cfg["train"].items()
                                 if k not in _RESUMABLE_CHANGES}}

    diff = _config_diff(fixed(ck["config"]), fixed(run.cfg_dict))
    if diff:
        raise CheckpointMismatch("cannot resume: the config differs from the "
                                 "checkpoint's in " + "; ".join(diff))
    numerics.check_same(ck.get("numerics"), f"checkpoint {paths['checkpoint']}")
    run.learner.load_state(ck["learner"])
    for buf, state in zip(run.buffers, ck["buffers"]):
        buf.load_state_dict(state)
    for name in ("scenario", "flight", "explore", "replay"):
        run.rngs[name].bit_generator.state = ck["rng"][name]
    run.rngs["torch"].set_state(ck["rng"]["torch"])
    run.start_episode = int(ck["episode"])
    run.rows = [tuple(r) for r in ck["log"].tolist()]
    run.wall_before = float(ck["wall_time_s"])
    if "max_loss" in ck:
        run.peak[:] = ck["max_loss"].numpy()
    elif run.rows:  # a checkpoint from before D43: the episodes' mean losses
        losses = np.array([[r[LOG_COLUMNS.index(c)] for c in _LOSS_COLUMNS] for r in run.rows])
        run.peak[:] = np.nan_to_num(np.nanmax(losses, axis=0, initial=0.0))
    if run.start_episode > tc.episodes:
        raise CheckpointMismatch(f"train.episodes = {tc.episodes} is below the "
                                 f"{run.start_episode} episodes already in the checkpoint")


def _save_checkpoint(run: _Run, episode: int) -> None:
    """Write everything needed to continue bit-identically after ``episode``."""
    state = {
        "format": _CHECKPOINT_FORMAT, "seed": run.seed, "config": run.cfg_dict,
        "episode": episode,
        "log": torch.tensor(run.rows, dtype=torch.float64).reshape(-1, len(LOG_COLUMNS)),
        "learner": run.learner.state(), "buffers": [b.state_dict() for b in run.buffers],
        "rng": {**{n: run.rngs[n].bit_generator.state
                   for n in ("scenario", "flight", "explore", "replay")},
                "torch": run.rngs["torch"].get_state()},
        "wall_time_s": run.elapsed(),
        "max_loss": torch.from_numpy(run.peak.copy()),
        "numerics": numerics.signature(),
    }
    atomic_torch_save(state, run.paths["checkpoint"])
    run.last_checkpoint = episode


def _episodes(run: _Run, profiler: PhaseTimer | None, progress: bool,
              on_episode: Callable[[dict[str, Any]], None] | None) -> None:
    """Batch after batch of ``parallel_episodes`` episodes up to ``train.episodes``: fly,
    log, sync the targets, checkpoint; a divergence writes its metrics and raises."""
    tc = run.config.train
    timer: PhaseTimer | _NoTimer = profiler if profiler is not None else _NoTimer()
    recent = deque((r[_REWARD] for r in run.rows), maxlen=tc.convergence_window)
    bar = _progress_bar(tc.episodes, run.start_episode, progress)
    episode = run.start_episode
    with run.paths["partial_log"].open("a", newline="") as log_fh:
        try:
            while episode < tc.episodes:
                b = min(tc.parallel_episodes, tc.episodes - episode)
                ep_idx = np.arange(episode + 1, episode + b + 1)  # 1-based (eq:training_ep...)
                batch_rows = _run_batch(run.sim, run.learner, run.buffers, run.rngs, ep_idx,
                                        run.config, timer, run.peak)
                if not (np.isfinite(run.peak).all() and run.peak.max() <= DIVERGENCE_LOSS):
                    log_fh.write(_csv_text(batch_rows, header=False))
                    log_fh.flush()
                    _diverged(run.rows + batch_rows, run.config, run.seed, run.elapsed(),
                              run.learner, run.start_episode, run.peak, run.paths)
                _log_batch(run, ep_idx, batch_rows, log_fh, recent, on_episode)
                episode += b
                _show(bar, b, recent, tc.convergence_window, batch_rows[-1])
                if (episode // tc.checkpoint_every) > ((episode - b) // tc.checkpoint_every):
                    _save_checkpoint(run, episode)
                timer.lap("log")
        finally:
            if bar is not None:
                bar.close()


def _log_batch(run: _Run, ep_idx: np.ndarray, batch_rows: list[tuple[float, ...]],
               log_fh: Any, recent: deque[float],
               on_episode: Callable[[dict[str, Any]], None] | None) -> None:
    """Append a batch's rows to the log; theta^- <- theta every ``target_sync_episodes``."""
    for e, row in zip(ep_idx.tolist(), batch_rows):
        run.rows.append(row)
        recent.append(row[_REWARD])
        log_fh.write(_csv_text([row], header=False))
        if e % run.config.dqn.target_sync_episodes == 0:  # every 50 episodes in the paper
            run.learner.sync()
        if on_episode is not None:
            on_episode({"episode": e, "row": dict(zip(LOG_COLUMNS, row)),
                        "learner": run.learner, "seed": run.seed})
    log_fh.flush()


def _show(bar: Any, b: int, recent: deque[float], window: int, last: tuple[float, ...]) -> None:
    """Advance the progress bar; the moving average only once its window is full."""
    if bar is None:
        return
    bar.update(b)
    ma = (f"MA{window}={np.mean(recent):.1f}" if len(recent) == window else
          f"MA({len(recent)} of {window} episodes)")
    bar.set_postfix_str(f"{ma} eps={last[LOG_COLUMNS.index('epsilon')]:.3f}", refresh=False)


def _finish(run: _Run, profiler: PhaseTimer | None) -> TrainResult:
    """The final checkpoint, policies, log and metrics of a completed run."""
    tc = run.config.train
    if run.last_checkpoint != tc.episodes or not run.paths["checkpoint"].exists():
        _save_checkpoint(run, tc.episodes)  # the final state, so a longer run can resume
    metrics = _metrics(run.rows, run.config, run.seed, run.elapsed(), run.learner,
                       run.start_episode)
    metrics.update({"status": "completed", **_loss_facts(run.peak)})
    extra = {"config": run.cfg_dict, "seed": run.seed, "episodes": tc.episodes,
             "numerics": numerics.signature()}
    for k in (UAV, EVTOL):
        save_policy(run.paths[f"policy_{TYPE_NAMES[k]}"], run.learner.policy(k),
                    kind=TYPE_NAMES[k], **extra)
    atomic_write_bytes(run.paths["log"], _csv_text(run.rows).encode())
    atomic_write_bytes(run.paths["metrics"], (json.dumps(metrics, indent=2) + "\n").encode())
    run.paths["partial_log"].unlink(missing_ok=True)
    return TrainResult(out_dir=run.out, episodes=tc.episodes, metrics=metrics,
                       paths=run.paths, learner=run.learner, timer=profiler)


def _loss_facts(peak: np.ndarray) -> dict[str, Any]:
    return {"max_loss": {TYPE_NAMES[k]: float(peak[i]) if np.isfinite(peak[i]) else None
                         for i, k in enumerate((UAV, EVTOL))},
            "divergence_loss": DIVERGENCE_LOSS}


def _diverged(rows: list[tuple[float, ...]], config: Config, seed: int, wall: float,
              learner: Learner, start_episode: int, peak: np.ndarray,
              paths: dict[str, Path]) -> None:
    """Write the failed ``metrics.json`` (no policy files: a diverged policy is never used)
    and raise :class:`TrainingDiverged`."""
    metrics = _metrics(rows, config, seed, wall, learner, start_episode)
    bad = [TYPE_NAMES[k] for i, k in enumerate((UAV, EVTOL))
           if not (np.isfinite(peak[i]) and peak[i] <= DIVERGENCE_LOSS)]
    metrics.update({"status": "diverged", "converged": False, "diverged_at_episode": len(rows),
                    "diverged_policies": bad, **_loss_facts(peak)})
    for key in ("log", "policy_uav", "policy_evtol"):  # a previous session's, now stale
        paths[key].unlink(missing_ok=True)
    atomic_write_bytes(paths["metrics"], (json.dumps(metrics, indent=2) + "\n").encode())
    worst = ", ".join(f"{TYPE_NAMES[k]} {peak[i]:.3g}" for i, k in enumerate((UAV, EVTOL)))
    raise TrainingDiverged(f"training diverged by episode {len(rows)}: largest loss {worst} "
                           f"(bound {DIVERGENCE_LOSS:.0e}, NaN/inf never allowed); lower dqn.lr "
                           f"or check the reward scale; {paths['metrics']} marks the run "
                           f"failed", metrics)


def _progress_bar(total: int, initial: int, enabled: bool) -> Any:
    if not enabled:
        return None
    import os

    from tqdm.auto import tqdm

    # TQDM_MININTERVAL (scripts/run_notebook.sh sets 10 s for logs) is honoured: an explicit
    # mininterval argument would override tqdm's environment defaults
    interval = float(os.environ.get("TQDM_MININTERVAL", "1.0"))
    return tqdm(total=total, initial=initial, desc="train", unit="ep", mininterval=interval)


def _run_batch(sim: Simulator, learner: Learner, buffers: list[ReplayBuffer],
               rngs: dict[str, Any], ep_idx: np.ndarray, config: Config,
               timer: PhaseTimer | _NoTimer, peak: np.ndarray | None = None
               ) -> list[tuple[float, ...]]:
    """Run ``len(ep_idx)`` episodes side by side (1 = the paper's protocol); one log row each.

    Per step (model §4): every active agent observes; each type's agents act with that type's
    policy, epsilon-greedily with their episode's epsilon; the step is applied; every agent
    that flew writes (S, a, r, S', d) to its type's buffer, with S' the observation of the new
    state (zeros for an agent that left, which is then terminal, eq:terminal_target) and d False
    at the horizon (truncation bootstraps, model §11 [A]); then the gradient steps
    (:class:`_BatchStep`). ``peak`` (per policy) is raised in place to the largest loss of one
    gradient step; a NaN loss of a policy that learned sets it to inf.
    """
    b = len(ep_idx)
    timer.start()
    n_evtol, n_uav = traffic.sample_training_counts(rngs["scenario"], sim.cfg, size=b)
    state = sim.reset(rngs["scenario"], n_evtol, n_uav, separation_m=None)
    timer.lap("reset")
    eps_ep = np.asarray(epsilon(ep_idx, config.dqn), dtype=np.float64)
    step = _BatchStep(sim, learner, buffers, rngs, state, eps_ep, config, timer, peak)
    # the episode loop and its counters: the one rollout of aamrepro.sim.rollout
    roll = rollout(sim, state, step.act, rngs["flight"], pair_distance=False,
                   observe_last=True, on_step=step.learn, lap=timer.lap)
    mean_loss = np.where(step.loss_n > 0, step.loss_sum / np.maximum(step.loss_n, 1), np.nan)
    return _batch_rows(roll, ep_idx, n_uav, n_evtol, eps_ep, mean_loss, step.loss_n)


class _BatchStep:
    """The policy and the per-step learning of one batch of episodes (:func:`_run_batch`)."""

    def __init__(self, sim: Simulator, learner: Learner, buffers: list[ReplayBuffer],
                 rngs: dict[str, Any], state: Any, eps_ep: np.ndarray, config: Config,
                 timer: PhaseTimer | _NoTimer, peak: np.ndarray | None) -> None:
        self.sim, self.learner, self.buffers, self.rngs = sim, learner, buffers, rngs
        self.dc, self.timer, self.peak = config.dqn, timer, peak
        self.per_episode = config.train.parallel_grad_steps == "per_episode"
        self.writer = TransitionWriter(buffers, state.shape, sim.obs_dim, self.dc.n_step,
                                       self.dc.gamma)
        self.of_kind = [state.present & (state.kind == k) for k in (UAV, EVTOL)]
        self.eps_slot = np.broadcast_to(eps_ep[:, None], state.kind.shape)
        self.loss_sum = np.zeros(2)
        self.loss_n = np.zeros(2, dtype=np.int64)

    def act(self, obs: Any, st: Any) -> np.ndarray:
        """Each type's agents choose with that type's policy (eq:epsilon_greedy)."""
        actions = np.zeros(st.shape, dtype=np.int64)
        for k, m in enumerate(self.of_kind):
            m = st.active & m
            if m.any():
                actions[m] = self.learner.act(k, obs.obs[m], self.eps_slot[m],
                                              self.rngs["explore"])
        return actions

    def learn(self, t: int, st: Any, obs: Any, actions: np.ndarray, new: Any, res: Any,
              next_obs: Any) -> None:
        """Write the step's transitions, then take its gradient steps."""
        active = st.active
        # (S, a, r, S', d) of every agent that flew (active & type k == acted & type k) to its
        # type's buffer; n-step returns and exits that continue are the writer's
        # (learn/collect.py), which draws an exit observation only under env.exit_continues
        masks = [active & m for m in self.of_kind]
        self.writer.add(masks, obs.obs, actions, res, next_obs.obs,
                        functools.partial(self.sim.observe_at_exit, new, rng=self.rngs["flight"]))
        self.timer.lap("buffer")
        # one gradient step per policy per environment step (model §12), or per
        # dqn.train_every-th step of the episode (0-based t); with B episodes at once,
        # 'per_episode' takes one per episode still flying, keeping the paper's ratio of
        # gradient steps to environment steps
        if t % self.dc.train_every == 0:
            grad_steps = int(active.any(axis=1).sum()) if self.per_episode else 1
        else:
            grad_steps = 0
        learning = np.zeros(len(self.buffers), dtype=bool)
        if grad_steps and self.peak is not None:
            learning[ready_policies(self.buffers, self.dc)] = True
        for _ in range(grad_steps):
            loss = self.learner.update(self.buffers, self.rngs["replay"])
            ok = ~np.isnan(loss)
            self.loss_sum[ok] += loss[ok]
            self.loss_n[ok] += 1
            if self.peak is not None:
                np.fmax(self.peak, np.where(learning & ~ok, np.inf, loss), out=self.peak)
        self.timer.lap("learn")


def _batch_rows(roll: Any, ep_idx: np.ndarray, n_uav: np.ndarray, n_evtol: np.ndarray,
                eps_ep: np.ndarray, mean_loss: np.ndarray, loss_n: np.ndarray
                ) -> list[tuple[float, ...]]:
    """The log rows (:data:`LOG_COLUMNS`) of one batch's rollout."""
    b, state, kind = len(ep_idx), roll.final, roll.initial.kind
    reward_k = np.stack([stepwise_sum(roll.reward, roll.acted & (kind == k))
                         for k in (UAV, EVTOL)])
    steps = roll.acted.any(axis=2).sum(axis=0)
    los_events = pair_event_counts(roll.los_pair, b)
    col_events = pair_event_counts(roll.collision_pair, b)
    los_agent_steps = ((roll.los_count > 0) & roll.acted).sum(axis=(0, 2))
    status = state.status
    landings = ((status == EMERGENCY_LANDED) | (status == CONTROLLED_LANDED)).sum(axis=1)
    exits = (status == VALID_EXIT).sum(axis=1)
    out = []
    for j in range(b):
        nu, ne = int(n_uav[j]), int(n_evtol[j])
        ru, re = float(reward_k[UAV, j]), float(reward_k[EVTOL, j])
        out.append((float(ep_idx[j]), nu + ne, nu, ne, int(steps[j]), ru + re, ru, re,
                    int(los_events[j]), int(los_agent_steps[j]), int(col_events[j]),
                    int(landings[j]), int(exits[j]), float(eps_ep[j]),
                    float(mean_loss[UAV]), float(mean_loss[EVTOL]),
                    int(loss_n[UAV]), int(loss_n[EVTOL])))
    return out


def _metrics(rows: list[tuple[float, ...]], config: Config, seed: int, wall: float,
             learner: Learner, start_episode: int) -> dict[str, Any]:
    """metrics.json: convergence check (model §12, paper §Training Convergence Check) and
    run facts. ``wall_time_s`` sums the wall time of every session of a resumed run."""
    tc = config.train
    rewards = np.array([r[LOG_COLUMNS.index("total_reward")] for r in rows], dtype=float)
    ma = moving_average(rewards, tc.convergence_window) if rewards.size else np.zeros(0)
    m: dict[str, Any] = {
        "episodes": len(rows), "seed": seed,
        "final_moving_average": float(ma[-1]) if ma.size else None,
        "moving_average_window": tc.convergence_window,
        "convergence_lag": tc.convergence_lag, "convergence_tol": tc.convergence_tol,
    }
    try:
        conv = convergence_check(rewards, tc.convergence_window, tc.convergence_lag,
                                 tc.convergence_tol)
        m.update({"ma_before": conv.ma_before, "ma_end": conv.ma_end,
                  "episode_before": conv.episode_before, "episode_end": conv.episode_end,
                  "relative_change": conv.rel_change if math.isfinite(conv.rel_change)
                  else None, "converged": conv.converged, "ma_first": conv.ma_first})
    except ValueError as err:  # too few episodes for two full windows
        m.update({"relative_change": None, "converged": None, "convergence_note": str(err)})
    m.update({
        "wall_time_s": wall, "episodes_per_s": len(rows) / wall if wall > 0 else None,
        "resumed_from_episode": start_episode,
        "gradient_steps": {TYPE_NAMES[k]: int(learner.n_updates[k]) for k in (UAV, EVTOL)},
        "final_epsilon": rows[-1][LOG_COLUMNS.index("epsilon")] if rows else None,
        "parallel_episodes": tc.parallel_episodes,
        "parallel_grad_steps": tc.parallel_grad_steps,
        "torch_threads": tc.torch_threads,
        "numerics": numerics.provenance(),  # CPU, SIMD levels, portable mode (issue 18)
    })
    return m
