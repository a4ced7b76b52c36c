"""One contract for every learner, checked on each of them (as scikit-learn's and river's checks).

Every estimator that :mod:`classifiers` exports (``classifiers.ESTIMATORS``) runs through the
same checks: the constructor stores its arguments untouched; ``get_params(deep)`` /
``set_params`` round-trip (unknown names are an error); ``sklearn.base.clone`` gives an unfitted
copy with equal parameters; prediction before ``fit`` raises :class:`NotFittedError` (a
ValueError and an AttributeError, as scikit-learn's); ``fit`` returns the estimator, leaves its
inputs untouched and adds only learned attributes ending in ``_`` (or private ones); the same
seed gives the same output bit for bit; a second ``fit`` forgets the first; saved models (and
``get_state``) are numpy arrays + JSON and load back to the same predictions without pickle.

A learner (a class with ``fit``) not exported, or without a case in ``CASES``, fails
:func:`test_every_learner_is_exported_and_has_a_case`:
add a case (a small data set, how to fit, what to predict) when adding a learner.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pytest
from sklearn.base import clone

import classifiers
from classifiers.persistence import decode_state, encode_state


@dataclass
class Case:
    """How to exercise one learner: ``make(seed)`` an unfitted estimator, ``data(seed)`` a small
    data set (dict), ``fit(est, data)`` and ``outputs(est, data)`` (dict of arrays: everything a
    user reads from a fitted model)."""

    make: Callable[[int], Any]
    data: Callable[[int], dict]
    fit: Callable[[Any, dict], Any]
    outputs: Callable[[Any, dict], dict]


# -- small data sets ---------------------------------------------------------------------------


def _blobs(seed, n_per_class=20, d=3, classes=("rock", "sand", "grass")):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(2.0 * i, 1.0, (n_per_class, d)) for i in range(len(classes))])
    y = np.repeat(np.array(classes), n_per_class)
    return {"X": X, "y": y}


def _vibration_data(seed, fs_hz=2000.0, seconds=8.0):
    """Two terrains as two vibration spectra (a tone plus noise), 0.25 s windows."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(fs_hz * seconds)) / fs_hz
    windows, labels = [], []
    for name, tone_hz in (("sand", 120.0), ("rock", 410.0)):
        signal = np.sin(2 * np.pi * tone_hz * t) + 0.8 * rng.normal(size=t.size)
        X, _ = _vibration(seed).window_features(signal)
        windows.append(X)
        labels += [name] * X.shape[0]
    return {"X": np.vstack(windows), "y": np.array(labels)}


def _vibration(seed):
    return classifiers.VibrationClassifier(fs_hz=2000.0, window_s=0.25, band_hz=(0.0, 1000.0), C_grid=1.0,
                                           coef0_grid=1.0, random_state=seed)


def _visual_data(seed):
    rng = np.random.default_rng(seed)
    samples = {}
    for mode in ("colour", "geometry"):
        y = np.repeat(np.arange(3), 25)
        X = rng.normal(size=(y.size, 4)) + y[:, None]
        samples[mode] = (X, y)
    return {"samples": samples, "X": samples["geometry"][0][:10], "colour": samples["colour"][0][:10]}


def _slip_data(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 20.0, 40)
    return {"slope_deg": x, "slip": 0.05 + 0.01 * x + rng.normal(0.0, 0.02, x.size), "query": np.linspace(0, 20, 7)}


def _superpixel_data(seed):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, 120)
    X = rng.normal(size=(y.size, 4)) + y[:, None]
    return {"X": X, "y": y}


CASES = {
    "LibsvmClassifier": Case(
        make=lambda seed: classifiers.LibsvmClassifier(C=1.0, random_state=seed),
        data=_blobs,
        fit=lambda est, d: est.fit(d["X"], d["y"]),
        outputs=lambda est, d: {"proba": est.predict_proba(d["X"]), "label": est.predict(d["X"]),
                                "decision": est.decision_function(d["X"])},
    ),
    "VibrationClassifier": Case(
        make=_vibration,
        data=_vibration_data,
        fit=lambda est, d: est.fit(d["X"], d["y"]),
        outputs=lambda est, d: {"proba": est.predict_proba(d["X"]), "label": est.predict(d["X"])},
    ),
    "VisualClassifier": Case(
        make=lambda seed: classifiers.VisualClassifier(["sand", "rock", "grass"], modes=("colour", "geometry"),
                                                       random_state=seed),
        data=_visual_data,
        fit=lambda est, d: est.fit(d["samples"]),
        outputs=lambda est, d: {"geometry": est.predict_proba_samples("geometry", d["X"]),
                                "colour": est.predict_proba_pixels("colour", d["colour"])},
    ),
    "SuperpixelGBDT": Case(
        make=lambda seed: classifiers.SuperpixelGBDT(classes=["sand", "rock", "grass"], modes=("lab", "glcm"),
                                                     max_iter=10, random_state=seed),
        data=_superpixel_data,
        fit=lambda est, d: est.fit(d["X"], d["y"]),
        outputs=lambda est, d: {"proba": est.predict_proba(d["X"]), "label": est.predict(d["X"])},
    ),
    "SlipCurve": Case(
        make=lambda seed: classifiers.SlipCurve(n_basis_grid=(1, 2, 3), sigma_grid_deg=(2.0, 4.0), cv_folds=3,
                                                random_state=seed),
        data=_slip_data,
        fit=lambda est, d: est.fit(d["slope_deg"], d["slip"]),
        outputs=lambda est, d: dict(zip(("mean", "std"), est.predict(d["query"], return_std=True))),
    ),
}


# -- helpers -----------------------------------------------------------------------------------


