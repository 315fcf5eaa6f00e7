"""Every policy of one study along the surveillance-degradation axis (notebook 10, D88, D106):
each seed's trained DQNs and the study's baselines, evaluation only (no retraining).

A module of its own, so that a change to the degradation axis re-runs only the stage that
flies it (``degradation@<study>``), not the grids of notebook 03.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from aamrepro.config import Config
from aamrepro.evaluation.degradation import cost_curve
from aamrepro.orchestration import layout
from aamrepro.orchestration.prologue import DegradationPlan
from aamrepro.orchestration.study_eval import run_dqn_policy

__all__ = ["degradation_study"]


def degradation_study(cfg: Config, run_dirs: Mapping[int, Path], plan: DegradationPlan,
                      *, baselines: Sequence[str] = (), workers: int | None = None
                      ) -> pd.DataFrame:
    """The cost curve of every policy of one study (D88, D106): each seed's trained DQNs of
    ``run_dirs`` (seed -> run folder; the paper-surveillance policies of notebook 03, named
    :func:`aamrepro.orchestration.layout.dqn_eval_name`) and every baseline of ``baselines``
    flown along ``plan``'s levels (:class:`~aamrepro.orchestration.prologue.DegradationPlan`)
    on its sub-grid of ``cfg``'s testing grid with its episodes per scenario, evaluation only.

    Every policy and level meets the scenarios' grid seeds (common random numbers: the paper
    level is notebook 03's grid on these scenarios). Returns the tidy table of
    :func:`aamrepro.evaluation.degradation.cost_curve` for all policies, with a ``kind``
    column (``trained`` / ``baseline``), policies in the order DQN seeds, then ``baselines``.
    """
    from aamrepro.evaluation.factory import make_policy

    scenarios = plan.scenarios(cfg.evaluate)
    workers = cfg.evaluate.workers if workers is None else int(workers)
    jobs: list[tuple[str, str, Any]] = [(layout.dqn_eval_name(seed), "trained",
                                         run_dqn_policy(cfg, Path(run)))
                                        for seed, run in run_dirs.items()]
    jobs += [(name, "baseline", make_policy(name, cfg.env)) for name in baselines]
    parts = []
    for name, kind, pol in jobs:
        curve = cost_curve(pol, cfg, plan.levels, scenarios=scenarios, episodes=plan.episodes,
                           policy_name=name, workers=workers)
        parts.append(curve.assign(kind=kind))
    return pd.concat(parts, ignore_index=True)
