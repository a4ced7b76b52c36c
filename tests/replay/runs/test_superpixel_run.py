"""A fixed superpixel GBDT's run folder on another run's patches (the report's superpixel columns)."""

import json
import shutil

import numpy as np
import pytest

from replay.cli import main
from replay.runs.folder import RunFolder
from replay.runs.superpixel import write_superpixel_run

ROI_M = (0.5, 2.0, -1.5, 1.5)  # smaller than what the camera sees: far patches get no prediction


@pytest.fixture(scope="module")
def runs(inputs, tmp_path_factory):
    from replay.study.training import train_superpixel_by_hand

    root = tmp_path_factory.mktemp("superpixel-run")
    svm = root / "manual.model"
    assert main(["visual", "train", "--log", str(inputs["replay"]), "--frames", "0-6", "--out", str(svm)]) == 0
    source = root / "manual"
    assert main(["replay", str(inputs["replay"]), "--visual-model", str(svm), "--no-learning", "--out", str(source),
                 "--frames", "10-14,20", "--images"]) == 0
    gbdt = root / "sp.npz"
    info = train_superpixel_by_hand(inputs["replay"], list(range(7)), gbdt, seed=0, roi_m=ROI_M, resolution_m_px=0.02)
    assert info["superpixels"] > 0
    out = root / "sp_run"
    summary = write_superpixel_run(gbdt, source, out)
    return {"source": source, "gbdt": gbdt, "out": out, "summary": summary, "root": root}


def _digest(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "timing.json"}


def test_same_frames_patches_and_truth_as_the_source_run(runs):
    src, run = RunFolder(runs["source"]), RunFolder(runs["out"])
    assert [r["frame"] for r in run.frames()] == [r["frame"] for r in src.frames()] == [10, 11, 12, 13, 14, 20]
    assert run.settings["learning"] is False and run.settings["classifier"] == "SuperpixelGBDT"
    assert run.summary["modes"] == [] and run.classes == src.classes
    finite_total = 0
    for r in src.frames():
        a, b = src.frame(r["frame"]), run.frame(r["frame"])
        for c in ("patch_id", "x_m", "y_m", "range_m", "truth"):
            assert np.array_equal(a[c], b[c]), c
        assert not any(k.startswith("proba_") for k in b)  # no per-mode columns: the GBDT has none
        p = b["proba"]
        ok = np.isfinite(p).all(axis=1)
        finite_total += int(ok.sum())
        np.testing.assert_allclose(p[ok].sum(axis=1), 1.0, atol=1e-5)
        # a patch whose centre is well beyond the top view's far edge has no prediction
        assert not ok[b["range_m"] > ROI_M[1] + 0.5].any()
        assert run.image(r["frame"]).shape == src.image(r["frame"]).shape
    assert finite_total > 0 and runs["summary"]["patches_predicted"] == finite_total


def test_same_inputs_same_bytes_and_refuses_to_replace_other_folders(runs, tmp_path):
    again = tmp_path / "again"
    write_superpixel_run(runs["gbdt"], runs["source"], again)
    assert _digest(again) == _digest(runs["out"])
    with pytest.raises(FileExistsError):
        write_superpixel_run(runs["gbdt"], runs["source"], again)
    write_superpixel_run(runs["gbdt"], runs["source"], again, overwrite=True)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a run folder"):
        write_superpixel_run(runs["gbdt"], runs["source"], other, overwrite=True)
    assert (other / "notes.txt").read_text() == "mine"


def test_a_pose_that_does_not_give_the_recorded_patches_is_an_error(runs, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(runs["source"], moved)
    lines = (moved / "trajectory.csv").read_text().splitlines()
    head = lines[0].split(",")
    row = lines[1].split(",")
    row[head.index("x_m")] = str(float(row[head.index("x_m")]) + 0.5)  # half a metre off: other cells
    (moved / "trajectory.csv").write_text("\n".join([lines[0], ",".join(row)] + lines[2:]) + "\n")
    with pytest.raises(ValueError, match="could not be cut again"):
        write_superpixel_run(runs["gbdt"], moved, tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_model_of_other_terrains_is_a_one_line_error(runs, inputs, tmp_path):
    from classifiers.superpixel_gbdt import SuperpixelGBDT

    m = SuperpixelGBDT.load(runs["gbdt"])
    m.classes_ = np.array(["sand", "grass", "gravel"][:m.classes_.size])
    other = tmp_path / "other.npz"
    m.save(other)
    with pytest.raises(ValueError, match="differ from the log's terrain names"):
        write_superpixel_run(other, runs["source"], tmp_path / "y")


def test_report_puts_the_superpixel_columns_beside_the_svm(runs, tmp_path):
    from replay.reports.evaluate_runs import RunRole
    from replay.reports.report import write_report

    roles = [RunRole("replay", "hand-trained, same traverse", None), RunRole("replay", "superpixel GBDT, same traverse", None)]
    metrics = write_report([runs["source"], runs["out"]], tmp_path / "report", roles=roles, n_test_frames=8,
                           test_frames_of={"replay": [10, 11, 12, 13, 14, 20]}, figures=False)
    assert list(metrics["table1"]) == ["hand-trained, same traverse", "superpixel GBDT, same traverse"]
    cols = metrics["datasets"]["replay"]["columns"]
    sp, svm = cols["superpixel GBDT, same traverse"], cols["hand-trained, same traverse"]
    assert sp["modes"]["fused"]["patches"] == svm["modes"]["fused"]["patches"] > 0  # the same patches
    assert 0 < sp["modes"]["fused"]["coverage"] < 1 and list(sp["modes"]) == ["fused"]
    assert json.loads((tmp_path / "report" / "metrics.json").read_text())["table1"].keys() == metrics["table1"].keys()


def test_without_roles_the_report_names_the_superpixel_column(runs):
    from replay.reports.evaluate_runs import describe_run

    assert describe_run(RunFolder(runs["out"])).column == "superpixel GBDT (sp)"
    assert describe_run(RunFolder(runs["source"])).column == "hand-trained (manual)"


def test_replay_command_scores_a_superpixel_model_on_another_runs_patches(runs, inputs, tmp_path, capsys):
    log, gbdt, source = str(inputs["replay"]), str(runs["gbdt"]), str(runs["source"])
    out = tmp_path / "cli_run"
    assert main(["replay", log, "--visual-model", gbdt, "--no-learning", "--patches-from", source,
                 "--images", "--out", str(out)]) == 0
    assert _digest(out) == _digest(runs["out"])  # what the library writes
    capsys.readouterr()
    # without --patches-from the command says what to give, in one line
    assert main(["replay", log, "--visual-model", gbdt, "--no-learning", "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--patches-from RUN" in err[0]
    assert main(["replay", log, "--visual-model", gbdt, "--no-learning", "--patches-from", source,
                 "--frames", "10", "--out", str(tmp_path / "x")]) == 1
    assert "--frames does not apply with --patches-from" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
