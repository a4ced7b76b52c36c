"""Whole-image prediction with a fitted LIBSVM classifier, compiled to closed-form algebra.

Colour and texture are classified per pixel (300 000 pixels per 640x480 frame), so the kernel
expansion over support vectors is too slow. A degree-2 polynomial kernel is linear in quadratic
features, so every pairwise decision value collapses to

    f_p(z) = z^T A_p z + b_p^T z + c_p,       z = (x - mean_) / scale_,

with ``A_p = gamma^2 sum_s w_sp sv_s sv_s^T``, ``b_p = 2 gamma coef0 sum_s w_sp sv_s`` and
``c_p = coef0^2 sum_s w_sp - rho_p`` (``w`` = :meth:`LibsvmClassifier.pair_weights`). A linear
kernel (or a degree-1 polynomial) collapses to ``b_p^T z + c_p``. The cost per pixel is then
independent of the number of support vectors. Up to 10 features (colour, texture) it is a
compiled loop specialised for the number of features and pairs, fully unrolled so that the
standardised features of a vector of pixels stay in registers: ``c_p + sum_i z_i (b_pi +
sum_{j >= i} A'_pij z_j)`` (``A'`` the upper triangle, off-diagonal terms doubled), 54 fused
multiply-adds per pair and pixel for 9 features. Above that it is a matrix product (BLAS) per
block of pixels: the pair coefficients times ``[z, 1]`` for a linear kernel, or the stacked
``[A_p; b_p^T]`` times z followed by ``z^T (A_p z)`` for a quadratic one. All in float64.

Probabilities follow LIBSVM's ``svm_predict_probability`` exactly: Platt sigmoids per pair
(``r = 1 / (1 + exp(A f + B))``, the Platt parameters folded into the coefficients, clipped to
[1e-7, 1 - 1e-7]) and, for more than two classes, the Wu-Lin-Weng coupling iteration of
LIBSVM's ``multiclass_probability`` with its per-sample stopping rule. The loops are compiled
(:mod:`classifiers.jit`) with the pixel as the innermost index, so that blocks of pixels iterate
side by side in vector registers; three classes have an unrolled form. The results equal
LIBSVM's ``-b 1`` output to rounding (tested to 1e-6 against libsvm-official; 1e-15 measured).
"""

from __future__ import annotations

import numpy as np

from classifiers.fast_exp import exp_in_place
from classifiers.jit import jit
from classifiers.svm import LibsvmClassifier, class_pairs

__all__ = ["PixelSVM", "compilable", "couple_pairwise"]

_CHUNK = 32768  # pixels per chunk of predict_proba: its buffers (1.5 MB) stay in the L2 cache (16384: more calls, slower)
_BLOCK = 128  # pixels per block of the BLAS path: its stacked products stay in the L1 cache
_COUPLE_BLOCK = 64  # pixels iterated together by the coupling: a few vector registers wide
_MIN_PROB = 1e-7  # LIBSVM's min_prob in svm_predict_probability
_UNROLLED_MAX_FEATURES = 10  # up to this many features: the unrolled loop (above, LLVM stops unrolling it)
_UNROLLED_BLOCK = 256  # pixels standardised at a time by the unrolled loop (9 x 256 x 8 B in L1)


@jit
def _standardise(X, start, m, mean, inv_scale, z, nan):
    """``z[:, :m]`` = standardised rows ``start .. start + m`` of X (contiguous reads for
    feature-major X, the feature images' layout), and ``nan[:m]`` = 0 for a row whose features
    are all finite, NaN otherwise (added to its decision values, so that a non-finite feature
    gives NaN probabilities: an infinite one would otherwise give a clipped, finite one)."""
    d = X.shape[1]
    for b in range(m):
        nan[b] = 0.0
    for i in range(d):
        mu = mean[i]
        s = inv_scale[i]
        for b in range(m):
            v = (X[start + b, i] - mu) * s
            z[i, b] = v
            nan[b] += v * 0.0


