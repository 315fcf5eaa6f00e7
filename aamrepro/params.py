"""Reading params files (``params.yaml`` and the profiles laid over it): YAML with duplicate keys
refused, the config sections validated, the non-config blocks (``pipeline``, ``studies``,
``atlas``, ``reports``, ``publish``) kept apart.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from aamrepro.config import Config, ConfigError

#: Top-level keys of a params file that are not config sections (``pipeline:`` holds the
#: notebook-only values of the DVC pipeline, see params.yaml); :func:`load_config` skips them.
NON_CONFIG_KEYS: tuple[str, ...] = ("pipeline", "studies", "atlas", "reports", "publish")


class ParamsNotice(UserWarning):
    """A params input that is accepted but probably not what was meant (one line, D68)."""


def _yaml_line(err: Exception) -> str:
    return " ".join(str(err).split())


def load_yaml(text: str, name: str = "<yaml>") -> Any:
    """``yaml.safe_load`` that refuses a mapping with a duplicate key (PyYAML keeps the last
    silently; D68): ``yaml.YAMLError`` naming the key and its line."""
    import yaml

    class _Strict(yaml.SafeLoader):
        pass

    def mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} in {name} (lines {seen[key] + 1} and "
                    f"{key_node.start_mark.line + 1}); allowed: each key once",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return loader.construct_mapping(node)

    _Strict.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    return yaml.load(text, Loader=_Strict)  # noqa: S506 - a SafeLoader subclass


def read_params(path: str | Path, section: str | None = None) -> dict[str, Any]:
    """The raw mapping of a params YAML file (or of its top-level key ``section``)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"params file {p} does not exist")
    try:
        data = load_yaml(p.read_text(), str(p))
    except yaml.YAMLError as err:
        raise ConfigError(f"params file {p} is not valid YAML: {_yaml_line(err)}") from None
    if data is None or data == {}:
        warnings.warn(f"params file {p} is empty: the package defaults are used", ParamsNotice,
                      stacklevel=2)
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"params file {p} must hold a mapping of config sections")
    if section is not None:
        if section not in data:
            raise ConfigError(f"params file {p} has no top-level section {section!r}; "
                              f"it has {sorted(data)}")
        data = data[section]
        if not isinstance(data, dict):
            raise ConfigError(f"section {section!r} of {p} must be a mapping")
    return data


def merge_params(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge of params mappings: ``extra`` laid over ``base`` key by key."""
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge_params(out[k], v)
        else:
            out[k] = v
    return out


def load_config(path: str | Path | None, section: str | None = None, base: Config | None = None,
                overrides: Mapping[str, Any] | None = None) -> Config:
    """The :class:`Config` of a ``params.yaml`` (``None``: the package defaults).

    The config sections (``env``, ``dqn``, ``train``, ``evaluate``, ``analysis``) sit at top
    level or under the top-level key ``section``; keys in :data:`NON_CONFIG_KEYS` are skipped;
    ``overrides`` (a nested mapping) is laid over the file. Unknown keys and out-of-range values
    raise :class:`ConfigError` naming the field.
    """
    data: dict[str, Any] = {} if path is None else read_params(path, section)
    if overrides:
        if not isinstance(overrides, Mapping):
            raise ConfigError(f"overrides must be a mapping, got {type(overrides).__name__}")
        data = merge_params(data, overrides)
    data = {k: v for k, v in data.items() if k not in NON_CONFIG_KEYS}
    name = "Config" if path is None else Path(path).name + (f":{section}" if section else "")
    sections = [f.name for f in dataclasses.fields(Config)]
    if path is not None and data and base is None and not overrides \
            and set(data) < set(sections):  # e.g. only `train:`: say what stays default (D68)
        rest = [s for s in sections if s not in data]
        warnings.warn(f"params file {name} sets only {sorted(data)}; {', '.join(rest)} keep "
                      f"the package defaults", ParamsNotice, stacklevel=2)
    return Config.from_dict(data, base=base, path=name)
