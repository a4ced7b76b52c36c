"""Labelled images and traverse-log frames as superpixel data for :class:`classifiers.superpixel_gbdt.SuperpixelGBDT`.

- Image folders (``--images``/``--labels``, the format of :mod:`replay.datasets.visual`): each
  image is segmented as it is (no depth and no camera pose, so no top view: an AI4Mars NAVCAM
  frame stays in its own view).
- Traverse logs: each frame is first re-sampled onto a top view of the ground ahead
  (:func:`log_frame_top_view`: camera intrinsics, mount and the rover's roll and pitch at the
  frame time from the ground truth, flat ground ``z = 0`` in the levelled body frame), as in the
  slip paper; the label image is carried along with nearest-neighbour sampling, and only the
  top-view pixels that the camera sees are segmented. Patches there are ``cell_m`` ground cells
  of the top view (body-levelled frame).

Training samples are superpixels of more than half one class; every image (frame) is a group,
so cross-validation can keep an image's superpixels on one side.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from classifiers.colour import is_grayscale
from classifiers.patches import ground_cells, tile_patch_index
from classifiers.persistence import atomic_path
from classifiers.superpixels import superpixel_labels
from classifiers.top_view import TopView, level_camera_pose, top_view, top_view_to_image
from replay.datasets.visual import find_images, patch_labels, read_image, read_labels

__all__ = ["SuperpixelSamples", "FrameTopView", "DEFAULT_ROI_M", "DEFAULT_RESOLUTION_M_PX", "image_samples",
           "log_frame_top_view", "log_samples", "top_view_cells", "write_image_predictions", "find_images",
           "load_image", "image_tiles", "log_frame_camera_proba", "tile_labels", "read_image", "is_grayscale",
           "frame_patch_probabilities"]

DEFAULT_ROI_M = (0.6, 2.6, -1.0, 1.0)  # 2 m x 2 m from 0.6 m ahead of the body origin
DEFAULT_RESOLUTION_M_PX = 0.01


@dataclass
class SuperpixelSamples:
    """Feature rows of labelled superpixels: ``X`` (n, d), ``y`` (n,) class indices, ``groups``
    (n,) the image of each row (index into ``stems``), ``sizes`` (n,) their pixel counts (None
    when unknown), and the per-class superpixel counts."""

    X: np.ndarray
    y: np.ndarray
    groups: np.ndarray
    stems: list
    sizes: np.ndarray | None = None

    def class_counts(self, n_classes: int) -> list:
        return np.bincount(self.y, minlength=n_classes).tolist()


def _bar(iterable, total, desc):
    return tqdm(iterable, total=total, desc=desc, disable=None, file=sys.stderr, leave=False)


def load_image(item, n_classes: int, ignore: int = 255, require_labels: bool = True):
    """(rgb (H, W, 3) uint8, grayscale?, labels (H, W) uint8 or None) of a folder item."""
    rgb, gray = read_image(item.image_path)
    if item.label_path is None:
        if require_labels:
            raise ValueError(f"{item.image_path}: no label image (same stem) in the labels folder; training needs labels")
        return rgb, gray, None
    return rgb, gray, read_labels(item.label_path, n_classes, ignore, rgb.shape[:2])


def _image_for(model, rgb, gray):
    """The array the model sees: the gray channel for grayscale files (so colour modes refuse them)."""
    return rgb[..., 0] if gray else rgb


def image_samples(model, items, n_classes: int, ignore: int = 255, progress: bool = True) -> SuperpixelSamples:
    """Labelled superpixels of image folder items under ``model``'s segmentation and features."""
    Xs, ys, gs, ss, stems = [], [], [], [], []
    for i, item in enumerate(_bar(items, len(items), "images") if progress else items):
        rgb, gray, labels = load_image(item, n_classes, ignore)
        try:
            seg, n, X = model.features(_image_for(model, rgb, gray))
        except ValueError as exc:
            raise ValueError(f"{item.image_path}: {exc}") from None
        y = superpixel_labels(seg, labels, n, n_classes)
        ok = y >= 0
        Xs.append(X[ok])
        ys.append(y[ok])
        gs.append(np.full(int(ok.sum()), i, np.int64))
        ss.append(np.bincount(seg[seg >= 0], minlength=n)[ok])
        stems.append(item.stem)
    if not Xs:
        raise ValueError("no images to take superpixels from")
    return SuperpixelSamples(np.concatenate(Xs), np.concatenate(ys), np.concatenate(gs), stems, np.concatenate(ss))


