"""Studies declared once (model §18): validation, layering of configs, run keys."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from aamrepro.config import ConfigError
from aamrepro.orchestration.studies import (
    Study,
    load_studies,
    run_index,
    run_key,
    study_config,
    study_runs,
    training_config,
    unique_runs,
)
from aamrepro.params import load_config

BASE = {"env": {"horizon": 8, "corridor": {"lane_gap_m": 10.0}},
        "dqn": {"lr": 5e-4, "learning_starts": 16, "batch_size": 16},
        "train": {"episodes": 6, "checkpoint_every": 3},
        "pipeline": {"shielded": False}, "atlas": {"whatever": 1}}


def write(tmp: Path, studies: object, **extra: object) -> Path:
    p = tmp / "params.yaml"
    p.write_text(yaml.safe_dump({**BASE, **extra, "studies": studies}, sort_keys=False))
    return p


def good() -> dict:
    return {"primary": {"title": "Primary", "world": "v2", "seeds": [1, 2, 3]},
            "literal": {"title": "Literal", "world": "literal", "seeds": [1]}}


def test_load_studies_reads_the_block(tmp_path: Path) -> None:
    st = load_studies(write(tmp_path, good()))
    assert list(st) == ["primary", "literal"]
    assert st["primary"] == Study("primary", "Primary", "v2", {}, (1, 2, 3))
    assert st["literal"].world == "literal" and st["literal"].seeds == (1,)


@pytest.mark.parametrize("change, words", [
    ({"world": "v3"}, ["'primary'", "world", "'v3'", "['inflight', 'literal', 'v2']"]),
    ({"overrides": {"dqn": {"no_such_knob": 1}}}, ["'primary'", "no_such_knob", "allowed keys"]),
    ({"overrides": {"env": {"corridor": {"lane_gap_m": -5.0}}}},
     ["'primary'", "lane_gap_m", "allowed range"]),
    ({"overrides": {"pipeline": {"x": 1}}}, ["'primary'", "pipeline"]),
    ({"overrides": {"train": {"seed": 3}}}, ["'primary'", "train.seed", "seeds"]),
    ({"seeds": []}, ["'primary'", "seeds", "empty"]),
    ({"seeds": [1, 1]}, ["'primary'", "seeds", "repeats [1]"]),
    ({"seeds": [-1]}, ["'primary'", "seeds", "negative"]),
    ({"seeds": [1.5]}, ["'primary'", "seeds", "not an integer"]),
    ({"seeds": 3}, ["'primary'", "seeds", "list"]),
    ({"colour": "red"}, ["'primary'", "colour", "allowed keys", "overrides"]),
])
def test_bad_study_blocks_name_the_study_and_field(tmp_path: Path, change: dict,
                                                   words: list[str]) -> None:
    studies = good()
    studies["primary"] = {**studies["primary"], **change}
    with pytest.raises(ConfigError) as err:
        load_studies(write(tmp_path, studies))
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_missing_world_and_bad_names_and_empty_block(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="'primary'.*missing key 'world'"):
        load_studies(write(tmp_path, {"primary": {"seeds": [1]}}))
    for name in ("Primary", "1st", "no-landing", "a b"):
        with pytest.raises(ConfigError, match=r"study name .* is not allowed.*\[a-z\]"):
            load_studies(write(tmp_path, {name: {"world": "v2", "seeds": [1]}}))
    with pytest.raises(ConfigError, match="non-empty mapping"):
        load_studies(write(tmp_path, {}))
    with pytest.raises(ConfigError, match="no top-level 'atlas2' block"):
        load_studies(write(tmp_path, good()), block="atlas2")


def test_study_config_layers_base_world_study_seed(tmp_path: Path) -> None:
    studies = good()
    studies["narrow"] = {"world": "v2", "seeds": [7],
                         "overrides": {"env": {"corridor": {"lane_gap_m": 50.0}},
                                       "dqn": {"allowed_actions": [0, 1, 2, 3]}}}
    p = write(tmp_path, studies)
    base = load_config(p)  # the non-config blocks pipeline / studies / atlas are skipped
    assert base.env.corridor.lane_gap_m == 10.0 and base.dqn.lr == 5e-4
    st = load_studies(p)
    prim = study_config(p, st["primary"])
    assert prim.env.corridor.lane_gap_m == 350.0  # world v2 beats the params base
    assert prim.env.dynamics.velocity_model == "commanded" and prim.dqn.lr == 5e-4
    assert prim.train.seed == base.train.seed  # no seed given: the params value
    lit = study_config(p, "literal", seed=1)
    assert lit.env.corridor.lane_gap_m == 0.0 and lit.env.dynamics.gamma_model == "hold"
    narrow = study_config(p, st["narrow"], seed=7)
    assert narrow.env.corridor.lane_gap_m == 50.0  # the study beats its world
    assert narrow.env.dynamics.velocity_model == "commanded"  # world values it does not touch
    assert narrow.dqn.allowed_actions == (0, 1, 2, 3) and narrow.dqn.lr == 5e-4
    assert narrow.train.seed == 7 and narrow.env.horizon == 8
    with pytest.raises(ConfigError, match="unknown study 'nope'"):
        study_config(p, "nope")


def test_study_config_is_the_one_builder(tmp_path: Path) -> None:
    """study_config builds every run's config: no study (the params file, or the defaults),
    and ``overrides`` laid over a study's config after the seed (what notebooks pass)."""
    from aamrepro.config import Config
    from aamrepro.orchestration.prologue import notebook_config

    p = write(tmp_path, good())
    assert study_config(None) == Config()
    assert study_config(p) == load_config(p)
    assert study_config(p, overrides={"dqn": {"lr": 1e-3}}).dqn.lr == 1e-3
    cfg = study_config(p, "literal", seed=1, overrides={"train": {"seed": 9, "episodes": 4}})
    assert cfg.train.seed == 9 and cfg.train.episodes == 4  # overrides come last
    assert cfg.env.dynamics.gamma_model == "hold"
    with pytest.raises(ConfigError, match="needs a params_file"):
        study_config(None, "primary")
    with pytest.raises(ConfigError, match="lr"):
        study_config(p, "primary", overrides={"dqn": {"lr": -1.0}})
    nb, pipe = notebook_config(p, {"pipeline": {"ray": False}, "train": {"episodes": 4}},
                               study="primary", seed=2)
    assert nb == study_config(p, "primary", 2, overrides={"train": {"episodes": 4}})
    assert pipe == {"shielded": False, "ray": False}


