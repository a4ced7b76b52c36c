"""The traverse log format: round trips, atomic writes, bit-identical output and clear errors."""

import filecmp
import json
import os
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pytest
import soundfile as sf

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from agent.rover import TORTOISE
from replay.log.reader import LogFormatError, TraverseLog, is_log
from replay.log.writer import LogWriter
from tests.replay.conftest import CAM, FS, write_log


@pytest.fixture
def log_and_data(tmp_path):
    path = tmp_path / "log"
    return path, write_log(path)


def test_round_trip_gives_back_every_value(log_and_data):
    path, data = log_and_data
    assert is_log(path)
    log = TraverseLog.open(path)
    events = list(log.events(vibration_chunk_s=0.5))
    ts = [e.t for e in events]
    assert ts == sorted(ts)

    chunks = [e for e in events if isinstance(e, VibrationChunk)]
    vib = np.concatenate([c.samples for c in chunks])
    assert vib.shape == data["vib"].shape
    np.testing.assert_allclose(vib, data["vib"], atol=2.0 * 2.0**-22)  # PCM_24 with scale 2
    assert chunks[1].t == pytest.approx(0.5) and chunks[0].channels == ("ax", "az")

    tilts = [e for e in events if isinstance(e, Tilt)]
    np.testing.assert_allclose([e.pitch_rad for e in tilts], data["tele"][:, 0], rtol=1e-8, atol=1e-12)
    rates = [e for e in events if isinstance(e, HeadingRate)]
    np.testing.assert_allclose([e.yaw_rate_rad_s for e in rates], data["tele"][:, 2], rtol=1e-8, atol=1e-12)
    wheels = [e for e in events if isinstance(e, WheelEncoders)]
    np.testing.assert_allclose(np.array([e.omega_rad_s for e in wheels]), data["omega"], rtol=1e-8)
    fixes = [e for e in events if isinstance(e, PositionFix)]
    np.testing.assert_allclose([[f.x_m, f.y_m, f.z_m] for f in fixes], data["fix_xyz"], rtol=1e-8)

    frames = [e for e in events if isinstance(e, StereoFrame)]
    assert [f.index for f in frames] == [0, 1]
    colour, depth, labels = data["frames"][1]
    np.testing.assert_array_equal(frames[1].colour_rgb, colour)
    np.testing.assert_allclose(frames[1].depth_m, depth, atol=0.0005 + 1e-6)
    assert np.isnan(frames[1].depth_m[0, :5]).all()
    np.testing.assert_array_equal(log.labels(1), labels)

    gt = log.ground_truth()
    assert gt["terrain"].dtype.kind == "i" and gt["terrain"][-1] == 1
    tm = log.terrain_map()
    assert tm["class_map"].shape == (4, 5) and tm["resolution_m"] == 0.2


def test_events_can_be_windowed_in_time(log_and_data):
    path, _ = log_and_data
    log = TraverseLog.open(path)
    events = list(log.events(start_s=1.0, end_s=2.5))
    assert events and all(1.0 <= e.t < 2.5 for e in events)
    chunks = [e for e in events if isinstance(e, VibrationChunk)]
    assert sum(c.samples.shape[0] for c in chunks) == int(1.5 * FS)
    assert [e.index for e in events if isinstance(e, StereoFrame)] == [1]
    t0, x = log.vibration(1.0, 1.25)
    assert t0 == pytest.approx(1.0) and x.shape == (500, 2)


def test_events_are_read_only(log_and_data):
    path, _ = log_and_data
    frame = TraverseLog.open(path).frame(0)
    with pytest.raises(ValueError):
        frame.depth_m[0, 0] = 1.0


