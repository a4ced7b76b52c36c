"""Whole-image prediction with a fitted LIBSVM classifier, compiled to closed-form algebra.

Colour and texture are classified per pixel (300 000 pixels per 640x480 frame), so the kernel
expansion over support vectors is too slow. A degree-2 polynomial kernel is linear in quadratic
features, so every pairwise decision value collapses to

    f_p(z) = z^T A_p z + b_p^T z + c_p,       z = (x - mean_) / scale_,

with ``A_p = gamma^2 sum_s w_sp sv_s sv_s^T``, ``b_p = 2 gamma coef0 sum_s w_sp sv_s`` and
``c_p = coef0^2 sum_s w_sp - rho_p`` (``w`` = :meth:`LibsvmClassifier.pair_weights`). A linear
kernel (or a degree-1 polynomial) collapses to ``b_p^T z + c_p``. The cost per pixel is then
independent of the number of support vectors: one matrix product of the pair coefficients with
the rows ``[z, 1, z_i z_j (i <= j)]``, in float64.

Probabilities follow LIBSVM's ``svm_predict_probability`` exactly: Platt sigmoids per pair
(``r = 1 / (1 + exp(A f + B))``, the Platt parameters folded into the coefficients, clipped to
[1e-7, 1 - 1e-7]) and, for more than two classes, the Wu-Lin-Weng coupling iteration of
LIBSVM's ``multiclass_probability`` with its per-sample stopping rule, here in a cache-friendly
layout (one contiguous row per quantity, in chunks of pixels, stopped pixels dropped as they
stop; three classes have an unrolled, unnormalised form). The results equal LIBSVM's ``-b 1``
output to rounding (tested to 1e-6 against libsvm-official; 1e-15 measured).
"""

from __future__ import annotations

import numpy as np

from classifiers.svm import LibsvmClassifier, class_pairs

__all__ = ["PixelSVM", "couple_pairwise"]

_CHUNK = 16384  # pixels per coupling chunk: its ~14 rows of float64 stay in a 2 MB L2 cache
_DECISION_CHUNK = 4096  # pixels per decision-value block: the quadratic rows stay in cache
_MIN_PROB = 1e-7  # LIBSVM's min_prob in svm_predict_probability


