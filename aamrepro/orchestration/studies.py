"""Studies declared once in a params file (model §18): a world, policy options, training seeds.

A *study* (model §18) is a world (``v2``, ``literal``: :data:`aamrepro.config.WORLDS`) plus
config overrides (e.g. ``dqn.allowed_actions``, ``env.corridor.lane_gap_m``) plus a set of
training seeds. A params YAML declares them in a top-level block (default ``studies:``)::

    studies:
      primary:
        title: "World v2, all 14 actions"
        world: v2
        overrides: {}
        seeds: [42, 43, 44]
      no_landing:
        title: "World v2, landing actions not allowed"
        world: v2
        overrides: {dqn: {allowed_actions: [0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13]}}
        seeds: [42]

A study's config is layered (:func:`study_config`): the params file's config sections
< the world's overrides < the study's overrides < ``train.seed``. Each training run is keyed by
:func:`run_key`, a hash of exactly what determines its numbers, so two studies with the same
config and seed share one run (:func:`study_runs`, :func:`unique_runs`); the runs themselves are
trained by :mod:`aamrepro.orchestration.runner`. No study name appears in library code.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aamrepro.config import (
    WORLDS,
    AnalysisConfig,
    Config,
    ConfigError,
    EvalConfig,
    without_later_defaults,
    world_overrides,
)
from aamrepro.params import load_config, merge_params, read_params

__all__ = ["Study", "RunSpec", "STUDY_KEYS", "NAME_PATTERN", "KEY_EXCLUDED_TRAIN_FIELDS",
           "load_studies", "study_config", "training_config", "run_key", "study_runs",
           "unique_runs", "run_index"]

#: The keys of one study block (``title`` defaults to the study's name, ``overrides`` to {}).
STUDY_KEYS: tuple[str, ...] = ("title", "world", "overrides", "seeds")
#: Study names are folder names (``data/<study>/...``): lower case, digits, underscores.
NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]*")
#: ``train`` fields left out of :func:`run_key` because they do not change a run's numbers:
#: ``checkpoint_every`` only sets how often the (bit-identical, see aamrepro.learn.train)
#: checkpoint is written; ``torch_threads`` is an execution setting that the runner fixes to 1
#: in every run (:func:`training_config`), so every keyed run is computed with one thread
#: whatever the study asked for, and a study that sets it must not get a second run.
KEY_EXCLUDED_TRAIN_FIELDS: frozenset[str] = frozenset({"checkpoint_every", "torch_threads"})
_KEY_FORMAT = 1  # bump when the meaning of a key changes


@dataclass(frozen=True)
class Study:
    """One study of model §18: a world, nested config overrides and training seeds."""

    name: str
    title: str
    world: str
    overrides: Mapping[str, Any] = field(hash=False)
    seeds: tuple[int, ...]


@dataclass(frozen=True)
class RunSpec:
    """One training run of one study: ``cfg`` is :func:`study_config` with ``seed``; ``key``
    is its :func:`run_key` (shared by every study whose config and seed give the same run)."""

    study: str
    seed: int
    key: str
    cfg: Config = field(repr=False, hash=False, compare=False)


# --------------------------------------------------------------------------------------------
# Reading and validating the block
# --------------------------------------------------------------------------------------------
def _seeds(name: str, value: Any) -> tuple[int, ...]:
    where = f"study {name!r}: seeds"
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where} = {value!r} must be a list of non-negative integers")
    if not value:
        raise ConfigError(f"{where} is empty; give at least one training seed (a non-negative "
                          "integer)")
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int):
            raise ConfigError(f"{where}: {s!r} is not an integer; seeds are non-negative "
                              "integers")
        if s < 0:
            raise ConfigError(f"{where}: {s} is negative; allowed range [0, inf)")
    dup = sorted({s for s in value if list(value).count(s) > 1})
    if dup:
        raise ConfigError(f"{where} = {list(value)} repeats {dup}; each seed once")
    return tuple(int(s) for s in value)


def _study(name: Any, block: Any, where: str) -> Study:
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise ConfigError(f"{where}: study name {name!r} is not allowed; names match "
                          f"{NAME_PATTERN.pattern} (they are folder names)")
    if not isinstance(block, Mapping):
        raise ConfigError(f"study {name!r} must be a mapping with keys {list(STUDY_KEYS)}, got "
                          f"{type(block).__name__}")
    unknown = sorted(set(block) - set(STUDY_KEYS))
    if unknown:
        raise ConfigError(f"study {name!r}: unknown key(s) {unknown}; allowed keys: "
                          f"{sorted(STUDY_KEYS)}")
    for required in ("world", "seeds"):
        if required not in block:
            raise ConfigError(f"study {name!r}: missing key {required!r} (keys: "
                              f"{list(STUDY_KEYS)})")
    title = block.get("title", name)
    if not isinstance(title, str) or not title.strip():
        raise ConfigError(f"study {name!r}: title = {title!r} must be a non-empty string")
    world = block["world"]
    if world not in WORLDS:
        raise ConfigError(f"study {name!r}: world = {world!r} is not allowed; allowed: "
                          f"{sorted(WORLDS)}")
    overrides = block.get("overrides") or {}
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"study {name!r}: overrides must be a mapping of config sections "
                          f"(env, dqn, train, evaluate, analysis), got {type(overrides).__name__}")
    train = overrides.get("train")
    if isinstance(train, Mapping) and "seed" in train:
        raise ConfigError(f"study {name!r}: overrides.train.seed is not allowed; give the "
                          "training seeds in 'seeds'")
    return Study(name=name, title=title, world=world, overrides=copy.deepcopy(dict(overrides)),
                 seeds=_seeds(name, block["seeds"]))


def load_studies(params_file: str | Path, block: str = "studies") -> dict[str, Study]:
    """The studies of the top-level ``block`` of ``params_file``, in file order (model §18).

    Every study is validated, its config included (it is built, so an unknown or out-of-range
    override raises); errors are :class:`~aamrepro.config.ConfigError` naming the study, the
    field and the allowed values.
    """
    data = read_params(params_file)
    where = f"{Path(params_file).name}: {block}"
    if block not in data:
        raise ConfigError(f"params file {params_file} has no top-level {block!r} block; it has "
                          f"{sorted(data)}")
    raw = data[block]
    if not isinstance(raw, Mapping) or not raw:
        raise ConfigError(f"{where} must be a non-empty mapping of study name -> "
                          f"{{{', '.join(STUDY_KEYS)}}}")
    base = load_config(params_file)  # errors here name the params file, not a study
    studies: dict[str, Study] = {}
    for name, body in raw.items():
        st = _study(name, body, where)
        _layer(base, st)  # validate the config the study would train with
        studies[name] = st
    return studies


# --------------------------------------------------------------------------------------------
# Configs and run keys
# --------------------------------------------------------------------------------------------
def _layer(base: Config, study: Study) -> Config:
    overrides = merge_params(world_overrides(study.world), study.overrides)
    return Config.from_dict(overrides, base=base, path=f"study {study.name!r}")


def study_config(params_file: str | Path | None, study: Study | str | None = None,
                 seed: int | None = None, *, section: str | None = None,
                 block: str = "studies", overrides: Mapping[str, Any] | None = None) -> Config:
    """The one builder of a run's config (model §18), used by the notebooks
    (:func:`aamrepro.orchestration.prologue.notebook_config`), the command line, the runner and the
    report: the params file's config sections (as :func:`aamrepro.params.load_config` reads
    them, top-level ``pipeline``/``studies``/``atlas`` skipped; from the top-level key
    ``section`` if given; ``None``: the package defaults), then the world's overrides and the
    study's overrides (if ``study`` is given), then ``train.seed = seed`` if ``seed`` is given,
    then ``overrides`` (a nested mapping of config sections, e.g. a notebook's parameters).

    ``study`` is a :class:`Study` or the name of one in ``block`` of ``params_file``.
    """
    if study is None:
        cfg = load_config(params_file, section, overrides=overrides)
        overrides = None
    else:
        if params_file is None:
            raise ConfigError(f"study = {study!r} needs a params_file with a {block}: block")
        if isinstance(study, str):
            studies = load_studies(params_file, block)
            if study not in studies:
                raise ConfigError(f"unknown study {study!r}; allowed: {sorted(studies)}")
            study = studies[study]
        cfg = _layer(load_config(params_file, section), study)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"seed = {seed!r} must be a non-negative integer")
        cfg = cfg.replace(train=cfg.train.replace(seed=int(seed)))
    if overrides:
        cfg = Config.from_dict(dict(overrides), base=cfg, path="overrides")
    return cfg


def _key_fields(cfg: Config) -> dict[str, Any]:
    train = {k: v for k, v in cfg.train.to_dict().items() if k not in KEY_EXCLUDED_TRAIN_FIELDS}
    # fields added later are keyed only when they leave their default (config.LATER_FIELDS):
    # the runs trained before they existed keep their keys
    return without_later_defaults({"format": _KEY_FORMAT, "env": cfg.env.to_dict(),
                                   "dqn": cfg.dqn.to_dict(), "train": train})


def run_key(cfg: Config) -> str:
    """12 hex digits of the SHA-256 of the canonical JSON of what determines a training run
    (model §18): ``cfg.env``, ``cfg.dqn`` and ``cfg.train`` (seed and episodes included) minus
    :data:`KEY_EXCLUDED_TRAIN_FIELDS`. ``evaluate`` and ``analysis`` do not enter training.

    The key covers the config, not the code: a simulator change that keeps every config field
    keeps the key (the DVC stage's code dependencies re-run such a sweep).
    """
    text = json.dumps(_key_fields(cfg), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def training_config(cfg: Config) -> Config:
    """The config a keyed run is trained with: ``train.torch_threads = 1`` and ``evaluate`` /
    ``analysis`` at the package defaults, so that the files of a run (its policy files record
    their config) depend on its key only, not on which of the studies sharing it came first.
    ``evaluate`` is kept where the defaults do not validate against ``cfg.env``."""
    cfg = cfg.replace(train=cfg.train.replace(torch_threads=1))
    try:
        return cfg.replace(evaluate=EvalConfig(), analysis=AnalysisConfig())
    except ConfigError:  # e.g. a d_col_m above the default separations
        return cfg.replace(analysis=AnalysisConfig())


def study_runs(params_file: str | Path,
               studies: Mapping[str, Study] | Iterable[Study] | None = None, *,
               section: str | None = None, block: str = "studies") -> list[RunSpec]:
    """One :class:`RunSpec` per (study, seed), in study then seed order (model §18).

    ``studies`` defaults to :func:`load_studies` of ``block``. Specs of different studies may
    share a key; :func:`unique_runs` (and the runner) train each key once.
    """
    if studies is None:
        studies = load_studies(params_file, block)
    items = list(studies.values()) if isinstance(studies, Mapping) else list(studies)
    names = [s.name for s in items]
    if len(set(names)) != len(names):
        raise ConfigError(f"study names repeat: {names}")
    base = load_config(params_file, section)
    specs: list[RunSpec] = []
    for st in items:
        cfg0 = _layer(base, st)
        for seed in st.seeds:
            cfg = cfg0.replace(train=cfg0.train.replace(seed=seed))
            specs.append(RunSpec(study=st.name, seed=seed, key=run_key(cfg), cfg=cfg))
    return specs


def unique_runs(specs: Iterable[RunSpec]) -> dict[str, list[RunSpec]]:
    """The specs grouped by key, keys in order of first appearance."""
    out: dict[str, list[RunSpec]] = {}
    for s in specs:
        out.setdefault(s.key, []).append(s)
    return out


def run_index(specs: Iterable[RunSpec]) -> dict[str, dict[str, str]]:
    """study -> seed (as a string, JSON keys) -> run key."""
    out: dict[str, dict[str, str]] = {}
    for s in specs:
        out.setdefault(s.study, {})[str(s.seed)] = s.key
    return out
