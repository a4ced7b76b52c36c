"""``tortoise bench agent_memory --quick``: per length, a simulator process streams its events over
a pipe into an agent process; both processes' peaks and their ratios between the lengths are
reported (the figures themselves are the benchmark's, in docs/agent.md; no timing or memory bound
is asserted here)."""

from __future__ import annotations

import math

from replay.benchmarks import agent_memory
from replay.commands.bench import available


def test_registered_with_tortoise_bench():
    assert available()["agent_memory"] is agent_memory


def test_quick_run_reports_both_processes_peaks_stores_and_the_ratio():
    res = agent_memory.run(quick=True, seed=0)
    short, long_ = (f"{L:g}m" for L in agent_memory.QUICK["lengths_m"])
    for L in (short, long_):
        for who in ("agent", "simulator"):
            assert res[f"peak_rss_mb_{who}_{L}"] > 50  # a Python process with numpy and the agent or the simulator
            assert len(res[f"rss_mb_along_{who}_{L}"]) >= 2
        # the agent received every event the simulator sent, in its own process
        assert res[f"events_agent_{L}"] == res[f"events_simulator_{L}"] > 0
        assert res[f"frames_agent_{L}"] == res[f"frames_simulator_{L}"] > 0
        # the peak is the child's own, not the parent's carried over by ru_maxrss
        assert res[f"peak_rss_mb_agent_{L}"] <= res[f"ru_maxrss_mb_agent_{L}"]
        # the agent's stores were sampled along the stream, and the patch memory held something
        assert len(res[f"rss_mb_along_agent_{L}"]) == len(res[f"memory_mb_along_agent_{L}"])
        assert res[f"memory_patches_end_agent_{L}"] > 0 and res[f"largest_memory_mb_agent_{L}"] > 0
        # the agent prepared every class count's kernels before the stream (numba's usual cache
        # in quick mode: no count of what was compiled during the stream)
        assert res[f"warm_up_cpu_s_agent_{L}"] >= 0 and res[f"kernels_compiled_during_stream_agent_{L}"] is None
    # twice the length streams about twice the frames
    assert res[f"frames_agent_{long_}"] >= 1.5 * res[f"frames_agent_{short}"]
    for who in ("agent", "simulator"):
        ratio = res[f"ratio_{who}"]
        assert math.isclose(ratio, res[f"peak_rss_mb_{who}_{long_}"] / res[f"peak_rss_mb_{who}_{short}"], abs_tol=1e-3)
    assert res["within_10_percent"] == (res["ratio_agent"] <= 1.10)
    assert res["image_size"] == "32x24" and res["vibration_fs_hz"] == 8000.0 and res["agent_warm_up"] is True
