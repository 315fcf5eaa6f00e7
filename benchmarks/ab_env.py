"""In-process A/B timing of the simulator: the working tree against a git revision.

On a shared machine whose speed drifts (the reference machine's varied 1.7x within minutes),
timing two versions in two runs compares the machine, not the code. This script loads the
package of a revision as ``aamrepro_base`` (``git archive`` into a temporary folder, imports
renamed) beside the working tree's ``aamrepro`` and times both in one process, alternating
which goes first, case by case, and keeps each one's best of ``--repeats``:

    python benchmarks/ab_env.py HEAD            # uncommitted changes against HEAD
    python benchmarks/ab_env.py 7c4bbec --repeats 40

Cases: the rows of ``bench_env.py`` (B = 50 x N = 24 and B = 1 x N = 36, maintain-only and
uniform-random actions; observe + step, 50 steps from a fresh reset). Prints agent-steps/s of
both and the speed-up (> 1: the working tree is faster). Two identical trees give speed-ups
within about +-5 % here, which is the resolution to expect.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import numpy as np  # noqa: E402

CASES: tuple[tuple[int, int, str], ...] = (
    (50, 24, "maintain"), (50, 24, "random"), (1, 36, "maintain"), (1, 36, "random"))


def export_revision(rev: str, dest: Path) -> Path:
    """``aamrepro`` of ``rev`` as the package ``aamrepro_base`` under ``dest``."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "aamrepro"],
                         check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)
    pkg = dest / "aamrepro"
    for f in pkg.rglob("*.py"):
        f.write_text(re.sub(r"\baamrepro\b", "aamrepro_base", f.read_text()))
    return pkg.rename(dest / "aamrepro_base")


def _time_once(sim: object, b: int, n: int, mode: str, seed: int, steps: int) -> float:
    rng = np.random.default_rng(seed)
    st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))  # type: ignore[attr-defined]
    acts = (np.zeros((steps, b, n), dtype=int) if mode == "maintain"
            else rng.integers(0, 14, (steps, b, n)))
    t0 = time.perf_counter()
    for t in range(steps):
        sim.observe(st, rng)  # type: ignore[attr-defined]
        st, _ = sim.step(st, acts[t], rng)  # type: ignore[attr-defined]
    return (time.perf_counter() - t0) / steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare the working tree with (e.g. HEAD)")
    ap.add_argument("--repeats", type=int, default=30, help="timed runs per case and version")
    ap.add_argument("--steps", type=int, default=50, help="steps per run")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.steps < 1:
        ap.error("--repeats and --steps must be >= 1")

    with tempfile.TemporaryDirectory() as tmp:
        export_revision(args.rev, Path(tmp))
        sys.path.insert(0, tmp)
        from aamrepro_base.core import Simulator as Base  # type: ignore[import-not-found]

        from aamrepro.sim.core import Simulator as New

        sims = {"base": Base(), "new": New()}
        best = {(c, k): float("inf") for c in CASES for k in sims}
        for r in range(args.repeats):
            for c in CASES:
                order = list(sims.items()) if r % 2 else list(reversed(sims.items()))
                for name, sim in order:
                    best[(c, name)] = min(best[(c, name)],
                                          _time_once(sim, *c, seed=1000 + r, steps=args.steps))
    print(f"ab_env: working tree vs {args.rev}, best of {args.repeats} x {args.steps} steps, "
          "wall clock, alternating")
    for c in CASES:
        b, n, mode = c
        tb, tn = best[(c, "base")], best[(c, "new")]
        print(f"{b:>3} x {n:<3} {mode:8s} {args.rev[:10]:>10} {b * n / tb:>11,.0f}/s   "
              f"tree {b * n / tn:>11,.0f}/s   speed-up {tb / tn:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
