"""A probabilistic support vector machine through LIBSVM (libsvm-official), scikit-learn style.

:class:`LibsvmClassifier` trains a C-SVC with LIBSVM's own solver and probability model
(``-b 1``: one Platt sigmoid per class pair, fitted by LIBSVM's internal 5-fold cross-validation,
then Wu-Lin-Weng pairwise coupling). Training goes through LIBSVM; prediction is re-implemented
in numpy so that many samples are scored at once (kernel matrix against the support vectors,
pairwise sigmoids, pairwise coupling vectorised over samples with the same per-sample stopping
rule as LIBSVM's loop). :meth:`LibsvmClassifier.predict_proba_libsvm` is the reference path
through LIBSVM's own ``svm_predict(..., '-b 1')``; both agree to ~1e-12 (tested to 1e-6).

Reproducibility: LIBSVM shuffles its probability cross-validation folds with the C library's
``rand()``. :meth:`LibsvmClassifier.fit` seeds it with ``srand(random_state)`` (through ctypes,
the same libc LIBSVM is linked against) immediately before ``svm_train``, so the same data,
parameters and ``random_state`` give a bit-identical model. ``random_state=None`` draws a fresh
seed from the operating system (not reproducible), as scikit-learn does.

Layout of a fitted model (LIBSVM's own, kept for anyone who wants to rewrite the decision
function, e.g. as explicit quadratic-feature weights for a degree-2 polynomial kernel):

- classes are ``classes_`` (sorted when sortable); LIBSVM's internal labels are ``0..k-1`` in
  that order, so pair ``p`` of ``pairs_`` is ``(i, j)`` with ``i < j`` in the order
  ``(0,1), (0,2), ..., (0,k-1), (1,2), ...``.
- ``support_vectors_`` (n_SV, d): dense, in the standardised space, grouped by class
  (``n_support_[c]`` rows for class ``c``, in class order).
- ``dual_coef_`` (k-1, n_SV): LIBSVM's ``sv_coef``. For pair ``(i, j)`` the decision value is
  ``sum_{s in class i} dual_coef_[j-1, s] K(x, sv_s) + sum_{s in class j} dual_coef_[i, s]
  K(x, sv_s) - intercept_[p]`` (``intercept_`` is LIBSVM's ``rho``, same sign).
  :meth:`LibsvmClassifier.pair_weights` returns that as one (n_SV, n_pairs) matrix ``W`` so that
  ``decision = K(x, SV) @ W - intercept_``.
- kernel: linear ``<u, v>``; poly ``(gamma_ <u, v> + coef0) ** degree``; rbf
  ``exp(-gamma_ |u - v|^2)``. Inputs are standardised first: ``(x - mean_) / scale_``.
- pairwise probability ``r_ij = 1 / (1 + exp(probA_[p] f + probB_[p]))``, clipped to
  ``[1e-7, 1 - 1e-7]``; for two classes ``p = (r_01, 1 - r_01)``, otherwise Wu-Lin-Weng coupling.
"""

from __future__ import annotations

import ctypes
import numbers
import os
import tempfile

import numpy as np
from scipy import sparse
from sklearn.exceptions import NotFittedError

from classifiers.jit import jit
from classifiers.params import ParamsMixin
from classifiers.persistence import load_state, save_state

__all__ = [
    "LibsvmClassifier",
    "NotFittedError",
    "pairwise_probabilities",
    "pairwise_coupling",
    "class_pairs",
    "set_libsvm_threads",
    "standardisation",
]

_KIND = "LibsvmClassifier"


@jit
def _csr_rows_into_problem(l, x_val, x_ind, x_rowptr, prob_val, prob_ind, prob_rowptr, indx_start):
    """Copy CSR rows into LIBSVM's node array: what ``libsvm.svm.csr_to_problem_jit`` does, for
    libsvm-official to call instead of its own, which numba compiles afresh (0.3 s) in every
    process that trains (it is not cached); this one is, with the project's other kernels."""
    for i in range(l):
        b1, e1 = x_rowptr[i], x_rowptr[i + 1]
        b2 = prob_rowptr[i]
        for j in range(b1, e1):
            prob_ind[j - b1 + b2] = x_ind[j] + indx_start
            prob_val[j - b1 + b2] = x_val[j]


