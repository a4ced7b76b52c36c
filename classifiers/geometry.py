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
once: per-patch moments in compiled passes over the points (sums and products of the offsets
from each patch's first point, which keeps full precision far from the origin, and the z
extremes) and a compiled Jacobi eigen-decomposition of every 3x3 covariance. A patch with fewer
than ``min_points`` points gets NaN features (its plane is undefined).

:func:`frame_patch_geometry` is the per-frame path from a depth image: outlier rule, world
points, ground cells and these features in two compiled passes over the image, with the same
result as :func:`classifiers.range_outliers.accepted_points`,
:func:`classifiers.patches.cell_patch_index` and :func:`patch_geometry_features` one after the
other.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from classifiers.jit import jit
from classifiers.patches import cell_patch_index
from classifiers.range_outliers import (_check_rule, _drop_row, _float_array, _range_row, _sweep_down_row, _sweep_up_row,
                                        _world_row, _world_transform, accepted_points)

__all__ = ["GEOMETRY_FEATURE_NAMES", "patch_geometry_features", "frame_patch_geometry", "FrameGeometry", "ray_planes",
           "RayPlanes", "coordinate_major"]

GEOMETRY_FEATURE_NAMES = ("slope_deg", "plane_msd_m2", "height_var_m2", "height_range_m")


# Per-patch moments are accumulated in one pass, about a reference point per patch (its first
# point in point order): d = p - ref, then n, sum(d), sum(d d^T) and the z extremes; the
# covariance is sum(d d^T) / n - mean(d) mean(d)^T. Shifting by a point of the patch keeps the
# sums as small as the patch itself, so the precision does not depend on the distance from the
# origin (the textbook one-pass formula on raw coordinates loses it). Row layout of ``acc``:
_REF, _S1, _S2, _ZMIN, _ZMAX, _ACC = 0, 3, 6, 12, 13, 14  # ref (3), sum d (3), d d^T (6: xx xy xz yy yz zz)


@jit
def _patch_moments(pts, idx, n_patches):
    """Per patch: point count and the accumulators above (``acc`` (n_patches, 14)), folded in
    point order by :func:`_row_moments` (the per-frame path's accumulation). Points with a
    negative index or a non-finite coordinate are skipped."""
    keys = np.empty(pts.shape[0], dtype=np.int64)
    for n in range(pts.shape[0]):
        ok = idx[n] >= 0 and np.isfinite(pts[n, 0]) and np.isfinite(pts[n, 1]) and np.isfinite(pts[n, 2])
        keys[n] = idx[n] if ok else -1
    counts = np.zeros(n_patches, dtype=np.int64)
    acc = np.zeros((n_patches, _ACC))
    _row_moments(pts[:, 0], pts[:, 1], pts[:, 2], keys, counts, acc)
    return counts, acc


@jit
def _covariances(counts, acc, cov):
    """(P, 3, 3) population covariances from the accumulators (diagonal clipped at 0: a
    variance is not negative, whatever the rounding)."""
    for p in range(counts.shape[0]):
        n = counts[p]
        if n == 0:
            continue
        mx = acc[p, _S1] / n
        my = acc[p, _S1 + 1] / n
        mz = acc[p, _S1 + 2] / n
        cov[p, 0, 0] = max(acc[p, _S2] / n - mx * mx, 0.0)
        cov[p, 0, 1] = acc[p, _S2 + 1] / n - mx * my
        cov[p, 0, 2] = acc[p, _S2 + 2] / n - mx * mz
        cov[p, 1, 1] = max(acc[p, _S2 + 3] / n - my * my, 0.0)
        cov[p, 1, 2] = acc[p, _S2 + 4] / n - my * mz
        cov[p, 2, 2] = max(acc[p, _S2 + 5] / n - mz * mz, 0.0)
        cov[p, 1, 0] = cov[p, 0, 1]
        cov[p, 2, 0] = cov[p, 0, 2]
        cov[p, 2, 1] = cov[p, 1, 2]


_LANES = 16  # cells decomposed side by side (LLVM vectorises loops of 16 iterations and more)


