"""``tortoise slip fit`` / ``slip extract``: Table III from a CSV, JSON, plot, bad rows; samples from a log."""

import json

import numpy as np
import pytest

from replay.cli import main
from replay.sim.slip import SLIP_NOISE_SD, slip_mean


def write_csv(path, rows, header="terrain,slope_deg,slip"):
    path.write_text(header + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return path


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory):
    rng = np.random.default_rng(0)
    rows = []
    for name in ("sand", "rock"):
        x = rng.uniform(0, 22, 150)
        s = np.clip(slip_mean(name, x) + rng.normal(0, SLIP_NOISE_SD[name], x.size), -1, 1)
        rows += [(name, float(a), float(b)) for a, b in zip(x, s)]
    return write_csv(tmp_path_factory.mktemp("slip") / "samples.csv", rows)


def test_fit_prints_table_iii_and_json_matches_truth(sim_csv, capsys, tmp_path):
    assert main(["slip", "fit", str(sim_csv), "--mae", "sand=0.75", "--mae", "rock=1.15"]) == 0
    out = capsys.readouterr().out
    assert "terrain" in out and "medium" in out and "sand" in out and "0.75" in out
    plot = tmp_path / "fig13.png"
    assert main(["slip", "fit", str(sim_csv), "--mae", "sand=0.75", "--mae", "rock=1.15", "--json", "--plot", str(plot)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    by = {r["terrain"]: r for r in res["terrains"]}
    assert set(by) == {"sand", "rock"}
    # the sand law is linear below its clip: phi = (s - 0.03) / 0.052, shifted by the MAE
    for key, s in (("low_medium", 0.3), ("medium_high", 0.6)):
        assert by["sand"][key]["slope_deg"] == pytest.approx((s - 0.03) / 0.052 - 0.75, abs=0.5)
        assert by["sand"][key]["common_slip"] == s
    assert by["rock"]["mae_deg"] == 1.15 and by["rock"]["medium_high"]["slip"] < 0.55
    assert by["sand"]["curve"]["n_basis"] >= 1 and len(by["sand"]["curve"]["weights"]) == by["sand"]["curve"]["n_basis"] + 1


def test_fit_is_reproducible(sim_csv, capsys):
    main(["slip", "fit", str(sim_csv), "--json", "--seed", "3"])
    a = capsys.readouterr().out
    main(["slip", "fit", str(sim_csv), "--json", "--seed", "3"])
    assert capsys.readouterr().out == a


@pytest.mark.parametrize("rows, message", [
    ([("sand", "steep", 0.1)], "line 2: field 'slope_deg' must be a number; got 'steep'"),
    ([("sand", 1.0, 0.1), ("sand", 2.0, "nan")], "line 3: field 'slip' must be a finite number"),
    ([("sand", 1.0, 1.5)], "line 2: field 'slip' must be a slip ratio in [-1, 1]; got 1.5"),
    ([("", 1.0, 0.1)], "line 2: field 'terrain' must be a terrain name"),
    ([("sand", 1.0)], "line 2: expected 3 fields"),
])
def test_bad_rows_give_one_line_naming_the_row(tmp_path, capsys, rows, message):
    path = write_csv(tmp_path / "bad.csv", rows)
    assert main(["slip", "fit", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("tortoise: error: ") and message in err and "bad.csv" in err


def test_unknown_terrain_in_mae_and_missing_columns(sim_csv, tmp_path, capsys):
    assert main(["slip", "fit", str(sim_csv), "--mae", "gravel=1.0"]) == 1
    err = capsys.readouterr().err
    assert "--mae gravel=1: terrain 'gravel' is not in" in err and "rock, sand" in err
    path = write_csv(tmp_path / "cols.csv", [("sand", 1.0)], header="terrain,slope_deg")
    assert main(["slip", "fit", str(path)]) == 1
    assert "header must have columns terrain,slope_deg,slip; missing slip" in capsys.readouterr().err


def test_sparse_terrain_is_skipped_with_a_note(sim_csv, tmp_path, capsys):
    rows = [r.split(",") for r in sim_csv.read_text().splitlines()[1:]] + [["grass", "1.0", "0.1"]] * 3
    path = write_csv(tmp_path / "sparse.csv", rows)
    assert main(["slip", "fit", str(path), "--json", "--mae", "0.5"]) == 0
    captured = capsys.readouterr()
    assert "terrain 'grass' has 3 sample(s)" in captured.err
    res = json.loads(captured.out)
    assert res["skipped"] == {"grass": 3} and all(r["mae_deg"] == 0.5 for r in res["terrains"])


# -- on a simulated log ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory):
    from replay.sim import simulate_traverse

    return simulate_traverse(tmp_path_factory.mktemp("sim") / "log", length_m=1.2, terrains=["sand", "rock"],
                             lighting="sun", image_size=(96, 72), frame_period_s=4.0, vibration_fs_hz=22050.0, seed=3)


def test_extract_from_ground_truth_chains_into_fit(tiny_log, tmp_path, capsys):
    from replay.log.reader import TraverseLog

    out = tmp_path / "samples.csv"
    assert main(["slip", "extract", str(tiny_log), "--out", str(out), "--window-s", "2", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["terrain_source"] == "ground truth" and info["n_samples"] >= 10
    lines = out.read_text().splitlines()
    assert lines[0] == "t_start_s,t_end_s,terrain,slope_deg,slip,distance_m" and len(lines) == info["n_samples"] + 1
    # the measured slip follows the simulator's true slip over the same windows
    gt = TraverseLog.open(tiny_log).ground_truth()
    err = []
    for row in lines[1:]:
        t0, t1, terrain, slope, slip, _ = row.split(",")
        m = (gt["t_s"] >= float(t0)) & (gt["t_s"] < float(t1))
        err.append(float(slip) - gt["slip"][m].mean())
        assert abs(float(slope) - gt["slope_deg"][m].mean()) < 1.0
    assert np.mean(np.abs(err)) < 0.15
    main(["slip", "fit", str(out), "--min-samples", "3", "--folds", "3", "--json"])
    assert json.loads(capsys.readouterr().out)["terrains"]
    # an existing output is replaced only by a complete new one; a log without ground truth says what to do
    assert main(["slip", "extract", str(tmp_path / "nolog"), "--out", str(out)]) == 1
    assert "tortoise: error:" in capsys.readouterr().err
    assert out.read_text().splitlines() == lines


def test_slope_reports_mae_per_terrain(tiny_log, tmp_path, capsys):
    rows = tmp_path / "slope.csv"
    assert main(["slip", "slope", str(tiny_log), "--json", "--out", str(rows)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["n_frames"] == res["n_fitted"] >= 3
    assert set(res["mae_deg"]) <= {"sand", "rock"} and all(0 <= v < 5 for v in res["mae_deg"].values())
    assert rows.read_text().splitlines()[0] == "index,t_s,slope_deg,n_inliers,truth_slope_deg,terrain"
    assert main(["slip", "slope", str(tiny_log)]) == 0
    assert "for slip fit: --mae" in capsys.readouterr().out


def test_extract_and_evaluate_with_the_vibration_supervisor(tiny_log, sim_csv, tmp_path, capsys):
    model = tmp_path / "vib.model"
    assert main(["vibration", "train", str(tiny_log), "--C-grid", "1", "--coef0-grid", "1", "--out", str(model)]) == 0
    capsys.readouterr()
    out = tmp_path / "vib_samples.csv"
    assert main(["slip", "extract", str(tiny_log), "--out", str(out), "--window-s", "2", "--vibration-model", str(model),
                 "--threshold", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "terrain from the vibration supervisor" in text
    terrains = {row.split(",")[2] for row in out.read_text().splitlines()[1:]}
    assert terrains and terrains <= {"sand", "rock"}
    # the learning agent, its curves started from prior samples, scored against the slip it then measured
    assert main(["slip", "evaluate", str(tiny_log), "--vibration-model", str(model), "--threshold", "0.5",
                 "--prior", str(sim_csv), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["frames"] >= 3 and set(res["curves"]) == {"sand", "rock"}
    assert res["curves"]["rock"]["curve"]["n_samples"] >= 150  # the prior's samples, plus any measured
    for r in res["risk"].values():
        assert r["scored"] + r["no_prediction"] == r["n_samples"] and np.sum(r["confusion"]) == r["scored"]


def test_simulate_writes_samples_true_thresholds_and_a_learning_curve(tmp_path, capsys):
    out, png = tmp_path / "laws.csv", tmp_path / "lc.png"
    args = ["slip", "simulate", "--out", str(out), "--terrains", "sand", "--n", "60", "--mae", "sand=0.75", "--json"]
    assert main(args + ["--learning-curve", str(png)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["n_rows"] == 60 and png.read_bytes()[:4] == b"\x89PNG"
    sand = res["truth"]["sand"]
    assert sand["low_medium"]["slope_deg"] == pytest.approx((0.3 - 0.03) / 0.052 - 0.75, abs=0.01)
    lc = res["learning_curve"]["sand"]
    assert lc["n"][-1] == 60 and lc["rmse"][-1] < 0.05
    first = out.read_bytes()
    assert main(args) == 0 and out.read_bytes() == first  # same seed, same bytes
    capsys.readouterr()
    assert main(["slip", "simulate", "--out", str(out), "--terrains", "gravel"]) == 1
    assert "terrains must be names from" in capsys.readouterr().err
