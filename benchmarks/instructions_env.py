"""Instructions per agent-step of the vectorised simulator, counted by valgrind's callgrind.

Wall-clock rates on a shared machine drift (the reference machine's varied 1.7x within minutes,
and hosts differ by more). An instruction count does not: callgrind gives the same total for the
same binary, inputs and environment whatever else the machine is doing. This script counts the
rows of ``bench_env.py`` (observe + step, 50 steps from a fresh reset, paper surveillance and
process noise on; the seeds 1000, 1001, ... of its repeats) as

    instructions per step = (I[warm-up + R (reset + 50 steps)] - I[warm-up + R resets]) / (50 R)

from two callgrind runs of a driver process per row, so interpreter start-up, imports, the
warm-up episode (which fills the simulator's per-shape caches) and the resets cancel. It then
prints instructions per step and per agent-step (B N slots per step). Start-up is not exactly
repeatable (it varied by about 1.5 million instructions between two runs, string hashing fixed),
so R episodes (``--episodes``, default 10) spread that over 50 R steps: about 3,000
instructions per step at R = 10, 0.2 % of a 1 x 36 step. Memory layout adds more: six counts of
the 1 x 36 maintain row on one machine spread over 1.5 % (1,581,128-1,604,363), so a difference
between two versions below about 2 % is not a finding.

    python benchmarks/instructions_env.py                 # all four rows (~5 min)
    python benchmarks/instructions_env.py --rows 1x36     # only the B = 1 x N = 36 rows

Counts are of this machine's NumPy build and CPU dispatch (NumPy picks SIMD kernels by CPU
features), so compare two versions of the code on one machine, not two machines. It needs
``valgrind`` on PATH; without it, it says so and exits 2.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

from ab_env import CASES as ROWS  # the bench_env.py rows  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STEPS = 50


def drive(b: int, n: int, mode: str, episodes: int, steps: int) -> None:
    """The measured process: a warm-up episode, then ``episodes`` times a reset and ``steps``
    observe + step."""
    import numpy as np
    from bench_env import _actions

    from aamrepro.sim.core import Simulator

    sim = Simulator()

    def run(seed: int, k: int) -> None:
        rng = np.random.default_rng(seed)
        st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
        acts = _actions(rng, mode, STEPS, b, n)
        for t in range(k):
            sim.observe(st, rng)
            st, _ = sim.step(st, acts[t], rng)

    run(1, STEPS)  # warm-up: caches and workspace buffers of this shape
    for r in range(episodes):
        run(1000 + r, steps)  # the seeds of bench_env.py's repeats


def count(b: int, n: int, mode: str, episodes: int, steps: int) -> int:
    """Instructions callgrind collected for one driver process."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
           sys.executable, __file__, "--drive", f"{b}x{n}", mode, str(episodes), str(steps)]
    # a fixed string-hash seed: with Python's randomised one, the interpreter's start-up and
    # imports vary by a few million instructions from run to run, which the difference of two
    # runs would carry into the per-step figure
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"callgrind run failed ({out.returncode}):\n{out.stderr[-2000:]}")
    found = re.findall(r"Collected\s*:\s*(\d+)", out.stderr)
    if not found:
        raise RuntimeError(f"no 'Collected' line in callgrind's output:\n{out.stderr[-2000:]}")
    return int(found[-1])


def _shape(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"(\d+)x(\d+)", text)
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r}: expected BxN, e.g. 50x24")
    return int(m.group(1)), int(m.group(2))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--drive"]:
        b, n = _shape(argv[1])
        drive(b, n, argv[2], int(argv[3]), int(argv[4]))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rows", type=_shape, nargs="*", default=None,
                   help="only these BxN shapes (default: 50x24 1x36)")
    p.add_argument("--episodes", type=int, default=10,
                   help="episodes of 50 steps per count (default 10)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes = {args.episodes}; allowed >= 1")
    if shutil.which("valgrind") is None:
        print("instructions_env: valgrind not found on PATH", file=sys.stderr)
        return 2
    shapes = set(args.rows) if args.rows else {(b, n) for b, n, _ in ROWS}
    print(f"instructions_env: callgrind, {args.episodes} x {STEPS} steps from fresh resets, "
          "difference of two runs per row")
    print(f"{'B x N':>8} {'actions':>9} {'instr/step':>14} {'instr/agent-step':>17}")
    for b, n, mode in ROWS:
        if (b, n) not in shapes:
            continue
        r = args.episodes
        per_step = (count(b, n, mode, r, STEPS) - count(b, n, mode, r, 0)) / (STEPS * r)
        print(f"{b:>3} x {n:<3} {mode:>9} {per_step:>14,.0f} {per_step / (b * n):>17,.0f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
