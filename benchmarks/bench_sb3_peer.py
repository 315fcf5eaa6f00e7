"""A peer side by side: Stable-Baselines3's DQN and aamrepro's learner, gradient steps per
second at the same network, batch and optimiser, on one core (D81; not a test).

Both train the paper's network (28 -> 128 -> 128 -> 14, ReLU), batch 64, Adam lr 1e-4,
gamma 0.99, on full 50,000-transition replay buffers of random data, one torch thread, and
are timed in CPU time of the process (the machine is shared). SB3's ``DQN.train`` is timed
alone (its gradient steps: replay sampling, target, loss, backward, gradient clipping, Adam,
its logger); SB3's DQN uses the Huber loss (``smooth_l1_loss``) and clips the gradient norm at
10, so aamrepro's learner is timed both at its paper default (MSE, no clipping) and matched
(``dqn.loss: huber``, ``dqn.grad_clip: 10``). aamrepro's figure counts policy updates (one
stacked step updates 2S policies, sampling included).

SB3 is not a dependency of the package (``pip install stable-baselines3==2.9.2``; it
installs beside the lock without changing a pinned package).

    nice -n 10 .venv/bin/python benchmarks/bench_sb3_peer.py [--steps 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from aamrepro.config import DQNConfig  # noqa: E402
from aamrepro.learn.dqn import OBS_DIM, DQNLearner, ReplayBuffer, denormals_flushed  # noqa: E402

CAP, N_ACTIONS = 50_000, 14


def _data(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    return (rng.standard_normal((CAP, OBS_DIM)).astype(np.float32), rng.integers(0, 14, CAP),
            rng.standard_normal(CAP).astype(np.float32),
            rng.standard_normal((CAP, OBS_DIM)).astype(np.float32), rng.random(CAP) < 0.05)


def sb3_updates_per_s(steps: int, repeats: int) -> float:
    """SB3 DQN gradient steps per CPU-second (best of ``repeats``)."""
    import gymnasium as gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import configure

    class Blank(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Discrete(N_ACTIONS)

        def reset(self, seed: int | None = None, options: dict | None = None) -> tuple:
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action: int) -> tuple:
            return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}

    model = DQN("MlpPolicy", Blank(), learning_rate=1e-4, buffer_size=CAP, batch_size=64,
                gamma=0.99, learning_starts=0, policy_kwargs={"net_arch": [128, 128]},
                device="cpu", seed=0, verbose=0)
    model.set_logger(configure(None, []))
    obs, act, rew, nxt, done = _data(np.random.default_rng(0))
    rb = model.replay_buffer
    rb.observations[:, 0] = obs
    rb.next_observations[:, 0] = nxt
    rb.actions[:, 0, 0] = act
    rb.rewards[:, 0] = rew
    rb.dones[:, 0] = done
    rb.full, rb.pos = True, 0
    model.train(gradient_steps=10, batch_size=64)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        model.train(gradient_steps=steps, batch_size=64)
        best = min(best, time.process_time() - t0)
    return steps / best


def ours_updates_per_s(policies: int, cfg: DQNConfig, steps: int, repeats: int) -> float:
    """aamrepro policy updates per CPU-second: ``policies`` rows stepped together (2 = one
    run, 2S = a stack of S seeds), sampling included (best of ``repeats``)."""
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(CAP)
    buf.add_batch(*_data(rng))
    lr = DQNLearner(np.ones((policies, OBS_DIM), np.float32), cfg,
                    torch.Generator().manual_seed(0))
    rows = list(range(policies))
    best = float("inf")
    with denormals_flushed():
        for _ in range(repeats):
            t0 = time.process_time()
            for _ in range(steps):
                for r in rows:
                    lr.sample_row(r, buf, rng)
                lr.step(rows)
            best = min(best, time.process_time() - t0)
    return policies * steps / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        import stable_baselines3
    except ImportError:  # not a dependency: `make bench` in a plain clone skips the peer
        print("bench_sb3_peer: stable-baselines3 is not installed (pip install "
              "stable-baselines3==2.9.2); skipped")
        return
    sb3 = sb3_updates_per_s(args.steps, args.repeats)
    print(f"peer: network {OBS_DIM}-128-128-{N_ACTIONS}, batch 64, Adam lr 1e-4, 1 torch thread, "
          f"CPU time; torch {torch.__version__}, stable-baselines3 {stable_baselines3.__version__}")
    print(f"  {'learner':<44} {'updates/s':>10} {'x SB3':>7}")
    print(f"  {'SB3 DQN.train (Huber, clip 10)':<44} {sb3:>10.0f} {1.0:>7.2f}")
    matched = DQNConfig(loss="huber", grad_clip=10.0)
    for name, cfg, k in (("aamrepro 1 run (2 policies, MSE)", DQNConfig(), 2),
                         ("aamrepro 1 run (2 policies, Huber, clip 10)", matched, 2),
                         ("aamrepro stack S=3 (6 policies, MSE)", DQNConfig(), 6),
                         ("aamrepro stack S=3 (6 policies, Huber, clip)", matched, 6),
                         ("aamrepro stack S=6 (12 policies, MSE)", DQNConfig(), 12)):
        ups = ours_updates_per_s(k, cfg, args.steps, args.repeats)
        print(f"  {name:<44} {ups:>10.0f} {ups / sb3:>7.2f}")


if __name__ == "__main__":
    main()
