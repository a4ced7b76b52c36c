"""Lighting changes colours enough that a colour classifier trained under one sky degrades under another."""

from __future__ import annotations

import numpy as np

from agent.rover import T_world_body_from_pose
from classifiers.colour import hsv_features
from replay.sim.lighting import cast_shadows, kelvin_to_rgb, lighting_preset, sun_direction


def _pixels(small_scene, light, x, seed):
    world, camera, renderers = small_scene
    T = T_world_body_from_pose(x, 0.0, float(world.height_at(x, 0.0)), 0.0, 0.0, 0.0)
    f = renderers[light].render(T, np.random.default_rng(seed))
    feats = hsv_features(f.colour_rgb).reshape(-1, 4)
    lab = f.labels.ravel()
    ok = lab != 255
    return feats[ok], lab[ok]


def _nearest_centroid(train_x, train_y, test_x):
    classes = np.unique(train_y)
    cent = np.stack([train_x[train_y == c].mean(axis=0) for c in classes])
    sd = train_x.std(axis=0) + 1e-6
    d = (((test_x[:, None, :] - cent[None]) / sd) ** 2).sum(axis=-1)
    return classes[np.argmin(d, axis=1)]


def test_colour_classifier_trained_under_one_sky_degrades_under_another(small_scene):
    same, other = [], []
    for x_train, x_test in ((1.0, 2.0), (0.5, 2.5), (1.0, 3.0), (2.0, 4.0)):  # one pair of frames can go either way
        xa, ya = _pixels(small_scene, "overcast", x_train, 0)
        xb, yb = _pixels(small_scene, "overcast", x_test, 1)  # same sky, other frame
        xc, yc = _pixels(small_scene, "sun", x_test, 1)  # same frame, other sky
        same.append(np.mean(_nearest_centroid(xa, ya, xb) == yb))
        other.append(np.mean(_nearest_centroid(xa, ya, xc) == yc))
    same, other = np.mean(same), np.mean(other)
    assert same > 0.6
    assert other < same - 0.05  # measurably worse


def test_sun_is_warm_sky_is_blue_and_shadows_fall_behind_rocks(small_scene):
    warm, neutral, blue = kelvin_to_rgb(4800), kelvin_to_rgb(5500), kelvin_to_rgb(9000)
    np.testing.assert_allclose(neutral, 1.0, atol=1e-6)
    assert warm[2] < warm[0] and blue[2] > blue[0]
    world, _, _ = small_scene
    sun = lighting_preset("sun")
    shadow = cast_shadows(world.height_m, world.resolution_m, sun_direction(sun))
    assert 0.005 < np.mean(shadow < 0.5) < 0.5
    # a shadowed cell has higher ground toward the sun (walked cell by cell, up to the 3 m reach)
    s = sun_direction(sun)
    ux, uy = s[:2] / np.hypot(s[0], s[1])
    r, c = np.nonzero(shadow < 0.5)
    k = np.arange(1, int(round(3.0 / world.resolution_m)) + 1)
    rr, cc = np.rint(r[:, None] + k * uy).astype(int), np.rint(c[:, None] + k * ux).astype(int)
    inside = (rr >= 0) & (rr < shadow.shape[0]) & (cc >= 0) & (cc < shadow.shape[1])
    ahead = np.where(inside, world.height_m[rr.clip(0, shadow.shape[0] - 1), cc.clip(0, shadow.shape[1] - 1)], -np.inf)
    assert np.all(ahead.max(axis=1) > world.height_m[r, c])
    overhead = cast_shadows(world.height_m, world.resolution_m, np.array([0.0, 0.0, 1.0]))
    assert np.all(overhead == 1.0)