@jit
def _rotate_lanes(m, active, p, q):
    """One Jacobi rotation (p, q) on every lane of ``m`` (see _smallest_eigenpairs): the one
    that zeroes a[p, q], in Rutishauser's stable form; a lane inactive or with a[p, q] = 0
    keeps its values (selects, so that the lanes run side by side in vector registers)."""
    L = _LANES
    for l in range(L):
        apq = m[(3 * p + q) * L + l]
        do = active[l] & (apq != 0.0)
        theta = (m[(4 * q) * L + l] - m[(4 * p) * L + l]) / (2.0 * apq)
        t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
        t = -t if theta < 0.0 else t
        c = 1.0 / np.sqrt(t * t + 1.0)
        sn = t * c
        for k in range(3):  # A <- A J (columns p, q)
            akp = m[(3 * k + p) * L + l]
            akq = m[(3 * k + q) * L + l]
            m[(3 * k + p) * L + l] = c * akp - sn * akq if do else akp
            m[(3 * k + q) * L + l] = sn * akp + c * akq if do else akq
        for k in range(3):  # A <- J^T A (rows p, q)
            apk = m[(3 * p + k) * L + l]
            aqk = m[(3 * q + k) * L + l]
            m[(3 * p + k) * L + l] = c * apk - sn * aqk if do else apk
            m[(3 * q + k) * L + l] = sn * apk + c * aqk if do else aqk
        for k in range(3):  # V <- V J: the columns of V are the eigenvectors
            vkp = m[(9 + 3 * k + p) * L + l]
            vkq = m[(9 + 3 * k + q) * L + l]
            m[(9 + 3 * k + p) * L + l] = c * vkp - sn * vkq if do else vkp
            m[(9 + 3 * k + q) * L + l] = sn * vkp + c * vkq if do else vkq


@jit
def _smallest_eigenpairs(cov, ok, out_value, out_normal_z):
    """Smallest eigenvalue and |z| of its unit eigenvector for each 3x3 symmetric ``cov[p]``
    with ``ok[p]``, by cyclic Jacobi rotations (to full double precision: rotations stop when
    the off-diagonal part is below 1e-30 of the matrix, or after 50 sweeps).

    Cells go through ``_LANES`` at a time, side by side in vector registers, sweep by sweep
    (``m`` (18 L): the entries of A then V, row-major, each entry's lanes contiguous); a
    converged cell sits the rest out. Each cell's arithmetic is the same as alone."""
    L = _LANES
    m = np.empty(18 * L)
    scale = np.empty(L)
    active = np.zeros(L, dtype=np.bool_)
    cells = np.empty(L, dtype=np.int64)
    n_total = cov.shape[0]
    n = 0
    while n < n_total:
        n_lanes = 0
        while n_lanes < L and n < n_total:  # the next cells to decompose
            if ok[n]:
                cells[n_lanes] = n
                n_lanes += 1
            n += 1
        if n_lanes == 0:  # the cells left are all without ``ok`` (cells[0] may not be set yet)
            break
        for l in range(L):
            src = cells[l] if l < n_lanes else cells[0]  # spare lanes repeat a cell, unused
            for i in range(3):
                for j in range(3):
                    m[(3 * i + j) * L + l] = cov[src, i, j]
                    m[(9 + 3 * i + j) * L + l] = 1.0 if i == j else 0.0
            scale[l] = m[l] * m[l] + m[4 * L + l] * m[4 * L + l] + m[8 * L + l] * m[8 * L + l]
            active[l] = l < n_lanes
        for _ in range(50):
            n_active = 0
            for l in range(L):
                off = m[L + l] * m[L + l] + m[2 * L + l] * m[2 * L + l] + m[5 * L + l] * m[5 * L + l]
                go = active[l] & (not off <= 1e-30 * (scale[l] + off))
                active[l] = go
                n_active += 1 if go else 0
            if n_active == 0:
                break
            _rotate_lanes(m, active, 0, 1)
            _rotate_lanes(m, active, 0, 2)
            _rotate_lanes(m, active, 1, 2)
        for l in range(n_lanes):
            smallest = 0
            for i in range(1, 3):
                if m[(4 * i) * L + l] < m[(4 * smallest) * L + l]:
                    smallest = i
            out_value[cells[l]] = m[(4 * smallest) * L + l]
            v0 = m[(9 + smallest) * L + l]
            v1 = m[(12 + smallest) * L + l]
            v2 = m[(15 + smallest) * L + l]
            norm = np.sqrt(v0 ** 2 + v1 ** 2 + v2 ** 2)
            out_normal_z[cells[l]] = abs(v2) / norm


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
    if n_patches == 0:
        return np.full((0, 4), np.nan), np.zeros(0, dtype=np.int64)
    counts, acc = _patch_moments(pts, idx, int(n_patches))
    return _features_from_moments(counts, acc, min_points), counts


