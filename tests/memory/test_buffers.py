"""TrainingBuffer: the paper's 400 samples per class and mode, oldest forgotten first."""

from __future__ import annotations

import numpy as np
import pytest

from memory.buffers import TrainingBuffer


def test_cap_forgets_the_oldest_per_class_and_mode():
    buf = TrainingBuffer(3, ("colour", "geometry"), max_per_class=5)
    buf.learn_many("colour", np.arange(8 * 4, dtype=float).reshape(8, 4), y=1)
    buf.learn_one("colour", [9, 9, 9, 9], y=2)
    buf.learn_many("geometry", np.ones((2, 4)), y=0)
    c = buf.counts()
    assert c["colour"].tolist() == [0, 5, 1] and c["geometry"].tolist() == [2, 0, 0]
    assert buf.n_seen_["colour"].tolist() == [0, 8, 1]
    X, y = buf.samples()["colour"]
    # class by class, oldest first: rows 3..7 of class 1 survive, then class 2's row
    assert y.tolist() == [1] * 5 + [2]
    np.testing.assert_array_equal(X[:5, 0], [12, 16, 20, 24, 28])
    assert "geometry" not in buf.samples()  # one class only: nothing to train on


def test_rows_are_copied_and_non_finite_rows_skipped():
    buf = TrainingBuffer(2, ("geometry",), max_per_class=10)
    X = np.array([[1.0, 2, 3, 4], [np.nan, 0, 0, 0]])
    buf.learn_many("geometry", X, 0)
    X[0, 0] = 100.0
    buf.learn_many("geometry", np.zeros((3, 4)), 1)
    Xs, ys = buf.samples()["geometry"]
    assert Xs[0, 0] == 1.0 and ys.tolist() == [0, 1, 1, 1]
    assert buf.samples(min_per_class=2) == {}  # class 0 has one row


def test_errors_name_the_problem():
    buf = TrainingBuffer(2, ("colour",))
    with pytest.raises(ValueError, match="mode 'texture'"):
        buf.learn_one("texture", [1, 2], 0)
    with pytest.raises(ValueError, match="class index 0..1"):
        buf.learn_one("colour", [1, 2, 3, 4], 2)
    buf.learn_one("colour", [1, 2, 3, 4], 0)
    with pytest.raises(ValueError, match="4 features"):
        buf.learn_one("colour", [1, 2, 3], 0)
    with pytest.raises(ValueError, match="max_per_class"):
        TrainingBuffer(2, ("colour",), max_per_class=0)


def test_state_round_trip_continues_identically():
    rng = np.random.default_rng(0)
    a = TrainingBuffer(3, ("colour", "texture"), max_per_class=7)
    for _ in range(5):
        a.learn_many("colour", rng.normal(size=(3, 4)), int(rng.integers(3)))
    b = TrainingBuffer.from_state(a.get_state())
    for buf in (a, b):
        buf.learn_many("colour", np.full((4, 4), 0.5), 2)
        buf.learn_one("texture", np.arange(9.0), 1)
    for mode in ("colour",):
        np.testing.assert_array_equal(a.samples()[mode][0], b.samples()[mode][0])
    assert {m: v.tolist() for m, v in a.counts().items()} == {m: v.tolist() for m, v in b.counts().items()}
