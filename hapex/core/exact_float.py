"""Exactly rounded float operations in plain Python (Python 3.11 has no ``math.fma``).

:func:`fma` is ``a * b + c`` rounded once, as a fused multiply-add instruction computes it:
the product split exactly into its rounded value and its error (Dekker's product, Veltkamp's
split), and the three summed with ``math.fsum`` (correctly rounded). Exact for finite inputs
whose product neither overflows nor comes within 2**-969 of underflow (any joint angle,
Jacobian or position of this project). Used where a small-vector formula in floats must give
the numbers a BLAS kernel with fused multiply-adds gives (hapex.core.tool_load).
"""

from __future__ import annotations

from math import fsum

_SPLIT = 134217729.0  # 2**27 + 1


def split(a: float) -> tuple[float, float]:
    """``(hi, lo)`` with ``hi + lo == a`` exactly, each of at most 26 significant bits."""
    t = _SPLIT * a
    hi = t - (t - a)
    return hi, a - hi


def fma_split(a: float, a_split: tuple[float, float], b: float, c: float) -> float:
    """``fma(a, b, c)`` with ``a_split == split(a)`` made once (``a`` reused)."""
    p = a * b
    ah, al = a_split
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    return fsum((p, ((ah * bh - p) + ah * bl + al * bh) + al * bl, c))


def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` with one rounding."""
    return fma_split(a, split(a), b, c)
