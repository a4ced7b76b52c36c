"""Superpixel GBDT speed: one 640x480 colour frame -> top view -> SLIC -> features -> prediction.

Fast path (the classifier's per-frame path, :meth:`SuperpixelGBDT.predict_image` after the
inverse perspective mapping): OpenCV ``warpPerspective`` onto a 2 m x 2 m top view at 1 cm
(200 x 200 px), scikit-image SLIC (200 superpixels, masked to the ground the camera sees),
per-superpixel mean a*, b* and GLCM energy/contrast for all superpixels at once
(:func:`classifiers.superpixels.superpixel_features`: one ``np.bincount`` per offset), and the
trees walked by the compiled kernel (:func:`classifiers.superpixel_gbdt.predict_raw_from_trees`).
Baseline, same frame, same run: the same top view and SLIC, then the straightforward loop over
superpixels (a mask, the L*a*b* means and ``skimage.feature.graycomatrix``/``graycoprops`` on its
bounding box per superpixel; :func:`classifiers.superpixels.superpixel_features_reference`) and
scikit-learn's own ``HistGradientBoostingClassifier.predict_proba`` (one thread).

Times are medians of process CPU time over repeats (single-threaded: OpenCV, BLAS and OpenMP
limited to one thread); the stages are reported separately and the total is their sum. The
model is trained once beforehand (not timed here) on another frame of the same scene.
"""

from __future__ import annotations

import numpy as np

from replay.benchmarks import median_time

NAME = "superpixel"
DESCRIPTION = "superpixel GBDT: 640x480 frame -> top view, SLIC, L*a*b* + GLCM features, trees; vs a per-superpixel loop"

_W, _H = 640, 480
_ROI_M = (0.6, 2.6, -1.0, 1.0)
_RES_M = 0.01


def _camera():
    from agent.rover import T_body_camera_from_mount

    K = np.array([[500.0, 0.0, _W / 2], [0.0, 500.0, _H / 2], [0.0, 0.0, 1.0]])
    return K, T_body_camera_from_mount((0.3, 0.0, 0.9), pitch_down_deg=30.0)


def _frame(seed: int):
    """A synthetic frame: three terrains (sand, rock, grass) in bands across the ground ahead,
    rendered through the camera by projecting a ground texture; label image with it."""
    import cv2

    from classifiers.top_view import top_view_to_image, top_view

    rng = np.random.default_rng(seed)
    K, T = _camera()
    # a fine top-view texture of the ground, mapped into the camera image
    view = top_view(np.zeros((_H, _W), np.uint8), K, T, (0.4, 6.0, -3.0, 3.0), 0.005)
    rows, cols = view.valid.shape
    y = view.ground_xy_m[..., 1]
    labels = np.digitize(y + 0.3 * np.sin(view.ground_xy_m[..., 0] * 2.0), (-0.4, 0.5)).astype(np.uint8)
    base = np.array([[170, 150, 115], [125, 115, 105], [95, 120, 70]], np.float32)
    rough = np.array([6.0, 30.0, 18.0], np.float32)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (rows, cols)).astype(np.float32), (0, 0), 1.2) * 3
    tex = base[labels] + (noise * rough[labels])[..., None] + rng.normal(0, 3, (rows, cols, 3)).astype(np.float32)
    tex = np.clip(tex, 0, 255)
    img = top_view_to_image(tex, view, fill=0.0, interpolation="linear")
    lab = top_view_to_image(labels, view, fill=255)
    return np.clip(np.nan_to_num(img), 0, 255).astype(np.uint8), lab.astype(np.uint8)


def _pipeline(model, image, K, T, fast: bool):
    from classifiers.superpixels import slic_segments, superpixel_features, superpixel_features_reference
    from classifiers.top_view import top_view

    timings = {}
    import time

    c0 = time.process_time()
    view = top_view(image, K, T, _ROI_M, _RES_M)
    c1 = time.process_time()
    seg, n = slic_segments(view.image, model.n_segments, model.compactness, mask=view.valid)
    c2 = time.process_time()
    feats = superpixel_features if fast else superpixel_features_reference
    X = feats(view.image, seg, n, model.modes_, model.glcm_levels, model.glcm_distances_px_)
    c3 = time.process_time()
    proba = model.predict_proba(X) if fast else model.predict_proba_reference(X)
    c4 = time.process_time()
    timings.update(top_view=c1 - c0, slic=c2 - c1, features=c3 - c2, predict=c4 - c3)
    return timings, proba, n


def run(quick: bool = False, seed: int = 0) -> dict:
    import cv2
    from threadpoolctl import threadpool_limits

    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from classifiers.top_view import top_view

    repeats = 3 if quick else 11
    K, T = _camera()
    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        train_img, train_lab = _frame(seed + 1)
        model = SuperpixelGBDT(classes=["sand", "rock", "grass"], n_segments=200, max_iter=100, random_state=seed)
        tv = top_view(train_img, K, T, _ROI_M, _RES_M)
        tl = top_view(train_lab, K, T, _ROI_M, _RES_M, interpolation="nearest", fill=255)
        model.fit_images([tv.image], [tl.image], masks=[tv.valid])
        image, _ = _frame(seed)
        _pipeline(model, image, K, T, True)  # load the compiled kernels
        stages = {}
        for fast in (True, False):
            runs = [_pipeline(model, image, K, T, fast) for _ in range(repeats if fast else max(3, repeats // 2))]
            key = "fast" if fast else "loop"
            for stage in runs[0][0]:
                stages[f"{key}_{stage}_s"] = float(np.median([r[0][stage] for r in runs]))
            stages[f"{key}_total_s"] = float(np.median([sum(r[0].values()) for r in runs]))
            stages[f"{key}_proba"] = runs[-1][1]
            stages["n_superpixels"] = runs[-1][2]
        end_to_end = median_time(lambda: _pipeline(model, image, K, T, True), repeats)
    same = bool(np.allclose(stages.pop("fast_proba"), stages.pop("loop_proba"), rtol=0, atol=1e-9))
    figures = {"frame_px": f"{_W}x{_H}", "top_view_px": f"{tv.image.shape[1]}x{tv.image.shape[0]}",
               "roi_m": list(_ROI_M), "resolution_m_px": _RES_M, "n_trees": int(model.trees_["tree_offsets"].size - 1),
               "modes": list(model.modes_), **stages,
               "fast_end_to_end_cpu_s": end_to_end.cpu_s, "fast_end_to_end_wall_s": end_to_end.wall_s,
               "loop_over_fast_features_ratio": stages["loop_features_s"] / max(stages["fast_features_s"], 1e-9),
               "loop_over_fast_total_ratio": stages["loop_total_s"] / max(stages["fast_total_s"], 1e-9),
               "same_probabilities": same, "budget_s": 0.2,
               "within_budget": bool(end_to_end.cpu_s <= 0.2), "repeats": repeats}
    return figures
