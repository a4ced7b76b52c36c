import numpy as np
import pytest

from classifiers.patches import tile_patch_index
from classifiers.persistence import ModelFileError
from classifiers.visual import VisualClassifier, pixel_features


CLASSES = ["sand", "rock", "grass"]


def scene(seed=0):
    """A 48x48 image: left third dark smooth (sand), middle bright striped (rock), right green noisy."""
    rng = np.random.default_rng(seed)
    img = np.zeros((48, 48, 3), np.uint8)
    img[:, :16] = (90, 90, 80)
    img[:, 16:32] = (200, 150, 90)
    img[::2, 16:32] = (230, 180, 120)
    img[:, 32:] = (rng.random((48, 16, 1)) * [40, 160, 40] + [20, 60, 20]).astype(np.uint8)
    labels = np.repeat(np.repeat(np.arange(3)[None, :], 16, axis=1), 48, axis=0)
    return img, labels


def samples_from(img, labels, n=40, seed=0):
    rng = np.random.default_rng(seed)
    feats = pixel_features(img, ["colour", "texture"])
    pick = np.concatenate([rng.choice(np.flatnonzero(labels.ravel() == c), n, replace=False) for c in range(3)])
    out = {m: (f.reshape(-1, f.shape[-1])[pick], labels.ravel()[pick]) for m, f in feats.items()}
    geo = np.vstack([rng.normal([2, 1e-5, 1e-4, 0.02], [0.5, 1e-6, 1e-5, 0.005], (n, 4)),
                     rng.normal([25, 1e-3, 5e-3, 0.2], [3, 1e-4, 1e-3, 0.03], (n, 4)),
                     rng.normal([8, 1e-2, 1e-2, 0.3], [2, 1e-3, 1e-3, 0.05], (n, 4))])
    out["geometry"] = (geo, np.repeat(CLASSES, n))  # class names work as labels too
    return out


@pytest.fixture(scope="module")
def fitted():
    img, labels = scene()
    model = VisualClassifier(CLASSES, random_state=0).fit(samples_from(img, labels))
    return model, img, labels


