"""Fig. 11 library functions: grouped stratified CV, normalised confusion, learning curve, choice by CV."""

import numpy as np
import pytest

from classifiers.superpixel_gbdt import SuperpixelGBDT
from replay.datasets.superpixel import SuperpixelSamples
from replay.evaluation.superpixel import (ConfusionCounter, choose_and_fit, cross_validate, cv_splits, learning_curve,
                                          normalised_confusion)


def _data(n_groups=12, per=30, seed=0):
    rng = np.random.default_rng(seed)
    groups = np.repeat(np.arange(n_groups), per)
    y = rng.integers(0, 3, groups.size)
    X = rng.normal(size=(groups.size, 4))
    X[:, 1] += 4 * y
    return X, y, groups


def _model(**kw):
    return SuperpixelGBDT(classes=["a", "b", "c"], modes=("glcm", "intensity"), max_iter=10, min_samples_leaf=5,
                          random_state=0, **kw)


def test_grouped_folds_keep_each_image_on_one_side_and_are_seeded():
    X, y, groups = _data()
    splits = cv_splits(y, groups, n_splits=6, seed=3)
    assert len(splits) == 6
    for tr, te in splits:
        assert not set(groups[tr]) & set(groups[te])
    assert sorted(np.concatenate([te for _, te in splits]).tolist()) == list(range(y.size))
    again = cv_splits(y, groups, n_splits=6, seed=3)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(splits, again))
    with pytest.raises(ValueError, match="at least n_splits=6 groups"):
        cv_splits(y[:60], groups[:60], n_splits=6)


def test_cross_validate_and_normalised_confusion():
    X, y, groups = _data()
    cv = cross_validate(_model(), X, y, groups=groups, n_splits=4)
    assert cv["grouped"] and len(cv["fold_accuracy"]) == 4 and np.isfinite(cv["proba"]).all()
    assert cv["accuracy"] > 0.8
    np.testing.assert_allclose(cv["confusion_normalised"].sum(axis=1), 1.0)
    c = normalised_confusion([0, 0, 1, 1, 1], [0, 1, 1, 1, 0], 3)
    np.testing.assert_allclose(c[:2], [[0.5, 0.5, 0], [1 / 3, 2 / 3, 0]])
    assert np.isnan(c[2]).all()


def test_learning_curve_has_a_point_per_fraction():
    X, y, groups = _data()
    curve = learning_curve(_model(), X, y, groups=groups, train_fractions=(0.2, 1.0), n_splits=3)
    assert len(curve["n_train"]) == 2 and curve["n_train"][0] < curve["n_train"][1]
    assert all(0 <= v <= 1 for v in curve["cv_mean"] + curve["train_mean"])


def test_confusion_counter_ignores_unlabelled_and_counts_missing_predictions_as_wrong():
    c = ConfusionCounter(2)
    c.add(np.array([0, 1, 1, 255]), np.array([0, 1, -1, 0]))
    assert c.n == 3 and c.accuracy() == pytest.approx(2 / 3) and c.recall() == [1.0, 0.5]
    with pytest.raises(ValueError, match="class count mismatch"):
        c.add([0], [2])


def test_choice_by_cv_picks_from_the_grid_and_records_it():
    X, y, groups = _data()
    calls = []

    def make_samples(m):
        calls.append(m.n_segments)
        return SuperpixelSamples(X, y, groups, [str(g) for g in range(12)])

    fitted, report = choose_and_fit(_model(), make_samples, {"n_segments": [50, 100], "max_iter": [2, 20]}, n_splits=3)
    assert len(report["candidates"]) == 4 and calls.count(50) >= 1 and calls.count(100) >= 1
    best = max(c["cv_accuracy_mean"] for c in report["candidates"])
    chosen = [c for c in report["candidates"] if c["params"] == report["chosen"]][0]
    assert chosen["cv_accuracy_mean"] >= best - 0.001
    assert fitted.max_iter == report["chosen"]["max_iter"] and report["n_images"] == 12


def test_pixel_criterion_weights_superpixels_by_their_pixels():
    X, y, groups = _data()
    sizes = np.where(y == 0, 100, 1)  # class 0 superpixels carry nearly all the pixels
    cv = cross_validate(_model(), X, y, groups=groups, n_splits=3, sizes=sizes)
    assert len(cv["fold_pixel_accuracy"]) == 3
    folds = np.asarray(cv["fold"])
    hit = cv["proba"].argmax(axis=1) == y
    for f, value in enumerate(cv["fold_pixel_accuracy"]):
        assert value == pytest.approx(np.average(hit[folds == f], weights=sizes[folds == f]))

    def make_samples(m):
        return SuperpixelSamples(X, y, groups, [str(g) for g in range(12)], sizes)

    _, report = choose_and_fit(_model(), make_samples, {"max_iter": [2, 20]}, n_splits=3, criterion="pixel")
    assert report["criterion"] == "pixel" and all("cv_pixel_accuracy_mean" in c for c in report["candidates"])
    best = max(c["cv_pixel_accuracy_mean"] for c in report["candidates"])
    assert [c for c in report["candidates"] if c["params"] == report["chosen"]][0]["cv_pixel_accuracy_mean"] >= best - 0.001
    with pytest.raises(ValueError, match="criterion must be one of"):
        choose_and_fit(_model(), make_samples, {"max_iter": [2, 20]}, criterion="f1")