def test_same_inputs_give_identical_files(tmp_path):
    write_log(tmp_path / "a", seed=3)
    write_log(tmp_path / "b", seed=3)
    write_log(tmp_path / "c", seed=4)
    a_files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    b_files = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert a_files == b_files
    match, mismatch, errors = filecmp.cmpfiles(tmp_path / "a", tmp_path / "b", [str(p) for p in a_files], shallow=False)
    assert not mismatch and not errors
    assert not filecmp.cmp(tmp_path / "a" / "vibration.flac", tmp_path / "c" / "vibration.flac", shallow=False)


def test_failed_write_leaves_nothing_and_keeps_an_existing_log(tmp_path):
    path = tmp_path / "log"
    with pytest.raises(RuntimeError):
        write_log(path, fail_after=True)
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []

    write_log(path, seed=1)
    before = (path / "vibration.flac").read_bytes()
    with pytest.raises(FileExistsError, match="already exists"):
        write_log(path, seed=2)
    with pytest.raises(RuntimeError):
        write_log(path, seed=2, fail_after=True, overwrite=True)
    assert (path / "vibration.flac").read_bytes() == before
    write_log(path, seed=2, overwrite=True)
    assert (path / "vibration.flac").read_bytes() != before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log"]


def test_writer_rejects_bad_values(tmp_path):
    with pytest.raises(ValueError, match="goes backwards"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS) as w:
            w.write_fixes([1.0, 0.5], np.zeros((2, 3)), [0.1, 0.1])
    with pytest.raises(ValueError, match="vibration_scale"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS) as w:
            w.write_vibration(np.full(10, 3.0))
    with pytest.raises(ValueError, match="finite"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS) as w:
            w.write_fixes([0.0], [[np.nan, 0, 0]], [0.1])
    with pytest.raises(ValueError, match=r"shape \(24, 32, 3\)"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS) as w:
            w.write_frame(0, 0.0, np.zeros((10, 10, 3)), np.zeros((10, 10)))
    assert not (tmp_path / "x").exists()


# -- bad logs on disk: each gets an error naming the file and what is wrong -------------------

def _edit_manifest(path, fn):
    m = json.loads((path / "manifest.json").read_text())
    fn(m)
    (path / "manifest.json").write_text(json.dumps(m))


def _rewrite_line(file, lineno, fn):
    lines = file.read_text().splitlines()
    lines[lineno - 1] = fn(lines[lineno - 1])
    file.write_text("\n".join(lines) + "\n")


