"""Reusable work arrays for the simulator's hot path.

Large temporaries (the (N, B N) selection keys, distance scratch) cost more to allocate fresh
every step than to compute: fresh memory is cold in the cache. :func:`scratch` hands out one
persistent array per (name, shape, dtype) and thread; its contents are undefined, and it must
never escape to a caller (only values computed from it may).
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["scratch"]

_local = threading.local()


def scratch(name: str, shape: tuple[int, ...], dtype: type | np.dtype) -> np.ndarray:
    """A work array of ``shape`` and ``dtype`` reused across calls in this thread."""
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    key = (name, shape, np.dtype(dtype))
    buf = cache.get(key)
    if buf is None:
        if len(cache) > 64:  # many shapes in one process: start over rather than grow
            cache.clear()
        buf = cache[key] = np.empty(shape, dtype=dtype)
    return buf
