"""The testing grid (paper §Testing Procedure, model §13) and its tidy result tables.

90 scenarios (``EvalConfig.densities`` x ``EvalConfig.separations_m``) x 50 episodes x T = 50
steps with a frozen policy (the greedy DQNs or a baseline of :mod:`aamrepro.study.baselines`)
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

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro import numerics
from aamrepro.config import (
    Config,
    EnvConfig,
    EvalConfig,
    apply_surveillance,
    with_later_defaults,
)
from aamrepro.sim.rollout import SPEED_DIRECTION_COLUMNS
from aamrepro.study import layout
from aamrepro.study.tables import (
    _COUNTS,
    SCHEMAS,
    CorruptFileError,
    EvalResult,
    ProvenanceError,
    check_belongs,
    config_diff,
    file_sha256,
    load_tables,
    write_tables,
)

__all__ = [
    "Scenario",
    "grid_scenarios",
    "scenario_rngs",
    "run_scenario",
    "evaluate",
    "record_steps",
    "evaluate_study",
    "simulator_for",
    "PROVENANCE_FIELDS",
    "policy_provenance",
    "provenance_mismatches",
    "check_provenance",
]

@dataclass(frozen=True)
class Scenario:
    """One test scenario: its index in the configured grid (which fixes its seed), N and s."""

    index: int
    n_agents: int
    separation_m: float


def grid_scenarios(cfg: EvalConfig) -> list[Scenario]:
    """The grid of model §13, row-major (densities outer, separations inner)."""
    out = []
    for n in cfg.densities:
        for s in cfg.separations_m:
            out.append(Scenario(len(out), int(n), float(s)))
    return out


def _select(cfg: EvalConfig, pairs: Iterable[tuple[int, float]] | None) -> list[Scenario]:
    grid = grid_scenarios(cfg)
    if pairs is None:
        return grid
    lookup = {(sc.n_agents, sc.separation_m): sc for sc in grid}
    out = []
    for n, s in pairs:
        key = (int(n), float(s))
        if key not in lookup:
            raise ValueError(f"scenario (N={n}, s={s}) is not in the configured grid "
                             f"densities={cfg.densities} x separations_m={cfg.separations_m}; "
                             "its seed is defined by its grid index")
        out.append(lookup[key])
    return sorted(set(out), key=lambda sc: sc.index)


def scenario_rngs(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """``(simulator, policy)`` Generators of scenario ``index``: SeedSequence([seed, index])."""
    sim_ss, pol_ss = np.random.SeedSequence([int(seed), int(index)]).spawn(2)
    return np.random.default_rng(sim_ss), np.random.default_rng(pol_ss)


def simulator_for(cfg: Config | EnvConfig, surveillance: str = "paper") -> Any:
    """The simulator of ``cfg`` under the surveillance preset ``surveillance``.

    ``paper`` keeps ``cfg``'s configured ``env.surveillance``; ``ideal`` removes every
    observation degradation (:func:`aamrepro.config.apply_surveillance`, D33).
    """
    from aamrepro.sim.core import Simulator

    env = cfg.env if isinstance(cfg, Config) else cfg
    return Simulator(apply_surveillance(env, surveillance))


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


# --------------------------------------------------------------------------------------------
# Provenance of the policies (issue 11 item 3)
# --------------------------------------------------------------------------------------------
#: The config fields a DQN policy must have been trained under to be evaluated under a config:
#: what it observes (``env.sensing``), what it may choose (``dqn.allowed_actions``), the
#: world (model §18: the three readings of :data:`aamrepro.config.WORLDS`), and what it was
#: trained to maximise (issue 20): the horizon T (P eq:num_timesteps; the Q-values of a policy
#: trained for another episode length bootstrap over other remaining steps) and every reward
#: weight (P eq:expanded_reward, ``valid_exit_in_lane`` included; D77).
PROVENANCE_FIELDS: tuple[str, ...] = ("env.sensing", "env.corridor.lane_gap_m",
                                      "env.dynamics.velocity_model", "env.dynamics.gamma_model",
                                      "env.horizon", "env.reward", "env.exit_continues",
                                      "dqn.allowed_actions")
_TYPES = ("uav", "evtol")


def _read_policy_payload(path: Path) -> Any:
    from aamrepro.learn import dqn

    loader = getattr(dqn, "load_checked", None)  # the verified reader, where there is one
    if loader is not None:
        return loader(path, "policy file")  # unsealed only with the opt-in (D63)
    import torch

    return torch.load(path, map_location="cpu", weights_only=True)


def policy_provenance(uav_path: str | Path, evtol_path: str | Path) -> dict[str, dict[str, Any]]:
    """What the two policy files say of themselves, per type slot ``uav`` / ``evtol``: ``path``,
    ``sha256`` of the file, the ``kind`` it was trained as, its ``allowed_actions``, and the
    ``config`` (dict), ``seed`` and ``episodes`` it was trained under (None where the file
    records none; :func:`aamrepro.learn.dqn.save_policy` as :mod:`aamrepro.learn.train` calls
    it records them all)."""
    out = {}
    for slot, path in zip(_TYPES, (uav_path, evtol_path)):
        p = Path(path)
        payload = _read_policy_payload(p)
        rec = payload if isinstance(payload, dict) else {}
        allowed = rec.get("allowed_actions")
        out[slot] = {"path": str(p), "sha256": file_sha256(p), "kind": rec.get("kind"),
                     "allowed_actions": None if allowed is None else [int(a) for a in allowed],
                     "config": rec.get("config"), "seed": rec.get("seed"),
                     "episodes": rec.get("episodes"), "numerics": rec.get("numerics")}
    return out


def _leaf(d: Any, dotted: str) -> tuple[bool, Any]:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return False, None
        d = d[part]
    return True, d


def provenance_mismatches(provenance: dict[str, dict[str, Any]], cfg: Config | EnvConfig
                          ) -> list[str]:
    """Why the policies of ``provenance`` (:func:`policy_provenance`) do not belong to ``cfg``:
    a file in the other type's slot (swapped UAV/eVTOL files), a file without its training
    config, and every field of :data:`PROVENANCE_FIELDS` whose trained value differs from the
    evaluated one (only the ``env.*`` fields when ``cfg`` is an :class:`EnvConfig`). Empty:
    they belong together."""
    now = cfg.to_dict() if isinstance(cfg, Config) else {"env": cfg.to_dict()}
    out: list[str] = []
    for slot in _TYPES:
        rec = provenance[slot]
        name = Path(rec["path"]).name
        if rec.get("kind") != slot:
            out.append(f"{slot} policy {rec['path']}: trained as kind {rec.get('kind')!r}, "
                       f"not {slot!r} (swapped UAV/eVTOL files?)")
        trained = rec.get("config")
        if isinstance(trained, dict):  # fields recorded only off their defaults (LATER_FIELDS)
            trained = with_later_defaults(trained)
        if not isinstance(trained, dict):
            out.append(f"{slot} policy {rec['path']}: records no training config, so its "
                       "observation, action and world config cannot be checked")
            continue
        for fld in PROVENANCE_FIELDS:
            has_now, v_now = _leaf(now, fld)
            if not has_now:
                continue
            _, v_trained = _leaf(trained, fld)
            out += [f"{slot} policy {name}: {m} (trained vs evaluated)"
                    for m in config_diff(fld, v_trained, v_now)]
        if isinstance(cfg, Config) and rec.get("allowed_actions") is not None and \
                list(rec["allowed_actions"]) != list(cfg.dqn.allowed_actions):
            out.append(f"{slot} policy {name}: dqn.allowed_actions: the network allows "
                       f"{rec['allowed_actions']}, evaluated {list(cfg.dqn.allowed_actions)}")
    return list(dict.fromkeys(out))


def check_provenance(provenance: dict[str, dict[str, Any]], cfg: Config | EnvConfig, *,
                     allow_mismatch: bool = False) -> list[str]:
    """:func:`provenance_mismatches`; raises :class:`ProvenanceError` naming them unless
    ``allow_mismatch`` (then they are returned, to be recorded in ``meta.json``)."""
    bad = provenance_mismatches(provenance, cfg)
    if bad and not allow_mismatch:
        shown = "; ".join(bad[:4]) + (f"; and {len(bad) - 4} more" if len(bad) > 4 else "")
        raise ProvenanceError(f"the policies do not belong to the evaluated config: {shown}. "
                              "Evaluate them under the config they were trained with, or pass "
                              "allow_mismatch=True (--allow-mismatch) to evaluate them anyway")
    return bad


# --------------------------------------------------------------------------------------------
# Grid driver
# --------------------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _openblas_libs() -> list[Any]:
    """The OpenBLAS libraries loaded in this process (numpy's bundled one), via ctypes."""
    import ctypes

    libs = []
    try:
        with open("/proc/self/maps") as fh:
            fields = (line.split() for line in fh)
            paths = {f[-1] for f in fields
                     if len(f) >= 6 and "openblas" in f[-1].lower() and ".so" in f[-1]}
    except OSError:
        return libs
    for path in sorted(paths):
        if not path.startswith("/"):
            continue
        try:
            libs.append(ctypes.CDLL(path))
        except OSError:
            continue
    return libs


_BLAS_SET = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
             "openblas_set_num_threads64_", "openblas_set_num_threads")
