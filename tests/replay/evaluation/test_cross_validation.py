import numpy as np
import pytest

from classifiers.vibration import VibrationClassifier
from replay.datasets.vibration import WindowTable
from replay.evaluation.cross_validation import repeated_cross_validate, run_bootstrap_interval
from replay.evaluation.gated import gated_metrics


def _table(seed=0):
    """3 classes x 4 runs of 12 windows; each run has its own offset (run-to-run variance)."""
    rng = np.random.default_rng(seed)
    clf = VibrationClassifier(fs_hz=100.0, channels=("az",), window_s=1.0, nperseg=32, band_hz=(0, 50))
    d = clf.frequencies_hz().size
    X, y, g = [], [], []
    for c, name in enumerate(("a", "b", "c")):
        for r in range(4):
            centre = np.zeros(d)
            centre[c] = 3.0
            X.append(centre + rng.normal(0, 1.0, d) + rng.normal(0, 0.7, d)[None, :] + rng.normal(0, 1, (12, d)))
            y += [name] * 12
            g += [f"{name}/{r}"] * 12
    X = np.vstack(X)
    n = X.shape[0]
    t = np.arange(n, dtype=float)
    return clf, WindowTable(X, np.array(y, dtype=object), np.array(g, dtype=object), np.array(g, dtype=object), t, t + 1)


def test_repeated_cv_reports_spread_and_holds_runs_out():
    clf, table = _table()
    clf.set_params(C_grid=(1.0,), coef0_grid=(1.0,))
    res = repeated_cross_validate(clf, table, n_folds=4, seeds=(0, 1))
    s = res["summary"]
    assert s["n_runs"] == 12 and s["n_windows"] == 144 and s["seeds"] == [0, 1]
    accs = [r["metrics"]["accuracy"] for r in res["repeats"]]
    assert s["accuracy"]["mean"] == pytest.approx(np.mean(accs))
    assert s["accuracy"]["std"] == pytest.approx(np.std(accs, ddof=1))
    assert 0.6 < s["accuracy"]["mean"] <= 1.0
    lo, hi = s["run_bootstrap_90"]
    assert lo <= accs[0] + 1e-9 and accs[0] - 1e-9 <= hi
    for f in res["first"]["folds"]:  # every fold tests one run of each class
        assert sorted(r.split("/")[0] for r in f["test_runs"]) == ["a", "b", "c"]
    assert set(s["recall"]) == {"a", "b", "c"} and set(s["per_run_accuracy"]) == set(table.groups.tolist())


def test_run_bootstrap_resamples_runs_not_windows():
    groups = np.array(["r1"] * 90 + ["r2"] * 10)
    right = np.r_[np.ones(90, bool), np.zeros(10, bool)]
    lo, hi = run_bootstrap_interval(groups, right, n_boot=500, seed=1)
    # two runs: pooled share is 1 (r1 twice), 0 (r2 twice) or 0.9: the interval spans them
    assert lo == pytest.approx(0.0) and hi == pytest.approx(1.0)
    assert run_bootstrap_interval(groups, right, seed=1) == run_bootstrap_interval(groups, right, seed=1)


def test_gated_metrics_separate_decisions_from_the_gate():
    classes = np.array(["a", "b"])
    proba = np.array([[0.99, 0.01], [0.6, 0.4], [0.3, 0.7], [0.2, 0.8]])
    y = np.array(["a", "a", "a", "b"])
    m = gated_metrics(classes, y, proba, threshold=0.75)
    assert m["accuracy"] == pytest.approx(0.75) and m["recall"] == {"a": pytest.approx(2 / 3), "b": 1.0}
    g = m["gated"]
    assert g["coverage"] == pytest.approx(0.5) and g["share_right"] == pytest.approx(0.5)
    assert g["recall"] == {"a": pytest.approx(1 / 3), "b": 1.0}  # 'unknown' counts as missed
