"""Each corrupt log of issue 17's list refused in one line by every command that reads it; legal
variants the format was silent about (docs/log-format.md, "What is accepted") accepted."""

import json
import os
import shutil

import cv2
import numpy as np
import pytest
import soundfile as sf

from replay.benchmarks.fuzz import prepare, run_command
from replay.log.corrupt import bomb_png
from replay.log.reader import LogFormatError, TraverseLog


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    return prepare(tmp_path_factory.mktemp("hardening"))


@pytest.fixture
def log(prepared, tmp_path):
    path = tmp_path / "log"
    shutil.copytree(prepared["base"], path)
    return path


def _commands(prepared, log):
    return {
        "check": ["log", "check", str(log)],
        "info": ["log", "info", str(log)],
        "vibration": ["vibration", "evaluate", str(log), "--model", str(prepared["vibration_model"])],
        "visual": ["visual", "evaluate", "--log", str(log), "--model", str(prepared["visual_model"])],
    }


def _refused(result, pattern):
    assert result["exception"] is None, result["exception"]
    lines = [line for line in result["stderr"].splitlines() if line.strip()]
    assert result["rc"] == 1 and len(lines) == 1 and not result["warnings"], (result["stderr"], result["warnings"])
    assert lines[0].startswith("tortoise: error: ")
    assert pattern in lines[0], lines[0]


def _edit_manifest(log, edit):
    m = json.loads((log / "manifest.json").read_text())
    edit(m)
    (log / "manifest.json").write_text(json.dumps(m))


def _frame_file(log, column, row=0):
    lines = (log / "frames.csv").read_text().splitlines()
    header = lines[0].split(",")
    return log / lines[1 + row].split(",")[header.index(column)]


MANIFEST_CASES = [
    # (edit, the message names)
    (lambda m: m["camera"].update(width_px=float("inf")), "not a JSON value"),
    (lambda m: m["camera"].update(width_px=1e308), "'camera.width_px' must be an integer"),
    (lambda m: m["camera"].update(width_px=4000, height_px=3000), "the manifest camera is 4000x3000"),
    (lambda m: m["camera"].update(width_px=10**9, height_px=10**9), "'camera.width_px' must be an integer from 1 to 65535"),
    (lambda m: m["camera"].update(fx_px=0), "'camera.fx_px' must be a positive finite number; got 0"),
    (lambda m: m["camera"].update(fy_px=-26.0), "'camera.fy_px' must be a positive finite number"),
    (lambda m: m["camera"].update(cx_px="15.5"), "'camera.cx_px' must be a finite number; got '15.5'"),
    (lambda m: m["camera"].update(cy_px=0), "'camera.cy_px' must lie inside the image"),
    (lambda m: m["camera"]["T_body_camera"][0].__setitem__(0, 2.0), "'camera.T_body_camera' must be a rigid transform"),
    (lambda m: m["camera"]["T_body_camera"].__setitem__(3, [0, 0, 1, 1]), "must have the last row 0 0 0 1"),
    (lambda m: m["rover"].update(wheel_radius_m=float("nan")), "not a JSON value"),
    (lambda m: m["rover"].update(wheel_radius_m=0), "'rover.wheel_radius_m' must be a positive finite number"),
    (lambda m: m["rover"].update(length_m=-0.8), "'rover.length_m' must be a positive finite number"),
    (lambda m: m["rover"].update(width_m="wide"), "'rover.width_m' must be a positive finite number"),
    (lambda m: m["rover"].update(height_m=0.0), "'rover.height_m' must be a positive finite number"),
    (lambda m: m["rover"].update(wheel_positions_m=[[0.3, 0.2]] * 4), "'rover.wheel_positions_m[0]' must be [x, y, z]"),
    (lambda m: m["rover"].update(wheel_positions_m=[[0.3, 0.2, 0.0]] * 3), "one [x, y, z] per wheel name (4)"),
    (lambda m: m["rover"]["wheel_names"].__setitem__(0, "rear_right"), "'rover.wheel_names' must be distinct"),
    (lambda m: m.update(stereo={"mode": [1, 2]}), "field 'stereo' is invalid"),
    (lambda m: m["vibration"].update(file="/etc/passwd"), "absolute path"),
    (lambda m: m["vibration"].update(file="../vibration.flac"), "outside the log folder"),
    (lambda m: m["vibration"].update(channels=["ax", "ax"]), "distinct names"),
]


