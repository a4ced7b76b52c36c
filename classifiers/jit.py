"""One configuration for the compiled loops of the hot paths (numba).

Per-pixel and per-point work that numpy can only express as many passes over memory (the
pairwise coupling iteration, the quadratic decision values, the row-sequential range outlier
rule, per-patch moments) is written as plain loops and compiled by numba:

* ``cache=True``: compiled once per machine and kept next to the module (``__pycache__``), so
  only the first run pays the compilation (a few seconds);
* ``error_model="numpy"``: a float division by zero gives inf/NaN as in numpy instead of raising
  — without it every division carries a check and no loop is vectorised (measured 3-4x);
* no ``fastmath``: operations keep IEEE semantics and their order, so results are the same on
  every run and agree with the numpy/LIBSVM definitions to rounding. The one exception is
  opt-in (``fma=True``): LLVM may fuse ``a * b + c`` into one fused multiply-add (fastmath's
  ``contract`` flag alone: one rounding instead of two, deterministic on a given machine), for
  the sums of products of the quadratic decision values (which BLAS computed with FMA too) and
  of the pairwise coupling.
"""

from __future__ import annotations

import numba

__all__ = ["jit"]


def jit(function=None, *, fma: bool = False):
    """Compile ``function`` with the project's numba settings (see module docstring); use as
    ``@jit`` or ``@jit(fma=True)``."""
    options = dict(cache=True, error_model="numpy", nogil=True)
    if fma:
        options["fastmath"] = {"contract"}
    if function is None:
        return numba.njit(**options)
    return numba.njit(**options)(function)
