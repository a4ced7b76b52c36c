"""LibsvmClassifier: probabilities equal LIBSVM's own, seeded determinism, persistence, errors."""

import copy

import numpy as np
import pytest

from classifiers.svm import (
    LibsvmClassifier,
    NotFittedError,
    class_pairs,
    pairwise_coupling,
    pairwise_probabilities,
)


def blobs(k, n_per=60, d=8, seed=0, spread=0.8):
    rng = np.random.default_rng(seed)
    X = np.concatenate([rng.normal(i * spread, 1.0, (n_per, d)) for i in range(k)])
    y = np.repeat([f"class{i}" for i in range(k)], n_per)
    perm = rng.permutation(len(y))
    return X[perm] * 3.0 + 5.0, y[perm]


@pytest.mark.parametrize("k", [2, 3, 5])
@pytest.mark.parametrize("kernel", ["poly", "linear"])
def test_probabilities_equal_libsvm_and_sum_to_one(k, kernel):
    X, y = blobs(k)
    model = LibsvmClassifier(kernel=kernel, C=2.0, random_state=3).fit(X, y)
    Xt, _ = blobs(k, n_per=25, seed=9)
    ours = model.predict_proba(Xt)
    ref = model.predict_proba_libsvm(Xt)
    assert ours.shape == (Xt.shape[0], k)
    np.testing.assert_allclose(ours, ref, atol=1e-6, rtol=0)
    np.testing.assert_allclose(ours.sum(axis=1), 1.0, atol=1e-12)
    assert list(model.classes_) == sorted(set(y))
    assert set(model.predict(Xt)) <= set(model.classes_)


def test_probability_is_informative():
    X, y = blobs(3, spread=3.0)
    model = LibsvmClassifier(random_state=0).fit(X, y)
    Xt, yt = blobs(3, n_per=30, seed=5, spread=3.0)
    assert (model.predict(Xt) == yt).mean() > 0.9


def test_decision_function_is_kernel_expansion_in_pair_order():
    X, y = blobs(4)
    model = LibsvmClassifier(kernel="poly", degree=2, coef0=1.0, random_state=0).fit(X, y)
    Xt = X[:7]
    Xs = (Xt - model.mean_) / model.scale_
    K = (model.gamma_ * Xs @ model.support_vectors_.T + model.coef0) ** model.degree
    expected = K @ model.pair_weights() - model.intercept_
    np.testing.assert_allclose(model.decision_function(Xt), expected, rtol=1e-12, atol=1e-12)
    assert model.pairs_ == class_pairs(4) == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    assert model.dual_coef_.shape == (3, model.support_vectors_.shape[0])
    assert model.n_support_.sum() == model.support_vectors_.shape[0]
    # support_ points into the caller's rows: support vectors are standardised training rows
    np.testing.assert_allclose(model.support_vectors_, (X[model.support_] - model.mean_) / model.scale_)


def test_the_seed_drives_the_probability_model():
    # (same seed, same model: tests/classifiers/test_estimator_checks.py, for every learner)
    X, y = blobs(3)
    a = LibsvmClassifier(random_state=11).fit(X, y)
    c = LibsvmClassifier(random_state=12).fit(X, y)
    # the seed drives LIBSVM's probability cross-validation folds, not the SVM itself
    assert np.array_equal(a.dual_coef_, c.dual_coef_)
    assert not np.array_equal(a.probA_, c.probA_)


def test_save_load_gives_identical_predictions(tmp_path):
    X, y = blobs(3)
    model = LibsvmClassifier(C=0.5, random_state=0).fit(X, y)
    path = tmp_path / "m.pkl"
    model.save(path)
    loaded = LibsvmClassifier.load(path)
    assert np.array_equal(loaded.predict_proba(X), model.predict_proba(X))
    # the rebuilt LIBSVM model agrees with the trained one exactly
    assert np.array_equal(loaded.predict_proba_libsvm(X), model.predict_proba_libsvm(X))
    assert list(loaded.classes_) == list(model.classes_)
    again = copy.deepcopy(model)  # the LIBSVM ctypes model is dropped and rebuilt
    assert np.array_equal(again.predict_proba(X), model.predict_proba(X))