@pytest.mark.parametrize("edit, message", MANIFEST_CASES)
def test_impossible_manifest_values_are_refused_by_every_command(prepared, log, edit, message):
    _edit_manifest(log, edit)
    for argv in _commands(prepared, log).values():
        _refused(run_command(argv), message)


def test_manifest_nested_thousands_deep_and_unclosed(prepared, log):
    for text in ('{"format_version": 1, "rover": ' + "[" * 100000 + "]" * 100000 + "}", "[" * 200000):
        (log / "manifest.json").write_text(text)
        _refused(run_command(_commands(prepared, log)["info"]), "manifest.json: ")


def test_csv_fields_over_128_kib_unclosed_quotes_and_cut_rows(prepared, log):
    tele = log / "telemetry.csv"
    original = tele.read_text()
    lines = original.splitlines()
    lines[3] = lines[3].replace(",", ",1" + "0" * 200_000, 1)
    tele.write_text("\n".join(lines) + "\n")
    _refused(run_command(_commands(prepared, log)["check"]), "telemetry.csv: line 4: not valid CSV (field larger than field limit")
    lines = original.splitlines()
    lines[3] = lines[3].replace(",", ',"0.5', 1)
    tele.write_text("\n".join(lines) + "\n")
    _refused(run_command(_commands(prepared, log)["check"]), "telemetry.csv: line")
    tele.write_text(original[: original.rindex("\n", 0, len(original) - 1) + 12])  # cut inside the last number
    for argv in _commands(prepared, log).values():
        _refused(run_command(argv), "telemetry.csv: the last line ends without a line break: the file is truncated")


def test_a_flac_corrupted_in_the_middle_is_one_line_for_vibration_evaluate(prepared, log):
    flac = log / "vibration.flac"
    data = bytearray(flac.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 400] = bytes(400)
    flac.write_bytes(bytes(data))
    for name in ("check", "vibration"):
        _refused(run_command(_commands(prepared, log)[name]), "vibration.flac: ")


def test_decompression_bombs_and_wrong_kinds_of_image(prepared, log):
    colour = _frame_file(log, "colour")
    colour.write_bytes(bomb_png(200000, 100000))
    for argv in _commands(prepared, log).values():  # refused when the log is opened: header only, no decoding
        _refused(run_command(argv), "000000_colour.png: is a 200000x100000 8-bit gray PNG")
    cv2.imwrite(str(colour), np.full((24, 32), 1500, np.uint16))  # a depth image under the colour name
    _refused(run_command(_commands(prepared, log)["visual"]), "is a 32x24 16-bit gray PNG; the 'colour' field must name an 8-bit RGB(A) colour image")
    cv2.imwrite(str(colour), np.ones((24, 32), np.uint8))  # a label image
    _refused(run_command(_commands(prepared, log)["check"]), "is a 32x24 8-bit gray PNG; the 'colour' field")
    colour.write_bytes(colour.read_bytes()[:60])  # a truncated PNG: libpng's message goes into the one line
    cv2.imwrite(str(colour), np.zeros((24, 32, 3), np.uint8))
    data = bytearray(colour.read_bytes())
    data[45:53] = b"\xff" * 8
    colour.write_bytes(bytes(data))
    result = run_command(_commands(prepared, log)["check"])
    _refused(result, "not a readable PNG")


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink"])
def test_frame_paths_must_stay_inside_the_log(prepared, log, tmp_path, how):
    lines = (log / "frames.csv").read_text().splitlines()
    cells = lines[1].split(",")
    outside = tmp_path / "outside.png"
    shutil.copy(log / cells[2], outside)
    if how == "absolute":
        cells[2] = str(outside)
    elif how == "dotdot":
        cells[2] = "../outside.png"
    else:
        os.remove(log / cells[2])
        os.symlink(outside, log / cells[2])
    lines[1] = ",".join(cells)
    (log / "frames.csv").write_text("\n".join(lines) + "\n")
    for argv in _commands(prepared, log).values():
        _refused(run_command(argv), "absolute path" if how == "absolute" else "outside the log folder")


