"""SLIC superpixels, their labels and their colour and co-occurrence texture features.

The slip paper's terrain classifier (Section 3.2, 4.3.1) cuts the (top-view) image into SLIC
superpixels [Achanta et al. 2012] instead of fixed tiles, and describes each superpixel by

- ``lab``: the mean a* and mean b* of CIE L*a*b* (L* dropped "to reduce the effect of lighting
  conditions"; colour images only),
- ``glcm``: the energy and contrast of the gray-level co-occurrence matrix of its pixels
  (scikit-image's definitions: ``energy = sqrt(sum P^2)``, ``contrast = sum P (i - j)^2``, with
  P the symmetric, normalised GLCM), averaged over the angles 0, 45, 90, 135 degrees, one pair
  per co-occurrence distance,
- ``intensity``: the mean and standard deviation of the gray level in [0, 1] (not in the paper;
  with ``glcm`` the default for grayscale images, where ``lab`` does not exist).

A superpixel's GLCM counts only pixel pairs that both lie inside it, on the gray image
quantised to ``glcm_levels`` levels (``min(floor(g L), L - 1)`` of the gray ``g`` in [0, 1]);
contrast is in squared levels, so it depends on ``glcm_levels`` (32 by default).
:func:`superpixel_features` counts every superpixel's pairs at once (one ``np.bincount`` per
offset); :func:`superpixel_features_reference` is the straightforward loop over superpixels
through ``skimage.feature.graycomatrix``/``graycoprops``, which the tests and the benchmark
compare it against.

A superpixel is labelled with a class when *more than half* of its pixels belong to that class
(4.3.1: "When more than half the pixels in a superpixel belonged to one class, the whole
superpixel was classified as that class"); otherwise it is unlabelled (-1).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["MODES", "DEFAULT_GLCM_DISTANCES_PX", "DEFAULT_GLCM_LEVELS", "GLCM_ANGLES_RAD", "slic_segments",
           "superpixel_labels", "superpixel_features", "superpixel_features_reference", "feature_names",
           "check_modes", "default_modes", "gray_levels", "lab_image", "superpixels_to_pixels",
           "pixels_to_patches"]

MODES = ("lab", "glcm", "intensity")
DEFAULT_GLCM_LEVELS = 32
DEFAULT_GLCM_DISTANCES_PX = (1,)
GLCM_ANGLES_RAD = (0.0, np.pi / 4, np.pi / 2, 3 * np.pi / 4)


def _unit_float(image) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype == np.uint8:
        return image.astype(np.float32) / np.float32(255.0)
    if image.dtype == np.uint16:
        return image.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(image.dtype, np.floating):
        return np.clip(image, 0.0, 1.0).astype(np.float32)
    raise ValueError(f"image dtype must be uint8, uint16 or float in [0, 1]; got {image.dtype}")


def _check_image(image) -> tuple[np.ndarray, bool]:
    """(H, W, 3) float32 RGB or (H, W) float32 gray in [0, 1], and whether it has colour."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 2 and image.shape[0] > 0 and image.shape[1] > 0:
        return _unit_float(image), False
    if image.ndim == 3 and image.shape[2] == 3 and image.shape[0] > 0 and image.shape[1] > 0:
        rgb = _unit_float(image)
        gray = np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 0], rgb[..., 2])
        return (rgb[..., 0] if gray else rgb), not gray
    raise ValueError(f"image must be a non-empty (H, W) gray or (H, W, 3) RGB image; got shape {image.shape}")


def default_modes(has_colour: bool) -> tuple[str, ...]:
    """The paper's (lab, glcm) for colour images; (glcm, intensity) for grayscale ones."""
    return ("lab", "glcm") if has_colour else ("glcm", "intensity")


def check_modes(modes) -> tuple[str, ...]:
    if isinstance(modes, str):
        modes = tuple(m.strip() for m in modes.split(",") if m.strip())
    modes = tuple(modes)
    if not modes or len(set(modes)) != len(modes) or any(m not in MODES for m in modes):
        raise ValueError(f"modes must be distinct names among {MODES}; got {modes}")
    return modes


