"""Texture features per pixel: undecimated Haar wavelet magnitudes, window-averaged.

Section II.C of the reference paper: Haar wavelets at scales 2, 4 and 8 px, horizontal,
vertical and diagonal coefficient magnitudes averaged over windows of 7, 9 and 11 wavelets:
9 values per pixel. The exact definition used here (also in ``docs/visual.md``):

* intensity ``g`` = OpenCV's RGB->gray (0.299 R + 0.587 G + 0.114 B), scaled to [0, 1];
* for a scale ``s`` (even, in px) let ``h = s / 2``. The wavelet at pixel (y, x) covers rows
  ``y-h .. y+h-1`` and columns ``x-h .. x+h-1``; its quadrant means are A (top-left),
  B (top-right), C (bottom-left), D (bottom-right), each the mean of ``g`` over an h x h block
  (the image is extended by reflection without repeating the edge, OpenCV's
  ``BORDER_REFLECT_101``);
* coefficients: horizontal ``H = (A + B - C - D) / 2`` (responds to horizontal edges, i.e.
  intensity changing down the image), vertical ``V = (A - B + C - D) / 2``, diagonal
  ``D = (A - B - C + D) / 2`` (so H is the mean of the top half minus the mean of the bottom
  half, V left minus right). This is the undecimated (stationary) Haar transform: at level
  j = log2(s) the ``pywt.swt2(g, "haar")`` detail coefficients equal ``2**(j-1)`` times these
  (up to sign and a shift of the grid), i.e. here every scale is normalised to mean differences;
* feature = mean of ``|coefficient|`` over a square window of ``n`` px centred on the pixel
  (``n`` = 7, 9, 11 for s = 2, 4, 8: in the undecimated transform there is one wavelet per
  pixel, so a window of n wavelets is n px wide), again with ``BORDER_REFLECT_101``.

Feature order: ``[H2, V2, D2, H4, V4, D4, H8, V8, D8]``.

How it is computed: ``g / 2`` extended by reflection once for all scales (8-bit images: from a
256-entry table of the same float32 products as :func:`classifiers.images.gray_intensity`), then one compiled pass
per scale, row by row, keeping only a few rows in cache (no per-scale padded copies, no
full-size block-mean or magnitude images): block sums of ``g / 2`` by
running sums down the columns and pair sums along the rows, the block means rounded to float32
(``A .. D``), the three magnitudes in float32, then the window sums by running sums down the
columns and pair sums along the rows, each feature rounded once to float32 as
``float32(sum * (1 / n**2))``. The sums are in float64 and, for 8-bit images, exact: ``g / 2``
is a multiple of 2**-32, block means and magnitudes multiples of 2**-36 (at h <= 4) and at most
1, so no sum needs more than 53 bits. An exact sum does not depend on the order of its terms,
so the features equal bit for bit those of the OpenCV formulation this replaced
(``cv2.copyMakeBorder`` + ``cv2.boxFilter``, whose float32 box filters also sum in float64 and
round ``sum * scale``); for float or 16-bit images, whose values need not share a grid, they
agree to float32 rounding. The cost is O(1) per pixel and feature, independent of the scale and
of the window (pair sums of pair sums for windows above 12 px).
"""

from __future__ import annotations

import cv2
import numpy as np

from classifiers.images import gray_intensity, to_unit_float32
from classifiers.jit import jit

__all__ = ["DEFAULT_SCALES_PX", "DEFAULT_WINDOWS_PX", "texture_feature_names", "haar_features"]

DEFAULT_SCALES_PX = (2, 4, 8)
DEFAULT_WINDOWS_PX = (7, 9, 11)


def texture_feature_names(scales_px=DEFAULT_SCALES_PX) -> tuple[str, ...]:
    return tuple(f"haar_{d}{s}" for s in scales_px for d in ("h", "v", "d"))


_HALF_OF_8_BIT = to_unit_float32(np.arange(256, dtype=np.uint8)) * np.float32(0.5)  # g / 2 of each level


@jit
def _reflect_101(p, length):
    """Index ``p`` mapped into ``0 .. length - 1`` as OpenCV's ``BORDER_REFLECT_101`` (reflected
    again while outside, for windows larger than the image)."""
    if length == 1:
        return 0
    while p < 0 or p >= length:
        p = -p if p < 0 else 2 * (length - 1) - p
    return p