def _make_unrolled_forms(D: int, P: int, QUADRATIC: bool):
    """The compiled decision-value loop for D features and P pairs (``D``, ``P``, ``QUADRATIC``
    are compile-time constants of the closure, so LLVM unrolls the sums over features)."""
    DD = D * D

    @jit(fma=True)
    def unrolled_forms(X, first, mean, inv_scale, quad, lin, const, out):
        """``out`` (P, n) = ``const_p + sum_i z_i (lin_pi + sum_{j >= i} quad_pij z_j)`` for the
        n rows of X from ``first`` on, ``quad`` (P D D,) the upper-triangular coefficients
        (off-diagonal doubled); NaN for rows with a non-finite feature."""
        n = out.shape[1]
        z = np.empty((D, _UNROLLED_BLOCK))
        nan = np.empty(_UNROLLED_BLOCK)
        for start in range(0, n, _UNROLLED_BLOCK):
            m = min(_UNROLLED_BLOCK, n - start)
            _standardise(X, first + start, m, mean, inv_scale, z, nan)
            for p in range(P):
                f = out[p, start:start + m]
                c = const[p]
                for b in range(m):  # vectorised over pixels; the loops over i and j unrolled
                    acc = c + nan[b]
                    for i in range(D):
                        t = lin[p * D + i]
                        if QUADRATIC:
                            for j in range(D):
                                if j >= i:
                                    t += quad[p * DD + i * D + j] * z[j, b]
                        acc += z[i, b] * t
                    f[b] = acc

    return unrolled_forms


_unrolled_forms_cache: dict = {}


def _unrolled_forms(d: int, n_pairs: int, quadratic: bool):
    """The unrolled loop for this shape, built once per process (compiled once per machine)."""
    key = (int(d), int(n_pairs), bool(quadratic))
    if key not in _unrolled_forms_cache:
        _unrolled_forms_cache[key] = _make_unrolled_forms(*key)
    return _unrolled_forms_cache[key]


@jit
def _linear_forms(X, first, mean, inv_scale, coef, out):
    """``out`` (P, n) = ``coef @ [z, 1]`` for the n rows of X from ``first`` on, in cache-sized
    blocks (linear kernels on more than ``_UNROLLED_MAX_FEATURES`` features)."""
    n = out.shape[1]
    d = X.shape[1]
    rows = np.empty((d + 1, _BLOCK))
    part = np.empty((coef.shape[0], _BLOCK))
    nan = np.empty(_BLOCK)
    for start in range(0, n, _BLOCK):
        m = min(_BLOCK, n - start)
        _standardise(X, first + start, m, mean, inv_scale, rows, nan)
        for b in range(m):
            rows[d, b] = 1.0 + nan[b]  # NaN for a row with a non-finite feature
        if m == _BLOCK:
            np.dot(coef, rows, part)
            out[:, start:start + m] = part
        else:
            out[:, start:start + m] = np.dot(coef, np.ascontiguousarray(rows[:, :m]))


@jit
def _stacked_quadratic_forms(X, first, mean, inv_scale, stack, const, out):
    """``out`` (P, n) = ``const_p + b_p^T z + z^T A_p z`` for the n rows of X from ``first`` on,
    with ``stack`` =
    ``[A_0; ..; A_{P-1}; b_0^T; ..; b_{P-1}^T]`` ((P d + P, d)): one matrix product per block
    gives every ``A_p z`` and ``b_p^T z``, then ``z^T (A_p z)`` in one pass (quadratic kernels
    on more than ``_UNROLLED_MAX_FEATURES`` features; less memory traffic than the rows of all
    ``z_i z_j`` products)."""
    n = out.shape[1]
    d = X.shape[1]
    P = const.shape[0]
    z = np.empty((d, _BLOCK))
    y = np.empty((stack.shape[0], _BLOCK))
    nan = np.empty(_BLOCK)
    for start in range(0, n, _BLOCK):
        m = min(_BLOCK, n - start)
        _standardise(X, first + start, m, mean, inv_scale, z, nan)
        if m == _BLOCK:
            np.dot(stack, z, y)
        else:
            y[:, :m] = np.dot(stack, np.ascontiguousarray(z[:, :m]))
        for p in range(P):
            f = out[p, start:start + m]
            c = const[p]
            lin = P * d + p
            for b in range(m):
                f[b] = c + y[lin, b] + nan[b]
            for i in range(d):
                row = p * d + i
                for b in range(m):
                    f[b] += z[i, b] * y[row, b]


