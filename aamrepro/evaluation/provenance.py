"""What a policy file says of itself, and whether it belongs to the evaluated config (issue 11).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aamrepro.config import (
    Config,
    EnvConfig,
    with_later_defaults,
)
from aamrepro.evaluation.tables import ProvenanceError, config_diff
from aamrepro.files import file_sha256

#: The config fields a DQN policy must have been trained under to be evaluated under a config:
#: what it observes (``env.sensing``), what it may choose (``dqn.allowed_actions``), the
#: world (model §18: the three readings of :data:`aamrepro.config.WORLDS`), and what it was
#: trained to maximise (issue 20): the horizon T (P eq:num_timesteps; the Q-values of a policy
#: trained for another episode length bootstrap over other remaining steps) and every reward
#: weight (P eq:expanded_reward, ``valid_exit_in_lane`` included; D77).
PROVENANCE_FIELDS: tuple[str, ...] = ("env.sensing", "env.corridor.lane_gap_m",
                                      "env.dynamics.velocity_model", "env.dynamics.gamma_model",
                                      "env.horizon", "env.reward", "env.exit_continues",
                                      "dqn.allowed_actions")
_TYPES = ("uav", "evtol")


def _read_policy_payload(path: Path) -> Any:
    from aamrepro.learn import dqn

    loader = getattr(dqn, "load_checked", None)  # the verified reader, where there is one
    if loader is not None:
        return loader(path, "policy file")  # unsealed only with the opt-in (D63)
    import torch

    return torch.load(path, map_location="cpu", weights_only=True)


def policy_provenance(uav_path: str | Path, evtol_path: str | Path) -> dict[str, dict[str, Any]]:
    """What the two policy files say of themselves, per type slot ``uav`` / ``evtol``: ``path``,
    ``sha256`` of the file, the ``kind`` it was trained as, its ``allowed_actions``, and the
    ``config`` (dict), ``seed`` and ``episodes`` it was trained under (None where the file
    records none; :func:`aamrepro.learn.dqn.save_policy` as :mod:`aamrepro.learn.train` calls
    it records them all)."""
    out = {}
    for slot, path in zip(_TYPES, (uav_path, evtol_path)):
        p = Path(path)
        payload = _read_policy_payload(p)
        rec = payload if isinstance(payload, dict) else {}
        allowed = rec.get("allowed_actions")
        out[slot] = {"path": str(p), "sha256": file_sha256(p), "kind": rec.get("kind"),
                     "allowed_actions": None if allowed is None else [int(a) for a in allowed],
                     "config": rec.get("config"), "seed": rec.get("seed"),
                     "episodes": rec.get("episodes"), "numerics": rec.get("numerics")}
    return out


def _leaf(d: Any, dotted: str) -> tuple[bool, Any]:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return False, None
        d = d[part]
    return True, d


def provenance_mismatches(provenance: dict[str, dict[str, Any]], cfg: Config | EnvConfig
                          ) -> list[str]:
    """Why the policies of ``provenance`` (:func:`policy_provenance`) do not belong to ``cfg``:
    a file in the other type's slot (swapped UAV/eVTOL files), a file without its training
    config, and every field of :data:`PROVENANCE_FIELDS` whose trained value differs from the
    evaluated one (only the ``env.*`` fields when ``cfg`` is an :class:`EnvConfig`). Empty:
    they belong together."""
    now = cfg.to_dict() if isinstance(cfg, Config) else {"env": cfg.to_dict()}
    out: list[str] = []
    for slot in _TYPES:
        rec = provenance[slot]
        name = Path(rec["path"]).name
        if rec.get("kind") != slot:
            out.append(f"{slot} policy {rec['path']}: trained as kind {rec.get('kind')!r}, "
                       f"not {slot!r} (swapped UAV/eVTOL files?)")
        trained = rec.get("config")
        if isinstance(trained, dict):  # fields recorded only off their defaults (LATER_FIELDS)
            trained = with_later_defaults(trained)
        if not isinstance(trained, dict):
            out.append(f"{slot} policy {rec['path']}: records no training config, so its "
                       "observation, action and world config cannot be checked")
            continue
        for fld in PROVENANCE_FIELDS:
            has_now, v_now = _leaf(now, fld)
            if not has_now:
                continue
            _, v_trained = _leaf(trained, fld)
            out += [f"{slot} policy {name}: {m} (trained vs evaluated)"
                    for m in config_diff(fld, v_trained, v_now)]
        if isinstance(cfg, Config) and rec.get("allowed_actions") is not None and \
                list(rec["allowed_actions"]) != list(cfg.dqn.allowed_actions):
            out.append(f"{slot} policy {name}: dqn.allowed_actions: the network allows "
                       f"{rec['allowed_actions']}, evaluated {list(cfg.dqn.allowed_actions)}")
    return list(dict.fromkeys(out))


def check_provenance(provenance: dict[str, dict[str, Any]], cfg: Config | EnvConfig, *,
                     allow_mismatch: bool = False) -> list[str]:
    """:func:`provenance_mismatches`; raises :class:`ProvenanceError` naming them unless
    ``allow_mismatch`` (then they are returned, to be recorded in ``meta.json``)."""
    bad = provenance_mismatches(provenance, cfg)
    if bad and not allow_mismatch:
        shown = "; ".join(bad[:4]) + (f"; and {len(bad) - 4} more" if len(bad) > 4 else "")
        raise ProvenanceError(f"the policies do not belong to the evaluated config: {shown}. "
                              "Evaluate them under the config they were trained with, or pass "
                              "allow_mismatch=True (--allow-mismatch) to evaluate them anyway")
    return bad


