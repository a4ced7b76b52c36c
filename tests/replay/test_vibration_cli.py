"""Smoke tests of ``tortoise vibration`` on tiny generated data, and a fast BorealTC check."""

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
import soundfile as sf

from replay.cli import main

FS = 2000
CENTRES = {"grass": 700.0, "rock": 400.0, "sand": 120.0}


def signal(name, seconds, seed):
    rng = np.random.default_rng(seed)
    c = CENTRES[name] * rng.uniform(0.9, 1.1)
    b, a = scipy.signal.butter(2, [c * 0.8, c * 1.25], btype="bandpass", fs=FS)
    x = scipy.signal.lfilter(b, a, rng.normal(size=int(seconds * FS)))
    return (0.2 * x / np.abs(x).max() + 0.02 * rng.normal(size=x.size)).astype(np.float32)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """3 classes x 3 runs, one run each as FLAC, WAV and CSV."""
    root = tmp_path_factory.mktemp("recordings")
    for k, name in enumerate(CENTRES):
        d = root / name
        d.mkdir()
        for r in range(3):
            x = signal(name, 5.0, 100 * k + r)
            if r == 0:
                sf.write(d / f"run{r}.flac", x, FS, subtype="PCM_24")
            elif r == 1:
                sf.write(d / f"run{r}.wav", x, FS, subtype="FLOAT")
            else:
                t = np.arange(x.size) / FS
                with open(d / f"run{r}.csv", "w") as f:
                    f.write("time,mic\n")
                    f.writelines(f"{float(ti)!r},{float(xi)!r}\n" for ti, xi in zip(t, x))
    return root


