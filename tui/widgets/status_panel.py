"""The status panel: the robot's pose, state and sonars, the demonstration under way
and the heuristic's parameters and coverage. Tall beside the map, three lines when
the terminal is small."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.reactive import reactive
from textual.widgets import Static

from hfdlab.sim import robot

from ..numbers import number
from . import h_panel


@dataclass(frozen=True)
class StatusInfo:
    """Everything the panel shows; the app builds one whenever something changes."""

    phase: str  # what the app is doing, in a few words
    demo: str = ""  # e.g. "demonstration 3 · recording"
    pose: tuple[float, float, float] | None = None  # x, y (m), θ (rad)
    state: tuple[int, int, int, int] | None = None  # i, j, k, index
    readings: np.ndarray | None = None  # (16,) metres
    reward: float | None = None
    ret: float = 0.0
    steps: int = 0
    robot_seconds: float = 0.0
    backoff: bool = False
    demos: int = 0
    teacher: int = 0
    tau: float = 0.5
    eta: float = 10.0
    radius: int = 5
    coverage: float | None = None
    speed: float = 4.0
    overlay: str = ""  # what the heat map shows, "" when it is off
    h_here: tuple[float, float, float] | None = None  # H(s,·) at the robot's state
    xi: float = 1.0


def _under_threshold(n: int, reading: float) -> bool:
    if n in robot.FRONTAL:
        return reading < robot.FRONTAL_THRESHOLD
    if n in robot.LATERAL:
        return reading < robot.LATERAL_THRESHOLD
    return False


def _reward_text(info: StatusInfo) -> Text:
    if info.reward is None:
        return Text("–")
    style = "bold white on red" if info.backoff else ("bold green" if info.reward > 0 else "")
    mark = " back-off!" if info.backoff else ""
    return Text(f"{number(info.reward, '+g')}{mark}", style=style)


class StatusPanel(Static):
    """Shows a :class:`StatusInfo`; `compact` packs it into three lines."""

    compact = reactive(False)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._info = StatusInfo(phase="starting")

    def show(self, info: StatusInfo) -> None:
        self._info = info
        self.update(self._render_compact() if self.compact else self._render_tall())

    def watch_compact(self) -> None:
        self.show(self._info)

    def _render_tall(self) -> Group:
        info = self._info
        grid = Table.grid(padding=(0, 1))
        grid.add_column(style="bold", no_wrap=True, width=8)
        grid.add_column()
        grid.add_row("", Text(info.phase, style="italic"))
        if info.demo:
            grid.add_row("demo", info.demo)
        if info.pose is not None:
            x, y, theta = info.pose
            i, j, k, s = info.state
            grid.add_row("pose", f"x {x:.2f}  y {y:.2f}  θ {math.degrees(theta) % 360:.1f}°")
            grid.add_row("state", f"i {i}  j {j}  k {k}   ({s:,})")
        grid.add_row("reward", _reward_text(info))
        grid.add_row("steps", f"{info.steps}  return {number(info.ret, '+g')}")
        grid.add_row("time", f"{info.robot_seconds:.1f} s robot · speed {info.speed:g}×")
        grid.add_row("demos", f"{info.demos} recorded, {info.teacher} by teacher")
        grid.add_row("H", f"τ {info.tau:.2f}  η {info.eta:g}  radius {info.radius}")
        grid.add_row("coverage", "–" if info.coverage is None
                     else f"{info.coverage:.1%} of free cells")  # fmt: skip
        if info.h_here is not None:
            grid.add_row("H(s,·)", h_panel.at_robot(info.h_here, info.xi))
        parts: list = [grid]
        if info.readings is not None:
            sonars = Table.grid(padding=(0, 1))
            for _ in range(4):
                sonars.add_column(justify="right", no_wrap=True)
            cells = [self._reading(n, float(r)) for n, r in enumerate(info.readings)]
            for row in range(4):
                sonars.add_row(*cells[row * 4 : row * 4 + 4])
            parts += [Text("sonars (m; ! under threshold)", style="bold"), sonars]
        return Group(*parts)

    def _reading(self, n: int, r: float) -> Text:
        low = _under_threshold(n, r)
        return Text(f"{n:>2}:{r:4.2f}{'!' if low else ' '}", style="bold red" if low else "")

    def _render_compact(self) -> Text:
        """Three lines: pose and reward; the sonars; demonstrations and H."""
        info = self._info
        text = Text()
        if info.pose is not None:
            x, y, theta = info.pose
            i, j, k, _ = info.state
            text.append(f"x {x:.2f} y {y:.2f} θ {math.degrees(theta) % 360:.1f}° ({i},{j},{k})  ")
        text.append("r ")
        text.append_text(_reward_text(info))
        text.append(f"  steps {info.steps}  return {number(info.ret, '+g')}")
        if info.h_here is not None:
            text.append("  H " + "/".join(f"{v:.3g}" for v in info.h_here))
        text.append("\n")
        text.append("sonar")
        for n, r in enumerate(info.readings if info.readings is not None else ()):
            low = _under_threshold(n, float(r))
            text.append(f" {r:.1f}{'!' if low else ''}", style="bold red" if low else "")
        coverage = "–" if info.coverage is None else f"{info.coverage:.0%}"
        text.append(f"\ndemos {info.demos} · cov {coverage} · τ {info.tau:.2f} η {info.eta:g} "
                    f"radius {info.radius} · {info.speed:g}× · ")  # fmt: skip
        text.append(info.demo or info.phase, style="italic")
        return text
