"""Fast decoding of the plain PNGs a traverse log holds: 8-bit RGB, 8-bit and 16-bit grey.

Reading the frames was a fifth of a replay's CPU time, and almost all of it was zlib's inflate
inside libpng (about 9 ms of a 640x480 colour frame, 5 ms of its 16-bit depth). libdeflate
(the ``deflate`` package) inflates the same stream in a third of the time because it knows the
output size up front, which a PNG's header tells. So this module parses the chunks, checks every
chunk's CRC, inflates the concatenated IDAT data with libdeflate and undoes the five PNG row
filters in one compiled pass (:func:`unfilter_rows`, with the plain reference
:func:`unfilter_rows_reference` that the tests compare against).

It decides nothing about bad files: anything outside the plain case (interlacing, palettes,
bit depths other than 8 and 16, transparency or colour-space chunks, a size other than the one
expected, a CRC or zlib error, a truncated file) returns None, and the caller reads the file
with OpenCV, whose verdict and messages stand. The pixels are the same either way (PNG is
lossless; tested against ``cv2.imread`` on every filter type).
"""

from __future__ import annotations

import struct

import deflate
import numpy as np

from classifiers.jit import jit
from replay.log.png import PNG_SIGNATURE

__all__ = ["decode_png", "unfilter_rows", "unfilter_rows_reference", "FORMATS"]

# the formats decoded here: name -> (PNG bit depth, PNG colour type, channels)
FORMATS = {"rgb8": (8, 2, 3), "gray8": (8, 0, 1), "gray16": (16, 0, 1)}
# chunks that carry no pixels and change nothing OpenCV returns; any other chunk (tRNS, gAMA,
# sBIT, iCCP, PLTE, ...) sends the file to OpenCV
_NEUTRAL = {b"IHDR", b"IDAT", b"IEND", b"tEXt", b"zTXt", b"iTXt", b"tIME", b"pHYs"}


@jit
def unfilter_rows(data, height, stride, bpp, out):
    """Undo the PNG row filters of ``data`` (``height`` rows of a filter byte then ``stride``
    bytes) into ``out`` (uint8, ``height`` x ``stride``); ``bpp`` bytes per pixel. Returns -1,
    or the first row whose filter type is not 0-4.

    Sub, Average and Paeth depend on the byte ``bpp`` to the left, so each of the ``bpp`` byte
    lanes of a row runs as its own chain with the left neighbour held in a register: through
    memory, every byte would wait for the store of the one before it (measured 3x slower)."""
    for y in range(height):
        src = y * (stride + 1) + 1
        f = data[src - 1]
        if f == 0 or (f == 2 and y == 0):
            for x in range(stride):
                out[y, x] = data[src + x]
        elif f == 1:
            for lane in range(bpp):
                a = np.int32(0)
                for x in range(lane, stride, bpp):
                    a = (np.int32(data[src + x]) + a) & 255
                    out[y, x] = a
        elif f == 2:
            for x in range(stride):
                out[y, x] = (np.int32(data[src + x]) + np.int32(out[y - 1, x])) & 255
        elif f == 3:
            for lane in range(bpp):
                a = np.int32(0)
                for x in range(lane, stride, bpp):
                    b = np.int32(out[y - 1, x]) if y > 0 else np.int32(0)
                    a = (np.int32(data[src + x]) + ((a + b) >> 1)) & 255
                    out[y, x] = a
        elif f == 4:
            for lane in range(bpp):
                a = np.int32(0)
                c = np.int32(0)
                for x in range(lane, stride, bpp):
                    b = np.int32(out[y - 1, x]) if y > 0 else np.int32(0)
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    if pa <= pb and pa <= pc:
                        pred = a
                    elif pb <= pc:
                        pred = b
                    else:
                        pred = c
                    a = (np.int32(data[src + x]) + pred) & 255
                    out[y, x] = a
                    c = b
        else:
            return y
    return -1


def unfilter_rows_reference(data: bytes, height: int, stride: int, bpp: int) -> np.ndarray | None:
    """The PNG specification's filter reconstruction (section 9), byte by byte in Python."""
    out = np.zeros((height, stride), dtype=np.uint8)
    for y in range(height):
        row = data[y * (stride + 1):(y + 1) * (stride + 1)]
        f, filt = row[0], row[1:]
        for x in range(stride):
            a = int(out[y, x - bpp]) if x >= bpp else 0
            b = int(out[y - 1, x]) if y > 0 else 0
            c = int(out[y - 1, x - bpp]) if y > 0 and x >= bpp else 0
            if f == 0:
                pred = 0
            elif f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 3:
                pred = (a + b) // 2
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            else:
                return None
            out[y, x] = (filt[x] + pred) % 256
    return out


def decode_png(data: bytes, fmt: str, shape: tuple[int, int]) -> np.ndarray | None:
    """The pixels of the PNG file contents ``data`` if it is a plain ``fmt`` PNG (see
    :data:`FORMATS`) of ``shape`` (height, width): RGB order for ``rgb8``, native-endian
    uint16 for ``gray16``; None for anything else, to be read by OpenCV instead."""
    depth_bits, colour_type, channels = FORMATS[fmt]
    if data[:8] != PNG_SIGNATURE:
        return None
    view = memoryview(data)
    pos, n = 8, len(data)
    header = None
    idat = []
    ended = False
    while pos + 12 <= n:
        (length,) = struct.unpack_from(">I", data, pos)
        end = pos + 12 + length
        if end > n:
            return None
        kind = bytes(view[pos + 4:pos + 8])
        if kind not in _NEUTRAL:
            return None
        (crc,) = struct.unpack_from(">I", data, end - 4)
        if deflate.crc32(view[pos + 4:end - 4]) != crc:
            return None
        if kind == b"IHDR":
            if header is not None or length != 13:
                return None
            header = struct.unpack_from(">IIBBBBB", data, pos + 8)
        elif kind == b"IDAT":
            idat.append(view[pos + 8:end - 4])
        elif kind == b"IEND":
            ended = True
            break
        pos = end
    if not ended or header is None or not idat:
        return None
    width, height, bits, colour, compression, filtering, interlace = header
    if (bits, colour, compression, filtering, interlace) != (depth_bits, colour_type, 0, 0, 0):
        return None
    if (height, width) != tuple(shape):
        return None
    bpp = channels * bits // 8
    stride = width * bpp
    expected = height * (stride + 1)
    try:
        raw = deflate.zlib_decompress(b"".join(idat), expected)
    except deflate.DeflateError:
        return None
    if len(raw) != expected:
        return None
    out = np.empty((height, stride), dtype=np.uint8)
    if unfilter_rows(np.frombuffer(raw, dtype=np.uint8), height, stride, bpp, out) != -1:
        return None
    if bits == 16:
        return out.view(">u2").reshape(height, width).astype(np.uint16)
    return out.reshape(height, width, channels) if channels > 1 else out