def test_same_config_and_seed_share_one_run(tmp_path: Path) -> None:
    studies = good()
    # same world and seed; overrides that do not change the numbers, or restate the world
    studies["twin"] = {"world": "v2", "seeds": [2, 9],
                       "overrides": {"train": {"checkpoint_every": 1, "torch_threads": 4},
                                     "evaluate": {"episodes": 3},
                                     "env": {"corridor": {"lane_gap_m": 350.0}}}}
    p = write(tmp_path, studies)
    specs = study_runs(p)
    assert [(s.study, s.seed) for s in specs] == [("primary", 1), ("primary", 2), ("primary", 3),
                                                  ("literal", 1), ("twin", 2), ("twin", 9)]
    keys = {(s.study, s.seed): s.key for s in specs}
    assert keys[("twin", 2)] == keys[("primary", 2)]
    assert len(set(keys.values())) == 5
    groups = unique_runs(specs)
    assert [s.study for s in groups[keys[("primary", 2)]]] == ["primary", "twin"]
    assert keys[("literal", 1)] != keys[("primary", 1)]
    assert run_index(specs)["twin"] == {"2": keys[("primary", 2)], "9": keys[("twin", 9)]}
    # the trained config's files do not depend on which sharing study came first
    a, b = (training_config(s.cfg) for s in groups[keys[("primary", 2)]])
    assert a.to_dict()["evaluate"] == b.to_dict()["evaluate"]
    assert a.train.torch_threads == b.train.torch_threads == 1


def test_run_key_covers_what_changes_the_numbers(tmp_path: Path) -> None:
    cfg = study_config(write(tmp_path, good()), "primary", seed=1)
    key = run_key(cfg)
    assert len(key) == 12 and int(key, 16) >= 0 and run_key(cfg) == key
    same = [cfg.replace(train=cfg.train.replace(checkpoint_every=7, torch_threads=3)),
            cfg.replace(evaluate=cfg.evaluate.replace(episodes=2))]
    assert all(run_key(c) == key for c in same)
    differ = [cfg.replace(train=cfg.train.replace(seed=2)),
              cfg.replace(train=cfg.train.replace(episodes=7)),
              cfg.replace(train=cfg.train.replace(surveillance="ideal")),
              cfg.replace(dqn=cfg.dqn.replace(lr=1e-3)),
              cfg.replace(env=cfg.env.replace(horizon=9))]
    assert len({run_key(c) for c in differ} | {key}) == len(differ) + 1


def test_data_layout_names_the_folders_and_files(tmp_path: Path) -> None:
    """aamrepro.orchestration.layout is the one home of the folder names (issue 17)."""
    import ast

    from aamrepro.orchestration import layout

    assert layout.dqn_eval_name(42) == "dqn_s42"
    assert layout.dqn_eval_name(7, "ideal") == "dqn_s7_ideal"
    assert layout.dqn_eval_name(42, policy="dqn_shielded") == "dqn_shielded_s42"
    with pytest.raises(ValueError, match="allowed: dqn, dqn_shielded"):
        layout.dqn_eval_name(42, policy="geometric")
    with pytest.raises(ValueError, match="allowed: paper, ideal"):
        layout.dqn_eval_name(1, "noisy")
    assert layout.eval_dir(tmp_path, "primary", "maintain") == tmp_path / "primary/eval/maintain"
    assert layout.world_dir("data", "literal") == Path("data/literal/world")
    uav, evtol = layout.policy_files(tmp_path)
    assert (uav.parent, uav.name, evtol.name) == (tmp_path, "policy_uav.pt", "policy_evtol.pt")
    # the files training writes (read from the source: aamrepro.learn.train imports torch)
    src = (Path(__file__).parents[1] / "aamrepro/learn/train.py").read_text()
    node = next(n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.AnnAssign)
                and getattr(n.target, "id", "") == "OUTPUT_FILES")
    written = ast.literal_eval(node.value)
    assert layout.POLICY_FILES == (written["policy_uav"], written["policy_evtol"])
