from types import SimpleNamespace

import numpy as np
import pytest

from replay.evaluation.visual_images import ImageScores, balanced_pixel_accuracy, choose_class_offsets


def _image():
    """4 x 4 pixels, four 2 x 2 tiles; labels: tile 0 class 0, tile 1 class 1, tile 2 half 0 /
    half unlabelled, tile 3 class 2 but never predicted (NaN)."""
    patch_index = np.array([[0, 0, 1, 1], [0, 0, 1, 1], [2, 2, 3, 3], [2, 2, 3, 3]])
    labels = np.array([[0, 0, 1, 1], [0, 0, 1, 1], [0, 255, 2, 2], [0, 255, 2, 2]], dtype=np.uint8)
    proba = np.array([[0.8, 0.1, 0.1], [0.6, 0.3, 0.1], [0.7, 0.2, 0.1], [np.nan] * 3])
    ps = SimpleNamespace(labels=labels, patch_index=patch_index, n_patches=4, patch_label=np.array([0, 1, 0, 2]))
    return ps, proba


def test_pixel_figures_count_labelled_pixels_and_missing_predictions():
    ps, proba = _image()
    scores = ImageScores(["a", "b", "c"])
    scores.add(ps, proba)
    r = scores.result()
    assert r["n_labelled_pixels"] == 14
    assert r["pixel_coverage"] == pytest.approx(10 / 14)  # tile 3's 4 pixels have no prediction
    assert r["pixel_accuracy"] == pytest.approx(6 / 10)  # tiles 0 and 2 right, tile 1 wrong
    assert r["pixel_recall"] == {"a": 1.0, "b": 0.0, "c": 0.0}
    assert r["pixel_balanced_accuracy"] == pytest.approx(1 / 3)
    assert r["n_patches"] == 3 and r["patch_accuracy"] == pytest.approx(2 / 3)


def test_class_offsets_raise_balanced_accuracy_and_default_to_zero():
    rng = np.random.default_rng(0)
    # a rare class 2 whose probability is always low but ranks its own patches first
    n = 400
    y = np.r_[np.zeros(250, int), np.ones(140, int), np.full(10, 2)]
    logp = np.log(np.full((n, 3), 0.05))
    logp[np.arange(n), y] = np.log(0.6)
    logp[y == 2, 0] = np.log(0.7)  # rare patches look like class 0 to the argmax ...
    logp[y == 2, 2] = np.log(0.25)  # ... but hold more of class 2 than the others do
    counts = np.zeros((n, 3), int)
    counts[np.arange(n), y] = rng.integers(5, 20, n)
    plain = balanced_pixel_accuracy(logp, counts, np.zeros(3))
    offsets = choose_class_offsets(logp, counts)
    assert offsets[0] == 0.0
    assert balanced_pixel_accuracy(logp, counts, offsets) > plain + 0.3
    # already balanced: no change
    even = np.log(np.full((3, 3), 0.1))
    even[np.arange(3), np.arange(3)] = np.log(0.8)
    assert np.array_equal(choose_class_offsets(even, np.eye(3, dtype=int) * 4), np.zeros(3))
    with pytest.raises(ValueError, match="no validation patches"):
        choose_class_offsets(np.zeros((0, 3)), np.zeros((0, 3)))
