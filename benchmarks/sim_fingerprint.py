"""Fingerprint of the simulator's outputs: one SHA-256 over 50 steps at six batch shapes.

For performance work on the hot path: a change that prints the same fingerprint before and
after computes the same bits (observations, risks, neighbours, new state, rewards, counts, pair
flags, distances, power, ...) under both fixed and per-episode thresholds, maintain and random
actions, uniform and padded batches, so the pipeline's results cannot have moved.

    python benchmarks/sim_fingerprint.py                  # world literal: prints the digest
    python benchmarks/sim_fingerprint.py --world v2       # the primary world (model §18)
    python benchmarks/sim_fingerprint.py --expect 677f6883...   # exit 1 on a mismatch

Recorded on the 2026-12-15 host: world ``literal`` 677f6883...6eb6a0, the digest of the
simulator before world v2 existed (so ``literal`` reproduces it bit for bit); the ``v2``
digest is in benchmarks/README.md. The fingerprint also hashes the commanded velocity where
the world has one.

The script runs in portable numerics (issue 18): numpy pinned to its x86-64-v3 kernels, so the
digest is the same on every x86-64 machine with AVX2 + FMA (the 2026-12-15 digests above came
from an AVX-512 host before that mode existed; in portable mode ``literal`` gives 07ce91ee...
and ``v2`` 2b4b46bf..., recorded in full in tests/data/digests.json and
docs/reproducibility.md).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import numpy as np  # noqa: E402

from aamrepro.config import WORLDS, world_config  # noqa: E402
from aamrepro.sim.core import Simulator  # noqa: E402

#: (B, N, actions, separation): the shapes and modes hashed, in order
CASES: tuple[tuple[int, int, str, float | None], ...] = (
    (1, 36, "random", None), (50, 24, "random", None), (50, 24, "maintain", 200.0),
    (7, 10, "random", None), (3, 5, "random", 300.0), (200, 12, "random", None))


def fingerprint(steps: int = 50, seed: int = 7, world: str = "literal") -> str:
    """SHA-256 hex digest of every output of ``steps`` observe + step calls per case."""
    h = hashlib.sha256()
    sim = Simulator(world_config(world).env)
    for b, n, mode, sep in CASES:
        rng = np.random.default_rng(seed)
        st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2), separation_m=sep)
        for _ in range(steps):
            o = sim.observe(st, rng)
            if mode == "maintain":
                a = np.zeros((b, n), dtype=int)
            else:  # random, with most landings replaced so that flights last
                a = rng.integers(0, 14, (b, n))
                a = np.where(((a == 4) | (a == 5)) & (rng.random((b, n)) < 0.8), 0, a)
            st, res = sim.step(st, a, rng)
            for arr in (o.obs, o.risk, o.neighbors, st.pos, st.vel, st.energy, st.status,
                        res.reward, res.los_count, res.collision_count, res.los_pair,
                        res.collision_pair, res.distance, res.in_lane, res.out_of_corridor,
                        res.alignment, res.acted, res.done, res.power):
                h.update(np.ascontiguousarray(arr).tobytes())
            if st.vel_cmd is not None:
                h.update(np.ascontiguousarray(st.vel_cmd).tobytes())
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--expect", metavar="HEX", help="exit 1 unless the digest equals HEX")
    ap.add_argument("--world", default="literal", choices=sorted(WORLDS),
                    help="the world whose simulator is hashed (default: literal)")
    args = ap.parse_args(argv)
    digest = fingerprint(world=args.world)
    print(digest)
    if args.expect is not None and digest != args.expect:
        print(f"MISMATCH: expected {args.expect}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