@jit
def _reflect_columns(out, pad, width):
    """Fill the ``pad`` columns either side of every row of ``out`` by ``BORDER_REFLECT_101``."""
    for yy in range(out.shape[0]):
        row = out[yy]
        for j in range(pad):
            row[j] = row[2 * pad - j]
            row[pad + width + j] = row[pad + width - 2 - j]


@jit
def _pad_half(g, pad, out):
    """``out`` = ``g / 2`` extended by ``pad`` px (< H, W) with ``BORDER_REFLECT_101``."""
    height, width = g.shape
    for yy in range(height + 2 * pad):
        src = g[_reflect_101(yy - pad, height)]
        dst = out[yy, pad:pad + width]
        for x in range(width):
            dst[x] = src[x] * np.float32(0.5)
    _reflect_columns(out, pad, width)


@jit
def _pad_half_of_levels(levels, table, pad, out):
    """As :func:`_pad_half` for 8-bit gray levels, ``g / 2`` of each level from ``table``."""
    height, width = levels.shape
    for yy in range(height + 2 * pad):
        src = levels[_reflect_101(yy - pad, height)]
        dst = out[yy, pad:pad + width]
        for x in range(width):
            dst[x] = table[src[x]]
    _reflect_columns(out, pad, width)


@jit
def _pair_levels(p, top, length):
    """``p[k, j]`` = sum of the ``2**k`` values ``p[0, j ..]`` for k = 1 .. top."""
    size = 1
    for k in range(1, top + 1):
        length -= size
        a = p[k - 1, :length]
        b = p[k - 1, size:size + length]
        c = p[k, :length]
        for x in range(length):
            c[x] = a[x] + b[x]
        size <<= 1


@jit
def _levels_for(n):
    """Pair levels :func:`_window_means` reads for a window of n values."""
    if n <= 12:
        return 1 if n > 1 else 0
    top = 0
    while (2 << top) <= n:
        top += 1
    return top


@jit
def _window_means(p, base, n, m, scale, dst, acc):
    """``dst[x]`` = float32(sum(p[0, base + x : base + x + n]) * scale) for x < m, from the pair
    levels ``p[1 .. _levels_for(n)]`` (:func:`_pair_levels`): for n <= 12 the pair sums and at
    most one value, for larger windows one partial sum of 2**k values per binary digit of n.
    The sums are exact (module docstring), so their grouping does not change the result."""
    if n > 12:
        a = acc[:m]
        for x in range(m):
            a[x] = 0.0
        o = base
        for k in range(_levels_for(n), -1, -1):
            if n & (1 << k):
                t = p[k, o:o + m]
                for x in range(m):
                    a[x] += t[x]
                o += 1 << k
        for x in range(m):
            dst[x] = np.float32(a[x] * scale)
        return
    k = n >> 1  # n = 2 k (+ 1): k pair sums (and one value)
    v = p[0, base + 2 * k:base + 2 * k + m]
    if n == 1:  # the values themselves (p may hold no pair level: _levels_for(1) = 0)
        for x in range(m):
            dst[x] = np.float32(v[x] * scale)
        return
    q = p[1, base:base + 2 * k + m]
    q0 = q[0:m]
    if n == 2:
        for x in range(m):
            dst[x] = np.float32(q0[x] * scale)
    elif n == 3:
        for x in range(m):
            dst[x] = np.float32((q0[x] + v[x]) * scale)
    elif n <= 6:
        q2 = q[2:2 + m]
        if n == 4:
            for x in range(m):
                dst[x] = np.float32((q0[x] + q2[x]) * scale)
        elif n == 5:
            for x in range(m):
                dst[x] = np.float32((q0[x] + q2[x] + v[x]) * scale)
        else:
            q4 = q[4:4 + m]
            for x in range(m):
                dst[x] = np.float32((q0[x] + q2[x] + q4[x]) * scale)
    else:
        q2, q4, q6 = q[2:2 + m], q[4:4 + m], q[6:6 + m]
        if n == 7:
            for x in range(m):
                dst[x] = np.float32((q0[x] + q2[x] + q4[x] + v[x]) * scale)
        elif n == 8:
            for x in range(m):
                dst[x] = np.float32((q0[x] + q2[x] + q4[x] + q6[x]) * scale)
        else:
            q8 = q[8:8 + m]
            if n == 9:
                for x in range(m):
                    dst[x] = np.float32((q0[x] + q2[x] + q4[x] + q6[x] + v[x]) * scale)
            elif n == 10:
                for x in range(m):
                    dst[x] = np.float32((q0[x] + q2[x] + q4[x] + q6[x] + q8[x]) * scale)
            else:
                q10 = q[10:10 + m]
                if n == 11:
                    for x in range(m):
                        dst[x] = np.float32((q0[x] + q2[x] + q4[x] + q6[x] + q8[x] + v[x]) * scale)
                else:
                    for x in range(m):
                        dst[x] = np.float32((q0[x] + q2[x] + q4[x] + q6[x] + q8[x] + q10[x]) * scale)


