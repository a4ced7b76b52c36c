"""The superpixel GBDT: predictions from the stored tree arrays, safe save/load, clear errors."""

import io
import json
import pathlib
import zipfile

import numpy as np
import pytest
from sklearn.base import clone

from classifiers.persistence import ModelFileError, load_state, read_state_file, save_state
from classifiers.superpixel_gbdt import (NotFittedError, SuperpixelGBDT, is_model_file, predict_raw_from_trees,
                                         predict_raw_from_trees_reference)


def _data(k=3, n=600, seed=0):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, k, n)
    X = rng.normal(size=(n, 4))
    X[:, 0] += 1.5 * y
    X[:, 2] -= y
    X[rng.random(X.shape) < 0.05] = np.nan  # missing values take the trees' learned side
    return X, y


def _model(k=3, **kw):
    params = dict(classes=[f"c{i}" for i in range(k)], modes=("lab", "glcm"), max_iter=20, random_state=0)
    params.update(kw)
    X, y = _data(k)
    return SuperpixelGBDT(**params).fit(X, y), X


@pytest.mark.parametrize("k", [2, 3])
def test_tree_array_predictions_equal_scikit_learn(k):
    model, X = _model(k)
    np.testing.assert_allclose(model.predict_proba(X), model.predict_proba_reference(X), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(model.predict_proba(X).argmax(axis=1), model.estimator_.predict(X))
    raw = predict_raw_from_trees(X, model.trees_)
    np.testing.assert_array_equal(raw, predict_raw_from_trees_reference(X, model.trees_, model.max_tree_depth_))


def test_save_load_gives_identical_probabilities(tmp_path):
    model, X = _model()
    model.training_info_ = {"source": "test"}
    model.save(tmp_path / "a.npz")
    assert is_model_file(tmp_path / "a.npz")
    loaded = SuperpixelGBDT.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(loaded.predict_proba(X), model.predict_proba(X))
    assert list(loaded.classes_) == ["c0", "c1", "c2"] and loaded.training_info_ == {"source": "test"}
    assert loaded.get_params() == {**model.get_params(), "modes": ["lab", "glcm"], "glcm_distances_px": [1]}
    again, _ = _model()
    again.training_info_ = {"source": "test"}
    again.save(tmp_path / "b.npz")
    ha, sa = read_state_file(tmp_path / "a.npz", "SuperpixelGBDT")
    hb, sb = read_state_file(tmp_path / "b.npz", "SuperpixelGBDT")
    assert sa["header"] == sb["header"] and ha == hb  # same seed, same model
    for name in sa["arrays"]:
        np.testing.assert_array_equal(sa["arrays"][name], sb["arrays"][name])
    with np.load(tmp_path / "a.npz", allow_pickle=False) as npz:  # plain numpy arrays and a JSON header
        assert json.loads(str(npz["header"][()]))["kind"] == "SuperpixelGBDT"


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_a_crafted_model_file_cannot_execute_code(tmp_path):
    model, _ = _model()
    model.save(tmp_path / "good.npz")
    marker = tmp_path / "pwned"
    crafted = tmp_path / "crafted.npz"
    with zipfile.ZipFile(tmp_path / "good.npz") as src, zipfile.ZipFile(crafted, "w") as dst:
        names = src.namelist()
        for name in names:
            data = src.read(name)
            if name == names[-1]:  # one tree array replaced by a pickled object
                buf = io.BytesIO()
                np.save(buf, np.array([_Payload(marker)], dtype=object), allow_pickle=True)
                data = buf.getvalue()
            dst.writestr(name, data)
    with pytest.raises(ModelFileError, match="crafted.npz"):
        SuperpixelGBDT.load(crafted)
    assert not marker.exists()
    pickled = tmp_path / "old.npz"
    import pickle

    pickled.write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ModelFileError, match="old pickled model"):
        SuperpixelGBDT.load(pickled)
    assert not marker.exists() and not is_model_file(pickled)


def _rewrite(path, out, header_update=None, arrays_update=None):
    state = load_state(path, "SuperpixelGBDT")
    state["header"].update(header_update or {})
    state["arrays"].update(arrays_update or {})
    save_state(out, "SuperpixelGBDT", state)
    return out


def test_damaged_or_foreign_files_are_one_clear_error(tmp_path):
    model, _ = _model()
    good = tmp_path / "good.npz"
    model.save(good)
    with pytest.raises(ModelFileError, match="state_version 9 is not supported"):
        SuperpixelGBDT.load(_rewrite(good, tmp_path / "newer.npz", {"state_version": 9}))
    save_state(tmp_path / "kind.npz", "VisualClassifier", load_state(good, "SuperpixelGBDT"))
    with pytest.raises(ModelFileError, match="holds a 'VisualClassifier' model"):
        SuperpixelGBDT.load(tmp_path / "kind.npz")
    assert not is_model_file(tmp_path / "kind.npz")
    left = model.trees_["node_left"].copy()
    inner = np.flatnonzero(model.trees_["node_is_leaf"] == 0)[0]
    left[inner] = inner  # a loop
    with pytest.raises(ModelFileError, match="node_left must point forward"):
        SuperpixelGBDT.load(_rewrite(good, tmp_path / "loop.npz", arrays_update={"node_left": left}))
    with pytest.raises(ModelFileError, match="no such model file"):
        SuperpixelGBDT.load(tmp_path / "missing.npz")


