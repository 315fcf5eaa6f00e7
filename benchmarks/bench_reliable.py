"""Timings of aamrepro.analysis.reliable at the paper's grid size (90 scenarios, 50 episodes
per scenario) with rliable's default 50,000 resamples: how long the report's statistics take.

    python benchmarks/bench_reliable.py
"""

from __future__ import annotations

import time

import numpy as np

from aamrepro.analysis import reliable as R


def main() -> None:
    rng = np.random.default_rng(0)
    n_sc, n_ep = 90, 50
    seeds3, seeds10 = rng.gamma(2.0, size=(3, n_sc)), rng.gamma(2.0, size=(10, n_sc))
    base = rng.gamma(2.0, size=(1, n_sc))
    cube = np.stack([rng.poisson(3.0, size=(n_ep, n_sc)).astype(float),
                     rng.uniform(0.5, 1.0, size=(n_ep, n_sc))], axis=-1)
    cases = {
        "iqm_ci, 3 seeds x 90 scenarios": lambda: R.iqm_ci(seeds3),
        "iqm_ci, 10 seeds x 90 scenarios": lambda: R.iqm_ci(seeds10),
        "poi_ci, 3 seeds vs 1 baseline run": lambda: R.poi_ci(seeds3, base),
        "poi_ci, 10 seeds vs 10 seeds": lambda: R.poi_ci(seeds10, seeds10[::-1]),
        "episode interval, 50 episodes x 90 scenarios": lambda: R.stratified_bootstrap(
            cube, R._pooled_iqm),
    }
    for name, fn in cases.items():
        t = time.perf_counter()
        fn()
        print(f"{name:48s} {time.perf_counter() - t:7.2f} s ({R.BOOT_REPS:,} resamples)")


if __name__ == "__main__":
    main()