_BLAS_GET = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
             "openblas_get_num_threads64_", "openblas_get_num_threads")


def set_blas_threads(n: int | None) -> int | None:
    """Set numpy's OpenBLAS thread count (as threadpoolctl would); returns the previous count.

    The DQN forward pass is a few small matmuls per step; with one evaluation process per core,
    OpenBLAS's own threads only contend for the same cores (measured: about 10x slower on a
    loaded 2-core machine), so every worker runs single-threaded BLAS. A no-op (returning
    None) where no OpenBLAS is found.
    """
    import ctypes

    if n is None:
        return None
    previous = None
    for lib in _openblas_libs():
        for get_name in _BLAS_GET:
            fn = getattr(lib, get_name, None)
            if fn is not None:
                fn.restype = ctypes.c_int
                previous = int(fn()) if previous is None else previous
                break
        for set_name in _BLAS_SET:
            fn = getattr(lib, set_name, None)
            if fn is not None:
                fn.argtypes = [ctypes.c_int]
                fn(int(n))
                break
    return previous


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the process that started it dies (issue 11 item 8).

    On Linux the kernel sends SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``
    through ctypes); everywhere a daemon thread also polls ``os.getppid()`` (a portable
    fallback: an orphan is re-parented, so its parent pid changes) and exits the process.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before this worker got here
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.25)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="aamrepro-parent-watch", daemon=True).start()


