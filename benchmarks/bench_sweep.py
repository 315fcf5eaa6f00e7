"""Sweep throughput on Ray with 1 and 2 workers (model §18, issue 13; a benchmark, not a test).

The same small runs (default: 4 seeds of world v2, 200 episodes each, learning after 500
transitions, paper-sized episodes otherwise) are trained twice by
:func:`aamrepro.orchestration.runner.train_runs`, each time into a fresh folder, in an embedded
local Ray with ``num_cpus`` = 1 and then 2 (one run per worker at a time). Printed: runs per minute
of each (Ray start-up excluded; it is printed apart), the mean number of runs in flight and
the mean wall time of one run (a run slower with 2 workers than with 1 means the cores are
shared with other work), the ratio (target >= 1.8 with 2 workers), and whether the two sweeps
wrote identical files.

    .venv/bin/python benchmarks/bench_sweep.py [--runs 4] [--episodes 200]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import yaml  # noqa: E402

from aamrepro.orchestration.runner import ray_session, train_runs  # noqa: E402
from aamrepro.orchestration.studies import study_runs  # noqa: E402


def digest(run_dir: Path) -> str:
    h = hashlib.sha256()
    for name in ("policy_uav.pt", "policy_evtol.pt", "train_log.csv"):
        h.update((run_dir / name).read_bytes())
    return h.hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4, help="runs (seeds) in the sweep")
    ap.add_argument("--episodes", type=int, default=200, help="episodes per run")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        root = Path(tmp)
        params = root / "params.yaml"
        params.write_text(yaml.safe_dump({
            "train": {"episodes": args.episodes, "checkpoint_every": args.episodes},
            "dqn": {"learning_starts": 500, "buffer_capacity": 20_000},
            "studies": {"bench": {"title": "bench", "world": "v2",
                                  "seeds": list(range(args.runs))}}}))
        specs = study_runs(params)
        rate: dict[int, float] = {}
        digests: dict[int, dict[str, str]] = {}
        for w in args.workers:
            t0 = time.perf_counter()
            with ray_session(num_cpus=w):
                t1 = time.perf_counter()
                runs = train_runs(specs, root / f"w{w}", progress=False)
                t2 = time.perf_counter()
            rate[w] = len(runs) / ((t2 - t1) / 60)
            digests[w] = {k: digest(d) for k, d in runs.items()}
            # a run's wall time is a session fact, in timing.json beside it (D98)
            busy = sum(json.loads((d / "timing.json").read_text())["wall_time_s"]
                       for d in runs.values())
            print(f"{w} worker(s): {len(runs)} runs x {args.episodes} episodes in "
                  f"{t2 - t1:.1f} s = {rate[w]:.2f} runs/min (Ray start {t1 - t0:.1f} s; runs "
                  f"in flight on average {busy / (t2 - t1):.2f}, mean run "
                  f"{busy / len(runs):.1f} s)", flush=True)
        base = args.workers[0]
        for w in args.workers[1:]:
            print(f"speed-up {w} vs {base} worker(s): {rate[w] / rate[base]:.2f}x "
                  f"(target >= 1.8x for 2 vs 1)")
        same = all(digests[w] == digests[base] for w in args.workers)
        print(f"identical files across worker counts: {same}")


if __name__ == "__main__":
    main()
