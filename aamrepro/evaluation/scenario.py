"""One scenario of the grid as the four result tables (model §13; schemas in
:data:`aamrepro.evaluation.tables.SCHEMAS`), built from the rollout's arrays.

:func:`run_scenario` rolls the scenario's episodes as one batch and hands the arrays to one
builder per table: :func:`events_table` (pair events), :func:`episodes_table`,
:func:`scenarios_table` (per type) and :func:`steps_table` (per agent-step, when recorded).
The builders are pure functions of the :class:`ScenarioBatch`; none draws a random number.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.config import EnvConfig
from aamrepro.evaluation.grid import Scenario, scenario_rngs
from aamrepro.evaluation.tables import COUNT_COLUMNS, SCHEMAS
from aamrepro.sim import safety
from aamrepro.sim.actions import ACTION_CLASS, CLASS_NAMES
from aamrepro.sim.core import STATUS_NAMES, TYPE_NAMES
from aamrepro.sim.rollout import (
    LOS_CLASS_COLUMNS,
    OUTCOME_COLUMNS,
    SPEED_DIRECTION_COLUMNS,
    Rollout,
    action_counts,
    agent_run_counts,
    events_at_start,
    initial_los_pairs,
    los_class_counts,
    outcome_counts,
    rollout,
    same_type_pairs,
    speed_direction_counts,
    speed_over_v0_sum,
)
from aamrepro.sim.traffic import test_counts

#: The type splits of the per-type rows: a UAV / eVTOL code of ``kind`` (None: all aircraft).
TYPE_CODES: tuple[tuple[str, int | None], ...] = (("uav", 0), ("evtol", 1), ("all", None))


@dataclass(frozen=True)
class ScenarioBatch:
    """One scenario's rollout and the reset facts every table builder reads.

    ``kind``, ``present`` and ``dmin`` are ``(B, N)`` arrays taken at the reset (before the
    rollout steps the state): aircraft type (0 = UAV, 1 = eVTOL, :data:`TYPE_NAMES`), the slot
    holds an aircraft of the episode, and each aircraft's LOS threshold d_min (model §9).
    ``keys`` are the scenario's key columns (policy, surveillance, n_agents, separation_m).
    """

    roll: Rollout
    kind: np.ndarray
    present: np.ndarray
    dmin: np.ndarray
    keys: dict[str, Any]

    @property
    def episodes(self) -> int:
        """B, the number of episodes rolled together."""
        return int(self.kind.shape[0])

    def mask(self, tname: str) -> np.ndarray:
        """``(B, N)``: the present aircraft of type ``tname`` (``uav``, ``evtol`` or ``all``)."""
        if tname == "all":
            return self.present
        return self.present & (self.kind == (1 if tname == "evtol" else 0))


def scenario_keys(policy_name: str, surveillance: str, sc: Scenario) -> dict[str, Any]:
    """The key columns every table of the scenario starts with (``SCHEMAS``' leading four)."""
    return {"policy": policy_name, "surveillance": surveillance,
            "n_agents": np.int64(sc.n_agents), "separation_m": float(sc.separation_m)}


def run_scenario(sim: Any, policy: Any, sc: Scenario, episodes: int, seed: int, *,
                 record: bool = False, policy_name: str | None = None,
                 surveillance: str = "paper") -> dict[str, pd.DataFrame]:
    """All ``episodes`` of one scenario as one batch (:func:`aamrepro.sim.rollout.rollout`);
    returns the four tables' rows.

    ``record`` adds the per-step records (the ``steps`` table); it changes no random draw that
    the other tables depend on, so a re-run with ``record=True`` reproduces them exactly.
    """
    name = policy_name if policy_name is not None else getattr(policy, "name", "policy")
    rng_sim, rng_pol = scenario_rngs(seed, sc.index)
    n_evtol, n_uav = test_counts(sc.n_agents)  # the test split of model §3
    state = sim.reset(rng_sim, np.full(episodes, n_evtol), np.full(episodes, n_uav),
                      sc.separation_m)
    # taken before the rollout, which steps ``state`` in place
    kind, present, dmin = state.kind.astype(np.intp), state.present.copy(), state.dmin
    # a stateful policy (MVP's latch, issue 29) forgets the previous batch: the optional
    # ``reset()`` of the Policy protocol (aamrepro.evaluation.baselines)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()

    def act(obs: Any, st: Any) -> np.ndarray:
        return policy.act(obs.obs, st.kind, st.active, rng_pol)

    roll = rollout(sim, state, act, rng_sim, record=record)
    batch = ScenarioBatch(roll, kind, present, dmin, scenario_keys(name, surveillance, sc))
    events, ev_counts = pair_events(batch, sim.cfg)
    per_agent = agent_totals(batch, sim.cfg)
    out = {"scenarios": scenarios_table(batch, per_agent, ev_counts),
           "episodes": episodes_table(batch, per_agent, ev_counts),
           "events": events_table(batch, events)}
    if roll.record is not None:
        out["steps"] = steps_table(batch)
    return out


# ------------------------------------------------------------------------------ pair events
def _events_of_kind(batch: ScenarioBatch, kind_name: str, flags: np.ndarray,
                    initial_pairs: np.ndarray, dt: float, d_col: float
                    ) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """The ``los`` or ``collision`` pair events (runs of ``flags``, model §9) as event rows
    without the key columns, and their per-episode counts by type (``"{kind}:{type}"``; for
    LOS also ``los_at_start:`` and ``los_same_type:``)."""
    roll, kind = batch.roll, batch.kind
    e = safety.pair_events(flags, roll.distance, dt=dt)
    eb, ep = e["b"], e["p"]
    ei, ej = roll.iu[ep], roll.ju[ep]
    ti, tj = kind[eb, ei], kind[eb, ej]
    is_los = kind_name == "los"
    # present at t = 0 (placed in LOS by the traffic model) or arisen in flight, and
    # same-type or mixed pairs (D75); a collision is never "at start" here
    at_start = events_at_start(e, initial_pairs) if is_los else np.zeros(eb.size, dtype=bool)
    same = same_type_pairs(kind, roll.iu, roll.ju)[eb, ep]
    thr = (np.maximum(batch.dmin[eb, ei], batch.dmin[eb, ej]) if is_los
           else np.full(eb.size, d_col))
    frame = pd.DataFrame({
        "episode": eb.astype(np.int64), "i": ei.astype(np.int64), "j": ej.astype(np.int64),
        "type_i": np.asarray(TYPE_NAMES)[ti], "type_j": np.asarray(TYPE_NAMES)[tj],
        "kind": kind_name, "start": e["start"].astype(np.int64),
        "duration_s": e["duration"].astype(float),
        "min_distance_m": e["min_distance"].astype(float), "threshold_m": thr.astype(float),
        "open_at_end": e["open_at_end"].astype(bool), "at_start": at_start,
    })
    counts: dict[str, np.ndarray] = {}
    b = batch.episodes
    # Per type: a pair event counts if at least one aircraft of the pair is of that type.
    for tname, tk in TYPE_CODES:
        m = np.ones(eb.size, dtype=bool) if tk is None else (ti == tk) | (tj == tk)
        counts[f"{kind_name}:{tname}"] = np.bincount(eb[m], minlength=b)
        if is_los:
            for split, flag in (("at_start", at_start), ("same_type", same)):
                counts[f"los_{split}:{tname}"] = np.bincount(eb[m & flag], minlength=b)
    return frame, counts


def pair_events(batch: ScenarioBatch, cfg: EnvConfig
                ) -> tuple[list[pd.DataFrame], dict[str, np.ndarray]]:
    """LOS then collision events of the batch (:func:`_events_of_kind`): their row frames and
    their per-episode counts, merged."""
    initial_pairs = initial_los_pairs(batch.roll, cfg.safety.d_col_m)
    frames, counts = [], {}
    for kind_name, flags in (("los", batch.roll.los_pair),
                             ("collision", batch.roll.collision_pair)):
        frame, c = _events_of_kind(batch, kind_name, flags, initial_pairs,
                                   cfg.dynamics.dt_s, cfg.safety.d_col_m)
        frames.append(frame)
        counts.update(c)
    return frames, counts


def events_table(batch: ScenarioBatch, frames: list[pd.DataFrame]) -> pd.DataFrame:
    """The ``events`` table: the pair events behind the key columns, sorted by episode, kind,
    pair and start."""
    ev = pd.concat(frames, ignore_index=True)
    for k, v in reversed(list(batch.keys.items())):
        ev.insert(0, k, v)
    ev = ev.sort_values(["episode", "kind", "i", "j", "start"], kind="stable")
    return ev[SCHEMAS["events"]].reset_index(drop=True)


# ------------------------------------------------------------------------------ per agent
def agent_totals(batch: ScenarioBatch, cfg: EnvConfig) -> dict[str, np.ndarray]:
    """``(B, N)`` totals per agent and episode: action counts, speed directions, LOS steps and
    runs, out-of-track / out-of-corridor steps and runs, reward, the outcome of the final
    status (:data:`OUTCOME_COLUMNS`) and the classes of the actions chosen in LOS
    (:data:`LOS_CLASS_COLUMNS`)."""
    roll, kind, present = batch.roll, batch.kind, batch.present
    acted, losc, los_obs = roll.acted, roll.los_count, roll.los_observed
    per_agent: dict[str, np.ndarray] = action_counts(roll)
    per_agent.update(speed_direction_counts(roll))
    v0 = np.where(kind == 1, cfg.evtol.nominal_speed_mps, cfg.uav.nominal_speed_mps)
    per_agent["speed_ratio_sum"] = speed_over_v0_sum(roll, v0)
    per_agent["los_agent_steps"] = (acted & (losc > 0)).sum(0)
    # per-agent LOS runs on true distances (after the step) and on the observation that chose
    # the step's action, so the two counts compare like with like (pair events need both
    # aircraft to see each other, which the K-nearest observation does not guarantee)
    per_agent["los_agent_runs"] = agent_run_counts(acted & (losc > 0))
    per_agent["los_agent_steps_observed"] = (acted & los_obs).sum(0)
    per_agent["los_agent_runs_observed"] = agent_run_counts(acted & los_obs)
    oot = acted & ~roll.in_lane
    per_agent["out_of_track_steps"] = oot.sum(0)
    per_agent["out_of_track_events"] = agent_run_counts(oot)
    per_agent["out_of_corridor_steps"] = roll.out_of_corridor.sum(0)
    per_agent["out_of_corridor_events"] = agent_run_counts(roll.out_of_corridor)
    per_agent["reward"] = roll.reward.sum(0)
    # each present aircraft's one outcome, by its final status (D89: valid and
    # invalid exits, the two landings, collided, depleted, still flying at the horizon)
    per_agent.update(outcome_counts(roll.final.status, present))
    # the classes of the actions chosen in LOS, on every scenario (C6's secondary reading, D91)
    per_agent.update(los_class_counts(roll, cfg.safety.d_col_m))
    return per_agent


def per_episode(batch: ScenarioBatch, per_agent: dict[str, np.ndarray], col: str,
                tname: str) -> np.ndarray:
    """``(B,)``: the agent totals ``col`` summed over the episode's aircraft of type ``tname``."""
    return np.where(batch.mask(tname), per_agent[col], 0).sum(-1)


# ------------------------------------------------------------------------------ episodes
def episodes_table(batch: ScenarioBatch, per_agent: dict[str, np.ndarray],
                   ev_counts: dict[str, np.ndarray]) -> pd.DataFrame:
    """The ``episodes`` table: one row per episode."""
    b = batch.episodes

    def tot(col: str, tname: str = "all") -> np.ndarray:
        return per_episode(batch, per_agent, col, tname)

    ep = pd.DataFrame({
        **{k: [v] * b for k, v in batch.keys.items()},
        "episode": np.arange(b, dtype=np.int64),
        "reward": tot("reward"),
        "reward_uav": tot("reward", "uav"),
        "reward_evtol": tot("reward", "evtol"),
        "los_events": ev_counts["los:all"].astype(np.int64),
        "los_agent_steps": tot("los_agent_steps").astype(np.int64),
        "collisions": ev_counts["collision:all"].astype(np.int64),
        **{c: tot(c).astype(np.int64) for c in COUNT_COLUMNS},
        # D111: per episode what the scenarios table counts per scenario, so that a baseline
        # (one evaluation, no seeds) gets intervals over its episodes (analysis.reliable)
        "los_events_in_flight": (ev_counts["los:all"]
                                 - ev_counts["los_at_start:all"]).astype(np.int64),
        **{c: tot(c).astype(np.int64) for c in OUTCOME_COLUMNS},
    })
    return ep[SCHEMAS["episodes"]]


# ------------------------------------------------------------------------------ scenarios
def _scenario_row(batch: ScenarioBatch, per_agent: dict[str, np.ndarray],
                  ev_counts: dict[str, np.ndarray], tname: str) -> dict[str, Any]:
    """One row of the ``scenarios`` table: the scenario's totals over aircraft of ``tname``."""
    b = batch.episodes

    def total(col: str) -> np.int64:
        return np.int64(per_episode(batch, per_agent, col, tname).sum())

    r_ep = per_episode(batch, per_agent, "reward", tname)
    row: dict[str, Any] = dict(batch.keys)
    row["type"] = tname
    row["episodes"] = np.int64(b)
    row["los_events"] = np.int64(ev_counts[f"los:{tname}"].sum())
    at0 = np.int64(ev_counts[f"los_at_start:{tname}"].sum())
    same = np.int64(ev_counts[f"los_same_type:{tname}"].sum())
    row["los_events_at_start"], row["los_events_in_flight"] = at0, row["los_events"] - at0
    row["los_events_same_type"], row["los_events_mixed"] = same, row["los_events"] - same
    row["los_agent_steps"] = total("los_agent_steps")
    for col in ("los_agent_runs", "los_agent_steps_observed", "los_agent_runs_observed"):
        row[col] = total(col)
    row["collisions"] = np.int64(ev_counts[f"collision:{tname}"].sum())
    for c in (*COUNT_COLUMNS, *SPEED_DIRECTION_COLUMNS, *OUTCOME_COLUMNS, *LOS_CLASS_COLUMNS):
        row[c] = total(c)
    row["speed_ratio_sum"] = float(per_episode(batch, per_agent, "speed_ratio_sum", tname).sum())
    row["reward_mean"] = float(r_ep.mean())
    row["reward_std"] = float(r_ep.std(ddof=1)) if b > 1 else float("nan")
    return row


def scenarios_table(batch: ScenarioBatch, per_agent: dict[str, np.ndarray],
                    ev_counts: dict[str, np.ndarray]) -> pd.DataFrame:
    """The ``scenarios`` table: one row per type (uav, evtol, all)."""
    rows = [_scenario_row(batch, per_agent, ev_counts, tname) for tname, _ in TYPE_CODES]
    return pd.DataFrame(rows)[SCHEMAS["scenarios"]]


# ------------------------------------------------------------------------------ steps
def steps_table(batch: ScenarioBatch) -> pd.DataFrame:
    """The ``steps`` table: one row per agent-step that chose an action, from the rollout's
    per-step record (its fields are defined in :mod:`aamrepro.evaluation.evaluate`)."""
    roll, kind = batch.roll, batch.kind
    r = roll.record
    if r is None:
        raise ValueError("steps_table needs a rollout run with record=True")
    tt, bb, nn = np.nonzero(roll.acted)
    a_r = roll.action[tt, bb, nn].astype(np.int64)
    st = pd.DataFrame({
        **{k: [v] * tt.size for k, v in batch.keys.items()},
        "episode": bb.astype(np.int64), "t": tt.astype(np.int64), "agent": nn.astype(np.int64),
        "type": np.asarray(TYPE_NAMES)[kind[bb, nn]],
        **{c: r["pos"][tt, bb, nn, k] for k, c in enumerate("xyz")},
        **{c: r["vel"][tt, bb, nn, k] for k, c in enumerate(("vx", "vy", "vz"))},
        "energy": r["energy"][tt, bb, nn], "action": a_r,
        "action_class": np.asarray(CLASS_NAMES)[ACTION_CLASS[a_r]],
        "risk": r["risk"][tt, bb, nn], "risk_next": r["risk_next"][tt, bb, nn],
        "alignment": r["alignment"][tt, bb, nn], "in_lane": roll.in_lane[tt, bb, nn],
        "out_of_corridor": roll.out_of_corridor[tt, bb, nn],
        "status": np.asarray(STATUS_NAMES)[r["status"][tt, bb, nn]],
        "reward": roll.reward[tt, bb, nn], "los": r["los_before"][tt, bb, nn],
        "los_count": roll.los_count[tt, bb, nn].astype(np.int64),
    })
    return st.sort_values(["episode", "t", "agent"], kind="stable")[
        SCHEMAS["steps"]].reset_index(drop=True)
