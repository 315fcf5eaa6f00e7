"""Tests of aamrepro.config: defaults, presets, loading, validation errors, self-documentation."""

from __future__ import annotations

import dataclasses
import math

import pytest
import yaml

from aamrepro.config import (
    EVTOL,
    IDEAL_SURVEILLANCE,
    PRESETS,
    UAV,
    Config,
    ConfigError,
    CorridorConfig,
    EnvConfig,
    ProcessNoiseConfig,
    SafetyConfig,
    SurveillanceConfig,
    describe,
    validate,
)
from aamrepro.params import load_config


# ------------------------------------------------------------------------------------------
# defaults
# ------------------------------------------------------------------------------------------
def test_defaults_build_with_paper_and_spec_values():
    cfg = Config()
    env = cfg.env
    assert isinstance(env, EnvConfig)
    # paper values
    assert env.corridor.length_m == 2000.0
    assert env.corridor.lane_width_m == 50.0
    assert env.corridor.lane_height_m == 50.0
    assert env.corridor.uav_layer_z_m == 150.0
    assert env.corridor.evtol_layer_z_m == 450.0
    assert env.uav.nominal_speed_mps == 7.0
    assert env.evtol.nominal_speed_mps == 26.0
    assert env.uav.bank_angle_deg == 20.0
    assert env.evtol.bank_angle_deg == 15.0
    assert env.uav.gamma_max_deg == 10.0
    assert env.evtol.gamma_max_deg == 15.0
    assert env.uav.gamma_step_deg == -3.0
    assert env.evtol.gamma_step_deg == 3.0
    assert env.dynamics.dt_s == 1.0
    assert env.dynamics.speed_rates == (-0.05, -0.10, -0.15, -0.20, 0.05, 0.10, 0.15, 0.20)
    assert env.process_noise.drag_coef == 0.01
    assert env.safety.d_col_m == 10.0
    assert (env.safety.train_dmin_min_m, env.safety.train_dmin_max_m) == (150.0, 350.0)
    assert env.sensing.k_neighbors == 3
    assert env.sensing.r_local_m == 1500.0
    assert env.sensing.include_separation is False
    assert env.surveillance.tau_max_s == 0.5
    assert env.surveillance.p_dropout == 0.05
    assert (env.traffic.train_count_min, env.traffic.train_count_max) == (4, 18)
    assert env.horizon == 50
    r = env.reward
    assert (r.w_alignment, r.in_lane, r.out_of_lane, r.los_penalty, r.collision_penalty) == (
        1.5, 0.2, -1.0, 10.0, 30.0)
    # model §5/§6 assumptions
    assert env.process_noise.sigma_wind_mps == 0.5
    assert env.process_noise.sigma_actuator == 0.02
    assert env.process_noise.sigma_model_mps == 0.1
    assert env.uav.mass_kg == 4.9 and env.uav.n_rotors == 4
    assert env.evtol.mass_kg == 600.0 and env.evtol.n_rotors == 16
    # learner
    assert cfg.dqn.hidden == (128, 128) and cfg.dqn.n_actions == 14
    assert cfg.train.seed == 42 and cfg.train.episodes == 20_000
    assert len(cfg.evaluate.densities) * len(cfg.evaluate.separations_m) == 90


def test_default_airframes_are_the_module_constants():
    env = EnvConfig()
    assert env.uav == UAV and env.uav.name == "uav"
    assert env.evtol == EVTOL and env.evtol.name == "evtol"


def test_config_is_frozen():
    cfg = Config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.env.corridor.length_m = 1.0  # type: ignore[misc]


def test_to_dict_from_dict_round_trip():
    cfg = Config()
    assert Config.from_dict(cfg.to_dict()) == cfg
    assert validate(cfg) == cfg


# ------------------------------------------------------------------------------------------
# presets
# ------------------------------------------------------------------------------------------
# burst_length_steps is the shape of the burst dropout, not a degradation (its rate is, D88)
OBS_DEGRADATIONS = [f.name for f in dataclasses.fields(SurveillanceConfig)
                    if f.name != "burst_length_steps"]


def test_paper_preset_is_degraded_default():
    cfg = Config.preset("paper")
    assert cfg.env.surveillance == SurveillanceConfig()
    assert cfg.env.surveillance.sigma_pos_self_m == 5.0
    assert cfg.env.surveillance.sigma_pos_neighbor_m == 10.0
    assert cfg.env.surveillance.p_dropout == 0.05
    assert cfg == Config()


