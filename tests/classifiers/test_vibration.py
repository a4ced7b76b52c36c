"""VibrationClassifier: learns terrains from spectra, gates by confidence, persists, errors clearly."""

import numpy as np
import pytest
import scipy.signal

from classifiers.vibration import UNKNOWN, UnknownClassError, VibrationClassifier, grouped_folds

FS = 2000.0
TERRAINS = {"sand": 120.0, "rock": 400.0, "grass": 700.0}


def terrain_signal(name, seconds, seed, channels=1):
    """Noise with a resonance whose centre depends on the terrain (and a little on the run)."""
    rng = np.random.default_rng(seed)
    centre = TERRAINS[name] * rng.uniform(0.9, 1.1)
    b, a = scipy.signal.butter(2, [centre * 0.8, centre * 1.25], btype="bandpass", fs=FS)
    n = int(seconds * FS)
    x = scipy.signal.lfilter(b, a, rng.normal(size=(n, channels)), axis=0)
    return x + 0.3 * rng.normal(size=(n, channels)) * rng.uniform(0.5, 2.0)


def dataset(n_runs=3, seconds=6.0, seed=0, channels=1):
    clf = VibrationClassifier(fs_hz=FS, channels=tuple(f"c{i}" for i in range(channels)), C_grid=(0.1, 10.0), coef0_grid=(1.0,))
    X, y, g = [], [], []
    for k, name in enumerate(TERRAINS):
        for r in range(n_runs):
            f, _ = clf.window_features(terrain_signal(name, seconds, seed * 1000 + 10 * k + r, channels))
            X.append(f)
            y += [name] * f.shape[0]
            g += [f"{name}/{r}"] * f.shape[0]
    return clf, np.vstack(X), np.array(y), np.array(g)


@pytest.fixture(scope="module")
def trained():
    clf, X, y, g = dataset()
    clf.fit(X, y, groups=g)
    return clf, X, y, g


def test_learns_terrains_on_unseen_runs(trained):
    clf, _, _, _ = trained
    _, Xt, yt, _ = dataset(n_runs=2, seed=7)
    proba = clf.predict_proba(Xt)
    assert proba.shape == (yt.size, 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-9)
    assert (clf.classes_[proba.argmax(axis=1)] == yt).mean() > 0.9
    assert len(clf.cv_results_) == 2 and clf.C_ in (0.1, 10.0)
    assert clf.n_windows_per_class_ == {"grass": 18, "rock": 18, "sand": 18}


def test_confidence_gating(trained):
    clf, X, _, _ = trained
    proba = clf.predict_proba(X)
    names = clf.predict(X)
    low = proba.max(axis=1) < 0.95
    assert np.array_equal(names == UNKNOWN, low)
    assert (clf.predict(X, threshold=1.0) == UNKNOWN).all()
    assert UNKNOWN not in set(clf.predict(X, threshold=0.0))
    out = clf.classify(terrain_signal("rock", 3.0, 99))
    assert out["t_start_s"].tolist() == [0.0, 1.0, 2.0] and out["t_end_s"].tolist() == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(out["confidence"], out["proba"].max(axis=1))


def test_save_load_gives_the_same_model(trained, tmp_path):
    clf, X, y, g = trained
    clf.save(tmp_path / "v.model")
    loaded = VibrationClassifier.load(tmp_path / "v.model")
    assert np.array_equal(loaded.predict_proba(X), clf.predict_proba(X))
    assert loaded.get_params() == clf.get_params()
    assert loaded.cv_results_ == clf.cv_results_ and loaded.C_ == clf.C_


def test_grouped_folds_hold_out_whole_runs():
    groups = np.repeat(["a", "b", "c", "d", "e"], [5, 1, 3, 2, 4])
    folds = grouped_folds(groups, 3, seed=0)
    assert sorted(np.concatenate(folds).tolist()) == list(range(groups.size))
    seen = [set(groups[f]) for f in folds]
    assert all(not (seen[i] & seen[j]) for i in range(3) for j in range(i + 1, 3))
    assert [f.tolist() for f in grouped_folds(groups, 3, seed=0)] == [f.tolist() for f in folds]
    with pytest.raises(ValueError, match="groups must hold at least 6 distinct groups"):
        grouped_folds(groups, 6)


def test_errors_are_clear(trained):
    clf, X, y, g = trained
    with pytest.raises(ValueError, match=r"signal must have 1 channel\(s\) \(c0\); got 2"):
        clf.window_features(np.zeros((4000, 2)))
    with pytest.raises(ValueError, match="shorter than one"):
        clf.window_features(np.zeros(100))
    with pytest.raises(ValueError, match="empty"):
        clf.window_features(np.zeros((0, 1)))
    with pytest.raises(ValueError, match="NaN"):
        clf.window_features(np.full(4000, np.nan))
    with pytest.raises(UnknownClassError, match="gravel"):
        clf.class_index(["sand", "gravel"])
    assert clf.class_index(["sand", "rock"]).tolist() == [2, 1]
    with pytest.raises(ValueError, match="features must be"):
        clf.predict_proba(X[:, :10])
    fresh = VibrationClassifier(fs_hz=FS, channels=("c0",), C_grid=(0.1, 1.0))
    with pytest.raises(ValueError, match="groups must be one run id per window"):
        fresh.fit(X, y)
    with pytest.raises(ValueError, match="y must not hold 'unknown'"):
        VibrationClassifier(fs_hz=FS, channels=("c0",), C_grid=1.0, coef0_grid=1.0).fit(X, np.where(y == "sand", UNKNOWN, y))
    with pytest.raises(ValueError, match=r"^threshold must be a float in the range \[0, 1\]; got 1.5$"):
        VibrationClassifier(fs_hz=FS, channels=("c0",), threshold=1.5).fit(X, y, groups=g)
    with pytest.raises(ValueError, match="^channels must be a non-empty sequence of str; got 'c0'$"):
        VibrationClassifier(fs_hz=FS, channels="c0").window_features(np.zeros(4000))


def test_multichannel_and_extra_features():
    clf = VibrationClassifier(fs_hz=FS, channels=("x", "z"), extra_features=("current_A",), C_grid=1.0, coef0_grid=1.0)
    x = terrain_signal("sand", 3.0, 1, channels=2)
    with pytest.raises(ValueError, match="extra"):
        clf.window_features(x)
    X, _ = clf.window_features(x, extra=np.ones((3, 1)))
    assert X.shape == (3, 2 * clf.frequencies_hz().size + 1)
    assert clf.feature_names()[-1] == "current_A"


def test_search_on_a_single_run_uses_time_blocks():
    clf, X, y, g = dataset(n_runs=1)
    clf.fit(X, y, groups=np.zeros(y.size))
    assert clf.search_groups_ == "interleaved time blocks of one run"
    assert len(clf.cv_results_) == 2


def test_sklearn_search_backend_scores_like_libsvm():
    clf, X, y, g = dataset()
    a = VibrationClassifier(**{**clf.get_params(), "search_backend": "libsvm"}).fit(X, y, groups=g)
    b = VibrationClassifier(**{**clf.get_params(), "search_backend": "sklearn"}).fit(X, y, groups=g)
    for ra, rb in zip(a.cv_results_, b.cv_results_):
        assert (ra["C"], ra["coef0"]) == (rb["C"], rb["coef0"])
        assert abs(ra["accuracy"] - rb["accuracy"]) <= 0.05
    with pytest.raises(ValueError, match="^search_backend must be a str among"):
        VibrationClassifier(**{**clf.get_params(), "search_backend": "gpu"}).fit(X, y, groups=g)
