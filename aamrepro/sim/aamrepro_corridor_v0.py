"""The corridor env under PettingZoo's module convention: ``parallel_env()`` and ``env()``.

PettingZoo's own environments are modules named after the env (``metadata["name"]``, with a
version suffix) that expose two constructors (``from pettingzoo.butterfly import pistonball_v6;
pistonball_v6.parallel_env()``); this module does the same for the corridor world
(``ENV_NAME = "aamrepro_corridor_v0"``) (docs/model.md §4-§11 for the step, docs/pettingzoo.md for
use from MARL libraries)::

    from aamrepro.sim import aamrepro_corridor_v0

    par = aamrepro_corridor_v0.parallel_env(n_evtol=4, n_uav=4, separation_m=250.0, seed=0)
    aec = aamrepro_corridor_v0.env(n_evtol=4, n_uav=4, separation_m=250.0, seed=0)

- :func:`parallel_env` is :func:`aamrepro.sim.env.make_env` (the simulator's native, simultaneous
  form: every aircraft acts in the same step, model §4); every keyword of ``make_env`` applies.
- :func:`env` is the same world as an ``AECEnv`` through PettingZoo's
  ``pettingzoo.utils.parallel_to_aec`` (agents act one after another within a cycle; the world
  advances once every live agent has acted), for libraries that need the AEC API.

The version suffix changes when the observation, action, reward or termination of the env
changes in a way that makes results incomparable (PettingZoo's rule); ``v0`` is world v2 as in
docs/model.md. Like ``env.py``, this module is left out of the pipeline's DVC dependencies
(``.dvcignore``): no stage imports it.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils import parallel_to_aec

from aamrepro.sim.env import CorridorParallelEnv, make_env

__all__ = ["env", "parallel_env", "metadata"]

#: The env's metadata (name, render modes, fps), as PettingZoo modules expose it.
metadata: dict[str, Any] = CorridorParallelEnv.metadata


def parallel_env(n_evtol: int = 4, n_uav: int = 4, separation_m: float | None = None,
                 **kwargs: Any) -> CorridorParallelEnv:
    """The corridor ``ParallelEnv`` with ``n_evtol`` eVTOLs and ``n_uav`` UAVs.

    Same arguments as :func:`aamrepro.sim.env.make_env` (``surveillance``, ``seed``,
    ``config``, ``render_mode``, ``world``, ``info_strings``, ``allowed_actions``,
    ``normalize_obs``); the defaults here (4 + 4 aircraft, training's drawn thresholds) only
    make a call without arguments valid, as PettingZoo's ``api_test`` helpers expect.
    """
    return make_env(n_evtol, n_uav, separation_m, **kwargs)


def env(n_evtol: int = 4, n_uav: int = 4, separation_m: float | None = None,
        **kwargs: Any) -> AECEnv:
    """The corridor as an ``AECEnv``: :func:`parallel_env` through ``parallel_to_aec``.

    The wrapper orders the agents by ``possible_agents`` (eVTOLs, then UAVs), collects one
    action per live agent and steps the parallel env once per cycle, so rewards, terminations
    and infos are those of :func:`parallel_env` (eq:reward_general per agent and step).
    """
    return parallel_to_aec(parallel_env(n_evtol, n_uav, separation_m, **kwargs))
