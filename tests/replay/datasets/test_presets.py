import pytest

from replay.datasets.presets import VIBRATION_PRESETS, VISUAL_PRESETS, preset_help, vibration_preset, visual_preset


def test_auto_picks_the_preset_for_the_data():
    assert vibration_preset("auto", 44100.0)[0] == "contact-mic-44k"
    assert vibration_preset("auto", 100.0)[0] == "imu-100hz"
    assert visual_preset("auto", grayscale=True, has_depth=False)[0] == "gray-no-depth"
    assert visual_preset("auto", grayscale=False, has_depth=False)[0] == "paper"
    assert visual_preset("auto", grayscale=True, has_depth=True)[0] == "paper"


def test_presets_are_complete_copies():
    name, opts = vibration_preset("contact-mic-44k", 100.0)  # named explicitly: used as is
    assert name == "contact-mic-44k" and opts["window_s"] == 1.0 and opts["hop_s"] is None
    opts["window_s"] = 9.0
    assert VIBRATION_PRESETS["contact-mic-44k"]["options"]["window_s"] == 1.0
    keys = set(VISUAL_PRESETS["paper"]["options"])
    assert all(set(p["options"]) == keys for p in VISUAL_PRESETS.values())
    keys = set(VIBRATION_PRESETS["imu-100hz"]["options"])
    assert all(set(p["options"]) == keys for p in VIBRATION_PRESETS.values())


def test_unknown_preset_is_one_clear_error_and_help_lists_them():
    with pytest.raises(ValueError, match="--preset must be one of auto, paper, gray-no-depth; got 'x'"):
        visual_preset("x", True, False)
    text = preset_help(VIBRATION_PRESETS, "by rate")
    assert all(n in text for n in VIBRATION_PRESETS)


@pytest.mark.parametrize("command, presets", [("vibration", VIBRATION_PRESETS), ("visual", VISUAL_PRESETS)])
def test_train_help_lists_every_preset(command, presets, capsys, monkeypatch):
    from replay.cli import main

    monkeypatch.setenv("COLUMNS", "10000")  # no line breaks inside preset names
    with pytest.raises(SystemExit) as stop:
        main([command, "train", "--help"])
    assert stop.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--preset NAME" in out and all(f"{name}:" in out for name in presets)