def _init_worker(policy: Any, env: EnvConfig, surveillance: str, episodes: int, seed: int,
                 name: str, torch_threads: bool = True, parent_pid: int | None = None) -> None:
    """Per-process state: one simulator and one policy, built once (not per scenario).

    ``torch_threads``: also limit torch to one thread; not in a forked child, which must not
    call into a torch runtime inherited from its parent. ``parent_pid``: the evaluating
    process; a worker process ends when it dies (:func:`_die_with_parent`).
    """
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    set_blas_threads(1)
    if torch_threads and "torch" in sys.modules:  # a torch-based policy: one thread each
        import torch

        torch.set_num_threads(1)
    _WORKER.update(sim=simulator_for(env, surveillance), policy=policy, episodes=episodes,
                   seed=seed, name=name, surveillance=surveillance)


def _worker_run(sc: Scenario, record: bool) -> tuple[int, dict[str, pd.DataFrame]]:
    w = _WORKER
    return sc.index, run_scenario(w["sim"], w["policy"], sc, w["episodes"], w["seed"],
                                  record=record, policy_name=w["name"],
                                  surveillance=w["surveillance"])


def _mp_context(start_method: str | None) -> Any:
    """``fork`` where available (workers start at once and inherit the imported modules).

    The policies of :mod:`aamrepro.study.baselines` (the DQN adapter included) run in numpy, so a
    forked worker never enters torch's OpenMP pool; pass ``start_method="spawn"`` for a policy
    that runs torch in the workers.
    """
    if start_method is None:
        start_method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    return mp.get_context(start_method)


