"""Saving and loading models: versioned, atomic.

A saved model is a pickle of ``{"format": ..., "library_version": ..., "class": ..., "state": ...}``.
Files are written to a temporary sibling and renamed, so an interrupted save never leaves a
half-written model where a good one was.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import warnings
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

__all__ = ["atomic_path", "current_umask", "save_state", "load_state", "library_version", "ModelFileError"]

_FORMAT = "tortoise-model/1"


class ModelFileError(ValueError):
    """A model file is missing, corrupt, or of the wrong kind."""


def library_version() -> str:
    try:
        return metadata.version("tortoise-terrain")
    except metadata.PackageNotFoundError:  # running from a source tree
        return "0+unknown"


def current_umask() -> int:
    """The process's file-mode creation mask (read without changing it for good)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder; give a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes owner-only files; give the usual mode
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_state(path: str | os.PathLike, kind: str, state: dict) -> None:
    """Write ``state`` (plain Python and numpy objects) as a model of ``kind`` to ``path``."""
    payload = {"format": _FORMAT, "library_version": library_version(), "class": kind, "state": state}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            pickle.dump(payload, f, protocol=pickle.HIGHEST_PROTOCOL)


def load_state(path: str | os.PathLike, kind: str) -> dict:
    """Read a model of ``kind`` saved by :func:`save_state`; warn when library versions differ."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        with open(path, "rb") as f:
            payload = pickle.load(f)
    except Exception as exc:  # pickle raises many kinds of error on a corrupt file
        raise ModelFileError(f"{path}: not a readable Tortoise model ({exc.__class__.__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise ModelFileError(f"{path}: not a Tortoise model file (expected format {_FORMAT!r})")
    if payload.get("class") != kind:
        raise ModelFileError(f"{path}: holds a {payload.get('class')!r} model; expected {kind!r}")
    saved = payload.get("library_version")
    if saved != library_version():
        warnings.warn(
            f"{path}: saved by tortoise-terrain {saved}, loading with {library_version()}",
            UserWarning,
            stacklevel=2,
        )
    return payload["state"]
