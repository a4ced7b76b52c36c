"""The compiled loops (numba) of the range outlier rule and of the geometric patch features.

:mod:`classifiers.range_outliers` and :mod:`classifiers.geometry` are the Python side (checks,
allocation, the public functions); every loop they compile lives here, in one file, because
the per-frame path of :func:`classifiers.geometry.frame_patch_geometry` runs the outlier rule's
row steps inside its own passes, and numba's cache (``cache=True``, one cache per source file,
invalidated when that file changes) does not notice an edit to a kernel defined in another file
that a cached kernel calls: with both in one file, an edit here recompiles all of them.

Entry points (called from those two modules): :func:`reject_in_place`,
:func:`range_and_world_points`, :func:`drop_rejected` (the outlier rule and
:func:`classifiers.range_outliers.accepted_points`); :func:`patch_moments`,
:func:`moment_features` (per-patch moments -> features); :func:`frame_ranges`,
:func:`frame_cells`, :func:`cells_hit` (the two passes of the per-frame path). ``N_ACC`` is the
width of a moment accumulator row, ``LOW63`` the mask that orders a double's bits as int64.
Everything else is a step of those.
"""

from __future__ import annotations

import numpy as np

from classifiers.jit import jit

__all__ = ["reject_in_place", "range_and_world_points", "drop_rejected", "patch_moments", "moment_features",
           "frame_ranges", "frame_cells", "cells_hit", "N_ACC", "LOW63"]


# ---- the outlier rule (classifiers.range_outliers) ----

# Each sweep needs, for every row, the extreme of the accepted points in the n_rows rows just
# swept. Rows are taken in blocks of n_rows in sweep order (van Herk / Gil-Werman): the window
# of a row is the end of the previous block (a suffix extreme, computed once when that block is
# complete) plus the start of the current one (a running extreme), so about three comparisons
# per point instead of n_rows. Extremes are exact, so the bounds are the same as by rescanning.
# ``state`` (n_rows + 1, W): row 0 the running extreme, rows 1.. the previous block's suffixes.


@jit
def _sweep_row(work, i, s, step, jump_m, n_rows, state, up):
    """Judge row ``i`` of ``work`` (H, W), the ``s``-th row of its sweep (the rows swept before
    it are final; ``step`` = -1 bottom-up, +1 top-down), then fold it into ``state``. ``up``:
    reject points more than ``jump_m`` closer than the closest accepted point in the window
    (else farther than the farthest). NaN (rejected, no range) never wins a comparison."""
    width = work.shape[1]
    run = state[0]
    m = s % n_rows
    row = work[i]
    if s > 0:
        if m == 0:  # the previous block (the last n_rows rows swept) is complete: its suffixes
            suf = state[1:]
            prev = work[i - step]
            for c in range(width):
                suf[n_rows - 1, c] = prev[c] if prev[c] == prev[c] else (np.inf if up else -np.inf)
            for j in range(n_rows - 2, -1, -1):
                r = work[i - (n_rows - j) * step]
                nxt = suf[j + 1]
                cur = suf[j]
                if up:
                    for c in range(width):
                        cur[c] = r[c] if r[c] < nxt[c] else nxt[c]
                else:
                    for c in range(width):
                        cur[c] = r[c] if r[c] > nxt[c] else nxt[c]
            bound = suf[0]  # the window is that whole block
        elif s < n_rows:
            bound = run  # the window is every row swept so far, all in the running extreme
        else:
            bound = state[m + 1]  # with the running extreme below
        if up:
            if m == 0 or s < n_rows:
                for c in range(width):
                    # inf: no accepted point in the window, kept (as numpy's fmin of all-NaN gives)
                    if bound[c] < np.inf and row[c] < bound[c] - jump_m:
                        row[c] = np.nan
            else:
                for c in range(width):
                    b = bound[c] if bound[c] < run[c] else run[c]
                    if b < np.inf and row[c] < b - jump_m:
                        row[c] = np.nan
        else:
            if m == 0 or s < n_rows:
                for c in range(width):
                    if bound[c] > -np.inf and row[c] > bound[c] + jump_m:
                        row[c] = np.nan
            else:
                for c in range(width):
                    b = bound[c] if bound[c] > run[c] else run[c]
                    if b > -np.inf and row[c] > b + jump_m:
                        row[c] = np.nan
    if m == 0:  # a block starts
        for c in range(width):
            run[c] = row[c] if row[c] == row[c] else (np.inf if up else -np.inf)
    elif up:
        for c in range(width):
            run[c] = row[c] if row[c] < run[c] else run[c]
    else:
        for c in range(width):
            run[c] = row[c] if row[c] > run[c] else run[c]


