import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from replay.cli import main
from replay.reports.evaluate_runs import test_frames as pick_test_frames
from replay.runs.folder import RunFolder
from tests.replay.runs.inputs import THRESHOLD, agent_inputs


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    inputs = agent_inputs(tmp_path_factory)
    root = tmp_path_factory.mktemp("report-runs")
    log = str(inputs["replay"])
    out = {}
    for thr in (THRESHOLD, 0.6):
        out[f"ss_{thr}"] = root / f"ss_{thr}"
        assert main(["replay", log, "--vibration-model", str(inputs["vib"]), "--threshold", str(thr),
                     "--images", "--out", str(out[f"ss_{thr}"])]) == 0
    assert main(["visual", "train", "--log", log, "--frames", "0-3", "--out", str(root / "manual.model")]) == 0
    out["manual"] = root / "manual"
    assert main(["replay", log, "--visual-model", str(root / "manual.model"), "--no-learning",
                 "--out", str(out["manual"])]) == 0
    return out


def test_test_frames_are_evenly_spaced_after_the_skipped_start(runs):
    run = RunFolder(runs[f"ss_{THRESHOLD}"])
    labelled = [int(r["frame"]) for r in run.frames() if int(r["has_labels"])]
    frames = pick_test_frames(run, n_frames=8, skip_fraction=0.3)
    start = labelled[int(round(0.3 * len(labelled)))]
    assert frames[0] == start and frames == sorted(frames)
    assert len(frames) == min(8, len(labelled) - labelled.index(start))


@pytest.fixture(scope="module")
def report(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "report"
    args = ["report", str(runs[f"ss_{THRESHOLD}"]), str(runs["ss_0.6"]), str(runs["manual"]), "--out", str(out),
            "--test-frames", "8", "--belief-frames", "2"]
    assert main(args) == 0
    return out, args


def test_report_writes_page_metrics_and_table(report):
    out, args = report
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["table1"]) == {"self-supervised", "hand-trained (manual)"}
    # the table's self-supervised column is the run nearest the nominal threshold, the sweep has both
    ds = next(iter(metrics["datasets"]))
    assert metrics["datasets"][ds]["columns"]["self-supervised"]["threshold"] == THRESHOLD
    assert sorted(float(t) for t in metrics["threshold_sweep"][ds]) == [0.6, THRESHOLD]
    # Table I numbers are those of the per-data-set end points
    rows = metrics["table1"]["hand-trained (manual)"]["rows"]
    tp = [r["tp_pct"] for r in rows]
    assert metrics["table1"]["hand-trained (manual)"]["tp_pct"]["mean"] == pytest.approx(np.mean(tp))
    md = (out / "table1.md").read_text()
    assert "| Mean % true pos. [95 % conf. int.] |" in md
    page = (out / "index.html").read_text()
    srcs = re.findall(r"<img src='([^']+)'", page)
    assert srcs and all((out / s).is_file() for s in srcs)
    assert any("belief_" in s for s in srcs) and any("map_" in s for s in srcs) and any("sweep_" in s for s in srcs)
    assert "http://" not in page and "https://" not in page and "<script" not in page
    # refuses to overwrite, then replaces with --overwrite; same inputs, same metrics bytes
    assert main(args) == 1
    first = (out / "metrics.json").read_bytes()
    assert main(args + ["--overwrite"]) == 0
    assert (out / "metrics.json").read_bytes() == first
    assert not list(out.parent.glob(".report*"))


def test_report_bad_input_is_one_line(runs, tmp_path, capsys):
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a run folder" in err[0]
    assert main(["report", str(runs["manual"]), "--out", str(tmp_path / "r"), "--test-frames", "3"]) == 1
    assert "8..25" in capsys.readouterr().err
    assert main(["report", str(runs["manual"]), "--out", str(tmp_path / "r"), "--belief-frames", "-1"]) == 1
    assert "--belief-frames must be >= 0" in capsys.readouterr().err
    assert main(["report", str(runs["manual"]), "--out", str(tmp_path / "r"), "--skip-fraction", "1"]) == 1
    assert "--skip-fraction must be in [0, 1); got 1.0" in capsys.readouterr().err
    # two logs of one name (day1_a of two series): refused, not pooled as one data set
    other = tmp_path / "other_manual"
    shutil.copytree(runs["manual"], other)
    settings = json.loads((other / "settings.json").read_text())
    (other / "settings.json").write_text(json.dumps({**settings, "log_fingerprint": "0" * 16}))
    assert main(["report", str(runs[f"ss_{THRESHOLD}"]), str(other), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "replayed another log than" in err[0] and "report them separately" in err[0]
    shutil.rmtree(other)
    # --overwrite replaces an earlier report only: a folder of other work is refused and kept
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    assert main(["report", str(runs["manual"]), "--out", str(work), "--test-frames", "8", "--overwrite"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a report folder" in err[0] and "notes.txt" in err[0]
    assert (work / "notes.txt").read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["work"]


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


_CHECK = ("<script>window.addEventListener('load',function(){var b=[];for(const i of document.images)"
          "{if(!(i.complete&&i.naturalWidth>0))b.push(i.getAttribute('src'));}var d=document.createElement('div');"
          "d.id='tortoise-check';d.textContent=JSON.stringify({images:document.images.length,broken:b});"
          "document.body.appendChild(d);});</script>")


@pytest.mark.slow
def test_report_page_loads_in_a_real_browser(report, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    out = report[0]
    page = (out / "index.html").read_text()
    checked = out / "checked.html"  # the page plus a probe that lists images that failed to load
    checked.write_text(page.replace("</body>", _CHECK + "</body>"))
    profile = tmp_path / "profile"
    proc = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000",
         "--dump-dom", checked.resolve().as_uri()],
        capture_output=True, text=True, timeout=120, env={**os.environ, "HOME": str(tmp_path)})
    found = re.search(r"<div id=\"tortoise-check\">(.*?)</div>", proc.stdout)
    assert found, f"the page did not finish loading: {proc.stderr[-2000:]}"
    result = json.loads(found.group(1).replace("&quot;", '"'))
    assert result["images"] > 5 and result["broken"] == []
    console = [line for line in proc.stderr.splitlines() if ":CONSOLE" in line]
    assert console == []


def test_report_subset_tables_and_unknown_data_set(runs, tmp_path, capsys):
    ds = RunFolder(runs["manual"]).settings["log"].rstrip("/").split("/")[-1]
    out = tmp_path / "r"
    assert main(["report", str(runs[f"ss_{THRESHOLD}"]), str(runs["manual"]), "--out", str(out), "--test-frames", "8",
                 "--belief-frames", "0", "--subset", f"only this one={ds}"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    sub = metrics["table1_subsets"]["only this one"]
    assert sub["datasets"] == [ds]
    # a group holding every data set gives the whole table
    assert sub["table"] == metrics["table1"]
    assert "## only this one" in (out / "table1.md").read_text()
    assert "Table I: only this one" in (out / "index.html").read_text()
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert main(["report", str(runs["manual"]), "--out", str(bad), "--test-frames", "8",
                 "--subset", "light=nope"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "subset 'light'" in err[0] and "nope" in err[0] and ds in err[0]
    assert not bad.exists()
    assert main(["report", str(runs["manual"]), "--out", str(bad), "--subset", "nonsense"]) == 1
    assert "expected NAME=DATASET,DATASET" in capsys.readouterr().err
