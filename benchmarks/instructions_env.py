"""Instructions per agent-step of the vectorised simulator, counted by valgrind's callgrind.

Wall-clock rates on a shared machine drift (the reference machine's varied 1.7x within minutes,
and hosts differ by more). An instruction count does not: callgrind gives the same total for the
same binary, inputs and environment whatever else the machine is doing. This script counts the
rows of ``bench_env.py`` (observe + step, 50 steps from a fresh reset, paper surveillance and
process noise on, seeds fixed) as

    instructions per step = (I[warm-up + reset + 50 steps] - I[warm-up + reset]) / 50

from two callgrind runs of a driver process per row, so interpreter start-up, imports, the
warm-up episode (which fills the simulator's per-shape caches) and the reset cancel. It then
prints instructions per step and per agent-step (B N slots per step).

    python benchmarks/instructions_env.py                 # all four rows (~2-4 min)
    python benchmarks/instructions_env.py --rows 1x36     # only the B = 1 x N = 36 rows

Counts are of this machine's NumPy build and CPU dispatch (NumPy picks SIMD kernels by CPU
features), so compare two versions of the code on one machine, not two machines. It needs
``valgrind`` on PATH; without it, it says so and exits 2.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEPS = 50
ROWS: tuple[tuple[int, int, str], ...] = (
    (50, 24, "maintain"), (50, 24, "random"), (1, 36, "maintain"), (1, 36, "random"))


def drive(b: int, n: int, mode: str, steps: int) -> None:
    """The measured process: warm-up episode, reset, then ``steps`` observe + step."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from aamrepro.core import Simulator

    sim = Simulator()

    def run(seed: int, k: int) -> None:
        rng = np.random.default_rng(seed)
        st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
        acts = (np.zeros((STEPS, b, n), dtype=int) if mode == "maintain"
                else rng.integers(0, 14, (STEPS, b, n)))
        for t in range(k):
            sim.observe(st, rng)
            st, _ = sim.step(st, acts[t], rng)

    run(1, STEPS)  # warm-up: caches and workspace buffers of this shape
    run(1000, steps)  # the first seed of bench_env.py


def count(b: int, n: int, mode: str, steps: int) -> int:
    """Instructions callgrind collected for one driver process."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
           sys.executable, __file__, "--drive", f"{b}x{n}", mode, str(steps)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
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
        drive(b, n, argv[2], int(argv[3]))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rows", type=_shape, nargs="*", default=None,
                   help="only these BxN shapes (default: 50x24 1x36)")
    args = p.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("instructions_env: valgrind not found on PATH", file=sys.stderr)
        return 2
    shapes = set(args.rows) if args.rows else {(b, n) for b, n, _ in ROWS}
    print(f"instructions_env: callgrind, {STEPS} steps from a fresh reset, "
          "difference of two runs per row")
    print(f"{'B x N':>8} {'actions':>9} {'instr/step':>14} {'instr/agent-step':>17}")
    for b, n, mode in ROWS:
        if (b, n) not in shapes:
            continue
        per_step = (count(b, n, mode, STEPS) - count(b, n, mode, 0)) / STEPS
        print(f"{b:>3} x {n:<3} {mode:>9} {per_step:>14,.0f} {per_step / (b * n):>17,.0f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
