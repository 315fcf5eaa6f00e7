"""Heterogeneous traffic generation (paper §Heterogeneous Traffic Generation, model §3).

eq:aircraft_counts, eq:aircraft_type_assignment, eq:usable_length_spacing,
eq:minimum_spacing_rule, eq:longitudinal_initial_distance, eq:initial_position,
eq:initial_speed, eq:initial_velocity, eq:initial_energy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aamrepro.config import EnvConfig
from aamrepro.sim import safety
from aamrepro.sim.corridor import LANE_NAMES, Corridor

__all__ = ["Traffic", "InfeasibleTrafficError", "sample_training_counts", "test_counts",
           "group_positions", "generate", "separate_start", "START_ATTEMPTS"]

#: Rounds of re-placement of :func:`separate_start` before it gives up (D85).
START_ATTEMPTS = 2000
#: Every this many rounds an episode still in LOS is re-placed whole (a random restart: the
#: sequential placement can jam, earlier aircraft leaving no room for a later one).
RESTART_ROUNDS = 200

UAV, EVTOL = 0, 1
_TYPE_NAMES = ("uav", "evtol")


class InfeasibleTrafficError(ValueError):
    """A lane group cannot hold its aircraft at the minimum initial spacing."""


@dataclass(frozen=True)
class Traffic:
    """Initial traffic of one episode; eVTOLs first (eq:aircraft_type_assignment), then UAVs."""

    kind: np.ndarray  # (N,) int8
    lane: np.ndarray  # (N,) int8
    pos: np.ndarray  # (N, 3)
    vel: np.ndarray  # (N, 3)
    energy: np.ndarray  # (N,)


def sample_training_counts(rng: np.random.Generator, cfg: EnvConfig,
                           size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """eq:aircraft_counts: N_eVTOL, N_UAV ~ U_Z(4, 18), independently."""
    lo, hi = cfg.traffic.train_count_min, cfg.traffic.train_count_max
    n = rng.integers(lo, hi + 1, size=(2,) if size is None else (2, size))
    return n[0], n[1]


def test_counts(n_total: int) -> tuple[int, int]:
    """Testing split (P §Testing Procedure): N_eVTOL = N // 2, N_UAV = N - N // 2."""
    if n_total < 0:
        raise ValueError(f"n_total = {n_total} must be >= 0")
    return n_total // 2, n_total - n_total // 2


def group_positions(rng: np.random.Generator, n_group: int, length: float, cfg: EnvConfig,
                    group_name: str = "group") -> np.ndarray:
    """Longitudinal slots l_k (k = 0..N_g-1) of one group along its lane.

    L_use = L_c - L_buf, Delta_g = L_use / (N_g + 1), Delta_bar = max(Delta_g, Delta_min),
    l_k = l_0 + (k + 1) Delta_bar + U(-j, j). Raises :class:`InfeasibleTrafficError` when the last
    slot could fall beyond L_c (checked on the worst-case jitter, so the error does not depend on
    the draw; no silent clamping).
    """
    t = cfg.traffic
    if n_group == 0:
        return np.zeros(0)
    spacing = max((length - t.buffer_m) / (n_group + 1), t.min_spacing_m)
    worst = t.start_offset_m + n_group * spacing + t.jitter_m
    if worst > length:
        room = length - t.start_offset_m - t.jitter_m
        cap = int(np.floor(room / t.min_spacing_m)) if t.min_spacing_m > 0 else "?"
        raise InfeasibleTrafficError(
            f"{group_name}: {n_group} aircraft do not fit in a {length:g} m lane at the minimum "
            f"spacing {t.min_spacing_m:g} m (last slot up to {worst:g} m > L_c = {length:g} m); "
            f"at most {cap} per lane"
        )
    k = np.arange(n_group)
    return t.start_offset_m + (k + 1) * spacing + rng.uniform(-t.jitter_m, t.jitter_m, n_group)