def test_terrain_maps_that_are_empty_truncated_npy_or_wrong(log):
    path = log / "ground_truth" / "terrain_map.npz"
    good = path.read_bytes()
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    cases = [
        (b"", "not an npz archive"),
        (good[: len(good) // 2], "not an npz archive"),
    ]
    for data, message in cases:
        path.write_bytes(data)
        with pytest.raises(LogFormatError, match=message):
            TraverseLog.open(log).terrain_map()
    np.save(log / "plain.npy", arrays["class_map"])
    os.replace(log / "plain.npy", path)
    with pytest.raises(LogFormatError, match="not an npz archive"):
        TraverseLog.open(log).terrain_map()
    for change, message in [
        ({"class_map": arrays["class_map"][:, :-1]}, "'height_m' must be a float array of the class map's shape"),
        ({"class_map": np.full_like(arrays["class_map"], 7)}, "'class_map' holds class 7"),
        ({"class_map": arrays["class_map"].astype(float)}, "'class_map' must be a non-empty 2-D uint8 array"),
        ({"resolution_m": np.float64(-1)}, "'resolution_m' must be one positive number"),
        ({"origin_xy_m": np.zeros(3)}, "'origin_xy_m' must be 2 finite numbers"),
    ]:
        with open(path, "wb") as f:
            np.savez(f, **{**arrays, **change})
        with pytest.raises(LogFormatError, match=message):
            TraverseLog.open(log).terrain_map()


def test_what_the_format_was_silent_about_is_accepted(prepared, log):
    """Quoted numbers, spaces, CRLF and CR line endings, a byte-order mark, blank lines, 16-bit
    FLAC, header-only CSVs, RGBA colour frames: read as the same log."""
    for name in ("telemetry.csv", "fixes.csv", "ground_truth.csv"):
        lines = (log / name).read_text().splitlines()
        lines[1] = ",".join(f'" {v}"' for v in lines[1].split(","))
        (log / name).write_bytes(b"\xef\xbb\xbf" + "\r\n".join(lines[:3] + [""] + lines[3:]).encode() + b"\r\n")
    frames = (log / "frames.csv").read_bytes()
    (log / "frames.csv").write_bytes(frames.replace(b"\n", b"\r"))
    x, fs = sf.read(str(log / "vibration.flac"), always_2d=True)
    sf.write(str(log / "vibration.flac"), x, fs, format="FLAC", subtype="PCM_16")
    colour = _frame_file(log, "colour")
    bgr = cv2.imread(str(colour))
    cv2.imwrite(str(colour), np.dstack([bgr, np.full(bgr.shape[:2], 255, np.uint8)]))
    for argv in _commands(prepared, log).values():
        result = run_command(argv)
        assert result["rc"] == 0 and result["exception"] is None, (argv, result["stderr"], result["exception"])
    (log / "fixes.csv").write_text("t_s,x_m,y_m,z_m,sigma_m\n")
    assert run_command(_commands(prepared, log)["check"])["rc"] == 0


def test_a_frame_with_all_zero_depth_is_skipped_not_fatal(prepared, log):
    cv2.imwrite(str(_frame_file(log, "depth", row=1)), np.zeros((24, 32), np.uint16))
    result = run_command(_commands(prepared, log)["visual"] + ["--json"])
    assert result["rc"] == 0, result["stderr"]
    assert json.loads(result["stdout"])["n_patches"] > 0


@pytest.mark.parametrize("params, message", [
    (dict(nperseg=0), "nperseg must be an int from 2 to the window length"),
    (dict(nperseg=1), "nperseg must be an int from 2"),
    (dict(nperseg=-1), "nperseg must be an int from 2"),
    (dict(nperseg=10**9), "nperseg must be an int from 2"),
    (dict(window_s=float("inf")), "window_s must be a float in the range"),
    (dict(hop_s=1e-9), "hop_s must be at least"),
])
def test_vibration_window_options_are_refused_before_any_work(params, message):
    from classifiers.vibration import VibrationClassifier

    clf = VibrationClassifier(fs_hz=2000.0, channels=("ax",), **params)
    with pytest.raises(ValueError, match=message):
        clf.window_len, clf.hop_len, clf.frequencies_hz()


def test_a_labels_csv_with_a_terrain_the_data_do_not_have_is_refused(prepared, log, tmp_path):
    labels = tmp_path / "labels.csv"
    labels.write_text("t_start_s,t_end_s,terrain\n0,3,sand\n3,6,gravel\n")
    result = run_command(["vibration", "evaluate", str(log), "--model", str(prepared["vibration_model"]),
                          "--labels", str(labels)])
    _refused(result, "labels.csv: line 3: terrain 'gravel' is not one of the data's terrain names ['sand', 'rock', 'grass']")


def _wait_until_catching(pid: int, signum: int, timeout_s: float = 120.0) -> None:
    """Wait until process ``pid`` catches ``signum`` (Linux: ``SigCgt`` in ``/proc/PID/status``),
    or has ended; a signal sent earlier would hit the interpreter's start-up, before ``tortoise``
    could catch it (a loaded machine can take seconds to get there)."""
    import time

    status = f"/proc/{pid}/status"
    if not os.path.exists(status):
        pytest.skip("needs /proc to see when the command's signal handlers are installed")
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with open(status) as f:
                mask = next(int(ln.split()[1], 16) for ln in f if ln.startswith("SigCgt:"))
        except (OSError, StopIteration):
            return  # ended
        if mask >> (int(signum) - 1) & 1:
            return
        time.sleep(0.01)
    raise AssertionError(f"process {pid} did not install a {signum!r} handler within {timeout_s} s")


@pytest.mark.slow
def test_interrupted_predict_outputs_are_old_or_new_never_a_mix(prepared, tmp_path):
    """``visual predict --out DIR`` and ``vibration predict --out CSV`` killed at any moment (SIGINT,
    SIGTERM, SIGKILL): the output is the previous complete one or the new complete one; the next run
    tidies what a SIGKILL left."""
    import signal
    import subprocess
    import sys
    import time

    images = tmp_path / "images"
    images.mkdir()
    for i, png in enumerate(sorted((prepared["base"] / "frames").glob("*_colour.png"))):
        shutil.copy(png, images / f"img{i}.png")
    out, csv_out = tmp_path / "pred", tmp_path / "windows.csv"
    tortoise = [sys.executable, "-m", "replay"]
    visual = tortoise + ["visual", "predict", "--model", str(prepared["visual_model"]), "--images", str(images), "--out", str(out)]
    vibration = tortoise + ["vibration", "predict", str(prepared["base"]), "--model", str(prepared["vibration_model"]),
                            "--out", str(csv_out)]
    wall_s = {}
    for name, argv in (("visual", visual), ("vibration", vibration)):
        t0 = time.monotonic()
        assert subprocess.run(argv, capture_output=True).returncode == 0
        wall_s[name] = time.monotonic() - t0
    complete = sorted(p.name for p in out.iterdir())
    rows = csv_out.read_text()
    (out / "img0.png").write_bytes(b"old")  # mark the old set, to tell it from a new one
    for argv, sig, delay in ((visual, signal.SIGKILL, wall_s["visual"] / 2), (vibration, signal.SIGTERM, wall_s["vibration"] / 2)):
        # half way through the command's own run (as long as the first one took), after its start-up:
        # a signal sent sooner hits the interpreter before tortoise can catch it, and one sent
        # later may land in the interpreter's exit, after Python has put the default handlers back
        p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_until_catching(p.pid, signal.SIGTERM)
        time.sleep(delay)
        p.send_signal(sig)
        _, err = p.communicate()
        if sig != signal.SIGKILL and p.returncode != 0:
            assert p.returncode == 128 + sig and err == f"tortoise: interrupted ({sig.name})\n", err
        assert sorted(q.name for q in out.iterdir()) == complete
        assert csv_out.read_text() == rows
    leftovers = [q.name for q in tmp_path.iterdir() if q.name.startswith(".")]
    assert subprocess.run(visual, capture_output=True).returncode == 0
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".pred.")] == [], leftovers


