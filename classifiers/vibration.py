"""The vibration terrain classifier: Welch log-PSD features + LIBSVM polynomial SVM + gating.

The supervisor of the self-supervised system (Sec. II.B of the paper): it names the terrain under
the wheel from one window of vibration, with a LIBSVM probability, and says "unknown" when the
most probable class is below the confidence threshold (nominal 0.95) so that only confident
labels train the visual classifiers.

Typical use::

    clf = VibrationClassifier(fs_hz=44100, channels=("mic",))
    X, starts = clf.window_features(signal)           # (n_windows, 557), start samples
    clf.fit(X, y, groups=run_ids)                     # C, coef0 chosen by run-grouped CV
    names = clf.predict(X)                            # class names or "unknown"
    proba = clf.predict_proba(X)                      # (n_windows, n_classes)

Hyper-parameters: the polynomial kernel is ``(gamma <u, v> + coef0) ** 2`` on standardised
features with ``gamma = 1 / n_features``; since a common scale of gamma and coef0 is absorbed by
C, the search is over ``C_grid x coef0_grid``. When the grid has more than one point, ``fit``
runs a cross-validation grouped by ``groups`` (whole runs held out; ``min(cv_folds, n_groups)``
folds), with fast no-probability LIBSVM models (``search_backend="sklearn"`` uses scikit-learn's ``SVC``,
which embeds the same solver) trained on at most ``cv_max_windows`` windows per fold
(a seeded, class-stratified subsample), scores pooled held-out accuracy, keeps the best point
(ties: smaller C, then smaller coef0), and refits the probability model on all windows. With a
single run (one traverse log) the search holds out interleaved time blocks of it instead
(``search_groups_`` says which).
"""

from __future__ import annotations

import numbers

import numpy as np

from classifiers.params import ParamsMixin
from classifiers.persistence import load_learner, save_state
from classifiers.svm import LibsvmClassifier, NotFittedError
from classifiers.vibration_features import (
    PAPER_BAND_HZ,
    band_bins,
    default_nperseg,
    frequency_grid,
    psd_features,
)
from classifiers.vibration_features import feature_names as psd_feature_names

__all__ = ["VibrationClassifier", "UNKNOWN", "UnknownClassError", "gate", "grouped_folds", "class_index"]

UNKNOWN = "unknown"
MAX_WINDOWS_PER_WINDOW = 1000  # the smallest hop is window_s / 1000 (and one sample)
_KIND = "VibrationClassifier"
_STATE_VERSION = 1


def gate(classes, proba, threshold: float) -> np.ndarray:
    """Names from (n, k) probabilities over ``classes``: the argmax class, or ``"unknown"``
    where the top probability is below ``threshold`` (the supervisor's confidence gate)."""
    proba = np.asarray(proba)
    names = np.asarray([str(c) for c in classes], dtype=object)[np.argmax(proba, axis=1)]
    names[proba.max(axis=1) < float(threshold)] = UNKNOWN
    return names


class UnknownClassError(ValueError):
    """A label that the model was not trained on."""


def grouped_folds(groups, n_folds: int, seed=0) -> list[np.ndarray]:
    """Split sample indices into ``n_folds`` test folds, whole groups at a time.

    Groups are shuffled with ``seed`` and dealt greedily to the currently smallest fold (by
    sample count), largest group first, so folds are balanced in size. Returns a list of index
    arrays (the test samples of each fold).
    """
    groups = np.asarray(groups)
    uniq, inverse, counts = np.unique(groups, return_inverse=True, return_counts=True)
    if uniq.size < n_folds:
        raise ValueError(f"groups must hold at least {n_folds} distinct groups (runs) for {n_folds} folds; got {uniq.size}")
    rng = np.random.default_rng(seed)
    order = rng.permutation(uniq.size)
    order = order[np.argsort(-counts[order], kind="stable")]
    sizes = np.zeros(n_folds, dtype=np.int64)
    fold_of_group = np.empty(uniq.size, dtype=np.int64)
    for g in order:
        f = int(np.argmin(sizes))
        fold_of_group[g] = f
        sizes[f] += counts[g]
    fold_of_sample = fold_of_group[inverse]
    return [np.flatnonzero(fold_of_sample == f) for f in range(n_folds)]


