"""Fast float32 random draws for the simulator's hot path.

The simulator needs about 30 standard normals and a few uniforms per aircraft and step. numpy's
``Generator.standard_normal`` (ziggurat, one C call per value) is several times slower than
building them from raw bits with vectorised float32 arithmetic, so the hot path does the
latter:

- :func:`raw_bits` takes 32-bit words from the Generator's own bit generator
  (``rng.bit_generator.random_raw``), so every draw is a deterministic function of the
  Generator's state and advances it;
- :func:`uniforms` maps a word to ``(w >> 8) * 2**-24``, uniform on [0, 1) on a 2**-24 grid
  (the same mapping as ``Generator.random(dtype=np.float32)``);
- :func:`normals` applies the Box-Muller transform to pairs of such uniforms: exactly standard
  normal up to the float32 grid (tails are cut at sqrt(-2 ln 2**-24) = 5.77 sigma).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["raw_bits", "uniforms", "below", "normals"]

# 0-d array constants: numpy binds them faster than Python scalars in small-array arithmetic
_SHIFT = np.array(8, dtype=np.uint32)
_ONE_24 = np.array(1 << 24, dtype=np.uint32)
_U_SCALE = np.array(2.0**-24, dtype=np.float32)
_ANGLE_SCALE = np.array(2.0 * np.pi * 2.0**-24, dtype=np.float32)
_MINUS_TWO = np.array(-2.0, dtype=np.float32)


def raw_bits(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniformly random 32-bit words (uint32) from ``rng``'s bit generator."""
    return rng.bit_generator.random_raw((n + 1) // 2).view(np.uint32)[:n]


def uniforms(bits: np.ndarray, out: np.ndarray | None = None, high: float = 1.0) -> np.ndarray:
    """float32 uniforms on [0, high) (grid high 2**-24) from 32-bit words, elementwise."""
    u = (bits >> _SHIFT).astype(np.float32)  # exact: < 2**24
    scale = _U_SCALE if high == 1.0 else np.array(high * 2.0**-24, dtype=np.float32)
    return np.multiply(u, scale, out=out if out is not None else u)


def below(bits: np.ndarray, p: float) -> np.ndarray:
    """``uniforms(bits) < p``, elementwise, in integer arithmetic: u = k 2**-24 < p exactly
    when the integer k < ceil(p 2**24)."""
    return (bits >> _SHIFT) < np.array(math.ceil(p * 2**24), dtype=np.uint32)


def normals(bits: np.ndarray) -> np.ndarray:
    """float32 standard normals from an even number of 32-bit words (Box-Muller).

    The first half of ``bits`` gives the radii r = sqrt(-2 ln u1) with u1 = 1 - u in (0, 1],
    the second half the angles 2 pi u2; the result is ``[r cos, r sin]``, each half independent
    N(0, 1).
    """
    n = bits.size
    if n % 2:
        raise ValueError(f"Box-Muller needs an even number of words; got {n}")
    h = n // 2
    k = bits >> _SHIFT
    r = (_ONE_24 - k[:h]).astype(np.float32)  # exact: 2**24 (1 - u) in (0, 2**24]
    r *= _U_SCALE
    np.log(r, out=r)
    r *= _MINUS_TWO
    np.sqrt(r, out=r)
    ang = k[h:].astype(np.float32)
    ang *= _ANGLE_SCALE
    out = np.empty(n, dtype=np.float32)
    np.cos(ang, out=out[:h])
    np.sin(ang, out=out[h:])
    pairs = out.reshape(2, h)
    np.multiply(pairs, r, out=pairs)
    return out
