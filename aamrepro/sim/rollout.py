"""The one episode loop: a simulator stepped under a policy, and the metric families over it.

Evaluation (:func:`aamrepro.evaluation.scenario.run_scenario`), the world audit
(:func:`aamrepro.evaluation.audit.audit_scenario`) and training's per-episode log
(:mod:`aamrepro.learn.train`) all fly their episodes through :func:`rollout`, which returns the
per-step arrays of a :class:`Rollout`; each metric family is one small function over those
arrays (the functions below). An LOS / collision *event* has one definition everywhere: a
maximal run of consecutive steps in which an unordered pair is flagged
(:func:`aamrepro.sim.safety.pair_events`, model §9 [A]); :func:`pair_event_counts` counts them.

Random draws, in the order every caller had before this module existed (so every output is
unchanged): per step ``act`` (the policy's own stream), ``sim.step`` then ``sim.observe`` (the
simulator stream); the observation after the last step of the horizon is drawn only with
``observe_last`` (it is the last draw of the stream, so skipping it changes nothing else).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from aamrepro.sim import safety
from aamrepro.sim.actions import (
    ACTION_CLASS,
    CLASS_NAMES,
    COUNT_GROUPS,
    SPEED_DECREASE_ACTIONS,
    SPEED_INCREASE_ACTIONS,
)
from aamrepro.sim.core import (
    ACTIVE,
    COLLIDED,
    CONTROLLED_LANDED,
    EMERGENCY_LANDED,
    ENERGY_DEPLETED,
    INVALID_EXIT,
    VALID_EXIT,
)

__all__ = [
    "Rollout",
    "rollout",
    "pair_event_counts",
    "agent_run_counts",
    "action_counts",
    "sequential_sum",
    "stepwise_sum",
    "initial_los_pairs",
    "events_at_start",
    "same_type_pairs",
    "speed_direction_counts",
    "speed_over_v0_sum",
    "outcome_counts",
    "los_before",
    "los_class_counts",
    "ACTION_COUNT_COLUMNS",
    "SPEED_DIRECTION_COLUMNS",
    "OUTCOME_COLUMNS",
    "LOS_CLASS_COLUMNS",
]

#: The per-agent action-count columns of the evaluation tables, one per group of
#: :data:`aamrepro.sim.actions.COUNT_GROUPS` (``n_<group>``), in group order.
ACTION_COUNT_COLUMNS: tuple[str, ...] = tuple(f"n_{g}" for g, _ in COUNT_GROUPS)
#: The speed actions split by direction (issue 19 item 3): columns of
#: :func:`speed_direction_counts`, decreases then increases.
SPEED_DIRECTION_COLUMNS: tuple[str, str] = ("n_speed_decrease", "n_speed_increase")
#: The per-aircraft outcomes (D89): each present aircraft ends the rollout in
#: exactly one of them (its final status, :data:`aamrepro.sim.core.STATUS_NAMES`), so their
#: counts sum to the present aircraft; columns of :func:`outcome_counts`, in status order.
OUTCOME_COLUMNS: tuple[str, ...] = ("valid_exits", "invalid_exits", "landed_emergency",
                                    "landed_controlled", "collided", "energy_depleted",
                                    "flying_at_horizon")
#: Agent-steps per action class chosen in LOS (D91, the secondary reading of C6
#: over the whole grid): ``n_los_<class>`` per class of
#: :data:`aamrepro.sim.actions.CLASS_NAMES`, columns of :func:`los_class_counts`.
LOS_CLASS_COLUMNS: tuple[str, ...] = tuple(f"n_los_{c}" for c in CLASS_NAMES)

#: ``act(obs, state) -> actions (B, N)``: the policy of a rollout (``obs`` a
#: :class:`~aamrepro.sim.sensing.Observation`, ``state`` the :class:`~aamrepro.sim.core.SimState`
#: the actions are chosen in).
ActFn = Callable[[Any, Any], np.ndarray]
#: ``on_step(t, state, obs, actions, new_state, result, next_obs)``: called after each step (and
#: after the next observation, ``None`` when it is not drawn); training writes its replay
#: buffers and takes its gradient steps here, the audit takes its lane snapshots.
OnStep = Callable[[int, Any, Any, np.ndarray, Any, Any, Any], None]


@dataclass
class Rollout:
    """Per-step arrays of one batch of B episodes of N slots, cut at ``t_end`` steps.

    Axis 0 is the step t (0 .. t_end - 1). Agent arrays are ``(t_end, B, N)``; pair arrays
    ``(t_end, B, P)`` over the unordered pairs ``(iu[p], ju[p])``, i < j. A step's outcome
    (``reward``, ``los_count``, pair flags, ``in_lane``, ...) is that of the true positions
    after the step (model §4 (7)); ``los_observed`` is the observation the step's action was
    chosen on showing a neighbour closer than its threshold (observed risk > 0, model §9, §18).
    With ``record``: the true state at the start of each step (``pos``, ``vel``, ``energy``),
    the observed ``risk`` then and one step later (``risk_next``, NaN once the agent has
    left), the ``alignment`` and ``status`` after the step, and ``los_before`` (the agent was
    in LOS when it chose its action: the previous step's L_i > 0, at t = 0 on the reset
    positions).
    """

    initial: Any
    final: Any
    t_end: int
    iu: np.ndarray
    ju: np.ndarray
    acted: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    los_count: np.ndarray
    los_observed: np.ndarray
    in_lane: np.ndarray
    out_of_corridor: np.ndarray
    los_pair: np.ndarray
    collision_pair: np.ndarray
    distance: np.ndarray | None
    record: dict[str, np.ndarray] | None = None
    speed: np.ndarray | None = None
    #: (B, P) bool, the pair was in LOS on the reset positions in the simulator's LOS volume
    #: (``Simulator.los_matrices``, D86); None for a Rollout built by hand
    initial_los: np.ndarray | None = None


def _initial_los(sim: Any, state: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(los_dir, los_pair)`` on the reset positions among the active aircraft: through the
    simulator's own LOS definition where it has one (its volume, D86), else the sphere."""
    if hasattr(sim, "los_matrices"):
        los_dir, los_pair, _ = sim.los_matrices(state)
    else:
        los_dir, los_pair, _ = safety.los_matrices(state.dist, state.dmin, state.active,
                                                   sim.cfg.safety.d_col_m)
    return los_dir, los_pair


