"""The policy registry: every evaluation policy's name, kind and factory, in one place (issue 17).

:func:`aamrepro.evaluation.factory.make_policy`, the command line's ``--policy`` choices and the
report's baselines (:data:`BASELINES`) all read :data:`POLICIES`, so a new policy is one class
plus one :class:`PolicySpec` line here. The module is standard library only and names its
factories as import strings (``"module:attribute"``, resolved on first use by
:meth:`PolicySpec.load`): the report and the CLI read the registry without importing torch,
:mod:`aamrepro.learn` or the simulator.

Kinds: ``baseline`` (no training; evaluated beside the DQN in every study and reported as a
baseline, model §18), ``trained`` (reads a run's policy files ``policy_uav.pt`` /
``policy_evtol.pt``), ``untrained`` (networks without training, a sanity floor).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["PolicySpec", "POLICIES", "BASELINES", "NAMES", "policy_spec"]

PolicyKind = Literal["baseline", "trained", "untrained"]


@dataclass(frozen=True)
class PolicySpec:
    """One evaluation policy.

    ``factory``: ``"module:attr[.attr]"`` of a callable that builds it; called as
    ``factory(env, **kwargs)`` when ``takes_env`` (the :class:`~aamrepro.config.EnvConfig`),
    else ``factory(**kwargs)``; a ``trained`` policy's factory is called with the two policy
    files first (``factory(uav_path, evtol_path, **kwargs)``). ``help``: one line for the CLI.
    """

    name: str
    kind: PolicyKind
    factory: str
    takes_env: bool
    help: str

    def load(self) -> Any:
        """The factory callable (imports its module on first use)."""
        module, _, attr = self.factory.partition(":")
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj


_B = "aamrepro.evaluation.baselines"
_R = "aamrepro.evaluation.resolvers"
_T = "aamrepro.evaluation.trained"
_M = "aamrepro.evaluation.mvp"
_V = "aamrepro.evaluation.vo"

#: Every policy by name, in report order within each kind.
POLICIES: dict[str, PolicySpec] = {s.name: s for s in (
    PolicySpec("maintain", "baseline", f"{_B}:MaintainPolicy", False, "action 0 always"),
    PolicySpec("random", "baseline", f"{_B}:RandomPolicy", False,
               "uniform over the 14 actions"),
    PolicySpec("geometric", "baseline", f"{_R}:GeometricResolver", True,
               "CPA detection + MVP resolution on the degraded observation"),
    PolicySpec("mvp", "baseline", f"{_M}:tuned_mvp", True,
               "Modified Voltage Potential (BlueSky's mvp.py), lookahead and margin tuned on "
               "training traffic (D95)"),
    PolicySpec("mvp_untuned", "baseline", f"{_M}:untuned_mvp", True,
               "MVP with the untuned defaults (20 s lookahead, margin 1.05)"),
    PolicySpec("vo", "baseline", f"{_V}:VelocityObstacleResolver", True,
               "velocity obstacles: the conflict-free candidate action nearest the lane "
               "velocity"),
    PolicySpec("dqn", "trained", f"{_T}:DQNPolicy.from_files", False,
               "the trained policies (--train-dir or --uav/--evtol)"),
    PolicySpec("dqn_shielded", "trained", f"{_T}:ShieldedDQNPolicy.from_files", True,
               "the trained DQN behind the geometric shield (resolver's action on a "
               "predicted conflict)"),
    PolicySpec("dqn_shielded_mvp", "trained", f"{_T}:ShieldedDQNPolicy.from_files_mvp", True,
               "the trained DQN behind the MVP shield (tuned MVP detector + MVP action)"),
    PolicySpec("dqn_random", "untrained", f"{_T}:DQNPolicy.random_init", True,
               "untrained networks"),
)}

#: The baselines of every study, in report order (folders ``data/<study>/eval/<name>/``).
BASELINES: tuple[str, ...] = tuple(n for n, s in POLICIES.items() if s.kind == "baseline")
#: Every policy name (the CLI's ``--policy`` choices).
NAMES: tuple[str, ...] = tuple(POLICIES)


def policy_spec(name: str) -> PolicySpec:
    """The registered policy ``name``; ValueError naming the allowed ones otherwise."""
    try:
        return POLICIES[name]
    except KeyError:
        raise ValueError(f"unknown policy {name!r}; allowed: {', '.join(NAMES)}") from None
