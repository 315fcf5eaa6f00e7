"""Benchmark: the full testing grid (90 scenarios x 50 episodes x 50 steps) for one policy pair.

Target (issue 4): <= 30 s on the 2-core reference machine. Uses the trained policies when
``--uav``/``--evtol`` are given, otherwise randomly initialised DQNs of the paper's
architecture (``--policy`` chooses a baseline instead). The Pareto re-run that records the
steps table is part of the default evaluation and is timed too (``--no-steps`` skips it).

    python benchmarks/bench_eval.py [--policy dqn_random|maintain|random|geometric]
                                    [--uav policy_uav.pt --evtol policy_evtol.pt]
                                    [--workers 2] [--surveillance paper|ideal] [--no-steps]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)


from aamrepro.config import Config  # noqa: E402
from aamrepro.evaluation.evaluate import evaluate  # noqa: E402
from aamrepro.evaluation.factory import make_policy  # noqa: E402


def main(argv: list[str] | None = None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="dqn_random",
                    choices=["dqn", "dqn_random", "maintain", "random", "geometric"])
    ap.add_argument("--uav", type=Path, default=None)
    ap.add_argument("--evtol", type=Path, default=None)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--surveillance", default="paper", choices=["paper", "ideal"])
    ap.add_argument("--no-steps", action="store_true", help="skip the Pareto steps re-run")
    args = ap.parse_args(argv)

    cfg = Config()
    name = args.policy
    if args.uav is not None and args.evtol is not None:
        name = "dqn"
    policy = make_policy(name, cfg.env, uav_path=args.uav, evtol_path=args.evtol)
    workers = args.workers if args.workers is not None else cfg.evaluate.workers
    def cpu() -> float:
        self_, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                       resource.RUSAGE_CHILDREN))
        return self_.ru_utime + self_.ru_stime + kids.ru_utime + kids.ru_stime

    c0 = cpu()
    t0 = time.perf_counter()
    res = evaluate(policy, cfg, surveillance=args.surveillance,
                   record_steps=None if args.no_steps else "pareto", workers=workers,
                   progress=False)
    wall = time.perf_counter() - t0
    cpu_s = cpu() - c0  # the pool's workers are reaped children by now
    n_sc = res.scenarios["n_agents"].size // 3
    print(f"bench_eval: policy={name} surveillance={args.surveillance} workers={workers} "
          f"cores={os.cpu_count()} scenarios={n_sc} episodes={cfg.evaluate.episodes} "
          f"steps={cfg.env.horizon} steps_rows={len(res.steps)} "
          f"pareto={res.meta['pareto_set']}")
    print(f"bench_eval: full grid in {wall:.1f} s wall (target <= 30 s); {cpu_s:.1f} CPU-s "
          f"in all processes, i.e. about {cpu_s / max(workers, 1):.1f} s on {workers} idle "
          f"cores; load average {os.getloadavg()[0]:.2f}")
    return wall


if __name__ == "__main__":
    main()
