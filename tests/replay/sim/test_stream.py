"""Streaming: the simulator's events equal, field for field, those read back from its written log."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from replay.log.reader import TraverseLog
from replay.sim import SimulatedTraverse
from tests.replay.sim.conftest import TINY


def _same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    for f in fields(a):
        u, v = getattr(a, f.name), getattr(b, f.name)
        if isinstance(u, np.ndarray):
            if u.dtype != v.dtype or u.shape != v.shape or not np.array_equal(u, v, equal_nan=True):
                return False
        elif u != v:
            return False
    return True


def _check_stream(log_path, sim, chunk_s):
    log = TraverseLog(log_path)
    read = list(log.events(vibration_chunk_s=chunk_s))
    labels = {}
    streamed = list(sim.events(vibration_chunk_s=chunk_s, on_labels=labels.__setitem__))
    assert len(read) == len(streamed) > 100
    bad = [i for i, (a, b) in enumerate(zip(read, streamed)) if not _same(a, b)]
    assert bad == []
    # the ground truth and the terrain map, as the reader returns them
    gt_log, gt_sim = log.ground_truth(), sim.ground_truth()
    assert gt_log.keys() == gt_sim.keys() and all(np.array_equal(gt_log[k], gt_sim[k]) for k in gt_log)
    tm_log, tm_sim = log.terrain_map(), sim.terrain_map()
    assert all(np.array_equal(tm_log[k], tm_sim[k]) for k in tm_log)
    assert sorted(labels) == [r.index for r in log.frames]
    assert all(np.array_equal(labels[r.index], log.labels(r.index)) for r in log.frames)
    return streamed


def test_streamed_events_equal_the_written_logs(tiny_logs):
    a, _, _ = tiny_logs
    sim = SimulatedTraverse(seed=7, **TINY)
    streamed = _check_stream(a, sim, 0.7)
    # a second pass is the same again (each pass renders afresh from the seed)
    again = list(sim.events(vibration_chunk_s=0.7))
    assert all(_same(x, y) for x, y in zip(streamed, again))
    assert sim.manifest["provenance"] == TraverseLog(a).manifest["provenance"]


def test_streamed_stereo_pairs_equal_the_written_log(tiny_pair_logs):
    a, _ = tiny_pair_logs
    sim = SimulatedTraverse(seed=5, path="curved", stereo="pair", camera="auto", **TINY)
    _check_stream(a, sim, 1.0)


def test_bad_chunk_length():
    sim = SimulatedTraverse(seed=1, **dict(TINY, length_m=0.5))
    with pytest.raises(ValueError, match="vibration_chunk_s must be positive"):
        next(sim.events(vibration_chunk_s=0))


def test_window_by_window_rendering_matches_the_whole_world():
    """A long traverse is rendered in windows of the world (memory bounded on any length); the
    frames agree with rendering the world built whole, and so does the ground truth."""
    from agent.events import StereoFrame

    kw = dict(TINY, length_m=1.2, path="curved", camera="auto", seed=3)
    whole, windows = SimulatedTraverse(**kw), SimulatedTraverse(window_m=0.6, **kw)
    assert windows.windowed and not whole.windowed
    fa = [e for e in whole.events() if isinstance(e, StereoFrame)]
    fb = [e for e in windows.events() if isinstance(e, StereoFrame)]
    assert len(fa) == len(fb) > 3
    for a, b in zip(fa, fb):
        diff = np.abs(a.colour_rgb.astype(int) - b.colour_rgb.astype(int))
        assert np.mean(diff > 2) < 0.01  # a few grazing rays march differently without a warm start
    gt_a, gt_b = whole.ground_truth(), windows.ground_truth()
    np.testing.assert_allclose(gt_a["z_m"], gt_b["z_m"], atol=1e-4)
    assert np.array_equal(gt_a["terrain"], gt_b["terrain"])


def test_world_windows_agree_with_the_whole_world():
    from replay.sim.path import make_path
    from replay.sim.world import WorldSpec

    spec = WorldSpec(8.0, ["sand", "rock", "grass"], np.random.default_rng(2), ahead_m=3.0, half_width_m=4.0,
                     path=make_path("curved", 8.0, np.random.default_rng(1), ahead_m=3.0))
    whole = spec.build()
    for s_lo, s_hi in ((1.0, 4.0), (3.5, 9.0)):
        win = spec.build(spec.strip_box(s_lo, s_hi, 2.0))
        c0 = int(round((win.origin_xy_m[0] - whole.origin_xy_m[0]) / whole.resolution_m))
        r0 = int(round((win.origin_xy_m[1] - whole.origin_xy_m[1]) / whole.resolution_m))
        h, w = win.class_map.shape
        assert np.array_equal(win.class_map, whole.class_map[r0:r0 + h, c0:c0 + w])
        np.testing.assert_allclose(win.height_m, whole.height_m[r0:r0 + h, c0:c0 + w], atol=1e-5)


def test_telemetry_streamed_block_by_block_equals_the_written_log(tiny_logs, monkeypatch):
    """The telemetry is round-tripped a block of rows at a time (memory bounded on any length);
    block edges change nothing."""
    from replay.sim import traverse

    monkeypatch.setattr(traverse, "_TELEMETRY_BLOCK_ROWS", 7)
    a, _, _ = tiny_logs
    _check_stream(a, SimulatedTraverse(seed=7, **TINY), 0.7)


def test_trajectory_holds_no_oversized_buffers():
    """The motion's per-step arrays are made in buffers with room for 5x the nominal duration;
    the trajectory keeps copies of the used part, not views of the buffers (~0.1 GB per km)."""
    tr = SimulatedTraverse(seed=1, **dict(TINY, length_m=0.5)).trajectory
    for name in ("s_m", "speed_m_s", "omega_rad_s", "slip", "t_s"):
        a = getattr(tr, name)
        assert a.base is None or a.base.size == a.size, name
