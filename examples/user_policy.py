"""A policy of your own on the testing grid (issue 29; the protocol: docs/policies.md).

    python -m aamrepro evaluate --policy examples.user_policy:SlowDownNearby \
        --out runs/eval/slow_down --scenarios 4:150,6:150 --episodes 5

(run from the repository root, so that ``examples`` is importable). The same tables and
meta.json as every registered policy come out; ``meta.json`` records the import string and the
file's sha256. Then a report with it as a named row beside the baselines:

    python -m aamrepro report --eval data/primary/eval/dqn_s1 \
        --others runs/eval/slow_down --baselines-dir data/primary/eval/baselines ...
"""

from __future__ import annotations

import numpy as np

#: the observation layout of model §7: own state (7), then K blocks of 7 per neighbour
_OWN, _BLOCK = 7, 7
SLOW_DOWN_10 = 7  # the action "speed -10 %" (aamrepro.sim.actions.ACTION_NAMES)


class SlowDownNearby:
    """Slow down by 10 % while an observed neighbour is closer than ``radius_m`` and ahead
    (in the own direction of flight); otherwise maintain. Uses the observation only."""

    name = "slow_down_nearby"

    def __init__(self, radius_m: float = 300.0) -> None:
        self.radius_m = float(radius_m)

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        o = np.asarray(obs, dtype=float)
        b, n, d = o.shape
        k = (d - _OWN) // _BLOCK
        nb = o[..., _OWN:_OWN + _BLOCK * k].reshape(b, n, k, _BLOCK)
        rel = nb[..., 0:3]
        present = np.any(nb[..., :6] != 0.0, axis=-1)
        close = np.linalg.norm(rel, axis=-1) < self.radius_m
        ahead = (rel * o[..., None, 3:6]).sum(-1) > 0.0
        slow = (present & close & ahead).any(-1) & np.asarray(active, dtype=bool)
        return np.where(slow, SLOW_DOWN_10, 0).astype(np.intp)
