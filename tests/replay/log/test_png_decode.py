"""The log reader's own PNG decoding: the same pixels as OpenCV's, and OpenCV's verdict on
anything it does not decode itself."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from replay.log.png_decode import decode_png, unfilter_rows, unfilter_rows_reference


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _filter_rows(image: np.ndarray, bpp: int, filters) -> bytes:
    """The PNG specification's forward filters (section 9), row ``y`` with ``filters[y]``."""
    rows = image.reshape(image.shape[0], -1).astype(np.int64)
    h, stride = rows.shape
    out = bytearray()
    for y in range(h):
        f = filters[y]
        a = np.concatenate([np.zeros(bpp, np.int64), rows[y, :-bpp]])
        b = rows[y - 1] if y > 0 else np.zeros(stride, np.int64)
        c = np.concatenate([np.zeros(bpp, np.int64), b[:-bpp]])
        if f == 0:
            pred = np.zeros(stride, np.int64)
        elif f == 1:
            pred = a
        elif f == 2:
            pred = b
        elif f == 3:
            pred = (a + b) // 2
        else:
            p = a + b - c
            pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
            pred = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        out.append(f)
        out += ((rows[y] - pred) % 256).astype(np.uint8).tobytes()
    return bytes(out)


def _png(image: np.ndarray, filters, *, bits=8, colour=2, interlace=0, extra=(), idat_split=3, level=6) -> bytes:
    """A PNG of ``image`` (uint8 (H, W, 3) RGB, (H, W) grey, or uint16 grey), rows filtered as given."""
    h, w = image.shape[:2]
    raw_image = image.astype(">u2").view(np.uint8) if image.dtype == np.uint16 else image
    bpp = (3 if colour == 2 else 1) * bits // 8
    data = zlib.compress(_filter_rows(raw_image, bpp, filters), level)
    parts = [data[i * len(data) // idat_split:(i + 1) * len(data) // idat_split] for i in range(idat_split)]
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bits, colour, 0, 0, interlace))
            + b"".join(extra) + b"".join(_chunk(b"IDAT", p) for p in parts) + _chunk(b"IEND", b""))


def _cv2(data: bytes, flags=cv2.IMREAD_UNCHANGED):
    return cv2.imdecode(np.frombuffer(data, np.uint8), flags)


@pytest.mark.parametrize("bpp", [1, 2, 3, 6])
def test_unfilter_kernel_equals_the_specification_for_every_filter(bpp):
    rng = np.random.default_rng(bpp)
    h, stride = 12, 7 * bpp
    data = bytearray(rng.integers(0, 256, size=h * (stride + 1), dtype=np.uint8).tobytes())
    for y in range(h):
        data[y * (stride + 1)] = y % 5  # every filter, each after every other
    data = bytes(data)
    out = np.empty((h, stride), np.uint8)
    assert unfilter_rows(np.frombuffer(data, np.uint8), h, stride, bpp, out) == -1
    np.testing.assert_array_equal(out, unfilter_rows_reference(data, h, stride, bpp))


def test_unfilter_kernel_reports_the_first_row_with_an_unknown_filter():
    data = bytearray(3 * 5)
    data[2 * 5] = 7
    out = np.empty((3, 4), np.uint8)
    assert unfilter_rows(np.frombuffer(bytes(data), np.uint8), 3, 4, 1, out) == 2
    assert unfilter_rows_reference(bytes(data), 3, 4, 1) is None


@pytest.mark.parametrize("filters", ["all0", "all1", "all2", "all3", "all4", "mixed"])
def test_rgb_decodes_as_libpng_does_for_every_filter(filters):
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(9, 13, 3), dtype=np.uint8)
    image[:, :6] = image[0, 0]  # flat areas too: small differences and wraps both occur
    fs = [int(filters[-1])] * 9 if filters.startswith("all") else [y % 5 for y in range(9)]
    png = _png(image, fs)
    np.testing.assert_array_equal(_cv2(png, cv2.IMREAD_COLOR)[..., ::-1], image)  # the test's own encoder is right
    got = decode_png(png, "rgb8", (9, 13))
    assert got.dtype == np.uint8 and got.shape == (9, 13, 3) and got.flags.c_contiguous and got.flags.writeable
    np.testing.assert_array_equal(got, image)