def generate(rng: np.random.Generator, cfg: EnvConfig, corridor: Corridor, n_evtol: int,
             n_uav: int) -> Traffic:
    """Draw one episode's traffic. Lanes: each type is dealt round-robin to the four lanes of its
    layer in a random lane order (model §3 [A]), so group sizes differ by at most one."""
    for name, n in (("n_evtol", n_evtol), ("n_uav", n_uav)):
        if int(n) != n or n < 0:
            raise ValueError(f"{name} = {n!r} must be a non-negative integer")
    t = cfg.traffic
    kinds, lanes, poss, vels, energies = [], [], [], [], []
    for kind, count in ((EVTOL, int(n_evtol)), (UAV, int(n_uav))):
        af = cfg.evtol if kind == EVTOL else cfg.uav
        order = rng.permutation(4)
        lane = order[np.arange(count) % 4]
        ell = np.zeros(count)
        for g in range(4):
            members = np.flatnonzero(lane == g)
            ell[members] = group_positions(
                rng, members.size, float(corridor.length[kind, g]), cfg,
                f"group {_TYPE_NAMES[kind]}/{LANE_NAMES[g]}")
        d = corridor.d[kind, lane]
        pos = corridor.p1[kind, lane] + ell[:, None] * d
        speed = af.nominal_speed_mps * rng.uniform(t.speed_factor_min, t.speed_factor_max, count)
        energy = af.energy_max_j * rng.uniform(t.energy_ratio_min, t.energy_ratio_max, count)
        kinds.append(np.full(count, kind, dtype=np.int8))
        lanes.append(lane.astype(np.int8))
        poss.append(pos)
        vels.append(speed[:, None] * d)
        energies.append(energy)
    return Traffic(np.concatenate(kinds), np.concatenate(lanes), np.concatenate(poss),
                   np.concatenate(vels), np.concatenate(energies))


def separate_start(rng: np.random.Generator, pos: np.ndarray, kind: np.ndarray,
                   lane: np.ndarray, present: np.ndarray, dmin: np.ndarray, corridor: Corridor,
                   cfg: EnvConfig, attempts: int = START_ATTEMPTS) -> np.ndarray:
    """Traffic that starts separated (``env.traffic.start_separated``, model §3, D85).

    ``pos`` (B, N, 3) the paper's placement of B episodes; returns positions on which no pair
    of present aircraft is in LOS at the pair's threshold (either side's D_min, model §9) in
    ``env.safety.volume``. Each round, every aircraft in LOS with an aircraft of lower slot
    index is re-placed on its lane's centreline at l ~ U(l_0, L_c - L_buf) (its velocity, along
    the lane, is unchanged); the lowest offender of a conflict never moves, so the rounds are a
    vectorised sequential rejection placement, and every :data:`RESTART_ROUNDS` rounds an
    episode still in LOS is re-placed whole (a random restart). Every round draws one uniform
    per slot of the batch (deterministic in ``rng``, whatever moves). Raises
    :class:`InfeasibleTrafficError` naming the field, the density and the threshold where
    ``attempts`` rounds do not suffice.
    """
    t, sc = cfg.traffic, cfg.safety
    kk, ll = kind.astype(np.intp), lane.astype(np.intp)
    p1, d = corridor.p1[kk, ll], corridor.d[kk, ll]
    hi = corridor.length[kk, ll] - t.buffer_m
    lo = np.minimum(t.start_offset_m, hi)
    thr = np.maximum(dmin[..., :, None], dmin[..., None, :])
    n = pos.shape[1]
    earlier = np.tril(np.ones((n, n), dtype=bool), -1)  # [i, j]: j < i
    both = present[:, :, None] & present[:, None, :] & earlier
    pos = np.array(pos, dtype=float, copy=True)
    for r in range(int(attempts)):
        bad = (safety.los_distance(pos, None, sc.volume, sc.vertical_band_m) < thr) & both
        move = bad.any(-1)
        if not move.any():
            return pos
        if r % RESTART_ROUNDS == RESTART_ROUNDS - 1:  # jammed: re-place the whole episode
            move = np.where(move.any(-1, keepdims=True), present, move)
        ell = lo + rng.random(move.shape) * (hi - lo)
        pos = np.where(move[..., None], p1 + ell[..., None] * d, pos)
    worst = int(np.argmax(move.sum(-1)))
    n_ep = int(present[worst].sum())
    raise InfeasibleTrafficError(
        f"env.traffic.start_separated: no separated start found in {attempts} rounds at "
        f"density N = {n_ep} (threshold {float(dmin[worst][present[worst]].max()):g} m, "
        f"volume {sc.volume!r}): the lanes cannot hold that many aircraft without a pair in "
        f"LOS; lower the density or the threshold, or set env.traffic.start_separated: false")