def test_class_count_mismatch_is_one_clear_error(tmp_path):
    X, y = _data(3)
    with pytest.raises(ValueError, match=r"class index 2; expected 0..1 for the 2 classes"):
        SuperpixelGBDT(classes=["a", "b"], modes=("lab", "glcm")).fit(X, y)
    model, _ = _model(3)
    model.save(tmp_path / "m.npz")
    header_classes = {"params": {**model.get_state()["header"]["params"], "classes": ["a", "b", "c", "d"]},
                      "trained_classes": [0, 1, 2, 3]}
    with pytest.raises(ModelFileError, match="class count mismatch"):
        SuperpixelGBDT.load(_rewrite(tmp_path / "m.npz", tmp_path / "k.npz", header_classes))
    with pytest.raises(ValueError, match=r"X must be \(n, 4\)"):
        model.predict_proba(X[:, :3])


def test_estimator_contract():
    model = SuperpixelGBDT(classes=["a", "b"], modes=("glcm", "intensity"), max_iter=5)
    with pytest.raises(NotFittedError):
        model.predict_proba(np.zeros((1, 4)))
    assert clone(model).get_params() == model.get_params()
    model.set_params(max_iter=7)
    assert model.max_iter == 7
    X, y = _data(2)
    X0 = X.copy()
    a = clone(model).set_params(random_state=3).fit(X, y).predict_proba(X)
    b = clone(model).set_params(random_state=3).fit(X, y).predict_proba(X)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(X, X0)  # inputs not modified
    fitted = clone(model).fit(X, y)
    names = fitted.classes_[y]
    assert fitted.score(X, y) == fitted.score(X, names) == np.mean(fitted.predict(X) == names)
    with pytest.raises(ValueError, match="modes must be given"):
        SuperpixelGBDT(classes=["a", "b"]).fit(X, y)


def test_a_class_absent_from_training_gets_zero_probability():
    X, y = _data(3)
    model = SuperpixelGBDT(classes=["a", "b", "c", "d"], modes=("lab", "glcm"), max_iter=5).fit(X, y)
    p = model.predict_proba(X)
    assert p.shape == (X.shape[0], 4) and (p[:, 3] == 0).all()
    np.testing.assert_allclose(p.sum(axis=1), 1.0)


def _texture_scene(seed, colour=True):
    """Left half smooth reddish sand (class 0), right half rough gray gravel (class 1)."""
    rng = np.random.default_rng(seed)
    img = np.zeros((64, 96, 3), np.float32)
    img[:, :48] = (0.75, 0.55, 0.4) + rng.normal(0, 0.01, (64, 48, 3))
    img[:, 48:] = 0.5 + rng.normal(0, 0.2, (64, 48, 1))
    img = np.clip(img, 0, 1)
    if not colour:
        img = img.mean(axis=2)
    lab = np.zeros((64, 96), np.uint8)
    lab[:, 48:] = 1
    lab[:4] = 255
    return img, lab


@pytest.mark.parametrize("colour", [True, False])
def test_fit_images_and_predict_image_separate_two_terrains(colour):
    train = [_texture_scene(s, colour) for s in range(3)]
    model = SuperpixelGBDT(classes=["sand", "gravel"], n_segments=24, max_iter=20, min_samples_leaf=2, random_state=0)
    model.fit_images([t[0] for t in train], [t[1] for t in train])
    assert model.modes_ == (("lab", "glcm") if colour else ("glcm", "intensity"))
    img, lab = _texture_scene(9, colour)
    patch_index = np.repeat(np.arange(2), 48)[None, :].repeat(64, axis=0)  # left and right halves
    pred = model.predict_image(img, patch_index=patch_index, n_patches=2)
    assert pred.pixel_proba.shape == (64, 96, 2) and pred.superpixel_proba.shape == (pred.n_segments, 2)
    np.testing.assert_allclose(pred.patch_proba.sum(axis=1), 1.0, rtol=1e-6)
    assert pred.patch_proba[0, 0] > 0.7 and pred.patch_proba[1, 1] > 0.7  # 20 iterations at rate 0.1: soft
    assert model.modes is None  # fit decides modes_, the parameter stays
    assert np.mean(pred.pixel_proba.argmax(axis=2)[4:] == lab[4:]) > 0.9


def test_image_errors_are_one_line():
    img, lab = _texture_scene(0, colour=False)
    model = SuperpixelGBDT(classes=["sand", "gravel"], modes=("lab", "glcm"), n_segments=12)
    with pytest.raises(ValueError, match="uses mode 'lab'.*needs a colour image; got a grayscale image"):
        model.fit_images([img], [lab])
    with pytest.raises(ValueError, match="image 0 has no label image"):
        SuperpixelGBDT(classes=["sand", "gravel"]).fit_images([img], [None])
    with pytest.raises(ValueError, match="no labelled superpixel"):
        SuperpixelGBDT(classes=["sand", "gravel"], n_segments=12).fit_images([img], [np.full_like(lab, 255)])
