"""Saving and loading models and other learned state: numpy arrays plus JSON, no pickle.

A model file is one ``.npz`` archive written with ``allow_pickle=False``: an entry ``header``
(a JSON text) and one entry per numpy array of the state. The header holds::

    {"format": "tortoise-model", "format_version": 1, "kind": "VibrationClassifier",
     "library_version": "0.1.0", "state": {... the state, arrays replaced by {"__array__": "a0"} ...}}

so the parameters and every scalar are readable with any JSON tool, and the arrays with
``np.load(path, allow_pickle=False)``. Loading never unpickles anything: a file someone shared
cannot run code, whatever it contains (a crafted file is refused with :class:`ModelFileError`).

:func:`encode_state` / :func:`decode_state` are the encoding on their own (no file), for
anything else that stores learned state the same way (agent checkpoints). A state is a tree of
dicts (str keys), lists, tuples, numpy arrays (any dtype but ``object``), numpy scalars, floats
(NaN and infinities included), ints, bools, strings and None. Numpy scalars come back as Python
scalars (exact: the same value); everything else comes back as it went in.

Files are written to a temporary sibling and renamed, so an interrupted save never leaves a
half-written model where a good one was.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np

from classifiers.atomic_files import atomic_path, current_umask  # re-exported: callers import them from here

__all__ = [
    "atomic_path",
    "current_umask",
    "save_state",
    "load_state",
    "load_learner",
    "model_kind",
    "encode_state",
    "decode_state",
    "write_state_file",
    "read_state_file",
    "library_version",
    "ModelFileError",
    "FORMAT",
    "FORMAT_VERSION",
]

FORMAT = "tortoise-model"
FORMAT_VERSION = 1
_HEADER = "header"
_ARRAY, _TUPLE, _FLOAT = "__array__", "__tuple__", "__float__"
_MARKERS = (_ARRAY, _TUPLE, _FLOAT)
_ZIP_MAGIC = b"PK\x03\x04"


class ModelFileError(ValueError):
    """A model file is missing, corrupt, of the wrong kind or format version, or an old pickle."""


def library_version() -> str:
    try:
        return metadata.version("tortoise-terrain")
    except metadata.PackageNotFoundError:  # running from a source tree
        return "0+unknown"


# --------------------------------------------------------------------------------------------
# The encoding: a JSON tree plus named arrays
# --------------------------------------------------------------------------------------------


def encode_state(state) -> tuple[str, dict[str, np.ndarray]]:
    """``(json_text, arrays)`` for a state tree (see the module docstring for what it may hold).

    Every numpy array is replaced in the JSON by ``{"__array__": NAME}`` and returned in
    ``arrays[NAME]`` (names ``a0``, ``a1``, ... in the order met); tuples become
    ``{"__tuple__": [...]}`` and non-finite floats ``{"__float__": "nan" | "inf" | "-inf"}``, so
    the text is strict JSON. ValueError for anything else (object arrays, non-str dict keys,
    dict keys that are one of those markers, other types), naming where in the tree it is.
    """
    arrays: dict[str, np.ndarray] = {}

    def enc(value, where):
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, np.ndarray):
            if value.dtype.hasobject:
                raise ValueError(f"state{where} must be an array of numbers, bools or strings; got dtype {value.dtype}")
            name = f"a{len(arrays)}"
            arrays[name] = value
            return {_ARRAY: name}
        if isinstance(value, np.generic):
            if isinstance(value, (np.bool_, np.integer, np.floating, np.str_)):
                return enc(value.item(), where)
            raise ValueError(f"state{where} must be a number, bool or string scalar; got {type(value).__name__}")
        if isinstance(value, int):
            return int(value)
        if isinstance(value, float):
            if math.isfinite(value):
                return float(value)
            return {_FLOAT: "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
        if isinstance(value, dict):
            out = {}
            for key, item in value.items():
                if not isinstance(key, str):
                    raise ValueError(f"state{where} keys must be str; got {type(key).__name__} {key!r}")
                if key in _MARKERS:
                    raise ValueError(f"state{where} keys must not be {key!r} (reserved by the encoding)")
                out[key] = enc(item, f"{where}[{key!r}]")
            return out
        if isinstance(value, tuple):
            return {_TUPLE: [enc(item, f"{where}[{i}]") for i, item in enumerate(value)]}
        if isinstance(value, list):
            return [enc(item, f"{where}[{i}]") for i, item in enumerate(value)]
        raise ValueError(
            f"state{where} must be a dict, list, tuple, numpy array, number, bool, str or None; "
            f"got {type(value).__name__}"
        )

    tree = enc(state, "")
    return json.dumps(tree, allow_nan=False, separators=(",", ":")), arrays


def decode_state(header_json: str | dict, arrays) -> object:
    """The state tree of :func:`encode_state`'s ``(json_text, arrays)`` (the text or its parsed
    JSON). ValueError for a marker that names a missing array or is malformed."""
    tree = json.loads(header_json) if isinstance(header_json, str) else header_json

    def dec(value, where):
        if isinstance(value, list):
            return [dec(item, f"{where}[{i}]") for i, item in enumerate(value)]
        if not isinstance(value, dict):
            return value
        if len(value) == 1:
            (key, item), = value.items()
            if key == _ARRAY:
                if not isinstance(item, str) or item not in arrays:
                    raise ValueError(f"state{where} must name one of the stored arrays; got {item!r}")
                return np.asarray(arrays[item])
            if key == _TUPLE:
                if not isinstance(item, list):
                    raise ValueError(f"state{where} must be a list of tuple items; got {type(item).__name__}")
                return tuple(dec(v, f"{where}[{i}]") for i, v in enumerate(item))
            if key == _FLOAT:
                if item not in ("nan", "inf", "-inf"):
                    raise ValueError(f"state{where} must be 'nan', 'inf' or '-inf'; got {item!r}")
                return float(item)
        return {k: dec(v, f"{where}[{k!r}]") for k, v in value.items()}

    return dec(tree, "")


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def write_state_file(path: str | os.PathLike, kind: str, state, extra_header: dict | None = None) -> None:
    """Write ``state`` as one ``.npz`` (``allow_pickle=False``) of ``kind``, atomically.

    The header records ``format``, ``format_version``, ``kind`` and ``library_version``, any
    JSON-able ``extra_header`` entries (e.g. what a checkpoint is of), and the encoded state.
    ``path`` is used as given (no ``.npz`` appended).
    """
    tree_json, arrays = encode_state(state)
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": str(kind),
              "library_version": library_version()}
    for key, value in (extra_header or {}).items():
        if key in header or key == "state":
            raise ValueError(f"extra_header keys must not be {key!r} (written by write_state_file)")
        header[key] = value
    header["state"] = json.loads(tree_json)
    text = json.dumps(header, allow_nan=False, separators=(",", ":"))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, allow_pickle=False, **{_HEADER: np.array(text)}, **arrays)


def read_state_file(path: str | os.PathLike, kind: str) -> tuple[dict, object]:
    """``(header, state)`` of a file written by :func:`write_state_file` holding ``kind``.

    Never unpickles. :class:`ModelFileError` (one line naming the file) when the file is
    missing, not a Tortoise model, an old pickled model (retrain it), of another kind, or of a
    newer format version; a UserWarning when the library versions differ.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic[:1] == b"\x80":  # pickle protocol 2+, what earlier versions wrote
        raise ModelFileError(
            f"{path}: an old pickled model; Tortoise no longer loads pickles (loading one can run any "
            f"code it holds): retrain the model with this version to get a {FORMAT} .npz file"
        )
    if magic != _ZIP_MAGIC:
        raise ModelFileError(f"{path}: not a Tortoise model file (expected a {FORMAT} .npz archive)")
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if _HEADER not in z.files:
                raise ModelFileError(f"{path}: not a Tortoise model file (no {_HEADER!r} entry)")
            raw = z[_HEADER]
            if raw.dtype.kind != "U" or raw.ndim != 0:
                raise ModelFileError(f"{path}: header must be a JSON string; got a {raw.dtype} array of shape {raw.shape}")
            header = json.loads(str(raw[()]))
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                raise ModelFileError(f"{path}: not a Tortoise model file (format must be {FORMAT!r}; "
                                     f"got {header.get('format') if isinstance(header, dict) else header!r})")
            version = header.get("format_version")
            if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
                raise ModelFileError(
                    f"{path}: format_version must be 1..{FORMAT_VERSION} for this tortoise-terrain "
                    f"{library_version()}; got {version!r} (a newer version of Tortoise wrote it: upgrade)"
                )
            if header.get("kind") != kind:
                raise ModelFileError(f"{path}: holds a {header.get('kind')!r} model; expected {kind!r}")
            if "state" not in header:
                raise ModelFileError(f"{path}: not a readable Tortoise model (its header has no 'state')")
            arrays = {name: z[name] for name in z.files if name != _HEADER}
    except ModelFileError:
        raise
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile, RecursionError) as exc:
        # a corrupt archive, an array entry holding pickled objects (refused, never loaded), or a
        # crafted header nested too deep for the JSON parser
        raise ModelFileError(f"{path}: not a readable Tortoise model ({exc.__class__.__name__}: {exc})") from exc
    try:
        state = decode_state(header["state"], arrays)
    except (ValueError, RecursionError) as exc:
        raise ModelFileError(f"{path}: corrupt model state ({exc})") from exc
    saved = header.get("library_version")
    if saved != library_version():
        warnings.warn(
            f"{path}: saved by tortoise-terrain {saved}, loading with {library_version()}",
            UserWarning,
            stacklevel=2,
        )
    header = {k: v for k, v in header.items() if k != "state"}
    return header, state