def _use_cached_csr_copy() -> None:
    """Point libsvm-official's CSR copy at :func:`_csr_rows_into_problem` (if it uses numba)."""
    import libsvm.svm as libsvm_svm

    if getattr(libsvm_svm, "jit_enabled", False) and hasattr(libsvm_svm, "csr_to_problem_jit"):
        libsvm_svm.csr_to_problem_jit = _csr_rows_into_problem


def _libsvm_problem(y: np.ndarray, X: sparse.csr_matrix):
    """LIBSVM's ``svm_problem`` for labels ``y`` (n,) and the rows of ``X``, the same structure
    ``libsvm.svm.svm_problem(y, X)`` builds, without making a ctypes array type of length n.

    ctypes keeps every array and pointer type it makes for the life of the process (about 6 kB
    for each new length), so an online learner that retrains on ever-new training-set sizes
    would keep a little more memory for every size it meets (docs/agent.md, Memory). Here ``y``
    and the row pointers live in numpy arrays held by the problem; the nodes are LIBSVM's own
    (``libsvm.svm.csr_to_problem``)."""
    from libsvm import svm as libsvm_svm

    prob = libsvm_svm.svm_problem.__new__(libsvm_svm.svm_problem)
    prob.l = X.shape[0]
    libsvm_svm.csr_to_problem(X, prob, False)  # prob.x_space (the nodes), prob.rowptr
    prob.n = X.shape[1]
    prob.y_values = np.ascontiguousarray(y, dtype=np.float64)
    prob.y = prob.y_values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    node = ctypes.sizeof(libsvm_svm.svm_node)
    prob.row_addresses = (prob.rowptr[:-1] * node + prob.x_space.ctypes.data).astype(np.uint64)
    prob.x = ctypes.cast(prob.row_addresses.ctypes.data, ctypes.POINTER(ctypes.POINTER(libsvm_svm.svm_node)))
    return prob


def _doubles(pointer, n: int) -> np.ndarray:
    """A copy of the ``n`` doubles at a ctypes pointer (no ctypes type made for the length)."""
    return np.frombuffer(ctypes.string_at(pointer, ctypes.sizeof(ctypes.c_double) * int(n)), dtype=np.float64).copy()


