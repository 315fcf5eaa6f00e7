"""Safety metrics: distances, LOS and collision matrices, run/event extraction, observed risk.

Paper §Safety Metrics (eq:aircraft_pair_distance ... eq:agent_collision_count); model §9.
"""

from __future__ import annotations

import numpy as np

from aamrepro import workspace

__all__ = [
    "pairwise_distance",
    "los_matrices",
    "runs",
    "pair_events",
    "observed_risk",
    "upper_pairs",
    "distance_jmajor",
    "count_partners",
    "VOLUMES",
    "los_distance",
    "los_distance_jmajor",
    "los_pairs",
]

#: The protected volumes of the LOS test (``env.safety.volume``, model §9, D86).
VOLUMES: tuple[str, ...] = ("sphere", "cylinder")


def pairwise_distance(pos: np.ndarray) -> np.ndarray:
    """eq:aircraft_pair_distance: d_ij = |p_j - p_i| for (..., N, 3) positions -> (..., N, N).

    Component-wise: a reduction over a trailing axis of length 3 is several times slower in
    numpy than three broadcast differences.
    """
    x, y, z = pos[..., 0], pos[..., 1], pos[..., 2]
    dx = x[..., None, :] - x[..., :, None]
    dy = y[..., None, :] - y[..., :, None]
    dz = z[..., None, :] - z[..., :, None]
    dx *= dx
    dy *= dy
    dz *= dz
    dx += dy
    dx += dz
    return np.sqrt(dx, out=dx)


def distance_jmajor(pos_t: np.ndarray, b: int, n: int) -> np.ndarray:
    """eq:aircraft_pair_distance for B episodes of N aircraft in the simulator's internal layout.

    ``pos_t`` (3, B*N) component-major positions. Returns ``D`` (N, B, N) with
    ``D[j, b, i] = d_ij`` of episode b, so that the partners j of an observer i run along the
    leading axis (reductions over partners are then contiguous vector operations) and, the
    matrix being symmetric, ``D.transpose(1, 0, 2)`` is the usual (B, N, N) distance matrix. Same
    operation order as :func:`pairwise_distance` (so the same values, bit for bit).
    """
    if b * n * n <= 4096:  # small: one broadcast over the three components (few calls)
        p = pos_t.reshape(3, b, n)
        diff = np.empty((3, n, b, n))
        np.subtract(p[:, None, :, :], p.transpose(0, 2, 1)[:, :, :, None], out=diff)
        diff *= diff
        out = np.add.reduce(diff, axis=0)  # adds the components in order, as below
        return np.sqrt(out, out=out)
    # explicit C-order buffers: numpy would lay a broadcast's result out in (B, N, N) order
    out = np.empty((n, b, n))
    tmp = workspace.scratch("safety.distance", out.shape, out.dtype)
    for c in range(3):
        x = pos_t[c].reshape(b, n)
        dst = out if c == 0 else tmp
        np.subtract(x[None, :, :], x.T[:, :, None], out=dst)
        dst *= dst
        if c:
            out += tmp
    return np.sqrt(out, out=out)


def count_partners(flags: np.ndarray) -> np.ndarray:
    """Number of True entries along axis 0 of a bool array (partners per observer), as intp."""
    if flags.shape[0] < 256:
        return np.add.reduce(flags.view(np.uint8), axis=0, dtype=np.uint8).astype(np.intp)
    return np.count_nonzero(flags, axis=0)