def assert_same(a, b, where="value"):
    """Equal values, bit for bit for arrays (NaN where NaN), recursively through dicts/sequences."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), f"{where}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def _fitted(name, seed=0, data_seed=0):
    case = CASES[name]
    data = case.data(data_seed)
    est = case.make(seed)
    assert case.fit(est, data) is est, f"{name}.fit must return the estimator itself"
    return est, data


def _public_attributes(est):
    return {k for k in vars(est) if not k.startswith("_")}


def _constructor_params(cls):
    return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]


@pytest.fixture(params=classifiers.ESTIMATORS)
def name(request):
    if request.param not in CASES:
        pytest.fail(f"{request.param} is exported in classifiers.ESTIMATORS but has no case in CASES; add one")
    return request.param


# -- the checks --------------------------------------------------------------------------------


def test_every_learner_is_exported_and_has_a_case():
    """Every class of the package with ``fit`` is exported in ``classifiers.ESTIMATORS``, so
    that a new learner cannot skip these checks."""
    for info in pkgutil.iter_modules(classifiers.__path__):
        module = importlib.import_module(f"classifiers.{info.name}")
        for cls_name, cls in vars(module).items():
            if inspect.isclass(cls) and cls.__module__ == module.__name__ and callable(getattr(cls, "fit", None)):
                assert cls_name in classifiers.ESTIMATORS, f"classifiers.{info.name}.{cls_name} has fit: export it " \
                                                           "in classifiers.ESTIMATORS (classifiers/__init__.py)"
                assert getattr(classifiers, cls_name) is cls
    assert set(classifiers.ESTIMATORS) <= set(CASES), f"no case for {set(classifiers.ESTIMATORS) - set(CASES)}"


def test_every_exported_name_is_importable_from_its_module():
    """``classifiers.NAME`` is resolved lazily: a name whose module moved would fail only when used."""
    for export in classifiers.__all__:
        value = getattr(classifiers, export)
        assert value is not None
        assert export in dir(classifiers)


def test_the_constructor_stores_its_arguments_and_nothing_else(name):
    est = CASES[name].make(0)
    params = est.get_params(deep=False)
    assert sorted(params) == sorted(_constructor_params(type(est))), "get_params must name the constructor's arguments"
    assert _public_attributes(est) == set(params), "the constructor must only store its arguments"
    again = type(est)(**params)
    for key, value in params.items():
        assert again.get_params(deep=False)[key] is value, f"{key} must be stored as given (no validation in __init__)"
    assert est.get_params(deep=True).keys() == params.keys()


def test_set_params_round_trips_and_refuses_unknown_names(name):
    est = CASES[name].make(0)
    params = est.get_params()
    key = next(k for k in params if k == "random_state")
    assert est.set_params(**{key: 12345}) is est and est.get_params()[key] == 12345
    with pytest.raises(ValueError, match="no_such_parameter"):
        est.set_params(no_such_parameter=1)


def test_clone_gives_an_unfitted_copy_with_equal_parameters(name):
    est, _ = _fitted(name)
    twin = clone(est)
    assert type(twin) is type(est) and twin is not est
    assert_same(twin.get_params(), est.get_params(), "params")
    assert _public_attributes(twin) == set(est.get_params()), "a clone must not carry learned state"


def test_predicting_before_fit_raises_not_fitted_error(name):
    case = CASES[name]
    data = case.data(0)
    with pytest.raises(classifiers.NotFittedError) as info:
        case.outputs(case.make(0), data)
    assert isinstance(info.value, ValueError) and isinstance(info.value, AttributeError)
    assert name in str(info.value)


def test_fit_adds_only_learned_attributes_ending_in_underscore(name):
    est = CASES[name].make(0)
    before = _public_attributes(est)
    est, _ = _fitted(name)
    learned = _public_attributes(est) - before
    assert learned, "fit must leave learned state (attributes ending in _)"
    assert all(k.endswith("_") for k in learned), f"learned attributes must end in _: {sorted(learned)}"
    assert_same(est.get_params(), CASES[name].make(0).get_params(), "params after fit")


def test_fit_and_predict_leave_their_inputs_unmodified(name):
    case = CASES[name]
    data = case.data(0)
    original = copy.deepcopy(data)
    est = case.make(0)
    case.fit(est, data)
    case.outputs(est, data)
    assert_same(data, original, "inputs")


def test_same_seed_same_output_and_refit_forgets_the_first_fit(name):
    case = CASES[name]
    a, data = _fitted(name, seed=3)
    b, _ = _fitted(name, seed=3)
    assert_same(case.outputs(a, data), case.outputs(b, data), "outputs")
    other = case.make(3)
    case.fit(other, case.data(1))  # trained on other data first
    case.fit(other, data)
    assert_same(case.outputs(other, data), case.outputs(a, data), "outputs after refit")


def test_learned_state_is_arrays_and_json_and_loads_back_the_same(name, tmp_path):
    case = CASES[name]
    est, data = _fitted(name)
    expected = case.outputs(est, data)
    cls = type(est)
    if hasattr(cls, "get_state"):
        text, arrays = encode_state(est.get_state())  # refuses anything but arrays and JSON values
        restored = cls.from_state(decode_state(text, arrays))
        assert_same(case.outputs(restored, data), expected, "outputs after get_state/from_state")
    if hasattr(cls, "save"):
        path = tmp_path / "model.npz"
        est.save(path)
        with np.load(path, allow_pickle=False) as z:  # an ordinary npz, no object arrays
            assert all(not z[k].dtype.hasobject for k in z.files)
        assert_same(case.outputs(cls.load(path), data), expected, "outputs after save/load")
    assert hasattr(cls, "get_state") or hasattr(cls, "save"), f"{name} has no way to keep what it learned"
