"""Typed, frozen configuration of every paper and model value.

Each field carries its own documentation in ``field(metadata=...)``: ``doc`` (what it is, with
unit), ``src`` (the paper equation label, ``[P ...]``, or the model section and tag, ``[A]``
assumed / ``[X]`` inconsistency resolved) and the admissible range that :func:`validate`
enforces. :func:`describe` prints them all; ``docs/deviations.md`` lists every ``[A]``/``[X]``.

Build a config from defaults (``Config()``), from a preset (``Config.preset("ideal")``), or
from a ``params.yaml``-style mapping (``Config.from_dict(d)`` / ``load_config(path)``); every
path validates and raises :class:`ConfigError` naming the field and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "ConfigError",
    "AirframeConfig",
    "CorridorConfig",
    "TrafficConfig",
    "DynamicsConfig",
    "ProcessNoiseConfig",
    "SurveillanceConfig",
    "SensingConfig",
    "SafetyConfig",
    "RewardConfig",
    "EnvConfig",
    "DQNConfig",
    "TrainConfig",
    "EvalConfig",
    "AnalysisConfig",
    "Config",
    "validate",
    "apply_surveillance",
    "surveillance_preset",
    "describe",
    "PRESETS",
    "DEGRADATION_LEVELS",
    "degradation_level",
    "WORLDS",
    "world_overrides",
    "world_config",
    "LATER_FIELDS",
    "without_later_defaults",
    "with_later_defaults",
]


class ConfigError(ValueError):
    """An invalid configuration value; the message names the field and the allowed range."""


def param(
    default: Any,
    doc: str,
    src: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[Any, ...] | None = None,
) -> Any:
    """A dataclass field that documents itself and declares its admissible range."""
    meta = {"doc": doc, "src": src, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "choices": choices}
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta.get("choices") is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") else "["
    right = ")" if meta.get("hi_open") else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    if lo is None:
        left = "("
    if hi is None:
        right = ")"
    return f"{left}{lo_s}, {hi_s}{right}"


def _check_scalar(name: str, value: Any, meta: Mapping[str, Any]) -> None:
    if meta.get("choices") is not None:
        if value not in meta["choices"]:
            raise ConfigError(f"{name} = {value!r} is not allowed; allowed: {_range_text(meta)}")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value):
        raise ConfigError(f"{name} = {value!r} must be finite; allowed range {_range_text(meta)}")
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (value <= lo if meta.get("lo_open") else value < lo)) or (
        hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
    )
    if bad:
        raise ConfigError(f"{name} = {value!r} is out of range; allowed range {_range_text(meta)}")


def _check_type(name: str, value: Any, tp: Any) -> Any:
    """Check (and lightly coerce: list -> tuple, int -> float) ``value`` against ``tp``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if arg is type(None):
                if value is None:
                    return None
                continue
            try:
                return _check_type(name, value, arg)
            except ConfigError:
                pass
        raise ConfigError(f"{name} = {value!r} has the wrong type; expected {tp}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name} = {value!r} has the wrong type; expected a sequence {tp}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_type(f"{name}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{name} = {value!r} must have exactly {len(args)} entries")
        return tuple(_check_type(f"{name}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r} has the wrong type; expected true/false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{name} = {value!r} has the wrong type; expected an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name} = {value!r} has the wrong type; expected a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} = {value!r} has the wrong type; expected a string")
        return value
    return value


class _Section:
    """Mixin: validation on construction, ``from_dict`` with unknown-key errors, ``to_dict``."""

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            tp = hints[f.name]
            if dataclasses.is_dataclass(value):
                continue
            name = f"{type(self).__name__}.{f.name}"
            coerced = _check_type(name, value, tp)
            if coerced is not value:
                object.__setattr__(self, f.name, coerced)
            if isinstance(coerced, tuple):
                for i, v in enumerate(coerced):
                    _check_scalar(f"{name}[{i}]", v, f.metadata)
            else:
                _check_scalar(name, coerced, f.metadata)
        self._check()

    def _check(self) -> None:  # cross-field rules, overridden where needed
        pass

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, *, base: Any = None, path: str = "") -> Any:
        """Build from a mapping; keys not given keep ``base``'s (or the default) value."""
        base = base if base is not None else cls()
        if data is None:
            return base
        prefix = path or cls.__name__
        if not isinstance(data, Mapping):
            raise ConfigError(f"{prefix} must be a mapping, got {type(data).__name__}")
        names = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown key(s) {unknown} in {prefix}; allowed keys: {sorted(names)}"
            )
        changes: dict[str, Any] = {}
        for key, value in data.items():
            current = getattr(base, key)
            if dataclasses.is_dataclass(current):
                changes[key] = type(current).from_dict(value, base=current, path=f"{prefix}.{key}")
            else:
                changes[key] = value
        try:
            return dataclasses.replace(base, **changes)
        except ConfigError as err:
            raise ConfigError(f"{prefix}: {err}") from None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                out[f.name] = v.to_dict()
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            else:
                out[f.name] = v
        return out

    def replace(self, **changes: Any) -> Any:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