def _sv_indices(model, n_sv: int) -> np.ndarray:
    """The model's support vectors as 0-based rows of its training problem (LIBSVM's
    ``svm_get_sv_indices``, into a numpy buffer rather than a ctypes array of length n_sv)."""
    from libsvm import svm as libsvm_svm

    out = np.zeros(n_sv, dtype=np.int32)
    libsvm_svm.libsvm.svm_get_sv_indices(model, out.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
    return out.astype(np.int64) - 1


_STATE_VERSION = 1
_MIN_PROB = 1e-7  # LIBSVM's min_prob in svm_predict_probability
_KERNEL_CODES = {"linear": 0, "poly": 1, "rbf": 2}
_KERNEL_FILE_NAMES = {"linear": "linear", "poly": "polynomial", "rbf": "rbf"}


# --------------------------------------------------------------------------------------------
# Pure functions: LIBSVM's probability path, vectorised over samples
# --------------------------------------------------------------------------------------------


def class_pairs(n_classes: int) -> list[tuple[int, int]]:
    """LIBSVM's one-vs-one pair order: ``(0,1), (0,2), ..., (0,k-1), (1,2), ..., (k-2,k-1)``."""
    return [(i, j) for i in range(n_classes) for j in range(i + 1, n_classes)]


def pairwise_probabilities(decision, probA, probB) -> np.ndarray:
    """Pairwise class probabilities ``r_ij = P(class i | i or j, x)`` from decision values.

    ``decision`` is (n, n_pairs) in LIBSVM's pair order; ``probA``/``probB`` are the Platt
    sigmoid parameters of each pair. Computes LIBSVM's ``sigmoid_predict`` (the same two
    branches, so no overflow) and clips to ``[1e-7, 1 - 1e-7]`` as ``svm_predict_probability``
    does. Returns an (n, n_pairs) array.
    """
    decision = np.asarray(decision, dtype=np.float64)
    probA = np.asarray(probA, dtype=np.float64)
    probB = np.asarray(probB, dtype=np.float64)
    if decision.ndim != 2 or decision.shape[1] != probA.shape[0] or probA.shape != probB.shape:
        raise ValueError(
            f"decision must be (n, n_pairs) with n_pairs = len(probA) = len(probB); "
            f"got decision {decision.shape}, probA {probA.shape}, probB {probB.shape}"
        )
    fApB = decision * probA + probB
    e = np.exp(-np.abs(fApB))  # exp(-fApB) when fApB >= 0, exp(fApB) otherwise
    r = np.where(fApB >= 0, e / (1.0 + e), 1.0 / (1.0 + e))
    return np.clip(r, _MIN_PROB, 1.0 - _MIN_PROB)


def pairwise_coupling(r_pairs, n_classes: int) -> np.ndarray:
    """Class probabilities from pairwise probabilities (Wu, Lin & Weng 2004, method 2).

    ``r_pairs`` is (n, n_pairs) with ``r_pairs[:, p] = r_ij`` for pair ``p = (i, j)`` in LIBSVM's
    order. Two classes are handled as LIBSVM does (``p = (r_01, 1 - r_01)``, no coupling). For
    more, this is LIBSVM's ``multiclass_probability`` run for all samples at once: the same
    fixed-point updates in the same order, each sample stopping on its own when its error falls
    below ``0.005 / k`` (or after ``max(100, k)`` iterations), so results match LIBSVM's to
    rounding. Returns (n, n_classes); rows sum to one.
    """
    r_pairs = np.asarray(r_pairs, dtype=np.float64)
    k = int(n_classes)
    pairs = class_pairs(k)
    if k < 2 or r_pairs.ndim != 2 or r_pairs.shape[1] != len(pairs):
        raise ValueError(
            f"r_pairs must be (n, {len(pairs)}) for {k} classes (k >= 2); got shape {r_pairs.shape}"
        )
    n = r_pairs.shape[0]
    if k == 2:
        return np.column_stack([r_pairs[:, 0], 1.0 - r_pairs[:, 0]])
    # r[:, i, j] = r_ij, r[:, j, i] = 1 - r_ij, diagonal unused
    r = np.zeros((n, k, k))
    for p, (i, j) in enumerate(pairs):
        r[:, i, j] = r_pairs[:, p]
        r[:, j, i] = 1.0 - r_pairs[:, p]
    # Q exactly as LIBSVM builds it (same products, same summation order)
    Q = np.zeros((n, k, k))
    for t in range(k):
        for j in range(k):
            if j == t:
                continue
            Q[:, t, t] += r[:, j, t] * r[:, j, t]
            if j > t:
                Q[:, t, j] = -r[:, j, t] * r[:, t, j]
                Q[:, j, t] = Q[:, t, j]
    p_out = np.full((n, k), 1.0 / k)
    eps = 0.005 / k
    max_iter = max(100, k)
    active = np.arange(n)
    for _ in range(max_iter):
        if active.size == 0:
            break
        Qa = Q[active]
        p = p_out[active]
        Qp = np.zeros_like(p)
        for t in range(k):
            for j in range(k):
                Qp[:, t] += Qa[:, t, j] * p[:, j]
        pQp = np.zeros(active.size)
        for t in range(k):
            pQp += p[:, t] * Qp[:, t]
        max_error = np.zeros(active.size)
        for t in range(k):
            max_error = np.maximum(max_error, np.abs(Qp[:, t] - pQp))
        going = max_error >= eps
        if not going.all():
            active = active[going]
            Qa, p, Qp, pQp = Qa[going], p[going], Qp[going], pQp[going]
            if active.size == 0:
                break
        for t in range(k):
            Qtt = Qa[:, t, t]
            diff = (-Qp[:, t] + pQp) / Qtt
            p[:, t] += diff
            pQp = (pQp + diff * (diff * Qtt + 2.0 * Qp[:, t])) / (1.0 + diff) / (1.0 + diff)
            for j in range(k):
                Qp[:, j] = (Qp[:, j] + diff * Qa[:, t, j]) / (1.0 + diff)
                p[:, j] /= 1.0 + diff
        p_out[active] = p
    return p_out


# --------------------------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------------------------


def _libc_srand(seed: int) -> None:
    """Seed the C library's ``rand()``, which LIBSVM uses to shuffle its probability CV folds."""
    libc = ctypes.CDLL(None)
    libc.srand.argtypes = [ctypes.c_uint]
    libc.srand.restype = None
    libc.srand(ctypes.c_uint(int(seed) & 0xFFFFFFFF))


def set_libsvm_threads(n_threads: int = 1) -> bool:
    """Limit the OpenMP threads LIBSVM uses in the calling thread (libsvm-official is built with
    OpenMP). On a shared machine its threads compete with other processes and training becomes
    10-100x slower than single-threaded; :class:`LibsvmClassifier` calls this with ``n_threads``
    before every LIBSVM call. Returns False when no OpenMP runtime is found (nothing changed).
    """
    global _OMP
    if _OMP is None:
        from libsvm import svm as _libsvm  # noqa: F401  (loads LIBSVM and its OpenMP runtime)

        try:
            _OMP = ctypes.CDLL("libgomp.so.1")
        except OSError:
            _OMP = False
    if _OMP is False:
        return False
    _OMP.omp_set_num_threads(ctypes.c_int(int(n_threads)))
    return True


_OMP = None


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def standardisation(X: np.ndarray, standardize: bool = True,
                    gamma="scale") -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Feature mean and scale (constant features get scale 1), the kernel gamma they imply,
    and the standardised X itself (computed once: the scale rule needs it anyway).

    ``gamma="scale"`` is scikit-learn's rule, 1 / (n_features * variance of the standardised X).
    Shared by the model and by anything that must train an equivalent one (the search backends).
    """
    X = np.asarray(X, dtype=np.float64)
    if standardize:
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        scale[~(scale > 1e-12 * np.maximum(1.0, np.abs(mean)))] = 1.0
    else:
        mean = np.zeros(X.shape[1])
        scale = np.ones(X.shape[1])
    Xs = (X - mean) / scale
    if gamma == "scale":
        var = Xs.var()
        return mean, scale, float(1.0 / (X.shape[1] * var)) if var > 0 else 1.0, Xs
    return mean, scale, float(gamma), Xs


class LibsvmClassifier(ParamsMixin):
    """C-SVC with LIBSVM probability estimates, feature standardisation and a numpy predictor.

    Parameters
    ----------
    kernel : {"poly", "linear", "rbf"}
        Kernel function (see the module docstring for the formulas). Default "poly".
    degree : int
        Degree of the polynomial kernel (LIBSVM ``-d``). Default 2, as in the paper.
    C : float
        Soft-margin penalty (LIBSVM ``-c``), > 0.
    gamma : "scale" or float
        Kernel scale (LIBSVM ``-g``). "scale" uses ``1 / (n_features * X.var())`` of the
        (standardised) training inputs, as scikit-learn does.
    coef0 : float
        Offset of the polynomial kernel (LIBSVM ``-r``). Default 1 (an inhomogeneous kernel).
    standardize : bool
        Standardise each feature to zero mean and unit variance (training statistics) before the
        kernel. Constant features get scale 1.
    tol : float
        Stopping tolerance of the solver (LIBSVM ``-e``).
    cache_size_mb : float
        Kernel cache of the solver (LIBSVM ``-m``).
    probability : bool
        Train LIBSVM's probability model (``-b 1``, the default). False is ~5x faster to train
        (no internal cross-validation) and predicts by one-vs-one voting; used for cheap
        hyper-parameter searches.
    n_threads : int
        OpenMP threads LIBSVM may use (libsvm-official is built with OpenMP; default 1, which
        is much faster than the OpenMP default on a loaded machine). Does not change results.
    random_state : int or None
        Seed of LIBSVM's probability cross-validation shuffle. Pass an int for reproducible
        output across multiple function calls; None draws a fresh seed.
    """

    def __init__(
        self,
        kernel="poly",
        degree=2,
        C=1.0,
        gamma="scale",
        coef0=1.0,
        standardize=True,
        tol=1e-3,
        cache_size_mb=200.0,
        probability=True,
        n_threads=1,
        random_state=None,
    ):
        self.kernel = kernel
        self.degree = degree
        self.C = C
        self.gamma = gamma
        self.coef0 = coef0
        self.standardize = standardize
        self.tol = tol
        self.cache_size_mb = cache_size_mb
        self.probability = probability
        self.n_threads = n_threads
        self.random_state = random_state

    # -- scikit-learn plumbing -----------------------------------------------------------------

    _PARAM_NAMES = ("kernel", "degree", "C", "gamma", "coef0", "standardize", "tol", "cache_size_mb",
                    "probability", "n_threads", "random_state")

    def _validate_params(self) -> None:
        def bad(name, expected):
            value = getattr(self, name)
            raise ValueError(f"{name} must be {expected}; got {value!r}")

        if self.kernel not in _KERNEL_CODES:
            bad("kernel", "a str among {'linear', 'poly', 'rbf'}")
        if not isinstance(self.degree, numbers.Integral) or isinstance(self.degree, bool) or self.degree < 1:
            bad("degree", "an int in the range [1, inf)")
        if not _is_real(self.C) or not (0 < self.C < np.inf):
            bad("C", "a float in the range (0, inf)")
        if not (self.gamma == "scale" if isinstance(self.gamma, str) else _is_real(self.gamma) and 0 < self.gamma < np.inf):
            bad("gamma", "a str among {'scale'} or a float in the range (0, inf)")
        if not _is_real(self.coef0) or not np.isfinite(self.coef0):
            bad("coef0", "a finite float")
        if not isinstance(self.standardize, (bool, np.bool_)):
            bad("standardize", "an instance of 'bool'")
        if not isinstance(self.probability, (bool, np.bool_)):
            bad("probability", "an instance of 'bool'")
        if not _is_real(self.tol) or not (0 < self.tol < np.inf):
            bad("tol", "a float in the range (0, inf)")
        if not _is_real(self.cache_size_mb) or not (0 < self.cache_size_mb < np.inf):
            bad("cache_size_mb", "a float in the range (0, inf)")
        if not isinstance(self.n_threads, numbers.Integral) or isinstance(self.n_threads, bool) or self.n_threads < 1:
            bad("n_threads", "an int in the range [1, inf)")
        rs = self.random_state
        if rs is not None and (not isinstance(rs, numbers.Integral) or isinstance(rs, bool) or rs < 0):
            bad("random_state", "an int in the range [0, inf) or None")

    def _check_fitted(self) -> None:
        if not hasattr(self, "support_vectors_"):
            raise NotFittedError(
                "This LibsvmClassifier instance is not fitted yet. Call 'fit' with appropriate "
                "arguments before using this estimator."
            )

    def _check_X(self, X, fitting: bool) -> np.ndarray:
        try:
            X = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"X must be a numeric array; got {exc}") from exc
        if X.ndim != 2:
            raise ValueError(f"X must be a 2-D array (n_samples, n_features); got shape {X.shape}")
        if X.shape[0] == 0:
            raise ValueError(f"X must have at least one sample; got shape {X.shape}")
        if X.shape[1] == 0:
            raise ValueError(f"X must have at least one feature; got shape {X.shape}")
        if not np.isfinite(X).all():
            bad = np.argwhere(~np.isfinite(X))[0]
            raise ValueError(f"X must be finite; got {X[tuple(bad)]} at row {bad[0]}, column {bad[1]}")
        if not fitting and X.shape[1] != self.n_features_in_:
            raise ValueError(f"X must have {self.n_features_in_} features (as in fit); got {X.shape[1]}")
        return X

    # -- training ------------------------------------------------------------------------------

    def fit(self, X, y) -> "LibsvmClassifier":
        """Train on X (n, d) and labels y (n,) of any hashable type (at least two classes)."""
        from libsvm import svmutil

        _use_cached_csr_copy()

        self._validate_params()
        X = self._check_X(X, fitting=True)
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != X.shape[0]:
            raise ValueError(f"y must be 1-D with one label per row of X {X.shape}; got shape {y.shape}")
        try:
            classes = np.unique(y)
        except TypeError:  # not sortable: keep order of first appearance
            seen = {}
            for label in y.tolist():
                seen.setdefault(label, None)
            classes = np.empty(len(seen), dtype=object)
            classes[:] = list(seen)
        if classes.shape[0] < 2:
            raise ValueError(f"y must hold at least 2 classes to train; got {classes.shape[0]} ({classes.tolist()!r})")
        index = {label: i for i, label in enumerate(classes.tolist())}
        y_idx = np.fromiter((index[label] for label in y.tolist()), dtype=np.int64, count=y.shape[0])

        mean, scale, gamma, Xs = standardisation(X, self.standardize, self.gamma)

        # Stable sort by class so that LIBSVM's labels (order of first appearance) are 0..k-1.
        order = np.argsort(y_idx, kind="stable")
        Xs_sorted = Xs[order]
        y_sorted = y_idx[order].astype(np.float64)

        options = (
            f"-s 0 -t {_KERNEL_CODES[self.kernel]} -d {int(self.degree)} -g {gamma!r} "
            f"-r {float(self.coef0)!r} -c {float(self.C)!r} -e {float(self.tol)!r} "
            f"-m {float(self.cache_size_mb)!r} -b {int(bool(self.probability))} -q"
        )
        param = svmutil.svm_parameter(options)
        prob = _libsvm_problem(y_sorted, sparse.csr_matrix(Xs_sorted))
        seed = self.random_state
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        set_libsvm_threads(int(self.n_threads))
        _libc_srand(seed)
        model = svmutil.svm_train(prob, param)

        k = model.get_nr_class()
        labels = np.array(model.get_labels())
        if k != classes.shape[0] or not np.array_equal(labels, np.arange(k)):
            raise RuntimeError(f"LibsvmClassifier: unexpected LIBSVM label order {labels.tolist()}")
        n_sv = model.l
        n_pairs = k * (k - 1) // 2
        sv_indices = _sv_indices(model, n_sv)
        self.classes_ = classes
        self.n_features_in_ = X.shape[1]
        self.mean_ = mean
        self.scale_ = scale
        self.gamma_ = gamma
        self.support_ = order[sv_indices]  # rows of the caller's X
        self.support_vectors_ = Xs_sorted[sv_indices]
        self.n_support_ = np.array([model.nSV[c] for c in range(k)], dtype=np.int64)
        self.dual_coef_ = np.array([_doubles(model.sv_coef[c], n_sv) for c in range(k - 1)])
        self.intercept_ = _doubles(model.rho, n_pairs)
        if self.probability:
            self.probA_ = _doubles(model.probA, n_pairs)
            self.probB_ = _doubles(model.probB, n_pairs)
        else:
            self.probA_ = self.probB_ = None
        self.seed_ = seed
        self._libsvm_model = model
        self._libsvm_problem = prob  # the model's SVs point into this problem's memory
        self._refresh_derived()
        return self

    def _refresh_derived(self) -> None:
        k = self.classes_.shape[0]
        self.pairs_ = class_pairs(k)
        self._W = self.pair_weights()

    # -- prediction ----------------------------------------------------------------------------

    def pair_weights(self) -> np.ndarray:
        """(n_SV, n_pairs) ``W`` such that ``decision_function(x) = K(x, SV) @ W - intercept_``."""
        self._check_fitted()
        k = self.classes_.shape[0]
        starts = np.concatenate([[0], np.cumsum(self.n_support_)])
        W = np.zeros((self.support_vectors_.shape[0], k * (k - 1) // 2))
        for p, (i, j) in enumerate(class_pairs(k)):
            si, sj = slice(starts[i], starts[i + 1]), slice(starts[j], starts[j + 1])
            W[si, p] = self.dual_coef_[j - 1, si]
            W[sj, p] = self.dual_coef_[i, sj]
        return W

    def standardise(self, X) -> np.ndarray:
        """Inputs in the model's standardised space: ``(X - mean_) / scale_``."""
        self._check_fitted()
        X = self._check_X(X, fitting=False)
        return (X - self.mean_) / self.scale_

    def kernel_matrix(self, Xs) -> np.ndarray:
        """Kernel between standardised inputs Xs (n, d) and the support vectors: (n, n_SV)."""
        self._check_fitted()
        dot = Xs @ self.support_vectors_.T
        if self.kernel == "linear":
            return dot
        if self.kernel == "poly":
            return (self.gamma_ * dot + self.coef0) ** int(self.degree)
        sq = (Xs * Xs).sum(axis=1)[:, None] + (self.support_vectors_**2).sum(axis=1)[None, :] - 2.0 * dot
        return np.exp(-self.gamma_ * np.maximum(sq, 0.0))

    def decision_function(self, X) -> np.ndarray:
        """Pairwise decision values (n, n_pairs) in LIBSVM's pair order (``pairs_``)."""
        Xs = self.standardise(X)
        return self.kernel_matrix(Xs) @ self._W - self.intercept_

    def _check_probability(self) -> None:
        self._check_fitted()
        if self.probA_ is None:
            raise NotFittedError(
                "This LibsvmClassifier was fitted with probability=False; refit with "
                "probability=True to use predict_proba."
            )

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities (n, k), columns in ``classes_`` order; equals LIBSVM's ``-b 1``."""
        self._check_probability()
        r = pairwise_probabilities(self.decision_function(X), self.probA_, self.probB_)
        return pairwise_coupling(r, self.classes_.shape[0])

    def predict(self, X) -> np.ndarray:
        """Class per sample, as LIBSVM's ``svm_predict``: with probability=True the ``-b 1``
        label (argmax of the probabilities), otherwise one-vs-one voting (ties to the lower
        class index)."""
        if self.probA_ is not None:
            return self.classes_[np.argmax(self.predict_proba(X), axis=1)]
        return self.classes_[self.vote(self.decision_function(X))]

    def vote(self, decision) -> np.ndarray:
        """LIBSVM's one-vs-one vote: class index per row of a (n, n_pairs) decision array."""
        decision = np.asarray(decision)
        k = self.classes_.shape[0]
        votes = np.zeros((decision.shape[0], k), dtype=np.int64)
        rows = np.arange(decision.shape[0])
        for p, (i, j) in enumerate(self.pairs_):
            winner = np.where(decision[:, p] > 0, i, j)
            np.add.at(votes, (rows, winner), 1)
        return np.argmax(votes, axis=1)

    def predict_proba_libsvm(self, X) -> np.ndarray:
        """Reference path: probabilities from LIBSVM's own ``svm_predict(..., '-b 1')``."""
        from libsvm import svmutil

        self._check_probability()
        Xs = self.standardise(X)
        model = self.libsvm_model()
        set_libsvm_threads(int(self.n_threads))
        _, _, values = svmutil.svm_predict(np.zeros(Xs.shape[0]), sparse.csr_matrix(Xs), model, "-b 1 -q")
        values = np.asarray(values, dtype=np.float64).reshape(Xs.shape[0], -1)
        order = np.argsort(np.array(model.get_labels()))
        return values[:, order]

    def predict_libsvm(self, X) -> np.ndarray:
        """Reference path: labels from LIBSVM's own ``svm_predict`` (``-b 1`` when trained with
        probabilities, voting otherwise)."""
        from libsvm import svmutil

        Xs = self.standardise(X)
        options = "-b 1 -q" if self.probA_ is not None else "-q"
        set_libsvm_threads(int(self.n_threads))
        labels, _, _ = svmutil.svm_predict(np.zeros(Xs.shape[0]), sparse.csr_matrix(Xs), self.libsvm_model(), options)
        return self.classes_[np.asarray(labels, dtype=np.int64)]

    def libsvm_model(self):
        """The LIBSVM ``svm_model`` (rebuilt from the stored arrays after loading)."""
        self._check_fitted()
        model = getattr(self, "_libsvm_model", None)
        if model is None:
            model = self._rebuild_libsvm_model()
            self._libsvm_model = model
        return model

    def _rebuild_libsvm_model(self):
        """Write the model in LIBSVM's text format with round-trip float precision and load it."""
        from libsvm import svmutil

        k = self.classes_.shape[0]
        lines = [
            "svm_type c_svc",
            f"kernel_type {_KERNEL_FILE_NAMES[self.kernel]}",
        ]
        if self.kernel == "poly":
            lines.append(f"degree {int(self.degree)}")
        if self.kernel in ("poly", "rbf"):
            lines.append(f"gamma {self.gamma_!r}")
        if self.kernel == "poly":
            lines.append(f"coef0 {float(self.coef0)!r}")
        lines += [
            f"nr_class {k}",
            f"total_sv {self.support_vectors_.shape[0]}",
            "rho " + " ".join(repr(float(v)) for v in self.intercept_),
            "label " + " ".join(str(c) for c in range(k)),
        ]
        if self.probA_ is not None:
            lines += [
                "probA " + " ".join(repr(float(v)) for v in self.probA_),
                "probB " + " ".join(repr(float(v)) for v in self.probB_),
            ]
        lines += [
            "nr_sv " + " ".join(str(int(v)) for v in self.n_support_),
            "SV",
        ]
        for s in range(self.support_vectors_.shape[0]):
            coefs = " ".join(repr(float(v)) for v in self.dual_coef_[:, s])
            sv = self.support_vectors_[s]
            nz = np.flatnonzero(sv)
            nodes = " ".join(f"{i + 1}:{float(sv[i])!r}" for i in nz)
            lines.append(f"{coefs} {nodes}")
        fd, tmp = tempfile.mkstemp(prefix="tortoise-libsvm-", suffix=".model")
        try:
            with os.fdopen(fd, "w") as f:
                f.write("\n".join(lines) + "\n")
            model = svmutil.svm_load_model(tmp)
        finally:
            os.unlink(tmp)
        if model is None:
            raise RuntimeError("LibsvmClassifier: LIBSVM could not load the rebuilt model")
        return model

    # -- persistence ---------------------------------------------------------------------------

    def get_state(self) -> dict:
        """Plain-dict state (parameters + learned arrays) for :func:`classifiers.persistence.save_state`."""
        self._check_fitted()
        return {
            "state_version": _STATE_VERSION,
            "params": self.get_params(),
            "classes": self.classes_.tolist(),
            "classes_dtype": str(self.classes_.dtype),
            "n_features_in": int(self.n_features_in_),
            "mean": self.mean_.copy(),
            "scale": self.scale_.copy(),
            "gamma": float(self.gamma_),
            "support": self.support_.copy(),
            "support_vectors": self.support_vectors_.copy(),
            "n_support": self.n_support_.copy(),
            "dual_coef": self.dual_coef_.copy(),
            "intercept": self.intercept_.copy(),
            "probA": None if self.probA_ is None else self.probA_.copy(),
            "probB": None if self.probB_ is None else self.probB_.copy(),
            "seed": int(self.seed_),
        }

    @classmethod
    def from_state(cls, state: dict) -> "LibsvmClassifier":
        """Inverse of :meth:`get_state`."""
        if not isinstance(state, dict) or state.get("state_version") != _STATE_VERSION:
            got = state.get("state_version") if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"LibsvmClassifier state_version must be {_STATE_VERSION}; got {got!r}")
        model = cls(**state["params"])
        model._validate_params()
        dtype = state["classes_dtype"]
        if dtype == "object":
            classes = np.empty(len(state["classes"]), dtype=object)
            classes[:] = state["classes"]
        else:
            classes = np.array(state["classes"], dtype=dtype)
        model.classes_ = classes
        model.n_features_in_ = int(state["n_features_in"])
        model.mean_ = np.asarray(state["mean"], dtype=np.float64)
        model.scale_ = np.asarray(state["scale"], dtype=np.float64)
        model.gamma_ = float(state["gamma"])
        model.support_ = np.asarray(state["support"], dtype=np.int64)
        model.support_vectors_ = np.asarray(state["support_vectors"], dtype=np.float64)
        model.n_support_ = np.asarray(state["n_support"], dtype=np.int64)
        model.dual_coef_ = np.asarray(state["dual_coef"], dtype=np.float64)
        model.intercept_ = np.asarray(state["intercept"], dtype=np.float64)
        model.probA_ = None if state["probA"] is None else np.asarray(state["probA"], dtype=np.float64)
        model.probB_ = None if state["probB"] is None else np.asarray(state["probB"], dtype=np.float64)
        model.seed_ = int(state["seed"])
        model._libsvm_model = None
        model._refresh_derived()
        return model

    def save(self, path) -> None:
        """Save to ``path`` (versioned, atomic)."""
        save_state(path, _KIND, self.get_state())

    @classmethod
    def load(cls, path) -> "LibsvmClassifier":
        """Load a model written by :meth:`save`."""
        return cls.from_state(load_state(path, _KIND))

    def __getstate__(self):
        d = dict(self.__dict__)
        d.pop("_libsvm_model", None)  # ctypes structures do not pickle
        d.pop("_libsvm_problem", None)
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        if "support_vectors_" in d:
            self._libsvm_model = None
