"""`tortoise demo` (the study) end to end on a tiny series: complete, reproducible, and the same on Dask."""

import json
import re
import shutil

import pytest

from replay.cli import main
from replay.study.parallel import Runner
from replay.study.series import StudySettings, run_study

# three data sets over three days, very short paths, small images; the nominal threshold only
TINY = StudySettings(seed=3, length_scale=0.05, image_size=(96, 72), thresholds=(0.95,), manual_frames=3,
                     n_test_frames=8, datasets=("day1_a", "day2_a", "day3_a"))


@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "local"
    with Runner(workers=1, progress=False) as r:
        metrics = run_study(out, TINY, r, progress=False)
    return out, metrics


@pytest.mark.slow
def test_study_writes_a_complete_report(local_study):
    out, metrics = local_study
    assert set(metrics["datasets"]) == {"day1_a", "day2_a", "day3_a"}
    cols = set(metrics["table1"])
    assert {"self-supervised", "self-supervised, online", "hand-trained, same traverse"} <= cols
    # the first data set has no previous one: no prior-data-set column there
    assert "hand-trained, prior data set" not in metrics["datasets"]["day1_a"]["columns"]
    assert "hand-trained, prior data set" in metrics["datasets"]["day2_a"]["columns"]
    # every column is scored on the same test frames, none of them a hand-training frame
    study = json.loads((out / "study.json").read_text())
    for name, frames in study["test_frames"].items():
        assert metrics["datasets"][name]["test_frames"] == frames
    same = [t for t in study["training"] if t["model"].endswith("hand_day2_a.model")]
    assert len(same) == 1 and set(same[0]["frames"]).isdisjoint(study["test_frames"]["day2_a"])
    # the fixed classifiers' runs record the frames they replayed
    replayed = json.loads((out / "runs" / "day2_a" / "hand_same" / "settings.json").read_text())
    assert replayed["frames"] == study["test_frames"]["day2_a"] and replayed["learning"] is False
    # the superpixel GBDT beside them: trained on the same frames, scored on the same patches
    assert {"superpixel GBDT, same traverse", "superpixel GBDT, prior data set"} <= cols
    sp = [t for t in study["training"] if t["model"].endswith("superpixel_day2_a.npz")]
    assert len(sp) == 1 and sp[0]["frames"] == same[0]["frames"]
    day2 = metrics["datasets"]["day2_a"]["columns"]
    assert (day2["superpixel GBDT, same traverse"]["modes"]["fused"]["patches"]
            == day2["hand-trained, same traverse"]["modes"]["fused"]["patches"] > 0)
    assert "superpixel GBDT, prior data set" not in metrics["datasets"]["day1_a"]["columns"]
    page = (out / "report" / "index.html").read_text()
    srcs = re.findall(r"<img src='([^']+)'", page)
    assert srcs and all((out / "report" / s).is_file() for s in srcs)
    assert (out / "report" / "table1.md").read_text().startswith("# Table I")
    # the first data set of each later day met other light than its previous data set's: a Table I of its own
    from replay.study.series import OTHER_DAY

    sub = metrics["table1_subsets"][OTHER_DAY]
    assert sub["datasets"] == ["day2_a", "day3_a"]
    rows = sub["table"]["hand-trained, prior data set"]["rows"]
    assert rows and {r["dataset"] for r in rows} <= {"day2_a", "day3_a"}


@pytest.mark.slow
def test_dask_local_cluster_gives_byte_identical_metrics(local_study, tmp_path):
    out, _ = local_study
    other = tmp_path / "dask"
    shutil.copytree(out / "logs", other / "logs")  # the same simulated series: it is reused, not re-simulated
    with Runner(workers=2, progress=False) as r:
        run_study(other, TINY, r, progress=False, figures=False)
    assert (other / "report" / "metrics.json").read_bytes() == (out / "report" / "metrics.json").read_bytes()


def test_demo_rejects_bad_settings(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--manual-fraction", "1.5"]) == 1
    assert "manual_fraction must be between 0 and 1" in capsys.readouterr().err
    assert main(["demo", "--out", str(tmp_path), "--thresholds", "0.8,0.9"]) == 1
    assert "must include the nominal 0.95" in capsys.readouterr().err
    assert main(["demo", "--out", str(tmp_path), "--workers", "0"]) == 1
    assert "workers must be an integer >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse's usage error, with our message
        main(["demo", "--out", str(tmp_path), "--thresholds", "0.95,abc"])
    assert "--thresholds: must be comma-separated numbers; got '0.95,abc'" in capsys.readouterr().err