def rollout(sim: Any, state: Any, act: ActFn, rng: np.random.Generator, *,
            obs: Any = None, record: bool = False, pair_distance: bool = True,
            observe_last: bool = False, on_step: OnStep | None = None,
            lap: Callable[[str], None] | None = None) -> Rollout:
    """Fly the batch ``state`` (a fresh :meth:`Simulator.reset`) for up to T = horizon steps.

    ``act`` chooses the actions; ``rng`` is the simulator stream (observe, step). ``obs``: the
    observation of ``state`` when the caller has drawn it already (the audit draws a
    counterfactual step from a copy of the stream first), else it is drawn here. The loop
    stops early once no aircraft is active. ``pair_distance`` keeps the pair distances (for
    each event's minimum distance); ``observe_last`` draws the observation after the last step
    (training needs it as S', ``record`` as ``risk_next``). ``lap(name)`` is called after the
    ``act``, ``env_step`` and ``observe`` phases (training's phase timer).
    """
    b, n = state.shape
    horizon = int(sim.cfg.horizon)
    iu, ju = np.triu_indices(n, k=1)
    shp = (horizon, b, n)
    acted = np.zeros(shp, dtype=bool)
    action = np.zeros(shp, dtype=np.int8)
    reward = np.zeros(shp)
    los_count = np.zeros(shp, dtype=np.int16)
    los_obs = np.zeros(shp, dtype=bool)
    in_lane = np.zeros(shp, dtype=bool)
    ooc = np.zeros(shp, dtype=bool)
    speed = np.zeros(shp)
    los_pair = np.zeros((horizon, b, iu.size), dtype=bool)
    col_pair = np.zeros((horizon, b, iu.size), dtype=bool)
    dist = np.zeros((horizon, b, iu.size)) if pair_distance else None
    rec: dict[str, np.ndarray] | None = None
    if record:
        rec = {"pos": np.zeros((horizon, b, n, 3)), "vel": np.zeros((horizon, b, n, 3)),
               "energy": np.zeros(shp), "risk": np.zeros(shp),
               "risk_next": np.full(shp, np.nan), "alignment": np.zeros(shp),
               "status": np.zeros(shp, dtype=np.int8), "los_before": np.zeros(shp, dtype=bool)}
    los_dir0, los_pair0 = _initial_los(sim, state)
    if record:
        los_prev = los_dir0.any(-1)
    initial = state
    if obs is None:
        obs = sim.observe(state, rng)
        if lap is not None:
            lap("observe")
    t_end = horizon
    for t in range(horizon):
        if not state.active.any():  # every aircraft has left: the episode batch is over
            t_end = t
            break
        a = np.asarray(act(obs, state))
        if lap is not None:
            lap("act")
        new, res = sim.step(state, a, rng)
        if lap is not None:
            lap("env_step")
        los_obs[t] = obs.risk > 0
        acted[t] = res.acted
        action[t] = np.where(res.acted, a, 0)
        reward[t] = res.reward
        los_count[t] = res.los_count
        in_lane[t] = res.in_lane
        ooc[t] = res.out_of_corridor
        speed[t] = np.where(res.acted, np.linalg.norm(new.vel, axis=-1), 0.0)
        los_pair[t] = res.los_pair[:, iu, ju]
        col_pair[t] = res.collision_pair[:, iu, ju]
        if dist is not None:
            dist[t] = res.distance[:, iu, ju]
        if rec is not None:
            rec["pos"][t], rec["vel"][t], rec["energy"][t] = state.pos, state.vel, state.energy
            rec["risk"][t] = obs.risk
            rec["alignment"][t] = res.alignment
            rec["status"][t] = res.status
            rec["los_before"][t] = los_prev
            los_prev = res.los_count > 0
        next_obs = None
        if t < horizon - 1 or observe_last or record:
            next_obs = sim.observe(new, rng)
            if lap is not None:
                lap("observe")
            if rec is not None:
                rec["risk_next"][t] = np.where(new.active, next_obs.risk, np.nan)
        if on_step is not None:
            on_step(t, state, obs, a, new, res, next_obs)
        state, obs = new, next_obs
    sl = slice(0, t_end)
    return Rollout(
        initial=initial, final=state, t_end=t_end, iu=iu, ju=ju, acted=acted[sl],
        action=action[sl], reward=reward[sl], los_count=los_count[sl], los_observed=los_obs[sl],
        in_lane=in_lane[sl], out_of_corridor=ooc[sl], los_pair=los_pair[sl],
        collision_pair=col_pair[sl], distance=None if dist is None else dist[sl],
        record=None if rec is None else {k: v[sl] for k, v in rec.items()},
        speed=speed[sl], initial_los=los_pair0[:, iu, ju])


