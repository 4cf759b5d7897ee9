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

from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from hfdlab.core.demo_sets import DemoSet
from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, Results
from hfdlab.core.heuristics import coverage_from_params
from hfdlab.core.params import ALGORITHMS, ENGINES, RECORD_FIELDS, Params
from hfdlab.sim.engine import HEADINGS
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MapError, parse_map

from .container import Archive, SessionError, write_archive

FORMAT = "hfdlab-session"
SCHEMA = 2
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

    @property
    def sets(self) -> list[DemoSet]:
        """The demonstration sets: the results' or, without results, all the
        demonstrations as one set."""
        if self.results is not None:
            return self.results.sets
        return [DemoSet(list(self.demonstrations), None, origin="the saved demonstrations")]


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
            "engine": exp.engine, "demo_sets": exp.demo_sets,
            "target_coverage": exp.target_coverage, "coverage_tolerance": exp.coverage_tolerance,
            "eval_every": exp.eval_every, "eval_episodes": exp.eval_episodes,
            "eval_max_steps": exp.eval_max_steps,
        },  # fmt: skip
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
    sets = _sets(m, demos, exp, fail)

    results = None
    if m.get("results") is not None:
        results = _results(archive, lab, exp, sets, _typed(m, "results", dict, fail))
    greedy = None
    if _typed(m, "greedy", bool, fail):
        greedy = _poses(archive, lab, "greedy.npy")
    return Session(lab, exp, demos, results, greedy, app)


def _migrate(manifest: dict, schema: int, fail) -> dict:
    """Bring an older manifest up to SCHEMA. Schema 1 lacks the open choices, the
    demonstration sets and the evaluation: every missing key takes its default."""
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
                                  or index < 0):  # fmt: skip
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


def _experiment(m: dict, fail) -> Experiment:
    e = _typed(m, "experiment", dict, fail)
    p = _typed(m, "params", dict, fail)
    unknown = sorted(set(p) - set(Params.names()))
    if unknown:
        raise fail(f"unknown parameter {unknown[0]!r}")
    values = {}
    for name in Params.names():
        default = getattr(Params(), name)  # a key the file lacks (an older one) takes it
        kind = type(default)
        v = p.get(name, default)
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or (kind is not bool and isinstance(v, bool)):
            raise fail(f"parameter {name!r} must be a {kind.__name__}")
        values[name] = v
    algorithms = _typed(e, "algorithms", list, fail)
    if not all(isinstance(a, str) and a in ALGORITHMS for a in algorithms):
        raise fail(f"algorithms must be among {', '.join(ALGORITHMS)}")
    engine = _typed(e, "engine", str, fail)
    if engine not in ENGINES:
        raise fail(f"unknown engine {engine!r}")
    optional = {}
    for name in ("demo_sets", "coverage_tolerance", "eval_every", "eval_episodes",
                 "eval_max_steps", "target_coverage"):  # fmt: skip
        default = getattr(Experiment(), name)
        if name not in e:
            continue
        v = e[name]
        if name == "target_coverage" and v is None:
            optional[name] = None
            continue
        kind = float if isinstance(default, float) else int
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or isinstance(v, bool):
            raise fail(f"experiment {name!r} must be a {kind.__name__}")
        optional[name] = v
    exp = Experiment(
        tuple(algorithms), _typed(e, "episodes", int, fail), _typed(e, "sessions", int, fail),
        _typed(e, "demos", int, fail), _typed(e, "seed", int, fail), engine, Params(**values),
        **optional,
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


def _results(archive: Archive, lab: Lab, exp: Experiment, sets: list[DemoSet],
             table: dict) -> Results:  # fmt: skip
    fail = archive.error
    n_alg = len(exp.algorithms)
    records = archive.array("results/records.npy", "float64",
                            (n_alg, exp.runs, exp.episodes, len(RECORD_FIELDS)))  # fmt: skip
    done = archive.array("results/done.npy", "int64", (n_alg, exp.runs))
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
        if not ok or not (0 <= item[0] < n_alg and 0 <= item[1] < exp.runs):
            raise fail(f"results: {item!r} names no (algorithm, session) of this experiment")
        a, s = item
        paths[(a, s)] = _poses(archive, lab, f"results/paths/{a}/{s}.npy")
    if _typed(table, "heuristic", bool, fail):
        names = ["results/heuristic.npy"] + [f"results/heuristics/{d}.npy"
                                             for d in range(1, len(sets))]  # fmt: skip
        filled = []
        for name, demo_set in zip(names, sets, strict=True):
            h = archive.array(name, "float64", (lab.n_states, 3))
            if (h < 0).any():
                raise fail(f"{name} holds a negative heuristic")
            pairs = [p for d in demo_set.demonstrations for p in d.pairs()]
            filled.append(DemoSet(demo_set.demonstrations, demo_set.index, h,
                                  coverage_from_params(lab, h, exp.params, pairs),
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