# --------------------------------------------------------------------------------------------
# Aircraft
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AirframeConfig(_Section):
    """One aircraft type: kinematic limits (model §3-4) and rotor/energy model (model §6)."""

    name: str = param("uav", "type name", "model §3", choices=("uav", "evtol"))
    nominal_speed_mps: float = param(7.0, "nominal speed V0 (m/s)", "P eq:nominal_speed",
                                     lo=0.0, lo_open=True)
    bank_angle_deg: float = param(20.0, "maximum bank angle phi (deg)", "P eq:bank_angle_type",
                                  lo=0.0, hi=89.0, lo_open=True)
    gamma_max_deg: float = param(10.0, "maximum |flight-path angle| (deg)", "P eq:gamma_type",
                                 lo=0.0, hi=89.0, lo_open=True)
    gamma_step_deg: float = param(-3.0, "signed flight-path increment of the vertical maneuver "
                                  "(deg): +3 climb (eVTOL), -3 descend (UAV)",
                                  "P eq:updated_gamma, tab:action_space", lo=-30.0, hi=30.0)
    mass_kg: float = param(4.9, "mass m (kg); the UAV preset is a DJI M210-class quadrotor, the "
                           "eVTOL preset (EVTOL) an EHang 216-class multicopter", "model §6 [A]",
                           lo=0.0, lo_open=True)
    n_rotors: int = param(4, "number of rotors n", "model §6 [A]", lo=1)
    rotor_radius_m: float = param(0.2675, "rotor radius (m)", "model §6 [A]", lo=0.0, lo_open=True)
    energy_max_j: float = param(1.26e6, "usable battery energy E_max (J); bounds D67: 10 kJ "
                                "(about 20 s of hover of the UAV preset) to 10 GJ (ten times "
                                "the largest eVTOL battery)", "model §6 [A]", lo=1e4, hi=1e10)
    air_density: float = param(1.225, "air density rho (kg/m^3)", "model §6 [A]",
                               lo=0.0, lo_open=True)
    profile_drag_coef: float = param(0.012, "blade profile drag coefficient delta",
                                     "model §6 [A]", lo=0.0)
    solidity: float = param(0.05, "rotor solidity s", "model §6 [A]", lo=0.0, hi=1.0)
    thrust_coef: float = param(0.005, "thrust coefficient C_T", "model §6 [A]",
                               lo=0.0, lo_open=True)
    induced_k: float = param(0.1, "induced power correction k", "model §6 [A]", lo=0.0)
    s_fp_par_m2: float = param(0.0038, "per-rotor flat-plate area, forward flight (m^2)",
                               "model §6 [A]", lo=0.0)
    s_fp_perp_m2: float = param(0.0056, "per-rotor flat-plate area, vertical flight (m^2)",
                                "model §6 [A]", lo=0.0)
    gravity: float = param(9.80665, "gravitational acceleration g (m/s^2)",
                           "P eq:speed_turn_rate", lo=0.0, lo_open=True)

    @property
    def weight_n(self) -> float:
        """W = m g (N)."""
        return self.mass_kg * self.gravity

    @property
    def disk_area_m2(self) -> float:
        """A = pi r^2, one rotor's disk area (m^2)."""
        return math.pi * self.rotor_radius_m**2

    @property
    def rotor_load_n(self) -> float:
        """W_r = W / n (N)."""
        return self.weight_n / self.n_rotors

    @property
    def hover_induced_velocity(self) -> float:
        """v0 = sqrt(W / (2 n rho A)) (m/s), momentum theory [model §6 A]."""
        return math.sqrt(self.weight_n / (2 * self.n_rotors * self.air_density * self.disk_area_m2))


#: The UAV airframe (model §6 [A]): a representative DJI M210-class quadrotor.
UAV = AirframeConfig()
#: The eVTOL airframe (model §6 [A]): a representative EHang 216-class multicopter.
EVTOL = AirframeConfig(
    name="evtol", nominal_speed_mps=26.0, bank_angle_deg=15.0, gamma_max_deg=15.0,
    gamma_step_deg=3.0, mass_kg=600.0, n_rotors=16, rotor_radius_m=0.8,
    energy_max_j=61.2e6, s_fp_par_m2=0.0625, s_fp_perp_m2=0.125,
)


# --------------------------------------------------------------------------------------------
# Environment
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CorridorConfig(_Section):
    """Corridor geometry (model §1-2)."""

    entry_lat_deg: float = param(41.15, "latitude of the corridor entry (deg)", "model §1 [A]",
                                 lo=-90.0, hi=90.0)
    entry_lon_deg: float = param(-81.36, "longitude of the corridor entry (deg)", "model §1 [A]",
                                 lo=-180.0, hi=180.0)
    bearing_deg: float = param(0.0, "bearing of lane A (entry to exit), clockwise from north "
                               "(deg); 0 = north-bound, so lane A runs along +y", "model §1 [A]",
                               lo=-360.0, hi=360.0)
    length_m: float = param(2000.0, "lane length L_c (m)", "P eq:lane_containment",
                            lo=0.0, lo_open=True)
    lane_width_m: float = param(50.0, "lane width W_c (m)", "P eq:lane_containment",
                                lo=0.0, lo_open=True)
    lane_height_m: float = param(50.0, "lane height H_c (m)", "P eq:lane_containment",
                                 lo=0.0, lo_open=True)
    lane_gap_m: float = param(350.0, "extra lateral gap between adjacent lanes (m): lane "
                              "centrelines W_c + gap apart (world v2: 350 m, centrelines 400 m "
                              "apart at -600/-200/+200/+600 m; world literal: 0, adjacent lanes)",
                              "model §2, §18 [A]", lo=0.0)
    uav_layer_z_m: float = param(150.0, "UAV layer centre altitude (m)", "P §Airspace Corridor",
                                 lo=0.0)
    evtol_layer_z_m: float = param(450.0, "eVTOL layer centre altitude (m)",
                                   "P §Airspace Corridor", lo=0.0)


@dataclass(frozen=True)
class TrafficConfig(_Section):
    """Traffic generation (model §3, P eq:aircraft_counts ... eq:initial_energy)."""

    train_count_min: int = param(4, "minimum aircraft per type in training", "P eq:aircraft_counts",
                                 lo=0)
    train_count_max: int = param(18, "maximum aircraft per type in training",
                                 "P eq:aircraft_counts", lo=0)
    buffer_m: float = param(300.0, "L_buf, length not used for placement (m)",
                            "P eq:usable_length_spacing", lo=0.0)
    min_spacing_m: float = param(300.0, "Delta_min, minimum initial spacing (m)",
                                 "P eq:minimum_spacing_rule", lo=0.0)
    start_offset_m: float = param(100.0, "l_0, offset of the first slot from the lane start (m)",
                                  "P eq:longitudinal_initial_distance", lo=0.0)
    jitter_m: float = param(20.0, "half-width of the uniform longitudinal jitter (m)",
                            "P eq:longitudinal_initial_distance", lo=0.0)
    speed_factor_min: float = param(0.9, "lower bound of eta (initial speed factor)",
                                    "P eq:initial_speed", lo=0.0, lo_open=True)
    speed_factor_max: float = param(1.1, "upper bound of eta", "P eq:initial_speed",
                                    lo=0.0, lo_open=True)
    energy_ratio_min: float = param(0.6, "lower bound of the initial energy ratio rho_i",
                                    "P eq:initial_energy", lo=0.0, hi=1.0, lo_open=True)
    energy_ratio_max: float = param(1.0, "upper bound of rho_i", "P eq:initial_energy",
                                    lo=0.0, hi=1.0, lo_open=True)
    lane_assignment: str = param("round_robin", "how aircraft of a type are dealt to the four "
                                 "lanes of their layer: round-robin in a random lane order",
                                 "model §3 [A]", choices=("round_robin",))
    start_separated: bool = param(False, "traffic that starts separated (ATM scenario "
                                  "practice): after the paper's placement, every aircraft in "
                                  "LOS with an earlier one at reset (at the episode's threshold, "
                                  "in env.safety.volume) is re-placed uniformly along its lane's "
                                  "usable length [l_0, L_c - L_buf] until no pair is in LOS "
                                  "(bounded attempts, an error names this field and the density "
                                  "where it cannot; False = the paper's placement)",
                                  "model §3, docs/deviations.md D85 [A]")

    def _check(self) -> None:
        if self.train_count_min > self.train_count_max:
            raise ConfigError("TrafficConfig.train_count_min must be <= train_count_max")
        if self.train_count_min < 1:  # both types share it: 0 allows an empty episode
            raise ConfigError(f"TrafficConfig.train_count_min = {self.train_count_min} must be "
                              ">= 1: with 0 a training episode can draw no aircraft of either "
                              "type (an empty episode); allowed range [1, train_count_max]")
        if self.speed_factor_min > self.speed_factor_max:
            raise ConfigError("TrafficConfig.speed_factor_min must be <= speed_factor_max")
        if self.energy_ratio_min > self.energy_ratio_max:
            raise ConfigError("TrafficConfig.energy_ratio_min must be <= energy_ratio_max")