@pytest.fixture(scope="module")
def model(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "vib.model"
    assert main(["vibration", "train", str(folder), "--out", str(out), "--C-grid", "0.1,10",
                 "--coef0-grid", "1", "--search-folds", "2", "--seed", "3"]) == 0
    return out


def test_train_writes_model_and_json_summary(folder, tmp_path, capsys):
    out = tmp_path / "m.model"
    assert main(["vibration", "train", str(folder), "--out", str(out), "--C-grid", "1", "--coef0-grid", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["classes"] == ["grass", "rock", "sand"]
    assert summary["windows_per_class"] == {"grass": 15, "rock": 15, "sand": 15}
    assert summary["fs_hz"] == FS and summary["channels"] == ["mic"]
    # 2 kHz is an audio rate: the plain command takes the paper's preset (1 s windows, no overlap)
    assert summary["preset"] == "contact-mic-44k" and summary["window_s"] == 1.0 and summary["hop_s"] == 1.0
    assert out.is_file()
    # a preset named explicitly, one option overriding it
    assert main(["vibration", "train", str(folder), "--out", str(tmp_path / "i.model"), "--preset", "imu-100hz",
                 "--window-s", "2", "--C-grid", "1", "--coef0-grid", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["preset"] == "imu-100hz" and summary["window_s"] == 2.0 and summary["hop_s"] == 1.0


def test_evaluate_json_and_plots(model, folder, tmp_path, capsys):
    capsys.readouterr()
    assert main(["vibration", "evaluate", "--model", str(model), str(folder), "--json", "--plots", str(tmp_path / "plots")]) == 0
    m = json.loads(capsys.readouterr().out)
    for key in ("accuracy", "balanced_accuracy", "recall", "confusion", "classes", "roc_auc", "gated"):
        assert key in m
    assert m["balanced_accuracy"] == pytest.approx(np.mean(list(m["recall"].values())))
    assert m["gated"]["share_right"] <= min(m["accuracy"], m["gated"]["coverage"])
    assert m["accuracy"] > 0.9 and len(m["confusion"]) == 3
    assert (tmp_path / "plots" / "roc.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "confusion.png").stat().st_size > 1000
    assert main(["vibration", "evaluate", "--model", str(model), str(folder)]) == 0
    out = capsys.readouterr().out
    assert "balanced accuracy" in out and "recall per class: grass" in out


def test_cv_grouped_by_run(folder, tmp_path, capsys):
    pred = tmp_path / "heldout.csv"
    assert main(["vibration", "cv", str(folder), "--folds", "3", "--C-grid", "1", "--coef0-grid", "1", "--json",
                 "--predictions", str(pred)]) == 0
    m = json.loads(capsys.readouterr().out)
    with open(pred, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 45 and {r["fold"] for r in rows} == {"0", "1", "2"}
    # a run's windows are all in one fold
    fold_of_source = {}
    for r in rows:
        assert fold_of_source.setdefault(r["source"], r["fold"]) == r["fold"]
    assert [s["threshold"] for s in m["threshold_sweep"]] == [0.75, 0.9, 0.95, 0.975, 0.995]
    assert m["classes"] == ["grass", "rock", "sand"] and m["n"] == 45 and m["n_runs"] == 9
    assert len(m["folds"]) == 3
    runs = [set(f["test_runs"]) for f in m["folds"]]
    assert sum(len(r) for r in runs) == 9 and len(set().union(*runs)) == 9
    # runs are dealt class by class: each fold holds one run of every class
    assert all({r.split("/")[0] for r in fold} == set(CENTRES) for fold in runs)
    # repeated with other fold assignments, the spread reported
    assert [r["seed"] for r in m["repeats"]] == [0, 1, 2]
    s = m["summary"]["accuracy"]
    assert s["min"] <= s["mean"] <= s["max"] and s["std"] >= 0
    assert m["repeats"][0]["accuracy"] == m["accuracy"]
    assert set(m["recall"]) == set(CENTRES)
    assert m["accuracy"] > 0.8


def test_predict_csv(model, folder, tmp_path, capsys):
    out = tmp_path / "pred.csv"
    assert main(["vibration", "predict", "--model", str(model), str(folder), "--out", str(out), "--threshold", "0.999999"]) == 0
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["source", "t_start_s", "t_end_s", "true", "predicted", "confidence", "gated",
                             "p_grass", "p_rock", "p_sand"]
    assert len(rows) == 45
    for r in rows:
        p = [float(r[f"p_{c}"]) for c in CENTRES]
        assert sum(p) == pytest.approx(1.0, abs=1e-6)
        assert float(r["confidence"]) == pytest.approx(max(p))
        # every window gets its most probable class; the gate only decides the supervisor's label
        assert r["predicted"] == list(CENTRES)[int(np.argmax(p))]
        assert r["gated"] == (r["predicted"] if float(r["confidence"]) >= 0.999999 else "unknown")
    assert sum(r["gated"] == "unknown" for r in rows) > 0
    assert np.mean([r["predicted"] == r["true"] for r in rows]) > 0.8
    assert rows[1]["t_start_s"] == "1.000000" and rows[1]["t_end_s"] == "2.000000"
    assert {r["true"] for r in rows} == set(CENTRES)


def test_errors_are_one_line(model, folder, tmp_path, capsys):
    other = tmp_path / "other"
    (other / "gravel").mkdir(parents=True)
    sf.write(other / "gravel" / "g.wav", signal("rock", 3.0, 1), FS, subtype="FLOAT")
    assert main(["vibration", "evaluate", "--model", str(model), str(other)]) == 1
    assert "labels must be among the model's classes ['grass', 'rock', 'sand']; got ['gravel']" in capsys.readouterr().err
    assert main(["vibration", "evaluate", "--model", str(tmp_path / "nope.model"), str(folder)]) == 1
    assert "no such model file" in capsys.readouterr().err
    assert main(["vibration", "train", str(folder), "--out", str(tmp_path / "x"), "--channels", "az"]) == 1
    assert "channel(s) ['az']" in capsys.readouterr().err
    short = tmp_path / "short"
    (short / "a").mkdir(parents=True)
    sf.write(short / "a" / "s.wav", np.zeros(100, np.float32), FS)
    assert main(["vibration", "train", str(short), "--out", str(tmp_path / "y")]) == 1
    assert "shorter than one" in capsys.readouterr().err
    assert main(["vibration", "cv", str(folder), "--folds", "20"]) == 1
    assert "needs at least 20 runs" in capsys.readouterr().err


def _borealtc():
    env = os.environ.get("TORTOISE_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    return base / "borealtc"


@pytest.mark.realdata
def test_borealtc_cv_smoke(capsys):
    """Two-fold run-grouped CV on BorealTC (default 5 s windows every 1 s at 100 Hz, fixed C and
    coef0 to stay fast): far above chance (0.2); measured 0.845 (5-fold nested CV: 0.935)."""
    root = _borealtc()
    if not root.is_dir():
        pytest.skip(f"{root} is absent")
    assert main(["vibration", "cv", str(root), "--folds", "2", "--repeats", "1", "--C-grid", "1", "--coef0-grid", "10",
                 "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["classes"] == ["ASPHALT", "FLOORING", "ICE", "SANDY_LOAM", "SNOW"]
    assert m["n_runs"] >= 40 and m["n"] > 3000
    assert m["accuracy"] > 0.8 and m["macro_roc_auc"] > 0.9


def test_overlapping_label_intervals_and_bad_thresholds_are_refused(tmp_path, capsys):
    import pytest

    from replay.cli import main
    from replay.datasets.vibration import read_labels_csv

    labels = tmp_path / "labels.csv"
    labels.write_text("t_start_s,t_end_s,terrain\n0,10,sand\n5,20,rock\n")
    with pytest.raises(ValueError, match="lines 2 and 3: intervals overlap with different terrains"):
        read_labels_csv(labels)
    labels.write_text("t_start_s,t_end_s,terrain\n10,20,rock\n0,10,sand\n")
    assert read_labels_csv(labels) == [(0.0, 10.0, "sand"), (10.0, 20.0, "rock")]
    with pytest.raises(SystemExit):
        main(["vibration", "evaluate", "--model", "m", "d", "--threshold", "5"])
    assert "expected a number from 0 to 1" in capsys.readouterr().err
