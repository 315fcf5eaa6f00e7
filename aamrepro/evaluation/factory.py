"""A policy of the registry built by name, its provenance read and checked (issue 11).

The registry (:mod:`aamrepro.evaluation.registry`) names every policy and its factory and stays
standard library only; this module builds one, which for a trained policy means reading its
files (:mod:`aamrepro.evaluation.provenance`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aamrepro.config import EnvConfig
from aamrepro.evaluation.baselines import Policy
from aamrepro.evaluation.provenance import check_provenance, policy_provenance
from aamrepro.evaluation.registry import policy_spec

__all__ = ["make_policy"]


def make_policy(name: str, env: EnvConfig | None = None, *, uav_path: str | Path | None = None,
                evtol_path: str | Path | None = None, **kwargs: Any) -> Policy:
    """A policy of the registry (:data:`aamrepro.evaluation.registry.POLICIES`) by name:
    ``maintain``, ``random``, ``geometric`` (kwargs go to the resolver), ``dqn`` (needs
    ``uav_path`` and ``evtol_path``) or ``dqn_random`` (untrained networks).

    A ``trained`` policy also reads the files' provenance
    (:func:`aamrepro.evaluation.provenance.policy_provenance`, kept as the policy's ``provenance``
    for ``evaluate`` and ``meta.json``) and refuses swapped UAV/eVTOL files and policies trained
    under another observation or world config than ``env``
    (:class:`~aamrepro.evaluation.tables.ProvenanceError`) unless ``allow_mismatch=True``."""
    spec = policy_spec(name)
    factory = spec.load()
    if spec.kind != "trained":
        return factory(env, **kwargs) if spec.takes_env else factory(**kwargs)
    if uav_path is None or evtol_path is None:
        raise ValueError(f"policy {name!r} needs uav_path and evtol_path (policy_uav.pt, "
                         "policy_evtol.pt)")
    allow = kwargs.pop("allow_mismatch", False)
    if spec.takes_env:  # a trained variant that needs the world too (the shield's resolver)
        kwargs["env"] = env
    pol = factory(uav_path, evtol_path, **kwargs)
    pol.provenance = policy_provenance(uav_path, evtol_path)
    check_provenance(pol.provenance, env if env is not None else EnvConfig(),
                     allow_mismatch=allow)
    return pol
