"""PNG headers read without decoding: size, bit depth and colour type from the IHDR chunk.

Reading 33 bytes tells what a PNG holds before any pixel is decoded, so a log whose frame claims
a size other than the camera's (a decompression bomb claims billions of pixels) or whose colour
frame is really a 16-bit depth or an 8-bit label image is refused with a clear message, instead
of OpenCV's pixel-limit assertion or a wrong-kind image reaching the classifiers.
"""

from __future__ import annotations

import atexit
import os
import struct
import sys
import tempfile
import threading
import zlib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PngInfo", "png_info", "imread_quietly", "COLOUR_TYPES", "PNG_SIGNATURE"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
COLOUR_TYPES = {0: "gray", 2: "RGB", 3: "palette", 4: "gray + alpha", 6: "RGBA"}
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


@dataclass(frozen=True)
class PngInfo:
    width_px: int
    height_px: int
    bit_depth: int
    colour_type: int

    @property
    def channels(self) -> int:
        """Channels after decoding with ``cv2.IMREAD_UNCHANGED`` (a palette decodes to 3)."""
        return 3 if self.colour_type == 3 else _CHANNELS[self.colour_type]

    def describe(self) -> str:
        return f"{self.width_px}x{self.height_px} {self.bit_depth}-bit {COLOUR_TYPES[self.colour_type]}"


def png_info(path) -> PngInfo:
    """The IHDR of the PNG at ``path``; ``ValueError`` naming the file if it is not a PNG."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(33)
    if len(head) < 8 or head[:8] != PNG_SIGNATURE:
        raise ValueError(f"{path}: not a PNG file (no PNG signature)")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a readable PNG (truncated before its IHDR header)")
    (length,) = struct.unpack(">I", head[8:12])
    width, height, depth, colour, _, _, _ = struct.unpack(">IIBBBBB", head[16:29])
    (crc,) = struct.unpack(">I", head[29:33])
    if length != 13 or zlib.crc32(head[12:29]) & 0xFFFFFFFF != crc:
        raise ValueError(f"{path}: not a readable PNG (corrupt IHDR header)")
    if colour not in COLOUR_TYPES or depth not in (1, 2, 4, 8, 16) or width == 0 or height == 0:
        raise ValueError(f"{path}: not a readable PNG (invalid IHDR: {width}x{height}, depth {depth}, colour type {colour})")
    return PngInfo(width, height, depth, colour)


_SINKS: dict[tuple[int, int], object] = {}


def _sink():
    """The file for libpng's messages of this process and thread (made once: a temporary file
    per image cost 0.5 ms of a replay's frame; keyed by process id too, as a forked child must
    not share its parent's)."""
    key = (os.getpid(), threading.get_ident())
    sink = _SINKS.get(key)
    if sink is None:
        if not _SINKS:
            atexit.register(_close_sinks)
        sink = _SINKS[key] = tempfile.TemporaryFile()
    return sink


def _close_sinks() -> None:
    for sink in _SINKS.values():
        sink.close()
    _SINKS.clear()


def imread_quietly(source, flags) -> tuple[object, str]:
    """``cv2.imread`` of a path, or ``cv2.imdecode`` of a file's contents already read (bytes),
    with libpng's own messages ("libpng error: ...", written by C code straight to file
    descriptor 2) caught instead of printed; returns (image or None, those messages).

    A corrupt PNG then gives the command's one-line error, with libpng's reason in it, and
    nothing else on the terminal.
    """
    import cv2
    import numpy as np

    try:
        fd = sys.stderr.fileno() if sys.stderr is not None else 2
    except (AttributeError, OSError, ValueError):  # a captured stderr (pytest, io.StringIO): fd 2 is the C one
        fd = 2
    sink = _sink()
    sink.seek(0)
    sink.truncate()
    saved = os.dup(fd)
    try:
        os.dup2(sink.fileno(), fd)
        try:
            if isinstance(source, (bytes, bytearray, memoryview)):
                image = cv2.imdecode(np.frombuffer(source, np.uint8), flags)
            else:
                image = cv2.imread(str(source), flags)
        except cv2.error as exc:
            image, reason = None, str(exc).strip().splitlines()[-1]
        else:
            reason = ""
    finally:
        os.dup2(saved, fd)
        os.close(saved)
    sink.seek(0)
    messages = sink.read(2000).decode("utf-8", "replace").strip()
    return image, "; ".join(x for x in (reason, " ".join(messages.split())) if x)