def _run_many(policy: Any, cfg: Config, scenarios: Sequence[Scenario], record: set[int],
              surveillance: str, name: str, workers: int, progress: bool,
              start_method: str | None) -> dict[int, dict[str, pd.DataFrame]]:
    from tqdm.auto import tqdm

    ev = cfg.evaluate
    results: dict[int, dict[str, pd.DataFrame]] = {}
    bar = tqdm(total=len(scenarios), desc=f"evaluate {name}/{surveillance}", disable=not progress,
               unit="scenario")
    # Big scenarios first: the pool then ends with small ones and the cores finish together.
    order = sorted(scenarios, key=lambda sc: (-sc.n_agents, sc.index))
    if workers <= 1 or len(scenarios) <= 1:
        blas_before = set_blas_threads(1)
        torch_before = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None
        _init_worker(policy, cfg.env, surveillance, ev.episodes, ev.seed, name)
        try:
            for sc in order:
                idx, res = _worker_run(sc, sc.index in record)
                results[idx] = res
                bar.update()
        finally:
            _WORKER.clear()
            set_blas_threads(blas_before)  # leave the caller's thread settings as they were
            if torch_before is not None:
                sys.modules["torch"].set_num_threads(torch_before)
    else:
        ctx = _mp_context(start_method)
        pool = ProcessPoolExecutor(max_workers=min(workers, len(scenarios)), mp_context=ctx,
                                   initializer=_init_worker,
                                   initargs=(policy, cfg.env, surveillance, ev.episodes,
                                             ev.seed, name, ctx.get_start_method() != "fork",
                                             os.getpid()))
        try:
            futures = [pool.submit(_worker_run, sc, sc.index in record) for sc in order]
            for fut in as_completed(futures):
                idx, res = fut.result()
                results[idx] = res
                bar.update()
        except BaseException:
            # an error or an interrupt: stop the workers now instead of letting them finish
            # the queued scenarios (ProcessPoolExecutor has no public terminate in 3.11)
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    bar.close()
    return results


