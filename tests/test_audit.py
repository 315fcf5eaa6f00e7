"""The world audit (issue 10 item 3; model §2, §4-5, §9, §18): behaviour on hand-made states and
on the two worlds."""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.config import Config, world_config
from aamrepro.evaluation import audit
from aamrepro.sim import safety
from aamrepro.sim.core import EVTOL, UAV, SimState, Simulator
from aamrepro.sim.corridor import Corridor

LITERAL_CORRIDOR = Corridor.from_local(lane_gap=0.0)  # adjacent lanes, centrelines 50 m apart


def hand_state(corridor: Corridor, kind: list[int], lane: list[int], lwh: list[list[float]],
               dmin: float) -> SimState:
    """One episode of aircraft placed at lane coordinates ``lwh`` of their own lanes, flying
    along their lane direction at V0 = 7 m/s."""
    k = np.array([kind], dtype=np.int8)
    ln = np.array([lane], dtype=np.int8)
    n = k.shape[1]
    pos = corridor.from_lane_coords(np.array([lwh], dtype=float), k.astype(int), ln.astype(int))
    vel = corridor.d[k.astype(int), ln.astype(int)] * 7.0
    return SimState(pos=pos, vel=vel, energy=np.full((1, n), 1.0e6), kind=k, lane=ln,
                    status=np.zeros((1, n), np.int8), dmin=np.full((1, n), float(dmin)),
                    dist=safety.pairwise_distance(pos))


# ------------------------------------------------------------------------------------------
# start in LOS, on hand-made states (model §9)
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gap_m, expected", [(100.0, True), (400.0, False)])
def test_start_los_is_the_pair_threshold_on_true_distances(gap_m: float, expected: bool) -> None:
    st = hand_state(LITERAL_CORRIDOR, [UAV, UAV], [0, 0], [[500.0, 0, 0], [500.0 + gap_m, 0, 0]],
                    dmin=250.0)
    flags = audit.start_los(st)
    assert flags.tolist() == [[expected, expected]]
    assert flags.mean() == (1.0 if expected else 0.0)


def test_start_los_ignores_padding() -> None:
    st = hand_state(LITERAL_CORRIDOR, [UAV, UAV], [0, 0], [[500.0, 0, 0], [520.0, 0, 0]], 250.0)
    st = st.replace(status=np.array([[0, 7]], dtype=np.int8))  # slot 1 is padding (ABSENT)
    assert audit.start_los(st).tolist() == [[False, False]]


# ------------------------------------------------------------------------------------------
# LOS sources (same lane / adjacent same direction / opposite direction / across layers)
# ------------------------------------------------------------------------------------------
def test_los_sources_on_a_hand_made_state() -> None:
    # A, B: UAV cruise-A 100 m apart (same lane); C: UAV passing-A beside A (adjacent, same
    # direction); D: UAV passing-B (opposite direction; l from its own start, 1500 = axis 500);
    # E: eVTOL cruise-A 300 m above A (across layers). With s = 350 m every pair is in LOS.
    st = hand_state(LITERAL_CORRIDOR, [UAV, UAV, UAV, UAV, EVTOL], [0, 0, 1, 2, 0],
                    [[500, 0, 0], [600, 0, 0], [500, 0, 0], [1500, 0, 0], [500, 0, 0]], 350.0)
    codes = audit.pair_sources(st.kind, st.lane)[0]
    names = np.asarray(audit.SOURCES)
    assert names[codes[0, 1]] == "same_lane"
    assert names[codes[0, 2]] == "adjacent_same_direction"
    assert names[codes[2, 3]] == "opposite_direction"
    assert names[codes[0, 3]] == "opposite_direction"
    assert all(names[codes[i, 4]] == "across_layers" for i in range(4))
    assert np.array_equal(codes, codes.T)
    _, los_pair, _ = safety.los_matrices(st.dist, st.dmin, st.present, 10.0)
    assert los_pair[0][np.triu_indices(5, 1)].all()
    counts = audit.los_source_counts(los_pair, st.kind, st.lane)
    assert counts.to_dict() == {"same_lane": 1, "adjacent_same_direction": 2,
                                "opposite_direction": 3, "across_layers": 4}
    # over steps: a (T, B, N, N) stack counts pair-steps
    stacked = np.stack([los_pair, los_pair, np.zeros_like(los_pair)])
    assert audit.los_source_counts(stacked, st.kind, st.lane).sum() == 20


# ------------------------------------------------------------------------------------------
# The audit on small configs
# ------------------------------------------------------------------------------------------
def _noise_free(world: str) -> Config:
    cfg = world_config(world, "ideal")
    pn = cfg.env.process_noise.replace(sigma_wind_mps=0.0, sigma_actuator=0.0,
                                       sigma_model_mps=0.0)
    return cfg.replace(env=cfg.env.replace(process_noise=pn))


