"""Sweeps: many protocols at once (issue 14).

A sweep is a set of *points* (an assignment of values to some parameters: a grid's
Cartesian product, or a preset's union of such grids) crossed with demonstration
sets. Every point runs the protocol of its :class:`Experiment` with the same seed
and the same demonstrations, so the points meet the same start poses, exploration
streams and teacher (common random numbers: a difference between two points is the
parameters', not luck's).

The demonstration sets are those ``hfdlab train --demo-sets N`` takes for the
protocol (:mod:`.demo_sets`: the first N teacher sets whose coverage lies within the
target, 64 ± 2 % by default, chosen at the protocol's parameters); a point spreads
them with its own parameters (as ``hfdlab reproduce`` measures an open choice), and
one that changes the number of demonstrations takes that many. Demonstration set m
is run m of the protocol's runs m·sessions … (m + 1)·sessions - 1, with their seeds,
so a sweep's point holds exactly the records of ``hfdlab train --demo-sets N`` at its
values, and the same statistics (:mod:`.stats`) give the same numbers.

The unit of work and of storage is a *cell*: one algorithm's sessions of one
demonstration set at one point (the baselines' too: their sessions of set m are the
runs that HfDAQL's runs of set m pair with), run by the same
:func:`~hfdlab.core.experiment.run_experiment` as ``hfdlab train``. An algorithm
depends only on some parameters (Q-learning not on τ, η or the radius; HAQL not on
the demonstrations), so the cells of points that differ only elsewhere are one
cell, run once: a sweep over HfDAQL's parameters trains its baselines once per set.

This module is plain data: the sweep, its cells and their definition; it imports
nothing compiled, so the command line can check a sweep before loading numba.
:func:`run_cell` runs one cell in a worker process (of the local pool or of a Dask
cluster), loading the engine there. What a store has left to run, and in which order,
is :mod:`.sweep_plan`.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

from hfdlab.sim.maps import Map, parse_map

from .params import ALGORITHMS, ENGINES, Experiment, Params
from .params import OPEN_CHOICES as CHOICES

if TYPE_CHECKING:
    import numpy as np

# Keys a grid can vary: every learning parameter, and the number of demonstrations.
# (The fields' annotations are strings here: `from __future__ import annotations`.)
_PARAM_TYPES = {f.name: {"float": float, "int": int, "str": str, "bool": bool}[str(f.type)]
                for f in fields(Params)}  # fmt: skip
GRID_KEYS: dict[str, type] = {
    **{f.name: _PARAM_TYPES[f.name] for f in fields(Params)},
    "demos": int,
}
# The keys that reach only some algorithms, through their heuristic. A key not
# listed here (α, γ, ε, the episode cap) changes every algorithm's results.
HEURISTIC_KEYS: dict[str, frozenset[str]] = {
    "q": frozenset(),
    "haql": frozenset({"xi", "adhoc", "adhoc_reading"}),
    "hfdaql": frozenset({"xi", "eta", "tau", "radius", "demos", "spread_rule",
                         "spread_blocked", "coverage_rule"}),
}
_HEURISTIC_ONLY = frozenset().union(*HEURISTIC_KEYS.values())
MAX_CELLS = 1_000_000
FORMAT_VERSION = 2  # 2: demonstration sets as hfdlab train takes them

Value = float | int | str | bool
OnSession = Callable[[str, int, "np.ndarray"], None]  # (cell id, session, its records)
Point = tuple[tuple[str, Value], ...]  # (key, value) pairs in the order of the axes
Axes = tuple[tuple[str, tuple[Value, ...]], ...]  # a grid: each key and its values


class SweepError(ValueError):
    """A sweep that cannot run as asked: one line saying why."""


def inputs(algorithm: str) -> tuple[str, ...]:
    """The grid keys whose values `algorithm`'s results depend on."""
    own = HEURISTIC_KEYS[algorithm]
    return tuple(k for k in GRID_KEYS if k not in _HEURISTIC_ONLY or k in own)


