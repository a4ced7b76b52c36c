"""Atomic outputs: temporary siblings renamed into place, leftovers of interrupted writes tidied."""

import errno
import os
import subprocess
import sys

import pytest

from classifiers.atomic_files import atomic_dir, atomic_path, recover, replace_if_only, temporary_sibling


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.mark.parametrize("length", [245, 250, 255])
def test_legal_names_of_245_to_255_characters_work(tmp_path, length):
    target = tmp_path / ("n" * (length - 4) + ".csv")
    with atomic_path(target) as tmp:
        assert len(tmp.name) <= 255 and tmp.name.endswith(".csv")
        tmp.write_text("a,b\n")
    assert target.read_text() == "a,b\n"
    folder = tmp_path / ("d" * length)
    with atomic_dir(folder) as tmp:
        (tmp / "x").write_text("1")
    with atomic_dir(folder, replace=True) as tmp:
        (tmp / "y").write_text("2")
    assert sorted(p.name for p in folder.iterdir()) == ["y"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([target.name, folder.name])
    with pytest.raises(OSError, match="longer than 255 bytes"):
        with atomic_path(tmp_path / ("n" * 256)):
            pass


def test_leftovers_of_killed_processes_are_removed_and_live_ones_kept(tmp_path):
    target = tmp_path / "out.csv"
    dead, live = _dead_pid(), os.getppid()
    stale = tmp_path / f".out.csv.{dead}-abc123.partial.csv"
    stale.write_text("half")
    stale_dir = tmp_path / f".out.csv.{dead}-def456.partial"
    stale_dir.mkdir()
    busy = tmp_path / f".out.csv.{live}-abc123.partial.csv"  # another process still writing
    busy.write_text("in progress")
    other = tmp_path / f".out.csv.b.{dead}-abc123.partial"  # another destination's ('out.csv.b')
    other.write_text("not ours")
    with atomic_path(target) as tmp:
        tmp.write_text("done")
    assert not stale.exists() and not stale_dir.exists() and busy.exists() and other.exists()


def test_a_replace_killed_between_its_two_renames_is_restored(tmp_path):
    target = tmp_path / "log"
    dead = _dead_pid()
    aside = tmp_path / f".log.{dead}.old"
    aside.mkdir()
    (aside / "manifest.json").write_text("{}")
    assert "restored from" in recover(target)
    assert (target / "manifest.json").read_text() == "{}" and not aside.exists()
    legacy = tmp_path / f".log.old-{dead}"  # the log writer's earlier naming, with the swap completed
    legacy.mkdir()
    assert recover(target) is None and not legacy.exists() and target.is_dir()


def test_replace_if_only_protects_folders_of_other_work(tmp_path):
    out = tmp_path / "predictions"
    out.mkdir()
    (out / "a.png").write_bytes(b"x")
    (out / "a.npy").write_bytes(b"x")
    with atomic_dir(out, replace=replace_if_only(".png", ".npy")) as tmp:
        (tmp / "b.png").write_bytes(b"y")
    assert [p.name for p in out.iterdir()] == ["b.png"]
    (out / "thesis.tex").write_text("years of work")
    with pytest.raises(FileExistsError, match="thesis.tex"):
        with atomic_dir(out, replace=replace_if_only(".png", ".npy")):
            pass
    assert (out / "thesis.tex").exists()


def test_errors_inside_the_block_leave_nothing_and_a_full_disk_names_the_file(tmp_path):
    target = tmp_path / "model.npz"
    with pytest.raises(OSError) as info:
        with atomic_path(target):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as a write() on a full disk raises
    assert info.value.filename == str(target) and info.value.errno == errno.ENOSPC
    with pytest.raises(KeyboardInterrupt):
        with atomic_dir(tmp_path / "folder") as tmp:
            (tmp / "x").write_text("1")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_the_usual_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "f.txt") as tmp:
            tmp.write_text("x")
        with atomic_dir(tmp_path / "d"):
            pass
    finally:
        os.umask(mask)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o755
    assert temporary_sibling(tmp_path / "f.txt", ".txt").name.startswith(".f.txt.")

