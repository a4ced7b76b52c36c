"""``tortoise replay`` end to end on a tiny simulated traverse: the run folder, resume, bad input."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from replay.cli import main
from replay.runs import RunFolder, partial_path
from tests.replay.runs.inputs import THRESHOLD


def _digest(folder: Path) -> dict:
    """sha256 of every output file except timing.json and checkpoints (not reproducible by design)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "timing.json" and "checkpoints" not in p.relative_to(folder).parts}


def _args(inputs, out, *extra):
    return ["replay", str(inputs["replay"]), "--vibration-model", str(inputs["vib"]), "--out", str(out),
            "--threshold", str(THRESHOLD), "--images", *extra]


@pytest.fixture(scope="module")
def full_run(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "full"
    assert main(_args(inputs, out, "--checkpoint-every", "1")) == 0
    return out


def test_run_folder_files_and_columns(full_run, inputs):
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(inputs["replay"])
    k = len(log.terrain_names)
    run = RunFolder(full_run)
    frames = run.frames()
    assert [r["frame"] for r in frames] == [r.index for r in log.frames]
    s = run.summary
    assert s["frames"] == len(frames) and s["classes"] == log.terrain_names
    assert s["retrains"] >= 1 and s["frames_with_model"] >= 1
    # before the first training the agent says it has no model, and predicts nothing
    first = s["first_model_frame"]
    for row in frames:
        f = run.frame(row["frame"])
        n = row["n_patches"]
        assert f["patch_id"].shape == (n,) and f["proba"].shape == (n, k)
        assert f["truth"].shape == (n,) and f["truth"].min() >= -1 and f["truth"].max() < k
        assert bool(row["has_model"]) == (row["frame"] >= first)
        image = run.image(row["frame"])
        assert image.shape == (log.camera.height_px, log.camera.width_px) and image.dtype == np.uint8
        if not row["has_model"]:
            assert np.isnan(f["proba"]).all() and (image == 255).all()
        else:
            ok = np.isfinite(f["proba"]).all(axis=1)
            assert ok.mean() > 0.9
            np.testing.assert_allclose(f["proba"][ok].sum(axis=1), 1.0, atol=1e-5)
            assert set(np.unique(image)) <= set(range(k)) | {255}
            assert {"proba_colour", "proba_texture"} <= set(f)  # geometry: once 10 patch rows per class
    # labels.csv: accepted patches are counted in the summary, by class
    labels = run.labels()
    accepted = labels["accepted"].astype(bool)
    counts = np.bincount(labels["class"][accepted], minlength=k)
    assert list(counts) == list(s["labelled_patches"].values())
    assert (labels["confidence"][accepted] >= THRESHOLD).all()
    # trajectories: tracked and true at every frame; the pose error is reported
    tr, tt = run.trajectory(), run.true_trajectory()
    assert tr["frame"].tolist() == tt["frame"].tolist() == [r["frame"] for r in frames]
    assert 0 <= s["pose_error"]["xy_rms_m"] < 0.2
    settings = json.loads((full_run / "settings.json").read_text())
    assert settings["config"]["supervisor_threshold"] == THRESHOLD and settings["learning"] is True


def test_training_set_sizes_are_capped_and_grow(full_run):
    s = RunFolder(full_run).summary
    sizes = np.array(s["series"]["training_samples"]["colour"])  # (frames, K)
    assert (np.diff(sizes.sum(axis=1)) >= 0).all() or sizes.max() == 400
    assert sizes.max() <= 400


@pytest.mark.parametrize("stop", [4, 22])
def test_resume_gives_identical_outputs(full_run, inputs, tmp_path, stop):
    out = tmp_path / "run"
    # an interrupted replay: killed after `stop` frames, leaving OUT.partial with its checkpoints
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog
    from replay.runs.runner import ReplaySettings, replay_log

    settings = json.loads((full_run / "settings.json").read_text())
    from agent.config import AgentConfig

    st = ReplaySettings(log=str(inputs["replay"]), vibration_model=str(inputs["vib"]),
                        config=AgentConfig.from_dict(settings["config"]), images=True)
    replay_log(TraverseLog.open(inputs["replay"]), VibrationClassifier.load(inputs["vib"]), st, out,
               checkpoint_every=1, stop_after_frames=stop)
    assert not out.exists() and partial_path(out).is_dir()
    checkpoint = sorted((partial_path(out) / "checkpoints").iterdir())[-1]
    if stop == 4:  # resume into another folder: it takes the earlier frames along
        other = tmp_path / "elsewhere"
        assert main(_args(inputs, other, "--checkpoint-every", "1", "--resume", str(checkpoint))) == 0
        out = other
    else:
        assert main(_args(inputs, out, "--checkpoint-every", "1", "--resume", str(checkpoint))) == 0
    assert _digest(out) == _digest(full_run)


def test_refuses_to_overwrite_and_bad_checkpoint(full_run, inputs, tmp_path, capsys):
    before = _digest(full_run)
    assert main(_args(inputs, full_run)) == 1
    assert "already exists" in capsys.readouterr().err
    # a checkpoint replayed with other settings (or of another log) is refused, nothing written
    ck = sorted((full_run / "checkpoints").iterdir())[3]
    out = tmp_path / "x"
    assert main(_args(inputs, out, "--cap", "100", "--resume", str(ck))) == 1
    err = capsys.readouterr().err
    assert err.startswith("tortoise: error: ") and "settings" in err and err.count("\n") == 1
    other_log = tmp_path / "other_log"
    shutil.copytree(inputs["supervisor"], other_log)
    assert main(["replay", str(other_log), "--vibration-model", str(inputs["vib"]), "--out", str(out),
                 "--threshold", str(THRESHOLD), "--images", "--resume", str(ck)]) == 1
    assert "checkpoint of log" in capsys.readouterr().err
    assert not out.exists() and not partial_path(out).exists()
    assert _digest(full_run) == before


def test_a_checkpoint_of_another_tortoise_version_is_refused_in_one_line(full_run, inputs, tmp_path, capsys,
                                                                        monkeypatch):
    import agent.checkpoint

    before = _digest(full_run)
    ck = sorted((full_run / "checkpoints").iterdir())[3]
    monkeypatch.setattr(agent.checkpoint, "library_version", lambda: "99.0")  # this Tortoise is another version
    out = tmp_path / "x"
    assert main(_args(inputs, out, "--resume", str(ck))) == 1
    err = capsys.readouterr().err
    assert err.startswith("tortoise: error: ") and err.count("\n") == 1
    assert f"{ck}: written by tortoise-terrain " in err and "this is 99.0" in err
    assert not out.exists() and not partial_path(out).exists()
    assert _digest(full_run) == before


def test_bad_inputs_are_one_line_errors(inputs, tmp_path, capsys):
    out = tmp_path / "out"
    # a log without vibration
    novib = tmp_path / "novib"
    shutil.copytree(inputs["replay"], novib)
    manifest = json.loads((novib / "manifest.json").read_text())
    manifest["vibration"]["n_samples"] = 0
    (novib / "manifest.json").write_text(json.dumps(manifest))
    (novib / manifest["vibration"]["file"]).unlink()
    assert main(["replay", str(novib), "--vibration-model", str(inputs["vib"]), "--out", str(out)]) == 1
    assert "no vibration" in capsys.readouterr().err
    # a log without stereo frames
    noframes = tmp_path / "noframes"
    shutil.copytree(inputs["replay"], noframes)
    with open(noframes / "frames.csv") as f:
        header = f.readline()
    (noframes / "frames.csv").write_text(header)
    assert main(["replay", str(noframes), "--vibration-model", str(inputs["vib"]), "--out", str(out)]) == 1
    assert "no stereo frames" in capsys.readouterr().err
    # a vibration model trained on other terrain names than the log's
    renamed = tmp_path / "renamed"
    shutil.copytree(inputs["replay"], renamed)
    manifest = json.loads((renamed / "manifest.json").read_text())
    manifest["terrain_names"] = ["sand", "gravel", "grass"]
    (renamed / "manifest.json").write_text(json.dumps(manifest))
    assert main(["replay", str(renamed), "--vibration-model", str(inputs["vib"]), "--out", str(out)]) == 1
    assert "unknown: rock" in capsys.readouterr().err
    assert not out.exists() and not partial_path(out).exists()


def test_fixed_visual_model_without_learning(inputs, tmp_path, capsys):
    model = tmp_path / "manual.model"
    assert main(["visual", "train", "--log", str(inputs["replay"]), "--frames", "0-6", "--out", str(model)]) == 0
    capsys.readouterr()
    out = tmp_path / "manual"
    assert main(["replay", str(inputs["replay"]), "--visual-model", str(model), "--no-learning", "--out", str(out),
                 "--json", "--frames", "10-14,20"]) == 0
    printed = json.loads(capsys.readouterr().out)
    summary = RunFolder(out).summary
    assert printed["frames"] == summary["frames"] == 6
    assert [r["frame"] for r in RunFolder(out).frames()] == [10, 11, 12, 13, 14, 20]
    # frames select what a fixed classifier is applied to; learning needs them all
    assert main(_args(inputs, tmp_path / "w", "--frames", "1-3")) == 1
    assert "--frames applies to --no-learning" in capsys.readouterr().err
    assert summary["frames_with_model"] == summary["frames"] and summary["retrains"] == 0
    f = RunFolder(out).frame(RunFolder(out).frames()[-1]["frame"])
    assert np.isfinite(f["proba"]).all(axis=1).mean() > 0.9
    # the manual model's classes must be the log's terrain names
    renamed = tmp_path / "renamed"
    shutil.copytree(inputs["replay"], renamed)
    manifest = json.loads((renamed / "manifest.json").read_text())
    manifest["terrain_names"] = ["sand", "rock", "gravel"]
    (renamed / "manifest.json").write_text(json.dumps(manifest))
    assert main(["replay", str(renamed), "--visual-model", str(model), "--no-learning", "--out",
                 str(tmp_path / "y")]) == 1
    assert "differ from the log's terrain names" in capsys.readouterr().err


def test_config_file_and_print_config(inputs, tmp_path, capsys):
    assert main(["replay", "--print-config"]) == 0
    text = capsys.readouterr().out
    cfg = tmp_path / "agent.yaml"
    cfg.write_text(text.replace("samples_per_class: 400", "samples_per_class: 50"))
    from agent.config import load_config

    assert load_config(cfg).samples_per_class == 50
    bad = tmp_path / "bad.yaml"
    bad.write_text("supervisor_treshold: 0.9\n")
    assert main(["replay", str(inputs["replay"]), "--vibration-model", str(inputs["vib"]), "--out",
                 str(tmp_path / "z"), "--config", str(bad)]) == 1
    assert "unknown setting(s) supervisor_treshold" in capsys.readouterr().err


def test_frames_csv_is_plain(full_run):
    with open(full_run / "frames.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    z = np.load(full_run / rows[-1]["file"], allow_pickle=False)
    assert z["proba"].dtype == np.float32 and z["patch_id"].dtype == np.int64
    assert cv2.imread(str(full_run / rows[-1]["image"]), cv2.IMREAD_UNCHANGED).dtype == np.uint8
