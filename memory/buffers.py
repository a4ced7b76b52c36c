"""Capped training sets: per class and per sensing mode, the newest samples, oldest forgotten.

Section II.D of the self-supervised paper: "to ensure that training time for the visual
classifier is less than the stereo frame rate, each terrain is limited to a maximum of 400 data
points -- old data is forgotten if new data arrives that would exceed that maximum". A
:class:`TrainingBuffer` is exactly that: one ``collections.deque(maxlen=max_per_class)`` of
feature rows per (mode, class), fed with river-style ``learn_one`` / ``learn_many`` and read
back as the ``{mode: (X, y)}`` dict :meth:`classifiers.visual.VisualClassifier.fit` takes::

    buf = TrainingBuffer(n_classes=3, modes=("colour", "geometry"), max_per_class=400)
    buf.learn_many("colour", X_colour, y=1)      # rows of one patch, all of class 1
    buf.learn_one("geometry", x_geometry, y=1)
    buf.counts()                                  # {"colour": array([0, 37, 0]), "geometry": ...}
    model.fit(buf.samples())

Rows are copied in (a caller's array is never kept), stored as float64, and come out class by
class, oldest first, so the same additions give the same training set bit for bit.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["TrainingBuffer"]


class TrainingBuffer:
    """Per (mode, class) a bounded first-in-first-out set of feature rows.

    Parameters
    ----------
    n_classes : int
        Number of classes; labels are class indices 0..n_classes-1.
    modes : sequence of str
        Sensing modes kept (e.g. ``("colour", "texture", "geometry")``).
    max_per_class : int
        At most this many rows per class and mode (paper: 400); the oldest go first.
    """

    def __init__(self, n_classes: int, modes, max_per_class: int = 400):
        if int(n_classes) != n_classes or n_classes < 1:
            raise ValueError(f"n_classes must be a positive integer; got {n_classes!r}")
        if int(max_per_class) != max_per_class or max_per_class < 1:
            raise ValueError(f"max_per_class must be a positive integer; got {max_per_class!r}")
        modes = tuple(modes)
        if not modes or len(set(modes)) != len(modes):
            raise ValueError(f"modes must be distinct mode names; got {modes!r}")
        self.n_classes = int(n_classes)
        self.modes = modes
        self.max_per_class = int(max_per_class)
        self._rows = {m: [deque(maxlen=self.max_per_class) for _ in range(self.n_classes)] for m in modes}
        self._dims: dict[str, int] = {}
        self.n_seen_ = {m: np.zeros(self.n_classes, dtype=np.int64) for m in modes}  # ever added

    # -- adding ------------------------------------------------------------------------------

    def _check(self, mode: str, X: np.ndarray, y: int) -> None:
        if mode not in self._rows:
            raise ValueError(f"mode {mode!r} is not one of this buffer's modes {self.modes}")
        if int(y) != y or not 0 <= y < self.n_classes:
            raise ValueError(f"y must be a class index 0..{self.n_classes - 1}; got {y!r}")
        if X.ndim != 2:
            raise ValueError(f"{mode} rows must be (n, d); got shape {X.shape}")
        d = self._dims.setdefault(mode, X.shape[1])
        if X.shape[1] != d:
            raise ValueError(f"{mode} rows must have {d} features (as the first ones added); got {X.shape[1]}")

    def learn_one(self, mode: str, x, y: int) -> None:
        """Add one feature row ``x`` (d,) of class ``y`` to ``mode`` (forgetting the oldest if full)."""
        self.learn_many(mode, np.asarray(x, dtype=np.float64).reshape(1, -1), y)

    def learn_many(self, mode: str, X, y: int) -> None:
        """Add the rows of ``X`` (n, d), all of class ``y``, in order; rows with a non-finite
        value are skipped (a patch with too few range points has NaN geometry)."""
        X = np.array(X, dtype=np.float64, copy=True, ndmin=2)
        self._check(mode, X, y)
        X = X[np.isfinite(X).all(axis=1)]
        rows = self._rows[mode][int(y)]
        rows.extend(X)  # one read-only row view each; the copy above is never handed back
        self.n_seen_[mode][int(y)] += X.shape[0]

    # -- reading -----------------------------------------------------------------------------

    def counts(self) -> dict:
        """{mode: (n_classes,) int64} rows held now."""
        return {m: np.array([len(q) for q in per_class], dtype=np.int64) for m, per_class in self._rows.items()}

    def __len__(self) -> int:
        return int(sum(c.sum() for c in self.counts().values()))

    def samples(self, min_per_class: int = 1) -> dict:
        """{mode: (X (n, d) float64, y (n,) int64)}: classes with at least ``min_per_class`` rows,
        class by class, oldest first; modes with rows of fewer than two such classes are left
        out (an SVM needs two classes)."""
        out = {}
        for mode, per_class in self._rows.items():
            kept = [c for c, q in enumerate(per_class) if len(q) >= max(1, min_per_class)]
            if len(kept) < 2:
                continue
            X = np.vstack([np.array(per_class[c]) for c in kept])
            y = np.concatenate([np.full(len(per_class[c]), c, dtype=np.int64) for c in kept])
            out[mode] = (X, y)
        return out

    # -- state -------------------------------------------------------------------------------

    def get_state(self) -> dict:
        rows = {}
        for mode, per_class in self._rows.items():
            d = self._dims.get(mode, 0)
            rows[mode] = [np.array(q, dtype=np.float64).reshape(len(q), d) for q in per_class]
        return {"n_classes": self.n_classes, "modes": list(self.modes), "max_per_class": self.max_per_class,
                "dims": dict(self._dims), "rows": rows, "n_seen": {m: v.copy() for m, v in self.n_seen_.items()}}

    @classmethod
    def from_state(cls, state: dict) -> "TrainingBuffer":
        buf = cls(state["n_classes"], state["modes"], state["max_per_class"])
        buf._dims = {m: int(d) for m, d in state["dims"].items()}
        for mode, per_class in state["rows"].items():
            for c, X in enumerate(per_class):
                buf._rows[mode][c].extend(np.array(X, dtype=np.float64))
        buf.n_seen_ = {m: np.asarray(v, dtype=np.int64).copy() for m, v in state["n_seen"].items()}
        return buf
