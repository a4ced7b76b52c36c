import ctypes
import subprocess
import sys

import pytest

from replay import cli
from replay.allocator import retain_freed_memory

# a frame's working set (six 11 MB arrays) allocated and freed ten times; prints the page faults
_FRAMES = """
import resource, sys
import numpy as np
if sys.argv[1] == "retain":
    from replay.allocator import retain_freed_memory
    assert retain_freed_memory()
def frame():
    arrays = [np.ones((480, 640, 9), np.float32) for _ in range(6)]
    return sum(float(a[0, 0, 0]) for a in arrays)
for _ in range(3):
    frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    frame()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _has_glibc_mallopt() -> bool:
    try:
        return sys.platform.startswith("linux") and hasattr(ctypes.CDLL(None), "mallopt")
    except OSError:
        return False


def _page_faults(mode: str) -> int:
    # a fresh process each: the setting is process-wide and cannot be undone
    done = subprocess.run([sys.executable, "-c", _FRAMES, mode], capture_output=True, text=True, check=True)
    return int(done.stdout.strip())


@pytest.mark.skipif(not _has_glibc_mallopt(), reason="needs glibc's mallopt")
def test_frames_reuse_freed_memory_instead_of_page_faulting():
    plain = _page_faults("plain")
    if plain < 10_000:  # ~34 000 with Debian 12's glibc: the freed frame is given back, faulted in again
        pytest.skip(f"this C library keeps freed memory by itself ({plain} page faults)")
    assert _page_faults("retain") < plain / 100


def test_the_command_retains_freed_memory(monkeypatch):
    calls = []
    monkeypatch.setattr(cli, "retain_freed_memory", lambda: calls.append(1) or True)
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert calls == []  # --help exits while parsing
    assert cli.main(["bench", "--list"]) == 0
    assert calls == [1]
    # the settings are accepted wherever glibc's mallopt exists, and reported as not applied elsewhere
    assert retain_freed_memory() is _has_glibc_mallopt()
