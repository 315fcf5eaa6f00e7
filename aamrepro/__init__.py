"""aamrepro: replication of decentralised conflict resolution under degraded surveillance
(multi-agent DQN for UAVs and eVTOLs in a structured corridor).

The simulator (``Simulator``, ``make_env``), the configuration (``Config``) and the action and
status constants are importable from the top level; everything else lives in modules named for
what they hold (see docs/architecture.md).
"""

import os as _os

# The networks and arrays here are tiny: a multi-threaded BLAS spends more time spinning and
# synchronising than computing (measured 5-50x slower under load). Set before numpy loads its
# BLAS; a user who imported numpy first keeps their setting.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# ruff: noqa: E402 - the imports below must follow the thread settings
from aamrepro.actions import ACTION_CLASS, ACTION_NAMES, CLASS_NAMES, N_ACTIONS
from aamrepro.config import Config, ConfigError, EnvConfig, load_config
from aamrepro.core import (
    ABSENT,
    ACTIVE,
    EVTOL,
    STATUS_NAMES,
    TYPE_NAMES,
    UAV,
    SimState,
    Simulator,
    StepResult,
)
from aamrepro.corridor import LANE_NAMES, Corridor

__version__ = "0.1.0"

__all__ = [
    "ACTION_CLASS", "ACTION_NAMES", "CLASS_NAMES", "N_ACTIONS", "Config", "ConfigError",
    "EnvConfig", "load_config", "ABSENT", "ACTIVE", "EVTOL", "STATUS_NAMES", "TYPE_NAMES", "UAV",
    "SimState", "Simulator", "StepResult", "LANE_NAMES", "Corridor", "make_env", "__version__",
]


def make_env(*args, **kwargs):  # noqa: ANN002, ANN003 - thin lazy re-export
    """``aamrepro.env.make_env``: the PettingZoo ParallelEnv (imported lazily)."""
    from aamrepro.env import make_env as _make_env

    return _make_env(*args, **kwargs)