def _couple3(r01, r02, r12, out, max_iter: int = 100) -> None:
    """LIBSVM's ``multiclass_probability`` for three classes, on contiguous rows, into ``out`` (3, m).

    Same fixed-point updates in the same order as LIBSVM, carried in unnormalised form: with
    ``p = u / S`` (``S = sum u``), ``w = Q u`` and ``z = u^T Q u``, LIBSVM's step for class t,
    ``diff = (pQp - Qp_t) / Q_tt``, ``p_t += diff``, ``p /= 1 + diff`` becomes
    ``delta = (z / S - w_t) / Q_tt`` added to ``u_t`` and ``S`` (``delta = diff * S``), with
    ``w_j += delta Q_jt`` (j != t), ``w_t = z / S`` and ``z += delta (z / S + w_t)`` (the
    identities LIBSVM's own update reduces to, since ``Qp_t + diff Q_tt = pQp``): the same
    numbers without the per-step normalisation of every quantity. LIBSVM's stopping test
    ``max_t |Qp_t - pQp| < 0.005 / k`` is ``max_t |w_t - z / S| < 0.005 / k * S``. A sample
    that stops is frozen (its ``1 / Q_tt`` set to 0, so every later step adds exactly 0);
    once half the working set has stopped, it is written out and the rest compacted.
    Agrees with LIBSVM's own loop to about 1e-15.
    """
    m = r01.shape[0]
    eps = 0.005 / 3
    # the working set, one row per quantity (Q_tt itself is only needed through 1 / Q_tt)
    st = np.empty((14, m))
    Q01, Q02, Q12, i00, i11, i22, w0, w1, w2, u0, u1, u2, S, z = st
    Q00, Q11, Q22 = diag = np.empty((3, m))
    t1 = np.empty(m)
    t2 = np.empty(m)
    # LIBSVM's Q: Q_tt = sum_{j != t} r_jt^2, Q_tj = -r_jt r_tj (r_10 = 1 - r_01, ...)
    np.subtract(1.0, r01, out=t1)
    np.multiply(t1, t1, out=Q00)
    np.multiply(t1, r01, out=Q01)
    np.subtract(1.0, r02, out=t1)
    np.multiply(t1, t1, out=t2)
    Q00 += t2
    np.multiply(t1, r02, out=Q02)
    np.multiply(r01, r01, out=Q11)
    np.subtract(1.0, r12, out=t1)
    np.multiply(t1, t1, out=t2)
    Q11 += t2
    np.multiply(t1, r12, out=Q12)
    np.multiply(r02, r02, out=Q22)
    np.multiply(r12, r12, out=t2)
    Q22 += t2
    np.negative(st[0:3], out=st[0:3])
    np.reciprocal(diag, out=st[3:6])
    # LIBSVM starts from p = 1/k: u = 1, S = 3
    np.add(Q00, Q01, out=w0)
    w0 += Q02
    np.add(Q01, Q11, out=w1)
    w1 += Q12
    np.add(Q02, Q12, out=w2)
    w2 += Q22
    st[9:12] = 1.0
    S[:] = 3.0
    np.add(w0, w1, out=z)
    z += w2
    index = None  # columns of ``out`` of the working set (None: all, in order)

    def write_out(u0, u1, u2, S):
        target = out if index is None else np.empty((3, S.shape[0]))
        np.divide(u0, S, out=target[0])
        np.divide(u1, S, out=target[1])
        np.divide(u2, S, out=target[2])
        if index is not None:
            out[:, index] = target

    zs = np.empty(m)  # z / S = pQp / sum(p) ... = LIBSVM's pQp times S
    for _ in range(max_iter):
        mm = st.shape[1]
        e, f, zs = t1[:mm], t2[:mm], zs[:mm]
        # LIBSVM's test max_t |Qp_t - pQp| < eps, i.e. max_t |w_t - z / S| < eps S
        np.divide(z, S, out=zs)
        np.subtract(w0, zs, out=e)
        np.abs(e, out=e)
        for w in (w1, w2):
            np.subtract(w, zs, out=f)
            np.abs(f, out=f)
            np.maximum(e, f, out=e)
        np.multiply(S, eps, out=f)
        stopped = e < f
        n_stopped = int(np.count_nonzero(stopped))
        if n_stopped == mm:
            write_out(u0, u1, u2, S)
            return
        if 2 * n_stopped >= mm:  # write everyone out (the stopped are final), keep the others
            write_out(u0, u1, u2, S)
            going = ~stopped
            index = np.flatnonzero(going) if index is None else index[going]
            st = np.compress(going, st, axis=1)
            Q01, Q02, Q12, i00, i11, i22, w0, w1, w2, u0, u1, u2, S, z = st
            zs = zs[going]
            mm = st.shape[1]
            e, f = t1[:mm], t2[:mm]
        elif n_stopped:  # freeze: every later update of these samples adds exactly 0
            for inv in (i00, i11, i22):
                np.copyto(inv, 0.0, where=stopped)
        delta = np.empty(mm)
        first = True
        for itt, wt, ut, Qa, wa, Qb, wb in ((i00, w0, u0, Q01, w1, Q02, w2),
                                            (i11, w1, u1, Q01, w0, Q12, w2),
                                            (i22, w2, u2, Q02, w0, Q12, w1)):
            if not first:
                np.divide(z, S, out=zs)
            first = False
            # delta = diff S with diff = (pQp - Qp_t) / Q_tt
            np.subtract(zs, wt, out=delta)
            delta *= itt
            ut += delta
            S += delta
            np.multiply(delta, Qa, out=e)
            wa += e
            np.multiply(delta, Qb, out=e)
            wb += e
            # LIBSVM: Qp_t <- (Qp_t + diff Q_tt) / (1 + diff) = pQp / (1 + diff), i.e. w_t <- z / S
            # (old z and S), and pQp <- (pQp + diff (pQp + Qp_t)) / (1 + diff)^2, i.e.
            # z <- z + delta (z / S + w_t)
            np.add(wt, zs, out=e)
            e *= delta
            z += e
            np.copyto(wt, zs)
    write_out(u0, u1, u2, S)  # reached max_iter (LIBSVM warns and returns p as it is)


def _couple_general(rt: np.ndarray, k: int, out: np.ndarray) -> None:
    """LIBSVM's ``multiclass_probability`` for any k on ``rt`` (n_pairs, m) into ``out`` (k, m).

    Same updates in the same order as LIBSVM, each sample stopping when its error falls below
    ``0.005 / k`` (at most ``max(100, k)`` sweeps); the divisions by ``1 + diff`` are
    multiplications by its reciprocal, so results differ from LIBSVM's in the last bits only.
    Stopped samples are dropped once they are a quarter of the chunk.
    """
    pairs = class_pairs(k)
    m = rt.shape[1]
    eps = 0.005 / k
    max_iter = max(100, k)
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
    index = np.arange(m)  # samples still iterating (columns of Q, p)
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
                return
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
    live = ~done  # reached max_iter (LIBSVM warns and returns p as it is)
    out[:, index[live]] = p[:, live]


def _couple_rows(rt: np.ndarray, k: int, out: np.ndarray) -> None:
    """Coupling of ``rt`` (n_pairs, m) contiguous rows into ``out`` (k, m)."""
    if k == 2:
        out[0] = rt[0]
        np.subtract(1.0, rt[0], out=out[1])
    elif k == 3:
        _couple3(rt[0], rt[1], rt[2], out)
    else:
        _couple_general(rt, k, out)


