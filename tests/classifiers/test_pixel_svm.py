import numpy as np
import pytest

from classifiers.pixel_svm import PixelSVM, couple_pairwise
from classifiers.svm import LibsvmClassifier, pairwise_coupling


def blobs(k, d, n=60, seed=0):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(1.5 * c, 1.0, (n, d)) for c in range(k)])
    return X, np.repeat(np.arange(k), n)


@pytest.mark.parametrize(
    "kernel,degree,k,d",
    # d <= 10: the unrolled loop specialised per (d, pairs); d > 10: BLAS (stacked quadratic, linear rows)
    [("poly", 2, 3, 9), ("poly", 2, 3, 4), ("poly", 2, 4, 4), ("poly", 2, 4, 6), ("poly", 2, 2, 9),
     ("poly", 2, 3, 10), ("linear", 1, 3, 4), ("poly", 1, 3, 9), ("poly", 2, 3, 12), ("linear", 1, 4, 12)],
)
def test_probabilities_equal_libsvm(kernel, degree, k, d):
    X, y = blobs(k, d)
    clf = LibsvmClassifier(kernel=kernel, degree=degree, C=1.0, random_state=0).fit(X, y)
    compiled = PixelSVM(clf)
    Xt = np.random.default_rng(1).normal(1.0, 1.5, (800, d))
    reference = clf.predict_proba_libsvm(Xt)  # LIBSVM's own svm_predict -b 1
    np.testing.assert_allclose(compiled.predict_proba(Xt), reference, atol=1e-6, rtol=0)
    np.testing.assert_allclose(compiled.decision_function(Xt), clf.decision_function(Xt), atol=1e-8)


def test_image_layout_and_float32_input():
    X, y = blobs(3, 9)
    compiled = PixelSVM(LibsvmClassifier(random_state=0).fit(X, y))
    img = np.random.default_rng(2).normal(1, 1, (7, 5, 9)).astype(np.float32)
    p = compiled.predict_proba_image(img)
    assert p.shape == (7, 5, 3)
    np.testing.assert_allclose(p.reshape(-1, 3), compiled.predict_proba(img.reshape(-1, 9)), atol=0)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, atol=1e-9)


def test_coupling_matches_the_reference_loop_for_any_number_of_samples():
    r = np.random.default_rng(3).uniform(0.01, 0.99, (5000, 6))
    ref = pairwise_coupling(r, 4)
    for n in (1, 63, 64, 65, 5000):  # samples are coupled in blocks of 64
        np.testing.assert_allclose(couple_pairwise(r[:n], 4), ref[:n], atol=1e-12)
    r5 = np.random.default_rng(5).uniform(0.01, 0.99, (300, 10))
    np.testing.assert_allclose(couple_pairwise(r5, 5), pairwise_coupling(r5, 5), atol=1e-12)


def test_three_class_coupling_matches_the_reference_loop_including_clipped_rows():
    rng = np.random.default_rng(4)
    r = rng.uniform(0.001, 0.999, (6000, 3))
    r[:500] = rng.choice([1e-7, 1 - 1e-7], (500, 3))  # every pairwise probability at a clip bound
    r[500:1000, 1] = 1 - 1e-7
    ref = pairwise_coupling(r, 3)
    for n in (5, 999, 6000):
        got = couple_pairwise(r[:n], 3)
        np.testing.assert_allclose(got, ref[:n], atol=1e-12)
        np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("n_classes", [2, 3, 4])
def test_probabilities_do_not_depend_on_the_chunking(n_classes):
    X, y = blobs(n_classes, 4)
    compiled = PixelSVM(LibsvmClassifier(random_state=0).fit(X, y))
    Xt = np.random.default_rng(6).normal(1, 2, (3000, 4))
    whole = compiled.predict_proba(Xt)
    for chunk in (1, 1000, 1025):
        np.testing.assert_allclose(compiled.predict_proba(Xt, chunk=chunk), whole, atol=1e-14)


