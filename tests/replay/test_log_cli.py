"""`tortoise log info|check` and the CLI's error convention."""

import json

from replay.cli import main
from tests.replay.log.test_log_format import write_log


def test_info_and_check(tmp_path, capsys):
    write_log(tmp_path / "log")
    assert main(["log", "info", str(tmp_path / "log"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 2 and info["terrain_names"] == ["sand", "rock", "grass"]
    assert info["terrain_fraction_under_wheel"]["rock"] > 0.4
    assert main(["log", "check", str(tmp_path / "log")]) == 0
    assert ": ok (" in capsys.readouterr().out


def test_check_reports_a_bad_row_and_exits_1(tmp_path, capsys):
    write_log(tmp_path / "log")
    tele = tmp_path / "log" / "telemetry.csv"
    lines = tele.read_text().splitlines()
    lines[9] = lines[9].replace(",", ",oops", 1)
    tele.write_text("\n".join(lines) + "\n")
    assert main(["log", "check", str(tmp_path / "log")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("tortoise: error: ") and "telemetry.csv: line 10: field 'pitch_rad' must be a number" in err