@jit
def _clipped_sigmoid(e):
    """LIBSVM's pairwise probability ``1 / (1 + exp(A f + B))`` clipped to [1e-7, 1 - 1e-7], from
    ``e = exp(A f + B)`` (an overflow to inf gives 0, then the clip, as LIBSVM's
    overflow-avoiding branch gives; NaN stays NaN)."""
    return min(max(1.0 / (1.0 + e), _MIN_PROB), 1.0 - _MIN_PROB)


@jit
def _sigmoid_from_exp(e, r):
    """``r`` = :func:`_clipped_sigmoid` of every entry of ``e``."""
    for q in range(e.shape[0]):
        for b in range(e.shape[1]):
            r[q, b] = _clipped_sigmoid(e[q, b])


@jit
def _two_classes_from_exp(e, out):
    """``out`` (2, n) = (r, 1 - r) with r = :func:`_clipped_sigmoid` of ``e`` (1, n): two
    classes need no coupling (one pass instead of a sigmoid pass, a copy and a subtraction)."""
    for b in range(e.shape[1]):
        r = _clipped_sigmoid(e[0, b])
        out[0, b] = r
        out[1, b] = 1.0 - r


@jit(fma=True)
def _couple3(x, from_exp, out):
    """LIBSVM's ``multiclass_probability`` for three classes, into ``out`` (3, n), from ``x``
    (3, n) of the pairs (0, 1), (0, 2), (1, 2): either the pairwise probabilities r_ij, or
    (``from_exp``) ``exp(A f + B)``, turned into LIBSVM's clipped sigmoid ``1 / (1 + x)`` here.

    The same updates in the same order as LIBSVM's loop, unrolled for k = 3 and run on
    ``_COUPLE_BLOCK`` samples side by side (vectorised); a sample whose error is below
    ``0.005 / 3`` stops: its step becomes exactly 0 (``diff = 0``, ``1 / (1 + diff) = 1``) while
    the rest of its block iterates. Divisions by ``Q_tt`` and by ``1 + diff`` are
    multiplications by reciprocals, and products are summed by fused multiply-adds (last-bit
    differences from LIBSVM only; the fused form is 9 % faster).
    """
    n = x.shape[1]
    B = _COUPLE_BLOCK
    eps = 0.005 / 3
    third = 1.0 / 3
    st = np.empty((13, B))
    Q00, Q11, Q22, Q01, Q02, Q12, i00, i11, i22, p0, p1, p2, act = st
    for start in range(0, n, B):
        m = min(B, n - start)
        for b in range(m):
            r01 = x[0, start + b]
            r02 = x[1, start + b]
            r12 = x[2, start + b]
            if from_exp:
                r01 = _clipped_sigmoid(r01)
                r02 = _clipped_sigmoid(r02)
                r12 = _clipped_sigmoid(r12)
            r10 = 1.0 - r01
            r20 = 1.0 - r02
            r21 = 1.0 - r12
            # LIBSVM: Q_tt = sum_{j != t} r_jt^2, Q_tj = -r_jt r_tj
            q00 = r10 * r10 + r20 * r20
            q11 = r01 * r01 + r21 * r21
            q22 = r02 * r02 + r12 * r12
            Q00[b] = q00
            Q11[b] = q11
            Q22[b] = q22
            Q01[b] = -r10 * r01
            Q02[b] = -r20 * r02
            Q12[b] = -r21 * r12
            i00[b] = 1.0 / q00
            i11[b] = 1.0 / q11
            i22[b] = 1.0 / q22
            p0[b] = third
            p1[b] = third
            p2[b] = third
            act[b] = 1.0
        for _ in range(100):  # LIBSVM's max_iter = max(100, k)
            # LIBSVM's stopping test on Qp and pQp recomputed from p; a block whose samples
            # have all stopped ends before the (then useless) update pass
            going = 0
            for b in range(m):
                P0 = p0[b]
                P1 = p1[b]
                P2 = p2[b]
                Qp0 = Q00[b] * P0 + Q01[b] * P1 + Q02[b] * P2
                Qp1 = Q01[b] * P0 + Q11[b] * P1 + Q12[b] * P2
                Qp2 = Q02[b] * P0 + Q12[b] * P1 + Q22[b] * P2
                pQp = P0 * Qp0 + P1 * Qp1 + P2 * Qp2
                err = max(abs(Qp0 - pQp), max(abs(Qp1 - pQp), abs(Qp2 - pQp)))
                a = act[b] if err >= eps else 0.0
                act[b] = a
                going |= a != 0.0
            if going == 0:
                break
            for b in range(m):
                q00 = Q00[b]
                q11 = Q11[b]
                q22 = Q22[b]
                q01 = Q01[b]
                q02 = Q02[b]
                q12 = Q12[b]
                a = act[b]
                P0 = p0[b]
                P1 = p1[b]
                P2 = p2[b]
                Qp0 = q00 * P0 + q01 * P1 + q02 * P2
                Qp1 = q01 * P0 + q11 * P1 + q12 * P2
                Qp2 = q02 * P0 + q12 * P1 + q22 * P2
                pQp = P0 * Qp0 + P1 * Qp1 + P2 * Qp2
                # t = 0
                diff = (pQp - Qp0) * i00[b] * a
                P0 += diff
                inv = 1.0 / (1.0 + diff)
                pQp = (pQp + diff * (diff * q00 + 2.0 * Qp0)) * inv * inv
                Qp0 = (Qp0 + diff * q00) * inv
                Qp1 = (Qp1 + diff * q01) * inv
                Qp2 = (Qp2 + diff * q02) * inv
                P0 *= inv
                P1 *= inv
                P2 *= inv
                # t = 1
                diff = (pQp - Qp1) * i11[b] * a
                P1 += diff
                inv = 1.0 / (1.0 + diff)
                pQp = (pQp + diff * (diff * q11 + 2.0 * Qp1)) * inv * inv
                Qp0 = (Qp0 + diff * q01) * inv
                Qp1 = (Qp1 + diff * q11) * inv
                Qp2 = (Qp2 + diff * q12) * inv
                P0 *= inv
                P1 *= inv
                P2 *= inv
                # t = 2 (Qp and pQp are recomputed from p at the next iteration)
                diff = (pQp - Qp2) * i22[b] * a
                P2 += diff
                inv = 1.0 / (1.0 + diff)
                p0[b] = P0 * inv
                p1[b] = P1 * inv
                p2[b] = P2 * inv
        for b in range(m):
            nan = (Q00[b] + Q11[b] + Q22[b]) * 0.0  # NaN where an input was NaN (+0 otherwise)
            out[0, start + b] = p0[b] + nan
            out[1, start + b] = p1[b] + nan
            out[2, start + b] = p2[b] + nan