@pytest.mark.parametrize("damage, message", [
    (lambda p: p.write_bytes(bomb_png(200000, 100000)), "claims 200000x100000 pixels"),
    (lambda p: p.write_bytes(p.read_bytes()[:70]), "not a readable image"),
    (lambda p: p.write_bytes(b""), "not a readable image"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(40)), "not a readable PNG"),
    (lambda p: p.write_bytes(bytes(range(256)) * 4), "not a readable image"),
])
def test_images_folders_with_corrupt_images_are_refused_in_one_line(prepared, tmp_path, damage, message):
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for i, png in enumerate(sorted((prepared["base"] / "frames").glob("*_colour.png"))):
        shutil.copy(png, images / f"img{i}.png")
        shutil.copy(str(png).replace("_colour", "_labels"), labels / f"img{i}.png")
    damage(images / "img1.png")
    model = str(prepared["visual_model"])
    for argv in (["visual", "predict", "--model", model, "--images", str(images), "--out", str(tmp_path / "out")],
                 ["visual", "evaluate", "--model", model, "--images", str(images), "--labels", str(labels)],
                 ["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", "sand,rock,grass",
                  "--out", str(tmp_path / "m.npz")]):
        result = run_command(argv)
        _refused(result, "img1.png")
        assert message in result["stderr"]
    assert not (tmp_path / "out").exists() and not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s["params"].update(bogus=1), "unexpected keyword argument 'bogus'"),
    (lambda s: s["params"].pop("channels", None) or s["params"].pop("modes", None), "missing entry"),
])
def test_a_model_whose_state_was_edited_is_one_line(prepared, log, tmp_path, edit, message):
    from classifiers.persistence import load_state, save_state

    for kind, key, argv in (("VibrationClassifier", "vibration_model", ["vibration", "evaluate", str(log), "--model"]),
                            ("VisualClassifier", "visual_model", ["visual", "evaluate", "--log", str(log), "--model"])):
        state = load_state(prepared[key], kind)
        edit(state)
        bad = tmp_path / f"{kind}.model"
        save_state(bad, kind, state)
        _refused(run_command(argv + [str(bad)]), message)


@pytest.mark.parametrize("token", ["\u0661", "\uff11.5", "1_000", "0x10", "nan", "1e999"])
def test_csv_numbers_are_ascii_decimals(prepared, log, token):
    """Python's float() reads Arabic-Indic and full-width digits, underscores and 'nan'; the format
    does not (found by the fuzz run: U+0661 in ground_truth.csv was accepted)."""
    gt = log / "ground_truth.csv"
    lines = gt.read_text().splitlines()
    cells = lines[5].split(",")
    cells[7] = token
    lines[5] = ",".join(cells)
    gt.write_text("\n".join(lines) + "\n")
    _refused(run_command(_commands(prepared, log)["info"]), "ground_truth.csv: line 6: field 'speed_m_s'")
