"""``tortoise simulate``: one log, the preset series, refusing to overwrite, bad options."""

from __future__ import annotations

import json

import pytest

from replay.cli import main
from replay.log.reader import TraverseLog

FAST = ["--image-size", "64x48", "--frame-period-s", "6", "--vibration-hz", "8000"]


def test_one_log_and_summary(tmp_path, capsys):
    out = tmp_path / "log"
    rc = main(["simulate", "--length-m", "0.6", "--terrains", "rock,grass", "--lighting", "overcast", "--seed", "4",
               "--path", "curved", "--out", str(out), *FAST])
    assert rc == 0
    text = capsys.readouterr().out
    assert str(out) in text and "frames" in text and "overcast" in text
    log = TraverseLog.open(out)
    assert log.manifest["vibration"]["fs_hz"] == 8000
    assert log.camera.width_px == 64 and log.camera.height_px == 48
    assert log.manifest["provenance"]["parameters"]["terrains"] == ["rock", "grass"]
    assert log.manifest["provenance"]["parameters"]["path"]["kind"] == "curved" and "curved" in text


def test_refuses_to_overwrite_unless_asked(tmp_path, capsys):
    out = tmp_path / "log"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    args = ["simulate", "--length-m", "0.5", "--terrains", "sand", "--out", str(out), *FAST]
    assert main(args) == 1
    assert "already exists" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    # --overwrite replaces a log, never a folder that is not one
    assert main(args + ["--overwrite"]) == 1
    assert "is not a traverse log" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    (out / "keep.txt").unlink()
    out.rmdir()
    assert main(args) == 0
    assert main(args + ["--overwrite"]) == 0
    assert not (out / "keep.txt").exists() and (out / "manifest.json").exists()


def test_preset_writes_six_logs_over_three_days(tmp_path, capsys):
    out = tmp_path / "series"
    rc = main(["simulate", "--preset", "wingaersheek", "--seed", "1", "--length-scale", "0.03", "--out", str(out),
               "--json", *FAST])
    assert rc == 0
    logs = json.loads(capsys.readouterr().out)["logs"]
    names = [p.split("/")[-1] for p in (r["path"] for r in logs)]
    assert names == ["day1_a", "day1_b", "day2_a", "day2_b", "day3_a", "day3_b"]
    lights = {}
    for r in logs:
        m = TraverseLog.open(r["path"]).manifest["provenance"]
        assert 2 <= len(m["parameters"]["terrains"]) <= 3
        lights[m["preset"]["day"]] = lights.get(m["preset"]["day"], []) + [m["parameters"]["lighting"]]
    assert [lights[d][0]["name"] for d in (1, 2, 3)] == ["overcast", "sun", "hazy"]
    # the two runs of a day share a sky but not exactly the same light; days differ more
    assert lights[1][0] != lights[1][1]
    assert len({json.dumps(v, sort_keys=True) for day in lights.values() for v in day}) == 6


@pytest.mark.parametrize("bad", [["--terrains", "sand,lava"], ["--image-size", "big"], ["--length-m", "0"]])
def test_bad_options_give_one_line_errors(tmp_path, capsys, bad):
    rc = main(["simulate", "--out", str(tmp_path / "x"), "--length-m", "1", *FAST, *bad])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("tortoise: error:") and "\n" not in err
