"""The testing grid (paper §Testing Procedure, model §13) and its tidy result tables.

90 scenarios (``EvalConfig.densities`` x ``EvalConfig.separations_m``) x 50 episodes x T = 50
steps with a frozen policy (the greedy DQNs or a baseline of :mod:`aamrepro.evaluation.baselines`)
under a surveillance preset (``paper`` degraded, or ``ideal``). All episodes of a scenario are
stepped together as one batch (B = episodes); scenarios are spread over ``EvalConfig.workers``
processes. The test split is N_eVTOL = N // 2, N_UAV = N - N // 2 (model §3).

Seeds: scenario k of the configured grid (row-major: densities outer, separations inner) draws
from ``np.random.SeedSequence([EvalConfig.seed, k])``, spawned into a simulator stream (reset,
observe, step) and a policy stream. The evaluation seed is disjoint from the training seed
(model §13), and every policy meets the same initial traffic and noise draws as long as it takes
the same actions (common random numbers across policies for the reset). Same seed, same
config -> identical tables.

Tables (schemas: ``docs/architecture.md``, column lists :data:`SCHEMAS`):
``scenarios`` (scenario x type in uav / evtol / all), ``episodes``, ``events`` (pair events),
``steps`` (per agent-step, for selected scenarios: by default the Pareto set, which needs a
first pass over the grid, then a re-run of those scenarios with identical seeds).

Definitions used in the tables (docs/deviations.md):

- ``start`` of an event is the index t of the first step whose outcome (true positions after
  the step, model §4 (7)) shows the pair in LOS / collision; ``duration_s`` = run length x dt.
- a step record at t holds the true state at the START of step t (when the action was chosen:
  position, velocity, energy, observed ``risk``), the action, and the outcome of the step
  (``alignment``, ``in_lane``, ``out_of_corridor``, ``reward``, ``los_count``, ``status``
  after the step). ``los`` = the agent was in LOS with >= 1 aircraft at the step it chose the
  action: the L_i of the previous step's outcome, or at t = 0 the LOS on the initial positions.
  ``risk_next`` is the same agent's observed risk one step later (NaN once it has left).
- out-of-track / out-of-corridor events are maximal runs of such agent-steps of one agent.
- ``valid_exits``, ``invalid_exits``, ``energy_depleted`` count aircraft by their final status.
"""


from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro import numerics
from aamrepro.config import (
    Config,
    apply_surveillance,
)
from aamrepro.evaluation.grid import select_scenarios
from aamrepro.evaluation.pool import run_scenarios
from aamrepro.evaluation.provenance import check_provenance
from aamrepro.evaluation.tables import (
    SCHEMAS,
    EvalResult,
    empty_table,
    write_tables,
)


def _concat(parts: Sequence[pd.DataFrame], table: str) -> pd.DataFrame:
    parts = [p for p in parts if len(p)]
    if not parts:
        return empty_table(table)
    return pd.concat(parts, ignore_index=True)[SCHEMAS[table]]


def _encounter_scenario(scenarios: pd.DataFrame, pareto: Sequence[tuple[int, float]]
                        ) -> tuple[int, float] | None:
    """The scenario whose steps are recorded beside the Pareto set's (D30): None when a Pareto
    scenario holds an LOS event (the encounter is picked among those, as the paper does), else
    the scenario with the most LOS events (ties: the larger N, then the larger s); None if the
    grid holds no LOS event at all."""
    allr = scenarios[scenarios["type"] == "all"]
    keys = {(int(n), float(sv)) for n, sv in pareto}
    in_pareto = [(int(r.n_agents), float(r.separation_m)) in keys
                 for r in allr.itertuples(index=False)]
    if int(allr[np.asarray(in_pareto, dtype=bool)]["los_events"].sum()) > 0:
        return None
    if int(allr["los_events"].sum()) == 0:
        return None
    best = allr.sort_values(["los_events", "n_agents", "separation_m"],
                            ascending=False, kind="stable").iloc[0]
    return int(best["n_agents"]), float(best["separation_m"])


