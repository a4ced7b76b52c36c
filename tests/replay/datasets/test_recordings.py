"""Recording folders (FLAC/WAV/CSV, companions, timing checks) and labelled windows from logs."""

import os
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from classifiers.vibration import VibrationClassifier
from replay.datasets.recordings import RecordingFormatError, load_recording_folder
from replay.datasets.vibration import (
    companion_window_means,
    read_labels_csv,
    sources_from_path,
    window_labels,
    window_table,
)


def write_csv(path, t, values, names=("ax", "az"), time_name="time"):
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = np.column_stack([t, values])
    with open(path, "w") as f:
        f.write(",".join((time_name,) + tuple(names)) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")


def test_audio_folders_flac_and_wav(tmp_path):
    rng = np.random.default_rng(0)
    (tmp_path / "sand").mkdir()
    (tmp_path / "rock").mkdir()
    sf.write(tmp_path / "sand" / "run1.flac", rng.uniform(-0.5, 0.5, 8000), 4000, subtype="PCM_24")
    sf.write(tmp_path / "rock" / "a.wav", rng.uniform(-0.5, 0.5, (6000, 2)).astype(np.float32), 4000, subtype="FLOAT")
    folder = load_recording_folder(tmp_path)
    assert folder.classes == ["rock", "sand"]
    by_run = {r.run: r for r in folder.recordings}
    assert by_run["sand/run1"].channels == ("mic",) and by_run["sand/run1"].fs_hz == 4000
    assert by_run["rock/a"].channels == ("ch0", "ch1") and by_run["rock/a"].samples.shape == (6000, 2)
    assert by_run["sand/run1"].label == "sand"


def test_csv_with_companions_like_borealtc(tmp_path):
    t = np.arange(0, 5, 0.01)
    for cls in ("ICE", "SNOW"):
        write_csv(tmp_path / cls / "imu_00.csv", t, np.random.default_rng(1).normal(size=(t.size, 2)))
        tp = np.arange(0, 5, 1 / 6.5)
        write_csv(tmp_path / cls / "pro_00.csv", tp, np.column_stack([tp, 2 * tp]), names=("curL", "velL"))
    write_csv(tmp_path / "SNOW" / "pro_01.csv", tp, np.ones((tp.size, 2)), names=("curL", "velL"))
    folder = load_recording_folder(tmp_path)
    assert folder.primary_prefix == "imu" and folder.companion_prefixes == ["pro"]
    assert [r.run for r in folder.recordings] == ["ICE/00", "SNOW/00"]
    assert any("SNOW/01" in s and "only companion" in s for s in folder.skipped)
    rec = folder.recordings[0]
    assert rec.fs_hz == pytest.approx(100.0) and rec.channels == ("ax", "az")
    assert set(rec.companions) == {"pro"}
    means, names = companion_window_means(rec.companions, np.array([0.0, 1.0]), np.array([1.0, 2.0]))
    assert names == ["pro_curL", "pro_velL"]
    # mean of samples in [0, 1): t = 0, 1/6.5, ..., 6/6.5
    assert means[0, 0] == pytest.approx(np.mean(np.arange(7) / 6.5))
    assert means[0, 1] == pytest.approx(2 * means[0, 0])


def test_csv_timing_gap_jitter_and_errors(tmp_path):
    t = np.concatenate([np.arange(0, 3, 0.01), np.arange(5, 8, 0.01)])  # a 2 s gap
    write_csv(tmp_path / "a" / "gap.csv", t, np.zeros((t.size, 2)))
    rng = np.random.default_rng(2)
    tj = np.cumsum(rng.uniform(0.008, 0.012, 400))
    write_csv(tmp_path / "b" / "jitter.csv", tj, np.column_stack([tj, tj]), time_name="t_s")
    folder = load_recording_folder(tmp_path)
    gap = [r for r in folder.recordings if r.run == "a/gap"]
    assert len(gap) == 2 and gap[1].t0_s == pytest.approx(5.0)
    jit = [r for r in folder.recordings if r.run == "b/jitter"][0]
    assert any("resampled" in n for n in jit.notes)
    # resampled onto a uniform grid: a linear ramp stays a ramp
    np.testing.assert_allclose(np.diff(jit.samples[:, 0]), 1.0 / jit.fs_hz, rtol=1e-6)

    bad = tmp_path / "bad"
    write_csv(bad / "c" / "x.csv", np.array([0.0, 0.01, 0.01, 0.03]), np.zeros((4, 2)))
    with pytest.raises(RecordingFormatError, match=r"x\.csv: line 4: time .* does not increase"):
        load_recording_folder(bad)
    (bad / "c" / "x.csv").write_text("time,ax\n0.0,1\n0.01,abc\n")
    with pytest.raises(RecordingFormatError, match=r"x\.csv: line 3"):
        load_recording_folder(bad)
    (bad / "c" / "x.csv").write_text("ax,az\n1,2\n")
    with pytest.raises(RecordingFormatError, match="first column must be the time"):
        load_recording_folder(bad)
    with pytest.raises(RecordingFormatError, match="no class sub-folders"):
        load_recording_folder(tmp_path / "a")
    with pytest.raises(RecordingFormatError, match="no such recording folder"):
        load_recording_folder(tmp_path / "missing")


def test_window_labels_straddle_policies():
    intervals = [(0.0, 2.5, "sand"), (2.5, 10.0, "rock")]
    a = np.array([0.0, 1.0, 1.8, 3.0, 9.5])
    b = a + 1.0
    assert window_labels(a, b, intervals, "drop").tolist() == ["sand", "sand", "", "rock", ""]
    assert window_labels(a, b, intervals, "majority").tolist() == ["sand", "sand", "sand", "rock", ""]
    with pytest.raises(ValueError, match="straddle"):
        window_labels(a, b, intervals, "first")


def test_labels_csv(tmp_path):
    p = tmp_path / "labels.csv"
    p.write_text("t_start_s,t_end_s,terrain\n0,2.5,sand\n2.5,4,1\n")
    assert read_labels_csv(p, ["sand", "rock"]) == [(0.0, 2.5, "sand"), (2.5, 4.0, "rock")]
    p.write_text("start,end,terrain\n")
    with pytest.raises(ValueError, match="line 1: header"):
        read_labels_csv(p)
    p.write_text("t_start_s,t_end_s,terrain\n3,2,sand\n")
    with pytest.raises(ValueError, match="line 2"):
        read_labels_csv(p)


def test_log_source_from_ground_truth(tmp_path):
    from agent.rover import TORTOISE, CameraModel
    from replay.log.writer import LogWriter

    cam = CameraModel(width_px=16, height_px=12, fx_px=15.0, fy_px=15.0, cx_px=8.0, cy_px=6.0)
    fs = 2000.0
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 6.0, 0.04)
    with LogWriter(tmp_path / "log", rover=TORTOISE, camera=cam, terrain_names=["sand", "rock"],
                   vibration_fs_hz=fs, vibration_channels=("mic",)) as w:
        w.write_vibration(rng.uniform(-0.5, 0.5, int(6 * fs)))
        w.write_telemetry(t, 0 * t, 0 * t, 0 * t, np.zeros((t.size, len(TORTOISE.wheel_names))))
        w.write_fixes(t[:3], np.zeros((3, 3)), np.full(3, 0.1))
        w.write_ground_truth(t, np.zeros((t.size, 3)), np.zeros((t.size, 3)), np.full(t.size, 0.03),
                             np.zeros(t.size), np.zeros(t.size), (t >= 2.5).astype(int))
    (src,) = sources_from_path(tmp_path / "log")
    assert src.fs_hz == fs and src.channels == ("mic",) and src.n_samples == 12000
    assert src.intervals[0][2] == "sand" and src.intervals[-1][2] == "rock"
    clf = VibrationClassifier(fs_hz=fs, channels=("mic",))
    table = window_table(clf, [src], block_windows=2)
    assert table.y.tolist() == ["sand", "sand", "", "rock", "rock", "rock"]
    assert table.t_start_s.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    # blocks read from the log give the same features as the whole signal at once
    whole, _ = clf.window_features(src.read(0, src.n_samples))
    np.testing.assert_allclose(table.X, whole)
    with pytest.raises(ValueError, match=r"channel\(s\) \['az'\]"):
        window_table(VibrationClassifier(fs_hz=fs, channels=("az",)), [src])
    with pytest.raises(ValueError, match="expects 4000 Hz"):
        window_table(VibrationClassifier(fs_hz=4000.0, channels=("mic",)), [src])