def _concat(parts: Sequence[pd.DataFrame], table: str) -> pd.DataFrame:
    parts = [p for p in parts if len(p)]
    if not parts:
        return _empty(table)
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
    :func:`aamrepro.study.baselines.make_policy`, see :func:`policy_provenance`) is checked
    against ``cfg`` first (:func:`check_provenance`: swapped UAV/eVTOL files, another
    observation, action or world config raise :class:`ProvenanceError` unless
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
    selected = _select(cfg.evaluate, scenarios)
    pareto_mode = isinstance(record_steps, str)
    if pareto_mode and record_steps != "pareto":
        raise ValueError(f"record_steps = {record_steps!r}; use 'pareto', None or a list of "
                         "(n_agents, separation_m) pairs")
    record: set[int] = set()
    if record_steps is not None and not pareto_mode:
        record = {sc.index for sc in _select(cfg.evaluate, record_steps)}
        missing = record - {sc.index for sc in selected}
        if missing:
            raise ValueError("record_steps names scenarios that are not being evaluated")
    res = _run_many(policy, cfg, selected, record, surveillance, name, workers, progress,
                    start_method)
    order = sorted(res)
    tables = {t: _concat([res[i][t] for i in order if t in res[i]], t)
              for t in ("scenarios", "episodes", "events")}
    steps = _concat([res[i]["steps"] for i in order if "steps" in res[i]], "steps")
    pareto_pairs: list[tuple[int, float]] = []
    if pareto_mode:
        from aamrepro.study.analysis import pareto_scores, pareto_set

        scores = pareto_scores(tables["scenarios"], cfg.analysis.collision_weight)
        pareto_pairs = pareto_set(scores)
        encounter_pair = _encounter_scenario(tables["scenarios"], pareto_pairs)
        rerun = _select(cfg.evaluate, pareto_pairs + ([encounter_pair] if encounter_pair
                                                      else []))
        res2 = _run_many(policy, cfg, rerun, {sc.index for sc in rerun}, surveillance, name,
                         workers, progress, start_method)
        for sc in rerun:
            for t in ("scenarios", "episodes", "events"):
                if not res2[sc.index][t].equals(res[sc.index][t]):
                    raise RuntimeError(f"re-running scenario (N={sc.n_agents}, "
                                       f"s={sc.separation_m}) to record its steps did not "
                                       f"reproduce its {t} table: the policy or simulator is "
                                       "not deterministic in its seeds")
        steps = _concat([res2[i]["steps"] for i in sorted(res2)], "steps")
    meta = {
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
        "provenance_mismatches": mismatches,
        # this process's CPU, SIMD levels and portable mode; warns if the policies were
        # trained under other numerics (issue 18)
        "numerics": numerics.evaluation_record(provenance),
    }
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


# --------------------------------------------------------------------------------------------
# Every grid of one study (notebook 03)
# --------------------------------------------------------------------------------------------
def _dqn_policy(cfg: Config, run_dir: Path) -> Any:
    """The trained DQNs of ``run_dir``; their saved actions must be ``cfg``'s."""
    from aamrepro.study.baselines import make_policy

    uav_path, evtol_path = layout.policy_files(run_dir)
    pol = make_policy("dqn", cfg.env, uav_path=uav_path, evtol_path=evtol_path)
    saved, want = tuple(pol.allowed_actions), tuple(cfg.dqn.allowed_actions)
    if saved != want:
        raise ValueError(f"the policies in {run_dir} allow actions {list(saved)}, this run's "
                         f"config {list(want)}: train them with the same config first")
    return pol


def evaluate_study(cfg: Config, run_dirs: Mapping[int, Path], eval_root: str | Path, *,
                   baselines: Sequence[str] = (), dqn_ideal: bool = True,
                   shielded: bool = False, recompute: bool = True,
                   address: str | None = None, local: bool = False,
                   progress: bool = False) -> dict[str, Any]:
    """Every grid of one study (model §13, §18): each seed's DQNs of ``run_dirs`` (seed ->
    run folder) under the paper's degraded surveillance and, with ``dqn_ideal``, under ideal
    surveillance, with ``shielded`` the same DQNs behind the geometric shield
    (``dqn_shielded_s<seed>``, under paper surveillance; its resolver is built from
    ``cfg.env``, so where the study lets the DQN observe the threshold the shield reads it too:
    the fair resolver, D59), then the ``baselines``; each into ``eval_root/<name>/`` (names by
    :func:`aamrepro.study.layout.dqn_eval_name`, a baseline by its registry name), all on
    the same test seeds. Returns name -> :class:`~aamrepro.study.tables.EvalResult`.

    Every grid is one task (:func:`aamrepro.study.runner.evaluate_tasks`, one process each);
    a grid's numbers do not depend on how many run at once (each scenario has its own seeds,
    D25). With
    ``recompute=False`` a folder that already holds the grid of this config and these
    policies (:func:`aamrepro.study.tables.check_belongs`) is read instead of evaluated again.
    """
    from aamrepro.study.baselines import make_policy
    from aamrepro.study.runner import evaluate_tasks  # Ray only where grids run as tasks

    jobs: list[tuple[str, Any, str, Path | None]] = []  # (name, policy, surveillance, run)
    for seed, run in run_dirs.items():
        pol = _dqn_policy(cfg, Path(run))
        for surv in ("paper", "ideal") if dqn_ideal else ("paper",):
            jobs.append((layout.dqn_eval_name(seed, surv), pol, surv, Path(run)))
        if shielded:
            uav_path, evtol_path = layout.policy_files(run)
            jobs.append((layout.dqn_eval_name(seed, policy="dqn_shielded"),
                         make_policy("dqn_shielded", cfg.env, uav_path=uav_path,
                                     evtol_path=evtol_path), "paper", Path(run)))
    jobs += [(name, make_policy(name, cfg.env), "paper", None) for name in baselines]
    done: dict[str, Any] = {}
    for name, _, _, run in jobs if not recompute else ():
        out = Path(eval_root) / name
        try:
            done[name] = load_tables(out)
            check_belongs(done[name], cfg, out, run)
        except (FileNotFoundError, CorruptFileError, ProvenanceError):
            done.pop(name, None)
    todo = [j for j in jobs if j[0] not in done]
    calls = [(evaluate, (pol, cfg), dict(surveillance=surv, record_steps="pareto", workers=1,
                                         progress=False, policy_name=name,
                                         out_dir=str(Path(eval_root) / name)))
             for name, pol, surv, _ in todo]
    results = evaluate_tasks(calls, address=address, max_parallel=cfg.evaluate.workers,
                             progress=progress, desc="grids", local=local)
    done.update({job[0]: r for job, r in zip(todo, results)})
    return {name: done[name] for name, *_ in jobs}
