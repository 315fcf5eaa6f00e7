"""The discrete action space (paper Table tab:action_space, eq:action_space; model §8 [X1, X2]).

The paper's table numbers the actions 1-14, eq:action_space says {0..13} and the DQN section
says six outputs. Here: 14 actions, indices 0-13 in the table's order; ``PAPER_NUMBER`` keeps
the table's numbering for reports.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "N_ACTIONS", "ACTION_NAMES", "PAPER_NUMBER", "CLASS_NAMES", "ACTION_CLASS",
    "MAINTAIN", "TURN_LEFT", "TURN_RIGHT", "VERTICAL", "EMERGENCY_LANDING",
    "CONTROLLED_LANDING", "SPEED_ACTIONS", "SPEED_DECREASE_ACTIONS", "SPEED_INCREASE_ACTIONS",
    "COUNT_GROUPS", "check_actions",
]

MAINTAIN, TURN_LEFT, TURN_RIGHT, VERTICAL, EMERGENCY_LANDING, CONTROLLED_LANDING = range(6)
SPEED_ACTIONS = tuple(range(6, 14))
N_ACTIONS = 14

ACTION_NAMES: tuple[str, ...] = (
    "maintain", "turn_left", "turn_right", "vertical", "emergency_landing",
    "controlled_landing", "speed_-5%", "speed_-10%", "speed_-15%", "speed_-20%",
    "speed_+5%", "speed_+10%", "speed_+15%", "speed_+20%",
)
#: The speed actions that slow down (-5 .. -20 %) and those that speed up (+5 .. +20 %),
#: read off the names so that they cannot drift from the table (issue 19 item 3).
SPEED_DECREASE_ACTIONS: tuple[int, ...] = tuple(
    a for a in SPEED_ACTIONS if ACTION_NAMES[a].startswith("speed_-"))
SPEED_INCREASE_ACTIONS: tuple[int, ...] = tuple(
    a for a in SPEED_ACTIONS if ACTION_NAMES[a].startswith("speed_+"))
#: The paper's Table tab:action_space numbers each action one higher (model X2).
PAPER_NUMBER = np.arange(1, N_ACTIONS + 1)

CLASS_NAMES: tuple[str, ...] = ("maintain", "turn", "vertical", "landing", "speed")
#: Analysis class of each action (model §8): maintain {0}, turn {1,2}, vertical {3},
#: landing {4,5}, speed {6..13}.
ACTION_CLASS = np.array([0, 1, 1, 2, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4], dtype=np.int8)



def _count_groups() -> tuple[tuple[str, tuple[int, ...]], ...]:
    groups: list[tuple[str, tuple[int, ...]]] = []
    for k, name in enumerate(CLASS_NAMES):
        members = tuple(int(a) for a in np.flatnonzero(ACTION_CLASS == k))
        if name == "landing":  # the two landings end a flight differently (model §11)
            groups += [(ACTION_NAMES[a], (a,)) for a in members]
        else:
            groups.append((name, members))
    return tuple(groups)


#: Action-count groups of the evaluation tables (columns ``n_<name>``): the classes of
#: :data:`ACTION_CLASS` in class order, with the landing class split into its two actions.
COUNT_GROUPS: tuple[tuple[str, tuple[int, ...]], ...] = _count_groups()

_N_ACTIONS_U = np.array(N_ACTIONS, dtype=np.uintp)


def check_actions(actions: object, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action array: integer dtype, the expected shape, every value in 0..13.

    Raises ``ValueError`` naming what is wrong (shape, dtype or the offending values).
    """
    a = np.asarray(actions)
    if a.shape != tuple(shape):
        raise ValueError(f"actions has shape {a.shape}; expected {tuple(shape)} (batch, agents)")
    if a.dtype.kind not in "iu":
        if a.size:  # a float 2.0 is refused too: an integer array is what a policy gives (D68)
            raise ValueError(f"actions must be integers in 0..{N_ACTIONS - 1}; got dtype "
                             f"{a.dtype} (cast with .astype(int) if that is meant)")
        a = a.astype(np.int64)
    a = a.astype(np.intp, copy=False)
    # one pass: a negative action wraps around to a huge unsigned value
    if a.size and np.count_nonzero(a.view(np.uintp) >= _N_ACTIONS_U):
        bad = np.unique(a[(a < 0) | (a >= N_ACTIONS)])[:5]
        raise ValueError(f"actions out of range: {bad.tolist()}; allowed 0..{N_ACTIONS - 1}")
    return a
