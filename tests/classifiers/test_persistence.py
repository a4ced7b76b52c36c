"""Model files: numpy arrays + JSON, atomic, never unpickled, refused with one clear line."""

import json
import os
import zipfile

import numpy as np
import pytest

from classifiers import persistence
from classifiers.persistence import (FORMAT, FORMAT_VERSION, ModelFileError, atomic_path, decode_state,
                                     encode_state, load_state, read_state_file, save_state)

NESTED = {
    "w": np.arange(6, dtype=np.float32).reshape(2, 3),
    "names": np.array(["sand", "rock"]),
    "empty": np.zeros((0, 4), dtype=np.int64),
    "flags": np.array([True, False]),
    "svms": {"colour": {"mean": np.array([0.1, 1e-300]), "n": 3}, "texture": None},
    "history": [1.5, float("nan"), float("inf"), -float("inf"), "x", None, True, [np.ones(2)]],
    "shape": (480, 640),
    "big": 2**70,
}


def assert_same_tree(a, b):
    assert type(a) is type(b), (a, b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for key in a:
            assert_same_tree(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same_tree(x, y)
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b


def test_encode_decode_round_trip_is_exact_and_strict_json():
    text, arrays = encode_state(NESTED)
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert sorted(arrays) == [f"a{i}" for i in range(len(arrays))] and len(arrays) == 6
    assert_same_tree(decode_state(text, arrays), NESTED)
    # numpy scalars come back as the same Python value
    assert decode_state(*encode_state({"x": np.float64(0.1), "i": np.int32(7), "b": np.bool_(True)})) == \
        {"x": 0.1, "i": 7, "b": True}


@pytest.mark.parametrize("bad, where", [
    ({"a": np.array([object()], dtype=object)}, r"state\['a'\] must be an array of numbers"),
    ({1: 2}, r"state keys must be str; got int 1"),
    ({"x": {"__array__": "a0"}}, r"state\['x'\] keys must not be '__array__'"),
    ({"f": lambda: 0}, r"state\['f'\] must be a dict, list"),
    ([{1.5}], r"state\[0\] must be a dict, list"),
])
def test_encode_refuses_what_it_cannot_store_and_says_where(bad, where):
    with pytest.raises(ValueError, match=where):
        encode_state(bad)


def test_decode_refuses_a_reference_to_a_missing_array():
    with pytest.raises(ValueError, match=r"state\['w'\] must name one of the stored arrays; got 'a9'"):
        decode_state('{"w": {"__array__": "a9"}}', {})


def test_file_round_trip_and_readable_header(tmp_path):
    path = tmp_path / "m.model"
    save_state(path, "demo", NESTED)
    assert_same_tree(load_state(path, "demo"), NESTED)
    assert sorted(os.listdir(tmp_path)) == ["m.model"]  # no .npz appended, no temporary left
    # an ordinary npz: the arrays and the JSON header are readable without Tortoise
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        assert header["format"] == FORMAT and header["format_version"] == FORMAT_VERSION
        assert header["kind"] == "demo" and header["state"]["svms"]["colour"]["n"] == 3
        np.testing.assert_array_equal(z[header["state"]["w"]["__array__"]], NESTED["w"])
    header, _ = read_state_file(path, "demo")
    assert header["library_version"] == persistence.library_version() and "state" not in header


def rewrite_header(path, change):
    with np.load(path, allow_pickle=False) as z:
        entries = {name: z[name] for name in z.files}
    header = json.loads(str(entries["header"]))
    change(header)
    entries["header"] = np.array(json.dumps(header))
    with open(path, "wb") as f:
        np.savez(f, **entries)


def test_another_kind_or_a_newer_format_gives_one_clear_line(tmp_path):
    path = tmp_path / "m.model"
    save_state(path, "demo", {})
    with pytest.raises(ModelFileError, match="holds a 'demo' model; expected 'other'"):
        load_state(path, "other")
    rewrite_header(path, lambda h: h.update(format_version=FORMAT_VERSION + 1))
    with pytest.raises(ModelFileError, match=f"format_version must be 1..{FORMAT_VERSION}.*got {FORMAT_VERSION + 1}.*upgrade") as info:
        load_state(path, "demo")
    assert "\n" not in str(info.value)
    rewrite_header(path, lambda h: (h.update(format_version=FORMAT_VERSION), h.pop("state")))
    with pytest.raises(ModelFileError, match="m.model: not a readable Tortoise model \\(its header has no 'state'\\)"):
        load_state(path, "demo")


def test_missing_corrupt_and_foreign_files(tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        load_state(tmp_path / "none.model", "demo")
    (tmp_path / "text.model").write_bytes(b"not a model")
    with pytest.raises(ModelFileError, match="text.model: not a Tortoise model file"):
        load_state(tmp_path / "text.model", "demo")
    with open(tmp_path / "plain.npz", "wb") as f:
        np.savez(f, x=np.ones(3))
    with pytest.raises(ModelFileError, match="no 'header' entry"):
        load_state(tmp_path / "plain.npz", "demo")
    save_state(tmp_path / "cut.model", "demo", {"w": np.ones(1000)})
    data = (tmp_path / "cut.model").read_bytes()
    (tmp_path / "cut.model").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="cut.model: not a readable Tortoise model"):
        load_state(tmp_path / "cut.model", "demo")


def test_old_pickled_models_are_refused_with_a_retrain_message(tmp_path):
    marker = tmp_path / "ran"
    # what earlier versions wrote (pickle protocol 5), here a crafted one calling os.system
    crafted = b"\x80\x05cos\nsystem\n(V touch " + str(marker).encode() + b"\ntR."
    (tmp_path / "old.model").write_bytes(crafted)
    with pytest.raises(ModelFileError, match="old.model: an old pickled model.*retrain"):
        load_state(tmp_path / "old.model", "demo")
    # protocol 0 (text) pickle: not an archive either
    (tmp_path / "old0.model").write_bytes(b"cos\nsystem\n(S'touch " + str(marker).encode() + b"'\ntR.")
    with pytest.raises(ModelFileError, match="not a Tortoise model file"):
        load_state(tmp_path / "old0.model", "demo")
    assert not marker.exists()


class _RunsCode:
    """An object whose unpickling would create a file (what a malicious model would do)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_crafted_archive_with_pickled_arrays_cannot_run_code(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "m.model"
    save_state(path, "demo", {"w": np.ones(3)})
    with np.load(path, allow_pickle=False) as z:
        entries = {name: z[name] for name in z.files}
    entries["a0"] = np.array([_RunsCode(marker)], dtype=object)  # the state's array, replaced
    with open(path, "wb") as f:
        np.savez(f, allow_pickle=True, **entries)
    with zipfile.ZipFile(path) as zf:  # the archive really holds the pickled object
        assert str(marker).encode() in zf.read("a0.npy")
    with pytest.raises(ModelFileError, match="not a readable Tortoise model"):
        load_state(path, "demo")
    assert not marker.exists()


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
    with pytest.raises(ValueError, match="must be an array of numbers"):
        save_state(target, "demo", {"x": np.array([None])})
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_written_files_get_the_usual_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "f.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(mask)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o644


def test_model_kind_reads_the_header_only(tmp_path):
    from classifiers.persistence import model_kind, save_state

    save_state(tmp_path / "m.npz", "SomeKind", {"w": np.arange(3.0)})
    assert model_kind(tmp_path / "m.npz") == "SomeKind"
    (tmp_path / "junk").write_bytes(b"not a model")
    assert model_kind(tmp_path / "junk") is None and model_kind(tmp_path / "absent") is None
