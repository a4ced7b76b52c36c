"""Visual classifier speed: one 640x480 frame, all three modes, against a straightforward path.

Fast path (the classifier's per-frame path): HSV and Haar features, the 2.5-D outlier rule,
camera points to 20 cm ground cells and their geometry features (one call,
:func:`classifiers.geometry.frame_patch_geometry`), per-pixel probabilities of the
colour and texture SVMs (compiled :class:`classifiers.pixel_svm.PixelSVM`, LIBSVM-exact) with
their per-patch geometric means, the geometry SVM and the naive-Bayes fusion. Baseline, same
frame, same run: ``pywt.swt2`` + ``scipy.ndimage`` filters for texture, OpenCV HSV,
scikit-learn ``SVC(kernel="poly", degree=2, probability=True)``
``predict_proba`` per pixel (timed on a random subset of pixels and scaled to the frame), and a
Python loop over patches for the geometry fit (``np.linalg.lstsq``) and the fusion. Both use the
same (compiled) outlier rule. Everything single-threaded (OpenCV, BLAS, LIBSVM's OpenMP).
Also: retraining every mode with 400 samples per class.

Times are medians of process CPU time (``time.process_time``) over repeats: on a shared machine
wall time mostly measures the other processes, and everything here is single-threaded.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from replay.benchmarks import median_time

NAME = "visual"
DESCRIPTION = "visual classifier: 640x480 frame, 3 modes, features + per-pixel SVM + fusion; retraining"

_W, _H = 640, 480
_CLASSES = ["sand", "rock", "grass"]


def _frame(seed: int):
    """A synthetic frame: three terrains in vertical bands, with depth of a gently rolling ground."""
    from agent.rover import CameraModel

    rng = np.random.default_rng(seed)
    labels = np.zeros((_H, _W), np.int64)
    labels[:, _W // 3:2 * _W // 3] = 1
    labels[:, 2 * _W // 3:] = 2
    # overlapping colours and textures, so that the SVMs need hundreds of support vectors,
    # as on real terrain (the baseline's per-pixel cost grows with them, the compiled one not)
    base = np.array([[150, 135, 115], [165, 125, 90], [120, 120, 80]], float)
    noise = np.array([18.0, 26.0, 34.0])
    img = (base[labels] + rng.normal(0, 1, (_H, _W, 1)) * noise[labels][..., None]
           + rng.normal(0, 10, (_H, _W, 3)))
    img = np.clip(img, 0, 255).astype(np.uint8)
    theta = np.radians(30.0)
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([(0, -1, 0), (-s, 0, -c), (c, 0, -s)])
    T[:3, 3] = (0.3, 0.0, 0.9)
    cam = CameraModel(_W, _H, 500.0, 500.0, _W / 2, _H / 2, T)
    d = cam.rays_camera() @ T[:3, :3].T
    depth = np.where(d[..., 2] < -1e-3, -0.9 / np.minimum(d[..., 2], -1e-3), np.nan)
    roughness = np.array([0.002, 0.02, 0.008])  # relative range noise: smooth sand, rough rock, grass
    depth *= 1.0 + rng.normal(0, 1, depth.shape) * roughness[labels]
    depth[rng.random(depth.shape) < 0.01] *= 0.3  # outliers
    depth[depth > 20] = np.nan
    return img, depth.astype(np.float32), labels, cam


def _clock() -> float:
    """CPU time of this process: the machine is shared, so wall time measures the neighbours;
    everything here runs on one thread, so CPU time is the single-core time."""
    return time.process_time()


def run(quick: bool, seed: int) -> dict:
    import cv2
    import pywt
    from scipy import ndimage
    from sklearn.svm import SVC
    from threadpoolctl import threadpool_limits

    from classifiers.colour import hsv_features
    from classifiers.fusion import fuse_log_likelihoods, log_likelihoods
    from classifiers.geometry import frame_patch_geometry, patch_geometry_features, ray_planes
    from classifiers.patches import cell_patch_index
    from classifiers.range_outliers import range_outlier_mask
    from classifiers.texture import haar_features
    from classifiers.visual import VisualClassifier

    cv2.setNumThreads(1)
    repeats = 3 if quick else 15
    img, depth, labels, cam = _frame(seed)
    rng = np.random.default_rng(seed)
    T = np.asarray(cam.T_body_camera)
    rays = cam.rays_camera()
    rays_planes = ray_planes(rays)  # once per camera, as a log's frames are cut

    def geometry_points(depth_m):  # the straightforward expression (baseline)
        pts = rays * depth_m[..., None]
        keep = range_outlier_mask(np.sqrt((pts**2).sum(axis=2)), 0.5, 5)
        pts[~keep] = np.nan
        return pts @ T[:3, :3].T + T[:3, 3]

    # training samples: 400 per class and mode, from the frame's own labels
    colour_f, texture_f = hsv_features(img), haar_features(img)
    world = geometry_points(depth.astype(np.float64))
    pidx, cells = cell_patch_index(world, 0.2)
    geo_f, counts = patch_geometry_features(world.reshape(-1, 3), pidx.ravel(), len(cells))
    patch_label = np.full(len(cells), -1)
    valid_pix = pidx.ravel() >= 0
    np.maximum.at(patch_label, pidx.ravel()[valid_pix], labels.ravel()[valid_pix])
    pick = np.concatenate([rng.choice(np.flatnonzero(labels.ravel() == c), 400, replace=False) for c in range(3)])
    y_pix = labels.ravel()[pick]
    geo_ok = np.flatnonzero(np.isfinite(geo_f).all(axis=1) & (patch_label >= 0))
    geo_pick = np.concatenate([rng.choice(geo_ok[patch_label[geo_ok] == c], min(400, int((patch_label[geo_ok] == c).sum())),
                                          replace=False) for c in range(3)])
    samples = {
        "colour": (colour_f.reshape(-1, 4)[pick], y_pix),
        "texture": (texture_f.reshape(-1, 9)[pick], y_pix),
        "geometry": (geo_f[geo_pick], patch_label[geo_pick]),
    }

    with threadpool_limits(1):
        model = VisualClassifier(_CLASSES, random_state=seed).fit(samples)
        retrain_s = median_time(lambda: VisualClassifier(_CLASSES, random_state=seed).fit(samples), repeats).cpu_s

        stages = {}

        def fast():
            t0 = _clock()
            cf, tf = hsv_features(img), haar_features(img)
            t1 = _clock()
            # outlier rule, world points, cells and geometry features in one call (the
            # classifier's own per-frame path; the same result as the three steps)
            geo = frame_patch_geometry(depth, rays_planes, T, 0.2, return_points=False)
            idx, cl, gf = geo.patch_index, geo.cells, geo.features
            t2 = _clock()
            # per-pixel probabilities of both pixel modes, reduced to per-patch log geometric
            # means chunk by chunk (the classifier's own path)
            pixel = model.mode_log_likelihoods(idx, len(cl), {"colour": cf, "texture": tf})
            t3 = _clock()
            lg = log_likelihoods(model.predict_proba_samples("geometry", gf), model.floor)
            fused = fuse_log_likelihoods([pixel["colour"], pixel["texture"], lg])
            t4 = _clock()
            for k, v in (("features", t1 - t0), ("geometry", t2 - t1), ("pixel_modes", t3 - t2), ("fusion", t4 - t3)):
                stages.setdefault(k, []).append(v)
            return fused

        fused_fast = fast()
        stages.clear()  # the warm-up run is not one of the timed repeats
        fast_s = median_time(fast, repeats).cpu_s

        # ---- baseline ----
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SVC(probability=True) is deprecated in scikit-learn 1.9
            svc = {m: SVC(kernel="poly", degree=2, gamma="scale", coef0=1.0, probability=True, random_state=seed)
                   .fit(*samples[m]) for m in ("colour", "texture", "geometry")}
        n_sub = 2000 if quick else 10000
        sub = rng.choice(_H * _W, n_sub, replace=False)

        def baseline():
            t0 = _clock()
            hsv = cv2.cvtColor(img.astype(np.float32) / 255, cv2.COLOR_RGB2HSV)
            h = np.radians(hsv[..., 0])
            cf = np.stack([np.sin(h), np.cos(h), hsv[..., 1], hsv[..., 2]], axis=-1)
            g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float64) / 255
            coeffs = pywt.swt2(g, "haar", level=3)  # [(cA3, (cH3, cV3, cD3)), ..., level 1]
            tf = []
            per_scale = {}
            for level, (_, details) in zip((3, 2, 1), coeffs):
                per_scale[level] = details
            for level, win in zip((1, 2, 3), (7, 9, 11)):
                for c in per_scale[level]:
                    tf.append(ndimage.uniform_filter(np.abs(c) / 2 ** (level - 1), size=win, mode="mirror"))
            tf = np.stack(tf, axis=-1)
            t1 = _clock()
            w = geometry_points(depth.astype(np.float64))
            idx, cl = cell_patch_index(w, 0.2)
            flat_idx = idx.ravel()
            pts = w.reshape(-1, 3)
            order = np.argsort(flat_idx, kind="stable")
            bounds = np.searchsorted(flat_idx[order], np.arange(len(cl) + 1))
            gf = np.full((len(cl), 4), np.nan)
            for p in range(len(cl)):  # a Python loop over patches
                q = pts[order[bounds[p]:bounds[p + 1]]]
                if len(q) < 3:
                    continue
                A = np.column_stack([q[:, 0], q[:, 1], np.ones(len(q))])
                (a, b, c0), *_ = np.linalg.lstsq(A, q[:, 2], rcond=None)
                dev = (q[:, 2] - A @ [a, b, c0]) / np.sqrt(1 + a * a + b * b)
                gf[p] = [np.degrees(np.arctan(np.hypot(a, b))), np.mean(dev**2), q[:, 2].var(), np.ptp(q[:, 2])]
            t2 = _clock()
            pc = svc["colour"].predict_proba(cf.reshape(-1, 4)[sub])
            pt = svc["texture"].predict_proba(tf.reshape(-1, 9)[sub])
            t3 = _clock()
            ok = np.isfinite(gf).all(axis=1)
            pg = np.full((len(cl), 3), np.nan)
            pg[ok] = svc["geometry"].predict_proba(gf[ok])
            # per-pixel probabilities exist only for the subset; the loop is what matters
            full_c = np.full((_H * _W, 3), 1 / 3)
            full_t = np.full((_H * _W, 3), 1 / 3)
            full_c[sub], full_t[sub] = pc, pt
            fused = np.full((len(cl), 3), np.nan)
            for p in range(len(cl)):  # a Python loop over patches
                members = order[bounds[p]:bounds[p + 1]]
                if len(members) == 0:
                    continue
                logp = np.log(np.maximum(full_c[members], 1e-6)).mean(axis=0)
                logp += np.log(np.maximum(full_t[members], 1e-6)).mean(axis=0)
                if ok[p]:
                    logp += np.log(np.maximum(pg[p], 1e-6))
                e = np.exp(logp - logp.max())
                fused[p] = e / e.sum()
            t4 = _clock()
            return t1 - t0, t2 - t1, (t3 - t2) * (_H * _W) / n_sub, t4 - t3

        base_runs = [baseline() for _ in range(1 if quick else 3)]
    base_parts = np.median(np.array(base_runs), axis=0)
    baseline_s = float(base_parts.sum())
    figures = {
        "frame": f"{_W}x{_H}, classes {len(_CLASSES)}, patches {len(cells)}",
        "fast_frame_s": fast_s,
        "fast_features_s": float(np.median(stages["features"])),
        "fast_geometry_s": float(np.median(stages["geometry"])),
        "fast_pixel_modes_s": float(np.median(stages["pixel_modes"])),
        "fast_fusion_s": float(np.median(stages["fusion"])),
        "baseline_frame_s": baseline_s,
        "baseline_features_s": float(base_parts[0]),
        "baseline_geometry_s": float(base_parts[1]),
        "baseline_pixel_proba_s": float(base_parts[2]),
        "baseline_pixel_subset": f"{n_sub} of {_H * _W} pixels timed, scaled",
        "baseline_fusion_s": float(base_parts[3]),
        "speedup_x": baseline_s / fast_s,
        "retrain_3_modes_400_per_class_s": retrain_s,
        "support_vectors": ", ".join(f"{m} {len(v.support_vectors_)}" for m, v in model.svms_.items()),
        "fast_patch_agreement_with_truth": float(
            (np.nan_to_num(fused_fast).argmax(axis=1)[patch_label >= 0] == patch_label[patch_label >= 0]).mean()),
        "repeats": repeats,
    }
    return figures
