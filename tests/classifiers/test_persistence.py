"""Model files: versioned, atomic, and refused with a clear error when wrong."""

import pickle

import pytest

from classifiers import persistence
from classifiers.persistence import ModelFileError, atomic_path, load_state, save_state


def test_round_trip(tmp_path):
    save_state(tmp_path / "m.model", "demo", {"w": [1, 2, 3]})
    assert load_state(tmp_path / "m.model", "demo") == {"w": [1, 2, 3]}


def test_wrong_kind_missing_and_corrupt_files(tmp_path):
    save_state(tmp_path / "m.model", "demo", {})
    with pytest.raises(ModelFileError, match="holds a 'demo' model; expected 'other'"):
        load_state(tmp_path / "m.model", "other")
    with pytest.raises(ModelFileError, match="no such model file"):
        load_state(tmp_path / "none.model", "demo")
    (tmp_path / "bad.model").write_bytes(b"not a pickle")
    with pytest.raises(ModelFileError, match="not a readable Tortoise model"):
        load_state(tmp_path / "bad.model", "demo")
    (tmp_path / "other.model").write_bytes(pickle.dumps({"x": 1}))
    with pytest.raises(ModelFileError, match="not a Tortoise model file"):
        load_state(tmp_path / "other.model", "demo")


def test_version_mismatch_warns(tmp_path, monkeypatch):
    save_state(tmp_path / "m.model", "demo", {})
    monkeypatch.setattr(persistence, "library_version", lambda: "99.0")
    with pytest.warns(UserWarning, match="loading with 99.0"):
        load_state(tmp_path / "m.model", "demo")


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "f.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(mask)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o644
