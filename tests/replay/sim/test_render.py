"""Rendering: depth agrees with the heightmap, labels with the terrain map, textures stay put,
and the stereo corruption has the noise, outliers and holes the paper's pipeline expects."""

from __future__ import annotations

import numpy as np

from agent.rover import T_world_body_from_pose
from classifiers.range_outliers import range_outlier_mask
from replay.sim.rangenoise import RangeNoise, corrupt_depth


def _pose(world, x):
    return T_world_body_from_pose(x, 0.0, float(world.height_at(x, 0.0)), 0.0, 0.0, 0.0)


def _frame(small_scene, x=0.5, light="sun", seed=0):
    world, camera, renderers = small_scene
    return renderers[light].render(_pose(world, x), np.random.default_rng(seed))


def _world_points(camera, T_world_body, depth):
    pc = camera.points_camera(depth).reshape(-1, 3)
    T = T_world_body @ camera.T_body_camera
    return pc @ T[:3, :3].T + T[:3, 3]


def test_depth_agrees_with_heightmap(small_scene):
    world, camera, _ = small_scene
    f = _frame(small_scene)
    ground = np.isfinite(f.depth_m)
    assert ground.mean() > 0.9
    pts = _world_points(camera, _pose(world, 0.5), f.depth_m)[ground.ravel()]
    dz = pts[:, 2] - world.height_at(pts[:, 0], pts[:, 1])
    assert np.percentile(np.abs(dz), 99) < 0.01
    # the camera is ~0.9 m up and looks down: the nearest ground is 1-2 m ahead
    assert 0.9 < np.nanmin(f.depth_m) < 2.0


def test_labels_match_terrain_map_and_sky_is_unlabelled(small_scene):
    world, camera, _ = small_scene
    f = _frame(small_scene, x=2.0)
    lab = f.labels.ravel()
    hit = f.hit_xyz_m.reshape(-1, 3)
    ground = lab != 255
    expect = world.class_at(hit[ground, 0], hit[ground, 1])
    assert np.mean(expect == lab[ground]) > 0.999
    assert np.all(np.isnan(f.depth_m.ravel()[~ground]))
    assert len(np.unique(lab[ground])) >= 2


def test_textures_are_fixed_in_world_coordinates(small_scene):
    """A ground point seen from two poses 0.4 m apart has nearly the same colour in both frames."""
    world, camera, _ = small_scene
    fa, fb = _frame(small_scene, 0.5, seed=1), _frame(small_scene, 0.9, seed=2)
    pts = fa.hit_xyz_m.reshape(-1, 3)
    ok = np.isfinite(pts[:, 0])
    Tb = _pose(world, 0.9) @ camera.T_body_camera
    pc = (pts[ok] - Tb[:3, 3]) @ Tb[:3, :3]
    u = np.rint(camera.fx_px * pc[:, 0] / pc[:, 2] + camera.cx_px).astype(int)
    v = np.rint(camera.fy_px * pc[:, 1] / pc[:, 2] + camera.cy_px).astype(int)
    inside = (u >= 0) & (u < camera.width_px) & (v >= 0) & (v < camera.height_px) & (pc[:, 2] > 0)
    ca = fa.colour_rgb.reshape(-1, 3)[ok][inside].astype(float)
    cb = fb.colour_rgb[v[inside], u[inside]].astype(float)
    same = np.median(np.abs(ca - cb))
    shuffled = np.median(np.abs(ca - np.random.default_rng(0).permutation(cb)))
    assert same < 0.5 * shuffled


def test_range_noise_outliers_and_holes(small_scene):
    world, camera, _ = small_scene
    f = _frame(small_scene, x=1.0)
    params = RangeNoise()
    z = corrupt_depth(f.depth_m, f.labels, camera.fx_px, np.random.default_rng(3), params)
    true = f.depth_m
    both = np.isfinite(z) & np.isfinite(true)
    err = z[both] - true[both]
    k = params.disparity_sd_px / (camera.fx_px * params.baseline_m)  # sigma_z = k z^2
    outlier = np.abs(err) > 0.5 + 4 * k * true[both] ** 2
    assert 0.002 < outlier.mean() < 0.05
    # noise grows with the square of range
    zt = true[both][~outlier]
    e = err[~outlier]
    near, far = zt < 3, (zt > 5) & (zt < 10)
    assert np.std(e[far]) > 4 * np.std(e[near])
    assert 0.5 * k < np.std(e[near] / zt[near] ** 2) < 2.0 * k
    # holes: sky, left border, beyond max range, some low-texture sand
    assert np.all(np.isnan(z[:, : int(0.05 * camera.width_px)]))
    assert np.all(np.isnan(z[true > params.max_range_m + 1]))
    sand = (f.labels == 0) & np.isfinite(true) & (true < 8)
    sand[:, : int(0.05 * camera.width_px) + 1] = False
    assert 0.03 < np.isnan(z[sand]).mean() < 0.5


def test_outlier_rule_is_needed_and_works(small_scene):
    """The 2.5-D rule (self-supervised paper, Sec. II.C) removes most outliers and few good points."""
    world, camera, _ = small_scene
    rejected_bad, rejected_good, n_bad = 0, 0, 0
    n_good = 0
    rays = np.linalg.norm(camera.rays_camera(), axis=-1)
    for i, x in enumerate((0.5, 1.5, 2.5)):
        f = _frame(small_scene, x=x, seed=i)
        z = corrupt_depth(f.depth_m, f.labels, camera.fx_px, np.random.default_rng(10 + i))
        k = RangeNoise().disparity_sd_px / (camera.fx_px * RangeNoise().baseline_m)
        err = np.abs(z - f.depth_m)
        bad = np.isfinite(z) & (err > 0.5 + 4 * k * f.depth_m**2)  # outliers, not range noise
        good = np.isfinite(z) & (err < 3 * k * f.depth_m**2)
        keep = range_outlier_mask(z * rays)
        n_bad += bad.sum()
        n_good += good.sum()
        rejected_bad += (bad & ~keep).sum()
        rejected_good += (good & ~keep).sum()
    assert n_bad > 20
    assert rejected_bad / n_bad > 0.7
    assert rejected_good / n_good < 0.05
