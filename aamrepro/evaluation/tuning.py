"""Tuning the classical resolvers on training traffic, never the test grid (issue 29; D95).

:func:`sweep_mvp` flies the MVP resolver (:class:`aamrepro.evaluation.mvp.MVPResolver`) over a
grid of lookahead times and zone margins on episodes drawn exactly as training draws them
(``traffic.sample_training_counts`` and per-episode thresholds, ``separation_m=None``), from
seeds derived from the training master seed (``Config().train.seed``) and a fixed offset, so
that no test-grid seed (``evaluation.grid.scenario_rngs``) is used. Every setting sees the same
episodes (the same simulator stream). The choice: fewest LOS pair events per episode; settings
within ``tie_tol`` of the best are decided by the larger in-lane share. ``scripts/tune_mvp.py``
runs it and writes ``docs/mvp_tuning.csv`` / ``.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from aamrepro.config import Config

__all__ = ["SWEEP_SEED_OFFSET", "sweep_mvp", "choose"]

#: added to the training master seed for the sweep's episodes (distinct from every test seed)
SWEEP_SEED_OFFSET = 2900


def _fly(cfg: Config, policy: Any, episodes: int, seed: int) -> dict[str, float]:
    """LOS pair events per episode, in-lane share and valid-exit share of ``policy``."""
    from aamrepro.sim import traffic
    from aamrepro.sim.core import VALID_EXIT, Simulator
    from aamrepro.sim.rollout import pair_event_counts, rollout

    sim = Simulator(cfg.env)
    rng = np.random.default_rng(seed)
    rng_pol = np.random.default_rng(seed + 1)
    n_evtol, n_uav = traffic.sample_training_counts(rng, cfg.env, size=episodes)
    state = sim.reset(rng, n_evtol, n_uav, separation_m=None)
    present = state.present.copy()
    if hasattr(policy, "reset"):
        policy.reset()
    roll = rollout(sim, state, lambda o, s: policy.act(o.obs, s.kind, s.active, rng_pol), rng,
                   pair_distance=False)
    los = pair_event_counts(roll.los_pair, episodes)
    return {"los_per_episode": float(los.mean()),
            "in_lane_share": float(roll.in_lane[roll.acted].mean()),
            "valid_exit_share": float((roll.final.status[present] == VALID_EXIT).mean())}


def sweep_mvp(lookaheads_s: Sequence[float], margins: Sequence[float], *, episodes: int = 24,
              cfg: Config | None = None, seed: int | None = None) -> list[dict[str, float]]:
    """One row per (lookahead, margin): the settings and :func:`_fly`'s metrics."""
    from aamrepro.evaluation.mvp import MVPResolver

    cfg = cfg if cfg is not None else Config()
    seed = (cfg.train.seed if seed is None else seed) + SWEEP_SEED_OFFSET
    rows = []
    for la in lookaheads_s:
        for m in margins:
            pol = MVPResolver(cfg.env, lookahead_s=float(la), margin=float(m))
            rows.append({"lookahead_s": float(la), "margin": float(m),
                         **_fly(cfg, pol, episodes, seed)})
    return rows


def choose(rows: Sequence[dict[str, float]], tie_tol: float = 0.05) -> dict[str, float]:
    """The fewest LOS events per episode; within ``tie_tol`` (relative) of it, the larger
    in-lane share, then the shorter lookahead and the smaller margin."""
    best = min(r["los_per_episode"] for r in rows)
    near = [r for r in rows if r["los_per_episode"] <= best * (1 + tie_tol) + 1e-12]
    return min(near, key=lambda r: (-r["in_lane_share"], r["lookahead_s"], r["margin"]))