def couple_pairwise(r_pairs: np.ndarray, n_classes: int, chunk: int = _CHUNK) -> np.ndarray:
    """LIBSVM's ``multiclass_probability`` for every row of ``r_pairs`` (n, n_pairs) at once.

    ``r_pairs[:, p]`` is ``r_ij`` for pair ``p = (i, j)`` in LIBSVM's order. Same updates in
    the same order as LIBSVM, each sample stopping when its error falls below ``0.005 / k``
    (at most ``max(100, k)`` sweeps), so results differ from LIBSVM's in the last bits only.
    Samples are processed in cache-sized chunks of ``chunk``. Returns (n, k) float64.
    """
    r_pairs = np.asarray(r_pairs, dtype=np.float64)
    k = int(n_classes)
    pairs = class_pairs(k)
    if k < 2 or r_pairs.ndim != 2 or r_pairs.shape[1] != len(pairs):
        raise ValueError(f"couple_pairwise: expected r_pairs of shape (n, {len(pairs)}) for {k} classes; got {r_pairs.shape}")
    n = r_pairs.shape[0]
    out = np.empty((k, n))
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        _couple_rows(np.ascontiguousarray(r_pairs[start:stop].T), k, out[:, start:stop])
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
        # f = coef @ [z, 1, z_i z_j for i <= j] (z_i z_j twice for i < j: A is symmetric)
        rows = [self.b_.T, self.c_[:, None]]
        if A is not None:
            iu, ju = np.triu_indices(d)
            rows.append(A[:, iu, ju] * np.where(iu == ju, 1.0, 2.0))
        self._coef = np.ascontiguousarray(np.concatenate(rows, axis=1))  # (P, n_rows)
        # Platt's A f + B folded in: the same product gives the sigmoid's argument
        platt = self._coef * self.probA_[:, None]
        platt[:, d] += self.probB_
        self._platt_coef = np.ascontiguousarray(platt)

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"PixelSVM: expected samples of shape (n, {self.n_features_in_}); got {X.shape}")
        return X

    def _linear_forms(self, X: np.ndarray, coef: np.ndarray, out: np.ndarray, block=None) -> None:
        """``out`` (P, n) = coef @ [z, 1, z_i z_j] for the rows of X, in cache-sized blocks."""
        d = self.n_features_in_
        quadratic = self.A_ is not None
        n_rows = coef.shape[1]
        block = _DECISION_CHUNK if block is None else block
        if out.shape[1] < block:
            block = out.shape[1]
        buf = np.empty((n_rows, block))
        mean, inv_scale = self.mean_[:, None], self.inv_scale_[:, None]
        for start in range(0, X.shape[0], block):
            part = X[start:start + block]
            m = part.shape[0]
            rows = buf[:, :m]
            z = rows[:d]
            np.subtract(part.T, mean, out=z)
            z *= inv_scale
            rows[d] = 1.0
            if quadratic:
                o = d + 1
                for i in range(d):
                    np.multiply(z[i], z[i:], out=rows[o:o + d - i])
                    o += d - i
            np.matmul(coef, rows, out=out[:, start:start + m])

    def decision_function(self, X) -> np.ndarray:
        """(n, n_pairs) pairwise decision values, LIBSVM's pair order."""
        X = self._check(X)
        out = np.empty((self.n_pairs_, X.shape[0]))
        self._linear_forms(X, self._coef, out)
        return out.T

    def predict_proba(self, X, chunk: int = _CHUNK) -> np.ndarray:
        """(n, k) class probabilities, equal to LIBSVM's ``-b 1`` output to rounding.

        Samples are processed in chunks of ``chunk`` so that every intermediate array stays in
        the CPU cache (the whole path is memory-bound otherwise).
        """
        return self._predict_proba_t(self._check(X), chunk).T

    def _predict_proba_t(self, X: np.ndarray, chunk: int = _CHUNK) -> np.ndarray:
        """(k, n) probabilities of the rows of X (one contiguous row per class)."""
        k = len(self.classes_)
        n = X.shape[0]
        out = np.empty((k, n))
        if n == 0:
            return out
        r = np.empty((self.n_pairs_, min(chunk, n)))
        with np.errstate(over="ignore"):  # exp overflow -> r = 0 -> clipped, as LIBSVM's branch gives
            for start in range(0, n, chunk):
                part = X[start:start + chunk]
                rc = r[:, :part.shape[0]]
                self._linear_forms(part, self._platt_coef, rc)
                # LIBSVM's sigmoid_predict, 1 / (1 + exp(A f + B)) (its two branches only avoid overflow)
                np.exp(rc, out=rc)
                rc += 1.0
                np.reciprocal(rc, out=rc)
                np.clip(rc, _MIN_PROB, 1.0 - _MIN_PROB, out=rc)
                _couple_rows(rc, k, out[:, start:start + part.shape[0]])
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
