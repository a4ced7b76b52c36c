"""`tortoise demo` end to end on tiny traverses: a complete, reproducible report."""

import json
import re

import pytest

from replay.cli import main

TINY = ["--length-m", "2", "--image-size", "160x120", "--seed", "3"]


@pytest.mark.slow
def test_demo_writes_a_complete_reproducible_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY]) == 0
    summary = capsys.readouterr().out
    assert "vibration classifier" in summary and "report:" in summary
    report = json.loads((out / "report.json").read_text())
    assert set(report["logs"]) == {"day1_a_sun", "day1_b_sun", "day2_overcast"}
    assert set(report["visual"]) == {"manual", "manual_prior_data_set"}
    assert report["visual"]["manual"]["classes"] == ["sand", "rock", "grass"]
    assert report["visual"]["manual"]["patch_accuracy"] > 0.6  # same traverse, same light: the easy case
    assert set(report["visual_test_frames"]).isdisjoint(report["visual_manual_train_frames"])
    page = (out / "report.html").read_text()
    images = re.findall(r"src='([^']+)'", page)
    assert images and all((out / src).is_file() for src in images)

    # the same seed again: reusing the logs, and simulating afresh elsewhere, gives the same bytes
    before = (out / "report.json").read_bytes()
    assert main(["demo", "--out", str(out), *TINY]) == 0
    assert "reusing" in capsys.readouterr().err
    assert (out / "report.json").read_bytes() == before
    fresh = tmp_path / "fresh"
    assert main(["demo", "--out", str(fresh), *TINY]) == 0
    assert (fresh / "report.json").read_text().replace(str(fresh), str(out)) == before.decode()


def test_demo_does_not_reuse_logs_made_with_other_settings(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["simulate", "--length-m", "1", "--terrains", "sand,rock", "--image-size", "64x48",
                 "--out", str(out / "logs" / "day1_a_sun")]) == 0
    from replay.commands.demo import _made_as
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(out / "logs" / "day1_a_sun")
    wanted = {"seed": 0, "length_m": 1.0, "terrains": ["sand", "rock"], "lighting": "sun", "image_size": [64, 48]}
    assert _made_as(log, wanted)
    assert not _made_as(log, {**wanted, "seed": 3})
    assert not _made_as(log, {**wanted, "lighting": "overcast"})


def test_demo_rejects_a_bad_fraction(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--manual-fraction", "1.5"]) == 1
    assert "--manual-fraction must be between 0 and 1" in capsys.readouterr().err
