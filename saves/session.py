"""A saved session (SPEC §9): everything needed to show an experiment again and to
re-run it, in one ``.hfd`` file.

The file is a zip archive (see :mod:`.container`) of ``manifest.json`` — format,
schema, app version, the map as TOML text, the experiment and its parameters,
the demonstrations' sources and how they form demonstration sets — and arrays:
each demonstration's states, actions and poses, HfDAQL's heuristic of each set,
the per-episode records, the greedy evaluation's, and the poses of each first
episode and of the greedy run. Loading checks every field and runs no code.

Schema 2 added the open choices (Params), demonstration sets and the greedy
evaluation; a schema-1 file loads with their defaults (one set, no evaluation).
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from hfdlab.core import limits
from hfdlab.core.demo_sets import DemoSet
from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, Results
from hfdlab.core.heuristics import coverage_from_params
from hfdlab.core.limits import MAX_DEMONSTRATIONS
from hfdlab.core.params import ALGORITHMS, ENGINES, RECORD_FIELDS, Params
from hfdlab.core.results import TargetError, check_target
from hfdlab.sim.files import size_text
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MAX_MAP_BYTES, MapError, parse_map
from hfdlab.sim.vocabulary import HEADINGS

from .container import Archive, SessionError, write_archive

FORMAT = "hfdlab-session"
SCHEMA = 2
SUFFIX = ".hfd"
MAX_VERSION_CHARS = 100
STEPS, BACKOFFS, SECONDS, TRUNCATED = (RECORD_FIELDS.index(f) for f in
                                       ("steps", "backoffs", "robot_seconds", "truncated"))


class UnsavableSession(SessionError, OSError):
    """A save refused before anything is written: the target cannot take the file, or
    the session would not load back. (An OSError too, as every failed save is.)"""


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

    @property
    def sets(self) -> list[DemoSet]:
        """The demonstration sets: the results' or, without results, all the
        demonstrations as one set."""
        if self.results is not None:
            return self.results.sets
        return [DemoSet(list(self.demonstrations), None, origin="the saved demonstrations")]


def check_save(path: str | Path, session: Session) -> Path:
    """Check, before writing anything (and before a long run, for its target), that
    `session` can be saved to `path` and loaded back: the target is one that
    :func:`hfdlab.core.results.check_target` accepts, and the session passes
    :func:`session_problem`. Raise :class:`UnsavableSession` (one line naming the
    file); return the path."""
    try:
        target = check_target(path)
    except TargetError as exc:
        raise UnsavableSession(str(exc)) from None
    problem = session_problem(session)
    if problem is not None:
        raise UnsavableSession(f"{path}: cannot save this session: {problem}")
    return target


def save_session(path: str | Path, session: Session) -> None:
    """Write `session` atomically to `path`, after :func:`check_save`: nothing is
    written that :func:`load_session` would refuse."""
    check_save(path, session)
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
        "experiment": {f.name: _plain(getattr(exp, f.name)) for f in _EXPERIMENT_FIELDS},
        "params": exp.params.to_dict(),
        "demonstrations": [d.source for d in session.demonstrations],
        # Each set takes the next `demonstrations` of the list above.
        "demo_sets": [{"index": d.index, "origin": d.origin,
                       "demonstrations": len(d.demonstrations)} for d in session.sets],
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
            for d, demo_set in enumerate(r.sets[1:], 1):
                arrays[f"results/heuristics/{d}.npy"] = demo_set.heuristic.astype(np.float64)
        if r.evaluation is not None:
            arrays["results/evaluation.npy"] = r.evaluation.astype(np.float64)
        manifest["results"] = {"paths": [[a, s] for a, s in sorted(r.paths)],
                               "heuristic": r.heuristic is not None,
                               "evaluation": r.evaluation is not None}  # fmt: skip
    if session.greedy is not None:
        arrays["greedy.npy"] = session.greedy.astype(np.float64)
    write_archive(Path(path), manifest, arrays)


def load_session(path: str | Path) -> Session:
    """Read and check a session file; any problem is a :class:`SessionError` naming it.
    Only a regular file is read (never a FIFO or a device), of a bounded size, each
    member once; what loads passes :func:`session_problem`, so the screens can show
    all of it."""
    with Archive(Path(path)) as archive:
        session = _read(archive)
    problem = session_problem(session)
    if problem is not None:
        raise SessionError(f"{path}: {problem}")
    return session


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
    if len(app) > MAX_VERSION_CHARS:
        raise fail(f"'app_version' is longer than {MAX_VERSION_CHARS} characters")

    try:
        lab = Lab.from_map(parse_map(_typed(m, "map", str, fail), f"{archive.path} (its map)"))
    except MapError as exc:
        raise SessionError(str(exc)) from None
    exp = _experiment(m, fail)

    sources = _typed(m, "demonstrations", list, fail)
    if not all(isinstance(s, str) for s in sources):
        raise fail("the demonstrations' sources must be a list of names")
    if len(sources) > MAX_DEMONSTRATIONS:
        raise fail(f"holds {len(sources):,} demonstrations, more than the "
                   f"{MAX_DEMONSTRATIONS:,} a session may")  # fmt: skip
    demos = [_demonstration(archive, n, source) for n, source in enumerate(sources)]
    sets = _sets(m, demos, exp, fail)

    results = None
    if m.get("results") is not None:
        results = _results(archive, lab, exp, sets, _typed(m, "results", dict, fail))
    greedy = None
    if _typed(m, "greedy", bool, fail):
        greedy = archive.array("greedy.npy", "float64", (None, 3))
    return Session(lab, exp, demos, results, greedy, app)


def _migrate(manifest: dict, schema: int, fail) -> dict:
    """Check that an older manifest is of a schema hfdlab wrote. Nothing in it needs
    rewriting: schema 1 lacks the open choices, the demonstration sets and the
    evaluation, and the readers below take each missing key at its default."""
    if schema < 1:
        raise fail(f"schema {schema} is not a schema hfdlab ever wrote")
    return manifest


def _sets(m: dict, demos: list[Demonstration], exp: Experiment, fail) -> list[DemoSet]:
    """The demonstration sets, without their heuristics yet (schema 1: one set)."""
    listed = m.get("demo_sets")
    if listed is None:
        return [DemoSet(demos, None, origin="the saved demonstrations")]
    # With results, one set per block of sessions; without, the lab's demonstrations.
    wanted = exp.demo_sets if m.get("results") is not None else 1
    if not isinstance(listed, list) or len(listed) != wanted:
        raise fail(f"'demo_sets' must list {wanted} demonstration set{'s' * (wanted != 1)}")
    sets, taken = [], 0
    for item in listed:
        if not isinstance(item, dict):
            raise fail("a demonstration set must be a table")
        index, origin = item.get("index"), _typed(item, "origin", str, fail)
        count = _typed(item, "demonstrations", int, fail)
        if index is not None and (not isinstance(index, int) or isinstance(index, bool)
                                  or not 0 <= index <= limits.MAX_SEED):  # fmt: skip
            raise fail("a demonstration set's index must be a whole number ≥ 0 or null")
        if count < 0 or taken + count > len(demos):
            raise fail("the demonstration sets hold more demonstrations than the file")
        origin = "".join(c for c in origin if c.isprintable())[:200]  # it will be printed
        sets.append(DemoSet(demos[taken:taken + count], index, origin=origin))
        taken += count
    if taken != len(demos):
        raise fail("the demonstration sets do not account for every demonstration")
    return sets


def _typed(table: dict, key: str, kind: type, fail):
    value = table.get(key)
    if not isinstance(value, kind) or (kind in (int, float) and isinstance(value, bool)):
        raise fail(f"{key!r} must be {kind.__name__}, not {type(value).__name__}")
    return value


# The experiment's settings in the manifest: every field of Experiment but its Params
# (a table of their own), in the order of the dataclass. Schema 1 had the first six;
# a file that lacks a later one (an older file) takes its default.
_EXPERIMENT_FIELDS = tuple(f for f in fields(Experiment) if f.name != "params")
_SCHEMA_1 = ("algorithms", "episodes", "sessions", "demos", "seed", "engine")


def _plain(value):
    """A setting as JSON holds it (a tuple as a list)."""
    return list(value) if isinstance(value, tuple) else value


def _setting(table: dict, name: str, default, what: str, fail):
    """The value of `name` in `table`, of the type of its default (an int where a float
    is wanted is taken; a bool is never a number), or the default where it is missing."""
    v = table.get(name, default)
    kind = type(default)
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        try:
            v = float(v)
        except OverflowError:
            raise fail(f"{what} {name!r} is out of range") from None
    if not isinstance(v, kind) or (kind is not bool and isinstance(v, bool)):
        raise fail(f"{what} {name!r} must be a {kind.__name__}")
    return v


def _experiment(m: dict, fail) -> Experiment:
    e = _typed(m, "experiment", dict, fail)
    p = _typed(m, "params", dict, fail)
    unknown = sorted(set(p) - set(Params.names()))
    if unknown:
        raise fail(f"unknown parameter {unknown[0]!r}")
    values = {f.name: _setting(p, f.name, f.default, "parameter", fail) for f in fields(Params)}
    settings = {}
    for f in _EXPERIMENT_FIELDS:
        default = f.default if f.default_factory is MISSING else f.default_factory()
        if f.name in _SCHEMA_1:  # every file has these
            kind = list if isinstance(default, tuple) else type(default)
            settings[f.name] = _typed(e, f.name, kind, fail)
        elif f.name == "target_coverage" and e.get(f.name, default) is None:
            settings[f.name] = None  # every demonstration set as it comes
        else:
            settings[f.name] = _setting(e, f.name, default, "experiment", fail)
    if not all(isinstance(a, str) and a in ALGORITHMS for a in settings["algorithms"]):
        raise fail(f"algorithms must be among {', '.join(ALGORITHMS)}")
    if settings["engine"] not in ENGINES:
        raise fail(f"unknown engine {settings['engine']!r}")
    settings["algorithms"] = tuple(settings["algorithms"])
    exp = Experiment(params=Params(**values), **settings)
    try:
        exp.check()
    except ValueError as exc:
        raise fail(f"the experiment is out of range: {_short(exc)}") from None
    return exp


def _short(exc: Exception) -> str:
    """An error's message, cut short (it may quote a number of thousands of digits)."""
    try:
        text = str(exc)
    except ValueError:
        return type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _demonstration(archive: Archive, n: int, source: str) -> Demonstration:
    base = f"demonstrations/{n}"
    states = archive.array(f"{base}/states.npy", "int64", (None,))
    actions = archive.array(f"{base}/actions.npy", "int64", (len(states),))
    poses = archive.array(f"{base}/poses.npy", "float64", (len(states) + 1, 3))
    return Demonstration(states, actions, poses, source)


