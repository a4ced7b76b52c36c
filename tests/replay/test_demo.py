"""`tortoise demo` end to end on tiny traverses: a complete, reproducible report."""

import json
import re

import pytest

from replay.cli import main


@pytest.mark.slow
def test_demo_writes_a_complete_reproducible_report(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--length-m", "2", "--image-size", "160x120", "--seed", "3"]
    assert main(argv) == 0
    summary = capsys.readouterr().out
    assert "vibration classifier" in summary and "report:" in summary
    report = json.loads((out / "report.json").read_text())
    assert set(report["logs"]) == {"day1_a_sun", "day1_b_sun", "day2_overcast"}
    assert set(report["visual"]) == {"manual", "manual_prior_data_set"}
    for r in report["visual"].values():
        assert 0.0 <= r["patch_accuracy"] <= 1.0 and r["classes"] == ["sand", "rock", "grass"]
    assert set(report["visual_test_frames"]).isdisjoint(report["visual_manual_train_frames"])
    assert 0.0 <= report["vibration_on_day2"]["accuracy"] <= 1.0
    page = (out / "report.html").read_text()
    images = re.findall(r"src='([^']+)'", page)
    assert images and all((out / src).is_file() for src in images)

    # the same seed again (reusing the simulated logs) gives the same numbers
    assert main(argv) == 0
    again = json.loads((out / "report.json").read_text())
    report.pop("elapsed_s"), again.pop("elapsed_s")
    assert again == report


def test_demo_rejects_a_bad_fraction(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--manual-fraction", "1.5"]) == 1
    assert "--manual-fraction must be between 0 and 1" in capsys.readouterr().err
