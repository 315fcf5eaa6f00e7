"""The world audit (issue 10 item 3, model §18): what a world does without any learning.

For one world (a :class:`~aamrepro.config.Config`, e.g. ``world_config("v2")``) and fixed
policies of :mod:`aamrepro.evaluation.baselines` ("maintain", the geometric resolver), over a
subgrid of the test grid (model §13), :func:`audit_world` measures what tells a reader why trained
policies behave as they do:

- ``start_los_share``: share of aircraft that start in LOS: at t = 0 (the reset positions,
  before any step) the true distance to at least one other aircraft of the episode is below
  the pair threshold (either side's D_min, model §9; in a test scenario both types use s).
- ``los_agent_step_share``: LOS agent-steps / agent-steps flown (an agent-step is in LOS when
  the aircraft has L_i >= 1 on the true positions after the step, model §9; the ``scenarios``
  table's ``los_agent_steps`` of :mod:`aamrepro.evaluation.evaluate` counts the same).
- ``los_events_per_episode`` and the share of LOS events per duration bin (1 s, 2-3 s, 4-5 s,
  > 5 s, ``analysis.duration_bin``): pair events = maximal runs per unordered pair (model §9 [A],
  :func:`aamrepro.sim.safety.pair_events`); an event still open at T counts with its censored
  length.
- ``source_share_<source>``: where LOS comes from, over LOS pair-steps (one unordered pair in
  LOS at one step), by the pair's lane relation (:data:`SOURCES`, :func:`pair_sources`): same
  lane, the adjacent lane of the same direction (cruise-A/passing-A or passing-B/cruise-B),
  a lane of the opposite direction, or across layers (a UAV with an eVTOL).
- ``in_lane_share_t<t>``: share of aircraft inside their own lane (eq:lane_containment on the
  true position) at time t, among the aircraft still in the simulated airspace at t; an
  aircraft that has left through an invalid exit (outside its lane, model §11) counts as *out*
  of its lane; aircraft that exited validly, landed, collided or ran out of energy before t are
  left out of the share.
- ``speed_ratio_<type>_t<t>``: mean |v| / V0 of the aircraft of that type still flying at t
  (``v`` the realised velocity of the last step, model §4-5).
- per-aircraft return (model §10-11): ``return_fly`` = mean over aircraft of the sum of an
  aircraft's rewards over the episode under the policy; ``return_continuation`` = the same sum
  from step 1 on (what flying earns after the first step); ``return_land0`` = the reward an
  aircraft gets when every aircraft takes controlled landing at step 0 from the same state with
  the same step-0 draws (the landing step earns that step's reward; nothing after). Landing at
  once instead of flying therefore trades ``return_fly`` for ``return_land0``; since landing
  leaves the velocity of its step as it is, ``return_land0`` equals the step-0 reward of
  "maintain" and the decision reduces to ``return_continuation`` against 0.

Everything is computed on the vectorised :class:`~aamrepro.sim.core.Simulator` batch (B
episodes of one scenario at once), with the same per-scenario seeds as the test grid
(:func:`aamrepro.evaluation.grid.scenario_rngs`; a scenario outside the configured grid gets
index 10,000 + its position in the audit). Nothing is learnt; the same config and seed give the
same tables.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis import metrics as analysis
from aamrepro.config import WORLDS, Config, world_config

__all__ = [
    "SOURCES",
    "AUDIT_KEYS",
    "AuditResult",
    "default_subgrid",
    "world_name",
    "audited_worlds",
    "pair_sources",
    "los_source_counts",
    "start_los",
    "audit_scenario",
    "audit_world",
    "audit_metrics",
    "audit_summary",
    "compare_worlds",
    "concat_results",
    "HEADLINE",
    "headline_metrics",
    "write_audit",
]

#: Lane relations of a pair of aircraft, in code order (:func:`pair_sources`).
SOURCES: tuple[str, ...] = ("same_lane", "adjacent_same_direction", "opposite_direction",
                            "across_layers")
#: Keys of one audited scenario.
AUDIT_KEYS: tuple[str, ...] = ("world", "policy", "n_agents", "separation_m")
_RUN_KEYS: list[str] = ["world", "policy"]
_DEFAULT_TIMES: tuple[float, ...] = (10.0, 25.0, 50.0)
_DEFAULT_EPISODES = 8


@dataclass(frozen=True)
class AuditResult:
    """The audit tables (pandas DataFrames).

    ``scenarios``: one row per (world, policy, n_agents, separation_m): the raw counts
    (``episodes``, ``aircraft``, ``start_los_aircraft``, ``agent_steps``, ``los_agent_steps``,
    ``los_events``, ``los_events_<bin>``, ``pair_steps_<source>``, ``in_lane_k_t<t>`` /
    ``in_lane_n_t<t>``, ``speed_sum_<type>_t<t>`` / ``speed_n_<type>_t<t>``, ``return_*_sum``)
    and the metrics of :func:`audit_metrics` computed from them. ``aircraft``: one row per
    aircraft (start in LOS, steps, LOS steps, returns, lane share and speed at the audit times,
    final status). ``events``: one row per LOS pair event (source, start, duration, bin).
    ``times_s``, ``speed_time_s`` and ``bin_labels`` say which columns exist.
    """

    scenarios: pd.DataFrame
    aircraft: pd.DataFrame
    events: pd.DataFrame
    times_s: tuple[float, ...]
    speed_time_s: float
    bin_labels: tuple[str, ...]

    @property
    def pooled(self) -> pd.DataFrame:
        """Metrics pooled over the scenarios, one row per (world, policy): ratios of summed
        counts (every aircraft / agent-step / event weighs the same)."""
        return audit_metrics(self.scenarios, by=_RUN_KEYS)


def _bin_col(label: str) -> str:
    """Column suffix of a duration-bin label: ``1 s`` -> ``1s``, ``2-3 s`` -> ``2_3s``,
    ``>5 s`` -> ``gt5s``."""
    return label.replace(" ", "").replace("-", "_").replace(">", "gt")


def _tcol(t: float) -> str:
    return f"t{t:g}"


def default_subgrid(cfg: Config) -> tuple[tuple[int, ...], tuple[float, ...], int]:
    """The audit's default subgrid of ``cfg.evaluate``: the smallest, middle and largest density
    and threshold (the paper grid gives N in {4, 12, 24} x s in {150, 250, 350} m), and
    ``min(8, cfg.evaluate.episodes)`` episodes per scenario (model §13, issue 10)."""
    ev = cfg.evaluate

    def pick(values: Sequence[Any]) -> list[Any]:
        v = list(values)
        return sorted(set([v[0], v[(len(v) - 1) // 2], v[-1]]))

    return (tuple(int(n) for n in pick(ev.densities)),
            tuple(float(s) for s in pick(ev.separations_m)),
            min(_DEFAULT_EPISODES, int(ev.episodes)))


def world_name(cfg: Config) -> str:
    """The name of the :data:`~aamrepro.config.WORLDS` entry whose values ``cfg`` has, else
    ``"custom"`` (model §18)."""
    def leaves(d: Mapping[str, Any], obj: Any) -> bool:
        for k, v in d.items():
            cur = getattr(obj, k)
            if isinstance(v, Mapping):
                if not leaves(v, cur):
                    return False
            elif cur != v:
                return False
        return True

    def size(d: Mapping[str, Any]) -> int:
        return sum(size(v) if isinstance(v, Mapping) else 1 for v in d.values())

    # the most specific world first: inflight holds every value of v2 and more
    for name, over in sorted(WORLDS.items(), key=lambda kv: -size(kv[1])):
        if leaves(over, cfg):
            return name
    return "custom"


def audited_worlds(cfg: Config, study: str) -> dict[str, Config]:
    """The worlds notebook 00 audits: the study's own config (named by :func:`world_name`, or
    by ``study`` where it is no named world) and, for comparison, the first version's world
    ``literal`` and the world ``inflight`` (conflicts that arise in flight, D87) on the same
    base (model §18, issue 10, D87)."""
    name = world_name(cfg)
    name = study if name == "custom" else name
    worlds = {name: cfg}
    for other in ("literal", "inflight"):
        if name != other:
            worlds[other] = world_config(other, base=cfg)
    return worlds


# --------------------------------------------------------------------------------------------
# Building blocks (also used by the tests on hand-made states)
# --------------------------------------------------------------------------------------------
def pair_sources(kind: np.ndarray, lane: np.ndarray) -> np.ndarray:
    """Lane relation code (index into :data:`SOURCES`) of every ordered pair, ``(..., N, N)``.

    ``kind`` and ``lane`` are ``(..., N)`` (SimState fields). Across layers: different types
    (a UAV and an eVTOL, model §2 layers); otherwise same lane; otherwise the other lane of the
    same direction (which is always the adjacent one: cruise-A/passing-A, passing-B/cruise-B);
    otherwise opposite direction. The diagonal is "same lane" and is never in LOS.
    """
    from aamrepro.sim.corridor import LANE_DIRECTION

    kind = np.asarray(kind)
    lane = np.asarray(lane, dtype=np.intp)
    same_kind = kind[..., :, None] == kind[..., None, :]
    same_lane = lane[..., :, None] == lane[..., None, :]
    direction = LANE_DIRECTION[lane]
    same_dir = direction[..., :, None] == direction[..., None, :]
    code = np.full(same_kind.shape, 2, dtype=np.int8)  # opposite direction
    code[same_dir] = 1
    code[same_lane] = 0
    code[~same_kind] = 3
    return code


def los_source_counts(los_pair: np.ndarray, kind: np.ndarray, lane: np.ndarray) -> pd.Series:
    """Unordered LOS pairs by :data:`SOURCES` of symmetric pair flags ``los_pair`` ``(..., N, N)``
    (e.g. a :class:`~aamrepro.sim.core.StepResult` ``los_pair``, or ``(T, B, N, N)`` over steps,
    which gives pair-steps) with the episodes' ``kind`` and ``lane`` ``(B, N)``."""
    los_pair = np.asarray(los_pair, dtype=bool)
    n = los_pair.shape[-1]
    iu, ju = np.triu_indices(n, k=1)
    codes = pair_sources(kind, lane)[..., iu, ju]
    flags = los_pair[..., iu, ju]
    codes = np.broadcast_to(codes, flags.shape)
    counts = np.bincount(codes[flags].astype(np.intp), minlength=len(SOURCES))
    return pd.Series(counts.astype(np.int64), index=list(SOURCES))