def test_integer_and_unsortable_labels():
    X, y = blobs(3)
    yi = np.array([int(s[-1]) * 10 for s in y])
    model = LibsvmClassifier(random_state=0).fit(X, yi)
    assert model.classes_.tolist() == [0, 10, 20]
    assert model.predict(X[:3]).dtype.kind == "i"
    mixed = np.empty(len(y), dtype=object)
    mixed[:] = [("t", 1) if s == "class0" else 7 if s == "class1" else "x" for s in y]
    m2 = LibsvmClassifier(random_state=0).fit(X, mixed)
    assert len(m2.classes_) == 3


def test_pure_functions_match_definitions():
    rng = np.random.default_rng(0)
    dec = rng.normal(0, 3, (50, 3))
    A, B = np.array([-2.0, -1.0, -0.5]), np.array([0.1, -0.2, 0.0])
    r = pairwise_probabilities(dec, A, B)
    np.testing.assert_allclose(r, np.clip(1 / (1 + np.exp(dec * A + B)), 1e-7, 1 - 1e-7), rtol=1e-12)
    p = pairwise_coupling(r, 3)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-12)
    # consistent pairwise probabilities are recovered exactly by the coupling
    true_p = rng.dirichlet(np.ones(4), size=20)
    pairs = class_pairs(4)
    rr = np.column_stack([true_p[:, i] / (true_p[:, i] + true_p[:, j]) for i, j in pairs])
    np.testing.assert_allclose(pairwise_coupling(rr, 4), true_p, atol=5e-3)
    two = pairwise_coupling(np.array([[0.3]]), 2)
    np.testing.assert_allclose(two, [[0.3, 0.7]])
    # extreme decisions do not overflow (warnings are errors in this suite)
    assert np.isfinite(pairwise_probabilities(np.array([[1e6, -1e6, 0]]), A, B)).all()


@pytest.mark.parametrize(
    "params, fragment",
    [
        ({"C": -1.0}, r"^C must be a float in the range \(0, inf\); got -1.0$"),
        ({"kernel": "cubic"}, r"^kernel must be a str among \{'linear', 'poly', 'rbf'\}; got 'cubic'$"),
        ({"degree": 0}, "^degree must be an int in the range"),
        ({"gamma": "auto"}, "^gamma must be .*; got 'auto'$"),
        ({"gamma": -2.0}, "^gamma must be .*; got -2.0$"),
        ({"random_state": -1}, "^random_state must be .*; got -1$"),
        ({"coef0": float("nan")}, "^coef0 must be a finite float; got nan$"),
    ],
)
def test_bad_parameters_are_named(params, fragment):
    X, y = blobs(2, n_per=10)
    with pytest.raises(ValueError, match=fragment):
        LibsvmClassifier(**params).fit(X, y)


def test_bad_input_errors():
    X, y = blobs(2, n_per=10)
    with pytest.raises(ValueError, match=r"X must have at least one sample; got shape \(0, 3\)"):
        LibsvmClassifier().fit(np.empty((0, 3)), [])
    Xn = X.copy()
    Xn[3, 2] = np.nan
    with pytest.raises(ValueError, match="X must be finite; got nan at row 3, column 2"):
        LibsvmClassifier().fit(Xn, y)
    with pytest.raises(ValueError, match="y must hold at least 2 classes to train; got 1"):
        LibsvmClassifier().fit(X, ["a"] * len(y))
    with pytest.raises(ValueError, match=r"y must be 1-D with one label per row of X \(20, 8\); got shape \(19,\)"):
        LibsvmClassifier().fit(X, y[:-1])
    model = LibsvmClassifier(random_state=0).fit(X, y)
    with pytest.raises(ValueError, match=r"X must have 8 features \(as in fit\); got 3"):
        model.predict_proba(X[:, :3])
    with pytest.raises(ValueError, match="not a readable|no such model"):
        LibsvmClassifier.load("/nonexistent/model.pkl")


def test_without_probability_votes_like_libsvm(tmp_path):
    X, y = blobs(4, spread=0.5)
    model = LibsvmClassifier(probability=False, random_state=0).fit(X, y)
    assert np.array_equal(model.predict(X), model.predict_libsvm(X))
    with pytest.raises(NotFittedError, match="probability=False"):
        model.predict_proba(X)
    model.save(tmp_path / "m.pkl")
    assert np.array_equal(LibsvmClassifier.load(tmp_path / "m.pkl").predict(X), model.predict(X))
    prob_model = LibsvmClassifier(random_state=0).fit(X, y)
    assert np.array_equal(prob_model.predict(X), prob_model.predict_libsvm(X))