@dataclass(frozen=True)
class DynamicsConfig(_Section):
    """Action effects (model §4, §8)."""

    dt_s: float = param(1.0, "time step Delta t (s); at most 3 s (D67: the fastest aircraft, "
                        "1.5 x 26 m/s, then moves 117 m per step, less than the smallest "
                        "separation tested, 150 m)", "P eq:position_update", lo=0.0,
                        lo_open=True, hi=3.0)
    speed_rates: tuple[float, ...] = param(
        (-0.05, -0.10, -0.15, -0.20, 0.05, 0.10, 0.15, 0.20),
        "speed-control fractions alpha of actions 6..13", "P eq:speed_control_rates",
        lo=-0.99, hi=10.0)
    speed_min_factor: float = param(0.5, "speed lower bound as a fraction of V0, applied after "
                                    "every action", "model §4 [A]", lo=0.0, lo_open=True)
    speed_max_factor: float = param(1.5, "speed upper bound as a fraction of V0", "model §4 [A]",
                                    lo=0.0, lo_open=True)
    velocity_model: str = param(
        "commanded", "what the actions act on: 'commanded' = a commanded velocity v^c held by "
        "the flight controller (only actions change it; process noise and drag act on the "
        "realised velocity of each step without feeding back; world v2), 'state' = the noisy "
        "realised velocity fed back as the next step's v^a (world literal)",
        "model §4-5, §18 [A]", choices=("commanded", "state"))
    gamma_model: str = param(
        "pulse", "the vertical maneuver: 'pulse' = consecutive vertical actions accumulate "
        "gamma up to gamma_max and any other action levels off (gamma of the command back to "
        "0) at the new altitude (world v2), 'hold' = gamma persists (world literal)",
        "model §4, §18 [A]", choices=("pulse", "hold"))

    def _check(self) -> None:
        if len(self.speed_rates) != 8:
            raise ConfigError(
                "DynamicsConfig.speed_rates must have exactly 8 entries (actions 6..13)")
        if self.speed_min_factor >= self.speed_max_factor:
            raise ConfigError("DynamicsConfig.speed_min_factor must be < speed_max_factor")


@dataclass(frozen=True)
class ProcessNoiseConfig(_Section):
    """Process uncertainty (P eq:uncertain_velocity_update); magnitudes are model §5 [A]."""

    drag_coef: float = param(0.01, "velocity drag factor c_d", "P eq:uncertain_velocity_update",
                             lo=0.0, hi=1.0, hi_open=True)
    sigma_wind_mps: float = param(0.5, "wind std sigma_w (m/s)", "model §5 [A]", lo=0.0)
    sigma_actuator: float = param(0.02, "multiplicative actuator std sigma_a", "model §5 [A]",
                                  lo=0.0)
    sigma_model_mps: float = param(0.1, "additive model std sigma_m (m/s)", "model §5 [A]", lo=0.0)


@dataclass(frozen=True)
class SurveillanceConfig(_Section):
    """Observation degradation (model §5, P eq:self_observations ... eq:dropout_probability)."""

    sigma_pos_self_m: float = param(5.0, "own position noise sigma_p,self (m); at most "
                                    "1000 m (D67: beyond any surveillance system)",
                                    "model §5 [A]", lo=0.0, hi=1000.0)
    sigma_pos_neighbor_m: float = param(10.0, "neighbour position noise (m); at most 1000 m "
                                        "(D67)", "model §5 [A]", lo=0.0, hi=1000.0)
    sigma_speed_mps: float = param(0.2, "speed measurement noise sigma_V (m/s)", "model §5 [A]",
                                   lo=0.0)
    sigma_heading_deg: float = param(1.0, "heading noise sigma_psi (deg)", "model §5 [A]", lo=0.0)
    sigma_gamma_deg: float = param(0.5, "flight-path-angle noise sigma_gamma (deg)",
                                   "model §5 [A]", lo=0.0)
    sigma_energy_rel: float = param(0.01, "relative energy noise", "model §5 [A]", lo=0.0)
    tau_max_s: float = param(0.5, "maximum communication delay tau_max (s); tau ~ U(0, tau_max)",
                             "P eq:delayed_neighbor_position", lo=0.0)
    p_dropout: float = param(0.05, "probability that a neighbour entry is dropped",
                             "P eq:dropout_probability", lo=0.0, hi=1.0)
    burst_dropout_rate: float = param(0.0, "stationary share of time a surveillance link "
                                      "(observer i, neighbour j) is in the bad state of a "
                                      "two-state Markov (Gilbert-Elliott) channel; a neighbour "
                                      "entry whose link is bad is dropped, on top of the "
                                      "independent p_dropout (0 = no bursts, the paper)",
                                      "model §5, docs/deviations.md D88 [A]", lo=0.0, hi=1.0,
                                      hi_open=True)
    burst_length_steps: float = param(4.0, "mean length of a bad-state burst (steps): the "
                                      "bad-to-good probability per step is 1 / length",
                                      "model §5, docs/deviations.md D88 [A]", lo=1.0, hi=1000.0)

    def _check(self) -> None:
        r, ln = self.burst_dropout_rate, self.burst_length_steps
        if r > 0 and r / (1.0 - r) > ln:  # the good-to-bad probability r/(1-r)/L must be <= 1
            raise ConfigError(
                f"SurveillanceConfig.burst_dropout_rate = {r} needs burst_length_steps >= "
                f"r / (1 - r) = {r / (1.0 - r):.3g} (the good-to-bad probability per step, "
                f"r / ((1 - r) L), must be <= 1); got burst_length_steps = {ln}")

    @property
    def bursts(self) -> bool:
        """Whether the Gilbert-Elliott burst dropout is on."""
        return self.burst_dropout_rate > 0.0

    def burst_transitions(self) -> tuple[float, float]:
        """(P(good -> bad), P(bad -> good)) per step of the burst channel: with stationary bad
        share r and mean burst length L, P(bad -> good) = 1 / L and P(good -> bad) =
        r / ((1 - r) L), so that r = P(g->b) / (P(g->b) + P(b->g))."""
        p_bg = 1.0 / self.burst_length_steps
        r = self.burst_dropout_rate
        return r / (1.0 - r) * p_bg, p_bg