def _check_distances(distances_px) -> tuple[int, ...]:
    d = tuple(distances_px)
    if not d or any(int(v) != v or v < 1 for v in d) or len(set(d)) != len(d):
        raise ValueError(f"glcm_distances_px must be distinct positive integers (px); got {d}")
    return tuple(int(v) for v in d)


def _check_levels(levels) -> int:
    if int(levels) != levels or not 2 <= levels <= 256:
        raise ValueError(f"glcm_levels must be an integer in 2..256; got {levels!r}")
    return int(levels)


def feature_names(modes, glcm_distances_px=DEFAULT_GLCM_DISTANCES_PX) -> tuple[str, ...]:
    """Column names of :func:`superpixel_features`, in order."""
    names = []
    for m in check_modes(modes):
        if m == "lab":
            names += ["mean_a", "mean_b"]
        elif m == "glcm":
            for d in _check_distances(glcm_distances_px):
                names += [f"glcm_energy_d{d}", f"glcm_contrast_d{d}"]
        else:
            names += ["gray_mean", "gray_std"]
    return tuple(names)


def lab_image(rgb) -> np.ndarray:
    """(H, W, 3) float32 CIE L*a*b* (D65; L* in 0..100) of an RGB image (OpenCV's sRGB conversion)."""
    rgb, colour = _check_image(rgb)
    if not colour:
        rgb = np.repeat(rgb[..., None], 3, axis=2)
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2Lab)


def _gray(img: np.ndarray, colour: bool) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if colour else img


def gray_levels(image, levels: int = DEFAULT_GLCM_LEVELS) -> np.ndarray:
    """(H, W) uint8 gray levels ``min(floor(g levels), levels - 1)`` of the gray image g in [0, 1]."""
    img, colour = _check_image(image)
    g = _gray(img, colour)
    L = _check_levels(levels)
    return np.minimum((g * np.float32(L)).astype(np.int64), L - 1).astype(np.uint8)


def slic_segments(image, n_segments: int = 200, compactness: float = 10.0, mask=None, max_num_iter: int = 10,
                  ) -> tuple[np.ndarray, int]:
    """SLIC superpixels: ((H, W) int64 segment index, -1 outside ``mask``; number of segments).

    scikit-image's ``slic`` in CIE L*a*b* (converted by OpenCV) for colour images; a grayscale
    image is given to it as L* = 100 g, so that ``compactness`` means the same for both. With a
    ``mask`` (the ground a top view sees), the whole image is segmented and the pixels outside the
    mask dropped: a superpixel that crosses the mask's edge keeps its inside part (scikit-image's
    own masked SLIC gives similar segments at 3x the time: 90 vs 30 ms on a 200 x 200 top view).
    Segments are numbered 0..n-1 in raster order of their first pixel. Deterministic (SLIC seeds
    on a grid).
    """
    from skimage.segmentation import slic

    img, colour = _check_image(image)
    if int(n_segments) != n_segments or n_segments < 1:
        raise ValueError(f"n_segments must be a positive integer; got {n_segments!r}")
    if not (np.isfinite(compactness) and compactness > 0):
        raise ValueError(f"compactness must be > 0; got {compactness!r}")
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != img.shape[:2]:
            raise ValueError(f"mask must be (H, W) = {img.shape[:2]} like the image; got {m.shape}")
        if not m.any():
            raise ValueError("mask selects no pixel: nothing to segment")
    if colour:
        lab = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2Lab)
        seg = slic(lab, n_segments=int(n_segments), compactness=float(compactness), start_label=0, channel_axis=-1,
                   convert2lab=False, max_num_iter=max_num_iter)
    else:
        seg = slic(img * np.float32(100.0), n_segments=int(n_segments), compactness=float(compactness), start_label=0,
                   channel_axis=None, max_num_iter=max_num_iter)
    seg = seg.astype(np.int64)
    if m is not None:
        seg[~m] = -1
    # raster-order numbering 0..n-1 of the segments left
    flat = seg.reshape(-1)
    inside = flat >= 0
    present, first = np.unique(flat[inside], return_index=True)
    lookup = np.full(int(present.max()) + 1 if present.size else 0, -1, np.int64)
    lookup[present[np.argsort(first, kind="stable")]] = np.arange(present.size)
    out = np.full(flat.shape, -1, np.int64)
    out[inside] = lookup[flat[inside]]
    return out.reshape(seg.shape), int(present.size)


