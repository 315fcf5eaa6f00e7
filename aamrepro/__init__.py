"""aamrepro: replication of decentralised conflict resolution under degraded surveillance
(multi-agent DQN for UAVs and eVTOLs in a structured corridor).

The package has six parts by role, each importing only the ones below it
(docs/architecture.md):

- ``aamrepro.sim``: the world (corridor, traffic, dynamics, sensing, power, safety, reward,
  the vectorised ``Simulator`` and the PettingZoo env);
- ``aamrepro.learn``: the two-policy DQN and ``train(config, seed)``;
- ``aamrepro.analysis``: pure functions over result tables (metrics, statistics, the paper's
  claims and numbers);
- ``aamrepro.evaluation``: policies and their registry, the testing grid, its tables, the
  world audit;
- ``aamrepro.presentation``: the figures and the reports;
- ``aamrepro.orchestration``: studies, the data layout, the Ray runner, the notebooks'
  prologue, dvc.yaml's dependencies and the command line;

and a top level that all share: ``config``, ``params``, ``files``, ``numerics``,
``convergence``, ``workspace``.

The simulator (``Simulator``, ``make_env``), the configuration (``Config``) and the action and
status constants are importable from here. They load lazily: ``import aamrepro`` alone imports
neither numpy's simulator modules, nor torch, nor matplotlib.
"""

import importlib as _importlib

# ``import aamrepro`` changes no environment variable (issue 21): the thread counts and the
# portable numerics of aamrepro.numerics are set by the entry points (issue 18).

#: The package version: its one home. ``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``),
#: ``python -m aamrepro --version`` prints it, CHANGELOG.md describes each release.
__version__ = "0.2.0"

#: public name -> module that defines it (resolved on first access, PEP 562)
_LAZY: dict[str, str] = {
    **{n: "aamrepro.sim.actions" for n in ("ACTION_CLASS", "ACTION_NAMES", "CLASS_NAMES",
                                           "N_ACTIONS")},
    **{n: "aamrepro.config" for n in ("Config", "ConfigError", "EnvConfig")},
    "load_config": "aamrepro.params",
    **{n: "aamrepro.sim.core" for n in ("ABSENT", "ACTIVE", "EVTOL", "STATUS_NAMES",
                                        "TYPE_NAMES", "UAV", "SimState", "Simulator",
                                        "StepResult")},
    **{n: "aamrepro.sim.corridor" for n in ("LANE_NAMES", "Corridor")},
    "make_env": "aamrepro.sim.env",
    "WORLDS": "aamrepro.config",
    "world_config": "aamrepro.config",
}

_SUBMODULES = frozenset({"config", "params", "files", "workspace", "sim", "learn", "analysis",
                         "evaluation", "presentation", "orchestration"})

__all__ = [*_LAZY, "__version__"]


def __getattr__(name: str):  # noqa: ANN202 - PEP 562 lazy attribute
    if name in _SUBMODULES:
        return _importlib.import_module(f"aamrepro.{name}")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'aamrepro' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