@jit
def _sweep_up_row(work, i, jump_m, n_rows, state):
    """The bottom-up step for row ``i`` (every row from the last one up, in turn): points much
    closer than the closest accepted point in the ``n_rows`` rows below become NaN."""
    _sweep_row(work, i, work.shape[0] - 1 - i, -1, jump_m, n_rows, state, True)


@jit
def _sweep_down_row(work, i, jump_m, n_rows, state):
    """The top-down step for row ``i`` (every row from the first one down, in turn): points
    much farther than the farthest accepted point in the ``n_rows`` rows above become NaN."""
    _sweep_row(work, i, i, 1, jump_m, n_rows, state, False)


@jit
def reject_in_place(work, jump_m, n_rows):
    """Both sweeps on ``work`` (H, W), NaN = no range; rejected points become NaN.

    Column-parallel: the innermost loops run along a row, so every column advances together
    (vectorised), while rows stay sequential as the rule requires.
    """
    height, width = work.shape
    n_rows = min(n_rows, height)  # a window taller than the image holds the same rows (and state stays small)
    state = np.empty((n_rows + 1, width))
    for i in range(height - 1, -1, -1):  # bottom-up: much closer than the closest accepted below
        _sweep_up_row(work, i, jump_m, n_rows, state)
    for i in range(height):  # top-down: much farther than the farthest accepted above
        _sweep_down_row(work, i, jump_m, n_rows, state)


# Row steps of the path depth -> range -> rule -> points, for the per-frame passes below, which
# must give the points of accepted_points bit for bit: each loop writes one array and reads at
# most four, so that LLVM vectorises it. accepted_points reads interleaved (H, W, 3) rays and
# keeps the range and the world points in one loop of its own (range_and_world_points, the same
# expressions): through _range_row and _world_row it took 8-15 % longer; its rejected points go
# through _drop_row.


@jit
def _range_row(d, x, y, z, out):
    """``out`` (W,) = the range ``|ray * depth|`` of a row's points from its depths ``d`` and
    rays ``x``, ``y``, ``z``, NaN where it is not finite and positive; returns how many have
    range."""
    for c in range(d.shape[0]):
        px = x[c] * d[c]
        py = y[c] * d[c]
        pz = z[c] * d[c]
        out[c] = np.sqrt(px * px + py * py + pz * pz)
    n_range = 0
    for c in range(d.shape[0]):
        r = out[c]
        ok = (r > 0.0) & (r < np.inf)
        out[c] = r if ok else np.nan
        n_range += 1 if ok else 0
    return n_range


@jit
def _world_row(d, x, y, z, T, a, out):
    """``out`` (W,) = world coordinate ``a`` of a row's points, ``R (ray * depth) + t``."""
    ta0, ta1, ta2, ta3 = T[a, 0], T[a, 1], T[a, 2], T[a, 3]
    for c in range(d.shape[0]):
        out[c] = ta0 * (x[c] * d[c]) + ta1 * (y[c] * d[c]) + ta2 * (z[c] * d[c]) + ta3


@jit
def _drop_row(w, x, y, z):
    """A row's points ``x``, ``y``, ``z`` = NaN wherever its range ``w`` is NaN (no range, or
    rejected by the rule)."""
    for c in range(w.shape[0]):
        if w[c] != w[c]:  # rare, so a branch costs less than selects
            x[c] = np.nan
            y[c] = np.nan
            z[c] = np.nan


@jit
def range_and_world_points(depth, rays, T, work, out):
    """One pass: ``work`` = the range ``|ray * depth|`` where it is finite and positive (NaN
    elsewhere) and ``out`` (H, W, 3) = ``R (ray * depth) + t`` (the expressions of
    :func:`_range_row` and :func:`_world_row`, fused for interleaved rays)."""
    height, width = depth.shape
    for i in range(height):
        for c in range(width):
            d = depth[i, c]
            x = rays[i, c, 0] * d
            y = rays[i, c, 1] * d
            z = rays[i, c, 2] * d
            r = np.sqrt(x * x + y * y + z * z)
            work[i, c] = r if (np.isfinite(r) and r > 0.0) else np.nan
            for a in range(3):
                out[i, c, a] = T[a, 0] * x + T[a, 1] * y + T[a, 2] * z + T[a, 3]


