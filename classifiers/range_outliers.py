"""The loose 2.5-D range outlier rule of the reference paper (section II.C).

Stereo range is noisy; before geometric features are computed, obviously wrong points are
removed with two sweeps over the range image, each vectorised over the image columns:

1. bottom-up (from the last image row to the first): a point at row ``i`` is rejected if its
   range is more than ``jump_m`` (0.5 m) *smaller* than the smallest range among the points
   still accepted in the ``n_rows`` (5) rows below it **in the same column**, i.e. rows
   ``i+1 .. i+n_rows`` (fewer at the bottom edge);
2. top-down (from the first row to the last), on what survived step 1: a point is rejected if
   its range is more than ``jump_m`` *larger* than the largest range among the points still
   accepted in rows ``i-n_rows .. i-1`` of the same column.

Rows are image rows (row 0 at the top, the far ground usually higher in the image). Because
the sweeps are sequential, a rejected point no longer vouches for the points above (or below)
it. A point with no accepted neighbour in its window is kept. "Range" is whatever distance
image is passed (the pipeline passes the Euclidean distance from the camera centre).
"""

from __future__ import annotations

import numpy as np

from classifiers.jit import jit

__all__ = ["range_outlier_mask", "reject_range_outliers", "accepted_points"]


# Each sweep needs, for every row, the extreme of the accepted points in the n_rows rows just
# swept. Rows are taken in blocks of n_rows in sweep order (van Herk / Gil-Werman): the window
# of a row is the end of the previous block (a suffix extreme, computed once when that block is
# complete) plus the start of the current one (a running extreme), so about three comparisons
# per point instead of n_rows. Extremes are exact, so the bounds are the same as by rescanning.
# ``state`` (n_rows + 1, W): row 0 the running extreme, rows 1.. the previous block's suffixes.
# classifiers.geometry's compiled per-frame passes call these steps; numba's cache does not see
# changes in functions called from another file, so after editing them touch geometry.py (its
# tests compare the two paths and fail on a stale cache).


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
def _reject_in_place(work, jump_m, n_rows):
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


def _check_rule(jump_m, n_rows) -> int:
    if not jump_m > 0:
        raise ValueError(f"jump_m must be > 0; got {jump_m}")
    if int(n_rows) != n_rows or n_rows < 1:
        raise ValueError(f"n_rows must be an integer >= 1; got {n_rows}")
    return int(n_rows)


def _float_array(a) -> np.ndarray:
    """``a`` as an array of float32 or float64 (itself if it is one, else a float64 copy): the
    dtypes the compiled passes are specialised for."""
    a = np.asarray(a)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)


def _world_transform(T_world_camera) -> np.ndarray:
    """``T_world_camera`` as a C-contiguous float64 4x4 (the identity for None)."""
    T = np.eye(4) if T_world_camera is None else np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_camera must be a 4x4 transform; got shape {T.shape}")
    return np.ascontiguousarray(T)


def range_outlier_mask(range_m: np.ndarray, jump_m: float = 0.5, n_rows: int = 5) -> np.ndarray:
    """(H, W) bool: True where a point has range and survives both sweeps.

    ``range_m`` is (H, W) float; NaN, inf or <= 0 means no range (never accepted).
    """
    r = np.asarray(range_m, dtype=np.float64)
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"range_m must be a non-empty (H, W) array; got shape {r.shape}")
    n_rows = _check_rule(jump_m, n_rows)
    work = np.where(np.isfinite(r) & (r > 0), r, np.nan)
    _reject_in_place(work, float(jump_m), n_rows)
    return ~np.isnan(work)


def reject_range_outliers(range_m: np.ndarray, jump_m: float = 0.5, n_rows: int = 5) -> np.ndarray:
    """A copy of ``range_m`` (float32) with rejected points and missing range set to NaN."""
    keep = range_outlier_mask(range_m, jump_m, n_rows)
    out = np.asarray(range_m, dtype=np.float32).copy()
    out[~keep] = np.nan
    return out


# Row steps of the path depth -> range -> rule -> points, for the per-frame passes of
# classifiers.geometry, which must give the points of accepted_points bit for bit: each loop
# writes one array and reads at most four, so that LLVM vectorises it (the cache caveat above
# applies). accepted_points reads interleaved (H, W, 3) rays and keeps the range and the world
# points in one loop of its own (_range_and_world_points, the same expressions): through
# _range_row and _world_row it took 8-15 % longer; its rejected points go through _drop_row.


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
def _range_and_world_points(depth, rays, T, work, out):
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
def _drop_rejected(work, out):
    """``out`` (H, W, 3) = NaN wherever ``work`` is NaN (no range, or rejected by the rule)."""
    for i in range(work.shape[0]):
        _drop_row(work[i], out[i, :, 0], out[i, :, 1], out[i, :, 2])


def accepted_points(depth_m: np.ndarray, rays_camera: np.ndarray, T_world_camera=None, jump_m: float = 0.5,
                    n_rows: int = 5) -> np.ndarray:
    """(H, W, 3) float64 points of a z-depth image that pass the outlier rule, NaN elsewhere.

    ``rays_camera`` (H, W, 3) is each pixel's ray for unit z-depth (points = ray * depth, as
    ``CameraModel.rays_camera``); the rule runs on the Euclidean range ``|ray * depth|``;
    ``T_world_camera`` (4x4, optional) maps the accepted points to the world frame. This is
    the per-frame path depth -> outlier rule -> points in three compiled passes (range and
    points together, the rule, the rejected points dropped), without the (H, W, 3) temporaries
    of the straightforward expression.
    """
    depth = np.asarray(depth_m)
    rays = np.asarray(rays_camera)
    if depth.ndim != 2 or rays.shape != depth.shape + (3,):
        raise ValueError(f"rays_camera must be (H, W, 3) matching depth_m {depth.shape}; got {rays.shape}")
    if depth.size == 0:
        raise ValueError("depth_m must be a non-empty (H, W) array")
    n_rows = _check_rule(jump_m, n_rows)
    T = _world_transform(T_world_camera)
    depth, rays = _float_array(depth), _float_array(rays)
    work = np.empty(depth.shape)
    out = np.empty(depth.shape + (3,))
    _range_and_world_points(depth, rays, T, work, out)
    _reject_in_place(work, float(jump_m), n_rows)
    _drop_rejected(work, out)
    return out
