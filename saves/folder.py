"""A save folder that nothing leaves: where a served lab (``hfdlab serve``) may write
and read session files, whatever path its dialog is given."""

from __future__ import annotations

import os
from pathlib import Path


class OutsideFolder(ValueError):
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