def _features_from_moments(counts, acc, min_points):
    """(P, 4) features from per-patch counts and accumulators; NaN rows under ``min_points``."""
    features = np.full((counts.shape[0], 4), np.nan)
    _moment_features(counts, acc, min_points, features)
    return features


@jit
def _moment_features(counts, acc, min_points, features):
    """``features`` rows of the patches with at least ``min_points`` points (others untouched)."""
    n_patches = counts.shape[0]
    cov = np.zeros((n_patches, 3, 3))
    _covariances(counts, acc, cov)
    ok = counts >= min_points
    smallest = np.empty(n_patches)
    normal_z = np.empty(n_patches)
    _smallest_eigenpairs(cov, ok, smallest, normal_z)
    for p in range(n_patches):
        if ok[p]:
            features[p, 0] = np.degrees(np.arccos(min(max(normal_z[p], 0.0), 1.0)))
            features[p, 1] = max(smallest[p], 0.0)
            features[p, 2] = cov[p, 2, 2]
            features[p, 3] = acc[p, _ZMAX] - acc[p, _ZMIN]


# ---- the per-frame path: depth -> outlier rule -> world points -> ground cells -> features ----


@jit
def _ray_row(r, i, buf):
    """Row ``i`` of a ray plane held whole (H, W): a view; held as one row (1, W), one column
    (H, 1) or one value (1, 1): that row, in ``buf`` (W,) if it has to be filled."""
    if r.shape[1] == 1:
        v = r[i if r.shape[0] > 1 else 0, 0]
        for c in range(buf.shape[0]):
            buf[c] = v
        return buf
    return r[i if r.shape[0] > 1 else 0]


# The loops below each write one array and read at most four: LLVM vectorises a loop only when
# it can check at run time that the arrays it writes do not overlap the others, and gives up
# beyond a few pairs (one more array made loops here 2-3x slower).


_LOW63 = 2**63 - 1  # a double's bits as int64, xor this if negative, are in the order of its value


@jit
def _cell_row(bx, by, w, k, ox, oy, inv, i0, j0, span_j):
    """``k`` = the cell key ``(i - i0) * span_j + (j - j0)`` of each point of a row with ``w``
    not NaN (-1 for the others), ``(i, j) = floor((x - ox, y - oy) * inv)`` from its world x,
    y and ``inv`` = 1 / cell_m; returns how many need the division instead.

    The product by ``1 / cell_m`` and the quotient by ``cell_m`` differ by less than 4e-16 of
    their size, so they floor alike unless an integer is that close (or the numbers are
    subnormal): such a point needs the division (the caller does the row again)."""
    near = 0
    for c in range(bx.shape[0]):
        fin = w[c] == w[c]  # finite world coordinates (T is finite)
        ax = bx[c] - ox
        ay = by[c] - oy
        qx = ax * inv
        qy = ay * inv
        unsure = ((np.abs(qx - np.rint(qx)) < 1e-15 * np.abs(qx)) | (np.abs(qy - np.rint(qy)) < 1e-15 * np.abs(qy))
                  | ((ax != 0.0) & (np.abs(ax) < 1e-290)) | ((ay != 0.0) & (np.abs(ay) < 1e-290)))
        near += 1 if (fin & unsure) else 0
        fx = np.floor(qx) if fin else 0.0
        fy = np.floor(qy) if fin else 0.0
        key = (np.int64(fx) - i0) * span_j + (np.int64(fy) - j0)
        k[c] = key if fin else -1
    return near


