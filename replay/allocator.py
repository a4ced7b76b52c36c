"""Keep freed memory in the process, so that per-frame arrays do not page-fault every frame.

A frame of the visual pipeline allocates and frees some 50 MB of arrays (feature images,
points, cell indices). With glibc's default malloc, blocks that large are returned to the
operating system when freed, and the next frame pays for fresh pages: measured ~3400 page
faults and ~5 ms of CPU time per 640x480 frame (docs/visual.md). Raising malloc's mmap and trim
thresholds keeps the memory in the process for reuse, as a long-running rover process would
want; the price is that the process keeps its peak heap until it exits.

Called by the ``tortoise`` command at start-up; library users running their own loop can call
:func:`retain_freed_memory` once. A no-op (returning False) where the C library has no
``mallopt`` (not glibc).
"""

from __future__ import annotations

import ctypes
import sys

__all__ = ["retain_freed_memory"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024  # glibc's upper limit on 64-bit systems
_TRIM_THRESHOLD = 2**31 - 1  # the largest value mallopt takes: freed memory is kept


def retain_freed_memory() -> bool:
    """Ask glibc's malloc to serve blocks up to 32 MB from its heap and never to trim it.

    Returns True when both settings were accepted.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX) == 1
    return bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD) == 1 and ok)