def _check_segments(segments, shape, n_segments) -> np.ndarray:
    seg = np.asarray(segments)
    if seg.shape != tuple(shape) or not np.issubdtype(seg.dtype, np.integer):
        raise ValueError(f"segments must be an integer (H, W) = {tuple(shape)} array; got {seg.dtype} {seg.shape}")
    if int(n_segments) != n_segments or n_segments < 1:
        raise ValueError(f"n_segments must be a positive integer; got {n_segments!r}")
    if seg.size and (seg.min() < -1 or seg.max() >= n_segments):
        raise ValueError(f"segments must hold -1 (none) or 0..{int(n_segments) - 1}; got values {int(seg.min())}..{int(seg.max())}")
    return seg.astype(np.int64, copy=False)


def superpixel_labels(segments, labels, n_segments: int, n_classes: int) -> np.ndarray:
    """(n_segments,) class of each superpixel: the class of *more than half* of its pixels, else -1.

    ``labels`` (H, W) holds class indices 0..n_classes-1; any other value (e.g. 255) is
    unlabelled and counts against every class (a superpixel mostly unlabelled is unlabelled).
    """
    lab = np.asarray(labels)
    seg = _check_segments(segments, lab.shape, n_segments)
    if int(n_classes) != n_classes or n_classes < 1:
        raise ValueError(f"n_classes must be a positive integer; got {n_classes!r}")
    s = seg.reshape(-1)
    c = lab.reshape(-1).astype(np.int64)
    inside = s >= 0
    size = np.bincount(s[inside], minlength=n_segments)
    use = inside & (c >= 0) & (c < n_classes)
    counts = np.bincount(s[use] * n_classes + c[use], minlength=n_segments * n_classes).reshape(n_segments, n_classes)
    best = counts.argmax(axis=1)
    return np.where(2 * counts.max(axis=1) > size, best, -1)


def _offsets(distances_px) -> list[tuple[int, int]]:
    """(row, col) offsets of scikit-image's graycomatrix for each (distance, angle), distance-major."""
    return [(int(round(np.sin(a) * d)), int(round(np.cos(a) * d))) for d in distances_px for a in GLCM_ANGLES_RAD]


def _pair_slices(dr: int, dc: int, h: int, w: int):
    """Slices (first, second) of the pixel pairs ``(r, c) -> (r + dr, c + dc)`` inside an h x w image."""
    r0, r1 = max(0, -dr), min(h, h - dr)
    c0, c1 = max(0, -dc), min(w, w - dc)
    return (slice(r0, r1), slice(c0, c1)), (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))


