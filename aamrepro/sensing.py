"""The observation model: noisy self-state, delayed/noisy/dropped neighbours, K-nearest.

Paper §Uncertainty Modeling (eq:self_observations ... eq:dropout_probability) and §State Space
(eq:self_state ... eq:state_dimension); SPEC §5, §7.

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

from dataclasses import dataclass

import numpy as np

from aamrepro.config import SensingConfig, SurveillanceConfig
from aamrepro.dynamics import heading_and_gamma
from aamrepro.safety import observed_risk, pairwise_distance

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


def observe(pos: np.ndarray, vel: np.ndarray, energy: np.ndarray, active: np.ndarray,
            dmin: np.ndarray, rng: np.random.Generator, surv: SurveillanceConfig,
            sens: SensingConfig, dist: np.ndarray | None = None) -> Observation:
    """Observations of all B x N slots; inactive slots get all-zero rows.

    ``dist`` (B, N, N) may pass the true distance matrix of ``pos`` when the caller has it.
    Random draws per step, in this fixed order and independent of the values (so the stream does
    not depend on which aircraft are active): self (B, N, 7) normals; dropout uniforms (B, N, K);
    delays (B, N, K); neighbour position normals (B, N, K, 3).
    """
    b, n = active.shape
    k = sens.k_neighbors
    z_self = rng.standard_normal((b, n, 7))
    u_drop = rng.random((b, n, k))
    u_tau = rng.random((b, n, k))
    z_nbr = rng.standard_normal((b, n, k, 3))

    # eq:self_observations, eq:self_position_noise_distribution, eq:observed_velocity_vector
    p_hat = pos + surv.sigma_pos_self_m * z_self[..., 0:3]
    v_hat = observed_velocity(vel, z_self[..., 3:6], surv)
    e_hat = energy * (1.0 + surv.sigma_energy_rel * z_self[..., 6])

    # eq:neighbor_set on true distance, K nearest, nearest first.
    if dist is None:
        dist = pairwise_distance(pos)
    ok = active[:, :, None] & active[:, None, :]
    ok[:, np.arange(n), np.arange(n)] = False
    ok &= dist <= sens.r_local_m
    key = np.where(ok, dist, np.inf)
    kk = min(k, n)
    if n > kk:
        cand = np.argpartition(key, kk - 1, axis=-1)[..., :kk]
    else:
        cand = np.broadcast_to(np.arange(n), (b, n, n)).copy()
    bi = np.arange(b)[:, None, None]
    ni = np.arange(n)[None, :, None]
    cand_key = key[bi, ni, cand]
    order = np.argsort(cand_key, axis=-1, kind="stable")
    cand = np.take_along_axis(cand, order, -1)
    valid = np.isfinite(np.take_along_axis(cand_key, order, -1))
    if kk < k:  # fewer aircraft than slots
        cand = np.concatenate([cand, np.zeros((b, n, k - kk), dtype=cand.dtype)], -1)
        valid = np.concatenate([valid, np.zeros((b, n, k - kk), dtype=bool)], -1)

    # eq:dropout_probability, then pack the survivors nearest first.
    keep = valid & (u_drop >= surv.p_dropout)
    if not keep.all():
        pack = np.argsort(~keep, axis=-1, kind="stable")
        cand = np.take_along_axis(cand, pack, -1)
        keep = np.take_along_axis(keep, pack, -1)

    # eq:delayed_neighbor_position, eq:neighbor_position_noise (tau and noise stay per slot).
    tau = surv.tau_max_s * u_tau
    p_j = pos[bi, cand]
    v_j = v_hat[bi, cand]
    rel = p_j - v_j * tau[..., None] + surv.sigma_pos_neighbor_m * z_nbr - p_hat[:, :, None, :]

    keep &= active[:, :, None]
    width = SELF_DIM + NEIGHBOR_DIM * k + int(sens.include_separation)
    obs = np.zeros((b, n, width), dtype=np.float32)
    obs[..., 0:3] = p_hat
    obs[..., 3:6] = v_hat
    obs[..., 6] = e_hat
    nbr = obs[..., SELF_DIM:SELF_DIM + NEIGHBOR_DIM * k].reshape(b, n, k, NEIGHBOR_DIM)
    nbr[..., 0:3] = rel
    nbr[..., 3:6] = v_j
    nbr[..., 6] = tau
    nbr *= keep[..., None]
    if sens.include_separation:
        obs[..., -1] = dmin
    obs *= active[..., None]

    rx, ry, rz = rel[..., 0], rel[..., 1], rel[..., 2]
    rel_dist = np.sqrt(rx * rx + ry * ry + rz * rz)
    risk = observed_risk(rel_dist, keep, np.maximum(dmin, 1e-9))
    neighbors = np.where(keep, cand, -1)
    return Observation(obs=obs, risk=risk, neighbors=neighbors)
