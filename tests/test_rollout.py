"""The one episode loop (aamrepro.sim.rollout) and its metric families."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from aamrepro.config import EnvConfig
from aamrepro.sim.actions import ACTION_CLASS, CLASS_NAMES, COUNT_GROUPS, N_ACTIONS
from aamrepro.sim.core import Simulator
from aamrepro.sim.rollout import (
    ACTION_COUNT_COLUMNS,
    action_counts,
    agent_run_counts,
    pair_event_counts,
    rollout,
    sequential_sum,
    stepwise_sum,
)


def _random_act(rng: np.random.Generator):
    def act(obs, state):
        return rng.integers(0, N_ACTIONS, size=state.shape)
    return act


def _fly(seed: int = 3, b: int = 3, n_evtol: int = 3, n_uav: int = 4, **kw):
    sim = Simulator(EnvConfig())
    rng = np.random.default_rng(seed)
    state = sim.reset(rng, np.full(b, n_evtol), np.full(b, n_uav), 150.0)
    return sim, rollout(sim, state, _random_act(np.random.default_rng(seed + 1)), rng, **kw)


def test_count_groups_partition_the_actions_by_class():
    members = [a for _, m in COUNT_GROUPS for a in m]
    assert sorted(members) == list(range(N_ACTIONS))
    for name, m in COUNT_GROUPS:  # each group lies inside one class
        classes = {CLASS_NAMES[ACTION_CLASS[a]] for a in m}
        assert len(classes) == 1
        assert name in classes or classes == {"landing"}
    assert ACTION_COUNT_COLUMNS[0] == "n_maintain"
    assert "n_controlled_landing" in ACTION_COUNT_COLUMNS


def test_rollout_shapes_and_counts():
    sim, roll = _fly()
    b, n = roll.initial.shape
    p = n * (n - 1) // 2
    assert roll.acted.shape == (roll.t_end, b, n) and roll.los_pair.shape == (roll.t_end, b, p)
    assert roll.distance is not None and roll.distance.shape == roll.los_pair.shape
    counts = action_counts(roll)
    assert set(counts) == set(ACTION_COUNT_COLUMNS)
    assert np.array_equal(sum(counts.values()), roll.acted.sum(0))  # every acted step once
    assert not roll.reward[~roll.acted].any()  # a slot that did not fly earns nothing


def test_observe_last_and_record_change_no_other_array():
    _, plain = _fly()
    _, full = _fly(observe_last=True, record=True)
    for name in ("acted", "action", "reward", "los_count", "los_pair", "collision_pair",
                 "distance", "in_lane", "out_of_corridor", "los_observed"):
        assert np.array_equal(getattr(plain, name), getattr(full, name)), name
    assert plain.record is None and full.record is not None
    assert full.record["pos"].shape == full.acted.shape + (3,)


def test_on_step_sees_every_step_in_order():
    seen: list[int] = []
    _, roll = _fly(on_step=lambda t, *rest: seen.append(t))
    assert seen == list(range(roll.t_end))


@settings(max_examples=60, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 12), st.integers(1, 3), st.integers(1, 5))))
def test_pair_events_equal_rising_edges(flags):
    """One LOS-event definition: maximal runs == steps that start a run (rising edges)."""
    prev = np.concatenate([np.zeros_like(flags[:1]), flags[:-1]])
    edges = (flags & ~prev).sum(axis=(0, 2))
    assert np.array_equal(pair_event_counts(flags, flags.shape[1]), edges)
    assert np.array_equal(agent_run_counts(flags), (flags & ~prev).sum(0))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 9), st.integers(1, 3), st.integers(1, 4)),
              elements=st.floats(-1e3, 1e3)))
def test_sums_accumulate_in_step_order(values):
    mask = values > 0
    acc = np.zeros(values.shape[1])
    acc_agent = np.zeros(values.shape[1:])
    for t in range(values.shape[0]):
        acc += np.where(mask[t], values[t], 0.0).sum(axis=1)
        acc_agent += values[t]
    assert np.array_equal(stepwise_sum(values, mask), acc)
    assert np.array_equal(sequential_sum(values), acc_agent)


def test_rollout_stops_when_everyone_has_left():
    sim = Simulator(EnvConfig())
    rng = np.random.default_rng(0)
    state = sim.reset(rng, np.full(2, 1), np.full(2, 1), 150.0)
    roll = rollout(sim, state, lambda obs, s: np.full(s.shape, 5), rng)  # controlled landing
    assert roll.t_end == 1 and not roll.final.active.any()
    with pytest.raises(ValueError):
        pair_event_counts(np.zeros((3, 2)), 2)


# ------------------------------------------------------------------ issue 19 items 3 and 6
def test_events_at_start_need_initial_los_and_the_first_step():
    from aamrepro.sim.rollout import events_at_start

    initial = np.array([[True, False], [False, True]])  # (B=2, P=2)
    ev = {"b": np.array([0, 0, 0, 1, 1]), "p": np.array([0, 0, 1, 1, 0]),
          "start": np.array([0, 7, 0, 0, 0])}
    # pair (0, 0) in LOS at reset and open at t=0: at start; its re-opening at t=7 arose in
    # flight; pair (0, 1) opens at t=0 without initial LOS: arose in the first step
    assert events_at_start(ev, initial).tolist() == [True, False, False, True, False]


def test_initial_los_pairs_match_the_reset_distances():
    from aamrepro.sim.rollout import initial_los_pairs

    sim = Simulator(EnvConfig())
    rng = np.random.default_rng(5)
    state = sim.reset(rng, np.full(4, 4), np.full(4, 4), 350.0)
    roll = rollout(sim, state, _random_act(np.random.default_rng(6)), rng)
    init = initial_los_pairs(roll, sim.cfg.safety.d_col_m)
    st = roll.initial
    d = st.dist[:, roll.iu, roll.ju]
    thr = np.maximum(st.dmin[:, roll.iu], st.dmin[:, roll.ju])
    both = st.active[:, roll.iu] & st.active[:, roll.ju]
    assert np.array_equal(init, (d < thr) & both)
    assert init.any()  # 350 m across the 300 m layer gap: some pairs start in LOS


def test_same_type_pairs():
    from aamrepro.sim.rollout import same_type_pairs

    kind = np.array([[1, 1, 0], [0, 1, 0]])
    iu, ju = np.triu_indices(3, k=1)  # (0,1) (0,2) (1,2)
    assert same_type_pairs(kind, iu, ju).tolist() == [[True, False, False],
                                                      [False, True, False]]


def test_speed_directions_split_the_speed_group_and_speed_ratio():
    from aamrepro.sim.actions import SPEED_ACTIONS, SPEED_DECREASE_ACTIONS, SPEED_INCREASE_ACTIONS
    from aamrepro.sim.rollout import speed_direction_counts, speed_over_v0_sum

    assert sorted(SPEED_DECREASE_ACTIONS + SPEED_INCREASE_ACTIONS) == list(SPEED_ACTIONS)
    assert SPEED_DECREASE_ACTIONS == (6, 7, 8, 9)
    sim, roll = _fly()
    split = speed_direction_counts(roll)
    assert np.array_equal(split["n_speed_decrease"] + split["n_speed_increase"],
                          action_counts(roll)["n_speed"])
    assert split["n_speed_decrease"].sum() > 0 and split["n_speed_increase"].sum() > 0
    v0 = np.full(roll.initial.shape, 2.0)
    total = speed_over_v0_sum(roll, v0)
    assert np.allclose(total, np.where(roll.acted, roll.speed / 2.0, 0).sum(0))
    assert roll.speed is not None and not roll.speed[~roll.acted].any()
    mean = total.sum() / roll.acted.sum()
    assert 0 < mean < np.inf


# --------------------------------------------------------------------------------------------
# Issue 28: per-aircraft outcomes, LOS origin and actions chosen in LOS on hand-built episodes
# --------------------------------------------------------------------------------------------
def hand_built_episodes():
    """Two hand-placed episodes of four UAVs (threshold 150 m) in the default corridor (lanes
    at x = -600, -200, 200, 600 m; cruise_A and passing_A fly +y, the others -y; exit at
    y = 2000 m). Episode 0: agents 0 and 1 fly 50 m apart in one lane (a pair in LOS at reset
    that stays in LOS); agents 2 and 3 fly head-on 100 m apart laterally, 300 m apart along
    y (not in LOS at reset; they meet in flight: closing at 15 m/s, d < 150 m once the y gap
    is below 111.8 m, after about 12.6 s, for about 15 s, minimum distance about 100 m).
    Episode 1: agent 0 lands (controlled landing at t = 0), agent 1 starts 10 m before the exit
    in its lane (a valid exit), agents 2 and 3 fly 400 m apart to the horizon. Returns the
    simulator, the state and the policy (maintain, but the landing)."""
    from aamrepro.sim import safety

    sim = Simulator(EnvConfig())
    st = sim.reset(np.random.default_rng(0), np.zeros(2, int), np.full(2, 4), 150.0)
    pos = np.array([[[-600, 500, 150], [-600, 550, 150], [-200, 800, 150], [-100, 1100, 150]],
                    [[-600, 500, 150], [-600, 1990, 150], [-200, 300, 150],
                     [200, 1500, 150]]], float)
    vel = np.zeros((2, 4, 3))
    vel[..., 1] = [7.4, 7.4, 7.5, -7.5]
    lane = np.array([[0, 0, 1, 2], [0, 0, 1, 2]], np.int8)
    st = st.replace(pos=pos, vel=vel, lane=lane, dist=safety.pairwise_distance(pos),
                    vel_cmd=None if st.vel_cmd is None else vel.copy())

    def act(obs, s):
        a = np.zeros(s.shape, dtype=np.int64)
        if s.t == 0:
            a[1, 0] = 5  # controlled landing
        return a
    return sim, st, act


def test_outcomes_origin_and_los_actions_of_hand_built_episodes():
    from aamrepro.sim import safety
    from aamrepro.sim.rollout import (
        OUTCOME_COLUMNS,
        events_at_start,
        initial_los_pairs,
        los_class_counts,
        outcome_counts,
    )

    sim, st, act = hand_built_episodes()
    roll = rollout(sim, st, act, np.random.default_rng(1))
    out = outcome_counts(roll.final.status, roll.final.present)
    assert list(out) == list(OUTCOME_COLUMNS)
    got = {k: v.astype(int).tolist() for k, v in out.items()}
    assert got["landed_controlled"] == [[0, 0, 0, 0], [1, 0, 0, 0]]
    assert got["valid_exits"] == [[0, 0, 0, 0], [0, 1, 0, 0]]
    assert got["flying_at_horizon"] == [[1, 1, 1, 1], [0, 0, 1, 1]]
    for k in ("invalid_exits", "landed_emergency", "collided", "energy_depleted"):
        assert not np.any(got[k])
    assert np.array_equal(sum(v.astype(int) for v in out.values()), np.ones((2, 4), int))
    e = safety.pair_events(roll.los_pair, roll.distance, dt=1.0)
    p01, p23 = 0, 5  # pairs (0, 1) and (2, 3) of triu_indices(4, 1)
    assert e["b"].tolist() == [0, 0] and e["p"].tolist() == [p01, p23]
    assert events_at_start(e, initial_los_pairs(roll, 10.0)).tolist() == [True, False]
    assert 11 <= e["start"][1] <= 14 and 13 <= e["duration"][1] <= 18  # hand-computed
    assert 85 < e["min_distance"][1] < 115 and bool(e["open_at_end"][0])
    cls = los_class_counts(roll, 10.0)
    # every step of agents 0, 1 of episode 0 chose maintain in LOS; 2 and 3 while they met
    assert cls["n_los_maintain"][0].tolist() == [50, 50, e["duration"][1], e["duration"][1]]
    assert not cls["n_los_maintain"][1].any() and not sum(
        v for k, v in cls.items() if k != "n_los_maintain").any()


@settings(max_examples=60, deadline=None)
@given(arrays(np.int8, st.tuples(st.integers(1, 4), st.integers(1, 6)),
              elements=st.integers(0, 7)))
def test_outcome_counts_partition_the_present_aircraft(status):
    from aamrepro.sim.core import ABSENT
    from aamrepro.sim.rollout import outcome_counts

    present = status != ABSENT
    out = outcome_counts(status, present)
    total = sum(v.astype(int) for v in out.values())
    assert np.array_equal(total, present.astype(int))  # each present aircraft exactly once
