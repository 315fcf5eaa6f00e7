"""A stack split when a worker would idle (D113, issue 27 item 3; a benchmark, not a test).

Three seeds of one config on 2 Ray workers, the replication's shape ([s0, s1] as one stack
beside [s2] alone), trained three times by :func:`aamrepro.orchestration.runner.train_runs`,
each into a fresh folder:

* ``split``   -- the default: once s2 is done and nothing waits, the stack splits at its seeds'
  next checkpoints and both go on alone, one per worker;
* ``no split`` -- the same plan with the split switched off (the scheduler of 2026-12-24: the
  stack holds one core to the end while the other idles);
* ``alone``   -- ``stack_seeds=1``: every run alone, [s0], [s1] on the two workers, then [s2].

Printed: each sweep's wall time (Ray start-up excluded), its ratio to ``no split``, where the
split happened (from the runs' timing.json) and whether the three sweeps wrote identical files.
With a lone run of T seconds the spans are about 2T (no split), 2T (alone) and 1.5T (split).

    .venv/bin/python benchmarks/bench_split.py [--episodes 400] [--checkpoint-every 40]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import yaml  # noqa: E402
from bench_sweep import digest  # noqa: E402  (the same run digest as the sweep benchmark)

from aamrepro.orchestration import runner  # noqa: E402
from aamrepro.orchestration.studies import study_runs  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=400, help="episodes per run")
    ap.add_argument("--checkpoint-every", type=int, default=40)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_split_") as tmp:
        root = Path(tmp)
        params = root / "params.yaml"
        params.write_text(yaml.safe_dump({
            "train": {"episodes": args.episodes, "checkpoint_every": args.checkpoint_every},
            "dqn": {"learning_starts": 500, "buffer_capacity": 20_000},
            "studies": {"bench": {"title": "bench", "world": "v2", "seeds": [0, 1, 2]}}}))
        specs = study_runs(params)
        wall: dict[str, float] = {}
        digests: dict[str, dict[str, str]] = {}
        for name, stack_seeds, split in (("no split", None, False), ("split", None, True),
                                         ("alone", 1, True)):
            t0 = time.perf_counter()
            with runner.ray_session(num_cpus=2):
                t1 = time.perf_counter()
                runs = runner.train_runs(specs, root / name.replace(" ", "_"), progress=False,
                                         stack_seeds=stack_seeds, split_stacks=split)
                t2 = time.perf_counter()
            wall[name] = t2 - t1
            digests[name] = {k: digest(d) for k, d in runs.items()}
            splits = sorted({(tuple(t["split_from_stack"]), t["split_after_episode"])
                             for d in runs.values()
                             if "split_from_stack" in (t := json.loads(
                                 (d / "timing.json").read_text()))})
            where = "; ".join(f"stack {list(s)} split after episode {e}" for s, e in splits)
            print(f"{name:>8}: 3 runs x {args.episodes} episodes on 2 workers in "
                  f"{wall[name]:.1f} s (Ray start {t1 - t0:.1f} s){'; ' + where if where else ''}",
                  flush=True)
        for name in ("split", "alone"):
            print(f"{name} vs no split: {wall['no split'] / wall[name]:.2f}x faster")
        same = all(digests[n] == digests["no split"] for n in digests)
        print(f"identical files across the three sweeps: {same}")


if __name__ == "__main__":
    main()
