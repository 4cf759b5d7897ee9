"""Writing, deleting and locking inside a folder one received: nothing lands or
vanishes outside it through a link, and a write is whole or not there."""

import os
import subprocess
import sys

import pytest

from hfdlab.sim.files import (
    FolderInUse,
    NotARegularFile,
    OutsideTheFolder,
    list_within,
    lock_within,
    unlink_within,
    unlock,
    write_within,
)


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "inside").mkdir()
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "f").write_text("theirs")
    os.symlink(tmp_path / "outside", tmp_path / "inside" / "out")
    os.symlink(tmp_path / "outside" / "f", tmp_path / "inside" / "f")
    return tmp_path


def test_a_write_through_a_linked_folder_is_refused_and_a_linked_file_replaced(folder):
    inside = folder / "inside"
    with pytest.raises(OutsideTheFolder, match="out is a symbolic link"):
        write_within(inside, "out/new", lambda f: f.write(b"x"), create=True)
    write_within(inside, "f", lambda f: f.write(b"mine"))
    assert (folder / "outside" / "f").read_text() == "theirs"  # the link was replaced
    assert not (inside / "f").is_symlink() and (inside / "f").read_bytes() == b"mine"
    assert sorted(os.listdir(folder / "outside")) == ["f"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary_one(folder):
    inside = folder / "inside"
    write_within(inside, "a/b", lambda f: f.write(b"old"), create=True)

    def fail(f):
        f.write(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        write_within(inside, "a/b", fail)
    assert (inside / "a" / "b").read_bytes() == b"old"
    assert os.listdir(inside / "a") == ["b"]


def test_unlink_removes_a_link_never_what_it_names_and_lists_kinds(folder):
    inside = folder / "inside"
    kinds = list_within(inside)
    assert set(kinds) == {"out", "f"}
    unlink_within(inside, "f")
    assert (folder / "outside" / "f").exists()
    with pytest.raises(OutsideTheFolder):
        unlink_within(inside, "out/f")
    assert (folder / "outside" / "f").exists()
    with pytest.raises(NotARegularFile, match="more than 0"):
        list_within(inside, max_entries=0)


_HOLD = "import sys; from hfdlab.sim.files import lock_within; lock_within(sys.argv[1], 'l'); " \
        "print('held', flush=True); sys.stdin.read()"


def test_a_lock_held_elsewhere_says_by_whom_and_frees_when_released(folder):
    inside = folder / "inside"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(inside)], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(FolderInUse) as info:
            lock_within(inside, "l")
        assert info.value.holder == str(holder.pid)
    finally:
        holder.communicate("", timeout=30)
    fd = lock_within(inside, "l")  # its process ended: the lock went with it
    unlock(fd)
    os.unlink(inside / "l")
    os.mkfifo(inside / "l")
    with pytest.raises(NotARegularFile, match="FIFO"):
        lock_within(inside, "l")
