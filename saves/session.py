"""A saved session (SPEC §9): everything needed to show an experiment again and to
re-run it, in one ``.hfd`` file.

The file is a zip archive (see :mod:`.container`) of ``manifest.json`` — format,
schema, app version, the map as TOML text, the experiment and its parameters,
the demonstrations' sources — and arrays: each demonstration's states, actions
and poses, HfDAQL's heuristic, the per-episode records, and the poses of each
first episode and of the greedy run. Loading checks every field and runs no code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, Results
from hfdlab.core.heuristics import coverage
from hfdlab.core.params import ALGORITHMS, ENGINES, RECORD_FIELDS, Params
from hfdlab.sim.engine import HEADINGS
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MapError, parse_map

from .container import Archive, SessionError, write_archive

FORMAT = "hfdlab-session"
SCHEMA = 1
SUFFIX = ".hfd"
MAX_DEMONSTRATIONS = 1_000


def app_version() -> str:
    try:
        return version("hfdlab")
    except PackageNotFoundError:
        return "unknown"


@dataclass
class Session:
    """A lab, its demonstrations and heuristic, and the results of an experiment (if
    one ran), plus the greedy run's poses if one was watched."""

    lab: Lab
    experiment: Experiment
    demonstrations: list[Demonstration] = field(default_factory=list)
    results: Results | None = None
    greedy: np.ndarray | None = None  # (n, 3) poses x, y, k
    app_version: str = field(default_factory=app_version)

    @classmethod
    def from_results(cls, lab: Lab, results: Results) -> Session:
        return cls(lab, results.experiment, list(results.demonstrations), results)


def save_session(path: str | Path, session: Session) -> None:
    """Write `session` atomically to `path`."""
    exp = session.experiment
    arrays: dict[str, np.ndarray] = {}
    for n, demo in enumerate(session.demonstrations):
        arrays[f"demonstrations/{n}/states.npy"] = demo.states.astype(np.int64)
        arrays[f"demonstrations/{n}/actions.npy"] = demo.actions.astype(np.int64)
        arrays[f"demonstrations/{n}/poses.npy"] = demo.poses.astype(np.float64)
    manifest = {
        "format": FORMAT,
        "schema": SCHEMA,
        "app_version": session.app_version,
        "map": session.lab.map.to_toml(),
        "experiment": {
            "algorithms": list(exp.algorithms), "episodes": exp.episodes,
            "sessions": exp.sessions, "demos": exp.demos, "seed": exp.seed,
            "engine": exp.engine,
        },  # fmt: skip
        "params": exp.params.to_dict(),
        "demonstrations": [d.source for d in session.demonstrations],
        "results": None,
        "greedy": session.greedy is not None,
    }
    r = session.results
    if r is not None:
        arrays["results/records.npy"] = r.records.astype(np.float64)
        arrays["results/done.npy"] = r.done.astype(np.int64)
        for (a, s), path_poses in sorted(r.paths.items()):
            arrays[f"results/paths/{a}/{s}.npy"] = path_poses.astype(np.float64)
        if r.heuristic is not None:
            arrays["results/heuristic.npy"] = r.heuristic.astype(np.float64)
        manifest["results"] = {"paths": [[a, s] for a, s in sorted(r.paths)],
                               "heuristic": r.heuristic is not None}  # fmt: skip
    if session.greedy is not None:
        arrays["greedy.npy"] = session.greedy.astype(np.float64)
    write_archive(Path(path), manifest, arrays)


def load_session(path: str | Path) -> Session:
    """Read and check a session file; any problem is a :class:`SessionError` naming it."""
    with Archive(Path(path)) as archive:
        return _read(archive)


def _read(archive: Archive) -> Session:
    fail = archive.error
    m = archive.manifest()
    if m.get("format") != FORMAT:
        raise fail("not an hfdlab session (wrong format mark)")
    schema = m.get("schema")
    if not isinstance(schema, int) or isinstance(schema, bool):
        raise fail("the schema version is missing")
    if schema > SCHEMA:
        raise fail(f"written by a newer hfdlab (schema {schema}, this one reads up to {SCHEMA})")
    m = _migrate(m, schema, fail)
    app = _typed(m, "app_version", str, fail)

    try:
        lab = Lab.from_map(parse_map(_typed(m, "map", str, fail), f"{archive.path} (its map)"))
    except MapError as exc:
        raise SessionError(str(exc)) from None
    exp = _experiment(m, fail)

    sources = _typed(m, "demonstrations", list, fail)
    if len(sources) > MAX_DEMONSTRATIONS or not all(isinstance(s, str) for s in sources):
        raise fail("the demonstrations' sources must be a list of names")
    demos = [_demonstration(archive, lab, n, source) for n, source in enumerate(sources)]

    results = None
    if m.get("results") is not None:
        results = _results(archive, lab, exp, demos, _typed(m, "results", dict, fail))
    greedy = None
    if _typed(m, "greedy", bool, fail):
        greedy = _poses(archive, lab, "greedy.npy")
    return Session(lab, exp, demos, results, greedy, app)