@jit
def _frame_ranges(depth, rx, ry, rz, T, jump_m, n_rows, work, pts, write_points, box):
    """First pass, from the last image row up: the range image ``work`` (NaN = no range), the
    world points of every pixel (into ``pts`` (3, H, W) if ``write_points``, else only row by
    row), the bottom-up outlier sweep, and the extreme world x and y of the points with range
    (``box`` (4,) int64: x min, x max, y min, y max as ordered bits, see ``_LOW63``; integer
    extremes vectorise, floating-point ones would not without fastmath). Returns the number of
    points with range."""
    height, width = depth.shape
    state = np.empty((n_rows + 1, width))
    px, py, pz = pts[0], pts[1], pts[2]
    row_x = np.empty(width)
    row_y = np.empty(width)
    x_lo = y_lo = _LOW63
    x_hi = y_hi = -_LOW63
    n_range = 0
    buf_x = np.empty(width, dtype=rx.dtype)
    buf_y = np.empty(width, dtype=ry.dtype)
    buf_z = np.empty(width, dtype=rz.dtype)
    for i in range(height - 1, -1, -1):
        ray_x = _ray_row(rx, i, buf_x)
        ray_y = _ray_row(ry, i, buf_y)
        ray_z = _ray_row(rz, i, buf_z)
        dr = depth[i]
        n_range += _range_row(dr, ray_x, ray_y, ray_z, work[i])
        if write_points:
            bx, by = px[i], py[i]
        else:
            bx, by = row_x, row_y
        _world_row(dr, ray_x, ray_y, ray_z, T, 0, bx)
        _world_row(dr, ray_x, ray_y, ray_z, T, 1, by)
        if write_points:
            _world_row(dr, ray_x, ray_y, ray_z, T, 2, pz[i])
        w = work[i]
        xb = bx.view(np.int64)
        yb = by.view(np.int64)
        for c in range(width):
            o = xb[c] if xb[c] >= 0 else xb[c] ^ _LOW63
            x_lo = min(x_lo, o if w[c] == w[c] else _LOW63)
            x_hi = max(x_hi, o if w[c] == w[c] else -_LOW63)
        for c in range(width):
            o = yb[c] if yb[c] >= 0 else yb[c] ^ _LOW63
            y_lo = min(y_lo, o if w[c] == w[c] else _LOW63)
            y_hi = max(y_hi, o if w[c] == w[c] else -_LOW63)
        _sweep_up_row(work, i, jump_m, n_rows, state)
    box[0], box[1], box[2], box[3] = x_lo, x_hi, y_lo, y_hi
    return n_range


@jit
def _frame_cells(depth, rx, ry, rz, T, work, pts, have_points, jump_m, n_rows, cell_m, ox, oy, i0, j0, span_j, keys,
                 counts, acc):
    """Second pass, from the first row down: the top-down sweep; NaN in ``pts`` (3, H, W)
    where a point has no range or is rejected (``have_points``: the first pass wrote them;
    else they are computed again, row by row: reading the rays again costs less than writing
    and reading the points); each accepted point's cell key
    ``(i - i0) * span_j + (j - j0)`` into ``keys`` (-1 for no point; see :func:`_cell_row`);
    the per-cell moment accumulators (:func:`_row_moments`, in point order, as
    :func:`patch_geometry_features`)."""
    height, width = work.shape
    state = np.empty((n_rows + 1, width))
    row_x = np.empty(width)
    row_y = np.empty(width)
    row_z = np.empty(width)
    buf_x = np.empty(width, dtype=rx.dtype)
    buf_y = np.empty(width, dtype=ry.dtype)
    buf_z = np.empty(width, dtype=rz.dtype)
    inv = 1.0 / cell_m
    for i in range(height):
        _sweep_down_row(work, i, jump_m, n_rows, state)
        w, kr = work[i], keys[i]
        if have_points:
            bx, by, bz = pts[0, i], pts[1, i], pts[2, i]
        else:
            bx, by, bz = row_x, row_y, row_z
            ray_x = _ray_row(rx, i, buf_x)
            ray_y = _ray_row(ry, i, buf_y)
            ray_z = _ray_row(rz, i, buf_z)
            _world_row(depth[i], ray_x, ray_y, ray_z, T, 0, bx)
            _world_row(depth[i], ray_x, ray_y, ray_z, T, 1, by)
            _world_row(depth[i], ray_x, ray_y, ray_z, T, 2, bz)
        if _cell_row(bx, by, w, kr, ox, oy, inv, i0, j0, span_j):  # the row again with the division
            for c in range(width):
                if w[c] == w[c]:
                    kr[c] = ((np.int64(np.floor((bx[c] - ox) / cell_m)) - i0) * span_j
                             + (np.int64(np.floor((by[c] - oy) / cell_m)) - j0))
        if have_points:
            _drop_row(w, bx, by, bz)
        _row_moments(bx, by, bz, kr, counts, acc)


