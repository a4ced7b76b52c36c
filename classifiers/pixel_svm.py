"""Whole-image prediction with a fitted LIBSVM classifier, compiled to closed-form algebra.

Colour and texture are classified per pixel (300 000 pixels per 640x480 frame), so the kernel
expansion over support vectors is too slow. A degree-2 polynomial kernel is linear in quadratic
features, so every pairwise decision value collapses to

    f_p(z) = z^T A_p z + b_p^T z + c_p,       z = (x - mean_) / scale_,

with ``A_p = gamma^2 sum_s w_sp sv_s sv_s^T``, ``b_p = 2 gamma coef0 sum_s w_sp sv_s`` and
``c_p = coef0^2 sum_s w_sp - rho_p`` (``w`` = :meth:`LibsvmClassifier.pair_weights`). A linear
kernel (or a degree-1 polynomial) collapses to ``b_p^T z + c_p``. The cost per pixel is then
independent of the number of support vectors.

Probabilities follow LIBSVM's ``svm_predict_probability`` exactly: Platt sigmoids per pair
(:func:`classifiers.svm.pairwise_probabilities`, clipped to [1e-7, 1 - 1e-7]) and, for more than
two classes, the Wu-Lin-Weng coupling iteration of LIBSVM's ``multiclass_probability`` with its
per-sample stopping rule, here in a cache-friendly layout (one contiguous row per quantity, in
chunks of pixels, converged pixels dropped as they stop). The results equal LIBSVM's ``-b 1``
output to rounding (tested to 1e-6 against libsvm-official).
"""

from __future__ import annotations

import numpy as np

from classifiers.svm import LibsvmClassifier, class_pairs, pairwise_probabilities

__all__ = ["PixelSVM", "couple_pairwise"]

_CHUNK = 16384


def couple_pairwise(r_pairs: np.ndarray, n_classes: int, chunk: int = _CHUNK) -> np.ndarray:
    """LIBSVM's ``multiclass_probability`` for every row of ``r_pairs`` (n, n_pairs) at once.

    ``r_pairs[:, p]`` is ``r_ij`` for pair ``p = (i, j)`` in LIBSVM's order. Same updates in
    the same order as LIBSVM, each sample stopping when its error falls below ``0.005 / k``
    (at most ``max(100, k)`` sweeps); the divisions by ``1 + diff`` are multiplications by its
    reciprocal, so results differ from LIBSVM's in the last bits only. Samples are processed in
    cache-sized chunks; stopped samples are dropped once they are a quarter of a chunk.
    Returns (n, k) float64.
    """
    r_pairs = np.asarray(r_pairs, dtype=np.float64)
    k = int(n_classes)
    pairs = class_pairs(k)
    if k < 2 or r_pairs.ndim != 2 or r_pairs.shape[1] != len(pairs):
        raise ValueError(f"couple_pairwise: expected r_pairs of shape (n, {len(pairs)}) for {k} classes; got {r_pairs.shape}")
    n = r_pairs.shape[0]
    if k == 2:
        return np.column_stack([r_pairs[:, 0], 1.0 - r_pairs[:, 0]])
    out = np.empty((k, n))
    eps = 0.005 / k
    max_iter = max(100, k)
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        rt = r_pairs[start:stop].T  # (n_pairs, m)
        m = stop - start
        # rr[i][j] = r_ij = P(i | i or j)
        rr = [[None] * k for _ in range(k)]
        for q, (i, j) in enumerate(pairs):
            rr[i][j] = rt[q]
            rr[j][i] = 1.0 - rt[q]
        Q = np.zeros((k, k, m))
        for t in range(k):
            for j in range(k):
                if j != t:
                    Q[t, t] += rr[j][t] * rr[j][t]
            for j in range(t + 1, k):
                Q[t, j] = -rr[j][t] * rr[t][j]
                Q[j, t] = Q[t, j]
        p = np.full((k, m), 1.0 / k)
        index = np.arange(start, stop)  # samples still iterating (columns of Q, p)
        done = np.zeros(m, dtype=bool)  # stopped but not yet dropped from the arrays
        # LIBSVM recomputes Qp and pQp from p at every iteration "for numerical accuracy"; here
        # they are computed once and then carried by the sweep's own update formulas, which
        # agree to rounding (1e-16): only a sample whose error lies within rounding of eps could
        # stop one sweep earlier or later.
        Qp = Q[:, 0] * p[0]
        for j in range(1, k):
            Qp += Q[:, j] * p[j]
        pQp = p[0] * Qp[0]
        for t in range(1, k):
            pQp += p[t] * Qp[t]
        for _ in range(max_iter):
            err = np.abs(Qp[0] - pQp)
            for t in range(1, k):
                np.maximum(err, np.abs(Qp[t] - pQp), out=err)
            stopped = err < eps
            newly = stopped & ~done
            if newly.any():
                out[:, index[newly]] = p[:, newly]
                done |= newly
                n_done = int(done.sum())
                if n_done == done.size:
                    index = index[:0]
                    break
                if n_done * 4 >= done.size:  # drop stopped samples once they are a quarter
                    going = ~done
                    index, Q, p, Qp, pQp = index[going], Q[:, :, going], p[:, going], Qp[:, going], pQp[going]
                    done = np.zeros(index.size, dtype=bool)
            for t in range(k):
                Qtt = Q[t, t]
                diff = pQp - Qp[t]
                diff /= Qtt
                p[t] += diff
                inv = diff + 1.0
                np.reciprocal(inv, out=inv)
                # LIBSVM: pQp = (pQp + diff * (diff * Qtt + 2 Qp[t])) / (1 + diff) / (1 + diff)
                tmp = diff * Qtt
                tmp += 2.0 * Qp[t]
                tmp *= diff
                tmp += pQp
                tmp *= inv
                tmp *= inv
                pQp = tmp
                Qp += diff * Q[t]
                Qp *= inv
                p *= inv
            # samples that stopped keep iterating until dropped; their output is already written
        if index.size:  # reached max_iter (LIBSVM warns and returns p as it is)
            live = ~done
            out[:, index[live]] = p[:, live]
    return out.T