def _read_everything(path):
    log = TraverseLog.open(path)
    for e in log.events():
        pass
    for r in log.frames:
        log.labels(r.index)
    log.ground_truth()


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda p: (p / "manifest.json").unlink(), r"manifest\.json: missing"),
        (lambda p: (p / "manifest.json").write_text("{\n  'bad': 1\n}"), r"manifest\.json: line 2: not valid JSON"),
        (lambda p: _edit_manifest(p, lambda m: m.update(format_version=7)), r"'format_version' is 7; this reader supports 1"),
        (lambda p: _edit_manifest(p, lambda m: m["vibration"].pop("fs_hz")), r"'vibration\.fs_hz' is missing"),
        (lambda p: _edit_manifest(p, lambda m: m.update(terrain_names="sand")), r"'terrain_names' must be a list"),
        (lambda p: _edit_manifest(p, lambda m: m["camera"].pop("fx_px")), r"field 'camera\.fx_px' is missing"),
        (lambda p: (p / "telemetry.csv").unlink(), r"telemetry\.csv: missing"),
        (lambda p: _rewrite_line(p / "telemetry.csv", 1, lambda s: s.replace("pitch_rad", "pitch")),
         r"telemetry\.csv: line 1: header must be t_s,pitch_rad"),
        (lambda p: _rewrite_line(p / "telemetry.csv", 5, lambda s: "0.0" + s[s.index(","):]),
         r"telemetry\.csv: line 5: field 't_s' goes backwards"),
        (lambda p: _rewrite_line(p / "fixes.csv", 3, lambda s: s.rsplit(",", 1)[0] + ",nan"),
         r"fixes\.csv: line 3: field 'sigma_m' is nan"),
        (lambda p: _rewrite_line(p / "fixes.csv", 2, lambda s: s + ",1"), r"fixes\.csv: line 2: expected 5 fields"),
        (lambda p: _rewrite_line(p / "ground_truth.csv", 4, lambda s: s.replace(",", ",x", 1)),
         r"ground_truth\.csv: line 4: field 'x_m' must be a number"),
        (lambda p: _rewrite_line(p / "frames.csv", 3, lambda s: s.replace("2.000000", "1.000000").replace("1,", "0,", 1)),
         r"frames\.csv: line 3: frame index 0 appears twice"),
        (lambda p: (p / "frames" / "000001_depth.png").unlink(), r"frames\.csv: line 3: field 'depth' names frames/000001_depth\.png, which is missing"),
        (lambda p: cv2.imwrite(str(p / "frames" / "000000_depth.png"), np.zeros((10, 12), np.uint16)),
         r"000000_depth\.png: is 12x10; the manifest camera is 32x24"),
        (lambda p: cv2.imwrite(str(p / "frames" / "000000_depth.png"), np.zeros((24, 32), np.uint8)),
         r"000000_depth\.png: is a 32x24 8-bit gray PNG; the 'depth' field must name a single-channel 16-bit"),
        (lambda p: cv2.imwrite(str(p / "frames" / "000000_labels.png"), np.full((24, 32), 7, np.uint8)),
         r"000000_labels\.png: holds class 7"),
        (lambda p: (p / "vibration.flac").unlink(), r"vibration\.flac: missing"),
        (lambda p: (p / "vibration.flac").write_bytes((p / "vibration.flac").read_bytes()[: 3000]),
         r"vibration\.flac: .*truncated"),
        (lambda p: sf.write(p / "vibration.flac", np.zeros((8000, 2)), 1000, format="FLAC"),
         r"vibration\.flac: sample rate is 1000 Hz; manifest\.json field 'vibration\.fs_hz' says 2000"),
        (lambda p: sf.write(p / "vibration.flac", np.zeros(8000), 2000, format="FLAC"),
         r"vibration\.flac: has 1 channel\(s\); manifest\.json field 'vibration\.channels' names 2"),
    ],
)
def test_bad_logs_get_clear_errors(tmp_path, damage, message):
    path = tmp_path / "log"
    write_log(path)
    damage(path)
    with pytest.raises(LogFormatError, match=message):
        _read_everything(path)


def test_not_a_folder(tmp_path):
    with pytest.raises(LogFormatError, match="no such directory"):
        TraverseLog.open(tmp_path / "nope")


def test_reading_a_long_log_keeps_memory_bounded(tmp_path):
    fs = 44100.0
    duration_s = 120.0
    path = tmp_path / "long"
    with LogWriter(path, rover=TORTOISE, camera=CAM, terrain_names=["sand"], vibration_fs_hz=fs) as w:
        rng = np.random.default_rng(0)
        for _ in range(int(duration_s / 10)):
            w.write_vibration(rng.uniform(-0.5, 0.5, int(10 * fs)))
        t = np.arange(0, duration_s, 0.04)
        w.write_telemetry(t, t * 0, t * 0, t * 0, np.zeros((len(t), 4)))
    whole_mb = duration_s * fs * 4 / 1e6
    log = TraverseLog.open(path)
    tracemalloc.start()
    n = 0
    for e in log.events(vibration_chunk_s=1.0):
        if isinstance(e, VibrationChunk):
            n += e.samples.shape[0]
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert n == int(duration_s * fs)
    assert peak / 1e6 < whole_mb / 10, f"peak {peak / 1e6:.1f} MB while the whole signal is {whole_mb:.1f} MB"