def image_tiles(shape, patch_px: int):
    """(patch_index (H, W), n_patches) of square tiles, as the visual SVM's patches on image folders."""
    patch_index, (rows, cols) = tile_patch_index(shape[0], shape[1], patch_px)
    return patch_index, rows * cols


@dataclass
class FrameTopView:
    """One log frame on the ground: the top view of its colour image and labels."""

    view: TopView
    labels: np.ndarray | None  # (rows, cols) uint8, 255 unlabelled or unseen
    camera_labels: np.ndarray | None  # the frame's own label image (H, W)


def _tilt_at(gt: dict, t_s: float) -> tuple[float, float]:
    from agent.perception import trajectory_at

    p = trajectory_at(gt, t_s, ("roll_rad", "pitch_rad"))
    return p["roll_rad"], p["pitch_rad"]


def log_frame_top_view(log, index: int, roi_m=DEFAULT_ROI_M, resolution_m_px: float = DEFAULT_RESOLUTION_M_PX,
                       gt: dict | None = None, frame=None) -> FrameTopView:
    """The top view of frame ``index`` of a traverse log (camera model, mount, GT roll and pitch).

    ``frame``: ``log.frame(index)`` when the caller has already read it (it is not read again)."""
    gt = log.ground_truth() if gt is None else gt
    if gt is None:
        raise ValueError(f"{log.path}: has no ground_truth.csv; the rover's tilt is needed for the top view")
    frame = log.frame(index) if frame is None else frame
    roll, pitch = _tilt_at(gt, frame.t)
    T = level_camera_pose(log.camera.T_body_camera, roll, pitch)
    view = top_view(np.asarray(frame.colour_rgb), log.camera.K, T, roi_m, resolution_m_px)
    labels = log.labels(index)
    top_labels = None
    if labels is not None:
        top_labels = top_view(labels, log.camera.K, T, roi_m, resolution_m_px, interpolation="nearest", fill=255).image
    return FrameTopView(view, top_labels, labels)


def top_view_cells(view: TopView, cell_m: float = 0.2) -> tuple[np.ndarray, int, np.ndarray]:
    """(patch_index (rows, cols) -1 unseen, n_patches, cells (n, 2) (i, j)) of ``cell_m`` ground
    cells of the top view (the levelled body frame, origin at the body origin)."""
    xy = view.ground_xy_m.reshape(-1, 2)
    ij = ground_cells(xy, cell_m)
    ok = view.valid.reshape(-1)
    cells, inverse = np.unique(ij[ok], axis=0, return_inverse=True)
    index = np.full(xy.shape[0], -1, np.int64)
    index[ok] = inverse.reshape(-1)
    return index.reshape(view.valid.shape), int(cells.shape[0]), cells


def log_samples(model, log, frames, n_classes: int, roi_m=DEFAULT_ROI_M, resolution_m_px: float = DEFAULT_RESOLUTION_M_PX,
                progress: bool = True) -> SuperpixelSamples:
    """Labelled top-view superpixels of the given frames of a traverse log."""
    gt = log.ground_truth()
    Xs, ys, gs, ss, stems = [], [], [], [], []
    for i, index in enumerate(_bar(frames, len(frames), "frames") if progress else frames):
        tv = log_frame_top_view(log, index, roi_m, resolution_m_px, gt)
        if tv.labels is None:
            raise ValueError(f"{log.path}: frame {index} has no label image; training needs labelled frames")
        if not tv.view.valid.any():
            continue
        try:
            seg, n, X = model.features(tv.view.image, mask=tv.view.valid)
        except ValueError as exc:
            raise ValueError(f"{log.path}: frame {index}: {exc}") from None
        y = superpixel_labels(seg, tv.labels, n, n_classes)
        ok = y >= 0
        Xs.append(X[ok])
        ys.append(y[ok])
        gs.append(np.full(int(ok.sum()), i, np.int64))
        ss.append(np.bincount(seg[seg >= 0], minlength=n)[ok])
        stems.append(f"frame{index:06d}")
    if not Xs:
        raise ValueError(f"{log.path}: no frame sees the top-view region {tuple(roi_m)} m")
    return SuperpixelSamples(np.concatenate(Xs), np.concatenate(ys), np.concatenate(gs), stems, np.concatenate(ss))


