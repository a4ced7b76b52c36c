"""Vibration: terrain-dependent spectra that still overlap, continuous blocks, bounded level."""

from __future__ import annotations

import numpy as np
from scipy.signal import welch
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from replay.sim.motion import Trajectory
from replay.sim.vibration import VibrationSynth

FS = 44100


def _trajectory(fractions_fn, duration_s=12.0, track_m=12.0):
    """A straight run at 3 cm/s; the wheel's track position sweeps ``track_m`` (terrain character varies)."""
    n = int(duration_s * 25) + 1
    t = np.arange(n) / 25.0
    frac = fractions_fn(t)
    z = np.zeros(n)
    return Trajectory(t, t * 0.03, z, z, z, z, z, np.full(n, 0.03), np.full(n, 0.3), 0.3 * t, z, z,
                      np.argmax(frac, axis=1), frac, t / duration_s * track_m)


def _pure(k):
    return lambda t: np.tile(np.eye(3)[k], (t.size, 1))


def _features(x):
    segs = x[: x.size // FS * FS].reshape(-1, FS)
    f, p = welch(segs, fs=FS, nperseg=2048, axis=-1)
    return np.log(p[:, 1:558]), f[1:558]


def _signals(seed, duration_s=12.0):
    out = {}
    for k in range(3):
        synth = VibrationSynth(FS, _trajectory(_pure(k), duration_s), np.random.default_rng([seed, k]))
        out[k] = synth.block(int(duration_s * FS))
    return out


def test_spectra_differ_by_terrain():
    sig = _signals(0)
    feats = {k: _features(v) for k, v in sig.items()}
    f = feats[0][1]
    band = lambda k, lo, hi: float(feats[k][0][:, (f >= lo) & (f < hi)].mean())  # noqa: E731
    # rock: sharp impacts ring the structure up to 12 kHz, and grousers thump at low frequency
    assert band(1, 6000, 12000) > band(0, 6000, 12000) + 0.5
    assert band(1, 6000, 12000) > band(2, 6000, 12000) + 0.3
    assert band(1, 20, 300) > max(band(0, 20, 300), band(2, 20, 300)) + 1.0
    # sand: grain hiss around 1-4 kHz, louder than damped grass there
    assert band(0, 1000, 4000) > band(2, 1000, 4000) + 0.3
    # all signals stay inside the sensor's range
    for v in sig.values():
        assert 0.001 < v.std() and np.abs(v).max() < 0.99


def test_classes_overlap_across_logs():
    """A 1-s Welch-PSD SVM (poly degree 2) trained on two logs is good but imperfect on a third."""
    X, y, g = [], [], []
    for seed in range(3):
        for k, v in _signals(seed, 30.0).items():
            fk, _ = _features(v)
            X.append(fk)
            y.append(np.full(len(fk), k))
            g.append(np.full(len(fk), seed))
    X, y, g = np.concatenate(X), np.concatenate(y), np.concatenate(g)
    accs = []
    for test in range(3):
        clf = make_pipeline(StandardScaler(), SVC(kernel="poly", degree=2)).fit(X[g != test], y[g != test])
        accs.append(np.mean(clf.predict(X[g == test]) == y[g == test]))
    print("leave-one-log-out accuracy", np.round(accs, 3))
    assert 0.6 < np.mean(accs) < 0.99


def test_blocks_are_continuous_and_transitions_mix():
    ramp = lambda t: np.column_stack([1 - np.clip((t - 4) / 4, 0, 1), np.clip((t - 4) / 4, 0, 1), 0 * t])  # noqa: E731
    traj = _trajectory(ramp, 12.0)
    whole = VibrationSynth(FS, traj, np.random.default_rng(3)).block(12 * FS)
    # the rock share of the signal's high band grows through the transition
    f, p = welch(whole.reshape(-1, FS), fs=FS, nperseg=2048, axis=-1)
    hi = np.log(p[:, (f > 6000) & (f < 12000)].mean(axis=1))
    assert hi[10] > hi[6] > hi[1]
    # block-wise synthesis has no seams: the tail of the structural ring carries over
    synth = VibrationSynth(FS, traj, np.random.default_rng(3))
    parts = np.concatenate([synth.block(FS // 2) for _ in range(8)])
    assert np.isfinite(parts).all() and np.abs(np.diff(parts)).max() < 0.5
