"""`tortoise log info|check` and the CLI's error convention."""

import json

from replay.cli import main
from tests.replay.conftest import write_log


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


def _fake_parser(run):
    import argparse

    parser = argparse.ArgumentParser(prog="tortoise")
    parser.add_argument("--debug", action="store_true")
    parser.set_defaults(_run=run)
    return parser


def test_sigint_during_start_up_prints_one_line_and_exits_130(monkeypatch, capsys):
    import os
    import signal

    import replay.cli as cli

    def slow_imports():
        import time

        os.kill(os.getpid(), signal.SIGINT)  # as if Ctrl-C landed while the command modules import
        # the handler runs when the main thread next checks for signals: at once, or (with other
        # threads alive, on a loaded machine) a little later; sleeping is interruptible
        for _ in range(500):
            time.sleep(0.01)
        raise AssertionError("the signal should have interrupted start-up")

    monkeypatch.setattr(cli, "build_parser", slow_imports)
    # a shell starts background jobs with SIGINT ignored, and the CLI keeps an ignored signal
    # ignored: give this test the interactive default whatever launched pytest
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert cli.main([]) == 130
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored after main()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert capsys.readouterr().err == "tortoise: interrupted (SIGINT)\n"


def test_sigterm_cleans_temporary_outputs_and_exits_143(monkeypatch, capsys, tmp_path):
    import os
    import signal

    import replay.cli as cli
    from classifiers.persistence import atomic_path

    def run(args):
        with atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text("half")
            os.kill(os.getpid(), signal.SIGTERM)
        return 0

    monkeypatch.setattr(cli, "build_parser", lambda: _fake_parser(run))
    assert cli.main([]) == 143
    assert capsys.readouterr().err == "tortoise: interrupted (SIGTERM)\n"
    assert list(tmp_path.iterdir()) == []


def test_a_sigterm_swallowed_inside_a_compiled_callback_still_ends_the_command(monkeypatch, capsys):
    import ctypes
    import os
    import signal

    import replay.cli as cli

    def run(args):
        # qsort calls back into Python; an exception raised in a ctypes callback cannot propagate
        compare = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))(
            lambda a, b: (os.kill(os.getpid(), signal.SIGTERM), a[0] - b[0])[1])
        values = (ctypes.c_int * 3)(3, 1, 2)
        ctypes.CDLL(None).qsort(values, 3, ctypes.sizeof(ctypes.c_int), compare)
        return 0  # the command would finish "successfully"

    monkeypatch.setattr(cli, "build_parser", lambda: _fake_parser(run))
    assert cli.main([]) == 143
    assert capsys.readouterr().err == "tortoise: interrupted (SIGTERM)\n"