@pytest.mark.parametrize("world", ["v2", "literal"])
def test_in_lane_share_is_one_without_noise_under_maintain(world: str) -> None:
    res = audit.audit_world(_noise_free(world), policies=("maintain",), densities=(8,),
                            separations_m=(150.0,), episodes=2)
    row = audit.audit_summary(res).iloc[0]
    for t in ("t10", "t25", "t50"):
        assert row[f"in_lane_share_{t}"] == 1.0
    assert res.times_s == (10.0, 25.0, 50.0)
    # every aircraft counted at t = 10 (nobody has left yet)
    assert res.scenarios["in_lane_n_t10"].iloc[0] == 16


def test_landing_at_step_zero_earns_the_step_zero_reward() -> None:
    res = audit.audit_world(world_config("v2"), policies=("maintain",), densities=(12,),
                            separations_m=(350.0,), episodes=2)
    air = res.aircraft
    # landing leaves the velocity of its step unchanged and uses the same draws: the landing
    # step's reward equals maintain's step-0 reward; the return forgone is the continuation
    np.testing.assert_allclose(air["return_land0"], air["return_step0"])
    row = audit.audit_summary(res).iloc[0]
    assert row["return_continuation"] == pytest.approx(row["return_fly"] - row["return_land0"])


def test_summary_has_one_row_per_world_and_policy() -> None:
    res = audit.compare_worlds(("v2", "literal"), policies=("maintain", "geometric"),
                               densities=(4,), separations_m=(150.0, 350.0), episodes=2)
    summ = audit.audit_summary(res)
    assert list(zip(summ["world"], summ["policy"])) == [
        ("v2", "maintain"), ("v2", "geometric"), ("literal", "maintain"),
        ("literal", "geometric")]
    assert (summ["episodes"] == 4).all()
    shares = summ[[f"source_share_{s}" for s in audit.SOURCES]].sum(axis=1)
    assert np.allclose(shares[summ.index[summ["world"] == "literal"]], 1.0)
    assert audit.world_name(world_config("literal")) == "literal"
    assert audit.world_name(Config()) == "v2"
    # the most specific world wins: inflight holds every value of v2
    assert audit.world_name(world_config("inflight")) == "inflight"


def test_world_audit_figure() -> None:
    from aamrepro.presentation import plots

    res = audit.compare_worlds(("v2", "literal"), policies=("maintain",), densities=(4,),
                               separations_m=(350.0,), episodes=1)
    fig = plots.world_audit(audit.audit_summary(res), res.scenarios)
    assert len(fig.axes) == 6


# ------------------------------------------------------------------------------------------
# The two worlds (model §18, issue 10 "Must be shown")
# ------------------------------------------------------------------------------------------
def test_literal_world_most_aircraft_start_in_los() -> None:
    res = audit.audit_world(world_config("literal"), policies=("maintain",))
    row = audit.audit_summary(res).iloc[0]
    assert row["start_los_share"] > 0.9
    assert row["in_lane_share_t50"] < 0.5  # the old behaviour: most leave their lane


def test_v2_no_aircraft_starts_within_350m_of_another_lane_of_its_layer() -> None:
    cfg = world_config("v2")
    sim = Simulator(cfg.env)
    st = sim.reset(np.random.default_rng(3), np.full(20, 12), np.full(20, 12), 150.0)
    same_layer = st.kind[:, :, None] == st.kind[:, None, :]
    other_lane = st.lane[:, :, None] != st.lane[:, None, :]
    both = st.present[:, :, None] & st.present[:, None, :]
    d = st.dist[same_layer & other_lane & both]
    assert d.size and d.min() > 350.0


def test_v2_maintain_keeps_lanes_and_has_no_cross_lane_los() -> None:
    # needs the commanded-velocity reading (model §4-5): with the state reading the wind
    # integrates into a random walk out of the lanes
    res = audit.audit_world(world_config("v2"), policies=("maintain",))
    row = audit.audit_summary(res).iloc[0]
    assert row["in_lane_share_t50"] >= 0.95
    assert row["source_share_adjacent_same_direction"] == 0.0
    assert row["source_share_opposite_direction"] == 0.0
    assert row["speed_ratio_evtol_t50"] > 0.95 and row["speed_ratio_uav_t50"] > 0.95


def test_audited_worlds_are_the_studys_literal_and_inflight() -> None:
    """Notebook 00 audits the study's own world (named, or by the study where it is no named
    world) and literal and inflight beside it; a literal study is audited once."""
    from aamrepro.config import Config, world_config

    v2 = world_config("v2")
    assert list(audit.audited_worlds(v2, "primary")) == ["v2", "literal", "inflight"]
    assert audit.audited_worlds(v2, "primary")["literal"] == world_config("literal", base=v2)
    assert audit.audited_worlds(v2, "primary")["inflight"] == world_config("inflight", base=v2)
    assert list(audit.audited_worlds(world_config("literal"), "x")) == ["literal", "inflight"]
    assert list(audit.audited_worlds(world_config("inflight"), "x")) == ["inflight", "literal"]
    custom = Config.from_dict({"env": {"corridor": {"lane_gap_m": 123.0}}}, base=v2)
    worlds = audit.audited_worlds(custom, "spacing_123")
    assert list(worlds) == ["spacing_123", "literal", "inflight"]
    assert worlds["spacing_123"] == custom