@dataclass(frozen=True)
class SensingConfig(_Section):
    """Observation layout (model §7)."""

    k_neighbors: int = param(3, "number of neighbour slots K", "P eq:complete_state", lo=1)
    r_local_m: float = param(1500.0, "local observation radius (m), on true distance",
                             "P eq:neighbor_set", lo=0.0, lo_open=True)
    include_separation: bool = param(False, "append the separation threshold to the observation "
                                     "(ablation; off in the paper)", "model §7 [A]")


@dataclass(frozen=True)
class SafetyConfig(_Section):
    """LOS and collision (model §9)."""

    d_col_m: float = param(10.0, "collision distance D_col (m)", "P §Results, "
                           "eq:pairwise_collision_indicator", lo=0.0, lo_open=True)
    train_dmin_min_m: float = param(150.0, "lower bound of the training D_min draw (m)",
                                    "P eq:training_minimum_separation", lo=0.0, lo_open=True)
    train_dmin_max_m: float = param(350.0, "upper bound of the training D_min draw (m)",
                                    "P eq:training_minimum_separation", lo=0.0, lo_open=True)
    collision_ends_flight: bool = param(True, "a collided aircraft ends its flight",
                                        "model §9 [A]")
    volume: str = param("sphere", "the protected volume of the LOS test: 'sphere' = the "
                        "paper's d_ij < D_min (eq:pairwise_los_indicator); 'cylinder' = ATM "
                        "practice, horizontal distance < D_min and |dz| < vertical_band_m "
                        "(collisions stay spherical, d_ij < D_col)",
                        "model §9, docs/deviations.md D86 [A]", choices=("sphere", "cylinder"))
    vertical_band_m: float = param(150.0, "half-height of the cylinder (m): a pair is in LOS "
                                   "only while |z_i - z_j| < this (half the 300 m layer gap by "
                                   "default, so the layers are separated from each other); read "
                                   "only with volume = 'cylinder'",
                                   "model §9, docs/deviations.md D86 [A]", lo=0.0, lo_open=True,
                                   hi=1000.0)

    def _check(self) -> None:
        if self.train_dmin_min_m > self.train_dmin_max_m:
            raise ConfigError("SafetyConfig.train_dmin_min_m must be <= train_dmin_max_m")
        if self.d_col_m >= self.train_dmin_min_m:
            raise ConfigError(
                f"SafetyConfig.d_col_m = {self.d_col_m} must be < every D_min "
                f"(train_dmin_min_m = {self.train_dmin_min_m}); "
                "P eq:pairwise_collision_indicator requires D_col < D_min"
            )


@dataclass(frozen=True)
class RewardConfig(_Section):
    """Reward weights (P eq:expanded_reward, model §10)."""

    w_alignment: float = param(1.5, "weight of alpha = v_hat . d (v . d / max(|v|, V0) under "
                               "progress, D80)", "P eq:lateral_reward")
    in_lane: float = param(0.2, "reward while inside the assigned lane", "P eq:lane_reward")
    out_of_lane: float = param(-1.0, "reward while outside the assigned lane", "P eq:lane_reward")
    los_penalty: float = param(10.0, "penalty per LOS partner", "P eq:safety_penalties")
    collision_penalty: float = param(30.0, "penalty per collision partner",
                                     "P eq:safety_penalties")
    valid_exit_in_lane: bool = param(True, "the step on which an aircraft leaves through its "
                                     "lane's exit face counts as inside the lane",
                                     "docs/deviations.md D3 [A]")
    maneuver_cost: float = param(0.0, "cost subtracted from the reward on every step on which "
                                 "the agent takes a non-maintain action (actions 1..13): the "
                                 "paper's 'reduce unnecessary maneuvers', absent from "
                                 "eq:expanded_reward (0 = the paper's reward; the maneuver_cost "
                                 "study uses 0.2, D57)", "model §19 X7, docs/deviations.md D57 [A]",
                                 lo=0.0, hi=10.0)

    progress: bool = param(False, "the alignment term pays progress along the lane: alpha = "
                           "(v . d) / max(|v|, V0) with V0 the type's nominal speed, i.e. the "
                           "paper's v_hat . d at or above V0 and proportionally less below it, "
                           "so slowing down costs reward (False = the paper's direction-only "
                           "alpha; the resolvable_progress study uses True, D80)",
                           "model §19 X7, docs/deviations.md D80 [A]")

    def _check(self) -> None:
        if self.maneuver_cost > 0 and self.maneuver_cost >= self.los_penalty:
            raise ConfigError(f"RewardConfig.maneuver_cost = {self.maneuver_cost} must be below "
                              f"RewardConfig.los_penalty = {self.los_penalty} (a maneuver may "
                              "never cost more than one LOS step, model §19 X7); allowed range "
                              f"[0, {self.los_penalty})")


