"""Shared metrics: agree with scikit-learn, handle unknowns and absent classes, refuse bad input."""

import numpy as np
import pytest
from sklearn.metrics import balanced_accuracy_score, confusion_matrix, roc_auc_score

from replay.evaluation.metrics import classification_metrics, roc_curves, save_confusion_png, save_roc_png

CLASSES = ["sand", "rock", "grass"]


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, 300)
    p = rng.dirichlet([1, 1, 1], 300)
    p[np.arange(300), y] += 0.6
    return y, p / p.sum(axis=1, keepdims=True)


def test_metrics_match_scikit_learn(data):
    y, p = data
    m = classification_metrics(y, p, CLASSES)
    pred = p.argmax(axis=1)
    assert m["accuracy"] == pytest.approx(np.mean(pred == y))
    assert m["balanced_accuracy"] == pytest.approx(balanced_accuracy_score(y, pred))
    assert m["confusion"] == confusion_matrix(y, pred).tolist()
    for i, name in enumerate(CLASSES):
        assert m["roc_auc"][name] == pytest.approx(roc_auc_score(y == i, p[:, i]))
    assert m["coverage"] == 1.0 and m["n"] == 300


def test_unknown_predictions_count_as_wrong_and_are_reported(data):
    y, p = data
    pred = p.argmax(axis=1)
    pred[:50] = -1
    m = classification_metrics(y, p, CLASSES, predicted_idx=pred)
    assert m["accuracy"] == pytest.approx(np.mean(pred == y))
    assert sum(m["unknown_per_class"]) == 50 and m["coverage"] == pytest.approx(250 / 300)
    assert np.sum(m["confusion"]) == 250


def test_absent_class_has_no_auc(data):
    y, p = data
    keep = y != 2
    m = classification_metrics(y[keep], p[keep], CLASSES)
    assert m["roc_auc"]["grass"] is None and m["roc_auc"]["sand"] is not None
    assert set(roc_curves(y[keep], p[keep], CLASSES)) == {"sand", "rock"}


@pytest.mark.parametrize(
    "y, p, message",
    [
        (np.array([0, 1]), np.ones((2, 2)) / 2, r"proba must be \(n, 3\)"),
        (np.array([0, 1, 2]), np.ones((2, 3)) / 3, "one class index per row"),
        (np.array([], dtype=int), np.ones((0, 3)), "no labelled samples"),
        (np.array([0, 5]), np.ones((2, 3)) / 3, "class indices 0..2"),
        (np.array([0, 1]), np.array([[np.nan, 0.5, 0.5], [0.2, 0.4, 0.4]]), "NaN"),
    ],
)
def test_bad_input(y, p, message):
    with pytest.raises(ValueError, match=message):
        classification_metrics(y, p, CLASSES)


def test_plots_are_written_and_reproducible(data, tmp_path):
    y, p = data
    save_roc_png(y, p, CLASSES, tmp_path / "a.png")
    save_roc_png(y, p, CLASSES, tmp_path / "b.png")
    save_confusion_png(classification_metrics(y, p, CLASSES)["confusion"], CLASSES, tmp_path / "c.png")
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert (tmp_path / "c.png").stat().st_size > 1000
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.png", "b.png", "c.png"]