def write_image_predictions(model, items, out_dir, progress: bool = True) -> int:
    """STEM.png class maps (255 = no prediction) and STEM.npy (H, W, k) float32 probabilities.

    The same files as ``tortoise visual predict`` writes for the SVM classifier: here every pixel
    takes the probabilities of its superpixel.
    """
    from pathlib import Path

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    k = len(model.classes_)
    for item in (_bar(items, len(items), "images") if progress else items):
        rgb, gray, _ = load_image(item, k, require_labels=False)
        try:
            pred = model.predict_image(_image_for(model, rgb, gray))
        except ValueError as exc:
            raise ValueError(f"{item.image_path}: {exc}") from None
        p = pred.pixel_proba
        ok = np.isfinite(p).all(axis=2)
        class_map = np.where(ok, np.nan_to_num(p).argmax(axis=2), 255).astype(np.uint8)
        with atomic_path(out_dir / f"{item.stem}.png") as tmp:
            if not cv2.imwrite(str(tmp), class_map):
                raise OSError(f"{out_dir / (item.stem + '.png')}: could not write")
        with atomic_path(out_dir / f"{item.stem}.npy") as tmp:
            with open(tmp, "wb") as f:
                np.save(f, p.astype(np.float32))
    return len(items)


def log_frame_camera_proba(model, tv: FrameTopView, cell_m: float | None = None):
    """Classify one top-view frame: (SuperpixelPrediction on the top view, (H, W, k) camera-pixel
    probabilities mapped back through the homography, NaN where the ray misses the region)."""
    patch_index = n = None
    if cell_m is not None:
        patch_index, n, _ = top_view_cells(tv.view, cell_m)
    pred = model.predict_image(tv.view.image, mask=tv.view.valid, patch_index=patch_index, n_patches=n)
    camera = top_view_to_image(pred.pixel_proba, tv.view)
    return pred, camera, patch_index


def frame_patch_probabilities(model, log, index: int, patch_index, n_patches: int, roi_m=None,
                              resolution_m_px: float | None = None, gt: dict | None = None, frame=None):
    """(n_patches, k) probabilities of this classifier for *another* classifier's patches of a frame.

    ``patch_index`` (H, W) assigns camera pixels to patches (e.g. the SVM's 20 cm world cells from
    :func:`replay.datasets.visual.log_frame_patches`); each patch gets the mean over its pixels of
    the top-view probabilities mapped back to the camera, NaN rows for patches outside the top-view
    region. So reports (Table I, ROC) can put both classifiers in columns over the same patches.
    ``roi_m``/``resolution_m_px`` default to the model's training values; ``frame`` is
    ``log.frame(index)`` if the caller has read it already.
    """
    from classifiers.superpixels import pixels_to_patches

    src = getattr(model, "training_info_", {}).get("source", {})
    roi = tuple(src.get("roi_m", DEFAULT_ROI_M)) if roi_m is None else tuple(roi_m)
    res = float(src.get("resolution_m_px", DEFAULT_RESOLUTION_M_PX)) if resolution_m_px is None else float(resolution_m_px)
    tv = log_frame_top_view(log, index, roi, res, gt, frame)
    if not tv.view.valid.any():
        return np.full((int(n_patches), len(model.classes_)), np.nan)
    _, camera, _ = log_frame_camera_proba(model, tv)
    return pixels_to_patches(camera, patch_index, n_patches)


def tile_labels(labels, patch_px: int, n_classes: int, min_labelled: float = 0.5, min_purity: float = 0.5):
    """(patch_index, n_patches, patch_label) of the visual SVM's tiles for a label image."""
    patch_index, n = image_tiles(labels.shape, patch_px)
    return patch_index, n, patch_labels(labels, patch_index, n, n_classes, min_labelled, min_purity)