def test_libsvm_problem_from_the_cached_csr_copy_equals_libsvm_s_own_copy():
    import libsvm.svm as libsvm_svm
    from scipy import sparse

    from classifiers.svm import _csr_rows_into_problem, _use_cached_csr_copy

    X = np.random.default_rng(0).normal(size=(50, 4))
    X[X < -0.5] = 0.0  # CSR drops these: rows of different lengths
    y = np.arange(50) % 2 * 1.0
    _use_cached_csr_copy()
    assert libsvm_svm.csr_to_problem_jit is _csr_rows_into_problem
    ours = libsvm_svm.svm_problem(y, sparse.csr_matrix(X))
    libsvm_svm.jit_enabled, saved = False, libsvm_svm.jit_enabled
    try:
        theirs = libsvm_svm.svm_problem(y, sparse.csr_matrix(X))  # libsvm's plain numpy copy
    finally:
        libsvm_svm.jit_enabled = saved
    np.testing.assert_array_equal(ours.x_space["index"], theirs.x_space["index"])
    used = ours.x_space["index"] >= 0  # (a row's terminator node has index -1 and no value)
    np.testing.assert_array_equal(ours.x_space["value"][used], theirs.x_space["value"][used])
    np.testing.assert_array_equal(ours.rowptr, theirs.rowptr)


def test_our_libsvm_problem_trains_the_same_model_as_libsvm_s_own():
    import ctypes

    import libsvm.svm as libsvm_svm
    from libsvm import svmutil
    from scipy import sparse

    from classifiers.svm import _doubles, _libsvm_problem, _sv_indices

    rng = np.random.default_rng(1)
    X = rng.normal(size=(90, 5))
    X[X < -1.0] = 0.0
    y = (np.arange(90) % 3).astype(np.float64)
    models = []
    for build in (libsvm_svm.svm_problem, _libsvm_problem):
        prob = build(y, sparse.csr_matrix(X))
        assert (prob.l, prob.n) == (90, 5)
        assert [prob.y[i] for i in range(90)] == y.tolist()
        row = [(prob.x[7][j].index, prob.x[7][j].value) for j in range(6)]
        assert row[:sum(X[7] != 0)] == [(j + 1, X[7, j]) for j in range(5) if X[7, j] != 0]
        ctypes.CDLL(None).srand(3)
        model = svmutil.svm_train(prob, svmutil.svm_parameter("-s 0 -t 1 -d 2 -c 1 -b 1 -q"))
        models.append((model, prob))
    (theirs, _), (ours, _) = models
    n_sv, n_pairs = theirs.l, 3
    assert ours.l == n_sv and list(ours.get_sv_indices()) == list(theirs.get_sv_indices())
    np.testing.assert_array_equal(_sv_indices(ours, n_sv), np.array(theirs.get_sv_indices()) - 1)
    for c in range(2):
        np.testing.assert_array_equal(_doubles(ours.sv_coef[c], n_sv), np.ctypeslib.as_array(theirs.sv_coef[c], (n_sv,)))
    for field in ("rho", "probA", "probB"):
        np.testing.assert_array_equal(_doubles(getattr(ours, field), n_pairs),
                                      np.ctypeslib.as_array(getattr(theirs, field), (n_pairs,)))


def test_training_on_ever_new_sizes_makes_no_ctypes_types():
    """ctypes keeps every array type it makes for the process's life (~6 kB each): an online
    learner retraining on ever-new training-set sizes must not make one per size."""
    import ctypes
    import gc

    def n_array_types():
        gc.collect()
        return sum(1 for o in gc.get_objects() if isinstance(o, type) and issubclass(o, (ctypes.Array, ctypes._Pointer)))

    X, y = blobs(3, n_per=80)
    LibsvmClassifier(random_state=0).fit(X[:100], y[:100])  # the sizes-independent types, once
    before = n_array_types()
    for n in range(101, 131):
        LibsvmClassifier(random_state=0).fit(X[:n], y[:n])
    assert n_array_types() == before
