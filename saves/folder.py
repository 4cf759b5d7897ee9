"""Where the app saves and opens sessions: the rules for the path a dialog is given.

The terminal's lab saves and opens wherever its user says. A served lab (``hfdlab
serve``) has a save folder and nothing leaves it: every path is read inside it, with
``..`` and every symbolic link followed, and one that leads out is refused. A served
tab also keeps its autosaves there, in :data:`AUTOSAVE_FOLDER`. A refused path is one
line naming it and what is wrong (:class:`PathRefused`). Pure path rules: nothing here
writes, and nothing asks the user.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

DEFAULT_SESSION = "session.hfd"  # what a save offers first, with no file saved or opened
SUFFIX = ".hfd"  # given to a file saved without a suffix
AUTOSAVE_FOLDER = ".autosave"  # in a save folder: where a served tab keeps its unsaved work


class PathRefused(ValueError):
    """A dialog's path that names no session file to save or open here; its message is
    one line naming the path."""


class OutsideFolder(PathRefused):
    """A path that leads out of the save folder (or is no usable path at all)."""


def inside(folder: str | Path, path: str | Path) -> Path:
    """`path`, read relative to `folder` (an absolute one as it is), with ``..`` and every
    symbolic link followed: that real path if it lies inside `folder`, else
    :class:`OutsideFolder`. The folder itself is no file, and a link that leads out
    (even one whose target does not exist yet) is out."""
    root = Path(os.path.realpath(folder))
    try:
        real = Path(os.path.realpath(root / path))
    except (ValueError, OSError) as exc:  # an embedded NUL, a loop of links
        raise OutsideFolder(f"{path!s}: not a usable file name ({exc})") from None
    if real == root or not real.is_relative_to(root):
        raise OutsideFolder(f"{path!s}: outside the save folder; this lab saves and opens "
                            "files in its save folder only")  # fmt: skip
    return real


@dataclass(frozen=True)
class SaveFolder:
    """The place an app saves and opens sessions: `root`, a served lab's save folder
    (resolved), or None for the terminal's lab, which may use any path."""

    root: Path | None = None

    @classmethod
    def of(cls, save_dir: str | Path | None) -> SaveFolder:
        return cls(None if save_dir is None else Path(save_dir).resolve())

    @property
    def autosaves(self) -> Path | None:
        """Where a served tab autosaves: :data:`AUTOSAVE_FOLDER` in the save folder."""
        return None if self.root is None else self.root / AUTOSAVE_FOLDER

    def file(self, answer: str, *, saving: bool) -> Path:
        """The file a dialog's `answer` names: ``~`` expanded, and a file to save given
        :data:`SUFFIX` when it has none; in a save folder, its real path there.
        :class:`PathRefused` for a name that ends in a folder (``dir/``, ``.``, ``..``,
        none at all), holds a NUL, starts at the home of no user (``~nobody/``), or
        (:class:`OutsideFolder`) leads out of the folder."""
        if saving and answer.endswith(("/", os.sep)):
            raise PathRefused(f"{answer}: names a folder, not a file")
        if "\x00" in answer:
            raise PathRefused(f"{answer!r}: not a usable file name")
        try:
            path = Path(answer).expanduser()
        except RuntimeError:  # ~name of no user here: pathlib cannot find the home
            raise PathRefused(f"{answer}: names the home folder of no user here") from None
        if path.name in ("", ".", ".."):
            raise PathRefused(f"{answer}: is a folder, not a file")
        if saving and not path.suffix:
            path = path.with_suffix(SUFFIX)
        return path if self.root is None else inside(self.root, path)

    def default(self, last: Path | None) -> str:
        """What the save and open dialogs offer: `last` (the file last saved or opened),
        else :data:`DEFAULT_SESSION`; in a save folder, named within it (a session a
        served lab started with may lie elsewhere: then its name in the save folder)."""
        path = last or Path(DEFAULT_SESSION)
        if self.root is None:
            return str(path)
        try:
            return str(inside(self.root, path).relative_to(self.root))
        except OutsideFolder:
            return path.name

    def shown(self, path: Path) -> str:
        """A session file as the user is told of it: in a save folder, relative to it."""
        if self.root is not None and path.is_relative_to(self.root):
            return str(path.relative_to(self.root))
        return str(path)