def class_index(classes, labels) -> np.ndarray:
    """Indices into the sorted array ``classes`` of class names; :class:`UnknownClassError`
    (a ValueError) naming the labels that are not classes."""
    classes = np.asarray(classes)
    names = np.array([str(v) for v in np.asarray(labels).tolist()])
    idx = np.clip(np.searchsorted(classes, names), 0, classes.size - 1)
    bad = classes[idx] != names
    if bad.any():
        unknown = sorted(set(names[bad].tolist()))
        raise UnknownClassError(f"labels must be among the model's classes {classes.tolist()}; got {unknown}")
    return idx


def _stratified_subsample(y_idx, max_n, rng) -> np.ndarray:
    """At most ``max_n`` indices, the same fraction of every class (at least 2 per class)."""
    n = y_idx.shape[0]
    if max_n is None or n <= max_n:
        return np.arange(n)
    frac = max_n / n
    keep = []
    for c in np.unique(y_idx):
        idx = np.flatnonzero(y_idx == c)
        m = min(idx.size, max(2, int(round(frac * idx.size))))
        keep.append(np.sort(rng.choice(idx, size=m, replace=False)))
    return np.sort(np.concatenate(keep))


def _as_grid(name, value) -> tuple[float, ...]:
    values = (value,) if isinstance(value, numbers.Real) else tuple(value)
    if not values or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values):
        raise ValueError(f"{name} must be a float or a non-empty sequence of floats; got {value!r}")
    return tuple(float(v) for v in values)