@jit
def drop_rejected(work, out):
    """``out`` (H, W, 3) = NaN wherever ``work`` is NaN (no range, or rejected by the rule)."""
    for i in range(work.shape[0]):
        _drop_row(work[i], out[i, :, 0], out[i, :, 1], out[i, :, 2])


# ---- per-patch moments and features (classifiers.geometry) ----


# Per-patch moments are accumulated in one pass, about a reference point per patch (its first
# point in point order): d = p - ref, then n, sum(d), sum(d d^T) and the z extremes; the
# covariance is sum(d d^T) / n - mean(d) mean(d)^T. Shifting by a point of the patch keeps the
# sums as small as the patch itself, so the precision does not depend on the distance from the
# origin (the textbook one-pass formula on raw coordinates loses it). Row layout of ``acc``:
_REF, _S1, _S2, _ZMIN, _ZMAX, N_ACC = 0, 3, 6, 12, 13, 14  # ref (3), sum d (3), d d^T (6: xx xy xz yy yz zz)


@jit
def patch_moments(pts, idx, n_patches):
    """Per patch: point count and the accumulators above (``acc`` (n_patches, 14)), folded in
    point order by :func:`_row_moments` (the per-frame path's accumulation). Points with a
    negative index or a non-finite coordinate are skipped."""
    keys = np.empty(pts.shape[0], dtype=np.int64)
    for n in range(pts.shape[0]):
        ok = idx[n] >= 0 and np.isfinite(pts[n, 0]) and np.isfinite(pts[n, 1]) and np.isfinite(pts[n, 2])
        keys[n] = idx[n] if ok else -1
    counts = np.zeros(n_patches, dtype=np.int64)
    acc = np.zeros((n_patches, N_ACC))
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


@jit
def moment_features(counts, acc, min_points, features):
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


LOW63 = 2**63 - 1  # a double's bits as int64, xor this if negative, are in the order of its value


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
def frame_ranges(depth, rx, ry, rz, T, jump_m, n_rows, work, pts, write_points, box):
    """First pass, from the last image row up: the range image ``work`` (NaN = no range), the
    world points of every pixel (into ``pts`` (3, H, W) if ``write_points``, else only row by
    row), the bottom-up outlier sweep, and the extreme world x and y of the points with range
    (``box`` (4,) int64: x min, x max, y min, y max as ordered bits, see ``LOW63``; integer
    extremes vectorise, floating-point ones would not without fastmath). Returns the number of
    points with range."""
    height, width = depth.shape
    state = np.empty((n_rows + 1, width))
    px, py, pz = pts[0], pts[1], pts[2]
    row_x = np.empty(width)
    row_y = np.empty(width)
    x_lo = y_lo = LOW63
    x_hi = y_hi = -LOW63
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
            o = xb[c] if xb[c] >= 0 else xb[c] ^ LOW63
            x_lo = min(x_lo, o if w[c] == w[c] else LOW63)
            x_hi = max(x_hi, o if w[c] == w[c] else -LOW63)
        for c in range(width):
            o = yb[c] if yb[c] >= 0 else yb[c] ^ LOW63
            y_lo = min(y_lo, o if w[c] == w[c] else LOW63)
            y_hi = max(y_hi, o if w[c] == w[c] else -LOW63)
        _sweep_up_row(work, i, jump_m, n_rows, state)
    box[0], box[1], box[2], box[3] = x_lo, x_hi, y_lo, y_hi
    return n_range


@jit
def frame_cells(depth, rx, ry, rz, T, work, pts, have_points, jump_m, n_rows, cell_m, ox, oy, i0, j0, span_j, keys,
                 counts, acc):
    """Second pass, from the first row down: the top-down sweep; NaN in ``pts`` (3, H, W)
    where a point has no range or is rejected (``have_points``: the first pass wrote them;
    else they are computed again, row by row: reading the rays again costs less than writing
    and reading the points); each accepted point's cell key
    ``(i - i0) * span_j + (j - j0)`` into ``keys`` (-1 for no point; see :func:`_cell_row`);
    the per-cell moment accumulators (:func:`_row_moments`, in point order, as
    :func:`classifiers.geometry.patch_geometry_features`)."""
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
    written back once. Both :func:`classifiers.geometry.patch_geometry_features` and the per-frame path use it."""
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
def cells_hit(keys, counts, acc, i0, j0, span_j):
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
