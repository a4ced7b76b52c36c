"""An interrupted `simulate --preset` series resumes on a plain re-run; another request is refused."""

import pytest

from replay.sim import simulate_preset

TINY = dict(length_scale=0.01, image_size=(48, 36), frame_period_s=4.0, vibration_fs_hz=8000.0)


def test_a_partial_series_resumes_and_keeps_its_complete_logs(tmp_path):
    out = tmp_path / "series"
    (first,) = simulate_preset("wingaersheek", out, seed=4, logs=("day1_a",), **TINY)
    stamp = (first / "manifest.json").stat().st_mtime_ns
    # as if interrupted while writing day1_b: a temporary folder is left, no day1_b
    paths = simulate_preset("wingaersheek", out, seed=4, logs=("day1_a", "day1_b"), **TINY)
    assert [p.name for p in paths] == ["day1_a", "day1_b"]
    assert (first / "manifest.json").stat().st_mtime_ns == stamp  # kept, not simulated again
    assert (out / "day1_b" / "manifest.json").is_file()
    with pytest.raises(FileExistsError, match="was not written by this series request"):
        simulate_preset("wingaersheek", out, seed=5, logs=("day1_a",), **TINY)
    with pytest.raises(FileExistsError, match="series.json"):
        (tmp_path / "other").mkdir()
        simulate_preset("wingaersheek", tmp_path / "other", seed=4, logs=("day1_a",), **TINY)