def _migrate(manifest: dict, schema: int, fail) -> dict:
    """Bring an older manifest up to SCHEMA (schema 1 is the first; none are older)."""
    if schema < 1:
        raise fail(f"schema {schema} is not a schema hfdlab ever wrote")
    return manifest


def _typed(table: dict, key: str, kind: type, fail):
    value = table.get(key)
    if not isinstance(value, kind) or (kind in (int, float) and isinstance(value, bool)):
        raise fail(f"{key!r} must be {kind.__name__}, not {type(value).__name__}")
    return value


def _experiment(m: dict, fail) -> Experiment:
    e = _typed(m, "experiment", dict, fail)
    p = _typed(m, "params", dict, fail)
    unknown = sorted(set(p) - set(Params.names()))
    if unknown:
        raise fail(f"unknown parameter {unknown[0]!r}")
    values = {}
    for name in Params.names():
        default = getattr(Params(), name)
        kind = int if isinstance(default, int) else float
        v = p.get(name, default)
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or isinstance(v, bool):
            raise fail(f"parameter {name!r} must be a {kind.__name__}")
        values[name] = v
    algorithms = _typed(e, "algorithms", list, fail)
    if not all(isinstance(a, str) and a in ALGORITHMS for a in algorithms):
        raise fail(f"algorithms must be among {', '.join(ALGORITHMS)}")
    engine = _typed(e, "engine", str, fail)
    if engine not in ENGINES:
        raise fail(f"unknown engine {engine!r}")
    exp = Experiment(
        tuple(algorithms), _typed(e, "episodes", int, fail), _typed(e, "sessions", int, fail),
        _typed(e, "demos", int, fail), _typed(e, "seed", int, fail), engine, Params(**values),
    )  # fmt: skip
    try:
        exp.check()
    except ValueError as exc:
        raise fail(f"the experiment is out of range: {exc}") from None
    return exp


def _poses(archive: Archive, lab: Lab, name: str) -> np.ndarray:
    poses = archive.array(name, "float64", (None, 3))
    inside = ((poses[:, 0] >= 0) & (poses[:, 0] <= lab.map.width)
              & (poses[:, 1] >= 0) & (poses[:, 1] <= lab.map.height))  # fmt: skip
    if not inside.all():
        raise archive.error(f"{name} has a pose outside the room")
    k = poses[:, 2]
    if not ((k == np.round(k)) & (k >= 0) & (k < HEADINGS)).all():
        raise archive.error(f"{name} has a heading that is not a bin 0-15")
    return poses


def _demonstration(archive: Archive, lab: Lab, n: int, source: str) -> Demonstration:
    base = f"demonstrations/{n}"
    states = archive.array(f"{base}/states.npy", "int64", (None,))
    actions = archive.array(f"{base}/actions.npy", "int64", (len(states),))
    poses = _poses(archive, lab, f"{base}/poses.npy")
    if len(poses) != len(states) + 1:
        raise archive.error(f"{base}/poses.npy must hold one pose more than there are actions")
    if ((states < 0) | (states >= lab.n_states)).any():
        raise archive.error(f"{base}/states.npy has a state outside this map's "
                            f"{lab.n_states:,}")  # fmt: skip
    if ((actions < 0) | (actions > 2)).any():
        raise archive.error(f"{base}/actions.npy has an action other than 0, 1, 2")
    return Demonstration(states, actions, poses, source)


def _results(archive: Archive, lab: Lab, exp: Experiment, demos: list[Demonstration],
             table: dict) -> Results:  # fmt: skip
    fail = archive.error
    n_alg = len(exp.algorithms)
    records = archive.array("results/records.npy", "float64",
                            (n_alg, exp.sessions, exp.episodes, len(RECORD_FIELDS)))  # fmt: skip
    done = archive.array("results/done.npy", "int64", (n_alg, exp.sessions))
    if ((done < 0) | (done > exp.episodes)).any():
        raise fail("results/done.npy counts more episodes than the experiment has")
    steps = records[..., RECORD_FIELDS.index("steps")]
    if (steps < 0).any() or (steps > exp.params.max_steps).any() or (steps % 1).any():
        raise fail("results/records.npy has a step count that no episode can have")
    flags = records[..., RECORD_FIELDS.index("truncated")]
    if not np.isin(flags, (0.0, 1.0)).all():
        raise fail("results/records.npy has a truncated flag other than 0 or 1")
    listed = _typed(table, "paths", list, fail)
    paths = {}
    for item in listed:
        ok = (isinstance(item, list) and len(item) == 2
              and all(isinstance(v, int) and not isinstance(v, bool) for v in item))  # fmt: skip
        if not ok or not (0 <= item[0] < n_alg and 0 <= item[1] < exp.sessions):
            raise fail(f"results: {item!r} names no (algorithm, session) of this experiment")
        a, s = item
        paths[(a, s)] = _poses(archive, lab, f"results/paths/{a}/{s}.npy")
    heuristic = None
    if _typed(table, "heuristic", bool, fail):
        heuristic = archive.array("results/heuristic.npy", "float64", (lab.n_states, 3))
        if (heuristic < 0).any():
            raise fail("results/heuristic.npy holds a negative heuristic")
    cov = coverage(lab, heuristic) if heuristic is not None else None
    return Results(exp, records, done, paths, demos, heuristic, cov)
