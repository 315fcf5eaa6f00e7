"""Issue 28, the simulator side: traffic that starts separated (D85), the LOS volume (D86),
the world ``inflight`` (D87) and the burst-dropout degradation axis (D88)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.config import (
    DEGRADATION_LEVELS,
    Config,
    ConfigError,
    EnvConfig,
    SurveillanceConfig,
    degradation_level,
    world_config,
)
from aamrepro.sim import safety, traffic
from aamrepro.sim.core import Simulator


def _quiet(env: EnvConfig, **safety_over: object) -> EnvConfig:
    """``env`` without process noise, with ``safety_over`` in env.safety."""
    pn = env.process_noise.replace(sigma_wind_mps=0.0, sigma_actuator=0.0, sigma_model_mps=0.0)
    return env.replace(process_noise=pn, safety=env.safety.replace(**safety_over))


# ------------------------------------------------------------------------------- volume (D86)
def _pair(dh: float, dz: float) -> np.ndarray:
    return np.array([[[0.0, 0.0, 100.0], [dh, 0.0, 100.0 + dz]]])


@pytest.mark.parametrize("dh, dz, sphere, cylinder", [
    (100.0, 200.0, True, False),   # 223.6 m < 250: in the sphere, above the 150 m band
    (240.0, 100.0, False, True),   # 260.0 m > 250: outside the sphere, inside the cylinder
    (100.0, 100.0, True, True),
    (260.0, 10.0, False, False),
])
def test_sphere_and_cylinder_on_hand_built_pairs(dh: float, dz: float, sphere: bool,
                                                 cylinder: bool) -> None:
    pos = _pair(dh, dz)
    dist = safety.pairwise_distance(pos)
    dmin = np.full((1, 2), 250.0)
    present = np.ones((1, 2), dtype=bool)
    for volume, want in (("sphere", sphere), ("cylinder", cylinder)):
        los_dir, los_pair, col = safety.los_pairs(pos, dist, dmin, present, 10.0, volume, 150.0)
        assert bool(los_pair[0, 0, 1]) is want and bool(los_dir[0, 1, 0]) is want
        assert not col.any()


@pytest.mark.parametrize("volume", ["sphere", "cylinder"])
def test_step_counts_los_in_the_configured_volume(volume: str) -> None:
    """Two aircraft moved by one step with equal velocities keep their offsets; the step's
    L_i and pair flag follow the volume (eVTOL 240 m ahead and 100 m above a UAV: LOS only
    under the cylinder; 100 m ahead and 200 m above: only under the sphere)."""
    sim = Simulator(_quiet(world_config("v2").env, volume=volume, vertical_band_m=150.0))
    st0 = sim.reset(np.random.default_rng(0), 1, 1, 250.0)
    for (dh, dz), want in (((240.0, 100.0), volume == "cylinder"),
                           ((100.0, 200.0), volume == "sphere")):
        pos = np.array([[[0.0, 500.0, 250.0], [0.0, 500.0 + dh, 250.0 - dz]]])  # eVTOL first
        vel = np.tile(np.array([0.0, 7.0, 0.0]), (1, 2, 1))
        st = st0.replace(pos=pos, vel=vel, vel_cmd=vel if st0.vel_cmd is not None else None)
        _, los_pair, _ = sim.los_matrices(st)
        assert bool(los_pair[0, 0, 1]) is want
        _, res = sim.step(st, np.zeros((1, 2), dtype=np.int64), np.random.default_rng(1))
        assert bool(res.los_pair[0, 0, 1]) is want
        assert res.los_count.tolist() == [[int(want), int(want)]]


def test_volume_is_validated() -> None:
    with pytest.raises(ConfigError, match="volume"):
        Config.from_dict({"env": {"safety": {"volume": "box"}}})
    with pytest.raises(ConfigError, match="vertical_band_m"):
        Config.from_dict({"env": {"safety": {"vertical_band_m": 0.0}}})


# ------------------------------------------------------------------- separated start (D85)
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 24),
       s=st.sampled_from([150.0, 250.0, 350.0]), volume=st.sampled_from(["sphere", "cylinder"]))
def test_separated_start_has_no_pair_within_s(seed: int, n: int, s: float, volume: str) -> None:
    env = world_config("inflight").env
    env = env.replace(safety=env.safety.replace(volume=volume))
    sim = Simulator(env)
    ne, nu = traffic.test_counts(n)
    state = sim.reset(np.random.default_rng(seed), np.full(4, ne), np.full(4, nu), s)
    _, los_pair, _ = sim.los_matrices(state)
    assert not los_pair.any()
    # every aircraft on its lane's centreline, flying along the lane, inside the lane
    cor = sim.corridor
    kind = state.kind.astype(np.intp)
    assert cor.in_lane(cor.lane_coords(state.pos, kind, state.lane)).all()
    d = cor.d[kind, state.lane.astype(np.intp)]
    speed = np.linalg.norm(state.vel, axis=-1)
    assert np.allclose((state.vel * d).sum(-1), speed)


def test_separated_start_is_deterministic_and_off_by_default() -> None:
    env = world_config("inflight").env
    a = Simulator(env).reset(np.random.default_rng(5), np.full(3, 12), np.full(3, 12), 350.0)
    b = Simulator(env).reset(np.random.default_rng(5), np.full(3, 12), np.full(3, 12), 350.0)
    assert np.array_equal(a.pos, b.pos)
    assert EnvConfig().traffic.start_separated is False
    paper = Simulator(env.replace(traffic=env.traffic.replace(start_separated=False)))
    p = paper.reset(np.random.default_rng(5), np.full(3, 12), np.full(3, 12), 350.0)
    _, los_pair, _ = paper.los_matrices(p)
    assert los_pair.any()  # the paper's placement stacks eVTOLs 300 m over UAVs
    assert not np.array_equal(a.pos, p.pos)


def test_separated_start_infeasible_names_the_field_and_density() -> None:
    env = world_config("inflight").env
    sim = Simulator(env)
    state = Simulator(env.replace(traffic=env.traffic.replace(start_separated=False))).reset(
        np.random.default_rng(0), 12, 12, 150.0)
    dmin = np.full(state.dmin.shape, 1500.0)
    with pytest.raises(traffic.InfeasibleTrafficError,
                       match=r"env\.traffic\.start_separated.*N = 24"):
        traffic.separate_start(np.random.default_rng(0), state.pos, state.kind, state.lane,
                               state.present, dmin, sim.corridor, env, attempts=5)


# --------------------------------------------------------------------------- inflight (D87)
def test_inflight_world_conflicts_arise_in_flight() -> None:
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy

    cfg = world_config("inflight")
    cfg = cfg.replace(evaluate=cfg.evaluate.replace(episodes=6, workers=1))
    res = evaluate(make_policy("maintain", cfg.env), cfg, scenarios=[(24, 150.0), (24, 350.0)],
                   record_steps=None, workers=1, progress=False)
    sc = res.scenarios[res.scenarios["type"] == "all"]
    assert (sc["los_events_at_start"] == 0).all()
    assert (sc["los_events_in_flight"] > 0).all()


# ------------------------------------------------------------------- burst dropout (D88)
def test_burst_transitions_have_the_stationary_rate() -> None:
    surv = SurveillanceConfig(burst_dropout_rate=0.2, burst_length_steps=5.0)
    p_gb, p_bg = surv.burst_transitions()
    assert p_bg == pytest.approx(0.2) and p_gb / (p_gb + p_bg) == pytest.approx(0.2)
    with pytest.raises(ConfigError, match="burst_length_steps"):
        SurveillanceConfig(burst_dropout_rate=0.9, burst_length_steps=2.0)


def _burst_run(rate: float, length: float, steps: int, seed: int = 0
               ) -> tuple[Simulator, list[np.ndarray], list[object]]:
    env = world_config("v2").env
    surv = env.surveillance.replace(p_dropout=0.0, burst_dropout_rate=rate,
                                    burst_length_steps=length)
    sim = Simulator(env.replace(surveillance=surv, horizon=steps))
    rng = np.random.default_rng(seed)
    state = sim.reset(rng, np.full(20, 6), np.full(20, 6), 250.0)
    links, obs = [], []
    for _ in range(steps):
        obs.append(sim.observe(state, rng))
        links.append(state.link_bad)
        state, _ = sim.step(state, np.zeros(state.shape, dtype=np.int64), rng)
    return sim, links, obs


def test_burst_dropout_stationary_rate_and_burst_length() -> None:
    _, links, obs = _burst_run(0.2, 5.0, 30)
    bad = np.stack(links)  # (T, B, N, N)
    off = ~np.eye(bad.shape[-1], dtype=bool)
    assert abs(bad[..., off].mean() - 0.2) < 0.02
    # mean burst length L = 1 / P(bad -> good): the empirical exit rate of the bad state
    x = bad[..., off]
    leave = (x[:-1] & ~x[1:]).sum() / x[:-1].sum()
    assert abs(leave - 1.0 / 5.0) < 0.02
    # the dropped share of the K nearest slots follows the bad links (p_dropout = 0)
    kept = np.stack([o.neighbors >= 0 for o in obs])
    assert abs(1.0 - kept.mean() - 0.2) < 0.03


def test_bursts_do_not_shift_the_simulator_stream() -> None:
    """A level with bursts meets the same traffic and process noise as the paper preset (the
    channel draws from its own stream), so maintain flies identically."""
    env = world_config("v2").env
    out = []
    for surv in (env.surveillance, degradation_level("degraded-4")):
        sim = Simulator(env.replace(surveillance=surv))
        rng = np.random.default_rng(11)
        state = sim.reset(rng, np.full(3, 6), np.full(3, 6), 250.0)
        for _ in range(5):
            sim.observe(state, rng)
            state, _ = sim.step(state, np.zeros(state.shape, dtype=np.int64), rng)
        out.append(state.pos)
    assert np.array_equal(out[0], out[1])


def test_degradation_levels_rise_monotonically() -> None:
    levels = list(DEGRADATION_LEVELS.values())
    assert levels[0] == SurveillanceConfig()
    for a, b in zip(levels, levels[1:]):
        assert b.sigma_pos_neighbor_m > a.sigma_pos_neighbor_m and b.tau_max_s > a.tau_max_s
        drop_a = 1 - (1 - a.p_dropout) * (1 - a.burst_dropout_rate)
        drop_b = 1 - (1 - b.p_dropout) * (1 - b.burst_dropout_rate)
        assert drop_b > drop_a
    assert levels[-1].sigma_pos_neighbor_m == 100.0 and levels[-1].tau_max_s == 5.0
    with pytest.raises(ConfigError, match="degradation level"):
        degradation_level("foggy")


def test_cost_curve_table_and_figure() -> None:
    from aamrepro.evaluation.degradation import METRICS, cost_curve
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.presentation import plots

    cfg = world_config("inflight")
    curve = cost_curve(make_policy("maintain", cfg.env), cfg, ["paper", "degraded-4"],
                       scenarios=[(8, 250.0)], episodes=3)
    assert list(curve.columns) == ["level", "level_index", "policy", "metric", "mean", "lo",
                                   "hi", "delta_mean", "delta_lo", "delta_hi", "episodes"]
    assert (curve["delta_mean"] == 0.0).all()  # paired with the paper level, draw for draw
    assert len(curve) == 2 * len(METRICS) and (curve["episodes"] == 3).all()
    # maintain does not read its observation: its curve is flat (common random numbers)
    wide = curve.pivot(index="metric", columns="level", values="mean")
    assert np.array_equal(wide["paper"].to_numpy(), wide["degraded-4"].to_numpy())
    geo = cost_curve(make_policy("geometric", cfg.env), cfg, ["paper", "degraded-4"],
                     scenarios=[(8, 250.0)], episodes=3)
    g = geo.pivot(index="metric", columns="level", values="mean")
    d = geo[geo["level"] == "degraded-4"].set_index("metric")["delta_mean"]
    assert np.allclose(d[g.index], (g["degraded-4"] - g["paper"]).to_numpy())
    fig = plots.degradation_curve(curve, ["los_events_in_flight", "los_agent_steps"])
    assert len(fig.axes) == 2


@settings(max_examples=40, deadline=None)
@given(xyz=st.lists(st.floats(-400.0, 400.0), min_size=6, max_size=6),
       s=st.floats(150.0, 350.0), band=st.floats(1.0, 1000.0))
def test_sphere_inside_cylinder_when_the_band_reaches_s(xyz: list[float], s: float,
                                                        band: float) -> None:
    """A pair inside the sphere is inside the cylinder whenever the band is at least s
    (|dz| <= d < s <= band and the horizontal distance <= d); a pair inside the cylinder is
    horizontally within s and vertically within the band."""
    pos = np.array(xyz).reshape(1, 2, 3)
    dist = safety.pairwise_distance(pos)
    dmin = np.full((1, 2), s)
    ok = np.ones((1, 2), dtype=bool)
    sph = safety.los_pairs(pos, dist, dmin, ok, 10.0, "sphere")[1][0, 0, 1]
    cyl = safety.los_pairs(pos, dist, dmin, ok, 10.0, "cylinder", band)[1][0, 0, 1]
    d = pos[0, 1] - pos[0, 0]
    if sph and band >= s:
        assert cyl
    if cyl:
        assert np.hypot(d[0], d[1]) < s and abs(d[2]) < band
