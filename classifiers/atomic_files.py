"""Writing outputs atomically: a temporary sibling, renamed into place only when complete.

:func:`atomic_path` (one file) and :func:`atomic_dir` (a folder: a log, a set of predictions)
write beside the destination and rename. Interruptions are handled as follows:

- an exception or signal inside the block removes the temporary (SIGINT/SIGTERM unwind like
  exceptions in the ``tortoise`` command);
- SIGKILL (or a power cut) leaves a ``.NAME.PID-XXXXXX.partial`` temporary; the next write to
  the same destination removes those whose process is gone;
- replacing an existing folder takes two renames (old aside to ``.NAME.PID.old``, new into
  place); killed between them, the destination is missing and the old folder is aside: the next
  write to it (or :func:`recover`) puts the old folder back first, so nothing is ever lost;
- temporary names stay within the file system's name limit (255 bytes), so legal names of
  245-255 characters work: the destination name is shortened inside the temporary name only;
- an ``OSError`` that names no file (a full disk, a quota) is re-raised naming the destination.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_dir", "current_umask", "recover", "replace_if_only", "set_aside", "temporary_sibling"]

_PARTIAL = ".partial"
_OLD = ".old"


def current_umask() -> int:
    """The process's file-mode creation mask (read without changing it for good)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _head(name: str, budget: int) -> str:
    """``name`` shortened to at most ``budget`` UTF-8 bytes (whole characters)."""
    raw = name.encode("utf-8", "surrogateescape")
    if len(raw) <= budget:
        return name
    return raw[:max(budget, 1)].decode("utf-8", "ignore") or "x"


_RESERVED = 64  # bytes kept for ".PID-XXXXXX.partial" + a suffix: names up to 190 bytes are kept whole


def _prefix(path: Path) -> str:
    """``.HEAD``: the destination's name, shortened (the same way every time) to leave room for a tag."""
    return "." + _head(path.name, _name_max(path.parent) - 1 - _RESERVED)


def _sibling(path: Path, tag: str, suffix: str = "") -> Path:
    """``.HEAD.TAG`` + ``suffix`` beside ``path``."""
    name = f"{_prefix(path)}.{tag}{suffix}"
    if len(name.encode("utf-8", "surrogateescape")) > _name_max(path.parent):  # a very long suffix
        name = f"{_prefix(path)}.{tag}"
    return path.with_name(name)


def temporary_sibling(path, suffix: str = "") -> Path:
    """A fresh temporary name beside ``path``: ``.NAME.PID-XXXXXX.partial`` + ``suffix``."""
    path = Path(path)
    return _sibling(path, f"{os.getpid()}-{secrets.token_hex(3)}{_PARTIAL}", suffix)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(path: Path):
    """(kind, pid, entry) for this destination's temporaries and set-aside folders."""
    head = _prefix(path)
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        name = entry.name
        if not name.startswith(head + "."):
            continue
        rest = name[len(head) + 1:]
        tag = rest.split(".", 1)[0]
        if _PARTIAL in rest and "-" in tag and tag.split("-", 1)[0].isdigit():
            yield "partial", int(tag.split("-", 1)[0]), entry
        elif rest.endswith(_OLD) and tag.isdigit():
            yield "old", int(tag), entry
        elif rest.startswith("old-") and rest[4:].isdigit():  # the writer's earlier naming
            yield "old", int(rest[4:]), entry


def _remove(entry: Path) -> None:
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry, ignore_errors=True)
    else:
        entry.unlink(missing_ok=True)


def set_aside(path) -> list[Path]:
    """Folders that interrupted replaces of ``path`` set aside (``.NAME.PID.old``), for a reader to
    point at when ``path`` itself is missing."""
    path = Path(path)
    return sorted(entry for kind, _, entry in _leftovers(path) if kind == "old")


def recover(path) -> str | None:
    """Tidy what interrupted writes of ``path`` left: put back a folder set aside by a replace
    that was killed between its two renames, remove dead processes' temporaries and completed
    replacements' old folders. Returns what was restored (a message), or None."""
    path = Path(path)
    restored = None
    for kind, pid, entry in sorted(_leftovers(path), key=lambda x: x[0] == "partial"):
        if _alive(pid):
            continue
        if kind == "old" and not os.path.lexists(path):
            os.replace(entry, path)
            restored = f"{path}: restored from {entry.name}, left there by a replace that was interrupted"
        else:
            _remove(entry)
    return restored


def _fsync(path: Path) -> None:
    """Flush a finished temporary to the disk before the rename makes it the output (best effort)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _name_the_file(exc: OSError, path: Path) -> OSError:
    if exc.filename is None and exc.errno is not None:
        return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))
    return exc


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary name ends with ``suffix`` (default: ``path``'s own, so writers that choose
    the format by extension, like ``cv2.imwrite``, work on it).
    """
    path = Path(path)
    if len(path.name.encode("utf-8", "surrogateescape")) > 255:
        raise OSError(errno.ENAMETOOLONG, "file name longer than 255 bytes", str(path))
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder; give a file name", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    recover(path)
    tmp = temporary_sibling(path, suffix if suffix is not None else (path.suffix or ".tmp"))
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for open()
        os.close(fd)
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _name_the_file(exc, path) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(path: str | os.PathLike, replace=False):
    """Yield a temporary folder beside ``path``; on success it becomes ``path``.

    ``replace``: False refuses an existing ``path``; True replaces it; a callable is called with
    the existing path first and raises if it must not be replaced. Leftovers of interrupted
    earlier writes are tidied first (:func:`recover`).
    """
    path = Path(path)
    if len(path.name.encode("utf-8", "surrogateescape")) > 255:
        raise OSError(errno.ENAMETOOLONG, "file name longer than 255 bytes", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    recover(path)
    if os.path.lexists(path):
        if replace is False:
            raise FileExistsError(errno.EEXIST, "already exists", str(path))
        if callable(replace):
            replace(path)
        if not path.is_dir():
            raise FileExistsError(errno.EEXIST, "exists and is not a folder; refusing to replace it", str(path))
    tmp = temporary_sibling(path)
    try:
        os.mkdir(tmp)  # the umask applies
        yield tmp
        if os.path.lexists(path):
            old = _sibling(path, f"{os.getpid()}{_OLD}")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _name_the_file(exc, path) from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def replace_if_only(*suffixes: str):
    """A ``replace`` check for :func:`atomic_dir`: an existing folder may be replaced only if it
    holds nothing but files ending in ``suffixes`` (an earlier output of the same command), so
    pointing ``--out`` at a folder of other work refuses instead of deleting it."""

    def check(path: Path) -> None:
        others = sorted(e.name for e in Path(path).iterdir() if not (e.is_file() and e.name.endswith(suffixes)))
        if others:
            raise FileExistsError(errno.EEXIST, f"exists and holds more than {'/'.join(suffixes)} files "
                                  f"({', '.join(others[:3])}{'...' if len(others) > 3 else ''}); refusing to replace it: "
                                  "choose a new folder", str(path))

    return check
