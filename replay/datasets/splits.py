"""Splits of labelled data that keep what belongs together on one side.

- :func:`stratified_run_folds`: K folds of whole runs (vibration windows), dealt class by class
  so that every fold's training side holds runs of every class with at least two runs;
- :func:`split_items`: a seeded split of image files (visual classifier), random or by name
  (contiguous stretches of sorted stems, e.g. of acquisition times), as K disjoint folds;
- :func:`parse_frames`: the ``--frames`` selection of a traverse log's frames.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["stratified_run_folds", "split_items", "parse_frames"]


def stratified_run_folds(groups, y, n_folds: int, seed: int = 0) -> list[np.ndarray]:
    """Test-index arrays of ``n_folds`` folds; each run (group) wholly in one fold.

    Each run has one class (its majority label). Per class, in a seeded random order, largest
    run first, every run goes to the fold that holds the fewest windows of that class so far
    (ties: the fold with the fewest windows overall, then the lowest index). So a class with
    at least ``n_folds`` runs appears in every fold's test side, a class with fewer is spread
    over as many folds as it has runs (and always stays in some training side when it has two
    runs or more), and the folds have similar sizes. ``y`` empty-string labels count as no class.
    """
    groups = np.asarray(groups)
    y = np.asarray(y)
    if groups.shape != y.shape:
        raise ValueError(f"groups and y must have the same shape; got {groups.shape} and {y.shape}")
    uniq, inverse, counts = np.unique(groups, return_inverse=True, return_counts=True)
    if uniq.size < n_folds:
        raise ValueError(f"need at least {n_folds} distinct runs for {n_folds} folds; got {uniq.size}")
    if n_folds < 2:
        raise ValueError(f"n_folds must be >= 2; got {n_folds}")
    label_of = np.empty(uniq.size, dtype=object)
    for g in range(uniq.size):
        labs, n = np.unique(y[inverse == g], return_counts=True)
        label_of[g] = str(labs[np.argmax(n)])
    rng = np.random.default_rng(seed)
    fold_of_group = np.empty(uniq.size, dtype=np.int64)
    total = np.zeros(n_folds, dtype=np.int64)
    for c in sorted(set(label_of.tolist())):
        members = np.flatnonzero(label_of == c)
        members = members[rng.permutation(members.size)]
        members = members[np.argsort(-counts[members], kind="stable")]
        per_class = np.zeros(n_folds, dtype=np.int64)
        for g in members:
            f = int(np.lexsort((np.arange(n_folds), total, per_class))[0])
            fold_of_group[g] = f
            per_class[f] += counts[g]
            total[f] += counts[g]
    fold_of_sample = fold_of_group[inverse]
    return [np.flatnonzero(fold_of_sample == f) for f in range(n_folds)]


def split_items(items, split: str, fraction: float, seed: int, option: str = "--split-fraction", fold: int = 0,
                order: str = "random"):
    """A seeded split by image: a permutation of the stems (sorted), or with ``order="name"`` the
    sorted stems themselves; with n_test = round(fraction * n), fold F's test side is positions
    F*n_test .. (F+1)*n_test-1 of that order (fold 0: the first). ``split`` is "all", "train"
    or "test"."""
    if split == "all":
        return items
    if not 0 < fraction < 1:
        raise ValueError(f"{option} must be in (0, 1); got {fraction}")
    if order not in ("random", "name"):
        raise ValueError(f"--split-order must be 'random' or 'name'; got {order!r}")
    order = np.random.default_rng(seed).permutation(len(items)) if order == "random" else np.arange(len(items))
    n_test = int(round(fraction * len(items)))
    if fold < 0 or (fold + 1) * n_test > len(items):
        raise ValueError(f"--split-fold {fold}: with {option} {fraction} of {len(items)} images there are folds "
                         f"0..{max(len(items) // max(n_test, 1) - 1, 0)}")
    test = set(order[fold * n_test:(fold + 1) * n_test].tolist())
    return [it for i, it in enumerate(items) if (i in test) == (split == "test")]


_FRAME_RANGE = re.compile(r"^(\d+)(?:-(\d+)(?::(\d+))?)?$")


def parse_frames(text, available):
    """Frame indices from 'all' (or None) or a list like 0,4,10-20,30-90:5 (ranges inclusive,
    optional step); every index must be in ``available``."""
    if text is None or text == "all":
        return list(available)
    chosen = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        m = _FRAME_RANGE.match(part)
        if m is None or (m.group(3) is not None and int(m.group(3)) < 1):
            raise ValueError(f"--frames: {part!r} is not an index, a range A-B or a range with a step A-B:S")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if b < a:
            raise ValueError(f"--frames: range {part!r} ends before it starts")
        chosen.extend(range(a, b + 1, int(m.group(3) or 1)))
    chosen = list(dict.fromkeys(chosen))
    missing = sorted(set(chosen) - set(available))
    if missing:
        raise ValueError(f"--frames: frame(s) {missing[:5]} are not labelled frames of the log")
    return chosen
