"""Training throughput at paper configuration (issue 3; not a pass/fail test).

Runs a short paper-config training (default 200 episodes, the paper's protocol of one episode
at a time) with the :class:`aamrepro.learn.train.PhaseTimer` profiler and prints

* episodes/s and environment steps/s (wall clock; CPU time beside it, since a shared machine
  inflates wall time),
* the share of time in gradient steps, environment steps (reset, observe, step), action
  selection, buffer writes and logging,
* the cost per environment step of each phase and a projection for the paper's 20,000
  episodes. Early episodes are short (random exploration lands aircraft quickly), so the
  projection assumes every episode runs the full T = 50 steps: an upper bound.

    .venv/bin/python benchmarks/bench_train.py [--episodes 200] [--parallel-episodes 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

from aamrepro.config import Config  # noqa: E402
from aamrepro.learn.train import PhaseTimer, train  # noqa: E402

GROUPS = {
    "gradient steps": ("learn",),
    "environment steps": ("reset", "observe", "env_step"),
    "action selection": ("act",),
    "buffer writes + episode stats": ("buffer",),
    "logging + checkpoints": ("log",),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--parallel-episodes", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--paper-episodes", type=int, default=20_000)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="profile phases in wall time or in CPU time of the training thread "
                         "(cpu is the fairer figure on a machine shared with other jobs)")
    args = ap.parse_args()

    cfg = Config()
    cfg = cfg.replace(train=cfg.train.replace(episodes=args.episodes,
                                              checkpoint_every=args.episodes,
                                              parallel_episodes=args.parallel_episodes,
                                              torch_threads=args.threads))
    timer = PhaseTimer(time.perf_counter if args.clock == "wall" else time.thread_time)
    with tempfile.TemporaryDirectory() as tmp:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        res = train(cfg, 42, Path(tmp) / "bench", progress=False, profiler=timer)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        log = res.read_log()

    b = args.parallel_episodes
    env_steps = int(log["steps"].sum())  # episode-steps
    batched_steps = int(log.groupby((log["episode"] - 1) // b)["steps"].max().sum())
    grad = res.learner.n_updates
    print(f"bench_train: {args.episodes} episodes, paper config, parallel_episodes={b}, "
          f"torch_threads={args.threads}")
    print(f"  wall {wall:.2f} s, CPU {cpu:.2f} s (CPU/wall {cpu / wall:.2f})")
    print(f"  {args.episodes / wall:.2f} episodes/s, {env_steps / wall:.0f} episode-steps/s "
          f"(mean {env_steps / args.episodes:.1f} steps/episode, "
          f"{log['n_agents'].mean():.1f} aircraft/episode)")
    print(f"  gradient steps: uav {grad[0]}, evtol {grad[1]}")
    total = sum(timer.seconds.values())
    print("  share of time:")
    for name, phases in GROUPS.items():
        t = sum(timer.seconds.get(p, 0.0) for p in phases)
        print(f"    {name:<30s} {100 * t / total:5.1f} %   {1e6 * t / batched_steps:7.0f} us "
              f"per {'batched ' if b > 1 else ''}env step")
    per_step = total / batched_steps
    full = args.paper_episodes * 50 / b * per_step
    print(f"  projection for {args.paper_episodes} episodes x 50 steps: {full / 60:.1f} min "
          f"(at {1e6 * per_step:.0f} us {args.clock} per {'batched ' if b > 1 else ''}env step)")
    learn = timer.seconds.get("learn", 0.0)
    if grad.max() > 0:
        print(f"  gradient step pair (both policies, incl. sampling): "
              f"{1e6 * learn / max(grad.max(), 1):.0f} us {args.clock}")


if __name__ == "__main__":
    main()