def _results(archive: Archive, lab: Lab, exp: Experiment, sets: list[DemoSet],
             table: dict) -> Results:  # fmt: skip
    fail = archive.error
    n_alg = len(exp.algorithms)
    records = archive.array("results/records.npy", "float64",
                            (n_alg, exp.runs, exp.episodes, len(RECORD_FIELDS)))  # fmt: skip
    done = archive.array("results/done.npy", "int64", (n_alg, exp.runs))
    if ((done < 0) | (done > exp.episodes)).any():
        raise fail("results/done.npy counts more episodes than the experiment has")
    # Exactly the first episodes that ran have a path, each named once: checked on the
    # manifest before any path is read.
    listed = _typed(table, "paths", list, fail)
    keys = []
    for item in listed:
        ok = (isinstance(item, list) and len(item) == 2
              and all(isinstance(v, int) and not isinstance(v, bool) for v in item))  # fmt: skip
        if not ok or not (0 <= item[0] < n_alg and 0 <= item[1] < exp.sessions):
            raise fail(f"results: {_shown(item)} names no (algorithm, session) of this "
                       f"experiment's first demonstration set")  # fmt: skip
        keys.append((item[0], item[1]))
    if len(set(keys)) != len(keys):
        raise fail("results: a first-episode path is listed twice")
    ran = _first_episodes_that_ran(exp, done)
    if set(keys) != ran:
        extra = sorted(set(keys) - ran)
        if extra:
            a, s = extra[0]
            raise fail(f"results: lists a first episode of {exp.algorithms[a]}, session "
                       f"{s + 1}, which results/done.npy says never ran")  # fmt: skip
        a, s = sorted(ran - set(keys))[0]
        raise fail(f"results: no path for the first episode of {exp.algorithms[a]}, session "
                   f"{s + 1}, which ran")  # fmt: skip
    paths = {(a, s): archive.array(f"results/paths/{a}/{s}.npy", "float64", (None, 3))
             for a, s in keys}  # fmt: skip
    if _typed(table, "heuristic", bool, fail):
        names = ["results/heuristic.npy"] + [f"results/heuristics/{d}.npy"
                                             for d in range(1, len(sets))]  # fmt: skip
        filled = []
        for name, demo_set in zip(names, sets, strict=True):
            h = archive.array(name, "float64", (lab.n_states, 3))
            pairs = [p for d in demo_set.demonstrations for p in d.pairs()]
            # A negative H is refused by session_problem, with the file's name.
            cov = coverage_from_params(lab, h, exp.params, pairs) if (h >= 0).all() else None
            filled.append(DemoSet(demo_set.demonstrations, demo_set.index, h, cov,
                                  demo_set.origin))  # fmt: skip
        sets = filled
    evaluation = None
    if table.get("evaluation", False) is not False:
        if not _typed(table, "evaluation", bool, fail) or not exp.checkpoints:
            raise fail("results: an evaluation without checkpoints")
        evaluation = archive.array("results/evaluation.npy", "float64",
                                   (n_alg, exp.runs, len(exp.checkpoints), exp.eval_episodes,
                                    len(RECORD_FIELDS)))  # fmt: skip
    return Results(exp, records, done, paths, sets, evaluation)