def _glcm_features(q: np.ndarray, seg: np.ndarray, n: int, levels: int, distances_px) -> np.ndarray:
    """(n, 2 * len(distances)) [energy, contrast] per distance, averaged over the four angles."""
    h, w = q.shape
    L = levels
    diff2 = (np.arange(L)[:, None] - np.arange(L)[None, :]) ** 2
    q64 = q.astype(np.int64)
    out = np.zeros((n, 2 * len(distances_px)))
    n_angles = len(GLCM_ANGLES_RAD)
    for k, (dr, dc) in enumerate(_offsets(distances_px)):
        a, b = _pair_slices(dr, dc, h, w)
        sa, sb = seg[a], seg[b]
        same = (sa == sb) & (sa >= 0)
        key = (sa[same] * L + q64[a][same]) * L + q64[b][same]
        P = np.bincount(key, minlength=n * L * L).reshape(n, L, L).astype(np.float64)
        P += P.transpose(0, 2, 1)  # symmetric
        total = P.sum(axis=(1, 2))
        with np.errstate(invalid="ignore", divide="ignore"):
            P /= np.where(total > 0, total, np.nan)[:, None, None]
        energy = np.sqrt(np.einsum("nij,nij->n", P, P))
        contrast = np.einsum("nij,ij->n", P, diff2)
        j = 2 * (k // n_angles)
        out[:, j] += energy / n_angles
        out[:, j + 1] += contrast / n_angles
    return out  # NaN for a superpixel without any pair (a single pixel)


def _means(values: np.ndarray, s: np.ndarray, inside: np.ndarray, counts: np.ndarray, n: int) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.bincount(s[inside], weights=values.reshape(-1)[inside].astype(np.float64), minlength=n) / counts


def superpixel_features(image, segments, n_segments: int, modes=None, glcm_levels: int = DEFAULT_GLCM_LEVELS,
                        glcm_distances_px=DEFAULT_GLCM_DISTANCES_PX) -> np.ndarray:
    """(n_segments, d) features of every superpixel, columns as :func:`feature_names`.

    ``modes`` default: (lab, glcm) for colour images, (glcm, intensity) for grayscale ones (an
    RGB image with three equal channels is grayscale). Asking ``lab`` of a grayscale image is a
    ValueError. NaN rows for segment numbers without pixels; NaN GLCM values for a superpixel
    with no pair of pixels at a distance.
    """
    img, colour = _check_image(image)
    seg = _check_segments(segments, img.shape[:2], n_segments)
    modes = default_modes(colour) if modes is None else check_modes(modes)
    if "lab" in modes and not colour:
        raise ValueError("mode 'lab' needs a colour image; got a grayscale image (use modes glcm,intensity)")
    levels = _check_levels(glcm_levels)
    distances = _check_distances(glcm_distances_px)
    n = int(n_segments)
    s = seg.reshape(-1)
    inside = s >= 0
    counts = np.bincount(s[inside], minlength=n).astype(np.float64)
    counts[counts == 0] = np.nan
    gray = _gray(img, colour)
    cols = []
    for m in modes:
        if m == "lab":
            lab = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2Lab)
            cols += [_means(lab[..., 1], s, inside, counts, n), _means(lab[..., 2], s, inside, counts, n)]
        elif m == "glcm":
            q = np.minimum((gray * np.float32(levels)).astype(np.int64), levels - 1)
            g = _glcm_features(q, seg, n, levels, distances)
            cols += [g[:, j] for j in range(g.shape[1])]
        else:
            mean = _means(gray, s, inside, counts, n)
            mean_sq = _means(gray.astype(np.float64) ** 2, s, inside, counts, n)
            cols += [mean, np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))]
    X = np.column_stack(cols)
    X[np.isnan(counts)] = np.nan
    return X