# --------------------------------------------------------------------------------------------
# Metric families: each a small function over the arrays of a Rollout
# --------------------------------------------------------------------------------------------
def pair_event_counts(flags: np.ndarray, episodes: int) -> np.ndarray:
    """Pair events (:func:`aamrepro.sim.safety.pair_events`) per episode of pair flags
    ``(T, B, P)`` (``Rollout.los_pair`` or ``collision_pair``): the one LOS-event definition."""
    return np.bincount(safety.pair_events(flags)["b"], minlength=episodes).astype(np.int64)


def agent_run_counts(flags: np.ndarray) -> np.ndarray:
    """Number of maximal True runs along axis 0 of per-agent flags ``(T, B, N)``, per (B, N)
    (out-of-track / out-of-corridor / per-agent LOS events)."""
    t, b, n = flags.shape
    (bi, ni), _, _, _ = safety.runs(flags)
    return np.bincount(bi * n + ni, minlength=b * n).reshape(b, n)


def action_counts(roll: Rollout) -> dict[str, np.ndarray]:
    """Agent-steps per action-count group (:data:`ACTION_COUNT_COLUMNS`), per (B, N): the groups
    of :data:`aamrepro.sim.actions.COUNT_GROUPS` (model §8)."""
    return {col: (roll.acted & np.isin(roll.action, members)).sum(0)
            for col, (_, members) in zip(ACTION_COUNT_COLUMNS, COUNT_GROUPS)}


def sequential_sum(values: np.ndarray) -> np.ndarray:
    """Sum over the steps (axis 0) in step order, starting from 0.0: the order a loop that
    accumulates each step's value has, so sums written before this module existed (the audit's
    returns, training's log) are reproduced bit for bit."""
    acc = np.zeros(values.shape[1:])
    for row in values:
        acc += row
    return acc