@dataclass(frozen=True)
class EnvConfig(_Section):
    """Everything the simulator needs (model §1-11)."""

    corridor: CorridorConfig = param(CorridorConfig(), "corridor geometry", "model §2")
    traffic: TrafficConfig = param(TrafficConfig(), "traffic generation", "model §3")
    dynamics: DynamicsConfig = param(DynamicsConfig(), "action effects", "model §4")
    process_noise: ProcessNoiseConfig = param(ProcessNoiseConfig(), "process uncertainty",
                                              "model §5")
    surveillance: SurveillanceConfig = param(SurveillanceConfig(), "observation degradation",
                                             "model §5")
    sensing: SensingConfig = param(SensingConfig(), "observation layout", "model §7")
    safety: SafetyConfig = param(SafetyConfig(), "LOS and collision", "model §9")
    reward: RewardConfig = param(RewardConfig(), "reward weights", "model §10")
    uav: AirframeConfig = param(UAV, "UAV airframe", "model §6")
    evtol: AirframeConfig = param(EVTOL, "eVTOL airframe", "model §6")
    horizon: int = param(50, "steps per episode T", "P eq:num_timesteps", lo=1)
    exit_continues: bool = param(False, "a valid exit is a truncation, not a terminal state: "
                                 "its DQN target bootstraps from the state at the exit (the "
                                 "corridor is a segment of a longer flight); invalid exits, "
                                 "landings, collisions and depleted energy stay terminal. False "
                                 "= the paper's y = r at every exit (eq:terminal_target)",
                                 "model §19 A8, docs/deviations.md D56 [A]")

    def _check(self) -> None:
        if self.uav.name != "uav" or self.evtol.name != "evtol":
            raise ConfigError("EnvConfig.uav.name must be 'uav' and EnvConfig.evtol.name 'evtol'")
        cap = self.type_capacity()
        t = self.traffic
        if cap is not None and t.train_count_max > cap:
            raise ConfigError(
                f"EnvConfig.traffic.train_count_max = {t.train_count_max} exceeds the lane "
                f"capacity: {_capacity_text(self)}; allowed range "
                f"[traffic.train_count_min, {cap}]")
        for af in (self.uav, self.evtol):
            _check_power(af, self.dynamics)

    def type_capacity(self) -> int | None:
        """The most aircraft of one type that the four lanes of its layer hold at the start
        (model §3 placement rule, :func:`lane_capacity` x 4 lanes); None: no bound."""
        per_lane = lane_capacity(self.traffic, self.corridor.length_m)
        return None if per_lane is None else 4 * per_lane


def lane_capacity(traffic: TrafficConfig, length_m: float) -> int | None:
    """The most aircraft one lane group holds under the model §3 placement rule.

    ``n`` fit in a lane of length ``L_c`` iff the last slot, at worst-case jitter, stays in
    it: ``l_0 + n max((L_c - L_buf) / (n + 1), Delta_min) + j <= L_c`` (the check of
    :func:`aamrepro.sim.traffic.group_positions`); the left side grows with ``n``. None when
    no count up to 4096 fails (``Delta_min = 0``: no bound).
    """
    t = traffic
    for n in range(1, 4097):
        spacing = max((length_m - t.buffer_m) / (n + 1), t.min_spacing_m)
        if t.start_offset_m + n * spacing + t.jitter_m > length_m:
            return n - 1
    return None


def _capacity_text(env: EnvConfig) -> str:
    t, per_lane = env.traffic, lane_capacity(env.traffic, env.corridor.length_m)
    return (f"at most {4 * (per_lane or 0)} aircraft per type = 4 lanes x {per_lane} "
            f"(env.corridor.length_m = {env.corridor.length_m:g} m, traffic.buffer_m = "
            f"{t.buffer_m:g}, min_spacing_m = {t.min_spacing_m:g}, start_offset_m = "
            f"{t.start_offset_m:g}, jitter_m = {t.jitter_m:g}; model §3)")


def _check_power(af: AirframeConfig, dyn: DynamicsConfig, n: int = 129) -> None:
    """Refuse an airframe whose power is negative or not finite somewhere in the admissible
    speed range (model §6): horizontal speeds in [speed_min_factor, speed_max_factor] V0 and
    vertical speeds in [0, speed_max_factor V0 sin(gamma_max)].

    The forward, turn and climb powers are sums of non-negative terms; the descent power
    (eq:vertical_power_down, also both landings) subtracts the vertical drag and can turn
    negative, or NaN where its square root's argument does. It is evaluated here in plain
    ``math`` with the coefficients of :class:`aamrepro.sim.power.PowerCoefficients` (the top
    level imports nothing of ``aamrepro.sim``; ``tests/test_integrity_study.py`` checks that
    the two agree).
    """
    w, rotors, rho, a = af.weight_n, af.n_rotors, af.air_density, af.disk_area_m2
    p_hover = (w**1.5 / math.sqrt(rotors * rho * a) * af.profile_drag_coef / 8.0 * af.solidity
               * af.thrust_coef**-1.5 + (1.0 + af.induced_k) * w**1.5
               / math.sqrt(2.0 * rotors * rho * a))
    c_perp, s_ratio, two_w = rotors / 4.0 * af.s_fp_perp_m2 * rho, af.s_fp_perp_m2 / a, \
        2.0 * w / (rotors * rho * a)
    v_max = dyn.speed_max_factor * af.nominal_speed_mps * math.sin(math.radians(af.gamma_max_deg))
    fields = (f"EnvConfig.{af.name}: mass_kg, n_rotors, rotor_radius_m, air_density, "
              "s_fp_perp_m2, nominal_speed_mps, gamma_max_deg and "
              "dynamics.speed_max_factor")
    if not math.isfinite(p_hover):
        raise ConfigError(f"{fields} give a non-finite hover power {p_hover}")
    for i in range(n):
        v = v_max * i / (n - 1)
        arg = (1.0 - s_ratio) * v * v + two_w
        p = math.nan if arg < 0 else (p_hover + w / 2.0 * v - c_perp * v**3
                                      + (w / 2.0 - c_perp * v * v) * math.sqrt(arg))
        if not (math.isfinite(p) and p >= 0.0):
            raise ConfigError(
                f"{fields} give a descent power {p:.4g} W at vertical speed {v:.3g} m/s "
                f"(eq:vertical_power_down, model §6): it must be finite and >= 0 at every "
                f"vertical speed in the admissible range [0, {v_max:.3g}] m/s "
                f"(V0 speed_max_factor sin(gamma_max)); lower s_fp_perp_m2 "
                f"(now {af.s_fp_perp_m2:g} m^2, disk area {a:.4g} m^2)")