def superpixel_features_reference(image, segments, n_segments: int, modes=None,
                                  glcm_levels: int = DEFAULT_GLCM_LEVELS,
                                  glcm_distances_px=DEFAULT_GLCM_DISTANCES_PX) -> np.ndarray:
    """The same features as :func:`superpixel_features`, one superpixel at a time (a Python loop).

    The GLCM comes from ``skimage.feature.graycomatrix`` on the superpixel's bounding box, with
    the pixels outside it set to an extra level that is then dropped (so only pairs inside the
    superpixel count), and ``graycoprops`` energy and contrast. The straightforward reference for
    tests and the benchmark.
    """
    from skimage.feature import graycomatrix, graycoprops

    img, colour = _check_image(image)
    seg = _check_segments(segments, img.shape[:2], n_segments)
    modes = default_modes(colour) if modes is None else check_modes(modes)
    if "lab" in modes and not colour:
        raise ValueError("mode 'lab' needs a colour image; got a grayscale image (use modes glcm,intensity)")
    levels = _check_levels(glcm_levels)
    distances = _check_distances(glcm_distances_px)
    gray = _gray(img, colour)
    q = np.minimum((gray * np.float32(levels)).astype(np.int64), levels - 1)
    lab = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2Lab) if "lab" in modes else None
    d = len(feature_names(modes, distances))
    X = np.full((int(n_segments), d), np.nan)
    for i in range(int(n_segments)):
        mask = seg == i
        if not mask.any():
            continue
        row = []
        for m in modes:
            if m == "lab":
                row += [float(lab[..., 1][mask].astype(np.float64).mean()), float(lab[..., 2][mask].astype(np.float64).mean())]
            elif m == "glcm":
                rr, cc = np.nonzero(mask)
                box = (slice(rr.min(), rr.max() + 1), slice(cc.min(), cc.max() + 1))
                crop = np.where(mask[box], q[box], levels).astype(np.uint16)
                P = graycomatrix(crop, list(distances), list(GLCM_ANGLES_RAD), levels=levels + 1, symmetric=True,
                                 normed=False)[:levels, :levels].astype(np.float64)
                for k in range(len(distances)):
                    Pk = P[:, :, k:k + 1, :]
                    if not (Pk.sum(axis=(0, 1)) > 0).all():
                        row += [np.nan, np.nan]
                        continue
                    row += [float(graycoprops(Pk, "energy").mean()), float(graycoprops(Pk, "contrast").mean())]
            else:
                g = gray[mask].astype(np.float64)
                row += [float(g.mean()), float(g.std())]
        X[i] = row
    return X


def superpixels_to_pixels(values, segments, fill=np.nan) -> np.ndarray:
    """Per-superpixel rows (n, k) spread to their pixels: (H, W, k) (``fill`` where segment -1)."""
    values = np.asarray(values)
    seg = np.asarray(segments)
    if values.ndim != 2:
        raise ValueError(f"values must be (n_segments, k); got shape {values.shape}")
    seg = _check_segments(seg, seg.shape, values.shape[0])
    out = values[np.maximum(seg, 0)].astype(np.float64)
    out[seg < 0] = fill
    return out


def pixels_to_patches(pixel_values, patch_index, n_patches: int) -> np.ndarray:
    """(n_patches, k) mean of (H, W, k) pixel values over each patch (ground cell, tile).

    Pixels with patch -1 or with a NaN row are ignored; NaN rows for patches left without any
    pixel. With superpixel probabilities spread to pixels, each patch gets the area-weighted
    mean of the probabilities of the superpixels it overlaps (rows still sum to one).
    """
    v = np.asarray(pixel_values, dtype=np.float64)
    idx = np.asarray(patch_index)
    if v.ndim != 3 or v.shape[:2] != idx.shape:
        raise ValueError(f"pixel_values must be (H, W, k) matching patch_index {idx.shape}; got {v.shape}")
    if int(n_patches) != n_patches or n_patches < 1:
        raise ValueError(f"n_patches must be a positive integer; got {n_patches!r}")
    k = v.shape[2]
    rows = v.reshape(-1, k)
    flat = idx.reshape(-1).astype(np.int64)
    ok = (flat >= 0) & np.isfinite(rows).all(axis=1)
    if ok.any() and flat[ok].max() >= n_patches:
        raise ValueError(f"patch_index holds patch {int(flat[ok].max())}; expected -1 or 0..{int(n_patches) - 1}")
    counts = np.bincount(flat[ok], minlength=int(n_patches)).astype(np.float64)
    sums = np.stack([np.bincount(flat[ok], weights=rows[ok, j], minlength=int(n_patches)) for j in range(k)], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / np.where(counts > 0, counts, np.nan)[:, None]
