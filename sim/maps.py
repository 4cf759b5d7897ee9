"""Map files (SPEC §2): a TOML room of axis-aligned rectangles, read and checked.

A map names the room's size, the grid's cell, the goal rectangle and any number
of obstacles. Anything wrong with a file raises :class:`MapError`, whose message
is one line naming the file and the problem. The checks that need the robot (a
goal that no centre can reach) live in :mod:`hfdlab.sim.lab`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .files import NotARegularFile, TomlProblem, parse_toml, read_regular, shown, size_text

DEFAULT_MAP_NAME = "fei_lab.toml"
# What a map may ask for. These bound the time a map takes to read (tomllib reads
# about half a megabyte a second) and a lab to prepare (its grid is checked cell by
# cell against every rectangle): a few seconds at the largest. A session file holds
# its map as this text, so saving and loading a session use the same limits.
MAX_MAP_BYTES = 2**20  # the TOML file (the FEI lab's is 2 KiB)
MAX_CELLS = 65_536  # the grid: columns × rows (the FEI lab has 1,160)
MAX_OBSTACLES = 10_000
MAX_GRID_WORK = 2**23  # cells × (obstacles + the 4 walls)
MAX_NAME_CHARS = 200  # the map's name
MAX_KIND_CHARS = 64  # an obstacle's kind
_TOP_KEYS = {"name", "width", "height", "cell", "goal", "obstacle"}
_RECT_KEYS = {"x", "y"}
_OBSTACLE_KEYS = {"kind", "x", "y"}


class MapError(ValueError):
    """A map that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle [x0, x1] × [y0, y1] in metres."""

    x0: float
    x1: float
    y0: float
    y1: float
    kind: str = ""

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class Map:
    """A room as the file describes it; `source` names where it came from."""

    name: str
    width: float
    height: float
    cell: float
    goal: Rect
    obstacles: tuple[Rect, ...]
    source: str = "<map>"

    @property
    def columns(self) -> int:
        return round(self.width / self.cell)

    @property
    def rows(self) -> int:
        return round(self.height / self.cell)

    def cell_kinds(self) -> list[list[str]]:
        """Per row j, per column i: the kind of the obstacle holding the cell's centre
        ("wall", "desk", "locker", or the map's own label), "goal", or "" for floor."""
        kinds = [["" for _ in range(self.columns)] for _ in range(self.rows)]
        for j in range(self.rows):
            for i in range(self.columns):
                x, y = (i + 0.5) * self.cell, (j + 0.5) * self.cell
                for rect in self.obstacles:
                    if rect.contains(x, y):
                        kinds[j][i] = rect.kind or "obstacle"
                        break
                else:
                    if self.goal.contains(x, y):
                        kinds[j][i] = "goal"
        return kinds

    def to_toml(self) -> str:
        """The map as a TOML file that :func:`parse_map` reads back to an equal map."""
        lines = [
            f"name = {_toml_str(self.name)}",
            f"width = {self.width!r}",
            f"height = {self.height!r}",
            f"cell = {self.cell!r}",
            "",
            "[goal]",
            f"x = [{self.goal.x0!r}, {self.goal.x1!r}]",
            f"y = [{self.goal.y0!r}, {self.goal.y1!r}]",
        ]
        for rect in self.obstacles:
            lines += [
                "",
                "[[obstacle]]",
                f"kind = {_toml_str(rect.kind)}",
                f"x = [{rect.x0!r}, {rect.x1!r}]",
                f"y = [{rect.y0!r}, {rect.y1!r}]",
            ]
        return "\n".join(lines) + "\n"


def same_room(a: Map, b: Map) -> bool:
    """Whether two maps are the same room for the robot: size, grid, goal and obstacle
    rectangles (names and kinds aside), so that a state means the same in both."""

    def shape(m: Map) -> tuple:
        rects = tuple((r.x0, r.x1, r.y0, r.y1) for r in m.obstacles)
        return m.width, m.height, m.cell, (m.goal.x0, m.goal.x1, m.goal.y0, m.goal.y1), rects

    return shape(a) == shape(b)


def _toml_str(text: str) -> str:
    # A JSON string is a TOML basic string, once DEL is escaped too.
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def default_map_path() -> Path:
    """The built-in map: the paper's lab at Centro Universitário da FEI."""
    return Path(str(resources.files("hfdlab.sim") / "data" / DEFAULT_MAP_NAME))


def load_map(path: str | Path | None = None) -> Map:
    """Read and check a map file; None reads the built-in lab."""
    path = default_map_path() if path is None else Path(path)
    try:
        data = read_regular(path, MAX_MAP_BYTES)
    except FileNotFoundError:
        raise MapError(f"{path}: no such map file") from None
    except NotARegularFile as exc:
        raise MapError(f"{path}: {exc} (expected a TOML map file)") from None
    except OSError as exc:
        raise MapError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        # A byte order mark (as some Windows editors write) is not part of the TOML.
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text file (expected TOML in UTF-8)") from None
    return parse_map(text, str(path))


def parse_map(text: str, source: str = "<map>") -> Map:
    """Check a map's TOML text; every problem is a :class:`MapError` naming `source`."""

    def fail(problem: str) -> MapError:
        return MapError(f"{source}: {problem}")

    if len(text) > MAX_MAP_BYTES:
        raise fail(f"longer than the {size_text(MAX_MAP_BYTES)} a map file may be")
    try:
        # Bounded work whatever the text holds (dotted keys, tables, nesting).
        data = parse_toml(text, "a map")
    except TomlProblem as exc:
        raise fail(str(exc)) from None

    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise fail(f"unknown key {shown(unknown[0])} (expected {', '.join(sorted(_TOP_KEYS))})")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise fail("'name' must be a string")
    if len(name) > MAX_NAME_CHARS:
        raise fail(f"'name' is longer than {MAX_NAME_CHARS} characters")

    width = _positive(data, "width", fail)
    height = _positive(data, "height", fail)
    cell = _positive(data, "cell", fail)
    for key, size in (("width", width), ("height", height)):
        count = size / cell
        if not count <= MAX_CELLS:  # also an overflow to infinity
            raise fail(f"the grid has more than {MAX_CELLS:,} cells ({key} {size:g} m in "
                       f"{cell:g} m cells)")  # fmt: skip
        if abs(count - round(count)) > 1e-9 * max(1.0, count):
            raise fail(f"{key} {size} m is not a whole number of {cell} m cells")
    cells = round(width / cell) * round(height / cell)
    if cells > MAX_CELLS:
        raise fail(f"the grid has more than {MAX_CELLS:,} cells ({cells:,})")

    if "goal" not in data:
        raise fail("missing [goal] table")
    goal = _rect(data["goal"], "[goal]", _RECT_KEYS, width, height, fail)

    raw_obstacles = data.get("obstacle", [])
    if not isinstance(raw_obstacles, list):
        raise fail("'obstacle' must be an array of tables ([[obstacle]])")
    if len(raw_obstacles) > MAX_OBSTACLES:
        raise fail(f"more than {MAX_OBSTACLES:,} obstacles")
    if cells * (len(raw_obstacles) + 4) > MAX_GRID_WORK:
        raise fail(f"{cells:,} cells and {len(raw_obstacles):,} obstacles are more than a map "
                   f"may hold (cells × (obstacles + 4 walls) at most {MAX_GRID_WORK:,})")
    obstacles = tuple(
        _rect(raw, f"obstacle {n + 1}", _OBSTACLE_KEYS, width, height, fail)
        for n, raw in enumerate(raw_obstacles)
    )
    return Map(name, width, height, cell, goal, obstacles, source)


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        value = float(value)
    except OverflowError:  # an integer of hundreds of digits
        return None
    return value if math.isfinite(value) else None


def _positive(data: dict, key: str, fail) -> float:
    if key not in data:
        raise fail(f"missing key {key!r}")
    value = _number(data[key])
    if value is None or value <= 0:
        raise fail(f"{key!r} must be a positive number of metres, not {shown(data[key])}")
    return value


def _rect(raw: object, label: str, keys: set, width: float, height: float, fail) -> Rect:
    if not isinstance(raw, dict):
        raise fail(f"{label} must be a table with x = [x0, x1] and y = [y0, y1]")
    unknown = sorted(set(raw) - keys)
    if unknown:
        raise fail(f"{label}: unknown key {shown(unknown[0])} "
                   f"(expected {', '.join(sorted(keys))})")
    kind = raw.get("kind", "")
    if not isinstance(kind, str):
        raise fail(f"{label}: 'kind' must be a string")
    if len(kind) > MAX_KIND_CHARS:
        raise fail(f"{label}: 'kind' is longer than {MAX_KIND_CHARS} characters")
    spans = []
    for axis, size in (("x", width), ("y", height)):
        if axis not in raw:
            raise fail(f"{label}: missing key {axis!r}")
        span = raw[axis]
        if not isinstance(span, list) or len(span) != 2:
            raise fail(f"{label}: {axis} must be [low, high] in metres, not {shown(span)}")
        low, high = _number(span[0]), _number(span[1])
        if low is None or high is None:
            raise fail(f"{label}: {axis} must hold two numbers, not {shown(span)}")
        if not low < high:
            raise fail(f"{label}: {axis} = {shown(span)} is empty (low must be below high)")
        if low < 0 or high > size:
            raise fail(f"{label}: {axis} = {shown(span)} lies outside the room (0 to {size} m)")
        spans.append((low, high))
    (x0, x1), (y0, y1) = spans
    return Rect(x0, x1, y0, y1, kind)
