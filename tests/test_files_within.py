"""Reading inside a folder one received follows no link out of it and opens no FIFO."""

import os

import pytest

from hfdlab.sim.files import (
    NotARegularFile,
    OutsideTheFolder,
    check_tree,
    open_dir_within,
    read_within,
)


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "f").write_text("inside")
    os.symlink("/etc", tmp_path / "b")
    os.symlink("/etc/passwd", tmp_path / "a" / "l")
    os.mkfifo(tmp_path / "a" / "p")
    return tmp_path


def test_a_file_inside_is_read_and_links_anywhere_on_the_way_are_refused(folder):
    assert read_within(folder, "a/f", 100) == b"inside"
    for relative in ("b/passwd", "a/l", "../a/f", "/etc/passwd"):
        with pytest.raises(OutsideTheFolder):
            read_within(folder, relative, 100)


def test_a_fifo_is_refused_without_blocking_and_a_file_over_its_bound_unread(folder):
    with pytest.raises(NotARegularFile, match="FIFO"):
        read_within(folder, "a/p", 100)
    with pytest.raises(NotARegularFile, match="larger"):
        read_within(folder, "a/f", 3)


def test_folders_are_made_inside_and_never_through_a_link(folder):
    os.close(open_dir_within(folder, "c/d", create=True))
    assert (folder / "c" / "d").is_dir()
    with pytest.raises(OutsideTheFolder, match="b is a symbolic link"):
        open_dir_within(folder, "b/new", create=True)
    assert not os.path.exists("/etc/new")


def test_a_tree_with_a_link_or_a_fifo_is_named(folder):
    with pytest.raises(OutsideTheFolder):
        check_tree(folder)
    os.unlink(folder / "b")
    os.unlink(folder / "a" / "l")
    with pytest.raises(NotARegularFile, match="a/p is a FIFO"):
        check_tree(folder)