# --------------------------------------------------------------------------------------------
# Learning, evaluation, analysis
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DQNConfig(_Section):
    """DQN learner (model §12, P §DQN Architecture, §Training Procedure)."""

    hidden: tuple[int, ...] = param((128, 128), "hidden layer widths (1 to 4 layers of 1 to "
                                    "4096 units, D67)", "P tab:dqn_architecture", lo=1, hi=4096)
    n_actions: int = param(14, "number of discrete actions", "model §8 [X1]", choices=(14,))
    lr: float = param(1e-4, "Adam learning rate", "P eq:learning_rate", lo=0.0, lo_open=True)
    gamma: float = param(0.99, "discount factor", "P eq:discount_factor", lo=0.0, hi=1.0)
    batch_size: int = param(64, "mini-batch size", "P eq:batch_size", lo=1)
    buffer_capacity: int = param(50_000, "replay capacity per policy",
                                 "P eq:replay_buffer_capacity", lo=1)
    learning_starts: int = param(1_000, "transitions in a buffer before its policy learns",
                                 "model §12 [A]", lo=1)
    train_every: int = param(1, "environment steps between gradient steps", "model §12 [A]", lo=1)
    target_sync_episodes: int = param(50, "episodes between target-network syncs",
                                      "P eq:target_update_interval", lo=1)
    eps_start: float = param(1.0, "epsilon_0", "P eq:epsilon_decay [A value]", lo=0.0, hi=1.0)
    eps_min: float = param(0.05, "epsilon_min", "P eq:epsilon_decay [A value]", lo=0.0, hi=1.0)
    eps_decay: float = param(0.9995, "beta, per-episode decay", "P eq:epsilon_decay [A value]",
                             lo=0.0, hi=1.0, lo_open=True)
    grad_clip: float = param(0.0, "max gradient norm (0 = none; the paper uses none)",
                             "model §12 [A]", lo=0.0)
    double_q: bool = param(False, "double-Q target: the online network picks a' = argmax Q(S', "
                           "a'; theta), the target network values it (van Hasselt et al. 2016); "
                           "False = the paper's max_a' Q(S', a'; theta^-)",
                           "model §19 A9, docs/deviations.md D58 [A]")
    loss: str = param("mse", "TD loss: 'mse' = the paper's squared TD error "
                      "(eq:dqn_training_loss), 'huber' = the Huber loss of width huber_delta (the "
                      "error clipping of Mnih et al. 2015)", "model §19 A9, docs/deviations.md D58 "
                      "[A]", choices=("mse", "huber"))
    huber_delta: float = param(1.0, "width of the Huber loss (|TD error| beyond it is penalised "
                               "linearly); used only with loss: huber",
                               "model §19 A9, docs/deviations.md D58 [A]", lo=0.0, lo_open=True)
    n_step: int = param(1, "n of the n-step return y = sum_{i<n} gamma^i r_{t+i} + gamma^n "
                        "max_a' Q(S_{t+n}, a'), cut short where the agent's flight ends or the "
                        "horizon is reached (1 = the paper's one-step target)",
                        "model §19 A9, docs/deviations.md D58 [A]", lo=1, hi=50)
    allowed_actions: tuple[int, ...] = param(
        tuple(range(14)), "actions the policies may choose (model §8 indices 0..13; must include "
        "0 = maintain): epsilon-greedy draws uniformly among them, the greedy action and the TD "
        "target's max are taken over them only. Default: all 14 (model); the no_landing "
        "ablation leaves out 4 and 5", "docs/deviations.md D13 [A]", lo=0, hi=13)

    def _check(self) -> None:
        if not 1 <= len(self.hidden) <= 4:
            raise ConfigError(f"DQNConfig.hidden = {list(self.hidden)} must list 1 to 4 hidden "
                              "layer widths; allowed: widths in [1, 4096] (D67)")
        acts = self.allowed_actions
        field_range = f"allowed: a non-empty set of distinct actions in [0, {self.n_actions - 1}]"
        if not acts:
            raise ConfigError(f"DQNConfig.allowed_actions = [] is empty; {field_range} "
                              "that includes 0 (maintain)")
        if len(set(acts)) != len(acts):
            dup = sorted({a for a in acts if acts.count(a) > 1})
            raise ConfigError(f"DQNConfig.allowed_actions = {list(acts)} repeats {dup}; "
                              f"{field_range}")
        bad = [a for a in acts if not 0 <= a < self.n_actions]
        if bad:
            raise ConfigError(f"DQNConfig.allowed_actions = {list(acts)} has {bad} outside "
                              f"[0, {self.n_actions - 1}]; {field_range}")
        if 0 not in acts:
            raise ConfigError(f"DQNConfig.allowed_actions = {list(acts)} must include 0 "
                              f"(maintain); {field_range}")
        if list(acts) != sorted(acts):  # one canonical order: the same set gives the same run
            object.__setattr__(self, "allowed_actions", tuple(sorted(acts)))
        for name in ("buffer_capacity", "learning_starts"):
            if getattr(self, name) < self.batch_size:
                raise ConfigError(f"DQNConfig.{name} = {getattr(self, name)} must be >= "
                                  f"DQNConfig.batch_size = {self.batch_size} (a mini-batch is "
                                  f"drawn from the buffer); allowed range [{self.batch_size}, "
                                  "inf)")
        if self.eps_min > self.eps_start:
            raise ConfigError(f"DQNConfig.eps_min = {self.eps_min} must be <= "
                              f"DQNConfig.eps_start = {self.eps_start}; allowed range "
                              f"[0, {self.eps_start}]")


@dataclass(frozen=True)
class TrainConfig(_Section):
    """Training run (model §12)."""

    episodes: int = param(20_000, "training episodes N_ep", "P eq:num_training_episodes", lo=1)
    seed: int = param(42, "master seed", "P §Solution Algorithm", lo=0)
    checkpoint_every: int = param(1_000, "episodes between atomic checkpoints", "issue 3", lo=1)
    parallel_episodes: int = param(1, "episodes collected at once (1 = the paper's protocol; "
                                   ">1 is an opt-in speed departure)", "docs/deviations.md [A]",
                                   lo=1)
    parallel_grad_steps: str = param(
        "per_episode", "gradient steps per policy per batched environment step when "
        "parallel_episodes > 1: 'per_episode' = one per episode of the batch (the paper's "
        "ratio of updates to transitions), 'per_batch' = one", "docs/deviations.md [A]",
        choices=("per_episode", "per_batch"))
    surveillance: str = param("paper", "surveillance preset during training", "model §5",
                              choices=("paper", "ideal"))
    torch_threads: int = param(1, "torch intra-op threads (1 is fastest for these tiny nets)",
                               "issue 3", lo=1)
    convergence_window: int = param(100, "moving-average window (episodes)",
                                    "P §Training Convergence Check", lo=1)
    convergence_lag: int = param(10, "episodes between the two compared moving averages "
                                 "(19,990 vs 20,000)", "P §Training Convergence Check", lo=1)
    convergence_tol: float = param(0.03, "relative-change threshold for convergence",
                                   "P §Training Convergence Check", lo=0.0)


