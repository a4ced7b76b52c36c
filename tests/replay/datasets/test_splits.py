import numpy as np
import pytest

from replay.datasets.splits import parse_frames, split_items, stratified_run_folds


def _runs(sizes_per_class):
    groups, y = [], []
    for c, sizes in sizes_per_class.items():
        for r, n in enumerate(sizes):
            groups += [f"{c}/{r}"] * n
            y += [c] * n
    return np.array(groups), np.array(y)


def test_stratified_run_folds_keep_runs_whole_and_spread_every_class():
    groups, y = _runs({"a": [50, 10, 10, 30, 5], "b": [40, 40, 3], "c": [7, 7, 7, 7, 7, 7, 90]})
    folds = stratified_run_folds(groups, y, 3, seed=4)
    assert sorted(np.concatenate(folds).tolist()) == list(range(y.size))
    fold_of = {}
    for f, idx in enumerate(folds):
        for g in set(groups[idx].tolist()):
            assert fold_of.setdefault(g, f) == f  # a run never straddles folds
        assert set(y[idx].tolist()) == {"a", "b", "c"}  # >= 3 runs per class: every class in every fold
    # same seed, same folds; another seed, another assignment
    again = stratified_run_folds(groups, y, 3, seed=4)
    assert all(np.array_equal(a, b) for a, b in zip(folds, again))
    other = [stratified_run_folds(groups, y, 3, seed=s) for s in range(5)]
    assert len({tuple(map(tuple, f)) for f in other}) > 1


def test_a_class_with_two_runs_stays_in_a_training_side():
    groups, y = _runs({"a": [5, 5, 5, 5], "rare": [3, 4]})
    for seed in range(5):
        folds = stratified_run_folds(groups, y, 4, seed=seed)
        holding = [f for f in folds if "rare" in set(y[f].tolist())]
        assert len(holding) == 2  # the two rare runs in different folds


def test_stratified_run_folds_refuse_too_few_runs():
    groups, y = _runs({"a": [5], "b": [5]})
    with pytest.raises(ValueError, match="need at least 3 distinct runs"):
        stratified_run_folds(groups, y, 3)


def test_split_items_folds_are_disjoint_and_cover():
    items = list(range(20))
    tests = [split_items(items, "test", 0.25, 0, fold=f) for f in range(4)]
    assert sorted(sum(tests, [])) == items
    assert set(split_items(items, "train", 0.25, 0, fold=1)) == set(items) - set(tests[1])
    assert split_items(items, "test", 0.25, 0, order="name") == items[:5]
    with pytest.raises(ValueError, match="--split-fold 4"):
        split_items(items, "test", 0.25, 0, fold=4)


def test_parse_frames():
    available = list(range(100))
    assert parse_frames("0,4,10-13,20-30:5,4", available) == [0, 4, 10, 11, 12, 13, 20, 25, 30]
    assert parse_frames(None, available) == available
    with pytest.raises(ValueError, match="ends before it starts"):
        parse_frames("5-2", available)