def stepwise_sum(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Sum per episode of ``values`` ``(T, B, N)`` where ``mask``: over the agents of each step,
    then over the steps in order (training's per-type episode reward)."""
    return sequential_sum(np.where(mask, values, 0.0).sum(axis=2))


def initial_los_pairs(roll: Rollout, d_col_m: float) -> np.ndarray:
    """``(B, P)`` bool: pair ``(iu[p], ju[p])`` was in LOS on the reset positions, before any
    action (the symmetric "either side's threshold" flag of the events, model §9 [A]).

    Such an LOS is present at t = 0 whatever the policy does (issue 19 item 6): the traffic
    model placed the pair inside the threshold. The rollout's own flags (its simulator's LOS
    volume, D86) where it holds them; else the sphere on ``d_col_m``."""
    if roll.initial_los is not None:
        return roll.initial_los
    st = roll.initial
    _, pair, _ = safety.los_matrices(st.dist, st.dmin, st.active, d_col_m)
    return pair[:, roll.iu, roll.ju]


def events_at_start(events: dict[str, np.ndarray], initial_pairs: np.ndarray) -> np.ndarray:
    """Per pair event of :func:`aamrepro.sim.safety.pair_events` (its ``b``, ``p``, ``start``),
    True if it was present at the start: it opens at the first step (``start == 0``) and its
    pair was in LOS on the reset positions (:func:`initial_los_pairs`). Every other event arose
    in flight (a pair that leaves LOS and re-enters opens a second event, which arose in
    flight)."""
    return (events["start"] == 0) & initial_pairs[events["b"], events["p"]]


def same_type_pairs(kind: np.ndarray, iu: np.ndarray, ju: np.ndarray) -> np.ndarray:
    """``(B, P)`` bool: the pair is of one type (UAV-UAV or eVTOL-eVTOL); False: a mixed
    UAV-eVTOL pair (issue 19 item 6: in world v2 nearly every LOS is a mixed pair across the
    layer gap)."""
    return kind[:, iu] == kind[:, ju]


def speed_direction_counts(roll: Rollout) -> dict[str, np.ndarray]:
    """Agent-steps per (B, N) that chose a speed decrease / a speed increase
    (:data:`SPEED_DIRECTION_COLUMNS`; the ``n_speed`` group split by sign, issue 19 item 3)."""
    return {col: (roll.acted & np.isin(roll.action, members)).sum(0)
            for col, members in zip(SPEED_DIRECTION_COLUMNS,
                                    (SPEED_DECREASE_ACTIONS, SPEED_INCREASE_ACTIONS))}


def speed_over_v0_sum(roll: Rollout, v0: np.ndarray) -> np.ndarray:
    """Sum over the acted steps of the realised speed after the step over the slot's nominal
    speed V0 (P eq:nominal_speed), per (B, N); ``v0`` ``(B, N)`` m/s. Divided by the acted
    agent-steps it is the mean speed / V0 (1 = the nominal speed; the speed floor is
    ``speed_min_factor``)."""
    if roll.speed is None:
        raise ValueError("the rollout holds no speeds (Rollout.speed is None)")
    ratio = roll.speed / np.where(v0 > 0, v0, np.nan)[None]
    return np.where(roll.acted, ratio, 0.0).sum(0)


def outcome_counts(final_status: np.ndarray, present: np.ndarray) -> dict[str, np.ndarray]:
    """``(B, N)`` bool per outcome of :data:`OUTCOME_COLUMNS`: the aircraft is present and its
    final status (``Rollout.final.status``, model §9 terminations) is that outcome; an aircraft
    still ``active`` when the rollout ends flies at the horizon. Exactly one is True for every
    present aircraft (the statuses are exclusive), none for an absent slot."""
    codes = (VALID_EXIT, INVALID_EXIT, EMERGENCY_LANDED, CONTROLLED_LANDED, COLLIDED,
             ENERGY_DEPLETED, ACTIVE)
    return {col: (final_status == code) & present for col, code in zip(OUTCOME_COLUMNS, codes)}


def los_before(roll: Rollout, d_col_m: float) -> np.ndarray:
    """``(t_end, B, N)`` bool: the agent was in LOS when it chose step t's action (the previous
    step's L_i > 0; at t = 0 on the reset positions): the ``los`` column of the step records,
    computed without them."""
    st = roll.initial
    los0 = safety.los_matrices(st.dist, st.dmin, st.active, d_col_m)[0].any(-1)
    return np.concatenate([los0[None], roll.los_count[:-1] > 0], axis=0)[:roll.t_end]


def los_class_counts(roll: Rollout, d_col_m: float) -> dict[str, np.ndarray]:
    """Agent-steps per (B, N) whose action, chosen in LOS (:func:`los_before`), is of each class
    (:data:`LOS_CLASS_COLUMNS`): the LOS state of model §14's action shares (C6) on every
    scenario, not only the recorded Pareto runs."""
    in_los = roll.acted & los_before(roll, d_col_m)
    cls = ACTION_CLASS[roll.action]
    return {col: (in_los & (cls == k)).sum(0) for k, col in enumerate(LOS_CLASS_COLUMNS)}