@jit
def _row_moments(bx, by, bz, key_row, counts, acc):
    """Fold points, in order, into the per-cell accumulators (``acc`` layout above; a cell's
    first point is its reference): ``key_row`` (N,) each point's cell key, -1 for none (the
    first other negative key ends the fold); runs of one cell are summed in registers and
    written back once. Both :func:`patch_geometry_features` and the per-frame path use it."""
    width = key_row.shape[0]
    cur = -1
    n = 0
    x0 = y0 = z0 = 0.0
    s1x = s1y = s1z = 0.0
    sxx = sxy = sxz = syy = syz = szz = 0.0
    zmn = zmx = 0.0
    for c in range(width + 1):
        k = key_row[c] if c < width else -2
        if k == -1:
            continue
        if k != cur:
            if cur >= 0:
                counts[cur] = n
                acc[cur, _S1] = s1x
                acc[cur, _S1 + 1] = s1y
                acc[cur, _S1 + 2] = s1z
                acc[cur, _S2] = sxx
                acc[cur, _S2 + 1] = sxy
                acc[cur, _S2 + 2] = sxz
                acc[cur, _S2 + 3] = syy
                acc[cur, _S2 + 4] = syz
                acc[cur, _S2 + 5] = szz
                acc[cur, _ZMIN] = zmn
                acc[cur, _ZMAX] = zmx
            if k < 0:
                break
            cur = k
            n = counts[k]
            if n == 0:
                acc[k, _REF] = bx[c]
                acc[k, _REF + 1] = by[c]
                acc[k, _REF + 2] = bz[c]
                acc[k, _ZMIN] = bz[c]
                acc[k, _ZMAX] = bz[c]
            x0 = acc[k, _REF]
            y0 = acc[k, _REF + 1]
            z0 = acc[k, _REF + 2]
            s1x = acc[k, _S1]
            s1y = acc[k, _S1 + 1]
            s1z = acc[k, _S1 + 2]
            sxx = acc[k, _S2]
            sxy = acc[k, _S2 + 1]
            sxz = acc[k, _S2 + 2]
            syy = acc[k, _S2 + 3]
            syz = acc[k, _S2 + 4]
            szz = acc[k, _S2 + 5]
            zmn = acc[k, _ZMIN]
            zmx = acc[k, _ZMAX]
        z = bz[c]
        n += 1
        dx = bx[c] - x0
        dy = by[c] - y0
        dz = z - z0
        s1x += dx
        s1y += dy
        s1z += dz
        sxx += dx * dx
        sxy += dx * dy
        sxz += dx * dz
        syy += dy * dy
        syz += dy * dz
        szz += dz * dz
        zmn = min(zmn, z)
        zmx = max(zmx, z)


@jit
def _cells_hit(keys, counts, acc, i0, j0, span_j):
    """The cells hit, numbered in key order = (i, j) order: ``keys`` (N,) turned in place into
    patch indices (-1 stays -1); returns the cells (P, 2), their counts and accumulators."""
    label_of_key = np.empty(counts.shape[0] + 1, dtype=np.int64)  # slot 0 for key -1
    label_of_key[0] = -1
    n_cells = 0
    for k in range(counts.shape[0]):
        label_of_key[k + 1] = n_cells if counts[k] > 0 else -1
        n_cells += 1 if counts[k] > 0 else 0
    cells = np.empty((n_cells, 2), dtype=np.int64)
    cell_counts = np.empty(n_cells, dtype=np.int64)
    cell_acc = np.empty((n_cells, acc.shape[1]))
    for k in range(counts.shape[0]):
        p = label_of_key[k + 1]
        if p >= 0:
            cells[p, 0] = k // span_j + i0
            cells[p, 1] = k % span_j + j0
            cell_counts[p] = counts[k]
            for a in range(acc.shape[1]):
                cell_acc[p, a] = acc[k, a]
    for n in range(keys.shape[0]):
        keys[n] = label_of_key[keys[n] + 1]
    return cells, cell_counts, cell_acc


def coordinate_major(array):
    """(..., 3) ``array`` as a view of a C-contiguous (3, ...) array (``array`` itself if it is
    one already): each coordinate contiguous, which the per-frame path reads several times
    faster than interleaved coordinates. Convert a camera's rays once, not every frame."""
    a = np.asarray(array)
    base = np.moveaxis(a, -1, 0)
    if base.flags.c_contiguous:
        return a
    return np.moveaxis(np.ascontiguousarray(base), 0, -1)


