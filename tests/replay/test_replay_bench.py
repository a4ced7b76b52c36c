"""``tortoise bench replay``'s side-by-side PNG figure: the log reader's decoder against OpenCV on
a log's frames (the figures themselves are the benchmark's, in docs/agent.md; no timing bound is
asserted here)."""

from __future__ import annotations

import numpy as np
import pytest

from replay.benchmarks import replay as replay_bench
from replay.commands.bench import available
from replay.log.reader import TraverseLog

from .conftest import write_log


def test_registered_with_tortoise_bench():
    assert available()["replay"] is replay_bench


def test_png_side_by_side_reports_both_decoders_per_frame(tmp_path):
    write_log(tmp_path / "log", n_frames=3)
    log = TraverseLog.open(tmp_path / "log")
    res = replay_bench._png_side_by_side(log, list(log.frames))
    assert set(res) == {"png_decode_ms", "baseline_opencv_png_decode_ms", "png_decode_speedup_x"}
    assert res["png_decode_ms"] > 0 and res["baseline_opencv_png_decode_ms"] > 0
    assert res["png_decode_speedup_x"] == pytest.approx(res["baseline_opencv_png_decode_ms"] / res["png_decode_ms"])


def test_png_side_by_side_refuses_to_time_a_decoder_that_disagrees_with_opencv(tmp_path, monkeypatch):
    write_log(tmp_path / "log", n_frames=2)
    log = TraverseLog.open(tmp_path / "log")
    from replay.log import png_decode

    real = png_decode.decode_png

    def off_by_one(data, fmt, shape):
        out = real(data, fmt, shape)
        return None if out is None else np.bitwise_xor(out, 1).astype(out.dtype)

    monkeypatch.setattr(png_decode, "decode_png", off_by_one)
    with pytest.raises(RuntimeError, match="disagree"):
        replay_bench._png_side_by_side(log, list(log.frames))
