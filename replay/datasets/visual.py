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

from classifiers.colour import is_grayscale
from classifiers.geometry import frame_patch_geometry, ray_planes
from classifiers.patches import tile_patch_index
from classifiers.visual import PIXEL_MODES, patch_texture_features, pixel_features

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


def read_image(path) -> tuple[np.ndarray, bool]:
    """(H, W, 3) uint8 RGB and whether it is grayscale (one channel, or three equal ones)."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ValueError(f"{path}: not a readable image")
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
    lab = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if lab is None:
        raise ValueError(f"{path}: not a readable label image")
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


@dataclass
class ImagePatches:
    """One image cut into patches: what training and evaluation need."""

    stem: str
    image_rgb: np.ndarray
    grayscale: bool
    labels: np.ndarray | None  # (H, W) uint8, 255 unlabelled
    patch_index: np.ndarray  # (H, W) int64, -1 none
    n_patches: int
    patch_label: np.ndarray | None  # (n_patches,) -1 unlabelled
    geometry_features: np.ndarray | None = None  # (n_patches, 4) from depth (NaN rows: too few points); None: no depth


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


def _pose_at(gt: dict, t_s: float) -> np.ndarray:
    from agent.rover import T_world_body_from_pose

    t = gt["t_s"]
    if not (t[0] - 1e-9 <= t_s <= t[-1] + 1e-9):
        raise ValueError(f"frame time {t_s:.3f} s is outside the ground truth ({t[0]:.3f}-{t[-1]:.3f} s)")
    values = [np.interp(t_s, t, gt[k]) for k in ("x_m", "y_m", "z_m")]
    angles = [np.interp(t_s, t, np.unwrap(gt[k])) for k in ("roll_rad", "pitch_rad", "yaw_rad")]
    return T_world_body_from_pose(*values, *angles)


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
    cam = log.camera
    T = _pose_at(gt, frame.t) @ np.asarray(cam.T_body_camera)
    rays = ray_planes(cam.rays_camera()) if rays_camera is None else rays_camera
    geo = frame_patch_geometry(frame.depth_m, rays, T, cell_m, jump_m=jump_m, n_rows=n_rows, return_points=False)
    patch_index = geo.patch_index
    n_patches = geo.cells.shape[0]
    labels = log.labels(index)
    k = len(log.terrain_names)
    plabels = None if labels is None else patch_labels(labels, patch_index, n_patches, k, min_labelled, min_purity)
    rgb = np.asarray(frame.colour_rgb)
    return ImagePatches(f"frame{index:06d}", rgb, is_grayscale(rgb), labels, patch_index, n_patches, plabels,
                        geo.features)


def sample_training_data(patch_sets, n_classes: int, modes, samples_per_class: int = 400, seed: int = 0,
                         feature_params: dict | None = None, pixel_rule: str = "patch",
                         return_patch_counts: bool = False):
    """{mode: (X, y)} with up to ``samples_per_class`` samples per class and mode, seeded.

    With ``return_patch_counts`` also the number of labelled patches per class over all the
    images (counted in the first pass, for a class prior), as ``(samples, counts)``.

    ``patch_sets`` is an iterable of :class:`ImagePatches` (or a callable returning a fresh
    iterator, so images need not all stay in memory: it is traversed twice). Pixel modes sample
    pixels uniformly over all eligible pixels of a class: with ``pixel_rule="patch"`` a pixel
    is eligible when its own label and its patch's label are that class (pixels of mixed or
    unlabelled patches are not used); with ``"pixel"`` every labelled pixel is. Geometry
    samples patches (those with a label and enough points).
    """
    if samples_per_class < 1:
        raise ValueError(f"samples_per_class must be >= 1; got {samples_per_class}")
    rng = np.random.default_rng(seed)
    get = patch_sets if callable(patch_sets) else (lambda: patch_sets)
    pixel_modes = [m for m in modes if m in PIXEL_MODES]
    use_colour = "colour" in pixel_modes

    def eligible(ps: ImagePatches) -> np.ndarray:
        lab = ps.labels.reshape(-1).astype(np.int64)
        if pixel_rule == "pixel":
            return np.where(lab < n_classes, lab, -1)
        pl = np.where(ps.patch_index.reshape(-1) >= 0, ps.patch_label[np.maximum(ps.patch_index.reshape(-1), 0)], -1)
        return np.where((lab < n_classes) & (lab == pl), lab, -1)

    # pass 1: count eligible pixels and patches per class and image
    pix_counts = []
    patch_counts = np.zeros(n_classes, dtype=np.int64)
    any_gray = False
    for ps in get():
        if ps.labels is None:
            pix_counts.append(np.zeros(n_classes, dtype=np.int64))
            continue
        any_gray |= ps.grayscale
        if ps.patch_label is not None:
            patch_counts += np.bincount(ps.patch_label[ps.patch_label >= 0], minlength=n_classes)
        e = eligible(ps)
        pix_counts.append(np.bincount(e[e >= 0], minlength=n_classes))
    if use_colour and any_gray:
        raise ValueError("colour mode requested but some training images are grayscale; use --modes without colour")
    pix_counts = np.array(pix_counts).reshape(-1, n_classes)
    # choose global pixel ranks per class, then split them per image
    chosen = []  # per class: sorted ranks
    for c in range(n_classes):
        total = int(pix_counts[:, c].sum())
        chosen.append(np.sort(rng.choice(total, size=min(total, samples_per_class), replace=False)) if total else np.zeros(0, np.int64))
    offsets = np.vstack([np.zeros((1, n_classes), np.int64), np.cumsum(pix_counts, axis=0)])
    out_X = {m: [] for m in pixel_modes}
    out_y = {m: [] for m in pixel_modes}
    geo_X, geo_y = [], []
    pt_X, pt_y = [], []
    for i, ps in enumerate(get()):
        if ps.labels is None:
            continue
        pixel_feats = None  # the image's pixel-mode features, computed once if needed
        if "patch_texture" in modes and ps.patch_label is not None:
            ok = ps.patch_label >= 0
            if ok.any():
                pixel_feats = pixel_features(ps.image_rgb, pixel_modes, feature_params)
                pt_X.append(patch_texture_features(ps.image_rgb, ps.patch_index, ps.n_patches, feature_params,
                                                   pixel=pixel_feats)[ok])
                pt_y.append(ps.patch_label[ok])
        if "geometry" in modes and ps.geometry_features is not None and ps.patch_label is not None:
            feats = ps.geometry_features
            ok = (ps.patch_label >= 0) & np.isfinite(feats).all(axis=1)
            geo_X.append(feats[ok])
            geo_y.append(ps.patch_label[ok])
        if not pixel_modes:
            continue
        e = eligible(ps)
        picks, classes = [], []
        for c in range(n_classes):
            lo, hi = offsets[i, c], offsets[i + 1, c]
            ranks = chosen[c][(chosen[c] >= lo) & (chosen[c] < hi)] - lo
            if ranks.size:
                picks.append(np.flatnonzero(e == c)[ranks])
                classes.append(np.full(ranks.size, c))
        if not picks:
            continue
        picks, classes = np.concatenate(picks), np.concatenate(classes)
        if pixel_feats is None:
            pixel_feats = pixel_features(ps.image_rgb, pixel_modes, feature_params)
        for m in pixel_modes:
            f = pixel_feats[m].reshape(-1, pixel_feats[m].shape[-1])
            out_X[m].append(f[picks])
            out_y[m].append(classes)
    samples = {}
    for m in pixel_modes:
        if out_X[m]:
            samples[m] = (np.concatenate(out_X[m]).astype(np.float64), np.concatenate(out_y[m]))
    for mode, Xs, ys in (("geometry", geo_X, geo_y), ("patch_texture", pt_X, pt_y)):
        if mode not in modes or not Xs:
            continue
        X, y = np.concatenate(Xs), np.concatenate(ys)
        keep = []
        for c in range(n_classes):
            rows = np.flatnonzero(y == c)
            if rows.size > samples_per_class:
                rows = np.sort(rng.choice(rows, size=samples_per_class, replace=False))
            keep.append(rows)
        keep = np.concatenate(keep)
        samples[mode] = (X[keep], y[keep])
    return (samples, patch_counts) if return_patch_counts else samples
