"""The report's slip section from run folders: the files the replay writes for it, the same numbers
as the in-memory evaluation of the same log, the page and its figures, runs without slip.

The tiny 3 m log gives only ten 10 s slip samples, fewer than a slip curve needs (10 per
terrain), so the agent here measures over 1 s windows (the replay and the in-memory run alike);
and since its visual model comes late in so short a traverse, predictions count from 0.5 m
ahead in the comparison (the report's default range is compared too, but scores nothing here).
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

import agent.terrain_agent
from agent.slip import AgentSlip, SlipMeter
from replay.cli import main
from replay.evaluation.slip import risk_against_measured, run_agent_slip, run_slip_from_folder
from replay.reports import slip_section
from replay.reports.report import write_report
from replay.runs import RunFolder
from replay.runs.runner import SLIP_SAMPLE_COLUMNS
from tests.replay.runs.inputs import THRESHOLD, agent_inputs


def _short_windows(wheel_radius_m, threshold, learning=True, **kw):
    return AgentSlip(wheel_radius_m, threshold, learning, meter=SlipMeter(wheel_radius_m, window_s=1.0), **kw)


@pytest.fixture(scope="module")
def slip(tmp_path_factory):
    from agent.config import AgentConfig
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog

    inputs = agent_inputs(tmp_path_factory)
    root = tmp_path_factory.mktemp("slip-runs")
    run = root / "ss"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(agent.terrain_agent, "AgentSlip", _short_windows)
        assert main(["replay", str(inputs["replay"]), "--vibration-model", str(inputs["vib"]), "--threshold",
                     str(THRESHOLD), "--images", "--out", str(run)]) == 0
        memory = run_agent_slip(TraverseLog.open(inputs["replay"]), VibrationClassifier.load(inputs["vib"]),
                                AgentConfig(supervisor_threshold=THRESHOLD))
    return {"run": run, "memory": memory, "root": root, "inputs": inputs}


def test_run_folder_holds_the_samples_track_and_risk_maps(slip):
    from replay.datasets.slip import read_slip_csv

    run = RunFolder(slip["run"])
    samples = run.slip_samples()
    assert len(samples) > 20 and samples == slip["memory"]["samples"]  # exact floats: repr round trip
    with open(slip["run"] / "slip_samples.csv") as f:
        assert tuple(f.readline().strip().split(",")) == SLIP_SAMPLE_COLUMNS
    assert len(read_slip_csv(slip["run"] / "slip_samples.csv")) == len(samples)  # `tortoise slip fit` reads it
    track = run.track()
    np.testing.assert_array_equal(np.c_[track["t_s"], track["x_m"], track["y_m"]], slip["memory"]["track"])
    known = 0
    for row in run.frames():
        rm, f = run.risk_map(row["frame"]), run.frame(row["frame"])
        assert rm.shape == run.image(row["frame"]).shape and rm.dtype == np.uint8
        values = set(np.unique(rm).tolist())
        assert values <= set(f["slip_risk"][f["slip_risk"] >= 0].tolist()) | {255}
        known += int((rm <= 2).any())
    assert known > 0  # risk was predicted on some frames


def _assert_same(a: dict, b: dict):
    assert set(a) == set(b)
    for terrain in a:
        x, y = a[terrain], b[terrain]
        for key in ("n_samples", "no_prediction", "scored", "confusion", "classes"):
            assert x[key] == y[key], (terrain, key)
        for key in ("accuracy", "mean_p_high_when_measured_high", "mean_p_high_otherwise"):
            assert (x[key] is None) == (y[key] is None) and (x[key] is None or x[key] == pytest.approx(y[key], abs=1e-6))
        for key in ("slope_error_deg", "slip_error"):
            assert (x[key] is None) == (y[key] is None)
            if x[key] is not None:  # the folder stores slip columns as float32
                assert x[key]["mae"] == pytest.approx(y[key]["mae"], rel=1e-5, abs=1e-5)
                assert x[key]["bias"] == pytest.approx(y[key]["bias"], rel=1e-5, abs=1e-5)


def test_section_numbers_are_those_of_the_in_memory_run(slip):
    run = RunFolder(slip["run"])
    runs = slip_section.slip_runs({"replay": {"self-supervised": (run, None)}})
    for min_range_m in (0.5, slip_section.MIN_RANGE_M):
        m = slip_section.slip_metrics(runs, min_range_m=min_range_m)
        ref = risk_against_measured(slip["memory"], min_range_m=min_range_m)
        _assert_same(m["datasets"]["replay"]["terrains"], ref)
        # all terrains together, and pooled over the (one) data set: the sums of the per-terrain counts
        total = np.sum([r["confusion"] for r in ref.values()], axis=0)
        assert m["datasets"]["replay"]["all"]["confusion"] == m["pooled"]["all"]["confusion"] == total.tolist()
        assert m["pooled"]["all"]["n_samples"] == len(slip["memory"]["samples"])
    m = slip_section.slip_metrics(runs, min_range_m=0.5)
    assert m["datasets"]["replay"]["all"]["scored"] > 0
    # one point per sample; the scored ones carry the predicted values behind the numbers
    points = slip_section.sample_points(runs["replay"][2], min_range_m=0.5)
    scored = [p for p in points if p["scored"]]
    assert len(points) == len(slip["memory"]["samples"]) and len(scored) == m["datasets"]["replay"]["all"]["scored"]
    err = np.array([p["predicted_slip"] - p["slip"] for p in scored])
    assert np.mean(np.abs(err)) == pytest.approx(m["datasets"]["replay"]["all"]["slip_error"]["mae"], rel=1e-9)


def test_report_shows_the_slip_section(slip, tmp_path):
    out = tmp_path / "report"
    metrics = write_report([slip["run"]], out, n_test_frames=8, belief_frames=1)
    page = (out / "index.html").read_text()
    assert "<h2 id='s" in page and ">Slip risk</h2>" in page and "slip MAE (bias)" in page
    srcs = re.findall(r"<img src='([^']+)'", page)
    assert all((out / s).is_file() for s in srcs)
    assert "figures/slip_confusion_replay.png" in srcs
    runs = slip_section.slip_runs({"replay": {"self-supervised": (RunFolder(slip["run"]), None)}})
    expected = json.loads(json.dumps(slip_section.slip_metrics(runs, work=out)))
    assert metrics["slip"]["datasets"]["replay"]["terrains"] == expected["datasets"]["replay"]["terrains"]
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["slip"] == metrics["slip"]
    # the same runs give the same metrics.json, with or without the figures
    again = tmp_path / "again"
    write_report([slip["run"]], again, n_test_frames=8, figures=False)
    assert (again / "metrics.json").read_bytes() == (out / "metrics.json").read_bytes()


def test_report_without_slip_files(slip, tmp_path):
    old = tmp_path / "old"  # a run written before the slip files existed
    shutil.copytree(slip["run"], old)
    with open(old / "slip_samples.csv", "a") as f:  # a damaged file: one line naming it
        f.write("1.0,2.0,sand,steep,0.1,0.03\n")
    with pytest.raises(ValueError, match=r"slip_samples.csv: line \d+: expected the columns"):
        RunFolder(old).slip_samples()
    for name in ("slip_samples.csv", "track.csv"):
        (old / name).unlink()
    shutil.rmtree(old / "risk")
    run = RunFolder(old)
    assert run.slip_samples() is None and run.track() is None and run.risk_map(0) is None
    assert run_slip_from_folder(run) is None
    out = tmp_path / "report"
    metrics = write_report([old], out, n_test_frames=8, figures=False)
    assert metrics["slip"]["datasets"] == {} and metrics["slip"]["pooled"] is None
    assert "No self-supervised run here has measured slip samples" in (out / "index.html").read_text()


def test_the_learning_run_that_measured_most_is_the_data_sets_slip_run(slip, tmp_path):
    few = tmp_path / "few"  # a learning agent that saw a few frames only (a study's run without a final model)
    shutil.copytree(slip["run"], few)
    lines = (few / "slip_samples.csv").read_text().splitlines(keepends=True)
    (few / "slip_samples.csv").write_text("".join(lines[:3]))
    main = {"replay": {"self-supervised": (RunFolder(few), None),
                       "self-supervised, online": (RunFolder(slip["run"]), None)}}
    runs = slip_section.slip_runs(main, ["self-supervised", "self-supervised, online"])
    assert runs["replay"][0] == "self-supervised, online"
    assert len(runs["replay"][2]["samples"]) == len(slip["memory"]["samples"])