class PixelSVM:
    """A fitted :class:`~classifiers.svm.LibsvmClassifier` compiled for many-sample prediction.

    Supports linear kernels and polynomial kernels of degree 1 or 2. Use
    :meth:`predict_proba` on (n, d) samples or :meth:`predict_proba_image` on (H, W, d) feature
    images; columns follow ``classes_``.
    """

    def __init__(self, classifier: LibsvmClassifier):
        if not isinstance(classifier, LibsvmClassifier) or not hasattr(classifier, "support_vectors_"):
            raise ValueError("PixelSVM needs a fitted classifiers.svm.LibsvmClassifier")
        kernel, degree = classifier.kernel, int(classifier.degree)
        if not (kernel == "linear" or (kernel == "poly" and degree in (1, 2))):
            raise ValueError(
                f"PixelSVM compiles linear and degree-1/2 polynomial kernels only; got kernel={kernel!r}, degree={degree}"
            )
        W = classifier.pair_weights()  # (n_SV, P)
        sv = classifier.support_vectors_  # (n_SV, d), standardised space
        d = sv.shape[1]
        P = W.shape[1]
        rho = classifier.intercept_
        if kernel == "linear":
            A = None
            b = sv.T @ W  # (d, P)
            c = -rho
        else:
            g, c0 = float(classifier.gamma_), float(classifier.coef0)
            if degree == 1:
                A = None
                b = g * (sv.T @ W)
                c = c0 * W.sum(axis=0) - rho
            else:
                # A[p] = g^2 sum_s w_sp sv_s sv_s^T ; stored as (d, P * d) for one matrix product
                A = g * g * np.einsum("sp,si,sj->pij", W, sv, sv)
                b = 2.0 * g * c0 * (sv.T @ W)
                c = c0 * c0 * W.sum(axis=0) - rho
        self.classes_ = classifier.classes_
        self.n_features_in_ = d
        self.n_pairs_ = P
        self.mean_ = np.asarray(classifier.mean_, dtype=np.float64)
        self.inv_scale_ = 1.0 / np.asarray(classifier.scale_, dtype=np.float64)
        self.A_ = A
        self._A_stacked = None if A is None else np.ascontiguousarray(A.transpose(1, 0, 2).reshape(d, P * d))
        self.b_ = np.ascontiguousarray(b)
        self.c_ = np.asarray(c, dtype=np.float64)
        self.probA_ = np.asarray(classifier.probA_, dtype=np.float64)
        self.probB_ = np.asarray(classifier.probB_, dtype=np.float64)

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"PixelSVM: expected samples of shape (n, {self.n_features_in_}); got {X.shape}")
        return X

    def decision_function(self, X) -> np.ndarray:
        """(n, n_pairs) pairwise decision values, LIBSVM's pair order."""
        X = self._check(X)
        # one contiguous row per feature: all reductions below run over whole rows
        Zt = X.T - self.mean_[:, None]
        Zt *= self.inv_scale_[:, None]
        dec = self.b_.T @ Zt  # (P, n)
        dec += self.c_[:, None]
        if self._A_stacked is not None:
            d, n = Zt.shape
            Y = (self._A_stacked.T @ Zt).reshape(self.n_pairs_, d, n)  # Y[p, i] = (A_p z)_i
            Y *= Zt[None]
            dec += Y.sum(axis=1)
        return dec.T

    def predict_proba(self, X, chunk: int = _CHUNK) -> np.ndarray:
        """(n, k) class probabilities, equal to LIBSVM's ``-b 1`` output to rounding.

        Samples are processed in chunks of ``chunk`` so that every intermediate array stays in
        the CPU cache (the whole path is memory-bound otherwise).
        """
        X = self._check(X)
        k = len(self.classes_)
        out = np.empty((X.shape[0], k))
        for start in range(0, X.shape[0], chunk):
            part = X[start:start + chunk]
            r = pairwise_probabilities(self.decision_function(part), self.probA_, self.probB_)
            out[start:start + part.shape[0]] = couple_pairwise(r, k, chunk=chunk)
        return out

    def predict_proba_image(self, features: np.ndarray) -> np.ndarray:
        """(H, W, k) probabilities from an (H, W, d) feature image."""
        features = np.asarray(features)
        if features.ndim != 3 or features.shape[2] != self.n_features_in_:
            raise ValueError(
                f"PixelSVM: expected a feature image of shape (H, W, {self.n_features_in_}); got {features.shape}"
            )
        h, w, d = features.shape
        return self.predict_proba(features.reshape(h * w, d)).reshape(h, w, -1)