def _first_episodes_that_ran(exp: Experiment, done: np.ndarray) -> set[tuple[int, int]]:
    """(algorithm, run) of every first episode that ran and keeps its path: those of
    the first demonstration set's sessions."""
    return {(int(a), int(s)) for a, s in zip(*np.nonzero(done[:, : exp.sessions] > 0),
                                             strict=True)}  # fmt: skip


def _shown(value: object) -> str:
    """A value from the file as a message quotes it: its repr, cut short."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # an integer too long to print, a deep list
        return "an entry"
    return text if len(text) <= 60 else text[:57] + "..."


# -- what a session must be, to be saved and loaded -------------------------------


def session_problem(session: Session) -> str | None:
    """What would keep `session` from being saved and loaded back and shown whole (one
    line, naming the part), or None. The same checks guard a save and a load: every
    limit of :mod:`hfdlab.core.limits`, and what the screens rely on — at least one
    pose in every track, a heading that moves at most one bin per action (so that
    a path's actions can be read back), a path for exactly the first episodes that
    ran, no record of an episode that did not."""
    lab, exp = session.lab, session.experiment
    try:
        exp.check()
    except ValueError as exc:
        return f"the experiment is out of range: {_short(exc)}"
    if len(session.app_version) > MAX_VERSION_CHARS:
        return f"its app version is longer than {MAX_VERSION_CHARS} characters"
    text = lab.map.to_toml()
    if len(text) > MAX_MAP_BYTES:
        return (f"its map, written as TOML, is longer than the {size_text(MAX_MAP_BYTES)} a map "
                f"may be ({size_text(len(text))})")  # fmt: skip
    problem = _demonstrations_problem(lab, session.demonstrations)
    if problem is None and session.results is not None:
        problem = _results_problem(lab, exp, session.demonstrations, session.results)
    if problem is None and session.greedy is not None:
        problem = _track_problem(lab, "greedy.npy", session.greedy, limits.MAX_GREEDY_POSES + 1)
    return problem


def _demonstrations_problem(lab: Lab, demos: list[Demonstration]) -> str | None:
    if len(demos) > MAX_DEMONSTRATIONS:
        return (f"it holds {len(demos):,} demonstrations, more than the "
                f"{MAX_DEMONSTRATIONS:,} a session may")  # fmt: skip
    actions = sum(len(d.actions) for d in demos)
    if actions > limits.MAX_DEMONSTRATION_ACTIONS:
        return (f"its demonstrations hold {actions:,} actions, more than the "
                f"{limits.MAX_DEMONSTRATION_ACTIONS:,} a session may")  # fmt: skip
    for n, d in enumerate(demos):
        base = f"demonstrations/{n}"
        if not isinstance(d.source, str) or len(d.source) > limits.MAX_SOURCE_CHARS:
            return f"{base}: its source must be a name of at most {limits.MAX_SOURCE_CHARS} " \
                   "characters"
        states, actions, poses = (np.asarray(v) for v in (d.states, d.actions, d.poses))
        if states.ndim != 1 or actions.shape != states.shape or states.dtype.kind not in "iu" \
                or actions.dtype.kind not in "iu":  # fmt: skip
            return f"{base}: states and actions must be two lists of whole numbers, as long"
        if poses.shape != (len(states) + 1, 3):
            return f"{base}/poses.npy must hold one pose more than there are actions"
        problem = _poses_problem(lab, f"{base}/poses.npy", poses)
        if problem:
            return problem
        if ((states < 0) | (states >= lab.n_states)).any():
            return f"{base}/states.npy has a state outside this map's {lab.n_states:,}"
        if ((actions < 0) | (actions > 2)).any():
            return f"{base}/actions.npy has an action other than 0, 1, 2"
    return None


def _poses_problem(lab: Lab, name: str, poses: np.ndarray) -> str | None:
    if poses.dtype.kind != "f" or not np.isfinite(poses).all():
        return f"{name} holds a NaN or infinite number"
    inside = ((poses[:, 0] >= 0) & (poses[:, 0] <= lab.map.width)
              & (poses[:, 1] >= 0) & (poses[:, 1] <= lab.map.height))  # fmt: skip
    if not inside.all():
        return f"{name} has a pose outside the room"
    k = poses[:, 2]
    if not ((k == np.round(k)) & (k >= 0) & (k < HEADINGS)).all():
        return f"{name} has a heading that is not a bin 0-15"
    return None


def _track_problem(lab: Lab, name: str, poses: np.ndarray, most: int) -> str | None:
    """A track whose actions are read back from its headings (a first episode, the
    greedy run): at least one pose, at most `most`, each heading one bin at most
    from the one before."""
    poses = np.asarray(poses)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
        return f"{name} holds no pose (a track starts with one)"
    if len(poses) > most:
        return f"{name} holds {len(poses):,} poses, more than the {most:,} it may"
    problem = _poses_problem(lab, name, poses)
    if problem:
        return problem
    turn = np.diff(poses[:, 2]) % HEADINGS
    if not np.isin(turn, (0, 1, HEADINGS - 1)).all():
        return f"{name} has a heading that jumps more than one bin: its actions cannot be read back"
    return None


def _results_problem(lab: Lab, exp: Experiment, demos: list[Demonstration],
                     r: Results) -> str | None:  # fmt: skip
    if r.experiment != exp:
        return "its results belong to another experiment than the one it holds"
    if not _same_demonstrations(r.demonstrations, demos):
        return "its results were trained on other demonstrations than the ones it holds"
    n_alg = len(exp.algorithms)
    shape = (n_alg, exp.runs, exp.episodes, len(RECORD_FIELDS))
    records, done = np.asarray(r.records), np.asarray(r.done)
    if records.shape != shape or records.dtype.kind != "f" or not np.isfinite(records).all():
        return f"results/records.npy must hold {'×'.join(map(str, shape))} finite numbers"
    if done.shape != shape[:2] or done.dtype.kind not in "iu":
        return f"results/done.npy must hold {n_alg}×{exp.runs} whole numbers"
    if ((done < 0) | (done > exp.episodes)).any():
        return "results/done.npy counts more episodes than the experiment has"
    ran = np.arange(exp.episodes) < done[..., None]  # (algorithms, sessions, episodes)
    if records[~ran].any():
        return "results/records.npy has figures for episodes that results/done.npy says never ran"
    steps = records[..., STEPS][ran]
    if (steps < 1).any() or (steps > exp.params.max_steps).any() or (steps % 1).any():
        return "results/records.npy has a step count that no episode can have"
    flags = records[..., TRUNCATED][ran]
    if not np.isin(flags, (0.0, 1.0)).all() or (steps[flags == 1.0] != exp.params.max_steps).any():
        return "results/records.npy has a truncated flag that no episode can have"
    backoffs = records[..., BACKOFFS][ran]
    if (backoffs < 0).any() or (backoffs > steps).any() or (backoffs % 1).any():
        return "results/records.npy has a back-off count that no episode can have"
    if (records[..., SECONDS][ran] < 0).any():
        return "results/records.npy has a negative robot time"
    keys = set(r.paths)
    expected = _first_episodes_that_ran(exp, done)
    if keys != expected:
        return "its first-episode paths are not exactly those of the first episodes that ran"
    most = limits.first_path_poses(n_alg, exp.sessions, exp.params.max_steps)
    for a, s in sorted(keys):
        name = f"results/paths/{a}/{s}.npy"
        path = r.paths[(a, s)]
        problem = _track_problem(lab, name, path, most)
        if problem:
            return problem
        length = min(int(records[a, s, 0, STEPS]) + 1, most)
        if len(path) != length:
            return (f"{name} holds {len(path):,} poses, but its episode took "
                    f"{int(records[a, s, 0, STEPS]):,} actions")  # fmt: skip
    if len(r.sets) != exp.demo_sets:
        return f"its results must hold {exp.demo_sets} demonstration sets"
    for d, demo_set in enumerate(r.sets):
        name = "results/heuristic.npy" if d == 0 else f"results/heuristics/{d}.npy"
        if (demo_set.heuristic is not None) != ("hfdaql" in exp.algorithms):
            return "its results must hold HfDAQL's heuristic if, and only if, HfDAQL ran"
        if demo_set.heuristic is not None:
            h = np.asarray(demo_set.heuristic)
            if h.shape != (lab.n_states, 3) or h.dtype.kind != "f" or not np.isfinite(h).all():
                return f"{name} must hold {lab.n_states:,}×3 finite numbers"
            if (h < 0).any():
                return f"{name} holds a negative heuristic"
    if (r.evaluation is not None) and not exp.checkpoints:
        return "its results hold a greedy evaluation without checkpoints"
    if r.evaluation is not None:
        ev = np.asarray(r.evaluation)
        want = (n_alg, exp.runs, len(exp.checkpoints), exp.eval_episodes, len(RECORD_FIELDS))
        if ev.shape != want or ev.dtype.kind != "f" or not np.isfinite(ev).all():
            return f"results/evaluation.npy must hold {'×'.join(map(str, want))} finite numbers"
    return None


def _same_demonstrations(a: list[Demonstration], b: list[Demonstration]) -> bool:
    return len(a) == len(b) and all(
        x is y or (x.source == y.source and np.array_equal(x.states, y.states)
                   and np.array_equal(x.actions, y.actions) and np.array_equal(x.poses, y.poses))
        for x, y in zip(a, b, strict=True)
    )  # fmt: skip