def _recorded_indices(cfg: Config, record_steps: str | Iterable[tuple[int, float]] | None,
                      selected: Sequence[Any]) -> tuple[bool, set[int]]:
    """``(pareto_mode, indices)``: whether the steps of the Pareto set are recorded in a second
    pass, else the grid indices of the scenarios recorded in the single pass (a named pair
    must be among ``selected``)."""
    pareto_mode = isinstance(record_steps, str)
    if pareto_mode and record_steps != "pareto":
        raise ValueError(f"record_steps = {record_steps!r}; use 'pareto', None or a list of "
                         "(n_agents, separation_m) pairs")
    record: set[int] = set()
    if record_steps is not None and not pareto_mode:
        record = {sc.index for sc in select_scenarios(cfg.evaluate, record_steps)}
        missing = record - {sc.index for sc in selected}
        if missing:
            raise ValueError("record_steps names scenarios that are not being evaluated")
    return pareto_mode, record


def _pareto_steps(cfg: Config, scenarios: pd.DataFrame,
                  first: Mapping[int, dict[str, pd.DataFrame]], run: Any
                  ) -> tuple[list[tuple[int, float]], tuple[int, float] | None, pd.DataFrame]:
    """The second pass of ``record_steps="pareto"``: the run's Pareto set (model §14, with
    ``cfg.analysis.collision_weight``) and the encounter scenario (D30) re-run with identical
    seeds and recorded by ``run(scenarios, recorded_indices)``. Returns ``(pareto_pairs,
    encounter_pair, steps)``; raises ``RuntimeError`` when a re-run does not reproduce the
    first pass's tables ``first``."""
    from aamrepro.analysis.metrics import pareto_scores, pareto_set

    pareto_pairs = pareto_set(pareto_scores(scenarios, cfg.analysis.collision_weight))
    encounter_pair = _encounter_scenario(scenarios, pareto_pairs)
    rerun = select_scenarios(cfg.evaluate,
                             pareto_pairs + ([encounter_pair] if encounter_pair else []))
    res2 = run(rerun, {sc.index for sc in rerun})
    for sc in rerun:
        for t in ("scenarios", "episodes", "events"):
            if not res2[sc.index][t].equals(first[sc.index][t]):
                raise RuntimeError(f"re-running scenario (N={sc.n_agents}, "
                                   f"s={sc.separation_m}) to record its steps did not "
                                   f"reproduce its {t} table: the policy or simulator is "
                                   "not deterministic in its seeds")
    return pareto_pairs, encounter_pair, _concat([res2[i]["steps"] for i in sorted(res2)],
                                                 "steps")


def _eval_meta(cfg: Config, name: str, surveillance: str,
               record_steps: str | Iterable[tuple[int, float]] | None, steps: pd.DataFrame,
               pareto_pairs: list[tuple[int, float]], encounter_pair: tuple[int, float] | None,
               provenance: Any, mismatches: list[str], policy: Any) -> dict[str, Any]:
    """The evaluation's ``meta.json``: configs, what was recorded, the Pareto set, the
    policies' provenance, a user policy's import string and the numerics of this process."""
    pareto_mode = isinstance(record_steps, str)
    return {
        "policy": name, "surveillance": surveillance,
        "evaluate": cfg.evaluate.to_dict(), "analysis": cfg.analysis.to_dict(),
        "env": apply_surveillance(cfg.env, surveillance).to_dict(),
        "record_steps": "pareto" if pareto_mode else
        ([] if record_steps is None else sorted([(int(n), float(s)) for n, s in record_steps])),
        "steps_recorded_for": sorted(
            (int(n), float(s)) for n, s in
            steps[["n_agents", "separation_m"]].drop_duplicates().itertuples(index=False)),
        "pareto_set": pareto_pairs,
        # the scenario recorded beside the Pareto set when none of it holds an LOS event,
        # so that the encounter figures (F5-F7) can show a real one (D30)
        "encounter_scenario": list(encounter_pair) if pareto_mode and encounter_pair else None,
        "dqn": cfg.dqn.to_dict(),
        "policies": provenance,
        # a user's policy loaded by import string (factory.load_policy, issue 29)
        "policy_source": getattr(policy, "policy_source", None),
        "provenance_mismatches": mismatches,
        # this process's CPU, SIMD levels and portable mode; warns if the policies were
        # trained under other numerics (issue 18)
        "numerics": numerics.evaluation_record(provenance),
    }