class VibrationClassifier(ParamsMixin):
    """Welch log-PSD features of vibration windows, a LIBSVM poly-2 SVM, confidence gating.

    Parameters
    ----------
    fs_hz : float
        Sample rate of the vibration signal.
    channels : sequence of str
        Channel names, in the column order of the signals (e.g. ``("mic",)`` or the six IMU axes).
    window_s, hop_s : float
        Window length (paper: 1 s) and spacing (default: window_s, no overlap).
    nperseg, noverlap : int or None
        Welch segment length and overlap in samples (default: :func:`default_nperseg`, half).
    band_hz : (float, float)
        Frequency band kept (inclusive; DC excluded; capped at Nyquist). Default (0, 12000):
        at 44.1 kHz the paper's 557 bins.
    normalize : {"none", "mean"}
        "mean" subtracts each window's mean dB per channel (spectral shape only).
    extra_features : sequence of str
        Names of extra per-window features appended after the PSD (e.g. wheel current); callers
        pass them to :meth:`window_features`. Empty by default.
    kernel, degree, gamma : SVM kernel (default: the paper's 2nd-order polynomial; gamma "scale").
    C_grid, coef0_grid : float or sequence of floats
        Candidate values; a single value fixes the parameter (no search).
    cv_folds : int
        Folds of the run-grouped hyper-parameter search.
    cv_max_windows : int or None
        Training windows per search fold (subsampled, class-stratified; None: all).
    threshold : float
        Confidence gate: below it :meth:`predict` answers ``"unknown"`` (nominal 0.95).
    search_backend : {"libsvm", "sklearn"}
        Trainer of the no-probability SVMs scored by the search: libsvm-official (default) or
        scikit-learn's ``SVC`` (the same LIBSVM solver, dense and ~3x faster). The final model
        is always trained with libsvm-official (``-b 1``).
    random_state : int
        Seed for the search folds, subsamples and LIBSVM's probability cross-validation.
    """

    def __init__(
        self,
        fs_hz=44100.0,
        channels=("mic",),
        window_s=1.0,
        hop_s=None,
        nperseg=None,
        noverlap=None,
        band_hz=PAPER_BAND_HZ,
        normalize="none",
        extra_features=(),
        kernel="poly",
        degree=2,
        gamma="scale",
        C_grid=(0.1, 1.0, 10.0),
        coef0_grid=(0.1, 1.0, 10.0),
        cv_folds=3,
        cv_max_windows=3000,
        threshold=0.95,
        search_backend="libsvm",
        random_state=0,
    ):
        self.fs_hz = fs_hz
        self.channels = channels
        self.window_s = window_s
        self.hop_s = hop_s
        self.nperseg = nperseg
        self.noverlap = noverlap
        self.band_hz = band_hz
        self.normalize = normalize
        self.extra_features = extra_features
        self.kernel = kernel
        self.degree = degree
        self.gamma = gamma
        self.C_grid = C_grid
        self.coef0_grid = coef0_grid
        self.cv_folds = cv_folds
        self.cv_max_windows = cv_max_windows
        self.threshold = threshold
        self.search_backend = search_backend
        self.random_state = random_state

    _PARAM_NAMES = (
        "fs_hz", "channels", "window_s", "hop_s", "nperseg", "noverlap", "band_hz", "normalize",
        "extra_features", "kernel", "degree", "gamma", "C_grid", "coef0_grid", "cv_folds",
        "cv_max_windows", "threshold", "search_backend", "random_state",
    )


    # -- derived configuration -----------------------------------------------------------------

    def _bad(self, name, expected):
        raise ValueError(f"{name} must be {expected}; got {getattr(self, name)!r}")

    def _validate_params(self) -> None:
        if not isinstance(self.fs_hz, numbers.Real) or not (0 < self.fs_hz < np.inf):
            self._bad("fs_hz", "a float in the range (0, inf)")
        if isinstance(self.channels, str) or len(tuple(self.channels)) == 0 or not all(isinstance(c, str) for c in self.channels):
            self._bad("channels", "a non-empty sequence of str")
        if not isinstance(self.window_s, numbers.Real) or not (0 < self.window_s < np.inf):
            self._bad("window_s", "a float in the range (0, inf)")
        if self.hop_s is not None and (not isinstance(self.hop_s, numbers.Real) or not (0 < self.hop_s < np.inf)):
            self._bad("hop_s", "a float in the range (0, inf) or None")
        if self.normalize not in ("none", "mean"):
            self._bad("normalize", "a str among {'none', 'mean'}")
        if isinstance(self.extra_features, str) or not all(isinstance(c, str) for c in self.extra_features):
            self._bad("extra_features", "a sequence of str")
        if not isinstance(self.threshold, numbers.Real) or not (0 <= self.threshold <= 1):
            self._bad("threshold", "a float in the range [0, 1]")
        if not isinstance(self.cv_folds, numbers.Integral) or self.cv_folds < 2:
            self._bad("cv_folds", "an int in the range [2, inf)")
        if self.cv_max_windows is not None and (not isinstance(self.cv_max_windows, numbers.Integral) or self.cv_max_windows < 10):
            self._bad("cv_max_windows", "an int in the range [10, inf) or None")
        if self.search_backend not in ("sklearn", "libsvm"):
            self._bad("search_backend", "a str among {'sklearn', 'libsvm'}")
        if not isinstance(self.random_state, numbers.Integral) or self.random_state < 0:
            self._bad("random_state", "an int in the range [0, inf)")
        for name in ("C_grid", "coef0_grid"):
            _as_grid(name, getattr(self, name))
        if any(c <= 0 for c in _as_grid("C_grid", self.C_grid)):
            self._bad("C_grid", "positive floats")
        self._window_len()
        self.hop_len  # noqa: B018 -- validates hop_s against the window
        band_bins(self.fs_hz, self._nperseg(), self.band_hz)

    def _window_len(self) -> int:
        for name in ("fs_hz", "window_s"):  # checked here too: window_len is read before fit validates
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0 < value < np.inf):
                self._bad(name, "a float in the range (0, inf)")
        n = int(round(self.window_s * self.fs_hz))
        if n < 2:
            raise ValueError(f"window_s must be at least 2 samples at fs_hz={self.fs_hz}; got {self.window_s} s ({n} sample(s))")
        return n

    def _nperseg(self) -> int:
        window_len = self._window_len()
        if self.nperseg is None:
            return default_nperseg(self.fs_hz, window_len)
        if isinstance(self.nperseg, bool) or not isinstance(self.nperseg, numbers.Integral) or not 2 <= self.nperseg <= window_len:
            self._bad("nperseg", f"an int from 2 to the window length ({window_len} samples) or None")
        if self.noverlap is not None and (isinstance(self.noverlap, bool) or not isinstance(self.noverlap, numbers.Integral)
                                          or not 0 <= self.noverlap < self.nperseg):
            self._bad("noverlap", f"an int in [0, nperseg={self.nperseg}) or None")
        return int(self.nperseg)

    @property
    def window_len(self) -> int:
        """Samples per window."""
        return self._window_len()

    @property
    def hop_len(self) -> int:
        """Samples between window starts."""
        window_len = self._window_len()
        if self.hop_s is None:
            return window_len
        if isinstance(self.hop_s, bool) or not isinstance(self.hop_s, numbers.Real) or not (0 < self.hop_s < np.inf):
            self._bad("hop_s", "a float in the range (0, inf) or None")
        hop = int(round(self.hop_s * self.fs_hz))
        least = max(1, window_len // MAX_WINDOWS_PER_WINDOW)
        if hop < least:  # a hop of a few samples multiplies the work by thousands for no new information
            raise ValueError(f"hop_s must be at least {least / self.fs_hz:.6g} s ({least} sample(s): one sample and "
                             f"window_s / {MAX_WINDOWS_PER_WINDOW}); got {self.hop_s!r}")
        return hop

    def frequencies_hz(self) -> np.ndarray:
        """Frequencies of the PSD bins (per channel)."""
        return frequency_grid(self.fs_hz, self._nperseg(), self.band_hz)

    def feature_names(self) -> list[str]:
        return psd_feature_names(self.channels, self.frequencies_hz()) + list(self.extra_features)

    # -- features ------------------------------------------------------------------------------

    def window_features(self, signal, extra=None) -> tuple[np.ndarray, np.ndarray]:
        """Features of every whole window of ``signal`` (n_samples, n_channels), and where the
        windows start (not ``transform``: that name promises one array, scikit-learn's convention).

        ``extra`` (n_windows, len(extra_features)) is appended when the model uses extra
        features. Returns ``(features, start_sample)``. Raises ValueError for a wrong channel
        count, an empty or too-short signal, NaN, or missing/mis-shaped extras.
        """
        feats, starts = self.window_psd_features(signal)
        n_extra = len(tuple(self.extra_features))
        if n_extra:
            if extra is None:
                raise ValueError(
                    f"extra must be (n_windows, {n_extra}) for the extra features {list(self.extra_features)}; got None"
                )
            extra = np.asarray(extra, dtype=np.float64)
            if extra.shape != (feats.shape[0], n_extra):
                raise ValueError(f"extra must be ({feats.shape[0]}, {n_extra}) (one row per window); got {extra.shape}")
            if not np.isfinite(extra).all():
                raise ValueError("extra must be finite; got NaN or infinity")
            feats = np.hstack([feats, extra])
        elif extra is not None:
            raise ValueError("extra must be None (this classifier has extra_features=()); got an array")
        return feats, starts

    def window_psd_features(self, signal) -> tuple[np.ndarray, np.ndarray]:
        """The log-PSD part of :meth:`window_features` (no extra features)."""
        self._validate_params()
        x = np.asarray(signal)
        if x.ndim == 1:
            x = x[:, None]
        channels = tuple(self.channels)
        if x.ndim != 2 or x.shape[1] != len(channels):
            got = x.shape[1] if x.ndim == 2 else f"shape {x.shape}"
            raise ValueError(f"signal must have {len(channels)} channel(s) ({', '.join(channels)}); got {got}")
        hop_s = None if self.hop_s is None else self.hop_len / self.fs_hz
        feats, starts = psd_features(
            x, self.fs_hz, window_s=self._window_len() / self.fs_hz, hop_s=hop_s, nperseg=self._nperseg(),
            noverlap=self.noverlap, band_hz=self.band_hz, normalize=self.normalize,
        )
        return feats, starts

    # -- training ------------------------------------------------------------------------------

    def _svm(self, C, coef0, probability) -> LibsvmClassifier:
        return LibsvmClassifier(
            kernel=self.kernel, degree=self.degree, C=C, gamma=self.gamma, coef0=coef0,
            standardize=True, probability=probability, random_state=int(self.random_state),
        )

    def _check_features(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        d = len(self.channels) * self.frequencies_hz().size + len(self.extra_features)
        if X.ndim != 2 or X.shape[1] != d:
            raise ValueError(
                f"features must be (n_windows, {d}) as made by window_features(); got shape {X.shape}"
            )
        if X.shape[0] == 0:
            raise ValueError("features must have at least one window; got 0 rows")
        if not np.isfinite(X).all():
            raise ValueError("features must be finite; got NaN or infinity")
        return X

    def fit(self, X, y, groups=None) -> "VibrationClassifier":
        """Train on feature rows ``X`` (from :meth:`window_features`) with class names ``y``.

        ``groups`` (one run id per row) is required when the C/coef0 grid has more than one
        point: the search holds out whole runs.
        """
        self._validate_params()
        X = self._check_features(X)
        y = np.asarray(y)
        if y.shape != (X.shape[0],):
            raise ValueError(f"y must hold one class name per window ({X.shape[0]}); got shape {y.shape}")
        names = [str(v) for v in y.tolist()]
        if UNKNOWN in names:
            raise ValueError(f"y must not hold {UNKNOWN!r} (reserved for gated predictions); got {names.count(UNKNOWN)} such labels")
        classes = np.array(sorted(set(names)))
        if classes.size < 2:
            raise ValueError(f"y must hold windows of at least 2 classes to train; got {classes.tolist()}")
        y_idx = np.searchsorted(classes, np.array(names))
        grid = [(C, r) for C in _as_grid("C_grid", self.C_grid) for r in _as_grid("coef0_grid", self.coef0_grid)]
        results = []
        if len(grid) > 1:
            if groups is None:
                raise ValueError(
                    "groups must be one run id per window for the run-grouped search over C_grid x coef0_grid "
                    "(or give a single C and coef0); got None"
                )
            groups = np.asarray(groups)
            if groups.shape != (X.shape[0],):
                raise ValueError(f"groups must hold one run id per window ({X.shape[0]}); got shape {groups.shape}")
            n_groups = np.unique(groups).size
            self.search_groups_ = "runs"
            if n_groups < 2:
                # one run only: hold out interleaved blocks of it (rows are in time order). A
                # traverse crosses its terrains one after another, so one contiguous block per
                # fold would hold out whole terrains; 4 blocks per fold, dealt round-robin, keep
                # every terrain on both sides while neighbouring windows mostly stay together.
                n_blocks = min(int(self.cv_folds), X.shape[0] // 2)
                if n_blocks < 2:
                    raise ValueError(f"X must have at least 4 windows for the hyper-parameter search; got {X.shape[0]}")
                block = (np.arange(X.shape[0]) * (4 * n_blocks)) // X.shape[0]
                groups = block % n_blocks
                n_groups = n_blocks
                self.search_groups_ = "interleaved time blocks of one run"
            folds = grouped_folds(groups, min(int(self.cv_folds), n_groups), seed=int(self.random_state))
            rng = np.random.default_rng(int(self.random_state))
            splits = []
            for test in folds:
                train = np.setdiff1d(np.arange(X.shape[0]), test)
                if np.unique(y_idx[train]).size < 2:
                    continue
                splits.append((train[_stratified_subsample(y_idx[train], self.cv_max_windows, rng)], test))
            if not splits:
                raise ValueError("groups must leave windows of 2 classes on the training side of a search fold; "
                                 "got no such fold (add runs)")
            for C, r in grid:
                correct = total = 0
                for train, test in splits:
                    pred = self._search_predict(C, r, X[train], y_idx[train], X[test])
                    correct += int((pred == y_idx[test]).sum())
                    total += test.size
                results.append({"C": C, "coef0": r, "accuracy": correct / total})
            best = max(results, key=lambda d: (d["accuracy"], -d["C"], -d["coef0"]))
            C, r = best["C"], best["coef0"]
        else:
            C, r = grid[0]
            self.search_groups_ = None
        self.svm_ = self._svm(C, r, probability=True).fit(X, classes[y_idx])
        self.classes_ = classes
        self.C_ = C
        self.coef0_ = r
        self.cv_results_ = results
        self.n_windows_per_class_ = {str(c): int((y_idx == i).sum()) for i, c in enumerate(classes)}
        self.n_features_in_ = X.shape[1]
        return self

    def _search_predict(self, C, coef0, X_train, y_train, X_test) -> np.ndarray:
        """Class indices predicted for X_test by a no-probability SVM trained on X_train.

        Backend "libsvm": :class:`LibsvmClassifier` (libsvm-official, one OpenMP thread).
        Backend "sklearn": scikit-learn's ``SVC``, which embeds the same LIBSVM SMO solver and
        one-vs-one voting on dense arrays; only the search uses it, the final probability model
        is always libsvm-official's.
        """
        if self.search_backend == "libsvm":
            svm = self._svm(C, coef0, probability=False).fit(X_train, y_train)
            return svm.predict(X_test)
        from sklearn.svm import SVC

        from classifiers.svm import standardisation

        mean, scale, gamma, Xs = standardisation(X_train, True, self.gamma)
        svc = SVC(kernel=self.kernel, degree=int(self.degree), C=C, gamma=gamma, coef0=coef0,
                  tol=1e-3, cache_size=200, decision_function_shape="ovo")
        svc.fit(Xs, y_train)
        return svc.predict((X_test - mean) / scale)

    # -- prediction ----------------------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "svm_"):
            raise NotFittedError(
                "This VibrationClassifier instance is not fitted yet. Call 'fit' with appropriate "
                "arguments before using this estimator."
            )

    def predict_proba(self, X) -> np.ndarray:
        """LIBSVM class probabilities (n_windows, n_classes), columns in ``classes_`` order."""
        self._check_fitted()
        return self.svm_.predict_proba(self._check_features(X))

    def predict(self, X, threshold=None) -> np.ndarray:
        """Class name per window, ``"unknown"`` where the top probability is below the threshold."""
        proba = self.predict_proba(X)
        return self.gate(proba, threshold)

    def gate(self, proba, threshold=None) -> np.ndarray:
        """Names from probabilities: argmax class, or ``"unknown"`` below ``threshold``."""
        return gate(self.classes_, proba, self.threshold if threshold is None else threshold)

    def classify(self, signal, extra=None, threshold=None) -> dict:
        """Everything for a signal: window starts (s), probabilities, confidence, gated names."""
        X, starts = self.window_features(signal, extra)
        proba = self.predict_proba(X)
        return {
            "t_start_s": starts / self.fs_hz,
            "t_end_s": (starts + self.window_len) / self.fs_hz,
            "proba": proba,
            "confidence": proba.max(axis=1),
            "predicted": self.gate(proba, threshold),
        }

    def class_index(self, labels) -> np.ndarray:
        """Indices into ``classes_`` of class names; :class:`UnknownClassError` for others."""
        self._check_fitted()
        return class_index(self.classes_, labels)

    # -- persistence ---------------------------------------------------------------------------

    def get_state(self) -> dict:
        self._check_fitted()
        params = self.get_params()
        params["channels"] = list(params["channels"])
        params["extra_features"] = list(params["extra_features"])
        return {
            "state_version": _STATE_VERSION,
            "params": params,
            "svm": self.svm_.get_state(),
            "classes": self.classes_.tolist(),
            "C": self.C_,
            "coef0": self.coef0_,
            "cv_results": list(self.cv_results_),
            "n_windows_per_class": dict(self.n_windows_per_class_),
            "n_features_in": int(self.n_features_in_),
        }

    @classmethod
    def from_state(cls, state: dict) -> "VibrationClassifier":
        if not isinstance(state, dict) or state.get("state_version") != _STATE_VERSION:
            got = state.get("state_version") if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"VibrationClassifier state_version must be {_STATE_VERSION}; got {got!r}")
        params = dict(state["params"])
        params["channels"] = tuple(params["channels"])
        params["extra_features"] = tuple(params["extra_features"])
        if params.get("band_hz") is not None:
            params["band_hz"] = tuple(params["band_hz"])
        model = cls(**params)
        model.svm_ = LibsvmClassifier.from_state(state["svm"])
        model.classes_ = np.array(state["classes"])
        model.C_ = state["C"]
        model.coef0_ = state["coef0"]
        model.cv_results_ = list(state["cv_results"])
        model.n_windows_per_class_ = dict(state["n_windows_per_class"])
        model.n_features_in_ = int(state["n_features_in"])
        return model

    def save(self, path) -> None:
        """Save (versioned, atomic) to ``path``."""
        save_state(path, _KIND, self.get_state())

    @classmethod
    def load(cls, path) -> "VibrationClassifier":
        return load_learner(cls, path, _KIND)
