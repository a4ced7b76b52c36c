"""exp of the per-pixel Platt values, compiled, in a third of numpy's time on CPUs without AVX-512.

Every pixel of every frame needs one ``exp(A f + B)`` per SVM pair for LIBSVM's sigmoid. numpy
vectorises float64 ``exp`` only with AVX-512; elsewhere (AVX2 machines such as this project's)
it calls the C library once per element, 10 ns each, about 2 s of a 35 m replay. Here the
textbook reduction (Cody and Waite: ``x = k ln 2 + r``, ``|r| <= ln 2 / 2``), a degree-13
Taylor polynomial of ``exp(r)`` (truncation below 1e-17) and the scale ``2^k`` from the
exponent bits vectorise: 3 ns an element (measured, 230,000 values).

Accuracy: within 1 ulp of ``np.exp`` (about one value in ten differs in its last bit; tested);
LIBSVM's own sigmoid uses the C library's ``exp``, so probabilities agree with it to rounding as
before. Arguments are clamped to [-708, 709], which keeps ``2^k`` a normal double: beyond, the
result is ``exp(-708)`` or ``exp(709)`` instead of a subnormal, 0 or inf, which gives the same
clipped sigmoid ``1 / (1 + e)`` (1 or below LIBSVM's 1e-7 floor either way). NaN stays NaN.
"""

from __future__ import annotations

import math

import numpy as np

from classifiers.jit import jit

__all__ = ["exp_in_place", "LOW", "HIGH"]

LOW, HIGH = -708.0, 709.0  # the clamp (see module docstring)
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in 32 bits (k * _LN2_HI is exact), then the rest
_LN2_LO = 1.90821492927058770002e-10
_C = tuple(1.0 / math.factorial(n) for n in range(2, 14))
(_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13) = _C


@jit(fma=True)
def exp_in_place(x, bits):
    """``x`` (1-D, contiguous) = ``exp(x)`` as described in the module docstring; ``bits``
    (int64, at least ``x``'s size) is scratch for the scales."""
    n = x.shape[0]
    for i in range(n):
        v = x[i]
        c = min(max(v, LOW), HIGH)
        k = np.rint(c * _LOG2E)
        r = (c - k * _LN2_HI) - k * _LN2_LO
        p = _C13
        p = p * r + _C12
        p = p * r + _C11
        p = p * r + _C10
        p = p * r + _C9
        p = p * r + _C8
        p = p * r + _C7
        p = p * r + _C6
        p = p * r + _C5
        p = p * r + _C4
        p = p * r + _C3
        p = p * r + _C2
        p = p * (r * r) + r + 1.0
        x[i] = p if v == v else v
        bits[i] = (np.int64(k) + 1023) << 52
    scale = bits[:n].view(np.float64)
    for i in range(n):
        x[i] = x[i] * scale[i]
