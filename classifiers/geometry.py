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
once from per-patch moments (``np.bincount``), one batched 3x3 eigen-decomposition and
``np.maximum.at`` / ``np.minimum.at`` for the extremes: no Python loop per patch. A patch with fewer than ``min_points`` points gets
NaN features (its plane is undefined).
"""

from __future__ import annotations

import numpy as np

__all__ = ["GEOMETRY_FEATURE_NAMES", "patch_geometry_features"]

GEOMETRY_FEATURE_NAMES = ("slope_deg", "plane_msd_m2", "height_var_m2", "height_range_m")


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
    cols = [np.ascontiguousarray(pts[:, a]) for a in range(3)]  # column-wise: fast reductions
    keep = (idx >= 0) & np.isfinite(cols[0]) & np.isfinite(cols[1]) & np.isfinite(cols[2])
    if not keep.all():
        cols = [c[keep] for c in cols]
        idx = idx[keep]
    idx = idx.astype(np.int64, copy=False)
    if n_patches is None:
        n_patches = int(idx.max()) + 1 if idx.size else 0
    if idx.size and idx.max() >= n_patches:
        raise ValueError(f"patch_index holds {int(idx.max())}, outside [0, n_patches={n_patches})")
    features = np.full((n_patches, 4), np.nan)
    counts = np.bincount(idx, minlength=n_patches).astype(np.int64)
    if n_patches == 0 or idx.size == 0:
        return features, counts
    safe = np.maximum(counts, 1).astype(np.float64)
    d = [c - (np.bincount(idx, weights=c, minlength=n_patches) / safe)[idx] for c in cols]
    cov = np.empty((n_patches, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = np.bincount(idx, weights=d[a] * d[b], minlength=n_patches) / safe
            cov[:, b, a] = cov[:, a, b]
    ok = counts >= min_points
    evals, evecs = np.linalg.eigh(cov[ok])  # ascending eigenvalues
    normal_z = np.abs(evecs[:, 2, 0])
    features[ok, 0] = np.degrees(np.arccos(np.clip(normal_z, 0.0, 1.0)))
    features[ok, 1] = np.maximum(evals[:, 0], 0.0)
    features[ok, 2] = cov[ok, 2, 2]
    # height range: unbuffered per-patch max and min (ufunc.at, O(N), no sort)
    z_max = np.full(n_patches, -np.inf)
    z_min = np.full(n_patches, np.inf)
    np.maximum.at(z_max, idx, cols[2])
    np.minimum.at(z_min, idx, cols[2])
    height_range = z_max - z_min
    features[ok, 3] = height_range[ok]
    return features, counts