def test_unsupported_kernels_and_shapes_are_clear_errors():
    X, y = blobs(3, 4)
    with pytest.raises(ValueError, match="degree"):
        PixelSVM(LibsvmClassifier(degree=3, random_state=0).fit(X, y))
    with pytest.raises(ValueError, match="rbf"):
        PixelSVM(LibsvmClassifier(kernel="rbf", random_state=0).fit(X, y))
    with pytest.raises(ValueError, match="fitted"):
        PixelSVM(LibsvmClassifier())
    compiled = PixelSVM(LibsvmClassifier(random_state=0).fit(X, y))
    with pytest.raises(ValueError, match=r"\(n, 4\)"):
        compiled.predict_proba(np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        compiled.predict_proba_image(np.zeros((3, 4)))


@pytest.mark.parametrize("k", [2, 3, 4])
def test_prediction_does_not_depend_on_chunking(k):
    X, y = blobs(k, 9)
    compiled = PixelSVM(LibsvmClassifier(random_state=0).fit(X, y))
    Xt = np.random.default_rng(5).normal(1.0, 1.5, (5000, 9)).astype(np.float32)
    whole = compiled.predict_proba(Xt)
    for chunk in (7, 4097, 100000):
        np.testing.assert_allclose(compiled.predict_proba(Xt, chunk=chunk), whole, atol=1e-13)
    assert compiled.predict_proba(Xt[:0]).shape == (0, k)


def test_chunks_reduced_on_the_fly_equal_whole_image_patch_likelihoods():
    from classifiers.fusion import PatchLogMeans, patch_log_likelihoods

    X, y = blobs(3, 4)
    compiled = PixelSVM(LibsvmClassifier(random_state=0).fit(X, y))
    Xt = np.random.default_rng(7).normal(1, 2, (5000, 4))
    idx = np.random.default_rng(8).integers(-1, 40, 5000)
    acc = PatchLogMeans(40, 3)
    pieces = []
    for start, proba in compiled.iter_proba_chunks(Xt, chunk=777):
        assert proba.shape == (3, min(777, 5000 - start))
        pieces.append(proba.copy())
        acc.update(proba.T, idx[start:start + proba.shape[1]])
    np.testing.assert_array_equal(np.concatenate(pieces, axis=1).T, compiled.predict_proba(Xt, chunk=777))
    got, counts = acc.result()
    expected, expected_counts = patch_log_likelihoods(compiled.predict_proba(Xt), idx, 40)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    np.testing.assert_array_equal(counts, expected_counts)
    with pytest.raises(ValueError, match="chunk"):
        next(compiled.iter_proba_chunks(Xt, chunk=0))


@pytest.mark.parametrize("kernel,k,d", [("poly", 3, 4), ("poly", 3, 9), ("poly", 2, 9), ("poly", 4, 4),
                                        ("poly", 3, 12), ("linear", 3, 12), ("linear", 3, 4)])
def test_non_finite_features_give_nan_rows_and_leave_the_others_alone(kernel, k, d):
    # an infinite feature would otherwise give a clipped, finite probability: it must not be counted
    X, y = blobs(k, d)
    clf = LibsvmClassifier(kernel=kernel, degree=2, random_state=0).fit(X, y)
    compiled = PixelSVM(clf)
    Xt = np.random.default_rng(3).normal(1.0, 1.5, (300, d))
    clean = compiled.predict_proba(Xt)
    bad_rows = [0, 7, 64, 65, 130, 299]
    for row, value in zip(bad_rows, [np.inf, -np.inf, np.nan, np.inf, np.nan, -np.inf]):
        Xt[row, row % d] = value
    p = compiled.predict_proba(Xt)
    assert np.isnan(p[bad_rows]).all()
    good = np.setdiff1d(np.arange(300), bad_rows)
    np.testing.assert_array_equal(p[good], clean[good])
