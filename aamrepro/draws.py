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

import numpy as np

__all__ = ["raw_bits", "uniforms", "normals"]

_U_SCALE = np.float32(2.0**-24)
_ANGLE_SCALE = np.float32(2.0 * np.pi * 2.0**-24)


def raw_bits(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniformly random 32-bit words (uint32) from ``rng``'s bit generator."""
    return rng.bit_generator.random_raw((n + 1) // 2).view(np.uint32)[:n]


def uniforms(bits: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """float32 uniforms on [0, 1) (grid 2**-24) from 32-bit words, elementwise."""
    return np.multiply(np.right_shift(bits, 8), _U_SCALE, out=out, dtype=np.float32,
                       casting="unsafe")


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
    k = np.right_shift(bits, 8)
    r = np.multiply(k[:h], -_U_SCALE, dtype=np.float32, casting="unsafe")
    r += np.float32(1.0)  # exact: (2**24 - k) 2**-24 in (0, 1]
    np.log(r, out=r)
    r *= np.float32(-2.0)
    np.sqrt(r, out=r)
    ang = np.multiply(k[h:], _ANGLE_SCALE, dtype=np.float32, casting="unsafe")
    out = np.empty(n, dtype=np.float32)
    np.cos(ang, out=out[:h])
    np.sin(ang, out=out[h:])
    pairs = out.reshape(2, h)
    np.multiply(pairs, r, out=pairs)
    return out
