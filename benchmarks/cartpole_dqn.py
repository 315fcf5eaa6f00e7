"""The package's own DQN update checked against a published result: CleanRL's dqn.py on CartPole-v1.

Issue 19 item 5: the learner is checked on a task where somebody else has published what a DQN
reaches. This script trains :class:`aamrepro.learn.dqn.DQNLearner` -- the update that trains the
aircraft policies (batched forward, hand-written backward, fused Adam, the TD target of
:mod:`aamrepro.learn.td`), not a copy -- with :class:`aamrepro.learn.dqn.ReplayBuffer`, in the
loop of CleanRL's ``dqn.py`` and with its hyper-parameters (docs.cleanrl.dev, "dqn.py",
"Implementation details" 2.; ``cleanrl/dqn.py`` defaults):

    total_timesteps 500,000   learning_rate 2.5e-4   buffer_size 10,000   gamma 0.99
    tau 1.0 (hard target copy) target_network_frequency 500   batch_size 128
    start_e 1   end_e 0.05   exploration_fraction 0.5 (linear in steps)
    learning_starts 10,000   train_frequency 10   network 4 -> 120 -> 84 -> 2, ReLU, MSE loss

CleanRL's reported result (docs/rl-algorithms/dqn.md, "Experiment results"): CartPole-v1
488.69 +- 16.11 average episodic return (the maximum is 500).

How the package's learner is fitted to CartPole without changing it: one policy (K = 1) with
unit input scaling; the network has the package's 14 outputs with ``allowed_actions = (0, 1)``,
so exploration, the greedy action and the target's max use the two CartPole actions only
(docs/deviations.md D13: the other outputs never enter a target or a gradient). Truncation at
500 steps bootstraps (S' = the final observation, d = False), termination does not, as CleanRL
stores ``terminations``. ``--max-grad-norm`` (0 = none, as ``cleanrl/dqn.py``) is the
``max_grad_norm 0.5`` of the docs' older command line. Deterministic for a seed (explicit
Generators; gymnasium's env seeded once).

    python benchmarks/cartpole_dqn.py                      # 500k steps, seed 1 (~5-10 min)
    python benchmarks/cartpole_dqn.py --timesteps 100000   # a shorter check

Prints the mean training return per 25k steps and, at the end, the mean of the last 100
training episodes (epsilon = 0.05, CleanRL's reported quantity) and of 20 greedy episodes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro.config import DQNConfig  # noqa: E402
from aamrepro.learn.dqn import DQNLearner, ReplayBuffer, denormals_flushed  # noqa: E402

#: CleanRL dqn.py's reported CartPole-v1 return (docs.cleanrl.dev/rl-algorithms/dqn/)
CLEANRL_RETURN = (488.69, 16.11)


def linear_schedule(start_e: float, end_e: float, duration: float, t: int) -> float:
    """CleanRL's epsilon: linear from start_e to end_e over ``duration`` steps, then end_e."""
    slope = (end_e - start_e) / duration
    return max(slope * t + start_e, end_e)


def run(timesteps: int, seed: int, max_grad_norm: float = 0.0, log_every: int = 25_000
        ) -> dict[str, float]:
    import gymnasium as gym

    cfg = DQNConfig(hidden=(120, 84), lr=2.5e-4, gamma=0.99, batch_size=128,
                    buffer_capacity=10_000, learning_starts=10_000, allowed_actions=(0, 1),
                    grad_clip=max_grad_norm)
    target_every, train_every, exploration_fraction = 500, 10, 0.5
    env = gym.make("CartPole-v1")
    obs_dim = int(env.observation_space.shape[0])
    ss = np.random.SeedSequence(seed)
    explore, replay, init = (np.random.default_rng(s) for s in ss.spawn(3))
    gen = torch.Generator().manual_seed(int(init.integers(2**62)))
    learner = DQNLearner(np.ones((1, obs_dim), np.float32), cfg, gen)
    buf = ReplayBuffer(cfg.buffer_capacity, obs_dim)

    returns: list[float] = []
    window: list[float] = []
    obs, _ = env.reset(seed=seed)
    ep_return, t0 = 0.0, time.perf_counter()
    for step in range(timesteps):
        eps = linear_schedule(1.0, 0.05, exploration_fraction * timesteps, step)
        a = int(learner.epsilon_greedy(0, obs[None].astype(np.float32), eps, explore)[0])
        nxt, r, terminated, truncated, _ = env.step(a)
        # the final observation bootstraps at truncation (CleanRL: real_next_obs, terminations)
        buf.add_batch(obs[None], [a], [r], nxt[None], [terminated])
        ep_return += float(r)
        obs = nxt
        if terminated or truncated:
            returns.append(ep_return)
            window.append(ep_return)
            ep_return = 0.0
            obs, _ = env.reset()
        if step > cfg.learning_starts:
            if step % train_every == 0:
                learner.update([buf], replay)
            if step % target_every == 0:
                learner.sync_target()  # tau = 1: theta^- <- theta
        if (step + 1) % log_every == 0:
            mean = float(np.mean(window)) if window else float("nan")
            print(f"step {step + 1:>7,}  eps {eps:.3f}  episodes {len(returns):>5}  "
                  f"mean return (last {log_every // 1000}k steps) {mean:7.1f}  "
                  f"[{time.perf_counter() - t0:.0f} s]", flush=True)
            window = []
    greedy = []
    for i in range(20):
        o, _ = env.reset(seed=10_000 + i)
        done, g = False, 0.0
        while not done:
            a = int(learner.greedy(0, o[None].astype(np.float32))[0])
            o, r, term, trunc, _ = env.step(a)
            g += float(r)
            done = term or trunc
        greedy.append(g)
    env.close()
    return {"last100": float(np.mean(returns[-100:])), "greedy20": float(np.mean(greedy)),
            "episodes": float(len(returns)), "seconds": time.perf_counter() - t0,
            "updates": float(learner.n_updates[0])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=500_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-grad-norm", type=float, default=0.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    with denormals_flushed():
        res = run(args.timesteps, args.seed, args.max_grad_norm)
    print(f"aamrepro DQNLearner, CartPole-v1, {args.timesteps:,} steps, seed {args.seed}: "
          f"mean return of the last 100 training episodes {res['last100']:.1f}, of 20 greedy "
          f"episodes {res['greedy20']:.1f} ({res['episodes']:.0f} episodes, "
          f"{res['updates']:.0f} updates, {res['seconds']:.0f} s)")
    print(f"CleanRL dqn.py reported: {CLEANRL_RETURN[0]} +- {CLEANRL_RETURN[1]}")


if __name__ == "__main__":
    main()
