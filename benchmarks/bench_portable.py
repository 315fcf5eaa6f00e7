"""What portable numerics cost (issue 18): bench_env, bench_learner and a short training with
portable mode on and off, in one run.

The libraries read their SIMD switches once, when they load, so each mode runs in its own
worker process (``AAMREPRO_PORTABLE=1`` / ``0``, the switches of
:data:`aamrepro.numerics.PORTABLE_ENV` removed from the native worker's environment); the
modes alternate ``--repeats`` times and each figure is the best of its mode (a shared machine's
speed drifts). Rows:

* ``env 50x24 maintain`` / ``env 50x24 random``: agent-steps/s of ``Simulator.observe`` +
  ``step`` (:func:`bench_env.time_vectorised`, CPU time);
* ``learner stacked``: CPU microseconds per gradient step of both policies
  (:func:`bench_learner.time_variants`);
* ``train N episodes``: CPU seconds of :func:`aamrepro.learn.train.train` on the fast profile
  (:func:`portable_digests.fast_config`).

The ratio column is native time / portable time (below 1: portable mode is slower). On a host whose
best level is AVX2 + FMA only MKL's COMPATIBLE branch differs from the native kernels.

    python benchmarks/bench_portable.py [--repeats 3] [--episodes 100]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(ROOT), str(HERE)]

from aamrepro import numerics  # noqa: E402

#: (row, unit, True when larger is better)
ROWS: tuple[tuple[str, str, bool], ...] = (
    ("env 50x24 maintain", "agent-steps/s", True), ("env 50x24 random", "agent-steps/s", True),
    ("learner stacked", "us/update pair", False), ("train", "CPU s", False))


def worker(episodes: int) -> dict[str, object]:
    """One mode's figures (this process's numerics are those its environment set)."""
    numerics.apply()
    import bench_env
    import bench_learner
    import portable_digests

    from aamrepro.learn.train import train
    from aamrepro.orchestration.studies import training_config
    from aamrepro.sim.core import Simulator

    cfg = portable_digests.fast_config()
    out: dict[str, object] = {"numerics": numerics.describe(numerics.signature())}
    sim = Simulator(cfg.env)
    for mode in ("maintain", "random"):
        _, cpu, _ = bench_env.time_vectorised(sim, 50, 24, mode, 50, 5)
        out[f"env 50x24 {mode}"] = 50 * 24 / cpu
    out["learner stacked"] = bench_learner.time_variants(200, 3, ("stacked",))["stacked"]
    tcfg = training_config(cfg)
    tcfg = tcfg.replace(train=tcfg.train.replace(episodes=episodes, checkpoint_every=10**6))
    with tempfile.TemporaryDirectory() as d:
        c0 = time.process_time()
        train(tcfg, 42, Path(d) / "run", progress=False)
        out["train"] = time.process_time() - c0
    return out


def run_mode(portable: bool, episodes: int) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if portable or k not in numerics.PORTABLE_ENV}
    env[numerics.MODE_VAR] = "1" if portable else "0"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    proc = subprocess.run([sys.executable, __file__, "--worker", "--episodes", str(episodes)],
                          env=env, check=True, capture_output=True, text=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.episodes)))
        return 0
    runs: dict[bool, list[dict[str, object]]] = {True: [], False: []}
    for _ in range(args.repeats):
        for portable in (True, False):
            runs[portable].append(run_mode(portable, args.episodes))
    print(f"bench_portable: cpu={numerics.cpu_model()!r} cores={os.cpu_count()} "
          f"load={os.getloadavg()[0]:.2f} repeats={args.repeats} (best of each mode; CPU time)")
    for portable in (True, False):
        print(f"  {'portable' if portable else 'native  '}: {runs[portable][0]['numerics']}")
    header = f"{'row':<22} {'unit':<15} {'portable':>12} {'native':>12} {'native/portable':>16}"
    print(header)
    print("-" * len(header))
    for row, unit, higher in ROWS:
        pick = max if higher else min
        on = pick(float(r[row]) for r in runs[True])
        off = pick(float(r[row]) for r in runs[False])
        # time ratio native / portable: < 1 means native is faster
        ratio = on / off if higher else off / on
        label = f"train {args.episodes} ep." if row == "train" else row
        print(f"{label:<22} {unit:<15} {on:>12,.1f} {off:>12,.1f} {ratio:>15.3f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