@jit
def _block_mean_row(gp, off, r, h, pm, levels_h, inv_h2, dst, acc):
    """``dst`` (W + h,) = the float32 means of the h x h blocks (h >= 2) of ``gp[off:, off:]``
    on rows ``r .. r + h - 1``, one per first column. For h > 2 the column sums over those rows
    are carried in ``pm[0]`` from row ``r - 1`` (rows taken in order from 0: add the new row,
    take off the old one)."""
    wm = dst.shape[0]
    wv = wm + h - 1  # columns of gp summed
    if h == 2:  # the four values of each block directly
        r0 = gp[off + r, off:off + wv]
        r1 = gp[off + r + 1, off:off + wv]
        r0b, r1b = r0[1:], r1[1:]
        for c in range(wm):
            dst[c] = np.float32(((np.float64(r0[c]) + np.float64(r0b[c])) + (np.float64(r1[c]) + np.float64(r1b[c]))) * inv_h2)
        return
    col = pm[0]
    if r == 0:
        for c in range(wv):
            col[c] = 0.0
        for i in range(h):
            src = gp[off + i, off:off + wv]
            for c in range(wv):
                col[c] += src[c]
    else:
        add = gp[off + r + h - 1, off:off + wv]
        sub = gp[off + r - 1, off:off + wv]
        for c in range(wv):
            col[c] += np.float64(add[c]) - np.float64(sub[c])
    if h == 4:  # the four column sums of each block directly
        c1, c2, c3 = col[1:], col[2:], col[3:]
        for c in range(wm):
            dst[c] = np.float32(((col[c] + c1[c]) + (c2[c] + c3[c])) * inv_h2)
    else:
        _pair_levels(pm, levels_h, wv)
        _window_means(pm, 0, h, wm, inv_h2, dst, acc)


@jit
def _magnitude_row(top, bottom, h, mag):
    """``mag`` (3, W) = |H|, |V|, |D| of one row of wavelets from the block-mean rows of their
    top (A at x, B at x + h) and bottom (C, D) quadrants."""
    width = mag.shape[1]
    qa, qb = top[:width], top[h:h + width]
    qc, qd = bottom[:width], bottom[h:h + width]
    m_h, m_v, m_d = mag[0], mag[1], mag[2]
    for x in range(width):
        a = qa[x]
        b = qb[x]
        c = qc[x]
        d = qd[x]
        # (A - D) +- (B - C) and (A + D) - (B + C): the float32 roundings of the
        # formulation the features were first measured with
        ad = a - d
        bc = b - c
        m_h[x] = abs(ad + bc)
        m_v[x] = abs(ad - bc)
        m_d[x] = abs((a + d) - (b + c))