class RayPlanes(NamedTuple):
    """Each pixel's ray for unit z-depth as three planes (x, y, z), each (H, W), or (1, W) for
    the same row everywhere, (H, 1) for the same column everywhere, (1, 1) for one value; see
    :func:`ray_planes`."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def ray_planes(rays_camera) -> RayPlanes:
    """(H, W, 3) rays as the (H, W) planes :func:`frame_patch_geometry` reads; compute once per
    camera.

    Rays of a pinhole camera (``CameraModel.rays_camera``: x the same down every column, y the
    same along every row, z = 1, checked exactly) become one row of x, one column of y and a
    1, so that a frame reads hardly more than its depth image (the rays were 7.4 of the 8.6 MB
    a 640 x 480 frame read, twice); any other rays become contiguous copies of their three
    coordinates.
    """
    rays = _float_array(rays_camera)
    if rays.ndim != 3 or rays.shape[2] != 3:
        raise ValueError(f"rays_camera must be (H, W, 3); got shape {rays.shape}")
    height, width = rays.shape[:2]
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    if (x == x[:1]).all() and (y == y[:, :1]).all() and (z == 1.0).all():
        return RayPlanes(x[:1].copy(), y[:, :1].copy(), np.ones((1, 1), dtype=rays.dtype))
    return RayPlanes(np.ascontiguousarray(x), np.ascontiguousarray(y), np.ascontiguousarray(z))


class FrameGeometry(NamedTuple):
    """One frame's ground cells and their geometry (see :func:`frame_patch_geometry`)."""

    points_m: np.ndarray | None  # (H, W, 3) float64 accepted world points, NaN elsewhere
    patch_index: np.ndarray  # (H, W) int64 index into ``cells``, -1 for no accepted point
    cells: np.ndarray  # (P, 2) int64 ground cells (i, j) hit, sorted
    features: np.ndarray  # (P, 4) float64 [slope_deg, plane_msd_m2, height_var_m2, height_range_m]
    counts: np.ndarray  # (P,) int64 points per cell