def test_log_without_vibration_and_with_a_late_vibration_start(tmp_path):
    with LogWriter(tmp_path / "novib", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS) as w:
        w.write_fixes([0.0, 1.0], np.zeros((2, 3)), [0.1, 0.1])
    log = TraverseLog.open(tmp_path / "novib")
    assert log.n_vibration_samples == 0 and [type(e).__name__ for e in log.events()] == ["PositionFix"] * 2
    assert log.vibration(0.0, 1.0)[1].shape == (0, 1)

    with LogWriter(tmp_path / "late", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS,
                   vibration_t0_s=2.5) as w:
        w.write_vibration(np.zeros(int(FS)))
    chunks = list(TraverseLog.open(tmp_path / "late").events(vibration_chunk_s=0.5))
    assert [c.t for c in chunks] == [2.5, 3.0]


def test_log_folder_gets_the_usual_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        write_log(tmp_path / "log")
    finally:
        os.umask(mask)
    assert (tmp_path / "log").stat().st_mode & 0o777 == 0o755


def test_overwrite_replaces_only_a_log(tmp_path):
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(FileExistsError, match="is not a traverse log"):
        write_log(precious, overwrite=True)
    assert (precious / "thesis.tex").read_text() == "years of work"


def test_writer_refuses_what_the_reader_would_reject_and_leaves_nothing(tmp_path):
    with pytest.raises(ValueError, match="distinct"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["s", "s"], vibration_fs_hz=FS):
            pass
    with pytest.raises(ValueError, match="sigma_m must be positive"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["s"], vibration_fs_hz=FS) as w:
            w.write_fixes([0.0], [[0, 0, 0]], [0.0])
    for fs in (2_000_000.0, 44100.5, float("inf")):
        with pytest.raises(ValueError, match="whole number of Hz"):
            with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["s"], vibration_fs_hz=fs):
                pass
    assert list(tmp_path.iterdir()) == []


def test_index_reads_are_exact_for_a_late_start(tmp_path):
    fs = 44100.0
    x = np.arange(int(3 * fs)) / int(3 * fs) - 0.5
    with LogWriter(tmp_path / "late", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=fs,
                   vibration_t0_s=400.0) as w:
        w.write_vibration(x)
    log = TraverseLog.open(tmp_path / "late")
    step = int(fs) // 7
    for i0 in range(0, int(2 * fs), step):
        got = log.vibration_samples(i0, i0 + int(fs))
        assert got.shape == (int(fs), 1)
        np.testing.assert_allclose(got[:, 0], x[i0:i0 + int(fs)], atol=2.0**-22)


def test_writer_refuses_bad_stereo_parameters_before_writing_anything(tmp_path):
    with pytest.raises(ValueError, match="numDisparities"):
        with LogWriter(tmp_path / "x", rover=TORTOISE, camera=CAM, terrain_names=["a"], vibration_fs_hz=FS,
                       stereo={"numDisparities": 20}):
            pass
    assert list(tmp_path.iterdir()) == []  # neither the log nor a partial folder


def test_a_reader_points_at_a_log_an_interrupted_replace_set_aside(tmp_path):
    import subprocess
    import sys

    from replay.log.corrupt import write_base_log
    from replay.log.writer import check_destination

    log = write_base_log(tmp_path / "log")
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    aside = tmp_path / f".log.{p.pid}.old"
    os.replace(log, aside)  # as if killed between the two renames of a replace
    with pytest.raises(LogFormatError, match=r"an interrupted replace left the previous log at .*\.log\.\d+\.old"):
        TraverseLog.open(log)
    with pytest.raises(FileExistsError, match="already exists"):  # the next write puts it back first
        check_destination(log, overwrite=False)
    assert TraverseLog.open(log).frames and not aside.exists()


def test_a_frame_file_gone_since_the_log_was_opened_is_one_clear_error(log_and_data):
    path, _ = log_and_data
    log = TraverseLog.open(path)
    first = next(iter(log.frames))
    (path / first.colour).unlink()
    with pytest.raises(LogFormatError, match=rf"{first.colour}: cannot be read \(colour image: No such file"):
        log.frame(first.index)