def save_state(path: str | os.PathLike, kind: str, state: dict) -> None:
    """Write ``state`` (a tree of plain Python and numpy objects) as a model of ``kind``."""
    write_state_file(path, kind, state)


def load_state(path: str | os.PathLike, kind: str) -> dict:
    """Read a model of ``kind`` saved by :func:`save_state` (see :func:`read_state_file`)."""
    return read_state_file(path, kind)[1]


def model_kind(path: str | os.PathLike) -> str | None:
    """The ``kind`` a Tortoise model file says it holds (e.g. "VisualClassifier"), read from its
    header without loading the state; None when the file is not a readable model (loading it then
    gives the full error)."""
    try:
        with open(path, "rb") as f:
            if f.read(4) != _ZIP_MAGIC:
                return None
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if _HEADER not in z.files:
                return None
            header = json.loads(str(z[_HEADER][()]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, RecursionError):
        return None
    kind = header.get("kind") if isinstance(header, dict) else None
    return kind if isinstance(kind, str) else None


def load_learner(cls, path: str | os.PathLike, kind: str):
    """``cls.from_state`` of the model of ``kind`` at ``path``; a state that reads but does not
    rebuild (hand-edited, or another tool's) is a one-line :class:`ModelFileError` naming the file."""
    state = load_state(path, kind)
    try:
        return cls.from_state(state)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        what = f"missing entry {exc}" if isinstance(exc, KeyError) else f"{exc.__class__.__name__}: {exc}"
        raise ModelFileError(f"{path}: not a valid {kind} model ({what})") from None
