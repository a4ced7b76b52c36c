"""``tortoise bench agent_memory --quick``: the agent fed a streamed traverse in fresh processes,
its peak memory at two lengths and their ratio reported (the figures themselves are the
benchmark's, in docs/agent.md; no timing or memory bound is asserted here)."""

from __future__ import annotations

import math

from replay.benchmarks import agent_memory
from replay.commands.bench import available


def test_registered_with_tortoise_bench():
    assert available()["agent_memory"] is agent_memory


def test_quick_run_reports_peaks_stores_and_the_ratio():
    res = agent_memory.run(quick=True, seed=0)
    short, long_ = (f"{L:g}m" for L in agent_memory.QUICK["lengths_m"])
    for L in (short, long_):
        assert res[f"peak_rss_mb_agent_{L}"] > 50  # a Python process with numpy, scipy and the agent
        assert res[f"frames_agent_{L}"] > 0
        # the agent's stores were sampled along the stream, and the patch memory held something
        assert len(res[f"rss_mb_along_agent_{L}"]) == len(res[f"memory_mb_along_agent_{L}"]) >= 2
        assert res[f"memory_patches_end_agent_{L}"] > 0 and res[f"largest_memory_mb_agent_{L}"] > 0
    # twice the length streams about twice the frames
    assert res[f"frames_agent_{long_}"] >= 1.5 * res[f"frames_agent_{short}"]
    ratio = res["ratio_agent"]
    assert math.isclose(ratio, res[f"peak_rss_mb_agent_{long_}"] / res[f"peak_rss_mb_agent_{short}"], abs_tol=1e-3)
    assert res["within_10_percent"] == (ratio <= 1.10)
    assert res["image_size"] == "32x24" and res["vibration_fs_hz"] == 8000.0
