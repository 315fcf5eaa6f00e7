"""Benchmark: agent-steps per second of the vectorised simulator (observe + step).

Issue 2, Performance: the vectorised ``Simulator.observe`` + ``Simulator.step`` at
B = 50 episodes x N = 24 aircraft and at B = 1 x N = 36, under maintain-only and uniform-random
actions, beside the per-agent Python loop of the same step
(:class:`aamrepro.sim.reference.LoopSim`, which tests/test_reference.py tests the fast step
against), and the ratio. Targets on the 2-core reference machine: >= 1,000,000
agent-steps/s at 50 x 24 and >= 100,000 at 1 x 36.

    python benchmarks/bench_env.py [--repeats 5] [--steps 50] [--loop-repeats 5] [--no-check]

Conventions:

- one agent-step = one slot of one episode advanced by one observe + step (B N slot-steps per
  step; the vectorised step costs the same for a finished slot as for a flying one). The
  "active" column gives the mean fraction of slots still flying, the same for both
  implementations because both run the same kind of episodes;
- timings are wall clock, the best of ``--repeats`` runs of ``--steps`` steps from a fresh
  reset (paper surveillance and process noise on); the rate from this process's CPU time is
  shown beside it in parentheses (less sensitive to other processes on a shared machine); the
  loop runs one episode at a time (its per-agent cost does not depend on B), so its rate is
  N x steps / time;
- the agreement check runs both implementations from the same states, step after step, with
  the noise off (``ideal`` surveillance, zero process-noise sigmas), and prints the largest
  differences.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # portable numerics, before numpy and torch load (issue 18)

import numpy as np  # noqa: E402

from aamrepro.config import (  # noqa: E402
    DEGRADATION_LEVELS,
    IDEAL_SURVEILLANCE,
    WORLDS,
    ProcessNoiseConfig,
    world_config,
)
from aamrepro.sim.core import Simulator  # noqa: E402
from aamrepro.sim.reference import Episode, LoopSim  # the per-agent reference step  # noqa: E402


# ----------------------------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------------------------
def _actions(rng: np.random.Generator, mode: str, steps: int, b: int, n: int) -> np.ndarray:
    if mode == "maintain":
        return np.zeros((steps, b, n), dtype=np.int64)
    return rng.integers(0, 14, (steps, b, n))


def time_vectorised(sim: Simulator, b: int, n: int, mode: str, steps: int, repeats: int
                    ) -> tuple[float, float, float]:
    """(wall seconds per step, CPU seconds per step, mean active fraction): best of
    ``repeats`` fresh runs."""
    best, best_cpu, active = math.inf, math.inf, 0.0
    for r in range(repeats):
        rng = np.random.default_rng(1000 + r)
        st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
        acts = _actions(rng, mode, steps, b, n)
        live = 0
        c0, t0 = time.process_time(), time.perf_counter()
        for t in range(steps):
            sim.observe(st, rng)
            st, res = sim.step(st, acts[t], rng)
            live += int(res.acted.sum())
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
        active = live / (steps * b * n)
    return best / steps, best_cpu / steps, active


def time_loop(sim: Simulator, n: int, mode: str, steps: int, repeats: int) -> float:
    """Seconds per step of one episode of n aircraft under :class:`LoopSim`."""
    loop = LoopSim(sim)
    best = math.inf
    for r in range(repeats):
        rng = np.random.default_rng(1000 + r)
        ep = Episode.of(sim.reset(rng, n // 2, n - n // 2), 0)
        acts = _actions(rng, mode, steps, 1, n)[:, 0].tolist()
        t0 = time.perf_counter()
        for t in range(steps):
            loop.observe(ep, rng)
            ep, _ = loop.step(ep, acts[t], rng)
        best = min(best, time.perf_counter() - t0)
    return best / steps


# ----------------------------------------------------------------------------------------------
# Agreement, noise off
# ----------------------------------------------------------------------------------------------
def check_agreement(b: int = 3, n: int = 24, steps: int = 50, seed: int = 7,
                    world: str = "v2") -> dict:
    """Loop and vectorised observe + step from the same states, noise off; the largest
    differences over ``steps`` steps of random actions (landings mostly replaced by maintain so
    that most aircraft fly the whole episode), per episode of ``b`` with training thresholds."""
    cfg = world_config(world).env.replace(
        surveillance=IDEAL_SURVEILLANCE,
        process_noise=ProcessNoiseConfig(sigma_wind_mps=0.0, sigma_actuator=0.0,
                                         sigma_model_mps=0.0))
    sim = Simulator(cfg)
    loop = LoopSim(sim)
    rng = np.random.default_rng(seed)
    st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
    scale = {0: sim.obs_scale(0), 1: sim.obs_scale(1)}
    worst: dict[str, float] = {}
    mismatches: dict[str, int] = {}

    def diff(name: str, got, ref, rel: bool = False) -> None:
        got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
        d = np.abs(got - ref)
        if rel:
            d = d / np.maximum(np.abs(ref), 1.0)
        worst[name] = max(worst.get(name, 0.0), float(d.max(initial=0.0)))

    def same(name: str, got, ref) -> None:
        mismatches[name] = mismatches.get(name, 0) + int(np.sum(np.asarray(got)
                                                                != np.asarray(ref)))

    for _ in range(steps):
        a = rng.integers(0, 14, st.shape)
        a = np.where(((a == 4) | (a == 5)) & (rng.random(st.shape) < 0.9), 0, a)
        o = sim.observe(st, rng)
        new, res = sim.step(st, a, rng)
        for e in range(b):
            ep = Episode.of(st, e)
            obs_l, risk_l, nbr_l = loop.observe(ep, rng)
            new_l, res_l = loop.step(ep, a[e].tolist(), rng)
            sc = np.stack([scale[k] for k in ep.kind])
            # float32 observation: compared in the policy's scaled units
            diff("obs (scaled, float32)", o.obs[e] * sc, obs_l * sc)
            diff("risk", o.risk[e], risk_l)
            same("neighbors", o.neighbors[e], nbr_l)
            diff("pos (m)", new.pos[e], new_l.pos)
            diff("vel (m/s)", new.vel[e], new_l.vel)
            diff("energy (relative)", new.energy[e], new_l.energy, rel=True)
            diff("power (relative)", res.power[e], res_l["power"], rel=True)
            diff("distance (m)", res.distance[e], res_l["distance"])
            diff("reward", res.reward[e], res_l["reward"])
            diff("alignment", res.alignment[e], res_l["alignment"])
            for f in ("los_count", "collision_count", "los_pair", "collision_pair", "in_lane",
                      "out_of_corridor", "done", "status"):
                same(f, getattr(res, f)[e], res_l[f])
        st = new
    return {"max_abs_diff": worst, "mismatches": mismatches,
            "active_at_end": float(st.active.mean())}


# ----------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--loop-repeats", type=int, default=5)
    ap.add_argument("--no-check", action="store_true", help="skip the agreement check")
    ap.add_argument("--world", default="v2", choices=sorted(WORLDS),
                    help="the world simulated (model §18; default v2)")
    ap.add_argument("--volume", default="sphere", choices=("sphere", "cylinder"),
                    help="the LOS volume env.safety.volume (D86; default the paper's sphere)")
    ap.add_argument("--degradation", default="paper", choices=list(DEGRADATION_LEVELS),
                    help="the surveillance of a degradation level (D88; default paper)")
    args = ap.parse_args(argv)

    env = world_config(args.world).env
    env = env.replace(safety=env.safety.replace(volume=args.volume),
                      surveillance=DEGRADATION_LEVELS[args.degradation])
    sim = Simulator(env)
    print(f"bench_env: world={args.world} volume={args.volume} "
          f"degradation={args.degradation} cores={os.cpu_count()} numpy={np.__version__} "
          f"load={os.getloadavg()[0]:.2f} repeats={args.repeats} steps={args.steps} "
          "(wall clock, best of repeats; paper surveillance and process noise)")
    header = (f"{'B x N':>8} {'actions':>9} {'active':>6} {'vectorised/s':>13} {'ms/step':>8} "
              f"{'(CPU/s)':>11} {'loop/s':>9} {'ms/step':>8} {'ratio':>7} {'target':>10}")
    print(header)
    print("-" * len(header))
    targets = {(50, 24): 1_000_000, (1, 36): 100_000}
    for (b, n), target in targets.items():
        for mode in ("maintain", "random"):
            sec, cpu, active = time_vectorised(sim, b, n, mode, args.steps, args.repeats)
            sec_l = time_loop(sim, n, mode, args.steps, args.loop_repeats)
            rate, rate_l = b * n / sec, n / sec_l
            ok = "ok" if rate >= target else "MISSED"
            print(f"{f'{b} x {n}':>8} {mode:>9} {active:>6.2f} {rate:>13,.0f} {sec * 1e3:>8.3f} "
                  f"{f'({b * n / cpu:,.0f})':>11} {rate_l:>9,.0f} {sec_l * 1e3:>8.2f} "
                  f"{rate / rate_l:>6.0f}x {target:>9,} {ok}")
    if not args.no_check:
        chk = check_agreement(world=args.world)
        print("\nagreement, loop vs vectorised, noise off (3 x 24, 50 steps from the same states):")
        for name, v in chk["max_abs_diff"].items():
            print(f"  max |diff| {name:<22} {v:.3e}")
        bad = {k: v for k, v in chk["mismatches"].items() if v}
        print(f"  exact fields (neighbors, counts, pairs, flags, status): "
              f"{'all equal' if not bad else bad}")
        tol = {"obs (scaled, float32)": 1e-5, "risk": 1e-5}
        fails = [k for k, v in chk["max_abs_diff"].items() if v > tol.get(k, 1e-9)]
        print(f"  tolerance 1e-9 (float64 state, safety, reward; energy and power relative), "
              f"1e-5 (float32 observation in scaled units, observed risk): "
              f"{'pass' if not fails and not bad else 'FAIL ' + str(fails)}")
        return 0 if not fails and not bad else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