def test_grey_8_and_16_bit_decode_as_libpng_does():
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 256, size=(10, 11), dtype=np.uint8)
    depth = rng.integers(0, 65536, size=(10, 11), dtype=np.uint16)
    fs = [y % 5 for y in range(10)]
    got8 = decode_png(_png(grey, fs, colour=0), "gray8", (10, 11))
    got16 = decode_png(_png(depth, fs, bits=16, colour=0), "gray16", (10, 11))
    np.testing.assert_array_equal(got8, _cv2(_png(grey, fs, colour=0)))
    np.testing.assert_array_equal(got16, _cv2(_png(depth, fs, bits=16, colour=0)))
    assert got16.dtype == np.uint16 and got16.dtype.isnative
    np.testing.assert_array_equal(got16, depth)


@pytest.mark.parametrize("level", [0, 1, 9])
def test_opencv_written_pngs_decode_to_opencvs_pixels(level):
    rng = np.random.default_rng(level)
    bgr = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    depth = rng.integers(0, 65536, size=(48, 64), dtype=np.uint16)
    labels = np.full((48, 64), 255, np.uint8)
    labels[20:, :] = 1
    params = [cv2.IMWRITE_PNG_COMPRESSION, level]
    for array, fmt, flags in ((bgr, "rgb8", cv2.IMREAD_COLOR), (depth, "gray16", cv2.IMREAD_UNCHANGED),
                              (labels, "gray8", cv2.IMREAD_UNCHANGED)):
        ok, buf = cv2.imencode(".png", array, params)
        got = decode_png(buf.tobytes(), fmt, (48, 64))
        want = _cv2(buf.tobytes(), flags)
        np.testing.assert_array_equal(got, want[..., ::-1] if fmt == "rgb8" else want)


def _valid():
    image = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    return image, _png(image, [1, 2, 3, 4])


def test_anything_but_the_plain_case_is_left_to_opencv():
    image, png = _valid()
    np.testing.assert_array_equal(decode_png(png, "rgb8", (4, 5)), image)
    ihdr_end = 8 + 8 + 13 + 4
    cases = {
        "another size than expected": (png, (5, 4)),
        "a grey image asked as colour": (_png(image[..., 0], [0] * 4, colour=0), (4, 5)),
        "interlaced": (_png(image, [0] * 4, interlace=1), (4, 5)),
        "transparency chunk": (_png(image, [0] * 4, extra=[_chunk(b"tRNS", b"\x00\x01\x00\x02\x00\x03")]), (4, 5)),
        "gamma chunk": (_png(image, [0] * 4, extra=[_chunk(b"gAMA", struct.pack(">I", 45455))]), (4, 5)),
        "truncated": (png[:-20], (4, 5)),
        "no IEND": (png[:-12], (4, 5)),
        "not a PNG": (b"GIF89a" + png[6:], (4, 5)),
        "corrupt CRC": (png[:ihdr_end + 9] + bytes([png[ihdr_end + 9] ^ 1]) + png[ihdr_end + 10:], (4, 5)),
        "empty": (b"", (4, 5)),
    }
    for what, (data, shape) in cases.items():
        assert decode_png(data, "rgb8", shape) is None, what
    assert png[ihdr_end + 4:ihdr_end + 8] == b"IDAT"  # the corrupt byte above is in the first IDAT


def test_corrupt_zlib_data_with_good_crcs_is_left_to_opencv():
    image = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    raw = _filter_rows(image, 3, [0] * 4)
    too_short = zlib.compress(raw[:-3])
    too_long = zlib.compress(raw + b"\x00" * 16)
    bad_filter = zlib.compress(b"\x09" + raw[1:])
    header = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", 5, 4, 8, 2, 0, 0, 0))
    for data in (too_short, too_long, bad_filter, zlib.compress(raw)[:-4] + b"\x00\x00\x00\x00"):
        assert decode_png(header + _chunk(b"IDAT", data) + _chunk(b"IEND", b""), "rgb8", (4, 5)) is None
