"""Small writers for run folders: reproducible npz, CSV and JSON (equal content, equal bytes)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["write_npz", "write_csv", "write_json", "file_sha256", "log_fingerprint"]


def write_npz(path, compresslevel: int = 1, **arrays) -> None:
    """A compressed ``.npz`` (readable by ``np.load(allow_pickle=False)``) with fixed zip
    timestamps, so that equal arrays give equal bytes (``np.savez_compressed`` stamps the time).
    Deflate level 1 by default: probabilities hardly compress, and level 6 took 5x the time.
    A member whose first 4 KB deflate to more than 85 % of their size (float32 probabilities,
    float64 ranges: 0.90-0.94 of their size at level 1) is stored as it is: deflating it spent
    two thirds of the writing time for a tenth of the file; the decision depends on the bytes
    only, so equal arrays still give equal files."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(array), allow_pickle=False)
            data = buf.getvalue()
            info.compress_type = zipfile.ZIP_STORED if _incompressible(data) else zipfile.ZIP_DEFLATED
            zf.writestr(info, data, compresslevel=compresslevel)


_SAMPLE = slice(128, 128 + 4096)  # past the .npy header (128 bytes for these tables)


def _incompressible(data: bytes) -> bool:
    sample = data[_SAMPLE]
    return len(sample) == 4096 and len(zlib.compress(sample, 1)) > 0.85 * len(sample)


def _cell(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, bool):
        return "1" if v else "0"
    return str(v)


def write_csv(path, columns, rows) -> None:
    """A CSV with a header; floats written with ``repr`` (exact round trip)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(v) for v in row])


def write_json(path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=1, allow_nan=True) + "\n")  # insertion order: classes stay in order


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def log_fingerprint(log_path) -> str:
    """sha256 of a log's ``manifest.json`` and ``frames.csv``: which traverse a checkpoint is of."""
    h = hashlib.sha256()
    for name in ("manifest.json", "frames.csv"):
        h.update(Path(log_path, name).read_bytes())
    return h.hexdigest()[:16]


def write_model_npz(path, kind: str, state) -> None:
    """A model file that ``classifiers.persistence.read_state_file`` (and so ``Model.load``)
    reads, written reproducibly (fixed zip timestamps) instead of through ``np.savez``."""
    from classifiers.persistence import FORMAT, FORMAT_VERSION, encode_state, library_version

    tree_json, arrays = encode_state(state)
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": str(kind),
              "library_version": library_version(), "state": json.loads(tree_json)}
    text = json.dumps(header, allow_nan=False, separators=(",", ":"))
    write_npz(path, header=np.array(text), **arrays)
