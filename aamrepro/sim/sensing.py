"""The observation model: noisy self-state, delayed/noisy/dropped neighbours, K-nearest.

Paper §Uncertainty Modeling (eq:self_observations ... eq:dropout_probability) and §State Space
(eq:self_state ... eq:state_dimension); model §5, §7.

Decisions recorded in docs/deviations.md:

- Each aircraft's observed velocity v_hat (eq:observed_velocity_vector) is drawn once per step
  and is what every observer receives for it (the broadcast state), so the delay term of
  eq:delayed_neighbor_position uses the same v_hat_j the aircraft itself sees.
- The K nearest active aircraft within R_local are chosen on TRUE distance (eq:neighbor_set),
  then each of the K entries is dropped with P_drop; the surviving entries are packed nearest
  first and the rest zero-padded.
- Relative positions are observed position minus the observer's own observed position.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from aamrepro import workspace
from aamrepro.config import SensingConfig, SurveillanceConfig
from aamrepro.sim import draws, safety
from aamrepro.sim.dynamics import heading_and_gamma

__all__ = ["Observation", "SELF_DIM", "NEIGHBOR_DIM", "obs_dim", "observed_velocity", "observe"]

SELF_DIM = 7
NEIGHBOR_DIM = 7


def obs_dim(sens: SensingConfig) -> int:
    """d_s = 7 + 7 K (eq:state_dimension), plus one if the separation ablation is on."""
    return SELF_DIM + NEIGHBOR_DIM * sens.k_neighbors + int(sens.include_separation)


@dataclass(frozen=True)
class Observation:
    """Raw observation of every slot: ``obs`` (B, N, d_s) float32 in SI units, ``risk`` (B, N)
    observed LOS risk, ``neighbors`` (B, N, K) the observed slots (-1 = empty)."""

    obs: np.ndarray
    risk: np.ndarray
    neighbors: np.ndarray


def observed_velocity(vel: np.ndarray, z: np.ndarray, surv: SurveillanceConfig) -> np.ndarray:
    """eq:observed_velocity_vector from noisy speed, heading and flight-path angle.

    ``z`` (..., 3) standard normals for (V, psi, gamma).
    """
    speed = np.sqrt((vel * vel).sum(-1))
    psi, gamma = heading_and_gamma(vel)
    v_hat = speed + surv.sigma_speed_mps * z[..., 0]
    psi_hat = psi + np.radians(surv.sigma_heading_deg) * z[..., 1]
    g_hat = gamma + np.radians(surv.sigma_gamma_deg) * z[..., 2]
    cg = np.cos(g_hat)
    return v_hat[..., None] * np.stack([cg * np.cos(psi_hat), cg * np.sin(psi_hat),
                                        np.sin(g_hat)], -1)


_ALL = np.uint64(0xFFFF_FFFF_FFFF_FFFF)
#: Up to this many observers (B N) sort with np.sort (few calls); above, vectorised minimum
#: passes and a sorting network over the K slots (few passes over long rows).
_SMALL_M = 128


class _Layout(NamedTuple):
    """Index tables of a (B, N) batch (built once per shape, read-only)."""

    ar: np.ndarray  # (M,) 0..M-1, M = B N (observer slots, episode-major)
    base: np.ndarray  # (M,) b N: the first slot of the observer's episode
    idx_mask: np.uint64  # low bits of a selection key holding the partner index j
    clear: np.uint64  # ~idx_mask
    jm: np.ndarray  # (N, M) uint64: j, or all ones on the diagonal (not one's own neighbour)


@functools.lru_cache(maxsize=16)
def _layout(b: int, n: int) -> _Layout:
    m = b * n
    ar = np.arange(m)
    i_of = ar % n
    nbits = max(1, (n - 1).bit_length())
    idx_mask = np.uint64((1 << nbits) - 1)
    jm = np.repeat(np.arange(n, dtype=np.uint64)[:, None], m, axis=1)
    jm[i_of, ar] = _ALL
    base = ar - i_of
    for arr in (ar, base, jm):
        arr.setflags(write=False)
    return _Layout(ar=ar, base=base, idx_mask=idx_mask, clear=~idx_mask, jm=jm)


def _sort_slots(km: np.ndarray) -> np.ndarray:
    """Sort (K, M) keys along the K axis: np.sort for few columns, else an odd-even
    transposition network (K rounds of vectorised compare-exchange), in place."""
    k, m = km.shape
    if m <= _SMALL_M:
        return np.sort(km, axis=0)
    for r in range(k):
        lo, hi = km[r % 2:k - 1:2], km[r % 2 + 1:k:2]
        if lo.shape[0]:
            t = np.minimum(lo, hi)
            np.maximum(lo, hi, out=hi)
            lo[...] = t
    return km


def _select(dist_j: np.ndarray, active: np.ndarray, all_active: bool, lay: _Layout, k: int,
            r_local: float, drop: np.ndarray | None, link: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Neighbour slots of every observer: eq:neighbor_set, then dropout, packed.

    ``dist_j`` (N, M) true distances, partner-major (``dist_j[j, b N + i] = d_ij``); ``drop``
    (K, M) bool, slot k of the K nearest dropped (eq:dropout_probability), or None; ``link``
    (N, M) bool partner-major, the link (i, j) is in the burst channel's bad state (D88): a
    slot whose partner's link is bad is dropped too (after the K nearest are chosen, as the
    independent dropout), or None. Returns
    ``(cand, keep)``, both (K, M): the partner index j of each slot and whether the slot is
    filled; the filled slots come first, nearest first.

    The K nearest active partners on true distance are found on uint64 keys: the distance's bit
    pattern (monotone for non-negative floats) with the partner index in its lowest bits, so
    that a minimum or a sort of the keys also names the partner (this coarsens distances by at
    most 2^6 ulp ~ 1e-14 relative: exact ties and near-ties go to the lower index). Then a slot
    beyond R_local, without a partner, dropped or of an inactive observer gets the all-ones key
    and sorting the K slot keys packs the survivors first.
    """
    n, m = dist_j.shape
    bits = dist_j.view(np.uint64)
    if m <= _SMALL_M:
        key = bits & lay.clear
    else:
        key = np.bitwise_and(bits, lay.clear,
                             out=workspace.scratch("sensing.key", dist_j.shape, np.uint64))
    key |= lay.jm
    if not all_active:
        gone_at = np.flatnonzero(~active.reshape(m))  # inactive partners b N + j
        key.reshape(n, -1, n)[gone_at % n, gone_at // n] = _ALL
    if m <= _SMALL_M:  # few observers: R_local on the keys, then one sort
        np.putmask(key, dist_j > r_local, _ALL)
        km = np.sort(key, axis=0)[:k]
        if km.shape[0] < k:  # fewer aircraft than slots
            km = np.concatenate([km, np.full((k - km.shape[0], m), _ALL)])
        gone = drop
        if link is not None:
            bad = link.reshape(-1).take(
                np.bitwise_and(km, lay.idx_mask).astype(np.intp) * m + lay.ar, mode="clip")
            gone = bad if gone is None else gone | bad
    else:  # K passes of a vectorised minimum, each taking its partner out of the next one
        km = np.empty((k, m), dtype=np.uint64)
        flat = key.reshape(-1)
        for s in range(k):
            np.minimum.reduce(key, axis=0, out=km[s])
            if s + 1 < k:
                j = np.bitwise_and(km[s], lay.idx_mask).astype(np.intp)
                j *= m
                j += lay.ar
                np.put(flat, j, _ALL, mode="clip")
        cand = np.bitwise_and(km, lay.idx_mask).astype(np.intp)
        gone = dist_j.reshape(-1).take(cand * m + lay.ar, mode="clip") > r_local
        if drop is not None:
            gone |= drop
        if link is not None:
            gone |= link.reshape(-1).take(cand * m + lay.ar, mode="clip")
    if not all_active:
        inactive = ~active.reshape(m)
        gone = inactive if gone is None else gone | inactive
    if gone is not None:
        np.copyto(km, _ALL, where=gone)
        km = _sort_slots(km)
    keep = km != _ALL
    cand = np.bitwise_and(km, lay.idx_mask, out=km).astype(np.intp)
    return cand, keep


@functools.lru_cache(maxsize=64)
def _surv_consts(surv: SurveillanceConfig, sens: SensingConfig) -> SimpleNamespace:
    """0-d / small float32 arrays of a surveillance setting (bound faster than Python floats)."""
    f32 = np.float32
    sig_v = (surv.sigma_speed_mps, surv.sigma_heading_deg, surv.sigma_gamma_deg)
    return SimpleNamespace(
        normals=bool(surv.sigma_pos_self_m or surv.sigma_pos_neighbor_m or surv.sigma_energy_rel
                     or any(sig_v)),
        pos_self=np.array(surv.sigma_pos_self_m, f32) if surv.sigma_pos_self_m else None,
        pos_nbr=np.array(surv.sigma_pos_neighbor_m, f32) if surv.sigma_pos_neighbor_m else None,
        speed=np.array(surv.sigma_speed_mps, f32) if surv.sigma_speed_mps else None,
        angles=(np.radians([[surv.sigma_heading_deg], [surv.sigma_gamma_deg]]).astype(f32)
                if surv.sigma_heading_deg or surv.sigma_gamma_deg else None),
        velocity=any(sig_v),
        energy=np.array(surv.sigma_energy_rel, f32) if surv.sigma_energy_rel else None,
        tau=bool(surv.tau_max_s), drop=bool(surv.p_dropout),
        one=np.array(1.0, f32), zero=np.array(0.0), one64=np.array(1.0),
        r_local=np.array(sens.r_local_m), tiny=np.array(1e-9),
    )


def observe(pos: np.ndarray, vel: np.ndarray, energy: np.ndarray, active: np.ndarray,
            dmin: np.ndarray, rng: np.random.Generator, surv: SurveillanceConfig,
            sens: SensingConfig, dist: np.ndarray | None = None,
            link_bad: np.ndarray | None = None) -> Observation:
    """Observations of all B x N slots; inactive slots get all-zero rows.

    ``dist`` (B, N, N) may pass the true distance matrix of ``pos`` when the caller has it
    (symmetric; the simulator passes a view of :func:`aamrepro.sim.safety.distance_jmajor`).
    ``link_bad`` (B, N, N) bool: the burst channel's bad links (observer i, neighbour j), whose
    entries are dropped besides the independent dropout (``SimState.link_bad``, D88); None:
    no bursts. It draws nothing here (the simulator advances the channel in its step).

    Random draws per step, one block in this fixed order, of a size that depends only on
    (B, N, K) and not on the values, the sigmas or which aircraft are active (so the stream
    stays aligned across surveillance presets): 7 + 3K float32 standard normals per slot
    (self position 3, speed/heading/flight-path angle 3, energy 1, then K x 3 neighbour position
    noises), then 2K float32 uniforms per slot (K dropout, K delay). See :mod:`aamrepro.sim.draws`.
    Noise terms whose sigma is zero are skipped (the draws are still made).

    Arithmetic: the observation is float32, and so is its arithmetic (positions rounded to
    float32 first, trigonometry of the observed velocity included); a relative position is the
    neighbour's delayed, noisy position minus the observer's own observed position. The
    neighbour selection uses the float64 true distances.
    """
    b, n = active.shape
    k = sens.k_neighbors
    m = b * n
    lay = _layout(b, n)
    cs = _surv_consts(surv, sens)
    width = obs_dim(sens)
    n_norm = (SELF_DIM + 3 * k) * m
    n_even = n_norm + n_norm % 2
    bits = draws.raw_bits(rng, n_even + 2 * k * m)
    if cs.normals:
        z = draws.normals(bits[:n_even])[:n_norm].reshape(SELF_DIM + 3 * k, m)
    u = bits[n_even:].reshape(2 * k, m)  # dropout, delay

    act = active.reshape(m)
    all_active = np.count_nonzero(act) == m
    pos_t = pos.reshape(m, 3).T
    vel_t = vel.reshape(m, 3).T
    obs_t = np.empty((width, m), dtype=np.float32)

    # eq:self_observations, eq:self_position_noise_distribution (float32 from here on)
    p_self = obs_t[0:3]
    p_self[...] = pos_t
    pos32 = p_self.copy() if cs.pos_self is not None else p_self  # true positions
    if cs.pos_self is not None:
        p_self += z[0:3] * cs.pos_self
    # eq:observed_velocity_vector from noisy (V, psi, gamma), in float32
    if cs.velocity:
        v = obs_t[3:6]
        v[...] = vel_t
        sq = v * v
        h2 = sq[0] + sq[1]
        x = np.empty((2, m), dtype=np.float32)
        x[0] = v[0]
        np.sqrt(h2, out=x[1])
        ang = np.arctan2(v[1:3], x)  # psi = atan2(vy, vx), gamma = atan2(vz, |v_xy|)
        h2 += sq[2]
        speed = np.sqrt(h2, out=h2)
        if cs.speed is not None:
            speed += z[3] * cs.speed
        if cs.angles is not None:
            ang += z[4:6] * cs.angles
        cos, sin = np.cos(ang), np.sin(ang)
        cos[1] *= speed  # V cos(gamma)
        np.multiply(cos[1], cos[0], out=v[0])
        np.multiply(cos[1], sin[0], out=v[1])
        np.multiply(speed, sin[1], out=v[2])
    else:
        obs_t[3:6] = vel_t
    if cs.energy is not None:
        f = z[6] * cs.energy
        f += cs.one
        np.multiply(energy.reshape(m), f, out=obs_t[6])
    else:
        obs_t[6] = energy.reshape(m)
    if sens.include_separation:
        obs_t[-1] = dmin.reshape(m)

    # eq:neighbor_set on true distance, K nearest, nearest first; eq:dropout_probability;
    # the survivors packed nearest first.
    if dist is None:
        dist_j = safety.distance_jmajor(pos_t, b, n).reshape(n, m)
    else:
        dist_j = np.ascontiguousarray(np.asarray(dist, dtype=np.float64).transpose(1, 0, 2)
                                      ).reshape(n, m)
    drop = None
    if cs.drop:
        drop = draws.below(u[:k], surv.p_dropout)
    link = None
    if link_bad is not None:  # partner-major, as dist_j: link[j, b N + i] = bad(i, j)
        link = np.ascontiguousarray(np.asarray(link_bad, dtype=bool).transpose(2, 0, 1)
                                    ).reshape(n, m)
    cand, keep = _select(dist_j, active, all_active, lay, k, cs.r_local, drop, link)

    # eq:delayed_neighbor_position, eq:neighbor_position_noise (tau and noise stay per slot):
    # rel = p_j - v_hat_j tau + eps_p - p_hat_i
    glob = cand + lay.base
    nbr = obs_t[SELF_DIM:SELF_DIM + NEIGHBOR_DIM * k].reshape(k, NEIGHBOR_DIM, m)
    rel = nbr[:, 0:3]
    np.subtract(pos32.take(glob, axis=1, mode="clip").transpose(1, 0, 2), p_self, out=rel)
    v_j = nbr[:, 3:6]
    v_j[...] = obs_t[3:6].take(glob, axis=1, mode="clip").transpose(1, 0, 2)
    if cs.tau:
        draws.uniforms(u[k:], out=nbr[:, 6], high=surv.tau_max_s)
        rel -= v_j * nbr[:, 6:7]
    else:
        nbr[:, 6] = 0.0
    if cs.pos_nbr is not None:
        rel += z[SELF_DIM:].reshape(k, 3, m) * cs.pos_nbr
    np.multiply(nbr, keep[:, None, :], out=nbr)  # keep is False for inactive observers
    if not all_active:
        np.multiply(obs_t[:SELF_DIM], act, out=obs_t[:SELF_DIM])
        if sens.include_separation:
            obs_t[-1] *= act

    # observed LOS risk on the observed distances (safety.observed_risk, per slot)
    d_hat = np.add.reduce(rel * rel, axis=1)
    np.sqrt(d_hat, out=d_hat)
    r = np.divide(d_hat, np.maximum(dmin.reshape(m), cs.tiny))
    np.subtract(cs.one64, r, out=r)
    np.maximum(r, cs.zero, out=r)
    r *= keep
    risk = np.add.reduce(r, axis=0)

    neighbors = np.where(keep, cand, -1)
    return Observation(obs=np.ascontiguousarray(obs_t.T).reshape(b, n, width),
                       risk=risk.reshape(b, n),
                       neighbors=np.ascontiguousarray(neighbors.T).reshape(b, n, k))
