"""Tests of aamrepro.sim.power against hand-written scalar formulas (model §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from aamrepro.config import EVTOL, UAV, AirframeConfig
from aamrepro.sim import power

RTOL = 1e-12
G = 9.80665
RHO, DELTA, S, CT, K = 1.225, 0.012, 0.05, 0.005, 0.1

# The default airframes written out by hand (model §6): m (kg), n, rotor radius (m), S_par, S_perp.
HAND = {
    "uav": dict(m=4.9, n=4, r=0.2675, s_par=0.0038, s_perp=0.0056),
    "evtol": dict(m=600.0, n=16, r=0.8, s_par=0.0625, s_perp=0.125),
}
AIRFRAMES = {"uav": UAV, "evtol": EVTOL}


def hand_constants(name: str) -> tuple[float, int, float, float, float, float]:
    """(W, n, A, W_r, v0, S_par) from the literal numbers, not from the config properties."""
    h = HAND[name]
    w = h["m"] * G
    n = h["n"]
    a = math.pi * h["r"] ** 2
    w_r = w / n
    v0 = math.sqrt(w / (2 * n * RHO * a))
    return w, n, a, w_r, v0, h["s_par"]


def hand_forward_terms(name: str, v: float) -> tuple[float, float, float, float]:
    w, n, a, w_r, v0, s_par = hand_constants(name)
    p1 = w**1.5 / math.sqrt(n * RHO * a) * DELTA / 8 * S * CT**-1.5
    p2 = 3 / 8 * DELTA * S * v**2 * math.sqrt(w_r * RHO * a / CT)
    # naive form, exactly as eq:forward_power_terms34 writes it
    p3 = ((1 + K) * w**1.5 / math.sqrt(2 * n * RHO * a)
          * math.sqrt(math.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2)))
    p4 = n / 2 * s_par * RHO * v**3
    return p1, p2, p3, p4


def hand_hover(name: str) -> float:
    w, n, a, _, _, _ = hand_constants(name)
    p_blade = w**1.5 / math.sqrt(n * RHO * a) * DELTA / 8 * S * CT**-1.5
    p_induced = (1 + K) * w**1.5 / math.sqrt(2 * n * RHO * a)
    return p_blade + p_induced


def hand_vertical(name: str, v: float, up: bool) -> float:
    w, n, a, _, _, _ = hand_constants(name)
    s_perp = HAND[name]["s_perp"]
    if up:
        return (hand_hover(name) + 0.5 * w * v + n / 4 * s_perp * RHO * v**3
                + (w / 2 + n / 4 * s_perp * RHO * v**2)
                * math.sqrt((1 + s_perp / a) * v**2 + 2 * w / (n * RHO * a)))
    return (hand_hover(name) + 0.5 * w * v - n / 4 * s_perp * RHO * v**3
            + (w / 2 - n / 4 * s_perp * RHO * v**2)
            * math.sqrt((1 - s_perp / a) * v**2 + 2 * w / (n * RHO * a)))


def hand_turn(name: str, v: float) -> float:
    _, n, a, w_r, v0, s_par = hand_constants(name)
    total = 0.0
    for _ in range(n):  # eq:turn_power_total, literally summed over the rotors
        p1r = DELTA / 8 * RHO**-0.5 * S * a**-0.5 * CT**-1.5 * w_r**1.5
        p2r = 3 / 8 * DELTA * S * v**2 * math.sqrt(w_r * RHO * a / CT)
        p3r = ((1 + K) * w_r**1.5 / math.sqrt(2 * RHO * a)
               * math.sqrt(math.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2)))
        p4r = 0.5 * s_par * RHO * v**3
        total += p1r + p2r + p3r + p4r
    return total


NAMES = ("uav", "evtol")


def v_h_max(af: AirframeConfig) -> float:
    return 1.5 * af.nominal_speed_mps * 1.2


def v_z_max(af: AirframeConfig) -> float:
    return 1.5 * af.nominal_speed_mps * math.sin(math.radians(af.gamma_max_deg)) * 1.2


# --------------------------------------------------------------------------------------------
# Hand values
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_config_matches_hand_numbers(name: str) -> None:
    af, h = AIRFRAMES[name], HAND[name]
    assert (af.mass_kg, af.n_rotors, af.rotor_radius_m) == (h["m"], h["n"], h["r"])
    assert (af.s_fp_par_m2, af.s_fp_perp_m2) == (h["s_par"], h["s_perp"])
    assert (af.air_density, af.profile_drag_coef, af.solidity, af.thrust_coef, af.induced_k,
            af.gravity) == (RHO, DELTA, S, CT, K, G)
    w, _, a, w_r, v0, _ = hand_constants(name)
    assert af.weight_n == pytest.approx(w, rel=RTOL)
    assert af.disk_area_m2 == pytest.approx(a, rel=RTOL)
    assert af.rotor_load_n == pytest.approx(w_r, rel=RTOL)
    assert af.hover_induced_velocity == pytest.approx(v0, rel=RTOL)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("frac", [0.0, 0.5, 1.0, 1.8])
def test_forward_against_hand(name: str, frac: float) -> None:
    af = AIRFRAMES[name]
    v = frac * af.nominal_speed_mps
    terms = power.forward_power_terms(af, v)
    for got, want in zip(terms, hand_forward_terms(name, v)):
        assert got == pytest.approx(want, rel=RTOL)
    assert power.forward_power(af, v) == pytest.approx(sum(hand_forward_terms(name, v)), rel=RTOL)


@pytest.mark.parametrize("name", NAMES)
def test_hover_against_hand(name: str) -> None:
    assert power.hover_power(AIRFRAMES[name]) == pytest.approx(hand_hover(name), rel=RTOL)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("frac", [0.0, 0.3, 1.0, 1.2])
def test_vertical_against_hand(name: str, frac: float) -> None:
    af = AIRFRAMES[name]
    v = frac * v_z_max(af) / 1.2
    assert power.climb_power(af, v) == pytest.approx(hand_vertical(name, v, True), rel=RTOL)
    assert power.descent_power(af, v) == pytest.approx(hand_vertical(name, v, False), rel=RTOL)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("frac", [0.0, 0.5, 1.0, 1.8])
def test_turn_against_hand(name: str, frac: float) -> None:
    af = AIRFRAMES[name]
    v = frac * af.nominal_speed_mps
    assert power.turn_power(af, v) == pytest.approx(hand_turn(name, v), rel=RTOL)


# --------------------------------------------------------------------------------------------
# Identities
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
def test_hover_is_blade_plus_induced(af: AirframeConfig) -> None:
    p_blade, p_induced = power.hover_power_terms(af)
    assert power.hover_power(af) == pytest.approx(p_blade + p_induced, rel=RTOL)
    p1, _, p3, _ = power.forward_power_terms(af, 0.0)
    assert p_blade == pytest.approx(p1, rel=RTOL)
    assert p_induced == pytest.approx(p3, rel=RTOL)


@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
def test_forward_at_zero_is_hover(af: AirframeConfig) -> None:
    p1, p2, p3, p4 = power.forward_power_terms(af, 0.0)
    assert p2 == 0.0 and p4 == 0.0
    assert power.forward_power(af, 0.0) == pytest.approx(p1 + p3, rel=RTOL)
    assert power.forward_power(af, 0.0) == pytest.approx(power.hover_power(af), rel=RTOL)


@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
def test_turn_is_forward_plus_extra_p2(af: AirframeConfig) -> None:
    v = np.linspace(0.0, v_h_max(af), 13)
    _, p2, _, _ = power.forward_power_terms(af, v)
    np.testing.assert_allclose(power.turn_power(af, v),
                               power.forward_power(af, v) + (af.n_rotors - 1) * p2, rtol=RTOL)
    per_rotor = power.turn_power_terms(af, v)
    fwd = power.forward_power_terms(af, v)
    for i in (0, 2, 3):  # P1, P3, P4 of forward flight are n times their per-rotor terms
        np.testing.assert_allclose(af.n_rotors * per_rotor[i], fwd[i], rtol=RTOL)
    np.testing.assert_allclose(per_rotor[1], fwd[1], rtol=RTOL)  # P2 already uses W_r


@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
def test_climb_at_zero_is_hover_plus_w_v0(af: AirframeConfig) -> None:
    """model X6: as written, the vertical powers at V = 0 are P_hover + W v0."""
    want = power.hover_power(af) + af.weight_n * af.hover_induced_velocity
    assert power.climb_power(af, 0.0) == pytest.approx(want, rel=RTOL)
    assert power.descent_power(af, 0.0) == pytest.approx(want, rel=RTOL)


@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
def test_stable_p3_matches_naive_and_survives_large_v(af: AirframeConfig) -> None:
    v0 = af.hover_induced_velocity
    v = np.linspace(0.0, 3.0 * v0, 31)
    naive = np.sqrt(np.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2))
    _, p_induced = power.hover_power_terms(af)
    np.testing.assert_allclose(power.forward_power_terms(af, v)[2], p_induced * naive,
                               rtol=1e-12)
    # far out the factor is ~ v0 / V; the written difference would be 0 (or noise) there
    big = np.array([1e4, 1e6, 1e9]) * v0
    np.testing.assert_allclose(power.forward_power_terms(af, big)[2], p_induced * v0 / big,
                               rtol=1e-6)


def test_shapes_and_scalar_types() -> None:
    assert isinstance(power.forward_power(UAV, 3.0), float)
    assert isinstance(power.climb_power(UAV, 1.0), float)
    for fn in (power.forward_power, power.turn_power, power.climb_power, power.descent_power):
        assert fn(EVTOL, np.ones((2, 3))).shape == (2, 3)
    assert all(t.shape == (4,) for t in power.forward_power_terms(UAV, np.ones(4)))
    assert all(t.shape == (4,) for t in power.turn_power_terms(UAV, np.ones(4)))


# --------------------------------------------------------------------------------------------
# PowerModel
# --------------------------------------------------------------------------------------------
MODEL = power.PowerModel(UAV, EVTOL)
#: eq:power_action_selection written out per type (UAV 0, eVTOL 1) and action 0..13: 0 forward,
#: 1 turn, 2 climb, 3 descent; the vertical maneuver climbs for the eVTOL (gamma step >= 0) and
#: descends for the UAV under the default airframes; landings descend; speed changes fly forward
EXPECTED_KIND = {0: [0, 1, 1, 3, 3, 3] + [0] * 8, 1: [0, 1, 1, 2, 3, 3] + [0] * 8}


@pytest.mark.parametrize("kind", [0, 1], ids=NAMES)
def test_action_power_selects_equation(kind: int) -> None:
    af = (UAV, EVTOL)[kind]
    v_h, v_z = 0.9 * af.nominal_speed_mps, -0.7 * v_z_max(af)  # sign of v_z must not matter
    actions = np.arange(14)
    got = MODEL.action_power(np.full(14, kind), actions, np.full(14, v_h), np.full(14, v_z))
    vertical = power.climb_power if kind == 1 else power.descent_power
    want = {0: power.forward_power(af, v_h), 1: power.turn_power(af, v_h),
            2: power.turn_power(af, v_h), 3: vertical(af, abs(v_z)),
            4: power.descent_power(af, abs(v_z)), 5: power.descent_power(af, abs(v_z))}
    for a in range(6, 14):
        want[a] = power.forward_power(af, v_h)
    np.testing.assert_allclose(got, [want[a] for a in actions], rtol=RTOL)
    assert MODEL.power_kind(np.full(14, kind), actions).tolist() == EXPECTED_KIND[kind]


def test_action_power_mixed_batch_shape() -> None:
    rng = np.random.default_rng(0)
    kind = rng.integers(0, 2, size=(3, 7))
    action = rng.integers(0, 14, size=(3, 7))
    v_h = rng.uniform(0, 30, size=(3, 7))
    v_z = rng.uniform(-5, 5, size=(3, 7))
    got = MODEL.action_power(kind, action, v_h, v_z)
    assert got.shape == (3, 7)
    for idx in np.ndindex(3, 7):
        single = MODEL.action_power(kind[idx], action[idx], v_h[idx], v_z[idx])
        assert single.shape == ()
        assert got[idx] == pytest.approx(float(single), rel=RTOL)


def test_action_power_rejects_bad_indices() -> None:
    with pytest.raises(ValueError, match="action"):
        MODEL.action_power([0], [-1], [1.0], [0.0])
    with pytest.raises(ValueError, match="action"):
        MODEL.action_power([0], [14], [1.0], [0.0])
    with pytest.raises(ValueError, match="kind"):
        MODEL.action_power([2], [0], [1.0], [0.0])


def test_vertical_kind_follows_gamma_step_sign() -> None:
    m = power.PowerModel(UAV.replace(gamma_step_deg=3.0), EVTOL.replace(gamma_step_deg=-3.0))
    assert m.power_kind([0, 1], [3, 3]).tolist() == [power.CLIMB, power.DESCENT]


# --------------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------------
def _speeds(hi: float) -> st.SearchStrategy[np.ndarray]:
    return arrays(np.float64, st.integers(1, 8),
                  elements=st.floats(0.0, hi, allow_nan=False, allow_infinity=False))


@pytest.mark.parametrize("af", [UAV, EVTOL], ids=NAMES)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_powers_finite_positive_and_vectorised(af: AirframeConfig, data: st.DataObject) -> None:
    vh = data.draw(_speeds(v_h_max(af)))
    vz = data.draw(_speeds(v_z_max(af)))
    for fn, v in ((power.forward_power, vh), (power.turn_power, vh),
                  (power.climb_power, vz), (power.descent_power, vz)):
        p = fn(af, v)
        assert p.shape == v.shape
        assert np.all(np.isfinite(p)) and np.all(p > 0)
        np.testing.assert_allclose(p, [fn(af, float(x)) for x in v], rtol=RTOL)
    assert math.isfinite(power.hover_power(af)) and power.hover_power(af) > 0


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_action_power_property(data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 10))
    kind = np.array(data.draw(st.lists(st.integers(0, 1), min_size=n, max_size=n)))
    action = np.array(data.draw(st.lists(st.integers(0, 13), min_size=n, max_size=n)))
    afs = (UAV, EVTOL)
    v_h = np.array([data.draw(st.floats(0.0, v_h_max(afs[k]))) for k in kind])
    v_z = np.array([data.draw(st.floats(-v_z_max(afs[k]), v_z_max(afs[k]))) for k in kind])
    got = MODEL.action_power(kind, action, v_h, v_z)
    assert np.all(np.isfinite(got)) and np.all(got > 0)
    fns = (power.forward_power, power.turn_power, power.climb_power, power.descent_power)
    for i in range(n):
        pk = EXPECTED_KIND[int(kind[i])][int(action[i])]  # not the model's own dispatch
        v = v_h[i] if pk in (power.FORWARD, power.TURN) else abs(v_z[i])
        assert got[i] == pytest.approx(fns[pk](afs[kind[i]], v), rel=RTOL)