def los_matrices(dist: np.ndarray, dmin: np.ndarray, present: np.ndarray,
                 d_col: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LOS and collision indicators among the aircraft flagged ``present`` (..., N).

    Returns ``(los_dir, los_pair, col_pair)``: ``los_dir[i, j]`` is eq:pairwise_los_indicator,
    d_ij < D_min of i's type (so L_i = los_dir.sum(-1), eq:agent_los_count); ``los_pair`` is the
    symmetric "either side's threshold" pair flag used for events (model §9 [A]); ``col_pair`` is
    eq:pairwise_collision_indicator, d_ij < D_col.
    """
    n = dist.shape[-1]
    both = present[..., :, None] & present[..., None, :] & ~np.eye(n, dtype=bool)
    los_dir = (dist < dmin[..., :, None]) & both
    los_pair = los_dir | np.swapaxes(los_dir, -1, -2)
    col_pair = (dist < d_col) & both
    return los_dir, los_pair, col_pair


def los_distance(pos: np.ndarray, dist: np.ndarray | None = None, volume: str = "sphere",
                 band_m: float = 150.0) -> np.ndarray:
    """The distance on which the LOS test ``< D_min`` is taken, for (..., N, 3) positions.

    The one home of the LOS definition (model §9, D86): under the paper's ``sphere`` it is
    d_ij itself (eq:aircraft_pair_distance; ``dist`` when given, so the values are those of the
    simulator's cache); under the ATM ``cylinder`` it is the horizontal distance
    sqrt(dx^2 + dy^2) where |dz| < ``band_m`` and +inf elsewhere, so that ``< D_min`` reads
    "horizontally within D_min and vertically within the band".
    """
    if volume == "sphere":
        return dist if dist is not None else pairwise_distance(pos)
    if volume != "cylinder":
        raise ValueError(f"volume = {volume!r}; allowed: {VOLUMES} (env.safety.volume)")
    x, y, z = pos[..., 0], pos[..., 1], pos[..., 2]
    dx = x[..., None, :] - x[..., :, None]
    dy = y[..., None, :] - y[..., :, None]
    dz = np.abs(z[..., None, :] - z[..., :, None])
    h = np.sqrt(dx * dx + dy * dy)
    h[dz >= band_m] = np.inf
    return h


def los_distance_jmajor(pos_t: np.ndarray, b: int, n: int, dist: np.ndarray, volume: str,
                        band_m: float) -> np.ndarray:
    """:func:`los_distance` in the simulator's partner-major layout: ``(N, B, N)`` with
    ``[j, b, i]`` the LOS distance of pair (i, j) of episode b; ``pos_t`` (3, B N)
    component-major, ``dist`` the (N, B, N) output of :func:`distance_jmajor` (returned as is
    under the sphere, so the paper's reading costs nothing)."""
    if volume == "sphere":
        return dist
    # explicit C-order buffers, as distance_jmajor: [j, b, i] = component of p_i - p_j
    h = np.empty((n, b, n))
    tmp = workspace.scratch("safety.cylinder", h.shape, h.dtype)
    for c in range(2):
        x = pos_t[c].reshape(b, n)
        dst = h if c == 0 else tmp
        np.subtract(x[None, :, :], x.T[:, :, None], out=dst)
        dst *= dst
    h += tmp
    np.sqrt(h, out=h)
    z = pos_t[2].reshape(b, n)
    np.subtract(z[None, :, :], z.T[:, :, None], out=tmp)
    np.abs(tmp, out=tmp)
    np.copyto(h, np.inf, where=tmp >= band_m)  # outside the vertical band: never in LOS
    return h


def los_pairs(pos: np.ndarray, dist: np.ndarray, dmin: np.ndarray, present: np.ndarray,
              d_col: float, volume: str = "sphere", band_m: float = 150.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`los_matrices` under ``volume``: LOS on :func:`los_distance`, the collision on the
    true distance ``dist`` (model §9; D86)."""
    los_dir, los_pair, _ = los_matrices(los_distance(pos, dist, volume, band_m), dmin, present,
                                        d_col)
    if volume == "sphere":
        return los_dir, los_pair, _
    _, _, col = los_matrices(dist, dmin, present, d_col)
    return los_dir, los_pair, col


def upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (i, j) of the unordered pairs i < j of n aircraft."""
    return np.triu_indices(n, k=1)


def runs(flags: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along axis 0 of ``flags`` (T, ...).

    Returns ``(where, start, length, open_at_end)``: ``where`` is a tuple of index arrays into the
    trailing axes, one entry per run; ``start`` the first step; ``length`` the number of steps;
    ``open_at_end`` whether the run reaches the last step (it may continue past the episode).
    Vectorised: one pass of ``np.diff`` over the padded series.
    """
    f = np.asarray(flags, dtype=bool)
    t = f.shape[0]
    moved = np.moveaxis(f, 0, -1).reshape(-1, t)
    pad = np.zeros((moved.shape[0], 1), dtype=np.int8)
    edges = np.diff(np.concatenate([pad, moved.astype(np.int8), pad], axis=1), axis=1)
    row_s, start = np.nonzero(edges == 1)
    row_e, stop = np.nonzero(edges == -1)
    # nonzero is row-major, so starts and stops of a row come out in matching order.
    assert np.array_equal(row_s, row_e)
    where = np.unravel_index(row_s, f.shape[1:]) if f.ndim > 1 else ()
    length = stop - start
    return where, start, length, stop == t


def pair_events(flags: np.ndarray, distance: np.ndarray | None = None,
                dt: float = 1.0) -> dict[str, np.ndarray]:
    """Pair events (model §9 [A]): maximal runs of consecutive steps in which a pair is flagged.

    ``flags`` (T, B, P) for P pairs of B episodes; ``distance`` (T, B, P) optional, for each
    event's minimum distance. Returns 1-D arrays ``b, p, start, duration`` (s),
    ``min_distance`` (NaN without distances) and ``open_at_end``.
    """
    flags = np.asarray(flags, dtype=bool)
    if flags.ndim != 3:
        raise ValueError(f"flags must have shape (T, B, P); got {flags.shape}")
    (b, p), start, length, open_end = runs(flags)
    if distance is not None and b.size:
        distance = np.asarray(distance, dtype=float)
        if distance.shape != flags.shape:
            raise ValueError(f"distance shape {distance.shape} != flags shape {flags.shape}")
        masked = np.where(flags, distance, np.inf)
        # Minimum over each run: a cumulative minimum that restarts at run starts would need a
        # loop; instead gather the (short) runs with a padded index grid.
        steps = start[:, None] + np.arange(int(length.max()))[None, :]
        valid = steps < (start + length)[:, None]
        vals = masked[np.minimum(steps, flags.shape[0] - 1), b[:, None], p[:, None]]
        min_d = np.where(valid, vals, np.inf).min(axis=1)
    else:
        min_d = np.full(b.shape, np.nan)
    return {"b": b, "p": p, "start": start, "duration": length * dt, "min_distance": min_d,
            "open_at_end": open_end}


def observed_risk(rel_dist: np.ndarray, valid: np.ndarray, dmin: np.ndarray) -> np.ndarray:
    """Observed LOS risk (model §9 [A]): sum over observed neighbours of max(0, 1 - d_hat / D_min).

    ``rel_dist`` (..., K) observed distances, ``valid`` (..., K) slot filled, ``dmin`` (...).
    """
    r = np.maximum(0.0, 1.0 - rel_dist / dmin[..., None])
    return np.where(valid, r, 0.0).sum(-1)