def _borealtc():
    env = os.environ.get("TORTOISE_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
    return base / "borealtc"


@pytest.mark.realdata
def test_borealtc_loads_as_is():
    root = _borealtc()
    if not root.is_dir():
        pytest.skip(f"{root} is absent")
    folder = load_recording_folder(root)
    assert folder.classes == ["ASPHALT", "FLOORING", "ICE", "SANDY_LOAM", "SNOW"]
    assert folder.primary_prefix == "imu" and folder.companion_prefixes == ["pro"]
    rec = folder.recordings[0]
    assert rec.channels == ("wx", "wy", "wz", "ax", "ay", "az")
    assert rec.fs_hz == pytest.approx(100.0, rel=1e-6)
    assert len({r.run for r in folder.recordings}) >= 40
    # gravity sits in az but the per-segment detrend removes it from the spectra
    assert abs(np.median(rec.samples[:, 5]) - 9.8) < 0.5


def test_simulated_log_gives_labelled_windows(tmp_path):
    """A (tiny) traverse from the simulator: windows labelled from its ground truth."""
    from replay.sim.traverse import simulate_traverse  # our own simulator: broken is a failure, not a skip

    path = simulate_traverse(tmp_path / "sim", length_m=0.6, terrains=["sand", "rock"], seed=3,
                             image_size=(32, 24), frame_period_s=20.0, speed_m_s=0.1, vibration_fs_hz=8000.0)
    (src,) = sources_from_path(path)
    assert src.fs_hz == 8000.0 and src.channels == ("mic",)
    clf = VibrationClassifier(fs_hz=src.fs_hz, channels=src.channels)
    table = window_table(clf, [src])
    assert table.X.shape[1] == clf.frequencies_hz().size
    assert table.labelled.any()
    labels = set(table.y[table.labelled].tolist())
    assert labels <= {"sand", "rock"}
    # every labelled window lies inside one ground-truth interval of its class
    for a, b, name in zip(table.t_start_s, table.t_end_s, table.y):
        if name:
            assert any(s <= a + 1e-9 and b <= e + 1e-9 and n == name for s, e, n in src.intervals)
