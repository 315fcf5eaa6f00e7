"""Cost of one gradient step for both policies: the textbook DQN vs aamrepro's stacked learner.

* ``plain``: two :class:`aamrepro.learn.reference.PlainDQN` (``QNetwork`` + target +
  ``torch.optim.Adam``, autograd, default foreach), the CleanRL formulation that
  tests/test_learn_reference.py tests the stacked learner against, one policy after the other;
* ``plain-fused``: the same with ``Adam(fused=True)``;
* ``stacked``: :class:`aamrepro.learn.dqn.DQNLearner` (one bmm per layer for both policies and
  their targets, manual backward, per-row fused Adam through the functional
  ``torch.optim.adam.adam(fused=True)``), sampling included;
* ``stacked-optim``: the same learner stepping a ``torch.optim.Adam(fused=True)`` object over
  its rows, the fallback it takes (with a warning) on a torch without that functional Adam
  (tests/test_torch_api.py). Same numbers bit for bit; the gap is the optimiser object's
  per-step Python bookkeeping.

Both run on full 50,000-transition buffers with batch 64, interleaved, best of several
repeats, in CPU time of this thread (wall time on a shared machine is noise). Prints
microseconds per update pair (the paper's training does about 1 million of them).

    .venv/bin/python benchmarks/bench_learner.py
"""

from __future__ import annotations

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
from aamrepro.learn.reference import PlainDQN  # noqa: E402


def time_variants(n: int = 300, repeats: int = 5,
                  names: tuple[str, ...] | None = None) -> dict[str, float]:
    """CPU microseconds per update pair of each variant (``names``: a subset), best of
    ``repeats`` x ``n``."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    cap = 50_000  # full buffers; batch 64 (DQNConfig().batch_size)
    bufs = [ReplayBuffer(cap) for _ in range(2)]
    for b in bufs:
        b.add_batch(rng.standard_normal((cap, OBS_DIM)), rng.integers(0, 14, cap),
                    rng.standard_normal(cap), rng.standard_normal((cap, OBS_DIM)),
                    rng.random(cap) < 0.05)
    scales = np.full((2, OBS_DIM), 0.5, np.float32)
    learner = DQNLearner(scales, DQNConfig(), torch.Generator().manual_seed(0))
    learner_optim = DQNLearner(scales, DQNConfig(), torch.Generator().manual_seed(0))
    learner_optim._optimizer = learner_optim._make_optimizer()  # the fallback path

    def make_plain(fused: bool) -> list[PlainDQN]:
        return [PlainDQN(learner.policy(k), learner.cfg, fused=fused or None) for k in range(2)]

    def plain_update(nets: list[PlainDQN]) -> None:
        for k, net in enumerate(nets):
            net.train_step(bufs[k], rng)

    plain, plain_fused = make_plain(False), make_plain(True)
    variants = {
        "plain": (lambda: plain_update(plain)),
        "plain-fused": (lambda: plain_update(plain_fused)),
        "stacked": (lambda: learner.update(bufs, rng)),
        "stacked-optim": (lambda: learner_optim.update(bufs, rng)),
    }
    variants = {k: f for k, f in variants.items() if names is None or k in names}
    best = {k: np.inf for k in variants}
    with denormals_flushed():
        for f in variants.values():  # warm up
            for _ in range(50):
                f()
        for _ in range(repeats):
            for name, f in variants.items():
                t = time.thread_time()
                for _ in range(n):
                    f()
                best[name] = min(best[name], (time.thread_time() - t) / n * 1e6)
    return best


def main(n: int = 300, repeats: int = 5) -> None:
    best = time_variants(n, repeats)
    print("bench_learner: one gradient step for both policies (batch 64), CPU us, best of "
          f"{repeats}x{n}, torch {torch.__version__}")
    for name, us in best.items():
        print(f"  {name:<13s} {us:7.0f} us   ({us / best['stacked']:.2f}x stacked)")
    print(f"  1e6 update pairs (paper scale) with 'stacked': {best['stacked']:.0f} s")


if __name__ == "__main__":
    main()
