"""The cost of degraded surveillance (D88): a policy evaluated along the
degradation axis :data:`aamrepro.config.DEGRADATION_LEVELS`, evaluation only (no retraining).

:func:`cost_curve` flies a policy on scenarios of the testing grid (model §13, the grid's seeds:
the same traffic at every level, common random numbers) under each level's surveillance
settings and returns a tidy table, one row per level x policy x metric, with the mean over
episodes and a 95 % t-interval over episodes (``aamrepro.analysis.stats.mean_ci``; an
episode is the unit, pooled over the scenarios).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis.stats import mean_ci
from aamrepro.config import Config, degradation_level
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

__all__ = ["METRICS", "cost_curve", "episode_metrics"]

#: Per-episode metrics of the curve (the ``episodes`` table's, in-flight LOS events, D75, and
#: the episode's LOS agent-step share, D106).
METRICS: tuple[str, ...] = ("los_events_in_flight", "los_events", "los_agent_steps",
                            "collisions", "los_agent_step_share")


def episode_metrics(episodes: pd.DataFrame, events: pd.DataFrame) -> pd.DataFrame:
    """One row per (scenario, episode) of an evaluation's ``episodes`` and ``events`` tables
    with the :data:`METRICS` columns (in-flight LOS events: the episodes table's own column
    since D111, from the events' ``at_start`` for tables evaluated before it; the LOS
    agent-step share is the episode's LOS agent-steps over its acting agent-steps, the action
    counts, as ``analysis.metrics.policy_table`` pools them; 0 for an episode in which no
    aircraft acted)."""
    keys = ["n_agents", "separation_m", "episode"]
    cols = ["los_events", "los_agent_steps", "collisions"]
    if "los_events_in_flight" in episodes.columns:
        cols.append("los_events_in_flight")
    out = episodes[keys + cols].copy()
    acted = episodes[list(ACTION_COUNT_COLUMNS)].to_numpy(float).sum(axis=1)
    out["los_agent_step_share"] = np.divide(out["los_agent_steps"].to_numpy(float), acted,
                                            out=np.zeros(len(out)), where=acted > 0)
    if "los_events_in_flight" in out.columns:  # last, as the events' count below lands
        out["los_events_in_flight"] = out.pop("los_events_in_flight").astype(np.int64)
        return out
    los = events[(events["kind"] == "los") & ~events["at_start"].astype(bool)]
    inflight = los.groupby(keys).size().rename("los_events_in_flight")
    out = out.merge(inflight, left_on=keys, right_index=True, how="left")
    out["los_events_in_flight"] = out["los_events_in_flight"].fillna(0).astype(np.int64)
    return out


def cost_curve(policy: Any, cfg: Config, levels: Iterable[str] | None = None, *,
               scenarios: Sequence[tuple[int, float]] | None = None,
               episodes: int | None = None, policy_name: str | None = None,
               workers: int = 1, allow_mismatch: bool = False) -> pd.DataFrame:
    """``policy`` (an :mod:`aamrepro.evaluation.baselines` policy or a DQN policy) under each
    degradation level of ``levels`` (default: every level of
    :data:`~aamrepro.config.DEGRADATION_LEVELS`, in order) on ``scenarios`` (``(N, s)`` pairs
    of ``cfg``'s grid; default the whole grid) with ``episodes`` each (default
    ``cfg.evaluate.episodes``). The level replaces ``cfg.env.surveillance``; nothing else of
    the world changes, and the policy is not retrained.

    Returns the tidy table ``level, level_index, policy, metric, mean, lo, hi, delta_mean,
    delta_lo, delta_hi, episodes`` (:data:`METRICS`, a 95 % t-interval over episodes; the
    ``delta`` columns are the paired difference to the first level, episode by episode: every
    level meets the same traffic and noise draws, D88, so the pairs share everything but the
    surveillance; ``aamrepro.analysis.metrics.first_rise`` reads the first level at which a
    metric rises measurably). ``allow_mismatch`` goes to
    :func:`~aamrepro.evaluation.evaluate.evaluate`
    (a DQN trained in another world or under other settings).
    """
    from aamrepro.config import DEGRADATION_LEVELS
    from aamrepro.evaluation.evaluate import evaluate

    levels = list(DEGRADATION_LEVELS) if levels is None else list(levels)
    name = policy_name if policy_name is not None else getattr(policy, "name", "policy")
    ev = cfg.evaluate if episodes is None else cfg.evaluate.replace(episodes=int(episodes))
    rows = []
    first: pd.DataFrame | None = None
    for k, level in enumerate(levels):
        env = cfg.env.replace(surveillance=degradation_level(level))
        res = evaluate(policy, cfg.replace(env=env, evaluate=ev), surveillance="paper",
                       scenarios=scenarios, record_steps=None, workers=workers,
                       progress=False, policy_name=name, allow_mismatch=allow_mismatch)
        per_ep = episode_metrics(res.episodes, res.events).sort_values(
            ["n_agents", "separation_m", "episode"], ignore_index=True)
        first = per_ep if first is None else first
        for metric in METRICS:
            x = per_ep[metric].to_numpy(float)
            mean, lo, hi = mean_ci(x, method="t")
            d_mean, d_lo, d_hi = mean_ci(x - first[metric].to_numpy(float), method="t")
            rows.append({"level": level, "level_index": k, "policy": name, "metric": metric,
                         "mean": mean, "lo": lo, "hi": hi, "delta_mean": d_mean,
                         "delta_lo": d_lo, "delta_hi": d_hi, "episodes": len(per_ep)})
    return pd.DataFrame(rows)