@jit(fma=True)
def _couple_general(r, k, pair_i, pair_j, out):
    """LIBSVM's ``multiclass_probability`` for any k from ``r`` (n_pairs, n) (clipped r_ij of
    the pairs ``(pair_i[q], pair_j[q])``) into ``out`` (k, n).

    LIBSVM's loop with the sample as the innermost index, ``_COUPLE_BLOCK`` samples side by
    side, a stopped sample's steps exactly 0 (as in :func:`_couple3`); at most
    ``max(100, k)`` sweeps.
    """
    n = r.shape[1]
    B = _COUPLE_BLOCK
    eps = 0.005 / k
    max_iter = max(100, k)
    rr = np.empty((k, k, B))
    Q = np.empty((k, k, B))
    iQ = np.empty((k, B))
    p = np.empty((k, B))
    Qp = np.empty((k, B))
    pQp = np.empty(B)
    act = np.empty(B)
    diff = np.empty(B)
    inv = np.empty(B)
    for start in range(0, n, B):
        m = min(B, n - start)
        for q in range(pair_i.shape[0]):
            i = pair_i[q]
            j = pair_j[q]
            for b in range(m):
                v = r[q, start + b]
                rr[i, j, b] = v
                rr[j, i, b] = 1.0 - v
        for t in range(k):
            for b in range(m):
                Q[t, t, b] = 0.0
                p[t, b] = 1.0 / k
            for j in range(k):
                if j != t:
                    for b in range(m):
                        Q[t, t, b] += rr[j, t, b] * rr[j, t, b]
            for j in range(t + 1, k):
                for b in range(m):
                    v = -rr[j, t, b] * rr[t, j, b]
                    Q[t, j, b] = v
                    Q[j, t, b] = v
            for b in range(m):
                iQ[t, b] = 1.0 / Q[t, t, b]
        for b in range(m):
            act[b] = 1.0
        for _ in range(max_iter):
            for b in range(m):
                pQp[b] = 0.0
            for t in range(k):
                for b in range(m):
                    Qp[t, b] = 0.0
                for j in range(k):
                    for b in range(m):
                        Qp[t, b] += Q[t, j, b] * p[j, b]
                for b in range(m):
                    pQp[b] += p[t, b] * Qp[t, b]
            for b in range(m):
                diff[b] = 0.0
            for t in range(k):
                for b in range(m):
                    diff[b] = max(diff[b], abs(Qp[t, b] - pQp[b]))
            going = 0
            for b in range(m):
                a = act[b] if diff[b] >= eps else 0.0
                act[b] = a
                going |= a != 0.0
            if going == 0:
                break
            for t in range(k):
                for b in range(m):
                    d = (pQp[b] - Qp[t, b]) * iQ[t, b] * act[b]
                    diff[b] = d
                    p[t, b] += d
                    iv = 1.0 / (1.0 + d)
                    inv[b] = iv
                    pQp[b] = (pQp[b] + d * (d * Q[t, t, b] + 2.0 * Qp[t, b])) * iv * iv
                for j in range(k):
                    for b in range(m):
                        Qp[j, b] = (Qp[j, b] + diff[b] * Q[t, j, b]) * inv[b]
                        p[j, b] *= inv[b]
        for b in range(m):
            pQp[b] = 0.0
        for t in range(k):
            for b in range(m):
                pQp[b] += Q[t, t, b]
        for t in range(k):
            for b in range(m):
                out[t, start + b] = p[t, b] + pQp[b] * 0.0  # NaN where an input was NaN