def evaluate(policy: Any, cfg: Config | None = None, *, surveillance: str = "paper",
             scenarios: Iterable[tuple[int, float]] | None = None,
             record_steps: str | Iterable[tuple[int, float]] | None = "pareto",
             workers: int | None = None, progress: bool = True, policy_name: str | None = None,
             out_dir: str | Path | None = None, start_method: str | None = None,
             allow_mismatch: bool = False, _write_to: str | Path | None = None) -> EvalResult:
    """Evaluate ``policy`` on the testing grid of ``cfg.evaluate`` (model §13).

    ``scenarios`` restricts to ``(n_agents, separation_m)`` pairs of the configured grid (each
    keeps the seed of its grid index). ``record_steps``: ``"pareto"`` (default) records the
    per-step table for the Pareto-optimal scenarios of this run (a first pass without records,
    the Pareto analysis with ``cfg.analysis.collision_weight``, then a re-run of those
    scenarios with identical seeds; the re-run must reproduce the first pass exactly, or a
    ``RuntimeError`` is raised); an explicit list of pairs records those in the single pass;
    ``None`` records none. ``workers`` defaults to ``cfg.evaluate.workers``. With ``out_dir``
    the tables are written there (one folder as one unit, :func:`write_tables`).

    Provenance (issue 11): a policy with a ``provenance`` attribute (a DQN policy of
    :func:`aamrepro.evaluation.factory.make_policy`, see
    :func:`aamrepro.evaluation.provenance.policy_provenance`) is checked against ``cfg`` first
    (:func:`check_provenance`: swapped UAV/eVTOL files, another observation, action or world
    config raise :class:`~aamrepro.evaluation.tables.ProvenanceError` unless
    ``allow_mismatch``); ``meta`` records the provenance (hashes, kinds, allowed actions,
    training configs) and any mismatch that was allowed.
    """
    if out_dir is not None:  # lock, writability and repair before any work (D64)
        from aamrepro.files import publish_lock

        with publish_lock(out_dir):
            return evaluate(policy, cfg, surveillance=surveillance, scenarios=scenarios,
                            record_steps=record_steps, workers=workers, progress=progress,
                            policy_name=policy_name, out_dir=None, start_method=start_method,
                            allow_mismatch=allow_mismatch, _write_to=out_dir)
    cfg = cfg if cfg is not None else Config()
    if not isinstance(allow_mismatch, bool):
        raise TypeError(f"allow_mismatch = {allow_mismatch!r} must be True or False")
    provenance = getattr(policy, "provenance", None)
    mismatches = (check_provenance(provenance, cfg, allow_mismatch=allow_mismatch)
                  if provenance is not None else [])
    name = policy_name if policy_name is not None else getattr(policy, "name", "policy")
    workers = cfg.evaluate.workers if workers is None else int(workers)
    selected = select_scenarios(cfg.evaluate, scenarios)
    pareto_mode, record = _recorded_indices(cfg, record_steps, selected)

    def run(chosen: Sequence[Any], recorded: set[int]) -> dict[int, dict[str, pd.DataFrame]]:
        return run_scenarios(policy, cfg, chosen, recorded, surveillance, name, workers, progress,
                         start_method)

    res = run(selected, record)
    order = sorted(res)
    tables = {t: _concat([res[i][t] for i in order if t in res[i]], t)
              for t in ("scenarios", "episodes", "events")}
    steps = _concat([res[i]["steps"] for i in order if "steps" in res[i]], "steps")
    pareto_pairs: list[tuple[int, float]] = []
    encounter_pair = None
    if pareto_mode:
        pareto_pairs, encounter_pair, steps = _pareto_steps(cfg, tables["scenarios"], res,
                                                            run)
    meta = _eval_meta(cfg, name, surveillance, record_steps, steps, pareto_pairs,
                      encounter_pair, provenance, mismatches, policy)
    result = EvalResult(tables["scenarios"], tables["episodes"], tables["events"], steps, meta)
    if _write_to is not None:
        write_tables(result, _write_to)
    return result


def record_steps(policy: Any, cfg: Config | None, pairs: Iterable[tuple[int, float]], *,
                 surveillance: str = "paper", workers: int | None = None,
                 progress: bool = False, policy_name: str | None = None) -> pd.DataFrame:
    """Re-run just the scenarios ``pairs`` with their grid seeds and return their steps table.

    The seeds are those of the full-grid run, so the records belong to exactly the episodes
    that the run's scenarios / episodes / events tables describe.
    """
    res = evaluate(policy, cfg, surveillance=surveillance, scenarios=list(pairs),
                   record_steps=list(pairs), workers=workers, progress=progress,
                   policy_name=policy_name)
    return res.steps