def frame_patch_geometry(depth_m, rays_camera, T_world_camera=None, cell_m: float = 0.2, origin_xy_m=(0.0, 0.0),
                         jump_m: float = 0.5, n_rows: int = 5, min_points: int = 3,
                         return_points: bool = True) -> FrameGeometry:
    """A z-depth frame's ground cells and their geometric features, in two compiled passes.

    The same result as the three steps it replaces::

        points = accepted_points(depth_m, rays_camera, T_world_camera, jump_m, n_rows)
        patch_index, cells = cell_patch_index(points, cell_m, origin_xy_m)
        features, counts = patch_geometry_features(points.reshape(-1, 3), patch_index.ravel(), len(cells), min_points)

    (bit-identical), with two passes over the image instead of a dozen: from the last row up,
    the range image, the world points, their cells and the bottom-up sweep; from the first row
    down, the top-down sweep, the rejected points dropped and the per-cell moments, row by row
    while the row is in cache. Frames whose cells are too spread for a dense table (or with a
    non-finite transform) go through the three steps themselves.

    ``rays_camera``: (H, W, 3) rays in any layout, or, read fastest, their :func:`ray_planes`
    (computed once per camera: for a pinhole camera a row, a column and a 1 instead of 7 MB
    read twice per frame; measured in the Speed section of docs/visual.md). (H, W, 3) rays are
    copied plane by plane unless :func:`coordinate_major`. ``points_m`` is a
    view of a (3, H, W) array (each coordinate contiguous; ``np.ascontiguousarray`` makes the
    (H, W, 3) layout), or None without ``return_points``.
    """
    depth = np.asarray(depth_m)
    if isinstance(rays_camera, RayPlanes):
        planes = RayPlanes(*(np.ascontiguousarray(_float_array(p)) for p in rays_camera))
        if depth.ndim != 2 or any(p.ndim != 2 or p.shape[0] not in (1, depth.shape[0]) or p.shape[1] not in (1, depth.shape[1])
                                  for p in planes):
            raise ValueError(f"rays_camera planes must be (H, W), (1, W), (H, 1) or (1, 1) for depth_m {depth.shape}; "
                             f"got {[p.shape for p in planes]}")
        rays = None  # the (H, W, 3) rays only if the three steps need them
    else:
        rays = np.asarray(rays_camera)
        if depth.ndim != 2 or rays.shape != depth.shape + (3,):
            raise ValueError(f"rays_camera must be (H, W, 3) matching depth_m {depth.shape}; got {rays.shape}")
        rays = _float_array(rays)
        # each plane contiguous: views of coordinate-major rays, else copies (use ray_planes once
        # per camera instead)
        planes = RayPlanes(*(np.ascontiguousarray(rays[..., k]) for k in range(3)))
    if depth.size == 0:
        raise ValueError("depth_m must be a non-empty (H, W) array")
    n_rows = _check_rule(jump_m, n_rows)
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0; got {cell_m}")
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 (a plane needs three points); got {min_points}")
    T = _world_transform(T_world_camera)
    depth = np.ascontiguousarray(_float_array(depth))
    height, width = depth.shape
    n_rows = min(n_rows, height)  # a window taller than the image holds the same rows (and state stays small)
    ox, oy = (float(v) for v in origin_xy_m)
    cell_m = float(cell_m)

    if not (np.isfinite(T).all() and np.abs(T).max() < 1e100):  # a point with range may map to inf or NaN
        return _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, (ox, oy), jump_m, n_rows, min_points,
                                           return_points)

    work = np.empty((height, width))
    pts = np.empty((3, height, width)) if return_points else np.empty((3, 1, 1))  # unused without
    box = np.empty(4, dtype=np.int64)
    rx, ry, rz = planes
    n_range = _frame_ranges(depth, rx, ry, rz, T, float(jump_m), n_rows, work, pts, bool(return_points), box)
    span_i = span_j = 0
    if n_range:
        # back from ordered bits to the extreme world x / y of the points with range; floor((x - ox)
        # / cell_m) grows with x, so these bound the cells of the accepted points
        x_lo, x_hi, y_lo, y_hi = (np.int64(v if v >= 0 else v ^ _LOW63).view(np.float64) for v in box)
        i0, i1 = np.floor((x_lo - ox) / cell_m), np.floor((x_hi - ox) / cell_m)
        j0, j1 = np.floor((y_lo - oy) / cell_m), np.floor((y_hi - oy) / cell_m)
        if np.isfinite([i0, i1, j0, j1]).all() and max(abs(i0), abs(i1), abs(j0), abs(j1)) < 2.0**52:
            i0, i1, j0, j1 = int(i0), int(i1), int(j0), int(j1)
            span_i, span_j = i1 - i0 + 1, j1 - j0 + 1
    if not span_i or span_i * span_j > n_range + 4096:
        # no point, or too sparse for a dense table of accumulators (112 bytes a cell;
        # cell_patch_index numbers cells through a dense table up to four times sparser, then
        # sorts): the three steps
        return _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, (ox, oy), jump_m, n_rows, min_points,
                                           return_points)
    span = span_i * span_j
    keys = np.empty((height, width), dtype=np.int64)
    counts = np.zeros(span, dtype=np.int64)
    acc = np.zeros((span, _ACC))
    _frame_cells(depth, rx, ry, rz, T, work, pts, bool(return_points), float(jump_m), n_rows, cell_m, ox, oy, i0, j0, span_j,
                 keys, counts, acc)
    cells, counts, acc = _cells_hit(keys.reshape(-1), counts, acc, int(i0), int(j0), span_j)
    features = _features_from_moments(counts, acc, min_points)
    points = pts.transpose(1, 2, 0) if return_points else None
    return FrameGeometry(points, keys, cells, features, counts)


def _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, origin_xy_m, jump_m, n_rows, min_points, return_points):
    """The three public steps one after the other (frames whose cells need the sparse numbering)."""
    if rays is None:
        rays = np.stack([np.broadcast_to(p, depth.shape) for p in planes], axis=-1)
    points = accepted_points(depth, rays, T, jump_m, n_rows)
    patch_index, cells = cell_patch_index(points, cell_m, origin_xy_m)
    features, counts = patch_geometry_features(points.reshape(-1, 3), patch_index.ravel(), len(cells), min_points)
    return FrameGeometry(points if return_points else None, patch_index, cells, features, counts)
