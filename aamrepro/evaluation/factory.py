"""A policy of the registry built by name, its provenance read and checked (issue 11).

The registry (:mod:`aamrepro.evaluation.registry`) names every policy and its factory and stays
standard library only; this module builds one, which for a trained policy means reading its
files (:mod:`aamrepro.evaluation.provenance`).
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
from pathlib import Path
from typing import Any

from aamrepro.config import EnvConfig
from aamrepro.evaluation.baselines import Policy
from aamrepro.evaluation.provenance import check_provenance, policy_provenance
from aamrepro.evaluation.registry import policy_spec

__all__ = ["make_policy", "load_policy"]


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


def load_policy(spec: str, env: EnvConfig | None = None, **kwargs: Any) -> Policy:
    """A registered policy by name (:func:`make_policy`), or a user's policy by import string
    ``"package.module:Name"`` (issue 29; the protocol: docs/policies.md).

    ``Name`` may be a class or factory (called with ``env=`` when its signature takes ``env``,
    else with no argument; ``kwargs`` are passed on) or an instance. The result must satisfy
    :class:`~aamrepro.evaluation.baselines.Policy` (a ``name`` and ``act(obs, kind, active,
    rng)``); it gets ``policy_source`` (the import string, the module's file and its sha256),
    which ``evaluate`` records in meta.json. ValueError names what is wrong."""
    if ":" not in spec:
        return make_policy(spec, env, **kwargs)
    module, _, attr = spec.partition(":")
    if not module or not attr:
        raise ValueError(f"policy {spec!r}: expected package.module:Name")
    try:
        mod = importlib.import_module(module)
        obj: Any = mod
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"policy {spec!r} cannot be loaded: {err}") from None
    if inspect.isclass(obj) or (not hasattr(obj, "act") and callable(obj)):
        try:
            takes_env = "env" in inspect.signature(obj).parameters
        except (TypeError, ValueError):
            takes_env = False
        try:
            obj = obj(env=env, **kwargs) if takes_env else obj(**kwargs)
        except TypeError as err:
            raise ValueError(f"policy {spec!r} cannot be built: {err} (the Policy protocol: "
                             "a class or factory called with no argument or env=)") from None
    if not isinstance(obj, Policy):
        raise ValueError(f"policy {spec!r} does not follow the Policy protocol: it needs a "
                         "'name' and act(obs, kind, active, rng) -> (B, N) int actions")
    path = getattr(mod, "__file__", None)
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else None
    try:
        obj.policy_source = {"import": spec, "file": path, "sha256": digest}
    except AttributeError:  # a policy with __slots__: recorded without its source
        pass
    return obj