def _pair_arrays(k: int) -> tuple[np.ndarray, np.ndarray]:
    pairs = np.array(class_pairs(k), dtype=np.int64).reshape(-1, 2)
    return np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])


def couple_pairwise(r_pairs: np.ndarray, n_classes: int) -> np.ndarray:
    """LIBSVM's ``multiclass_probability`` for every row of ``r_pairs`` (n, n_pairs) at once.

    ``r_pairs[:, p]`` is ``r_ij`` for pair ``p = (i, j)`` in LIBSVM's order. Same updates in
    the same order as LIBSVM, each sample stopping when its error falls below ``0.005 / k``
    (at most ``max(100, k)`` sweeps), so results differ from LIBSVM's in the last bits only.
    Returns (n, k) float64.
    """
    r_pairs = np.asarray(r_pairs, dtype=np.float64)
    k = int(n_classes)
    pairs = class_pairs(k)
    if k < 2 or r_pairs.ndim != 2 or r_pairs.shape[1] != len(pairs):
        raise ValueError(f"r_pairs must be (n, {len(pairs)}) for {k} classes; got shape {r_pairs.shape}")
    out = np.empty((k, r_pairs.shape[0]))
    rt = np.ascontiguousarray(r_pairs.T)
    if k == 2:
        out[0] = rt[0]
        np.subtract(1.0, rt[0], out=out[1])
    elif k == 3:
        _couple3(rt, False, out)
    else:
        _couple_general(rt, k, *_pair_arrays(k), out)
    return out.T