def test_ideal_preset_zeroes_every_observation_degradation_only():
    cfg = Config.preset("ideal")
    surv = cfg.env.surveillance
    assert surv == IDEAL_SURVEILLANCE == PRESETS["ideal"]
    assert OBS_DEGRADATIONS  # the fields exist
    for name in OBS_DEGRADATIONS:
        assert getattr(surv, name) == 0.0, name
    # process noise is not an observation degradation: unchanged
    assert cfg.env.process_noise == ProcessNoiseConfig()
    assert cfg.env.process_noise.sigma_wind_mps == 0.5
    # nothing else changes
    assert cfg.env.replace(surveillance=SurveillanceConfig()) == EnvConfig()
    assert cfg.dqn == Config().dqn


def test_unknown_preset_raises():
    with pytest.raises(ConfigError, match="foggy"):
        Config.preset("foggy")


# ------------------------------------------------------------------------------------------
# from_dict / load_config
# ------------------------------------------------------------------------------------------
def test_from_dict_overrides_only_given_keys():
    cfg = Config.from_dict({"env": {"corridor": {"length_m": 2500}, "horizon": 30},
                            "dqn": {"lr": 1e-3}})
    assert cfg.env.corridor.length_m == 2500.0
    assert isinstance(cfg.env.corridor.length_m, float)  # int coerced to float
    assert cfg.env.horizon == 30
    assert cfg.dqn.lr == 1e-3
    assert cfg.env.corridor.lane_width_m == 50.0
    assert cfg.env.uav == UAV
    assert cfg.train == Config().train
    # lists from YAML become tuples
    cfg = Config.from_dict({"evaluate": {"densities": [4, 8]}})
    assert cfg.evaluate.densities == (4, 8)


def test_from_dict_none_and_empty_give_defaults():
    assert Config.from_dict(None) == Config()
    assert Config.from_dict({}) == Config()


def test_load_config_from_yaml(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({
        "env": {"surveillance": {"p_dropout": 0.2, "tau_max_s": 0.0},
                "sensing": {"include_separation": True}},
        "train": {"episodes": 100, "surveillance": "ideal"},
    }))
    cfg = load_config(p)
    assert cfg.env.surveillance.p_dropout == 0.2
    assert cfg.env.surveillance.tau_max_s == 0.0
    assert cfg.env.sensing.include_separation is True
    assert cfg.train.episodes == 100
    assert cfg.train.surveillance == "ideal"
    assert cfg.env.corridor == CorridorConfig()


def test_load_config_section_and_empty_file(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({"pipeline": {"out": "runs"},
                                 "aamrepro": {"env": {"horizon": 20}}}))
    assert load_config(p, section="aamrepro").env.horizon == 20
    with pytest.raises(ConfigError, match="section 'nope'"):
        load_config(p, section="nope")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['aamrepro'\]"):
        load_config(p)  # 'pipeline' is skipped (NON_CONFIG_KEYS); other unknown keys are not
    both = tmp_path / "both.yaml"
    both.write_text(yaml.safe_dump({"pipeline": {"out": "runs"}, "env": {"horizon": 7}}))
    assert load_config(both).env.horizon == 7
    assert load_config(both, overrides={"env": {"horizon": 9}}).env.horizon == 9
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_config(empty) == Config()


def test_load_config_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")