def uses_demonstrations(algorithm: str) -> bool:
    return "demos" in HEURISTIC_KEYS[algorithm]


# -- reading a grid -------------------------------------------------------------------


def _parse_value(key: str, text: str) -> Value:
    kind = GRID_KEYS[key]
    text = text.strip()
    try:
        if kind is bool:
            if text.lower() not in ("true", "false"):
                raise ValueError
            return text.lower() == "true"
        if kind is int:
            return int(text)
        if kind is float:
            value = float(text)
            if value != value:  # NaN
                raise ValueError
            return value
        return text
    except ValueError:
        name = {int: "a whole number", float: "a number", bool: "true or false"}[kind]
        raise SweepError(f"{key}={text!r} is not {name}") from None


def parse_grid(words: list[str]) -> Axes:
    """``["tau=0.25,0.5", "eta=5,10"]`` as axes; SweepError names the first problem."""
    axes: list[tuple[str, tuple[Value, ...]]] = []
    for word in words:
        key, sep, values = word.partition("=")
        key = key.strip()
        if not sep:
            raise SweepError(f"{word!r} is not KEY=V1,V2,...")
        if key not in GRID_KEYS:
            raise SweepError(f"unknown grid key {key!r} (choose from {', '.join(GRID_KEYS)})")
        if any(k == key for k, _ in axes):
            raise SweepError(f"grid key {key!r} is given twice")
        items = [v for v in values.split(",") if v.strip()]
        if not items:
            raise SweepError(f"grid key {key!r} has no values")
        parsed = tuple(_parse_value(key, v) for v in items)
        if len(set(parsed)) != len(parsed):
            raise SweepError(f"grid key {key!r} has a value twice")
        axes.append((key, parsed))
    if not axes:
        raise SweepError("the grid is empty")
    return tuple(axes)


