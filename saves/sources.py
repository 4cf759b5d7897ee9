"""Where HfDAQL's demonstrations can come from, named by one string: a saved session
(``FILE.hfd``) or a Minari dataset (``minari:DATASET_ID``, under Minari's root).

A small dispatcher: ``scheme:rest`` goes to the loader of its scheme, anything else is
a session file; an unknown scheme is one line. A source that cannot be used raises
SessionError or DatasetError, one line each, naming it."""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.params import Experiment
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import same_room

from .container import SessionError

if TYPE_CHECKING:
    from .session import Session

MINARI = "minari:"
SCHEMES = ("minari",)  # every scheme demonstrations_from knows
# A scheme is two letters at least ("C:" is a drive, not a scheme).
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]+")


def demonstrations_from(spec: str, lab: Lab) -> list[Demonstration]:
    """The demonstrations that `spec` names, checked against `lab`'s map. A session file
    that cannot be used raises SessionError, a dataset DatasetError (one line each)."""
    if spec.startswith(MINARI):
        from .minari import load_dataset_demonstrations

        return load_dataset_demonstrations(spec[len(MINARI):], lab)
    scheme, colon, _ = spec.partition(":")
    if colon and _SCHEME.fullmatch(scheme) and not Path(spec).exists():
        raise SessionError(f"{spec}: unknown source {scheme!r} (give a session file FILE.hfd "
                           f"or {', '.join(f'{s}:...' for s in SCHEMES)})")  # fmt: skip
    from .session import load_session

    session = load_session(spec)
    if not same_room(session.lab.map, lab.map):
        raise SessionError(f"{spec}: recorded on another map ({session.lab.map.name}), not on "
                           f"this lab's ({lab.map.name}); give that map with --map")  # fmt: skip
    if not session.demonstrations:
        raise SessionError(f"{spec}: holds no demonstrations")
    return session.demonstrations


def session_from(spec: str, experiment: Experiment) -> Session:
    """What the app opens: a session file as it was saved, or a Minari dataset as a
    session of its own map whose demonstrations are its episodes, with `experiment`
    (the app's protocol, seed and parameters) and no results."""
    from .session import Session, load_session

    if not spec.startswith(MINARI):
        return load_session(spec)
    from .minari import load_dataset

    lab, demonstrations = load_dataset(spec[len(MINARI):])  # one reading: the map and all
    return Session(lab, experiment, demonstrations)