def test_load_config_invalid_value_names_file_and_field(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("env:\n  surveillance:\n    p_dropout: 1.5\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    msg = str(err.value)
    assert "bad.yaml" in msg and "p_dropout" in msg and "[0, 1]" in msg


# ------------------------------------------------------------------------------------------
# validation: every kind of invalid value
# ------------------------------------------------------------------------------------------
INVALID = [
    # non-positive sizes and speeds
    ("length_zero", {"env": {"corridor": {"length_m": 0}}}, ["length_m", "(0, inf)"]),
    ("width_negative", {"env": {"corridor": {"lane_width_m": -5}}}, ["lane_width_m", "(0, inf)"]),
    ("height_zero", {"env": {"corridor": {"lane_height_m": 0.0}}}, ["lane_height_m", "(0, inf)"]),
    ("uav_speed_negative", {"env": {"uav": {"nominal_speed_mps": -1}}},
     ["nominal_speed_mps", "(0, inf)"]),
    ("evtol_speed_zero", {"env": {"evtol": {"nominal_speed_mps": 0}}},
     ["nominal_speed_mps", "(0, inf)"]),
    ("dt_zero", {"env": {"dynamics": {"dt_s": 0}}}, ["dt_s", "(0, 3]"]),
    ("r_local_zero", {"env": {"sensing": {"r_local_m": 0}}}, ["r_local_m", "(0, inf)"]),
    ("k_zero", {"env": {"sensing": {"k_neighbors": 0}}}, ["k_neighbors", "[1, inf)"]),
    ("horizon_zero", {"env": {"horizon": 0}}, ["horizon", "[1, inf)"]),
    ("mass_zero", {"env": {"uav": {"mass_kg": 0}}}, ["mass_kg", "(0, inf)"]),
    ("sigma_negative", {"env": {"process_noise": {"sigma_wind_mps": -0.1}}},
     ["sigma_wind_mps", "[0, inf)"]),
    ("batch_zero", {"dqn": {"batch_size": 0}}, ["batch_size", "[1, inf)"]),
    # D_col >= D_min
    ("dcol_200", {"env": {"safety": {"d_col_m": 200}}}, ["d_col_m", "150"]),
    ("dcol_equal", {"env": {"safety": {"d_col_m": 150}}}, ["d_col_m", "150"]),
    ("dmin_below_dcol", {"env": {"safety": {"train_dmin_min_m": 5, "train_dmin_max_m": 350}}},
     ["d_col_m", "train_dmin_min_m"]),
    ("dmin_order", {"env": {"safety": {"train_dmin_min_m": 400}}},
     ["train_dmin_min_m", "train_dmin_max_m"]),
    # probabilities outside [0, 1]
    ("dropout_above", {"env": {"surveillance": {"p_dropout": 1.5}}}, ["p_dropout", "[0, 1]"]),
    ("dropout_below", {"env": {"surveillance": {"p_dropout": -0.01}}}, ["p_dropout", "[0, 1]"]),
    ("gamma_above", {"dqn": {"gamma": 1.01}}, ["gamma", "[0, 1]"]),
    ("eps_above", {"dqn": {"eps_start": 2}}, ["eps_start", "[0, 1]"]),
    ("energy_ratio_zero", {"env": {"traffic": {"energy_ratio_min": 0}}},
     ["energy_ratio_min", "(0, 1]"]),
    ("drag_one", {"env": {"process_noise": {"drag_coef": 1.0}}}, ["drag_coef", "[0, 1)"]),
    # other ranges and cross-field rules
    ("lat_range", {"env": {"corridor": {"entry_lat_deg": 91}}}, ["entry_lat_deg", "[-90, 90]"]),
    ("bank_range", {"env": {"uav": {"bank_angle_deg": 90}}}, ["bank_angle_deg", "(0, 89]"]),
    ("count_order", {"env": {"traffic": {"train_count_min": 10, "train_count_max": 5}}},
     ["train_count_min", "train_count_max"]),
    ("speed_bounds_order", {"env": {"dynamics": {"speed_min_factor": 2.0}}},
     ["speed_min_factor", "speed_max_factor"]),
    ("speed_rates_len", {"env": {"dynamics": {"speed_rates": [0.1] * 7}}},
     ["speed_rates", "8"]),
    ("speed_rate_range", {"env": {"dynamics": {"speed_rates": [-1.5] + [0.1] * 7}}},
     ["speed_rates[0]", "[-0.99, 10]"]),
    ("nan", {"env": {"corridor": {"length_m": float("nan")}}}, ["length_m", "finite"]),
    ("inf", {"env": {"uav": {"nominal_speed_mps": math.inf}}}, ["nominal_speed_mps", "finite"]),
    ("choice", {"train": {"surveillance": "foggy"}}, ["surveillance", "'paper'", "'ideal'"]),
    ("n_actions", {"dqn": {"n_actions": 6}}, ["n_actions", "14"]),
    ("airframe_name", {"env": {"uav": {"name": "evtol"}}}, ["uav.name"]),
    # unknown keys, top-level and nested
    ("unknown_top", {"bogus": 1}, ["bogus", "allowed keys", "env"]),
    ("unknown_env", {"env": {"horizonn": 5}}, ["horizonn", "Config.env", "horizon"]),
    ("unknown_nested", {"env": {"corridor": {"lenght_m": 1}}},
     ["lenght_m", "Config.env.corridor", "length_m"]),
    ("unknown_deep", {"env": {"uav": {"colour": "red"}}}, ["colour", "Config.env.uav"]),
    # wrong types
    ("str_for_number", {"env": {"corridor": {"length_m": "long"}}},
     ["length_m", "wrong type", "number"]),
    ("str_for_int", {"env": {"horizon": "50"}}, ["horizon", "wrong type", "integer"]),
    ("float_for_int", {"env": {"horizon": 2.5}}, ["horizon", "wrong type", "integer"]),
    ("float_for_int_tuple", {"evaluate": {"densities": [4, 5.5]}},
     ["densities[1]", "integer"]),
    ("bool_for_number", {"env": {"corridor": {"length_m": True}}},
     ["length_m", "wrong type", "number"]),
    ("bool_for_int", {"env": {"horizon": True}}, ["horizon", "wrong type", "integer"]),
    ("str_for_bool", {"env": {"sensing": {"include_separation": "yes"}}},
     ["include_separation", "wrong type", "true/false"]),
    ("number_for_bool", {"env": {"reward": {"valid_exit_in_lane": 1}}},
     ["valid_exit_in_lane", "true/false"]),
    ("number_for_str", {"train": {"surveillance": 3}}, ["surveillance"]),
    ("scalar_for_tuple", {"evaluate": {"densities": 4}}, ["densities", "sequence"]),
    ("scalar_for_section", {"env": 5}, ["Config.env", "mapping"]),
    ("list_for_section", {"env": {"corridor": [1, 2]}}, ["Config.env.corridor", "mapping"]),
]


@pytest.mark.parametrize(("data", "needles"), [c[1:] for c in INVALID],
                         ids=[c[0] for c in INVALID])
def test_invalid_values_raise_config_error_naming_field_and_range(data, needles):
    with pytest.raises(ConfigError) as err:
        Config.from_dict(data)
    msg = str(err.value)
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


def test_direct_construction_validates_too():
    with pytest.raises(ConfigError, match=r"CorridorConfig\.length_m.*\(0, inf\)"):
        CorridorConfig(length_m=0.0)
    with pytest.raises(ConfigError, match=r"SurveillanceConfig\.p_dropout.*\[0, 1\]"):
        SurveillanceConfig(p_dropout=1.5)
    with pytest.raises(ConfigError, match="d_col_m"):
        SafetyConfig(d_col_m=200.0)
    with pytest.raises(ConfigError, match="unknown preset|unknown surveillance preset"):
        Config.preset("none")


def test_boundary_values_are_accepted():
    # closed bounds are admissible
    cfg = Config.from_dict({"env": {"surveillance": {"p_dropout": 0.0}}})
    assert cfg.env.surveillance.p_dropout == 0.0
    cfg = Config.from_dict({"env": {"surveillance": {"p_dropout": 1.0}}})
    assert cfg.env.surveillance.p_dropout == 1.0
    cfg = Config.from_dict({"env": {"safety": {"d_col_m": 149.9}}})
    assert cfg.env.safety.d_col_m == 149.9


def test_integral_float_for_int_is_coerced():
    """A YAML ``50.0`` for an integer field is accepted as 50 (only non-integral floats fail)."""
    cfg = Config.from_dict({"env": {"horizon": 3.0}})
    assert cfg.env.horizon == 3 and isinstance(cfg.env.horizon, int)


# ------------------------------------------------------------------------------------------
# describe
# ------------------------------------------------------------------------------------------
def _leaves(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_leaves(v, prefix + k + "."))
        else:
            out[prefix + k] = v
    return out


def test_describe_covers_every_leaf_with_doc_and_source():
    cfg = Config()
    rows = describe(cfg)
    names = [r[0] for r in rows]
    assert len(names) == len(set(names))
    leaves = _leaves(cfg.to_dict())
    assert set(names) == set(leaves)
    for name, value, doc, src, allowed in rows:
        assert doc.strip(), f"{name} has no doc"
        assert src.strip(), f"{name} has no source"
        assert allowed.strip(), f"{name} has no range text"
        leaf = leaves[name]
        assert (list(value) if isinstance(value, tuple) else value) == leaf, name
    by_name = {r[0]: r for r in rows}
    assert by_name["env.surveillance.p_dropout"][3] == "P eq:dropout_probability"
    assert by_name["env.surveillance.p_dropout"][4] == "[0, 1]"
    assert by_name["env.corridor.length_m"][4] == "(0, inf)"
    assert "[A]" in by_name["env.process_noise.sigma_wind_mps"][3]
    assert by_name["train.surveillance"][4] == "one of 'paper', 'ideal'"


def test_describe_defaults_to_config():
    assert describe() == describe(Config())
