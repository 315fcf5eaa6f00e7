"""Seeds as an axis (D81): throughput of a stack of S seeds and the physical floor of its update.

Three parts, each printing figures and ratios (not a pass/fail test):

* ``floor`` -- FLOPs of one stacked update (2S policies: forward on S and S', backward, from
  the layer sizes), the achieved GFLOP/s of :meth:`DQNLearner.step` on full buffers for
  S = 1, 3, 6 at 1 and 2 intra-op threads, beside a large-GEMM peak measured on the same core
  (``torch.mm`` of two 2048 x 2048 float32 matrices).
* ``train`` -- training at the pipeline's primary config (params.yaml: parallel_episodes 8):
  ``train()`` of one seed, then ``train_stack()`` of S = 1, 3, 6 seeds (and S = 3 with two
  intra-op threads), each seed for ``--episodes`` episodes. Prints episodes/s of each seed,
  seed-episodes/s of the stack and their ratio to the single run, wall and CPU time, and the
  share of CPU time per step in update / simulator / replay / action choice / the rest
  ("Python": rollout bookkeeping, logging, the rendezvous), from per-thread CPU clocks
  (:class:`PhaseTimer` with ``time.thread_time``) and the stack's own step clock.
* ``all`` -- both.

    nice -n 10 .venv/bin/python benchmarks/bench_stack.py [--part all] [--episodes 48]

The machine is shared: wall time is noisy; CPU time is printed beside it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from aamrepro.config import Config, DQNConfig  # noqa: E402
from aamrepro.learn.dqn import OBS_DIM, DQNLearner, ReplayBuffer, denormals_flushed  # noqa: E402
from aamrepro.learn.train import PhaseTimer, train, train_stack  # noqa: E402
from aamrepro.params import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIM_PHASES = ("reset", "observe", "env_step")


class TimedLearner(DQNLearner):
    """The fused learner with a CPU clock on its update (passed through the learner seam)."""

    step_seconds = 0.0

    def step(self, policies: list[int]) -> np.ndarray:  # type: ignore[override]
        t0 = time.process_time()
        out = super().step(policies)
        self.step_seconds += time.process_time() - t0
        return out


def update_flops(cfg: DQNConfig, policies: int) -> float:
    """FLOPs of one update of ``policies`` policies (multiply-add = 2): per layer the online
    forward on S and the target forward on S' (2 B in out each), the weight gradient
    (2 B in out) and, above the first layer, the input gradient (2 B in out)."""
    sizes = [OBS_DIM, *cfg.hidden, cfg.n_actions]
    b = cfg.batch_size
    per = sum(2 * b * i * o * (3 + (l > 0)) for l, (i, o) in enumerate(zip(sizes, sizes[1:])))
    return float(per * policies)


def gemm_peak(threads: int, n: int = 2048, repeats: int = 3) -> float:
    """GFLOP per CPU-second of torch.mm of two n x n float32 matrices, best of ``repeats``."""
    torch.set_num_threads(threads)
    a, b = torch.rand(n, n), torch.rand(n, n)
    torch.mm(a, b)
    best = min(_timed(lambda: torch.mm(a, b)) for _ in range(repeats))
    return 2 * n ** 3 / best / 1e9


def _timed(fn: object) -> float:
    """CPU seconds of the process (every thread) spent in ``fn()``: on a shared machine the
    fair measure of work; with 2 threads it counts both cores (OpenMP spinning included)."""
    t0 = time.process_time()
    fn()  # type: ignore[operator]
    return time.process_time() - t0


def step_seconds(seeds: int, threads: int, n: int = 200, repeats: int = 3) -> float:
    """CPU seconds of one stacked update of 2S policies on full buffers (sampling excluded),
    best of ``repeats`` x ``n``."""
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    cfg, cap, k = DQNConfig(), 50_000, 2 * seeds
    buf = ReplayBuffer(cap)
    buf.add_batch(rng.standard_normal((cap, OBS_DIM)), rng.integers(0, 14, cap),
                  rng.standard_normal(cap), rng.standard_normal((cap, OBS_DIM)),
                  rng.random(cap) < 0.05)
    lr = DQNLearner(np.full((k, OBS_DIM), 0.5, np.float32), cfg, torch.Generator().manual_seed(0))
    rows = list(range(k))
    best = float("inf")
    with denormals_flushed():
        for _ in range(repeats):
            total = 0.0
            for _ in range(n):
                for r in rows:
                    lr.sample_row(r, buf, rng)
                total += _timed(lambda: lr.step(rows))
            best = min(best, total / n)
    return best


def floor_part() -> None:
    cfg = DQNConfig()
    print(f"floor: network {OBS_DIM}-{'-'.join(map(str, cfg.hidden))}-{cfg.n_actions}, "
          f"batch {cfg.batch_size}; torch {torch.__version__}, {numerics.cpu_model()}")
    peaks = {t: gemm_peak(t) for t in (1, 2)}
    print(f"  large-GEMM peak (torch.mm 2048^2 fp32, per CPU-second): 1 thread "
          f"{peaks[1]:.1f} GFLOP/s, 2 threads {peaks[2]:.1f} GFLOP/s")
    print(f"  {'S':>2} {'policies':>8} {'MFLOP/update':>13} {'thr':>3} {'CPU us/upd':>10} "
          f"{'us/policy':>10} {'GFLOP/s':>8} {'of peak':>8}")
    for s in (1, 3, 6):
        flops = update_flops(cfg, 2 * s)
        for t in (1, 2):
            sec = step_seconds(s, t)
            print(f"  {s:>2} {2 * s:>8} {flops / 1e6:>13.2f} {t:>3} {sec * 1e6:>10.0f} "
                  f"{sec * 1e6 / (2 * s):>10.0f} {flops / sec / 1e9:>8.2f} "
                  f"{flops / sec / 1e9 / peaks[t]:>8.1%}")
    torch.set_num_threads(1)


def _run(cfg: Config, seeds: list[int], root: Path, stacked: bool) -> dict[str, float]:
    """Train ``seeds`` (alone with train() when not ``stacked``); wall, CPU and phase CPU."""
    timers = [PhaseTimer(time.thread_time) for _ in seeds]
    holder: list = []
    outs = [root / f"{'stack' if stacked else 'alone'}-{len(seeds)}-{s}" for s in seeds]
    w0, c0 = time.perf_counter(), time.process_time()
    if stacked:
        train_stack(cfg, seeds, outs, progress=False, profilers=timers, stack_out=holder)
    else:
        holder.append(train(cfg, seeds[0], outs[0], progress=False, profiler=timers[0],
                            learner=TimedLearner).learner)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    phases: dict[str, float] = {}
    for t in timers:
        for k, v in t.seconds.items():
            phases[k] = phases.get(k, 0.0) + v
    update = holder[0].step_seconds if holder else None
    return {"wall": wall, "cpu": cpu, "update": update, **phases}


def _shares(r: dict[str, float]) -> str:
    """Shares of the episode loop's CPU time (the seed threads' clocks): update, simulator,
    replay (buffer writes, mini-batch sampling, the rendezvous), action choice, Python/other
    (logging, per-batch bookkeeping); setup + final checkpoint and policy files apart."""
    phases = {k: v for k, v in r.items() if k not in ("wall", "cpu", "update")}
    loop = sum(phases.values())
    learn = phases.get("learn", 0.0)
    update = r["update"]
    sim = sum(phases.get(p, 0.0) for p in SIM_PHASES)
    replay = phases.get("buffer", 0.0) + max(learn - update, 0.0)
    act, other = phases.get("act", 0.0), phases.get("log", 0.0)
    setup = max(r["cpu"] - loop, 0.0)
    return (f"update {update / loop:5.1%}  simulator {sim / loop:5.1%}  replay "
            f"{replay / loop:5.1%}  act {act / loop:5.1%}  Python/other {other / loop:5.1%}  "
            f"(setup+files {setup:.1f} s CPU)")


def train_part(episodes: int) -> None:
    cfg = load_config(ROOT / "params.yaml")
    cfg = cfg.replace(train=cfg.train.replace(episodes=episodes, checkpoint_every=episodes))
    print(f"train: params.yaml primary config, {episodes} episodes per seed, parallel_episodes "
          f"{cfg.train.parallel_episodes}; nice {os.nice(0)}; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} (before)")
    base = [42, 43, 44, 45, 46, 47]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        warm = cfg.replace(train=cfg.train.replace(episodes=8, checkpoint_every=8))
        _run(warm, [1], root, stacked=False)  # first-use costs (lazy imports, kernels)
        ref = _run(cfg, base[:1], root, stacked=False)
        ref_eps = episodes / ref["wall"]
        ref_cpu_eps = episodes / ref["cpu"]
        print(f"  {'run':<22} {'wall s':>7} {'CPU s':>7} {'ep/s/seed':>9} {'seed-ep/s':>9} "
              f"{'x single':>8} {'x (CPU)':>8}")
        print(f"  {'train() 1 seed':<22} {ref['wall']:>7.1f} {ref['cpu']:>7.1f} {ref_eps:>9.2f} "
              f"{ref_eps:>9.2f} {1.0:>8.2f} {1.0:>8.2f}   {_shares(ref)}")
        for s, threads in ((1, 1), (3, 1), (3, 2), (6, 1)):
            c = cfg.replace(train=cfg.train.replace(torch_threads=threads))
            r = _run(c, base[:s], root, stacked=True)
            agg = s * episodes / r["wall"]
            print(f"  {f'stack S={s} threads={threads}':<22} {r['wall']:>7.1f} {r['cpu']:>7.1f} "
                  f"{episodes / r['wall']:>9.2f} {agg:>9.2f} {agg / ref_eps:>8.2f} "
                  f"{s * episodes / r['cpu'] / ref_cpu_eps:>8.2f}   {_shares(r)}")
    print(f"  load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("floor", "train", "all"), default="all")
    ap.add_argument("--episodes", type=int, default=48)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.part in ("floor", "all"):
        floor_part()
    if args.part in ("train", "all"):
        train_part(args.episodes)


if __name__ == "__main__":
    main()
