"""One scenario of the grid as the four result tables (model §13; schemas in
:data:`aamrepro.evaluation.tables.SCHEMAS`), built from the rollout's arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from aamrepro.evaluation.grid import Scenario, scenario_rngs
from aamrepro.evaluation.tables import (
    _COUNTS,
    SCHEMAS,
)
from aamrepro.sim.rollout import SPEED_DIRECTION_COLUMNS


def _empty(table: str) -> pd.DataFrame:
    return pd.DataFrame({c: [] for c in SCHEMAS[table]})


def run_scenario(sim: Any, policy: Any, sc: Scenario, episodes: int, seed: int, *,
                 record: bool = False, policy_name: str | None = None,
                 surveillance: str = "paper") -> dict[str, pd.DataFrame]:
    """All ``episodes`` of one scenario as one batch (:func:`aamrepro.sim.rollout.rollout`);
    returns the four tables' rows.

    ``record`` adds the per-step records (the ``steps`` table); it changes no random draw that
    the other tables depend on, so a re-run with ``record=True`` reproduces them exactly.
    """
    from aamrepro.sim import safety
    from aamrepro.sim.actions import ACTION_CLASS, CLASS_NAMES
    from aamrepro.sim.core import (
        ENERGY_DEPLETED,
        INVALID_EXIT,
        STATUS_NAMES,
        TYPE_NAMES,
        VALID_EXIT,
    )
    from aamrepro.sim.rollout import (
        action_counts,
        agent_run_counts,
        events_at_start,
        initial_los_pairs,
        rollout,
        same_type_pairs,
        speed_direction_counts,
        speed_over_v0_sum,
    )
    from aamrepro.sim.traffic import test_counts

    name = policy_name if policy_name is not None else getattr(policy, "name", "policy")
    rng_sim, rng_pol = scenario_rngs(seed, sc.index)
    n_evtol, n_uav = test_counts(sc.n_agents)
    state = sim.reset(rng_sim, np.full(episodes, n_evtol), np.full(episodes, n_uav),
                      sc.separation_m)
    b, n = state.shape
    dt = sim.cfg.dynamics.dt_s
    d_col = sim.cfg.safety.d_col_m
    kind = state.kind.astype(np.intp)
    present = state.present.copy()
    dmin = state.dmin
    # a stateful policy (MVP's latch, issue 29) forgets the previous batch: the optional
    # ``reset()`` of the Policy protocol (aamrepro.evaluation.baselines)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()

    def act(obs: Any, st: Any) -> np.ndarray:
        return policy.act(obs.obs, st.kind, st.active, rng_pol)

    roll = rollout(sim, state, act, rng_sim, record=record)
    iu, ju = roll.iu, roll.ju
    acted, act_a, rew, losc = roll.acted, roll.action, roll.reward, roll.los_count
    los_obs, inl, ooc = roll.los_observed, roll.in_lane, roll.out_of_corridor
    final_status = roll.final.status

    # ---------------------------------------------------------------- pair events
    ev_parts = []
    ev_counts: dict[str, np.ndarray] = {}
    initial_pairs = initial_los_pairs(roll, d_col)
    for kind_name, flags in (("los", roll.los_pair), ("collision", roll.collision_pair)):
        e = safety.pair_events(flags, roll.distance, dt=dt)
        eb, ep = e["b"], e["p"]
        ei, ej = iu[ep], ju[ep]
        ti, tj = kind[eb, ei], kind[eb, ej]
        # present at t = 0 (placed in LOS by the traffic model) or arisen in flight, and
        # same-type or mixed pairs (issue 19 item 6); a collision is never "at start" here
        at_start = (events_at_start(e, initial_pairs) if kind_name == "los"
                    else np.zeros(eb.size, dtype=bool))
        same = same_type_pairs(kind, iu, ju)[eb, ep]
        thr = (np.maximum(dmin[eb, ei], dmin[eb, ej]) if kind_name == "los"
               else np.full(eb.size, d_col))
        ev_parts.append(pd.DataFrame({
            "episode": eb.astype(np.int64), "i": ei.astype(np.int64), "j": ej.astype(np.int64),
            "type_i": np.asarray(TYPE_NAMES)[ti], "type_j": np.asarray(TYPE_NAMES)[tj],
            "kind": kind_name, "start": e["start"].astype(np.int64),
            "duration_s": e["duration"].astype(float),
            "min_distance_m": e["min_distance"].astype(float), "threshold_m": thr.astype(float),
            "open_at_end": e["open_at_end"].astype(bool), "at_start": at_start,
        }))
        # Per type: a pair event counts if at least one aircraft of the pair is of that type.
        for tname, tk in (("uav", 0), ("evtol", 1), ("all", None)):
            m = np.ones(eb.size, dtype=bool) if tk is None else (ti == tk) | (tj == tk)
            ev_counts[f"{kind_name}:{tname}"] = np.bincount(eb[m], minlength=b)
            if kind_name == "los":
                for split, flag in (("at_start", at_start), ("same_type", same)):
                    ev_counts[f"los_{split}:{tname}"] = np.bincount(eb[m & flag], minlength=b)

    # ---------------------------------------------------------------- per agent, per episode
    per_agent: dict[str, np.ndarray] = action_counts(roll)
    per_agent.update(speed_direction_counts(roll))
    v0 = np.where(kind == 1, sim.cfg.evtol.nominal_speed_mps, sim.cfg.uav.nominal_speed_mps)
    per_agent["speed_ratio_sum"] = speed_over_v0_sum(roll, v0)
    per_agent["los_agent_steps"] = (acted & (losc > 0)).sum(0)
    # per-agent LOS runs on true distances (after the step) and on the observation that chose
    # the step's action, so the two counts compare like with like (pair events need both
    # aircraft to see each other, which the K-nearest observation does not guarantee)
    per_agent["los_agent_runs"] = agent_run_counts(acted & (losc > 0))
    per_agent["los_agent_steps_observed"] = (acted & los_obs).sum(0)
    per_agent["los_agent_runs_observed"] = agent_run_counts(acted & los_obs)
    oot = acted & ~inl
    per_agent["out_of_track_steps"] = oot.sum(0)
    per_agent["out_of_track_events"] = agent_run_counts(oot)
    per_agent["out_of_corridor_steps"] = ooc.sum(0)
    per_agent["out_of_corridor_events"] = agent_run_counts(ooc)
    per_agent["reward"] = rew.sum(0)
    per_agent["valid_exits"] = (final_status == VALID_EXIT) & present
    per_agent["invalid_exits"] = (final_status == INVALID_EXIT) & present
    per_agent["energy_depleted"] = (final_status == ENERGY_DEPLETED) & present

    masks = {"uav": present & (kind == 0), "evtol": present & (kind == 1), "all": present}

    def per_episode(col: str, tname: str) -> np.ndarray:
        return np.where(masks[tname], per_agent[col], 0).sum(-1)

    keys = {"policy": name, "surveillance": surveillance, "n_agents": np.int64(sc.n_agents),
            "separation_m": float(sc.separation_m)}

    ep_df = pd.DataFrame({
        **{k: [v] * b for k, v in keys.items()},
        "episode": np.arange(b, dtype=np.int64),
        "reward": per_episode("reward", "all"),
        "reward_uav": per_episode("reward", "uav"),
        "reward_evtol": per_episode("reward", "evtol"),
        "los_events": ev_counts["los:all"].astype(np.int64),
        "los_agent_steps": per_episode("los_agent_steps", "all").astype(np.int64),
        "collisions": ev_counts["collision:all"].astype(np.int64),
        **{c: per_episode(c, "all").astype(np.int64) for c in _COUNTS},
    })

    sc_rows = []
    for tname in ("uav", "evtol", "all"):
        r_ep = per_episode("reward", tname)
        row: dict[str, Any] = dict(keys)
        row["type"] = tname
        row["episodes"] = np.int64(b)
        row["los_events"] = np.int64(ev_counts[f"los:{tname}"].sum())
        at0 = np.int64(ev_counts[f"los_at_start:{tname}"].sum())
        same = np.int64(ev_counts[f"los_same_type:{tname}"].sum())
        row["los_events_at_start"], row["los_events_in_flight"] = at0, row["los_events"] - at0
        row["los_events_same_type"], row["los_events_mixed"] = same, row["los_events"] - same
        row["los_agent_steps"] = np.int64(per_episode("los_agent_steps", tname).sum())
        for col in ("los_agent_runs", "los_agent_steps_observed", "los_agent_runs_observed"):
            row[col] = np.int64(per_episode(col, tname).sum())
        row["collisions"] = np.int64(ev_counts[f"collision:{tname}"].sum())
        for c in (*_COUNTS, *SPEED_DIRECTION_COLUMNS, "valid_exits", "invalid_exits",
                  "energy_depleted"):
            row[c] = np.int64(per_episode(c, tname).sum())
        row["speed_ratio_sum"] = float(per_episode("speed_ratio_sum", tname).sum())
        row["reward_mean"] = float(r_ep.mean())
        row["reward_std"] = float(r_ep.std(ddof=1)) if b > 1 else float("nan")
        sc_rows.append(row)
    sc_df = pd.DataFrame(sc_rows)

    ev_df = pd.concat(ev_parts, ignore_index=True)
    for k, v in reversed(list(keys.items())):
        ev_df.insert(0, k, v)
    ev_df = ev_df.sort_values(["episode", "kind", "i", "j", "start"], kind="stable")

    out = {"scenarios": sc_df[SCHEMAS["scenarios"]],
           "episodes": ep_df[SCHEMAS["episodes"]],
           "events": ev_df[SCHEMAS["events"]].reset_index(drop=True)}

    if roll.record is not None:
        r = roll.record
        tt, bb, nn = np.nonzero(acted)
        a_r = act_a[tt, bb, nn].astype(np.int64)
        st = pd.DataFrame({
            **{k: [v] * tt.size for k, v in keys.items()},
            "episode": bb.astype(np.int64), "t": tt.astype(np.int64), "agent": nn.astype(np.int64),
            "type": np.asarray(TYPE_NAMES)[kind[bb, nn]],
            **{c: r["pos"][tt, bb, nn, k] for k, c in enumerate("xyz")},
            **{c: r["vel"][tt, bb, nn, k] for k, c in enumerate(("vx", "vy", "vz"))},
            "energy": r["energy"][tt, bb, nn], "action": a_r,
            "action_class": np.asarray(CLASS_NAMES)[ACTION_CLASS[a_r]],
            "risk": r["risk"][tt, bb, nn], "risk_next": r["risk_next"][tt, bb, nn],
            "alignment": r["alignment"][tt, bb, nn], "in_lane": inl[tt, bb, nn],
            "out_of_corridor": ooc[tt, bb, nn],
            "status": np.asarray(STATUS_NAMES)[r["status"][tt, bb, nn]],
            "reward": rew[tt, bb, nn], "los": r["los_before"][tt, bb, nn],
            "los_count": losc[tt, bb, nn].astype(np.int64),
        })
        out["steps"] = st.sort_values(["episode", "t", "agent"], kind="stable")[
            SCHEMAS["steps"]].reset_index(drop=True)
    return out