#: The largest minimum-separation threshold accepted anywhere (m; D67): the corridor's scale.
SEPARATION_MAX_M = 10_000.0


@dataclass(frozen=True)
class EvalConfig(_Section):
    """Testing protocol (model §13)."""

    densities: tuple[int, ...] = param((4, 6, 8, 10, 12, 14, 16, 18, 20, 24), "total aircraft N",
                                       "P eq:test_density_levels", lo=2)
    separations_m: tuple[float, ...] = param(
        (150.0, 175.0, 200.0, 225.0, 250.0, 275.0, 300.0, 325.0, 350.0),
        "minimum-separation thresholds s (m); at most 10 km (D67: the corridor's scale)",
        "P eq:test_separation_levels", lo=0.0, lo_open=True, hi=SEPARATION_MAX_M)
    episodes: int = param(50, "test episodes per scenario", "P §Testing Procedure", lo=1)
    seed: int = param(20_260_000, "master seed for testing (disjoint from training seeds)",
                      "model §13 [A]", lo=0)
    workers: int = param(2, "processes over which scenarios are spread", "issue 4", lo=1)

    def _check(self) -> None:
        for name in ("densities", "separations_m"):
            grid = list(getattr(self, name))
            if not grid:
                raise ConfigError(f"EvalConfig.{name} = [] is empty; allowed: a non-empty list "
                                  "of distinct values")
            dup = sorted({v for v in grid if grid.count(v) > 1})
            if dup:
                raise ConfigError(f"EvalConfig.{name} = {grid} repeats {dup}; allowed: a "
                                  "non-empty list of distinct values (a scenario's seed is its "
                                  "grid index)")


@dataclass(frozen=True)
class AnalysisConfig(_Section):
    """Analysis choices (model §14)."""

    collision_weight: float = param(10.0, "a collision counts as this many LOS events in the "
                                    "safety score", "model §14 [A]", lo=0.0)
    cv_threshold: float = param(0.10, "stability threshold on the CV", "P §Testing Stability",
                                lo=0.0)
    duration_bins: tuple[int, ...] = param((1, 3, 5), "upper edges (s) of the LOS duration bins "
                                           "1 s, 2-3 s, 4-5 s; longer is '>5 s'",
                                           "P fig_los_duration_frequency", lo=1)
    test_ma_window: int = param(5, "moving-average window of the testing-reward figure",
                                "P fig_test_reward", lo=1)