def start_los(state: Any, d_col: float = 10.0, volume: str = "sphere",
              band_m: float = 150.0) -> np.ndarray:
    """``(B, N)`` bool: the aircraft is in LOS with at least one other present aircraft on the
    true positions of ``state`` (model §9 pair rule: either side's D_min; in the LOS ``volume``
    of ``env.safety``, D86). Padding is False."""
    from aamrepro.sim import safety

    dist = state.dist if state.dist is not None else safety.pairwise_distance(state.pos)
    _, los_pair, _ = safety.los_pairs(state.pos, dist, np.asarray(state.dmin, dtype=float),
                                      state.present, d_col, volume, band_m)
    return los_pair.any(-1) & state.present


def _lane_snapshot(sim: Any, state: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(in_lane, speed_ratio)`` of every slot at ``state``: in_lane 1 / 0 / NaN (inside its
    lane / outside it or left through an invalid exit / not counted), speed |v| / V0 (NaN unless
    the aircraft is still flying)."""
    from aamrepro.sim.core import ACTIVE, INVALID_EXIT

    cor = sim.corridor
    kind = state.kind.astype(np.intp)
    inside = cor.in_lane(cor.lane_coords(state.pos, kind, state.lane))
    active = state.status == ACTIVE
    out = np.full(state.status.shape, np.nan)
    out[active] = inside[active].astype(float)
    out[state.status == INVALID_EXIT] = 0.0
    v0 = np.array([sim.cfg.uav.nominal_speed_mps, sim.cfg.evtol.nominal_speed_mps])[kind]
    speed = np.sqrt((state.vel ** 2).sum(-1)) / v0
    return out, np.where(active, speed, np.nan)


# --------------------------------------------------------------------------------------------
# One scenario
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _ScenarioAudit:
    """One audited scenario's batch after the rollout: what the three builders
    (:func:`_audit_events`, :func:`_audit_aircraft`, :func:`_audit_row`) read.

    ``present``, ``kind`` and ``src`` (the pair sources, ``(B, P)`` over ``iu``, ``ju``) are
    taken at the reset; ``final`` is the state after the last step. ``snaps`` maps a step
    index to the :func:`_lane_snapshot` after it (``steps``: step -> audit time in s;
    ``speed_step``: the step of the speed snapshot)."""

    n_agents: int
    separation_m: float
    dt: float
    d_col_m: float
    roll: Any
    final: Any
    present: np.ndarray
    kind: np.ndarray
    iu: np.ndarray
    ju: np.ndarray
    src: np.ndarray
    los0: np.ndarray
    r_land0: np.ndarray
    steps: dict[int, float]
    speed_step: int
    snaps: dict[int, tuple[np.ndarray, np.ndarray]]

    @property
    def keys(self) -> dict[str, Any]:
        """The scenario's key columns (the world / policy keys are added by the caller)."""
        return {"n_agents": np.int64(self.n_agents), "separation_m": float(self.separation_m)}

    @property
    def speed_col(self) -> str:
        """Column suffix of the speed snapshot's time."""
        return _tcol(self.speed_step * self.dt)


def _roll_audit(sim: Any, policy: Any, n_agents: int, separation_m: float, episodes: int,
                rngs: tuple[np.random.Generator, np.random.Generator],
                times_s: Sequence[float], speed_time_s: float) -> _ScenarioAudit:
    """Reset one scenario, take the t = 0 facts (start in LOS; the counterfactual "everyone
    lands at step 0" on a copy of the simulator stream, so the rollout's draws stay the same)
    and roll it under ``policy`` with lane / speed snapshots at the audit times."""
    from aamrepro.sim.actions import CONTROLLED_LANDING
    from aamrepro.sim.rollout import rollout
    from aamrepro.sim.traffic import test_counts

    rng_sim, rng_pol = rngs
    n_evtol, n_uav = test_counts(int(n_agents))
    state = sim.reset(rng_sim, np.full(episodes, n_evtol), np.full(episodes, n_uav),
                      float(separation_m))
    b, n = state.shape
    horizon = int(sim.cfg.horizon)
    dt = float(sim.cfg.dynamics.dt_s)
    present = state.present.copy()
    kind = state.kind.astype(np.intp)
    iu, ju = np.triu_indices(n, k=1)
    src = pair_sources(state.kind, state.lane)[:, iu, ju]  # (B, P)

    # t = 0: start in LOS, and the counterfactual "everyone lands at step 0" (same draws)
    sc = sim.cfg.safety
    los0 = start_los(state, sc.d_col_m, sc.volume, sc.vertical_band_m)
    obs = sim.observe(state, rng_sim)
    rng_land = copy.deepcopy(rng_sim)
    _, res_land = sim.step(state, np.full((b, n), CONTROLLED_LANDING), rng_land)
    r_land0 = np.where(present, res_land.reward, 0.0)

    steps = {round(t / dt): t for t in times_s if 0 < round(t / dt) <= horizon}
    speed_step = min(max(round(speed_time_s / dt), 1), horizon)
    snaps: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def act(o: Any, st: Any) -> np.ndarray:
        return policy.act(o.obs, st.kind, st.active, rng_pol)

    def snapshot(t: int, _s: Any, _o: Any, _a: Any, new: Any, _r: Any, _n: Any) -> None:
        if t + 1 in steps or t + 1 == speed_step:
            snaps[t + 1] = _lane_snapshot(sim, new)

    roll = rollout(sim, state, act, rng_sim, obs=obs, pair_distance=False, on_step=snapshot)
    final = _lane_snapshot(sim, roll.final)
    for k in set(steps) | {speed_step}:
        snaps.setdefault(k, final)  # every aircraft had left before k: the final state holds
    return _ScenarioAudit(int(n_agents), float(separation_m), dt, float(sc.d_col_m), roll,
                          roll.final, present, kind, iu, ju, src, los0, r_land0, steps,
                          speed_step, snaps)


def _audit_events(a: _ScenarioAudit, duration_edges: Sequence[int]
                  ) -> tuple[pd.DataFrame, np.ndarray, np.ndarray]:
    """The ``events`` rows (LOS pair events, model §9 [A], with source and duration bin),
    each event's duration-bin index, and whether it was present at t = 0 (D75)."""
    from aamrepro.sim import safety
    from aamrepro.sim.rollout import events_at_start, initial_los_pairs

    ev = safety.pair_events(a.roll.los_pair, dt=a.dt)
    eb, ep = ev["b"], ev["p"]
    # present at t = 0 (placed in LOS) or arisen in flight (D75), in the world's volume (D86)
    at_start = events_at_start(ev, initial_los_pairs(a.roll, a.d_col_m))
    labels = analysis.duration_bin_labels(duration_edges)
    bins = analysis.duration_bin(ev["duration"], duration_edges)
    events = pd.DataFrame({
        **a.keys,
        "episode": eb.astype(np.int64), "i": a.iu[ep].astype(np.int64),
        "j": a.ju[ep].astype(np.int64),
        "source": np.asarray(SOURCES, dtype=object)[a.src[eb, ep]] if eb.size else
        np.array([], dtype=object),
        "start": ev["start"].astype(np.int64), "duration_s": ev["duration"].astype(float),
        "duration_bin": np.asarray(labels, dtype=object)[bins] if eb.size else
        np.array([], dtype=object),
        "open_at_end": ev["open_at_end"].astype(bool),
    })
    return events, bins, at_start


def _agent_totals(a: _ScenarioAudit) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(B, N)`` per aircraft: agent-steps flown, LOS agent-steps, the return over the
    episode and the reward of step 0 (per-aircraft return, model §10-11)."""
    from aamrepro.sim.rollout import sequential_sum

    roll = a.roll
    acted_n = roll.acted.sum(0).astype(np.int64)
    los_n = (roll.acted & (roll.los_count > 0)).sum(0).astype(np.int64)
    ret = sequential_sum(roll.reward)
    ret0 = roll.reward[0].copy() if roll.t_end else np.zeros(a.present.shape)
    return acted_n, los_n, ret, ret0


def _audit_aircraft(a: _ScenarioAudit) -> pd.DataFrame:
    """The ``aircraft`` rows: one per present aircraft."""
    from aamrepro.sim.core import STATUS_NAMES, TYPE_NAMES

    acted_n, los_n, ret, ret0 = _agent_totals(a)
    pb, pn = np.nonzero(a.present)
    air: dict[str, Any] = {
        **a.keys,
        "episode": pb.astype(np.int64), "agent": pn.astype(np.int64),
        "type": np.asarray(TYPE_NAMES, dtype=object)[a.kind[pb, pn]],
        "lane": a.final.lane[pb, pn].astype(np.int64),
        "start_los": a.los0[pb, pn], "steps": acted_n[pb, pn], "los_steps": los_n[pb, pn],
        "return_fly": ret[pb, pn], "return_step0": ret0[pb, pn],
        "return_land0": a.r_land0[pb, pn],
    }
    for k, t in sorted(a.steps.items()):
        air[f"in_lane_{_tcol(t)}"] = a.snaps[k][0][pb, pn]
    air[f"speed_ratio_{a.speed_col}"] = a.snaps[a.speed_step][1][pb, pn]
    air["final_status"] = np.asarray(STATUS_NAMES, dtype=object)[a.final.status[pb, pn]]
    return pd.DataFrame(air)


def _audit_row(a: _ScenarioAudit, bins: np.ndarray, at_start: np.ndarray,
               duration_edges: Sequence[int]) -> dict[str, Any]:
    """The raw counts of the scenario's ``scenarios`` row (:class:`AuditResult`); ``bins`` and
    ``at_start`` per LOS event (:func:`_audit_events`)."""
    from aamrepro.sim.core import TYPE_NAMES

    acted_n, los_n, ret, ret0 = _agent_totals(a)
    present, pb, pn = a.present, *np.nonzero(a.present)
    row: dict[str, Any] = {
        **a.keys, "episodes": np.int64(present.shape[0]), "aircraft": np.int64(pb.size),
        "start_los_aircraft": np.int64(a.los0.sum()), "agent_steps": np.int64(acted_n.sum()),
        "los_agent_steps": np.int64(los_n.sum()), "los_events": np.int64(bins.size),
        "in_flight_los_events": np.int64(bins.size - at_start.sum()),
    }
    labels = analysis.duration_bin_labels(duration_edges)
    for lab, c in zip(labels, np.bincount(bins, minlength=len(labels))):
        row[f"los_events_{_bin_col(lab)}"] = np.int64(c)
    pair_steps = a.roll.los_pair.sum(0)  # (B, P)
    by_source = np.bincount(a.src.reshape(-1).astype(np.intp), weights=pair_steps.reshape(-1),
                            minlength=len(SOURCES))
    for name, c in zip(SOURCES, by_source):
        row[f"pair_steps_{name}"] = np.int64(round(c))
    for k, t in sorted(a.steps.items()):
        v = a.snaps[k][0][pb, pn]
        row[f"in_lane_k_{_tcol(t)}"] = np.int64(np.nansum(v))
        row[f"in_lane_n_{_tcol(t)}"] = np.int64(np.isfinite(v).sum())
    sp = a.snaps[a.speed_step][1]
    for ti, tname in enumerate(TYPE_NAMES):
        m = present & (a.kind == ti) & np.isfinite(sp)
        row[f"speed_sum_{tname}_{a.speed_col}"] = float(sp[m].sum())
        row[f"speed_n_{tname}_{a.speed_col}"] = np.int64(m.sum())
    row["return_fly_sum"] = float(ret[present].sum())
    row["return_step0_sum"] = float(ret0[present].sum())
    row["return_land0_sum"] = float(a.r_land0[present].sum())
    return row


def audit_scenario(sim: Any, policy: Any, n_agents: int, separation_m: float, episodes: int,
                   rngs: tuple[np.random.Generator, np.random.Generator], *,
                   times_s: Sequence[float] = _DEFAULT_TIMES, speed_time_s: float = 50.0,
                   duration_edges: Sequence[int] = (1, 3, 5)
                   ) -> tuple[dict[str, Any], pd.DataFrame, pd.DataFrame]:
    """Audit one scenario: ``episodes`` episodes of N aircraft (N // 2 eVTOLs, model §3) and
    threshold s, stepped as one batch under ``policy`` for T = ``sim.cfg.horizon`` steps.

    ``rngs`` = (simulator, policy) Generators. Returns (the counts of the ``scenarios`` row,
    the ``aircraft`` rows, the ``events`` rows) without the world / policy keys.
    """
    a = _roll_audit(sim, policy, n_agents, separation_m, episodes, rngs, times_s, speed_time_s)
    events, bins, at_start = _audit_events(a, duration_edges)
    return _audit_row(a, bins, at_start, duration_edges), _audit_aircraft(a), events


# --------------------------------------------------------------------------------------------
# Metrics and the whole audit
# --------------------------------------------------------------------------------------------
def _ratio(num: pd.Series, den: pd.Series) -> pd.Series:
    den = den.astype(float)
    return num.astype(float) / den.where(den > 0)


def audit_metrics(scenarios: pd.DataFrame, by: Sequence[str] | None = None) -> pd.DataFrame:
    """The audit's metrics (module docstring) from the raw counts of a ``scenarios`` table.

    ``by`` = None keeps one row per scenario; otherwise the counts are summed per group of
    ``by`` first (pooled metrics: ratios of sums). Returns the keys, ``episodes``, ``aircraft``
    and the metric columns.
    """
    df = scenarios
    if by is not None:
        count_cols = [c for c in df.columns if c not in AUDIT_KEYS
                      and pd.api.types.is_numeric_dtype(df[c]) and not _is_metric(c)]
        df = df.groupby(list(by), sort=False)[count_cols].sum().reset_index()
        keys = list(by)
    else:
        keys = [k for k in AUDIT_KEYS if k in df.columns]
    out = df[keys + ["episodes", "aircraft"]].copy()
    out["start_los_share"] = _ratio(df["start_los_aircraft"], df["aircraft"])
    out["los_agent_step_share"] = _ratio(df["los_agent_steps"], df["agent_steps"])
    out["los_events_per_episode"] = _ratio(df["los_events"], df["episodes"])
    if "in_flight_los_events" in df.columns:  # audits written before D87 lack it
        out["in_flight_los_events_per_episode"] = _ratio(df["in_flight_los_events"],
                                                         df["episodes"])
    for c in [c for c in df.columns if c.startswith("los_events_") and not _is_metric(c)]:
        out["event_share_" + c.removeprefix("los_events_")] = _ratio(df[c], df["los_events"])
    ps = [f"pair_steps_{s}" for s in SOURCES]
    total = df[ps].sum(axis=1)
    out["los_pair_steps_per_episode"] = _ratio(total, df["episodes"])
    for s in SOURCES:
        out[f"source_share_{s}"] = _ratio(df[f"pair_steps_{s}"], total)
    for c in [c for c in df.columns if c.startswith("in_lane_k_")]:
        t = c.removeprefix("in_lane_k_")
        out[f"in_lane_share_{t}"] = _ratio(df[c], df[f"in_lane_n_{t}"])
    for c in [c for c in df.columns if c.startswith("speed_sum_")]:
        rest = c.removeprefix("speed_sum_")
        out[f"speed_ratio_{rest}"] = _ratio(df[c], df[f"speed_n_{rest}"])
    out["return_fly"] = _ratio(df["return_fly_sum"], df["aircraft"])
    out["return_continuation"] = _ratio(df["return_fly_sum"] - df["return_step0_sum"],
                                        df["aircraft"])
    out["return_land0"] = _ratio(df["return_land0_sum"], df["aircraft"])
    return out


_METRIC_PREFIXES = ("start_los_share", "los_agent_step_share", "los_events_per_episode",
                    "in_flight_los_events_per_episode",
                    "event_share_", "los_pair_steps_per_episode", "source_share_",
                    "in_lane_share_", "speed_ratio_", "return_fly", "return_continuation",
                    "return_land0")


def _is_metric(col: str) -> bool:
    return col.startswith(_METRIC_PREFIXES) and not col.endswith("_sum")


def _scenario_index(cfg: Config, n: int, s: float, k: int) -> int:
    grid = [(int(nn), float(ss)) for nn in cfg.evaluate.densities
            for ss in cfg.evaluate.separations_m]
    return grid.index((n, s)) if (n, s) in grid else 10_000 + k


def audit_world(cfg: Config, policies: Sequence[str] = ("maintain", "geometric"),
                densities: Sequence[int] | None = None,
                separations_m: Sequence[float] | None = None, episodes: int | None = None,
                seed: int | None = None, *, world: str | None = None,
                times_s: Sequence[float] = _DEFAULT_TIMES, speed_time_s: float = 50.0
                ) -> AuditResult:
    """Audit the world of ``cfg`` under fixed ``policies`` (names for
    :func:`aamrepro.evaluation.factory.make_policy`) over densities x separations (default
    :func:`default_subgrid`), ``episodes`` per scenario, T = ``cfg.env.horizon``, seeds from
    ``seed`` (default ``cfg.evaluate.seed``) as the test grid's (model §13, §18; issue 10).

    ``world`` labels the tables (default :func:`world_name`). Every policy meets the same
    initial traffic in a scenario (common random numbers for the reset).
    """
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.evaluation.grid import scenario_rngs
    from aamrepro.sim.core import Simulator

    d_def, s_def, e_def = default_subgrid(cfg)
    densities = tuple(int(x) for x in (densities if densities is not None else d_def))
    separations = tuple(float(x) for x in (separations_m if separations_m is not None
                                           else s_def))
    episodes = int(episodes if episodes is not None else e_def)
    seed = int(seed if seed is not None else cfg.evaluate.seed)
    world = world if world is not None else world_name(cfg)
    sim = Simulator(cfg.env)
    rows, airs, evs = [], [], []
    for pname in policies:
        policy = make_policy(pname, cfg.env)
        k = 0
        for n in densities:
            for s in separations:
                idx = _scenario_index(cfg, n, s, k)
                k += 1
                row, air, ev = audit_scenario(
                    sim, policy, n, s, episodes, scenario_rngs(seed, idx), times_s=times_s,
                    speed_time_s=speed_time_s, duration_edges=cfg.analysis.duration_bins)
                head = {"world": world, "policy": pname}
                rows.append({**head, **row})
                for df, acc in ((air, airs), (ev, evs)):
                    df.insert(0, "policy", pname)
                    df.insert(0, "world", world)
                    acc.append(df)
    counts = pd.DataFrame(rows)
    metrics = audit_metrics(counts)
    scen = counts.merge(metrics.drop(columns=["episodes", "aircraft"]), on=list(AUDIT_KEYS))
    dt = cfg.env.dynamics.dt_s
    horizon = cfg.env.horizon
    times = tuple(float(t) for t in times_s if 0 < round(t / dt) <= horizon)
    return AuditResult(
        scenarios=scen, aircraft=pd.concat(airs, ignore_index=True),
        events=pd.concat(evs, ignore_index=True), times_s=times,
        speed_time_s=float(min(max(round(speed_time_s / dt), 1), horizon) * dt),
        bin_labels=tuple(analysis.duration_bin_labels(cfg.analysis.duration_bins)))


def concat_results(results: Sequence[AuditResult]) -> AuditResult:
    """The audits ``results`` (e.g. of several worlds) as one :class:`AuditResult`."""
    first = results[0]
    return AuditResult(
        scenarios=pd.concat([r.scenarios for r in results], ignore_index=True),
        aircraft=pd.concat([r.aircraft for r in results], ignore_index=True),
        events=pd.concat([r.events for r in results], ignore_index=True),
        times_s=first.times_s, speed_time_s=first.speed_time_s, bin_labels=first.bin_labels)


def audit_summary(result: AuditResult) -> pd.DataFrame:
    """One row per (world, policy): the pooled metrics of :func:`audit_metrics` (the headline
    numbers of model §18 / issue 10: start-in-LOS share, LOS agent-step share, LOS events per
    episode and their duration shares, LOS sources, in-lane shares, speed / V0, returns)."""
    return result.pooled


def compare_worlds(worlds: Sequence[str] = ("v2", "literal"), base: Config | None = None,
                   surveillance: str = "paper", **kwargs: Any) -> AuditResult:
    """:func:`audit_world` of each world ``world_config(name, surveillance, base)`` (model §18:
    the world's three readings laid over ``base``), concatenated; ``kwargs`` go to
    :func:`audit_world`."""
    results = [audit_world(world_config(name, surveillance, base), world=name, **kwargs)
               for name in worlds]
    return concat_results(results)


#: The headline columns of :func:`audit_summary` (issue 10 item 3), for the metrics file.
HEADLINE: tuple[str, ...] = ("start_los_share", "los_agent_step_share", "los_events_per_episode",
                             "in_flight_los_events_per_episode",
                             "in_lane_share_t50", "speed_ratio_uav_t50", "speed_ratio_evtol_t50",
                             "return_fly", "return_continuation", "return_land0")


def headline_metrics(summary: pd.DataFrame) -> dict[str, dict[str, dict[str, float]]]:
    """``{world: {policy: {metric: value}}}`` of the :data:`HEADLINE` columns (and the LOS
    source shares) of an :func:`audit_summary` table, for a DVC metrics file."""
    cols = [c for c in summary.columns if c in HEADLINE or c.startswith("source_share_")]
    out: dict[str, dict[str, dict[str, float]]] = {}
    for _, row in summary.iterrows():
        out.setdefault(str(row["world"]), {})[str(row["policy"])] = {
            c: float(row[c]) for c in cols}
    return out


def write_audit(result: AuditResult, data_dir: str | Path) -> list[Path]:
    """Write the audit tables as CSV, atomically, to ``data_dir``: ``audit_summary.csv``
    (:func:`audit_summary`), ``audit_scenarios.csv``, ``audit_aircraft.csv``,
    ``audit_events.csv``. Returns the paths."""
    from aamrepro.files import atomic_write

    root = Path(data_dir)
    tables = {"audit_summary": audit_summary(result), "audit_scenarios": result.scenarios,
              "audit_aircraft": result.aircraft, "audit_events": result.events}
    paths = []
    for name, df in tables.items():
        target = root / f"{name}.csv"
        atomic_write(target, lambda tmp, df=df: df.to_csv(tmp, index=False, float_format="%.6g"))
        paths.append(target)
    return paths