# -- the sweep and its cells -------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """One algorithm's sessions of one demonstration set (its runs) at the values of
    the keys it depends on (the others keep the protocol's values)."""

    algorithm: str
    values: Point  # only this algorithm's inputs that the sweep varies
    demo_set: int  # m: the cell runs the protocol's runs m·sessions … (m + 1)·sessions - 1
    experiment: Experiment  # the protocol of this cell: one algorithm, its parameters
    chosen_by: Params  # the protocol's parameters, at which the sets are chosen

    @property
    def id(self) -> str:
        """A stable name from what the cell computes: the same in every run of a sweep."""
        e = self.experiment
        what = {"algorithm": self.algorithm, "episodes": e.episodes, "sessions": e.sessions,
                "seed": e.seed, "engine": e.engine, "demo_set": self.demo_set,
                "values": {k: getattr(e.params, k, None) if k != "demos" else e.demos
                           for k in inputs(self.algorithm)}}  # fmt: skip
        if uses_demonstrations(self.algorithm):
            what["chosen"] = {"target": e.target_coverage, "tolerance": e.coverage_tolerance,
                              "params": self.chosen_by.to_dict()}  # fmt: skip
        import hashlib

        text = json.dumps(what, sort_keys=True)
        return f"{self.algorithm}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"

    def label(self) -> str:
        parts = [f"{k}={_show(v)}" for k, v in self.values]
        if uses_demonstrations(self.algorithm):
            parts.append(f"set {self.demo_set + 1}")
        elif self.demo_set:
            parts.append(f"the sessions of set {self.demo_set + 1}")
        return f"{ALGORITHMS[self.algorithm]} " + (" ".join(parts) or "(protocol)")


def _show(value: Value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def point_experiment(base: Experiment, point: Point) -> Experiment:
    """The protocol with a point's values."""
    values = dict(point)
    demos = int(values.pop("demos", base.demos))
    return replace(base, demos=demos, params=replace(base.params, **values))


@dataclass(frozen=True)
class Sweep:
    """What a sweep runs: `designs` (each a grid of axes) over the protocol
    `experiment`, every point crossed with `demo_sets` demonstration sets."""

    designs: tuple[Axes, ...]
    experiment: Experiment
    demo_sets: int
    map: Map
    name: str = "grid"

    # -- the points -------------------------------------------------------------------

    @property
    def keys(self) -> tuple[str, ...]:
        """Every key the sweep varies, in the order first named."""
        out: list[str] = []
        for axes in self.designs:
            out.extend(k for k, _ in axes if k not in out)
        return tuple(out)

    @property
    def points(self) -> tuple[Point, ...]:
        """Each design's Cartesian product, in order, a point named twice kept once.
        A point assigns every key of the sweep (the protocol's value where its
        design does not vary a key), so points compare by what they run."""
        base = {k: self._base_value(k) for k in self.keys}
        out: dict[Point, None] = {}
        for axes in self.designs:
            names = [k for k, _ in axes]
            for combo in itertools.product(*(values for _, values in axes)):
                full = dict(base, **dict(zip(names, combo, strict=True)))
                out[tuple((k, full[k]) for k in self.keys)] = None
        return tuple(out)

    def _base_value(self, key: str) -> Value:
        return self.experiment.demos if key == "demos" else getattr(self.experiment.params, key)

    def base_point(self) -> Point:
        return tuple((k, self._base_value(k)) for k in self.keys)

    # -- the cells --------------------------------------------------------------------

    def cell(self, algorithm: str, point: Point, demo_set: int | None) -> Cell:
        own = set(inputs(algorithm))
        values = tuple((k, v) for k, v in point if k in own)
        exp = replace(point_experiment(self.experiment, values), algorithms=(algorithm,),
                      demo_sets=self.demo_sets)  # fmt: skip
        return Cell(algorithm, values, demo_set, exp, self.experiment.params)

    def cells_of(self, point: Point) -> dict[str, list[Cell]]:
        """Each algorithm's cells at a point: one per demonstration set (its runs)."""
        return {a: [self.cell(a, point, m) for m in range(self.demo_sets)]
                for a in self.experiment.algorithms}  # fmt: skip

    def cells(self) -> list[Cell]:
        """Every cell, once, the longest first (Q-learning's cells take the longest), so
        that the last cells of a run are short ones and no core waits long at the end."""
        seen: dict[str, Cell] = {}
        for point in self.points:
            for cells in self.cells_of(point).values():
                for c in cells:
                    seen.setdefault(c.id, c)
        order = {a: n for n, a in enumerate(("q", "haql", "hfdaql"))}
        return sorted(seen.values(), key=lambda c: order[c.algorithm])

    def check(self) -> None:
        """SweepError naming the first point that is not a valid protocol."""
        try:
            self.experiment.check()
        except ValueError as exc:
            raise SweepError(str(exc)) from None
        if not 1 <= self.demo_sets <= 10_000:
            raise SweepError(f"demo sets = {self.demo_sets} must be between 1 and 10,000")
        try:
            replace(self.experiment, demo_sets=self.demo_sets).check()
        except ValueError as exc:
            raise SweepError(str(exc)) from None
        n_points = 0
        for axes in self.designs:
            n = 1
            for _, values in axes:
                n *= len(values)
            n_points += n
        if n_points * len(self.experiment.algorithms) * self.demo_sets > MAX_CELLS:
            raise SweepError(f"the sweep has more than {MAX_CELLS:,} cells")
        for point in self.points:
            try:
                point_experiment(self.experiment, point).check()
            except ValueError as exc:
                raise SweepError(f"at {' '.join(f'{k}={_show(v)}' for k, v in point)}: "
                                 f"{exc}") from None  # fmt: skip

    # -- as data ----------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The definition as plain JSON data: what a store is checked against."""
        e = self.experiment
        return {
            "version": FORMAT_VERSION,
            "name": self.name,
            "designs": [[[k, list(values)] for k, values in axes] for axes in self.designs],
            "experiment": {"algorithms": list(e.algorithms), "episodes": e.episodes,
                           "sessions": e.sessions, "demos": e.demos, "seed": e.seed,
                           "engine": e.engine, "params": e.params.to_dict(),
                           "target_coverage": e.target_coverage,
                           "coverage_tolerance": e.coverage_tolerance},
            "demo_sets": self.demo_sets,
            "map": {"name": self.map.name, "toml": self.map.to_toml()},
        }  # fmt: skip

    @classmethod
    def from_dict(cls, data: object, source: str) -> Sweep:
        """The sweep a store's definition describes; SweepError if it is not one. Every
        value must have its own JSON type (a number where a number belongs): nothing is
        converted, so nothing huge or odd is made of a string or a float."""

        def fail(problem: str) -> SweepError:
            return SweepError(f"{source}: {problem}")

        if not isinstance(data, dict) or data.get("version") != FORMAT_VERSION:
            raise fail("not a sweep definition of this version of hfdlab")
        try:
            exp_data = dict(_field(data, "experiment", dict, fail))
            params_data = dict(_field(exp_data, "params", dict, fail))
            unknown = sorted(set(params_data) - set(Params.names()))
            if unknown:
                raise fail(f"unknown parameters {unknown}"[:300])
            params = Params(**{k: _typed(v, _PARAM_TYPES[k], k, fail)
                               for k, v in params_data.items()})  # fmt: skip
            target = exp_data.get("target_coverage")
            exp = Experiment(
                algorithms=tuple(_typed(a, str, "algorithms", fail)
                                 for a in _field(exp_data, "algorithms", list, fail)),
                episodes=_field(exp_data, "episodes", int, fail),
                sessions=_field(exp_data, "sessions", int, fail),
                demos=_field(exp_data, "demos", int, fail),
                seed=_field(exp_data, "seed", int, fail),
                engine=_field(exp_data, "engine", str, fail), params=params,
                target_coverage=None if target is None else _typed(target, float,
                                                                   "target_coverage", fail),
                coverage_tolerance=_field(exp_data, "coverage_tolerance", float, fail),
            )  # fmt: skip
            if exp.engine not in ENGINES:
                raise fail(f"unknown engine {exp.engine[:40]!r}")
            designs = tuple(_design(axes, fail) for axes in _field(data, "designs", list, fail))
            the_map = parse_map(_field(_field(data, "map", dict, fail), "toml", str, fail),
                                f"{source} (its map)")  # fmt: skip
            sweep = cls(designs, exp, _field(data, "demo_sets", int, fail), the_map,
                        _field(data, "name", str, fail)[:200])  # fmt: skip
        except SweepError as exc:
            raise fail(str(exc).removeprefix(f"{source}: ")) from None
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"a broken definition ({type(exc).__name__}: {str(exc)[:200]})") from None
        sweep.check()
        return sweep

    def same_as(self, other: Sweep) -> bool:
        return self.to_dict() == other.to_dict()


_KIND_NAMES = {int: "a whole number", float: "a number", str: "a text", bool: "true or false",
               list: "a list", dict: "an object"}  # fmt: skip
MAX_DIGITS = 30  # of a whole number in a definition: seeds are below 2**63 (19 digits)


def parse_definition(raw: bytes, source: str) -> Sweep:
    """The sweep of a definition's bytes (``sweep.json``), parsed with bounded work:
    no number of more than MAX_DIGITS digits, no NaN or infinity, no nesting deeper
    than the parser's recursion allows; SweepError names the first problem."""

    def constant(name: str):
        raise SweepError(f"{source}: holds {name}, which is not a number a sweep takes")

    def whole(text: str) -> int:
        if len(text.lstrip("-")) > MAX_DIGITS:
            raise SweepError(f"{source}: holds a whole number of {len(text.lstrip('-')):,} "
                             f"digits (at most {MAX_DIGITS})")  # fmt: skip
        return int(text)

    def real(text: str) -> float:
        value = float(text)
        if not math.isfinite(value):
            raise SweepError(f"{source}: holds the number {text[:40]}, beyond any float")
        return value

    try:
        data = json.loads(raw, parse_constant=constant, parse_int=whole, parse_float=real)
    except RecursionError:
        raise SweepError(f"{source}: nested too deeply to be a sweep definition") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SweepError(f"{source}: not JSON ({exc})") from None
    return Sweep.from_dict(data, source)


def _typed(value: object, kind: type, name: str, fail: Callable[[str], SweepError]):
    """`value` if it is of `kind` (a whole number passes for a float), else SweepError."""
    if kind is float and type(value) is int:
        return float(value)
    if type(value) is not kind:
        shown = json.dumps(value)[:40] if isinstance(value, int | float | str | bool) else \
            type(value).__name__
        raise fail(f"{name} = {shown} is not {_KIND_NAMES[kind]}")
    return value


def _field(data: dict, key: str, kind: type, fail: Callable[[str], SweepError]):
    if key not in data:
        raise fail(f"no {key!r}")
    return _typed(data[key], kind, key, fail)


def _design(axes: object, fail: Callable[[str], SweepError]) -> Axes:
    """A stored design, as parse_grid would read it, each value of its key's type."""
    if not isinstance(axes, list) or not axes:
        raise fail("a design is not a list of [key, values]")
    out: list[tuple[str, tuple[Value, ...]]] = []
    for axis in axes:
        if not (isinstance(axis, list) and len(axis) == 2 and isinstance(axis[0], str)
                and isinstance(axis[1], list) and axis[1]):  # fmt: skip
            raise fail("a design is not a list of [key, values]")
        key, values = axis
        if key not in GRID_KEYS or any(k == key for k, _ in out):
            raise fail(f"grid key {key[:40]!r} is unknown or given twice")
        typed = tuple(_typed(v, GRID_KEYS[key], key, fail) for v in values)
        if len(set(typed)) != len(typed):
            raise fail(f"grid key {key!r} has a value twice")
        out.append((key, typed))
    return tuple(out)


# -- running one cell (in a worker) ------------------------------------------------------


@dataclass(frozen=True)
class CellResult:
    """What a cell computed: records[session, episode] of RECORD_FIELDS."""

    cell_id: str
    records: np.ndarray  # (sessions, episodes, 5) float64
    coverage: float | None  # HfDAQL: the share of free cells its heuristic covers
    demo_lengths: tuple[int, ...]  # HfDAQL: the actions of each demonstration
    seconds: float = 0.0  # wall time in the worker (not stored: it differs run to run)


_LABS: dict[str, object] = {}
_SETS: dict[tuple, list] = {}  # the worker's demonstration sets, see _chosen_sets


def _lab_for(the_map: Map):
    """The worker's lab for a map, built once per process."""
    from hfdlab.sim.lab import Lab

    key = the_map.to_toml()
    if key not in _LABS:
        _LABS.clear()
        _SETS.clear()
        _LABS[key] = Lab.from_map(the_map)
    return _LABS[key]


def _chosen_sets(lab, cell: Cell) -> list:
    """The first ``demo_set + 1`` teacher sets of the cell's protocol, chosen as
    ``hfdlab train`` chooses them (at the protocol's parameters), once per process."""
    from .demo_sets import teacher_sets

    e = cell.experiment
    count = cell.demo_set + 1
    key = (e.seed, e.demos, e.target_coverage, e.coverage_tolerance, cell.chosen_by)
    known = _SETS.get(key, [])
    if len(known) < count:
        if len(_SETS) > 64:
            _SETS.clear()
        known = teacher_sets(lab, replace(e, params=cell.chosen_by, demo_sets=count), count)
        _SETS[key] = known
    return known[:count]


def run_cell(cell: Cell, the_map: Map, sessions: tuple[int, ...] | None = None,
             on_session: OnSession | None = None) -> CellResult:
    """Run one cell, in one thread: the same records as ``hfdlab train --demo-sets N``
    gives for this algorithm at these parameters in the runs of the cell's set. With
    `sessions`, only those (the others' records stay 0: the store has them);
    `on_session` gets each session's records as it finishes, so that an interrupted
    cell keeps its finished sessions."""
    import time

    from .demo_sets import DemoSet, NoSetError, make_set
    from .experiment import LiveRecords, run_experiment

    start = time.perf_counter()
    lab = _lab_for(the_map)
    m, n = cell.demo_set, cell.experiment.sessions
    # The runs of sets 0 … m: those of set m are run, the others are not.
    exp = replace(cell.experiment, demo_sets=m + 1)
    sets = None
    demo_set = DemoSet([], None)
    if uses_demonstrations(cell.algorithm):
        try:
            chosen = _chosen_sets(lab, cell)[m]
        except NoSetError as exc:
            raise SweepError(f"{cell.label()}: {exc}") from None
        # The chosen demonstrations, spread with the point's own parameters.
        demo_set = make_set(lab, exp.params, chosen.demonstrations, chosen.index)
        sets = [DemoSet([], None)] * m + [demo_set]
    runs = [m * n + s for s in (range(n) if sessions is None else sessions)]
    on_chunk = None
    if on_session is not None:
        # Each session of the cell to `on_session` as soon as its last chunk is there.
        on_chunk = LiveRecords(exp, finished=lambda a, g, records:
                               on_session(cell.id, g - m * n, records))  # fmt: skip
    results = run_experiment(lab, exp, workers=1, sets=sets, runs=runs, on_chunk=on_chunk)
    return CellResult(cell.id, results.records[0, m * n:], demo_set.coverage,
                      tuple(len(d) for d in demo_set.demonstrations),
                      time.perf_counter() - start)  # fmt: skip


# -- presets ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Preset:
    """A named sweep: its designs, how many demonstration sets it crosses them with,
    and the coverage its sets are chosen at (None: the teacher's sets as they come)."""

    name: str
    description: str
    designs: tuple[Axes, ...]
    demo_sets: int
    target_coverage: float | None = 0.64


# Each open choice (SPEC §5, issue 13) with its default first, then its other options:
# one design of one axis per row of params.OPEN_CHOICES.
OPEN_CHOICES: tuple[Axes, ...] = tuple(((name, values),) for name, values in CHOICES.items())

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("demonstration-study",
               "the paper's demonstration study: 1 to 10 teacher demonstrations, 5 sets "
               "of each taken as they come, against the baselines (quantity against "
               "coverage)",
               ((("demos", tuple(range(1, 11))),),), 5, None),
        Preset("open-choices",
               "the sensitivity of every open choice of the reproduction (README: the "
               "decision table), one at a time against the default: Q₀ -10, HAQL's "
               "reading of 'east or south-east' (points, wide), the spreading rule "
               "turn_back, spreading from cells that are not free, the coverage rule "
               "(strong, visited); 20 demonstration sets at 64 ± 2 %",
               OPEN_CHOICES, 20),
    )
}  # fmt: skip


def warm_up(the_map: Map) -> float:
    """Build a worker's lab and load the compiled code (a one-episode run), so that
    the first cell it runs costs only its own time; the seconds it took."""
    import time

    from .experiment import run_experiment

    start = time.perf_counter()
    run_experiment(_lab_for(the_map), Experiment(episodes=1, sessions=1, demos=1,
                                                 params=Params(max_steps=100),
                                                 target_coverage=None), workers=1)
    return time.perf_counter() - start