def test_patches_are_classified_and_subsets_of_modes_work(fitted):
    model, img, labels = fitted
    idx, (rows, cols) = tile_patch_index(48, 48, 16)
    truth = np.arange(3)[None].repeat(3, axis=0).ravel()
    proba = model.predict_image(img, idx, rows * cols)
    assert proba.shape == (9, 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert (proba.argmax(axis=1) == truth).all()
    feats = pixel_features(img, ["colour", "texture"])
    for subset in ({"colour": feats["colour"]}, {"texture": feats["texture"]}):
        p = model.predict_proba_patches(idx, 9, pixel_features=subset)
        assert (p.argmax(axis=1) == truth).mean() >= 2 / 3
    geo = np.array([[2, 1e-5, 1e-4, 0.02], [25, 1e-3, 5e-3, 0.2], [np.nan] * 4])
    p = model.predict_proba_patches(np.zeros((1, 1), int), 3, patch_features={"geometry": geo})
    assert p[:2].argmax(axis=1).tolist() == [0, 1] and np.isnan(p[2]).all()


def test_save_load_round_trip(fitted, tmp_path):
    model, img, _ = fitted
    idx, _ = tile_patch_index(48, 48, 16)
    model.save(tmp_path / "m.pkl")
    loaded = VisualClassifier.load(tmp_path / "m.pkl")
    np.testing.assert_array_equal(loaded.predict_image(img, idx, 9), model.predict_image(img, idx, 9))
    assert loaded.trained_modes_ == ("colour", "texture", "geometry")
    (tmp_path / "bad.pkl").write_bytes(b"not a model")
    with pytest.raises(ModelFileError, match="bad.pkl"):
        VisualClassifier.load(tmp_path / "bad.pkl")


def test_a_mode_missing_a_class_gives_it_the_floor():
    img, labels = scene()
    s = samples_from(img, labels)
    X, y = s["colour"]
    keep = y != 2
    model = VisualClassifier(CLASSES, modes=("colour",), random_state=0).fit({"colour": (X[keep], y[keep])})
    p = model.predict_proba_pixels("colour", pixel_features(img, ["colour"])["colour"])
    assert p.shape == (48, 48, 3) and (p[..., 2] == 0).all()


def test_bad_input_is_a_clear_error(fitted):
    model, img, labels = fitted
    s = samples_from(img, labels)
    X, y = s["colour"]
    with pytest.raises(ValueError, match="y must be class names among .*; got unknown class 'mud'"):
        VisualClassifier(CLASSES, modes=("colour",)).fit({"colour": (X, np.array(["mud"] * len(X)))})
    with pytest.raises(ValueError, match=r"y must be class indices in 0..2 .*; got 7"):
        VisualClassifier(CLASSES, modes=("colour",)).fit({"colour": (X, np.full(len(X), 7))})
    with pytest.raises(ValueError, match=r"\(n, 4\)"):
        VisualClassifier(CLASSES, modes=("colour",)).fit({"colour": (X[:, :3], y)})
    with pytest.raises(ValueError, match="modes"):
        VisualClassifier(CLASSES, modes=("smell",)).fit({})
    with pytest.raises(ValueError, match="samples must hold at least two classes"):
        VisualClassifier(CLASSES, modes=("colour",)).fit({"colour": (X[y == 0], y[y == 0])})
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        model.predict_proba_pixels("colour", np.zeros((5, 5, 9)))
    with pytest.raises(ValueError, match=r"features must be \(H, W, d\) with \(H, W\) = patch_index's"):
        model.predict_proba_patches(np.zeros((4, 4), int), 1, pixel_features=pixel_features(img, ["colour"]))
    with pytest.raises(ValueError, match="pixel_features or patch_features must give input for a trained mode"):
        model.predict_proba_patches(np.zeros((4, 4), int), 1)
    with pytest.raises(ValueError, match="n_patches must be a positive"):
        model.predict_proba_patches(np.full((48, 48), -1), 0, pixel_features=pixel_features(img, ["colour"]))


def test_empty_patch_is_nan_not_a_guess(fitted):
    model, img, _ = fitted
    idx, _ = tile_patch_index(48, 48, 16)
    proba = model.predict_image(img, idx, 10)  # patch 9 has no pixels
    assert np.isnan(proba[9]).all() and np.isfinite(proba[:9]).all()


def test_pixels_outside_patches_do_not_change_the_result(fitted):
    from classifiers.fusion import patch_log_likelihoods

    model, img, _ = fitted
    idx, _ = tile_patch_index(48, 48, 16)
    idx = idx.copy()
    idx[:5] = -1  # e.g. sky or no range
    feats = pixel_features(img, ["texture"])
    got = model.mode_log_likelihoods(idx, 9, pixel_features=feats)["texture"]
    full = model.predict_proba_pixels("texture", feats["texture"])
    expected, _ = patch_log_likelihoods(full, idx, 9, model.floor)
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_patch_texture_with_lbp_and_context_and_neighbour_smoothing(tmp_path):
    from classifiers.fusion import fuse_log_likelihoods
    from classifiers.patch_context import patch_adjacency, smooth_log_likelihoods
    from classifiers.visual import mode_dimension, patch_texture_features

    img, labels = scene()
    idx, (rows, cols) = tile_patch_index(48, 48, 8)
    n = rows * cols
    y = np.tile(np.repeat(np.arange(3), 2), rows)  # tile column -> class (16 px per class)
    fp = {"lbp_radii_px": (1, 2), "context_px": 9}
    feats = patch_texture_features(img, idx, n, fp)
    assert feats.shape == (n, mode_dimension("patch_texture", fp)) == (n, 2 * (2 * 12 + 10 + 18))
    np.testing.assert_allclose(feats[:, :24], patch_texture_features(img, idx, n), rtol=1e-12)  # plain ones first
    np.testing.assert_allclose(feats[:, 24:34].sum(axis=1), 1.0)  # LBP histograms, radius 1
    model = VisualClassifier(CLASSES, modes=("patch_texture",), kernel="rbf", feature_params=fp,
                             neighbour_weight=0.5, class_prior=[0.5, 0.3, 0.2], random_state=0)
    model.fit({"patch_texture": (feats, y)})
    proba = model.predict_image(img, idx, n)
    assert (proba.argmax(axis=1) == y).mean() >= 0.9
    ll = model.mode_log_likelihoods(idx, n, patch_features={"patch_texture": feats})["patch_texture"]
    expected = fuse_log_likelihoods([smooth_log_likelihoods(ll, patch_adjacency(idx, n), 0.5)], model.class_prior_)
    np.testing.assert_allclose(proba, expected, atol=1e-12)
    model.save(tmp_path / "m.pkl")
    loaded = VisualClassifier.load(tmp_path / "m.pkl")
    assert loaded.feature_params_["lbp_radii_px"] == (1, 2) and loaded.feature_params_["context_px"] == 9
    assert loaded.neighbour_weight == 0.5
    np.testing.assert_array_equal(loaded.predict_image(img, idx, n), proba)


def test_models_saved_before_lbp_context_and_smoothing_load_unchanged(fitted):
    model, img, _ = fitted
    idx, _ = tile_patch_index(48, 48, 16)
    state = model.get_state()
    del state["params"]["neighbour_weight"]
    for key in ("lbp_radii_px", "context_px"):
        del state["feature_params"][key]
    old = VisualClassifier.from_state(state)
    assert old.neighbour_weight == 0.0 and old.feature_params_["lbp_radii_px"] == ()
    np.testing.assert_array_equal(old.predict_image(img, idx, 9), model.predict_image(img, idx, 9))


def test_bad_lbp_context_and_neighbour_options_are_refused():
    img, labels = scene()
    s = samples_from(img, labels)
    for kwargs, match in (({"feature_params": {"lbp_radii_px": (0,)}}, "lbp_radii_px"),
                          ({"feature_params": {"context_px": -3}}, "context_px"),
                          ({"neighbour_weight": -1.0}, "neighbour_weight"),
                          ({"neighbour_weight": float("nan")}, "neighbour_weight")):
        with pytest.raises(ValueError, match=match):
            VisualClassifier(CLASSES, modes=("colour",), **kwargs).fit({"colour": s["colour"]})


def test_geometry_features_given_or_from_the_points_give_the_same_prediction(fitted):
    from classifiers.geometry import patch_geometry_features

    model, img, _ = fitted
    idx, _ = tile_patch_index(48, 48, 16)
    yy, xx = np.mgrid[0:48, 0:48] * 0.01
    tilt = np.where(xx < 0.16, 0.05, 0.4)  # gentle on the left third, steep elsewhere
    rng = np.random.default_rng(4)
    pts = np.stack([xx, yy, tilt * xx + rng.normal(0, 1e-3, xx.shape)], axis=-1)
    pts[:3, :3] = np.nan  # no range
    feats, _ = patch_geometry_features(pts.reshape(-1, 3), idx.ravel(), 9)
    from_points = model.predict_image(img, idx, 9, points_m=pts)
    given = model.predict_image(img, idx, 9, points_m=pts, geometry_features=feats)
    np.testing.assert_array_equal(given, from_points)
    # the given features are what is used: changing them changes the prediction
    assert not np.array_equal(model.predict_image(img, idx, 9, geometry_features=feats[::-1].copy()), from_points)
