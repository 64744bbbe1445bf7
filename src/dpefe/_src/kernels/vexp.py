"""``exp(-d)`` of a whole array in straight-line arithmetic that LLVM vectorises (compiled).

numba calls libm's scalar ``exp`` in a loop (its vectorised math needs an SVML-patched LLVM, which the pip wheels
of llvmlite are not), about 5 ns a call; DPEFE's backward pass takes ``(U - 1) S`` of them per step. Here the
classic reduction ``x = k ln 2 + r`` (``k`` the nearest integer to ``x / ln 2``, ``ln 2`` split in two so that
``k ln 2`` is exact, ``|r| <= ln(2) / 2``) and the Taylor series of ``exp(r)`` to degree 13 (truncation error
below 4e-18 relative) give ``exp(x) = 2^k exp(r)`` within one unit in the last place of libm's, with ``2^k``
built from its bits. The rounding of ``k`` and the bits are integer operations on the float's bit pattern (the
"shifter" constant ``1.5 * 2^52``), with no branch, so every step vectorises.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["exp_neg", "EXP_NEG_LIMIT"]

#: Beyond ``d = 708``, ``exp(-d)`` (below 3.3e-308) is subnormal or 0; :func:`exp_neg` gives 0 there.
EXP_NEG_LIMIT = 708.0

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # its low 32 bits are zero: k * _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
_SHIFTER = 6755399441055744.0  # 1.5 * 2^52: x + _SHIFTER rounds x to an integer held in the low bits
_SHIFTER_BITS = 0x4338000000000000
_SERIES = tuple(1.0 / float(np.prod(np.arange(1, k + 1, dtype=float))) for k in range(13, -1, -1))  # 1/k!, k = 13..0


@njit(cache=True, fastmath={"contract"})  # fused multiply-adds in the series
def exp_neg(d, out, bits):  # pragma: no cover - compiled
    """``out[i] = exp(-d[i])`` for ``0 <= d[i] < EXP_NEG_LIMIT``, else 0 (NaN included).

    ``d``, ``out`` ``[n]`` float64, distinct arrays (``out`` holds ``k`` until the last pass); ``bits`` ``[n]``
    int64 scratch.
    """
    n = d.size
    scale = bits.view(np.float64)
    for i in range(n):  # k = round(-d / ln 2): as the low bits of a float, and as that float minus the shifter
        t = _clamped(d[i]) * _LOG2E + _SHIFTER
        scale[i] = t
        out[i] = t - _SHIFTER  # exact; converting k from the integer bits does not vectorise as well
    for i in range(n):  # 2^k from the bits of k
        bits[i] = (bits[i] - _SHIFTER_BITS + 1023) << 52
    for i in range(n):
        di = d[i]
        x = _clamped(di)
        k = out[i]
        r = (x - k * _LN2_HI) - k * _LN2_LO
        p = _SERIES[0]  # Horner's rule; 0 * r + 1/13! would be the same number a step later
        for c in _SERIES[1:]:
            p = p * r + c
        inside = (di < EXP_NEG_LIMIT) & (di >= 0.0)
        out[i] = p * scale[i] if inside else 0.0


@njit(cache=True, inline="always")
def _clamped(d):  # pragma: no cover - compiled
    """``-d`` within ``[-EXP_NEG_LIMIT, 0]`` (NaN to 0), by selects: ``min``/``max`` stop the vectorisation."""
    x = -(d if d < EXP_NEG_LIMIT else EXP_NEG_LIMIT)
    return x if x < 0.0 else 0.0
