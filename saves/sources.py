"""Demonstrations from a source string, e.g. ``hfdlab train --demos-from SOURCE``.

A small dispatcher: ``scheme:rest`` goes to the loader of that scheme in LOADERS, and
anything else is a saved session (``FILE.hfd``), whose demonstrations are taken if it
was saved on the same map. A problem is one :class:`SourceError` line.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from hfdlab.core.demonstrations import Demonstration
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import Map

from .container import SessionError


class SourceError(ValueError):
    """A source of demonstrations that cannot be used; the message names it."""


Loader = Callable[[str, Lab], list[Demonstration]]
# scheme → loader of what follows "scheme:"; a session file needs no scheme.
LOADERS: dict[str, Loader] = {}
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]+")  # two letters at least: "C:" is a drive


def demonstrations_from(spec: str, lab: Lab) -> list[Demonstration]:
    """The demonstrations that `spec` names, for `lab`."""
    scheme, colon, rest = spec.partition(":")
    if colon and scheme in LOADERS:
        return LOADERS[scheme](rest, lab)
    if colon and _SCHEME.fullmatch(scheme) and not Path(spec).exists():
        known = ", ".join(f"{name}:..." for name in LOADERS)
        raise SourceError(f"{spec}: unknown source {scheme!r} (give a session file FILE.hfd"
                          f"{', or ' + known if known else ''})")  # fmt: skip
    return from_session(spec, lab)


def same_room(a: Map, b: Map) -> bool:
    """The same geometry (size, cells, goal, obstacles in any order); names may differ."""

    def box(r) -> tuple[float, float, float, float]:
        return (r.x0, r.x1, r.y0, r.y1)

    return ((a.width, a.height, a.cell, box(a.goal)) == (b.width, b.height, b.cell, box(b.goal))
            and sorted(map(box, a.obstacles)) == sorted(map(box, b.obstacles)))  # fmt: skip


def from_session(path: str, lab: Lab) -> list[Demonstration]:
    """A saved session's demonstrations (every set's, set after set)."""
    from .session import load_session

    try:
        session = load_session(path)
    except SessionError as exc:
        raise SourceError(str(exc)) from None
    if not same_room(session.lab.map, lab.map):
        raise SourceError(f"{path}: its demonstrations were made on another map "
                          f"({_printable(session.lab.map.name)!r}, not "
                          f"{_printable(lab.map.name)!r})")  # fmt: skip
    if not session.demonstrations:
        raise SourceError(f"{path}: the session holds no demonstrations")
    return list(session.demonstrations)


def _printable(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)[:80]