@dataclass(frozen=True)
class Config(_Section):
    """The whole package configuration; sections mirror ``params.yaml``."""

    env: EnvConfig = param(EnvConfig(), "simulator", "model §1-11")
    dqn: DQNConfig = param(DQNConfig(), "learner", "model §12")
    train: TrainConfig = param(TrainConfig(), "training run", "model §12")
    evaluate: EvalConfig = param(EvalConfig(), "testing protocol", "model §13")
    analysis: AnalysisConfig = param(AnalysisConfig(), "analysis", "model §14")

    def _check(self) -> None:
        cap = self.env.type_capacity()
        if cap is not None:
            # the test split puts N - N // 2 UAVs (and N // 2 eVTOLs) in the corridor
            bad = [n for n in self.evaluate.densities if n - n // 2 > cap]
            if bad:
                raise ConfigError(
                    f"Config.evaluate.densities = {list(self.evaluate.densities)}: {bad} "
                    f"exceed the lane capacity ({_capacity_text(self.env)}, so N <= "
                    f"{2 * cap} in the test split N_UAV = N - N // 2); allowed range "
                    f"[2, {2 * cap}]")
        d_col = self.env.safety.d_col_m
        bad = [s for s in self.evaluate.separations_m if s <= d_col]
        if bad:
            raise ConfigError(f"Config.evaluate.separations_m = {bad} must all be > "
                              f"env.safety.d_col_m = {d_col} m (D_col < D_min)")

    @classmethod
    def preset(cls, name: str) -> Config:
        """``paper`` (degraded surveillance, model §5) or ``ideal`` (no observation degradation)."""
        if name not in PRESETS:
            raise ConfigError(f"unknown surveillance preset {name!r}; allowed: {sorted(PRESETS)}")
        base = cls()
        return base.replace(env=base.env.replace(surveillance=PRESETS[name]))


#: The worlds of model §18: the values of the three readings the paper leaves unstated (lane
#: spacing, what v^a is, whether gamma persists), as nested overrides of :class:`Config`.
#: ``v2`` is the package default (the primary world); ``literal`` is the first version's world;
#: ``inflight`` is v2 with conflicts that arise in flight at every threshold (D87).
WORLDS: dict[str, dict[str, Any]] = {
    "v2": {"env": {"corridor": {"lane_gap_m": 350.0},
                   "dynamics": {"velocity_model": "commanded", "gamma_model": "pulse"}}},
    "literal": {"env": {"corridor": {"lane_gap_m": 0.0},
                        "dynamics": {"velocity_model": "state", "gamma_model": "hold"}}},
    # D87: world v2's corridor (cruise and passing lanes, both directions,
    # the vertical pulse that lets an aircraft leave its layer) with the overtaking speed
    # spread of D60 and traffic that starts separated (D85), so that every LOS arises in
    # flight; at most 12 aircraft per type in training (the largest test density's count:
    # 13 or more per type do not start separated at s = 350 m in four 2 km lanes)
    "inflight": {"env": {"corridor": {"lane_gap_m": 350.0},
                         "dynamics": {"velocity_model": "commanded", "gamma_model": "pulse"},
                         "traffic": {"start_separated": True, "speed_factor_min": 0.7,
                                     "speed_factor_max": 1.3, "train_count_max": 12}}},
}


def world_overrides(name: str) -> dict[str, Any]:
    """The nested config overrides of world ``name`` (a fresh copy of :data:`WORLDS`)."""
    import copy

    if name not in WORLDS:
        raise ConfigError(f"unknown world {name!r}; allowed: {sorted(WORLDS)}")
    return copy.deepcopy(WORLDS[name])


def world_config(name: str = "v2", surveillance: str = "paper", base: Config | None = None
                 ) -> Config:
    """``base`` (default: the package defaults) in world ``name`` under surveillance preset
    ``surveillance``: the presets compose, world x surveillance (model §18)."""
    base = base if base is not None else Config()
    cfg = Config.from_dict(world_overrides(name), base=base, path=f"world {name}")
    return cfg.replace(env=apply_surveillance(cfg.env, surveillance))


IDEAL_SURVEILLANCE = SurveillanceConfig(
    sigma_pos_self_m=0.0, sigma_pos_neighbor_m=0.0, sigma_speed_mps=0.0, sigma_heading_deg=0.0,
    sigma_gamma_deg=0.0, sigma_energy_rel=0.0, tau_max_s=0.0, p_dropout=0.0,
)
PRESETS: dict[str, SurveillanceConfig] = {"paper": SurveillanceConfig(),
                                          "ideal": IDEAL_SURVEILLANCE}


#: The degradation axis (D88): the paper preset, then four levels of
#: neighbour position noise (25-100 m), delay (tau_max 1-5 s), independent dropout and
#: Gilbert-Elliott burst dropout, ending near half the neighbour entries dropped
#: (1 - (1 - 0.35)(1 - 0.25) = 0.51). Evaluation only: policies are not retrained on them
#: (:func:`aamrepro.evaluation.degradation.cost_curve`). Velocity and energy noise stay the
#: paper's.
DEGRADATION_LEVELS: dict[str, SurveillanceConfig] = {
    "paper": SurveillanceConfig(),
    "degraded-1": SurveillanceConfig(sigma_pos_self_m=10.0, sigma_pos_neighbor_m=25.0,
                                     tau_max_s=1.0, p_dropout=0.10, burst_dropout_rate=0.05,
                                     burst_length_steps=3.0),
    "degraded-2": SurveillanceConfig(sigma_pos_self_m=20.0, sigma_pos_neighbor_m=50.0,
                                     tau_max_s=2.0, p_dropout=0.20, burst_dropout_rate=0.10,
                                     burst_length_steps=4.0),
    "degraded-3": SurveillanceConfig(sigma_pos_self_m=30.0, sigma_pos_neighbor_m=75.0,
                                     tau_max_s=3.5, p_dropout=0.30, burst_dropout_rate=0.15,
                                     burst_length_steps=6.0),
    "degraded-4": SurveillanceConfig(sigma_pos_self_m=40.0, sigma_pos_neighbor_m=100.0,
                                     tau_max_s=5.0, p_dropout=0.35, burst_dropout_rate=0.25,
                                     burst_length_steps=8.0),
}


def degradation_level(name: str) -> SurveillanceConfig:
    """The surveillance settings of degradation level ``name`` (:data:`DEGRADATION_LEVELS`)."""
    if name not in DEGRADATION_LEVELS:
        raise ConfigError(f"unknown degradation level {name!r}; allowed: "
                          f"{list(DEGRADATION_LEVELS)}")
    return DEGRADATION_LEVELS[name]


def surveillance_preset(name: str) -> SurveillanceConfig:
    """The observation-degradation settings of preset ``name`` (``paper`` or ``ideal``)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown surveillance preset {name!r}; allowed: {sorted(PRESETS)}")
    return PRESETS[name]


def apply_surveillance(env: EnvConfig, name: str) -> EnvConfig:
    """``env`` under surveillance preset ``name`` (decision D33).

    ``paper`` returns ``env`` unchanged: its configured ``env.surveillance`` (whose defaults
    are the degraded settings of model §5) is kept. ``ideal`` returns ``env`` with
    :data:`IDEAL_SURVEILLANCE` (no observation degradation).
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown surveillance preset {name!r}; allowed: {sorted(PRESETS)}")
    if name == "ideal":
        return env.replace(surveillance=IDEAL_SURVEILLANCE)
    return env


def validate(cfg: Any) -> Any:
    """Re-run every check of ``cfg`` (construction already validates; this is for clarity)."""
    return dataclasses.replace(cfg)


#: Fields added after the first keyed runs existed (model §19), with their defaults, which are
#: the paper's readings. :func:`without_later_defaults` leaves them out of a config dict while
#: they hold these values, so that the run key (aamrepro.orchestration.studies.run_key) and the
#: config recorded in policy files and checkpoints of a run that does not use them are those of the
#: code before they existed: its finished runs are found and its files stay bit-identical.
LATER_FIELDS: dict[str, Any] = {
    "env.exit_continues": False, "env.reward.maneuver_cost": 0.0, "dqn.double_q": False,
    "dqn.loss": "mse", "dqn.huber_delta": 1.0, "dqn.n_step": 1, "env.reward.progress": False,
    # the separated start, the LOS volume and the burst dropout (D85, D86, D88)
    "env.traffic.start_separated": False, "env.safety.volume": "sphere",
    "env.safety.vertical_band_m": 150.0, "env.surveillance.burst_dropout_rate": 0.0,
    "env.surveillance.burst_length_steps": 4.0,
}


def without_later_defaults(data: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of the nested config dict ``data`` (``Config.to_dict()``) without the
    :data:`LATER_FIELDS` that hold their default."""
    import copy

    out = copy.deepcopy(dict(data))
    for dotted, default in LATER_FIELDS.items():
        *parents, leaf = dotted.split(".")
        node: Any = out
        for key in parents:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf in node and node[leaf] == default and \
                type(node[leaf]) is type(default):
            del node[leaf]
    return out


def with_later_defaults(data: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`without_later_defaults`: a copy of ``data`` in which every
    :data:`LATER_FIELDS` entry that a recorded config lacks holds its default (a run recorded
    before the field existed, or at its default, was made under that default)."""
    import copy

    out = copy.deepcopy(dict(data))
    for dotted, default in LATER_FIELDS.items():
        *parents, leaf = dotted.split(".")
        node: Any = out
        for key in parents:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf not in node:
            node[leaf] = default
    return out


def describe(cfg: Any = None, prefix: str = "") -> list[tuple[str, Any, str, str, str]]:
    """(dotted name, value, doc, source, allowed range) for every leaf field of ``cfg``."""
    cfg = cfg if cfg is not None else Config()
    rows: list[tuple[str, Any, str, str, str]] = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            rows.extend(describe(v, prefix=name + "."))
        else:
            rows.append((name, v, f.metadata.get("doc", ""), f.metadata.get("src", ""),
                         _range_text(f.metadata)))
    return rows