def compilable(kernel: str, degree: int) -> bool:
    """Whether :class:`PixelSVM` can compile an SVM with this kernel: linear, or polynomial of
    degree 1 or 2 (the degree only matters for ``"poly"``)."""
    return kernel == "linear" or (kernel == "poly" and int(degree) in (1, 2))


class PixelSVM:
    """A fitted :class:`~classifiers.svm.LibsvmClassifier` compiled for many-sample prediction.

    Supports linear kernels and polynomial kernels of degree 1 or 2. Use
    :meth:`predict_proba` on (n, d) samples or :meth:`predict_proba_image` on (H, W, d) feature
    images; columns follow ``classes_``. A sample with a non-finite feature (sky, a range hole)
    gets NaN probabilities, whatever its other features.
    """

    def __init__(self, classifier: LibsvmClassifier):
        if not isinstance(classifier, LibsvmClassifier) or not hasattr(classifier, "support_vectors_"):
            raise ValueError(f"classifier must be a fitted classifiers.svm.LibsvmClassifier; got {classifier!r}")
        kernel, degree = classifier.kernel, int(classifier.degree)
        if not compilable(kernel, degree):
            raise ValueError(
                f"classifier kernel must be linear or degree-1/2 polynomial (compiled); got kernel={kernel!r}, degree={degree}"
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
                A = g * g * np.einsum("sp,si,sj->pij", W, sv, sv)  # A[p] = g^2 sum_s w_sp sv_s sv_s^T
                b = 2.0 * g * c0 * (sv.T @ W)
                c = c0 * c0 * W.sum(axis=0) - rho
        self.classes_ = classifier.classes_
        self.n_features_in_ = d
        self.n_pairs_ = P
        self.mean_ = np.asarray(classifier.mean_, dtype=np.float64)
        self.inv_scale_ = 1.0 / np.asarray(classifier.scale_, dtype=np.float64)
        self.A_ = A
        self.b_ = np.ascontiguousarray(b)
        self.c_ = np.asarray(c, dtype=np.float64)
        self.probA_ = np.asarray(classifier.probA_, dtype=np.float64)
        self.probB_ = np.asarray(classifier.probB_, dtype=np.float64)
        # up to 10 features: the unrolled loop, with the coefficients as flat arrays
        self._unrolled = d <= _UNROLLED_MAX_FEATURES
        if self._unrolled:
            upper = np.zeros((P, d, d)) if A is None else np.triu(2.0 * A) - A * np.eye(d)
            lin = self.b_.T
            self._flat = tuple(np.ascontiguousarray(a).ravel() for a in (upper, lin, self.c_))
            self._platt_flat = tuple(np.ascontiguousarray(a).ravel() for a in (
                upper * self.probA_[:, None, None], lin * self.probA_[:, None], self.c_ * self.probA_ + self.probB_))
        elif A is None:  # f = coef @ [z, 1]; Platt's A f + B folded in: the same product gives its argument
            self._coef = np.ascontiguousarray(np.concatenate([self.b_.T, self.c_[:, None]], axis=1))
            platt = self._coef * self.probA_[:, None]
            platt[:, d] += self.probB_
            self._platt_coef = np.ascontiguousarray(platt)
        else:  # the stacked form [A_p; b_p^T]
            self._stack = np.ascontiguousarray(np.concatenate([A.reshape(P * d, d), self.b_.T], axis=0))
            self._platt_stack = np.ascontiguousarray(np.concatenate(
                [(A * self.probA_[:, None, None]).reshape(P * d, d), self.b_.T * self.probA_[:, None]], axis=0))
            self._platt_const = self.c_ * self.probA_ + self.probB_

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"X must be (n, {self.n_features_in_}); got shape {X.shape}")
        return X

    def decision_function(self, X) -> np.ndarray:
        """(n, n_pairs) pairwise decision values, LIBSVM's pair order."""
        X = self._check(X)
        out = np.empty((self.n_pairs_, X.shape[0]))
        self._forms(X, False, out)
        return out.T

    def _forms(self, X, platt: bool, out, first: int = 0) -> None:
        """``out`` (P, n) = decision values f (or Platt's ``A f + B``) of the n rows of X from
        ``first`` on. X is passed whole rather than sliced: a slice of a feature-major image
        loses its known layout for the compiled loop (1.4x slower measured)."""
        if self._unrolled:
            kernel = _unrolled_forms(self.n_features_in_, self.n_pairs_, self.A_ is not None)
            kernel(X, first, self.mean_, self.inv_scale_, *(self._platt_flat if platt else self._flat), out)
        elif self.A_ is None:
            _linear_forms(X, first, self.mean_, self.inv_scale_, self._platt_coef if platt else self._coef, out)
        else:
            stack, const = (self._platt_stack, self._platt_const) if platt else (self._stack, self.c_)
            _stacked_quadratic_forms(X, first, self.mean_, self.inv_scale_, stack, const, out)

    def predict_proba(self, X, chunk: int = _CHUNK) -> np.ndarray:
        """(n, k) class probabilities, equal to LIBSVM's ``-b 1`` output to rounding.

        Samples are processed in chunks of ``chunk`` so that every intermediate array stays in
        the CPU cache (the whole path is memory-bound otherwise).
        """
        return self._predict_proba_t(self._check(X), chunk).T

    def _predict_proba_t(self, X: np.ndarray, chunk: int = _CHUNK) -> np.ndarray:
        """(k, n) probabilities of the rows of X (one contiguous row per class)."""
        out = np.empty((len(self.classes_), X.shape[0]))
        for start, proba in self.iter_proba_chunks(X, chunk):
            out[:, start:start + proba.shape[1]] = proba
        return out

    def iter_proba_chunks(self, X, chunk: int = _CHUNK):
        """Yield ``(start, proba)`` for consecutive chunks of the rows of X: ``proba`` (k, m)
        holds the probabilities of rows ``start .. start + m`` (one row per class).

        For consumers that reduce the probabilities right away (per-patch likelihoods), so that
        nothing of the size of the image is written; ``proba`` is a buffer reused for the next
        chunk (copy it to keep it).
        """
        X = self._check(X)
        if int(chunk) != chunk or chunk < 1:
            raise ValueError(f"chunk must be a positive integer; got {chunk}")
        k = len(self.classes_)
        n = X.shape[0]
        if n == 0:
            return
        if X.dtype not in (np.float32, np.float64):
            X = X.astype(np.float64)
        chunk = int(min(chunk, n))
        e = np.empty((self.n_pairs_, chunk))
        r = np.empty_like(e) if k > 3 else None
        out = np.empty((k, chunk))
        pair_i, pair_j = _pair_arrays(k)
        bits = np.empty(self.n_pairs_ * chunk, dtype=np.int64)  # exp_in_place's scratch
        for start in range(0, n, chunk):
            m = min(chunk, n - start)
            if m < chunk:  # the last chunk: buffers of its own size (contiguous, as the others)
                e, out = np.empty((self.n_pairs_, m)), np.empty((k, m))
                r = np.empty_like(e) if k > 3 else None
            # Platt's A f + B in the same product, then its exp (compiled: numpy's is scalar on AVX2)
            self._forms(X, True, e, start)
            exp_in_place(e.reshape(-1), bits)
            if k == 3:
                _couple3(e, True, out)
            elif k == 2:
                _two_classes_from_exp(e, out)
            else:
                _sigmoid_from_exp(e, r)
                _couple_general(r, k, pair_i, pair_j, out)
            yield start, out

    def predict_proba_image(self, features: np.ndarray) -> np.ndarray:
        """(H, W, k) probabilities from an (H, W, d) feature image."""
        features = np.asarray(features)
        if features.ndim != 3 or features.shape[2] != self.n_features_in_:
            raise ValueError(
                f"features must be a feature image (H, W, {self.n_features_in_}); got shape {features.shape}"
            )
        h, w, d = features.shape
        return self.predict_proba(features.reshape(h * w, d)).reshape(h, w, -1)
