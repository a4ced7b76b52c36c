"""Labelled images on disk for the visual classifier: image + label folders, or traverse logs.

Folder format (``tortoise visual train --images DIR --labels DIR``): every image
``IMAGES/STEM.{png,jpg,jpeg,bmp,tif,tiff}`` has a label image ``LABELS/STEM.png`` (any of those
suffixes) of the same size, one 8-bit class index per pixel: value i is the i-th class of
``--classes``, ``ignore`` (default 255) is unlabelled; any other value is an error. Images
may be colour or grayscale (grayscale files, or RGB files whose three channels are equal, make
the colour mode unavailable).

Without depth, the patches are square tiles of ``patch_px`` pixels. A tile's label is the
majority class of its labelled pixels, provided at least ``min_labelled`` of its pixels are
labelled and the majority holds at least ``min_purity`` of them; other tiles are unlabelled
(not trained on, not evaluated).

From a traverse log the patches are 20 cm ground cells: depth -> 2.5-D outlier rule (on the
Euclidean range) -> camera points -> world frame through the ground-truth pose at the frame
time -> cells, all in :func:`classifiers.geometry.frame_patch_geometry` (which also gives the
cells' geometry features).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from agent.perception import camera_ray_planes, frame_patches, pose_from_trajectory
from classifiers.colour import is_grayscale
from classifiers.patches import tile_patch_index
from memory.sampling import ImagePatches, sample_training_data

__all__ = [
    "IMAGE_SUFFIXES",
    "LabelledImage",
    "find_images",
    "read_image",
    "read_labels",
    "patch_labels",
    "ImagePatches",
    "image_patches",
    "log_frame_patches",
    "sample_training_data",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class LabelledImage:
    stem: str
    image_path: Path
    label_path: Path | None


def _by_stem(folder: Path, what: str) -> dict[str, Path]:
    if not folder.is_dir():
        raise ValueError(f"{folder}: {what} folder does not exist")
    found: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
            if p.stem in found:
                raise ValueError(f"{folder}: two {what} files share the stem {p.stem!r} ({found[p.stem].name}, {p.name})")
            found[p.stem] = p
    return found


def find_images(images_dir, labels_dir=None, require_labels: bool = True) -> list[LabelledImage]:
    """Images of a folder, sorted by stem, each with its label image (same stem) if any."""
    images = _by_stem(Path(images_dir), "images")
    if not images:
        raise ValueError(f"{images_dir}: no images ({', '.join(IMAGE_SUFFIXES)})")
    labels = _by_stem(Path(labels_dir), "labels") if labels_dir is not None else {}
    items = [LabelledImage(s, p, labels.get(s)) for s, p in images.items()]
    if require_labels:
        missing = [i.stem for i in items if i.label_path is None]
        if len(missing) == len(items):
            raise ValueError(f"{labels_dir}: no label image shares a stem with the images in {images_dir}")
        items = [i for i in items if i.label_path is not None]
    return items


MAX_IMAGE_PIXELS = 2**30  # OpenCV's own limit (CV_IO_MAX_IMAGE_PIXELS): larger PNGs are refused from their header


def _imread(path, what: str) -> np.ndarray:
    """``cv2.imread(path, IMREAD_UNCHANGED)`` with one-line errors: a PNG whose header claims more
    than :data:`MAX_IMAGE_PIXELS` (a decompression bomb) is refused from its header, and
    libpng's own stderr messages go into the error instead of the terminal."""
    from replay.log.png import PNG_SIGNATURE, imread_quietly, png_info

    path = Path(path)
    with open(path, "rb") as f:
        is_png = f.read(8) == PNG_SIGNATURE
    if is_png:
        info = png_info(path)
        if info.width_px * info.height_px > MAX_IMAGE_PIXELS:
            raise ValueError(f"{path}: {what} claims {info.width_px}x{info.height_px} pixels, more than "
                             f"{MAX_IMAGE_PIXELS} (a corrupt or malicious file?)")
    image, messages = imread_quietly(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{path}: not a readable {what}{' (' + messages + ')' if messages else ''}")
    return image


def read_image(path) -> tuple[np.ndarray, bool]:
    """(H, W, 3) uint8 RGB and whether it is grayscale (one channel, or three equal ones)."""
    raw = _imread(path, "image")
    if raw.dtype == np.uint16:
        raw = (raw // 257).astype(np.uint8)
    if raw.dtype != np.uint8:
        raise ValueError(f"{path}: expected an 8- or 16-bit image; got dtype {raw.dtype}")
    if raw.ndim == 2:
        return np.repeat(raw[..., None], 3, axis=2), True
    if raw.shape[2] == 4:
        raw = raw[..., :3]
    rgb = np.ascontiguousarray(raw[..., ::-1])
    return rgb, is_grayscale(rgb)


def read_labels(path, n_classes: int, ignore: int = 255, shape=None) -> np.ndarray:
    """(H, W) uint8 class indices 0..n_classes-1, 255 where unlabelled (``ignore``)."""
    lab = _imread(path, "label image")
    if lab.ndim == 3:
        if not (np.array_equal(lab[..., 0], lab[..., 1]) and np.array_equal(lab[..., 0], lab[..., 2])):
            raise ValueError(f"{path}: label image must have one channel (class index per pixel); got {lab.shape[2]} different channels")
        lab = lab[..., 0]
    if lab.dtype != np.uint8:
        raise ValueError(f"{path}: label image must be 8-bit; got dtype {lab.dtype}")
    if shape is not None and lab.shape != tuple(shape):
        raise ValueError(f"{path}: label image is {lab.shape[1]}x{lab.shape[0]}; its image is {shape[1]}x{shape[0]}")
    unlabelled = lab == ignore
    bad = (lab >= n_classes) & ~unlabelled
    if bad.any():
        raise ValueError(
            f"{path}: holds label value {int(lab[bad][0])}; expected 0..{n_classes - 1} (the --classes) or {ignore} (--ignore)"
        )
    out = lab.copy()
    out[unlabelled] = 255
    return out


def patch_labels(labels, patch_index, n_patches: int, n_classes: int, min_labelled: float = 0.5,
                 min_purity: float = 0.5) -> np.ndarray:
    """(n_patches,) majority class per patch, -1 where too few labelled pixels or too mixed."""
    lab = np.asarray(labels).reshape(-1)
    idx = np.asarray(patch_index).reshape(-1)
    inside = idx >= 0
    size = np.bincount(idx[inside], minlength=n_patches)
    use = inside & (lab < n_classes)
    counts = np.zeros((n_patches, n_classes), dtype=np.int64)
    np.add.at(counts, (idx[use], lab[use].astype(np.int64)), 1)
    labelled = counts.sum(axis=1)
    best = counts.argmax(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = (labelled > 0) & (labelled >= min_labelled * size) & (counts.max(axis=1) >= min_purity * labelled)
    return np.where(ok, best, -1)


def image_patches(item: LabelledImage, n_classes: int, patch_px: int, ignore: int = 255,
                  min_labelled: float = 0.5, min_purity: float = 0.5) -> ImagePatches:
    rgb, gray = read_image(item.image_path)
    patch_index, (n_rows, n_cols) = tile_patch_index(rgb.shape[0], rgb.shape[1], patch_px)
    n_patches = n_rows * n_cols
    labels = plabels = None
    if item.label_path is not None:
        labels = read_labels(item.label_path, n_classes, ignore, rgb.shape[:2])
        plabels = patch_labels(labels, patch_index, n_patches, n_classes, min_labelled, min_purity)
    return ImagePatches(item.stem, rgb, gray, labels, patch_index, n_patches, plabels)


def log_frame_patches(log, index: int, cell_m: float = 0.2, min_labelled: float = 0.5,
                      min_purity: float = 0.5, jump_m: float = 0.5, n_rows: int = 5,
                      rays_camera: np.ndarray | None = None) -> ImagePatches:
    """One traverse-log frame cut into ground cells through depth, camera model and GT pose.

    ``rays_camera`` is ``ray_planes(log.camera.rays_camera())`` (or the (H, W, 3) rays
    themselves), which callers cutting many frames of one log can compute once and pass. The
    outlier rule, world points, cells and geometry features come from one call
    (:func:`classifiers.geometry.frame_patch_geometry`).
    """
    gt = log.ground_truth()
    if gt is None:
        raise ValueError(f"{log.path}: has no ground_truth.csv; poses are needed to place pixels on the ground")
    frame = log.frame(index)
    rays = camera_ray_planes(log.camera) if rays_camera is None else rays_camera
    geo = frame_patches(frame.depth_m, log.camera, pose_from_trajectory(gt, frame.t), cell_m, rays, jump_m, n_rows)
    patch_index = geo.patch_index
    n_patches = geo.n_patches
    labels = log.labels(index)
    k = len(log.terrain_names)
    plabels = None if labels is None else patch_labels(labels, patch_index, n_patches, k, min_labelled, min_purity)
    rgb = np.asarray(frame.colour_rgb)
    return ImagePatches(f"frame{index:06d}", rgb, is_grayscale(rgb), labels, patch_index, n_patches, plabels,
                        geo.geometry)