@jit
def _haar_scale(gp, off, h, n, out):
    """``out`` (3, H, W) = window means of |H|, |V|, |D| at half-scale ``h`` and window ``n``
    from ``gp`` = g / 2 extended by reflection, the scale's extension by ``h`` px being
    ``gp[off:, off:]``. Row by row: block-mean rows (``h + 1`` kept), magnitude rows (``n + 1``
    kept) and the running column sums of the window; see the module docstring."""
    height, width = out.shape[1], out.shape[2]
    lo = n // 2  # OpenCV's anchor: the window covers rows y - lo .. y + hi
    hi = n - 1 - lo
    wm = width + h  # block means per row (quadrants A, B start at x and x + h)
    wv = wm + h - 1  # columns of gp summed per block-mean row
    levels_h, levels_n = _levels_for(h), _levels_for(n)
    n_levels = max(levels_h, levels_n) + 1
    means = np.empty((h + 1, wm), np.float32)  # ring of block-mean rows
    pm = np.empty((n_levels, wv), np.float64)  # pm[0]: running sums of h rows of gp
    ring = min(n + 1, height)  # ring of magnitude rows (all rows for small images)
    mag = np.empty((ring, 3, width), np.float32)
    seg = width + n - 1  # one channel's column sums, reflected by lo / hi px at the ends
    pv = np.empty((n_levels, 3 * seg), np.float64)  # pv[0]: running sums of n magnitude rows
    acc = np.empty(max(wm, width), np.float64)
    inv_h2 = 1.0 / (h * h)
    inv_n2 = 1.0 / (n * n)
    next_mean = 0
    done = -1  # magnitude rows computed so far
    for y in range(height):
        need = height - 1 if ring == height else min(max(y + hi, lo), height - 1)
        while done < need:
            t = done + 1
            while h > 1 and next_mean <= t + h:  # block-mean row R: gp rows R .. R + h - 1
                _block_mean_row(gp, off, next_mean, h, pm, levels_h, inv_h2, means[next_mean % (h + 1)], acc)
                next_mean += 1
            if h == 1:  # the block means are gp itself
                top = gp[off + t, off:off + wm]
                bottom = gp[off + t + 1, off:off + wm]
            else:
                top = means[t % (h + 1)]
                bottom = means[(t + h) % (h + 1)]
            _magnitude_row(top, bottom, h, mag[t % ring])
            done = t
        for ch in range(3):
            v = pv[0, ch * seg + lo:ch * seg + lo + width]
            if y == 0:
                for x in range(width):
                    v[x] = 0.0
                for i in range(-lo, hi + 1):
                    src = mag[_reflect_101(i, height) % ring, ch]
                    for x in range(width):
                        v[x] += src[x]
            else:
                add = mag[_reflect_101(y + hi, height) % ring, ch]
                sub = mag[_reflect_101(y - 1 - lo, height) % ring, ch]
                for x in range(width):
                    v[x] += np.float64(add[x]) - np.float64(sub[x])
            row = pv[0, ch * seg:(ch + 1) * seg]
            for j in range(lo):
                row[j] = row[lo + _reflect_101(j - lo, width)]
            for j in range(lo + width, seg):
                row[j] = row[lo + _reflect_101(j - lo, width)]
        _pair_levels(pv, levels_n, 3 * seg)  # the three channels side by side
        for ch in range(3):
            _window_means(pv, ch * seg, n, width, inv_n2, out[ch, y], acc)


def haar_features(image: np.ndarray, scales_px=DEFAULT_SCALES_PX, windows_px=DEFAULT_WINDOWS_PX) -> np.ndarray:
    """(H, W, 3 * len(scales_px)) float32 window-averaged Haar magnitudes (see module docstring).

    Stored feature-major: the result is a view of a (3 * len(scales_px), H, W) array, so that
    each feature is contiguous for the per-pixel classifiers (``np.ascontiguousarray`` gives
    the pixel-major layout where needed).
    """
    image = np.asarray(image)
    if image.dtype == np.uint8 and ((image.ndim == 3 and image.shape[2] == 3) or image.ndim == 2):
        g = None  # 8-bit gray levels, g / 2 looked up below
        height, width = image.shape[:2]
    else:
        g = gray_intensity(image)  # raises for other shapes and dtypes
        height, width = g.shape
    if height == 0 or width == 0:
        raise ValueError(f"image must be non-empty; got shape {np.shape(image)}")
    if len(scales_px) != len(windows_px) or len(scales_px) == 0:
        raise ValueError(f"scales_px and windows_px must be non-empty and of equal length; got {scales_px} and {windows_px}")
    for s, n in zip(scales_px, windows_px):
        s, n = int(s), int(n)
        if s < 2 or s % 2:
            raise ValueError(f"Haar scales must be even and >= 2 px; got {s}")
        if n < 1:
            raise ValueError(f"averaging windows must be >= 1 px; got {n}")
        if s // 2 > min(height, width) - 1:
            raise ValueError(f"Haar scale must be smaller than the {height}x{width} image; got {s} px")
    pad = max(int(s) // 2 for s in scales_px)
    gp = np.empty((height + 2 * pad, width + 2 * pad), dtype=np.float32)
    if g is None:
        levels = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        _pad_half_of_levels(levels, _HALF_OF_8_BIT, pad, gp)
    else:
        _pad_half(g, pad, gp)
    out = np.empty((3 * len(scales_px), height, width), dtype=np.float32)
    for k, (s, n) in enumerate(zip(scales_px, windows_px)):
        h = int(s) // 2
        _haar_scale(gp, pad - h, h, int(n), out[3 * k:3 * k + 3])
    return np.moveaxis(out, 0, -1)
