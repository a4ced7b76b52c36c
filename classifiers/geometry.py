"""Geometric features per ground patch (section II.C of the reference paper).

For every patch (a 20 cm x 20 cm ground cell in the pipeline) the points that fall in it give

* ``slope_deg``: angle between the least-squares plane and the horizontal, in degrees. The
  plane is the total-least-squares fit (it minimises the squared distances *along its normal*,
  which is the deviation the paper measures): it passes through the centroid and its normal is
  the eigenvector of the points' 3x3 covariance with the smallest eigenvalue, so the slope is
  ``arccos(|n_z|)``;
* ``plane_msd_m2``: mean-squared deviation from that plane along its normal = the smallest
  eigenvalue of the (population, 1/n) covariance;
* ``height_var_m2``: population variance of the points' heights z;
* ``height_range_m``: highest minus lowest z.

Points are in a frame with z up (the world frame). Everything is computed for all patches at
once: per-patch moments in two compiled passes over the points (means, then centred products
and the z extremes) and a compiled Jacobi eigen-decomposition of every 3x3 covariance. A patch with fewer than ``min_points`` points gets
NaN features (its plane is undefined).
"""

from __future__ import annotations

import numpy as np

from classifiers.jit import jit

__all__ = ["GEOMETRY_FEATURE_NAMES", "patch_geometry_features"]

GEOMETRY_FEATURE_NAMES = ("slope_deg", "plane_msd_m2", "height_var_m2", "height_range_m")


@jit
def _patch_moments(pts, idx, n_patches):
    """Per patch: point count, 3x3 population covariance (two passes: means, then centred
    products, for accuracy far from the origin) and lowest / highest z. Points with a negative
    index or a non-finite coordinate are skipped."""
    counts = np.zeros(n_patches, dtype=np.int64)
    means = np.zeros((n_patches, 3))
    used = np.empty(pts.shape[0], dtype=np.bool_)  # decided once, for both passes
    for n in range(pts.shape[0]):
        p = idx[n]
        x = pts[n, 0]
        y = pts[n, 1]
        z = pts[n, 2]
        used[n] = p >= 0 and np.isfinite(x) and np.isfinite(y) and np.isfinite(z)
        if not used[n]:
            continue
        counts[p] += 1
        means[p, 0] += x
        means[p, 1] += y
        means[p, 2] += z
    for p in range(n_patches):
        if counts[p] > 0:
            for a in range(3):
                means[p, a] /= counts[p]
    cov = np.zeros((n_patches, 3, 3))
    z_min = np.full(n_patches, np.inf)
    z_max = np.full(n_patches, -np.inf)
    for n in range(pts.shape[0]):
        if not used[n]:
            continue
        p = idx[n]
        z = pts[n, 2]
        dx = pts[n, 0] - means[p, 0]
        dy = pts[n, 1] - means[p, 1]
        dz = z - means[p, 2]
        cov[p, 0, 0] += dx * dx
        cov[p, 0, 1] += dx * dy
        cov[p, 0, 2] += dx * dz
        cov[p, 1, 1] += dy * dy
        cov[p, 1, 2] += dy * dz
        cov[p, 2, 2] += dz * dz
        z_min[p] = min(z_min[p], z)
        z_max[p] = max(z_max[p], z)
    for p in range(n_patches):
        if counts[p] > 0:
            for a in range(3):
                for b in range(a, 3):
                    cov[p, a, b] /= counts[p]
                    cov[p, b, a] = cov[p, a, b]
    return counts, cov, z_min, z_max


@jit
def _smallest_eigenpairs(cov, ok, out_value, out_normal_z):
    """Smallest eigenvalue and |z| of its unit eigenvector for each 3x3 symmetric ``cov[p]``
    with ``ok[p]``, by cyclic Jacobi rotations (to full double precision: rotations stop when
    the off-diagonal part is below 1e-30 of the matrix, or after 50 sweeps)."""
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for n in range(cov.shape[0]):
        if not ok[n]:
            continue
        for i in range(3):
            for j in range(3):
                a[i, j] = cov[n, i, j]
                v[i, j] = 1.0 if i == j else 0.0
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        for _ in range(50):
            off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
            if off <= 1e-30 * (scale + off):
                break
            for p, q in ((0, 1), (0, 2), (1, 2)):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                # the rotation that zeroes a[p, q] (Rutishauser's stable form)
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(3):  # A <- A J (columns p, q)
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - sn * akq
                    a[k, q] = sn * akp + c * akq
                for k in range(3):  # A <- J^T A (rows p, q)
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - sn * aqk
                    a[q, k] = sn * apk + c * aqk
                for k in range(3):  # V <- V J: the columns of V are the eigenvectors
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - sn * vkq
                    v[k, q] = sn * vkp + c * vkq
        smallest = 0
        for i in range(1, 3):
            if a[i, i] < a[smallest, smallest]:
                smallest = i
        out_value[n] = a[smallest, smallest]
        norm = np.sqrt(v[0, smallest] ** 2 + v[1, smallest] ** 2 + v[2, smallest] ** 2)
        out_normal_z[n] = abs(v[2, smallest]) / norm


def patch_geometry_features(points_m, patch_index, n_patches: int | None = None, min_points: int = 3):
    """Per-patch [slope_deg, plane_msd_m2, height_var_m2, height_range_m] and point counts.

    ``points_m`` is (N, 3) (x, y, z up); ``patch_index`` (N,) integer patch of each point, in
    ``[0, n_patches)`` (negative = not in any patch, ignored). Returns ``(features, counts)``:
    (n_patches, 4) float64 with NaN rows where a patch has fewer than ``min_points`` points,
    and (n_patches,) int64.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    idx = np.asarray(patch_index)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must be (N, 3); got shape {pts.shape}")
    if idx.shape != (pts.shape[0],) or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"patch_index must be (N,) = ({pts.shape[0]},) integers; got shape {idx.shape} dtype {idx.dtype}")
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 (a plane needs three points); got {min_points}")
    idx = idx.astype(np.int64, copy=False)
    if n_patches is None:  # the patches of the points that count
        used = idx[(idx >= 0) & np.isfinite(pts).all(axis=1)]
        n_patches = int(used.max()) + 1 if used.size else 0
    if idx.size and idx.max() >= n_patches:
        raise ValueError(f"patch_index holds {int(idx.max())}, outside [0, n_patches={n_patches})")
    features = np.full((n_patches, 4), np.nan)
    if n_patches == 0:
        return features, np.zeros(0, dtype=np.int64)
    counts, cov, z_min, z_max = _patch_moments(pts, idx, int(n_patches))
    ok = counts >= min_points
    smallest = np.empty(n_patches)
    normal_z = np.empty(n_patches)
    _smallest_eigenpairs(cov, ok, smallest, normal_z)
    features[ok, 0] = np.degrees(np.arccos(np.clip(normal_z[ok], 0.0, 1.0)))
    features[ok, 1] = np.maximum(smallest[ok], 0.0)
    features[ok, 2] = cov[ok, 2, 2]
    features[ok, 3] = (z_max - z_min)[ok]
    return features, counts
