"""The per-frame table helpers of the run folder: compiled counts against their numpy definitions."""

from __future__ import annotations

import io
import zipfile

import numpy as np

from replay.runs.files import write_npz
from replay.runs.runner import patch_pixel_counts, patch_truth, patch_truth_reference


def test_patch_truth_and_pixel_counts_equal_the_numpy_reference():
    rng = np.random.default_rng(2)
    idx = rng.integers(-1, 40, (48, 64))
    idx[idx == 7] = -1  # a patch without pixels
    labels = rng.choice(np.array([0, 1, 2, 255], np.uint8), size=idx.shape, p=[0.3, 0.3, 0.2, 0.2])
    labels[idx == 3] = 255  # a patch without labelled pixels: -1, fraction 0
    got, ref = patch_truth(labels, idx, 40, 3), patch_truth_reference(labels, idx, 40, 3)
    assert all(a.dtype == b.dtype and a.tobytes() == b.tobytes() for a, b in zip(got, ref))
    assert got[0][3] == -1 and got[1][3] == 0.0
    n_pixels, counts = patch_pixel_counts(idx, 40)
    assert counts is None and np.array_equal(n_pixels, np.bincount(idx[idx >= 0], minlength=40))


def test_npz_tables_read_back_equal_and_are_reproducible(tmp_path):
    rng = np.random.default_rng(0)
    arrays = {"proba": rng.random((3000, 3)).astype(np.float32),  # noise: stored as it is
              "cell_i": np.repeat(np.arange(30), 100),  # deflates well
              "empty": np.zeros(0, np.int8)}
    write_npz(tmp_path / "a.npz", **arrays)
    write_npz(tmp_path / "b.npz", **arrays)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:
        assert all(np.array_equal(z[k], v) for k, v in arrays.items())
    kinds = {i.filename: i.compress_type for i in zipfile.ZipFile(io.BytesIO((tmp_path / "a.npz").read_bytes())).infolist()}
    assert kinds["proba.npy"] == zipfile.ZIP_STORED and kinds["cell_i.npy"] == zipfile.ZIP_DEFLATED
