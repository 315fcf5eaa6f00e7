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
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aamrepro import numerics
from aamrepro.config import Config, ConfigError, apply_surveillance, without_later_defaults
from aamrepro.convergence import convergence_check, moving_average
from aamrepro.files import (
    ALLOW_UNSEALED_ENV,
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

__all__ = ["train", "TrainResult", "PhaseTimer", "LOG_COLUMNS", "OUTPUT_FILES",
           "CHECKPOINT_NAME", "rng_streams", "CheckpointMismatch", "CorruptCheckpoint",
           "TrainingDiverged", "DIVERGENCE_LOSS", "load_checkpoint", "TIMING_NAME",
           "TIMING_KEYS"]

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
#: The session facts of a run (wall time, speed, the episode it resumed from): kept out of
#: metrics.json, run.json and the checkpoint, so that those are a pure function of config and
#: seed and a DVC hash of the run folder is the same on every reproduction (issue 30, D98;
#: ``.dvcignore`` leaves this file out of the hash). ``TrainResult.metrics`` still holds them.
TIMING_NAME = "timing.json"
TIMING_KEYS = ("wall_time_s", "episodes_per_s", "resumed_from_episode")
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
    learner: DQNLearner = field(repr=False)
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
        if "no integrity seal" in err.problem:  # written before the seals: the opt-in exists
            hint += f", or read it with --allow-unsealed / {ALLOW_UNSEALED_ENV}=1 (D63)"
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
          on_episode: Callable[[dict[str, Any]], None] | None = None) -> TrainResult:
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
    on_episode : called after each episode with ``{"episode", "row", "learner"}`` (tests,
        notebooks); an exception raised there stops training like a kill would.

    Before anything of a previous run is touched: the seed is checked, the folder's lock is
    taken (:class:`~aamrepro.files.FolderLocked` if a live process holds it,
    :class:`~aamrepro.files.FolderNotWritable` if the folder cannot be written), stale
    temporary files are removed, and the simulator, learner and buffers are built and one
    probe step is taken at the largest training traffic. A loss that is not finite or above
    :data:`DIVERGENCE_LOSS` raises :class:`TrainingDiverged` after writing ``metrics.json``.
    """
    seed = config.train.seed if seed is None else int(seed)
    if seed < 0:
        raise ConfigError(f"seed = {seed} is out of range; allowed range [0, inf)")
    if seed != config.train.seed:  # the saved config then records the seed actually used
        config = config.replace(train=config.train.replace(seed=seed))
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
    paths["timing"] = out / TIMING_NAME
    with folder_lock(out):
        clean_stale_temps(out, [p.name for p in paths.values()])
        return _train_locked(config, seed, out, paths, resume, overwrite, progress, profiler,
                             on_episode)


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


def _train_locked(config: Config, seed: int, out: Path, paths: dict[str, Path], resume: bool,
                  overwrite: bool, progress: bool, profiler: PhaseTimer | None,
                  on_episode: Callable[[dict[str, Any]], None] | None) -> TrainResult:
    """:func:`train` once the folder is locked."""
    tc, dc = config.train, config.dqn
    sim = Simulator(apply_surveillance(config.env, tc.surveillance))
    kinds = (UAV, EVTOL)  # learner row k serves aircraft type k (0 = UAV, 1 = eVTOL)
    scales = np.stack([sim.obs_scale(k) for k in kinds])

    with _torch_settings(tc.torch_threads):
        rngs = rng_streams(seed)
        learner = DQNLearner(scales, dc, generator=rngs["torch"])
        buffers = [ReplayBuffer(dc.buffer_capacity, sim.obs_dim, dc.n_step) for _ in kinds]
        _first_step(sim, config)
        rows: list[tuple[float, ...]] = []
        start_episode, wall_before = 0, 0.0
        peak = np.zeros(len(kinds))  # the largest loss of one gradient step, per policy
        # recorded in checkpoints and policy files; the later fields only where they are used
        # (config.LATER_FIELDS), so a run without them writes the files of the code before them
        cfg_dict = without_later_defaults(config.to_dict())

        if resume and paths["checkpoint"].exists():
            ck = load_checkpoint(paths["checkpoint"])
            if ck.get("format") != _CHECKPOINT_FORMAT or ck["seed"] != seed:
                raise CheckpointMismatch(f"checkpoint {paths['checkpoint']} is for seed "
                                         f"{ck.get('seed')} (format {ck.get('format')}); this "
                                         f"run has seed {seed}")
            saved_cfg = {**ck["config"], "train": {k: v for k, v in ck["config"]["train"].items()
                                                   if k not in _RESUMABLE_CHANGES}}
            now_cfg = {**cfg_dict, "train": {k: v for k, v in cfg_dict["train"].items()
                                             if k not in _RESUMABLE_CHANGES}}
            diff = _config_diff(saved_cfg, now_cfg)
            if diff:
                raise CheckpointMismatch("cannot resume: the config differs from the "
                                         "checkpoint's in " + "; ".join(diff))
            numerics.check_same(ck.get("numerics"), f"checkpoint {paths['checkpoint']}")
            learner.load_state_dict(ck["learner"])
            for buf, state in zip(buffers, ck["buffers"]):
                buf.load_state_dict(state)
            for name in ("scenario", "flight", "explore", "replay"):
                rngs[name].bit_generator.state = ck["rng"][name]
            rngs["torch"].set_state(ck["rng"]["torch"])
            start_episode = int(ck["episode"])
            rows = [tuple(r) for r in ck["log"].tolist()]
            wall_before = _wall_before(ck, paths["timing"])
            if "max_loss" in ck:
                peak[:] = ck["max_loss"].numpy()
            elif rows:  # a checkpoint from before D43: the episodes' mean losses
                losses = np.array([[r[LOG_COLUMNS.index(c)] for c in _LOSS_COLUMNS]
                                   for r in rows])
                peak[:] = np.nan_to_num(np.nanmax(losses, axis=0, initial=0.0))
            if start_episode > tc.episodes:
                raise CheckpointMismatch(f"train.episodes = {tc.episodes} is below the "
                                         f"{start_episode} episodes already in the checkpoint")
            if progress:  # a resumed run says so (its bar starts at start_episode)
                print(f"train: resuming {out} from its checkpoint at episode "
                      f"{start_episode:,} of {tc.episodes:,}", flush=True)
        else:
            if paths["checkpoint"].exists():  # never deleted without overwrite=True
                if overwrite:
                    paths["checkpoint"].unlink()
                else:
                    set_aside(paths["checkpoint"], "prev")
            for key in ("partial_log", "timing", *OUTPUT_FILES):
                paths[key].unlink(missing_ok=True)  # never mix files of two runs

        # the partial log always restarts from what the checkpoint knows
        atomic_write_bytes(paths["partial_log"], _csv_text(rows).encode())
        t0 = time.perf_counter()

        def elapsed() -> float:
            return wall_before + (time.perf_counter() - t0)

        def checkpoint(episode: int) -> None:
            state = {
                "format": _CHECKPOINT_FORMAT, "seed": seed, "config": cfg_dict,
                "episode": episode,
                "log": torch.tensor(rows, dtype=torch.float64).reshape(-1, len(LOG_COLUMNS)),
                "learner": learner.state_dict(), "buffers": [b.state_dict() for b in buffers],
                "rng": {**{n: rngs[n].bit_generator.state
                           for n in ("scenario", "flight", "explore", "replay")},
                        "torch": rngs["torch"].get_state()},
                "max_loss": torch.from_numpy(peak.copy()),
                "numerics": numerics.signature(),
            }
            atomic_torch_save(state, paths["checkpoint"])
            # its wall time beside it, not inside (the checkpoint is a hashed output, D98)
            _write_timing(paths["timing"], {"checkpoint_episode": episode,
                                            "wall_time_s": elapsed()})
            last_checkpoint[0] = episode

        last_checkpoint = [start_episode if resume else -1]
        timer: PhaseTimer | _NoTimer = profiler if profiler is not None else _NoTimer()
        recent = deque((r[LOG_COLUMNS.index("total_reward")] for r in rows),
                       maxlen=tc.convergence_window)
        bar = _progress_bar(tc.episodes, start_episode, progress)
        log_fh = paths["partial_log"].open("a", newline="")
        try:
            episode = start_episode
            while episode < tc.episodes:
                b = min(tc.parallel_episodes, tc.episodes - episode)
                ep_idx = np.arange(episode + 1, episode + b + 1)  # 1-based (eq:training_ep...)
                batch_rows = _run_batch(sim, learner, buffers, rngs, ep_idx, config, timer,
                                        peak)
                if not (np.isfinite(peak).all() and peak.max() <= DIVERGENCE_LOSS):
                    log_fh.write(_csv_text(batch_rows, header=False))
                    log_fh.flush()
                    _diverged(rows + batch_rows, config, seed, elapsed(), learner,
                              start_episode, peak, paths)
                for e, row in zip(ep_idx.tolist(), batch_rows):
                    rows.append(row)
                    recent.append(row[LOG_COLUMNS.index("total_reward")])
                    log_fh.write(_csv_text([row], header=False))
                    if e % dc.target_sync_episodes == 0:  # theta^- <- theta every 50 episodes
                        learner.sync_target()
                    if on_episode is not None:
                        on_episode({"episode": e, "row": dict(zip(LOG_COLUMNS, row)),
                                    "learner": learner})
                log_fh.flush()
                episode += b
                if bar is not None:
                    bar.update(b)
                    # the moving average of the convergence check only once its window is full
                    ma = (f"MA{tc.convergence_window}={np.mean(recent):.1f}"
                          if len(recent) == tc.convergence_window else
                          f"MA({len(recent)} of {tc.convergence_window} episodes)")
                    bar.set_postfix_str(f"{ma} "
                                        f"eps={batch_rows[-1][LOG_COLUMNS.index('epsilon')]:.3f}",
                                        refresh=False)
                if (episode // tc.checkpoint_every) > ((episode - b) // tc.checkpoint_every):
                    checkpoint(episode)
                timer.lap("log")
        finally:
            log_fh.close()
            if bar is not None:
                bar.close()

        if last_checkpoint[0] != tc.episodes or not paths["checkpoint"].exists():
            checkpoint(tc.episodes)  # the final state, so a longer run can resume from it
        wall = elapsed()
        metrics = _metrics(rows, config, seed, wall, learner, start_episode)
        metrics.update({"status": "completed", **_loss_facts(peak)})
        extra = {"config": cfg_dict, "seed": seed, "episodes": tc.episodes,
                 "numerics": numerics.signature()}
        for k in kinds:
            save_policy(paths[f"policy_{TYPE_NAMES[k]}"], learner.policy(k),
                        kind=TYPE_NAMES[k], **extra)
        atomic_write_bytes(paths["log"], _csv_text(rows).encode())
        _write_metrics(paths, metrics)
        paths["partial_log"].unlink(missing_ok=True)
        return TrainResult(out_dir=out, episodes=tc.episodes, metrics=metrics, paths=paths,
                           learner=learner, timer=profiler)


def _loss_facts(peak: np.ndarray) -> dict[str, Any]:
    return {"max_loss": {TYPE_NAMES[k]: float(peak[i]) if np.isfinite(peak[i]) else None
                         for i, k in enumerate((UAV, EVTOL))},
            "divergence_loss": DIVERGENCE_LOSS}


def _diverged(rows: list[tuple[float, ...]], config: Config, seed: int, wall: float,
              learner: DQNLearner, start_episode: int, peak: np.ndarray,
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
    _write_metrics(paths, metrics)
    worst = ", ".join(f"{TYPE_NAMES[k]} {peak[i]:.3g}" for i, k in enumerate((UAV, EVTOL)))
    raise TrainingDiverged(f"training diverged by episode {len(rows)}: largest loss {worst} "
                           f"(bound {DIVERGENCE_LOSS:.0e}, NaN/inf never allowed); lower dqn.lr "
                           f"or check the reward scale; {paths['metrics']} marks the run "
                           f"failed", metrics)


def _write_timing(path: Path, facts: dict[str, Any]) -> None:
    atomic_write_bytes(path, (json.dumps(facts, indent=2) + "\n").encode())


def _write_metrics(paths: dict[str, Path], metrics: dict[str, Any]) -> None:
    """metrics.json without the session facts :data:`TIMING_KEYS` (they go to timing.json,
    with ``checkpoint_episode`` so that a longer run resumed from the final checkpoint adds
    to this wall time); ``metrics`` itself keeps them for the caller."""
    timing = {k: metrics[k] for k in TIMING_KEYS if k in metrics}
    _write_timing(paths["timing"], {**timing, "checkpoint_episode": metrics.get("episodes")})
    body = {k: v for k, v in metrics.items() if k not in TIMING_KEYS}
    atomic_write_bytes(paths["metrics"], (json.dumps(body, indent=2) + "\n").encode())


def _wall_before(ck: dict[str, Any], timing: Path) -> float:
    """The wall time spent up to checkpoint ``ck``: a checkpoint before D98 holds it, a later
    one has it in timing.json (if that file is of another episode, or lost, 0: the time is a
    session fact, the results do not depend on it)."""
    if "wall_time_s" in ck:
        return float(ck["wall_time_s"])
    try:
        facts = json.loads(timing.read_text())
        if facts.get("checkpoint_episode") == int(ck["episode"]):
            return float(facts["wall_time_s"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return 0.0


def _progress_bar(total: int, initial: int, enabled: bool) -> Any:
    if not enabled:
        return None
    import os

    from tqdm.auto import tqdm

    # TQDM_MININTERVAL (scripts/run_notebook.sh sets 10 s for logs) is honoured: an explicit
    # mininterval argument would override tqdm's environment defaults
    interval = float(os.environ.get("TQDM_MININTERVAL", "1.0"))
    return tqdm(total=total, initial=initial, desc="train", unit="ep", mininterval=interval)


def _run_batch(sim: Simulator, learner: DQNLearner, buffers: list[ReplayBuffer],
               rngs: dict[str, Any], ep_idx: np.ndarray, config: Config,
               timer: PhaseTimer | _NoTimer, peak: np.ndarray | None = None
               ) -> list[tuple[float, ...]]:
    """Run ``len(ep_idx)`` episodes side by side (1 = the paper's protocol); one log row each.

    Per step (model §4): every active agent observes; each type's agents act with that type's
    policy, epsilon-greedily with their episode's epsilon; the step is applied; every agent
    that flew writes (S, a, r, S', d) to its type's buffer, with S' the observation of the new
    state (zeros for an agent that left, which is then terminal, eq:terminal_target) and d False
    at the horizon (truncation bootstraps, model §11 [A]); then the gradient steps. With
    ``dqn.n_step > 1`` or ``env.exit_continues`` (model §19) the transitions are n-step ones or
    bootstrap from the exit (:class:`aamrepro.learn.collect.TransitionWriter`).
    ``peak`` (per policy) is raised in place to the largest loss of one gradient step; a NaN
    loss of a policy that learned sets it to inf.
    """
    tc, dc = config.train, config.dqn
    b = len(ep_idx)
    timer.start()
    n_evtol, n_uav = traffic.sample_training_counts(rngs["scenario"], sim.cfg, size=b)
    state = sim.reset(rngs["scenario"], n_evtol, n_uav, separation_m=None)
    writer = TransitionWriter(buffers, state.shape, sim.obs_dim, dc.n_step, dc.gamma)
    timer.lap("reset")
    eps_ep = np.asarray(epsilon(ep_idx, dc), dtype=np.float64)
    kind = state.kind
    present = state.present
    of_kind = [present & (kind == k) for k in (UAV, EVTOL)]
    eps_slot = np.broadcast_to(eps_ep[:, None], kind.shape)
    per_episode = tc.parallel_grad_steps == "per_episode"

    loss_sum = np.zeros(2)
    loss_n = np.zeros(2, dtype=np.int64)

    def act(obs: Any, st: Any) -> np.ndarray:
        actions = np.zeros(st.shape, dtype=np.int64)
        for k, m in enumerate(of_kind):
            m = st.active & m
            if m.any():
                actions[m] = learner.epsilon_greedy(k, obs.obs[m], eps_slot[m], rngs["explore"])
        return actions

    def learn(t: int, st: Any, obs: Any, actions: np.ndarray, new: Any, res: Any,
              next_obs: Any) -> None:
        active = st.active
        # (S, a, r, S', d) of every agent that flew (active & type k == acted & type k) to its
        # type's buffer; n-step returns and exits that continue are the writer's
        # (learn/collect.py), which draws an exit observation only under env.exit_continues
        masks = [active & m for m in of_kind]
        writer.add(masks, obs.obs, actions, res, next_obs.obs,
                   functools.partial(sim.observe_at_exit, new, rng=rngs["flight"]))
        timer.lap("buffer")
        # one gradient step per policy per environment step (model §12), or per
        # dqn.train_every-th step of the episode (0-based t); with B episodes at once,
        # 'per_episode' takes one per episode still flying, keeping the paper's ratio of
        # gradient steps to environment steps
        if t % dc.train_every == 0:
            grad_steps = int(active.any(axis=1).sum()) if per_episode else 1
        else:
            grad_steps = 0
        if grad_steps and peak is not None:
            learning = np.zeros(len(buffers), dtype=bool)
            learning[learner.ready(buffers)] = True
        for _ in range(grad_steps):
            loss = learner.update(buffers, rngs["replay"])
            ok = ~np.isnan(loss)
            loss_sum[ok] += loss[ok]
            loss_n[ok] += 1
            if peak is not None:
                np.fmax(peak, np.where(learning & ~ok, np.inf, loss), out=peak)
        timer.lap("learn")

    # the episode loop and its counters: the one rollout of aamrepro.sim.rollout
    roll = rollout(sim, state, act, rngs["flight"], pair_distance=False, observe_last=True,
                   on_step=learn, lap=timer.lap)
    state = roll.final
    reward_k = np.stack([stepwise_sum(roll.reward, roll.acted & (kind == k))
                         for k in (UAV, EVTOL)])
    steps = roll.acted.any(axis=2).sum(axis=0)
    los_events = pair_event_counts(roll.los_pair, b)
    col_events = pair_event_counts(roll.collision_pair, b)
    los_agent_steps = ((roll.los_count > 0) & roll.acted).sum(axis=(0, 2))

    status = state.status
    landings = ((status == EMERGENCY_LANDED) | (status == CONTROLLED_LANDED)).sum(axis=1)
    exits = (status == VALID_EXIT).sum(axis=1)
    mean_loss = np.where(loss_n > 0, loss_sum / np.maximum(loss_n, 1), np.nan)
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
             learner: DQNLearner, start_episode: int) -> dict[str, Any]:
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
