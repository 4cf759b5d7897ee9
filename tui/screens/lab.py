"""The lab screen: drive the Pioneer to record demonstrations and watch the heuristic
that HfDAQL spreads from them.

The map, the legend, the status panel and the log; the driving keys, the teacher,
the heat map and the spreading's parameters. What the screen records or changes
goes to the session model (tui/model.py); what the model announces, from this
screen or any other, the screen shows. The robot being driven, the demonstration
under way and what is drawn (heat map, sonar, trails) are the screen's own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from textual import work
from textual.app import ComposeResult
from textual.containers import Container, Vertical, VerticalScroll
from textual.reactive import reactive
from textual.screen import Screen
from textual.widgets import Static

from hfdlab.core import warm
from hfdlab.core.params import Params
from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import BIN_DEGREES, HEADINGS

from .. import keys
from .. import teleop as teleop_mod
from ..h_inspector import HInspector, favoured_marks
from ..lesson_mode import LessonEvent
from ..messages import (
    DemonstrationsChanged,
    HeuristicChanged,
    HeuristicReady,
    LabChanged,
    ModelChanged,
    ParamsChanged,
    ResultsChanged,
    SessionAdopted,
    TeacherReady,
)
from ..model import Recorded, SessionModel
from ..numbers import number
from ..textual_leaks import Footer, Header
from ..widgets.lab_log import LabLog
from ..widgets.legend import Legend
from ..widgets.map_view import LabMap, Robot
from ..widgets.status_panel import StatusInfo, StatusPanel
from ..workers import Latest, SteadyKeys, Throttle
from .demos import DemosScreen

if TYPE_CHECKING:
    from hfdlab.core.demonstrations import Recorder
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.physics import Frame, Outcome

TAU_STEP, ETA_STEP = 0.05, 1.0
# The heat map's scale: the paper's η, whatever η is now, so that changing η shows.
HEAT_SCALE = Params().eta
CELL_MOVES = {"forward": "up", "ccw": "left", "cw": "right"}  # the drive keys, on cells
NAMES = {"tau": "τ", "eta": "η", "radius": "radius", "alpha": "α", "gamma": "γ",
         "epsilon": "ε", "xi": "ξ"}  # fmt: skip
ACTIONS = {"forward": Action.FORWARD, "ccw": Action.TURN_CCW, "cw": Action.TURN_CW}
# The lab's keys that check_action switches on and off (the others are always on).
KEYS_THAT_CHANGE = (("drive", ("forward",)), ("discard", ()), ("teacher", ()),
                    ("demonstrations", ()), ("heading", (1,)), ("speed", (-1,)),
                    ("speed", (1,)), ("cursor", ("down",)), ("cell_sources", ()),
                    ("cells_off", ()))  # fmt: skip


@dataclass(slots=True)
class Episode:
    """The demonstration under way, so far: its steps, return and robot time (s)."""

    steps: int = 0
    ret: float = 0.0
    seconds: float = 0.0


class LabScreen(SteadyKeys, Screen[None]):
    """Teleoperate the Pioneer, record demonstrations, show H spread from them."""

    # The lab's footer has always led with quit (the App's binding comes first there).
    BINDINGS = keys.LAB_SCREEN_BINDINGS

    compact = reactive(False)  # set by the app: the terminal is small
    KEYS_THAT_CHANGE = KEYS_THAT_CHANGE

    def __init__(self, model: SessionModel, *, start: tuple[float, float, int] | None = None,
                 speed: float = teleop_mod.DEFAULT_SPEED,
                 metrics: dict | None = None):  # fmt: skip
        """`start` is the pose (x, y, heading bin) of the first demonstration, else a
        seeded random one; `metrics` collects the key-to-motion latencies."""
        super().__init__()
        self.model = model
        self.metrics = metrics if metrics is not None else {"key_to_motion": []}
        self._first_start = start
        self._speed = speed
        self.teleop: teleop_mod.Teleop | None = None  # once the lab is ready
        # The demonstration under way.
        self.recorder: Recorder | None = None
        self.number = 0  # of the demonstration under way (or the last one)
        self.episode = Episode()
        self.last_reward: float | None = None
        self.backoff = False
        # What is shown.
        self.overlay = False
        self.heat_heading: int | None = None  # None: max over headings
        self.sonar = False
        self.trails = True
        self.teacher_loading = False
        self._frame: Frame | None = None  # the latest pose shown while moving
        self._readings: np.ndarray | None = None
        self._key_time: float | None = None
        # Keys change what is shown at once; the drawing follows at most once a frame and
        # H is spread in one worker on the latest demonstrations and parameters, so that
        # a flood of keys (an SSH session's key repeat) costs a few redraws, not thousands.
        self._dirty: set[str] = set()
        self._redraw = Throttle(self, self._draw_dirty)
        self._spreader = Latest(self, self._spread, "heuristic")
        self.cells = HInspector()  # the H inspector's selected cell, when it is on
        self._param_change: tuple[Params, float | None] | None = None  # to log, once spread

    # -- layout -------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        yield Header(icon="◆")
        with Container(id="main"):
            with Vertical(id="left"):
                yield LabMap(self.model.room, id="map")
                yield Legend(id="legend")
            side = VerticalScroll(id="side")
            side.can_focus = False
            with side:
                yield StatusPanel(id="status").data_bind(compact=LabScreen.compact)
                yield Static(id="hcell")
        yield LabLog(id="log")
        yield Footer()

    @property
    def map(self) -> LabMap:
        return self.query_one(LabMap)

    def on_mount(self) -> None:
        self._timer = self.set_interval(1 / teleop_mod.FPS, self._on_tick, pause=True)
        self.model.subscribe(self._model_changed)
        room = self.model.room
        self._show_status(_preparing())
        self.write_log(f"opening {room.name} ({Path(room.source).name}); preparing the lab …")

    def on_unmount(self) -> None:
        self.model.unsubscribe(self._model_changed)

    def write_log(self, line: str) -> None:
        """One line in the lab's log (widgets/lab_log.py: a flood is written once a frame)."""
        self.query_one(LabLog).add_line(line)

    # -- what the session model announces ---------------------------------------------------

    def _model_changed(self, change: ModelChanged) -> None:
        match change:
            case LabChanged():
                self._lab_ready()
            case SessionAdopted(new_room=new_room):
                self._session_adopted(new_room)
            case DemonstrationsChanged(removed=removed):
                for r in removed:
                    self.write_log(f"demonstration {r.number} deleted")
                self._recompute_heuristic()
                self._later("trails")
            case ParamsChanged(before=before):
                if self._param_change is None:  # a burst of presses logs as one change
                    self._param_change = (before, self.model.coverage)
                self._recompute_heuristic()
                self._later()
            case HeuristicChanged():
                self._log_param_change()
                self._later("heat")
            case ResultsChanged(results=results):
                self.write_log(f"training {'stopped' if not results.complete else 'finished'}: "
                               f"the results are the session's (ctrl+s saves them)")  # fmt: skip

    def _lab_ready(self) -> None:
        lab = self.model.lab
        self.teleop = teleop_mod.Teleop(self.model.physics, self._speed)
        self.map.show_lab(lab.free, lab.reachable)
        free = int(lab.free.sum())
        self.write_log(f"lab ready: {free} free cells, "
                       f"{len(lab.world.start_cells)} start cells. Drive with ↑ ← →, "
                       f"? for every key.")  # fmt: skip

    def begin(self) -> None:
        """The first demonstration, once the lab is ready (unless a session is opened)."""
        if self._first_start is not None:
            self.start_demonstration(*self._first_start)
        else:
            self.start_demonstration(*self.model.next_start())
        self._recompute_heuristic()

    def _session_adopted(self, new_room: bool) -> None:
        m = self.model
        self.teleop.stop()
        self._timer.pause()
        if new_room:
            self.teleop = teleop_mod.Teleop(m.physics, self.teleop.speed)
            self.map.show_room(m.room)
            self.map.show_lab(m.lab.free, m.lab.reachable)
        self.recorder, self.number = None, 0
        results = "with results" if m.results is not None else "without results"
        self.write_log(f"session{' ' + m.path.name if m.path else ''}: {m.room.name}, "
                       f"{len(m.demonstrations)} demonstrations, {results}")  # fmt: skip
        self.start_demonstration(*m.next_start())
        self._recompute_heuristic()
        self._later("trails", "heat")

    # -- demonstrations -------------------------------------------------------------------

    def start_demonstration(self, x: float, y: float, k: int, number: int | None = None) -> None:
        """Place the robot at (x, y), heading bin k, and start recording from there."""
        from hfdlab.core.demonstrations import Recorder

        if self.recorder is not None and self.recorder.actions:
            self.write_log(f"demonstration {self.number} dropped after "
                           f"{len(self.recorder.actions)} actions")  # fmt: skip
        self.teleop.stop()
        self._timer.pause()
        physics = self.model.physics
        physics.reset(x, y, k)
        self.recorder = Recorder(self.model.lab, x, y, k)
        self.number = self.model.next_number(self.number) if number is None else number
        self.episode = Episode()
        self.last_reward, self.backoff, self._frame = None, False, None
        self._readings = None  # read when drawn: once a frame in a flood of n
        self.write_log(f"demonstration {self.number}: start at x {x:.2f} m, y {y:.2f} m, "
                       f"θ {k * BIN_DEGREES:g}°")  # fmt: skip
        self._later("robot", "trail")

    def _finish_demonstration(self) -> None:
        demo = self.recorder.finish("keyboard")
        self.recorder = None
        self.write_log(f"goal! demonstration {self.number} recorded: {len(demo)} actions, "
                       f"return {number(self.episode.ret, '+g')}, "
                       f"{self.episode.seconds:.1f} s of robot time. n for a new "
                       f"one.")  # fmt: skip
        self.model.add_demonstrations([Recorded(self.number, demo)])

    def _draw_trails(self) -> None:
        demos = self.model.demonstrations
        self.map.show_trails([r.demonstration.poses for r in demos] if self.trails else [])

    def _draw_trail(self) -> None:
        """The trail of the demonstration under way."""
        poses = self.recorder.poses if self.recorder is not None else []
        self.map.show_trail([p[:2] for p in poses])

    # -- driving ----------------------------------------------------------------------------

    def action_drive(self, name: str) -> None:
        if self.cells.active:  # the H inspector: the arrow keys move the selected cell
            self.action_cursor(CELL_MOVES[name])
            return
        if self.recorder is None:
            return
        now = time.perf_counter()
        outcome = self.teleop.press(int(ACTIONS[name]), now)
        if outcome == "started":
            self._key_time = now
            self._timer.resume()
            self._on_tick()

    def _on_tick(self) -> None:
        if self.teleop is None or not self.teleop.busy:
            self._timer.pause()
            return
        frame, done = self.teleop.advance(time.perf_counter())
        if frame is not None:
            self._frame = frame
            self._readings = frame.readings
            self.backoff = frame.phase == "backoff"
            self._show_robot()
            self._show_status(*self._phase())
            if self._key_time is not None:
                key_time, self._key_time = self._key_time, None
                self.call_after_refresh(self._motion_shown, key_time)
        if done:
            self._action_done(self.teleop.motion.action, self.teleop.motion.outcome)

    def _motion_shown(self, key_time: float) -> None:
        self.metrics["key_to_motion"].append(time.perf_counter() - key_time)

    def _action_done(self, action: int, outcome: Outcome) -> None:
        self.recorder.record(action, outcome.x, outcome.y, outcome.k)
        self.episode.steps += 1
        self.episode.ret += outcome.reward
        self.episode.seconds += outcome.seconds
        self.last_reward = outcome.reward
        self.backoff = bool(outcome.backed_off)
        self._frame = None
        self.map.show_trail([p[:2] for p in self.recorder.poses])
        if outcome.backed_off:
            self.write_log(f"back-off: a sonar read under its threshold, reward "
                           f"{number(outcome.reward, '+g')}")  # fmt: skip
            self.post_message(LessonEvent("backoff"))
            self.set_timer(0.6, self._end_flash)
        waiting = self.teleop.finish()
        if outcome.terminal:
            self._finish_demonstration()
            waiting = None
        if waiting is not None:
            self.teleop.start(waiting, time.perf_counter())
            self._on_tick()
        else:
            self._timer.pause()
            if self.teleop.dropped:
                n = self.teleop.dropped
                self.write_log(f"{n} key press{'es' if n != 1 else ''} dropped while the "
                               f"robot moved")  # fmt: skip
                self.teleop.dropped = 0
        physics = self.model.physics
        self._readings = physics.readings() if not self.teleop.busy else self._readings
        self._show_robot()
        if self.heat_heading is None:  # the favoured actions shown are the robot's heading's
            self._show_marks()
        self._refresh()
        self.post_message(LessonEvent("moved"))  # the lesson's live values follow the robot

    def _end_flash(self) -> None:
        self.backoff = False
        self._later("robot")

    def robot_pose(self) -> tuple[float, float, float] | None:
        """The robot's pose (x, y, θ) as shown, or None before the lab is ready."""
        return self._pose()

    def _pose(self) -> tuple[float, float, float] | None:
        if self.model.physics is None:
            return None
        if self._frame is not None:
            return self._frame.x, self._frame.y, self._frame.theta
        return self.model.physics.pose

    def _show_robot(self) -> None:
        pose = self._pose()
        self.map.show_robot(None if pose is None else Robot(*pose, flash=self.backoff))
        self._show_rays(pose)

    def _show_rays(self, pose: tuple[float, float, float] | None) -> None:
        if not self.sonar or pose is None or self._readings is None:
            self.map.show_rays(None)
            return
        from hfdlab.sim.physics import sonar_rays
        from hfdlab.sim.robot import SONAR_RANGE

        rays = []
        for (ox, oy, dx, dy), r in zip(sonar_rays(*pose), self._readings, strict=True):
            rays.append((ox, oy, ox + r * dx, oy + r * dy, r < SONAR_RANGE))
        self.map.show_rays(rays)

    # -- the heuristic ------------------------------------------------------------------------

    def _recompute_heuristic(self) -> None:
        self._spreader.request(self.model.lab, self.model.pairs(), self.model.params)

    def _spread(self, lab: Lab, pairs: list[tuple[int, int]], params: Params) -> None:
        """In a thread worker (see `_spreader`): H of these pairs with these parameters
        (η, τ, radius and the open choices)."""
        from hfdlab.core.heuristics import coverage_from_params, from_params

        h = from_params(lab, pairs, params)
        self.post_message(HeuristicReady(h, coverage_from_params(lab, h, params, pairs),
                                         params, len(pairs)))  # fmt: skip

    def on_heuristic_ready(self, message: HeuristicReady) -> None:
        # A stale one (a newer spreading is on its way) is refused by the model.
        self.model.set_heuristic(message.h, message.coverage, message.params,
                                 message.pairs_count)  # fmt: skip

    def heat_values(self) -> np.ndarray | None:
        """Per cell (ny, nx): H's max over headings and actions, or over actions at the
        chosen heading."""
        m = self.model
        if m.h is None:
            return None
        h = m.h.reshape(m.lab.ny, m.lab.nx, HEADINGS, -1)
        if self.heat_heading is None:
            return h.max(axis=(2, 3))
        return h[:, :, self.heat_heading, :].max(axis=2)

    def _heat_label(self) -> str:
        if self.heat_heading is None:
            return "max over θ, a"
        return f"θ {self.heat_heading * BIN_DEGREES:g}° (k {self.heat_heading}), max over a"

    def _show_heat(self) -> None:
        legend = self.query_one(Legend)
        eta = self.model.params.eta
        if not self.overlay or self.model.h is None:
            self.map.show_heat(None, eta)
            self.map.show_marks(None)
            legend.heat = ""
            legend.set_class(False, "-heat")
            return
        self.map.show_heat(self.heat_values(), HEAT_SCALE)
        self._show_marks()
        legend.eta = HEAT_SCALE
        legend.set_class(True, "-heat")

    def _show_marks(self) -> None:
        """The action H favours in each cell, at the heading the legend names (the one
        chosen with , and ., else the robot's: both follow it as it turns)."""
        if not self.overlay or self.model.h is None:
            return
        heading = self._marks_heading()
        self.map.show_marks(favoured_marks(self.model, heading))
        self.query_one(Legend).heat = (
            f"{self._heat_label()}; → ↻ ↺ what H favours at θ {heading * BIN_DEGREES:g}°; "
            f"scale: η = {HEAT_SCALE:g}, now η = {self.model.params.eta:g}")

    def _marks_heading(self) -> int:
        """The heading whose favoured actions the heat map shows: the one chosen (, .),
        else the robot's."""
        if self.heat_heading is not None:
            return self.heat_heading
        physics = self.model.physics
        return int(physics.k) if physics is not None else 0


    def _log_param_change(self) -> None:
        """τ 0.50 → 0.40: H re-spread, coverage unchanged (once H has been spread)."""
        if self._param_change is None:
            return
        before, was = self._param_change
        self._param_change = None
        now = self.model.params
        changes = [f"{NAMES.get(name, name)} {_fmt(getattr(before, name))} → "
                   f"{_fmt(getattr(now, name))}" for name in Params.names()
                   if getattr(before, name) != getattr(now, name)]  # fmt: skip
        if not changes:
            return
        cov = self.model.coverage
        if was is None or cov is None:
            coverage = f"coverage {cov:.0%}" if cov is not None else ""
        elif round(was, 3) == round(cov, 3):
            coverage = f"coverage unchanged ({cov:.0%})"
        else:
            coverage = f"coverage {was:.0%} → {cov:.0%}"
        line = f"{', '.join(changes)}: H re-spread, {coverage}"
        if before.eta != now.eta:
            line += (f"; in eq. (4) ξ·H now outweighs a difference in Q of up to "
                     f"{now.xi * now.eta:g} where demonstrated")  # fmt: skip
        if not self.model.demonstrations:
            line += " (no demonstrations yet: t for the teacher's)"
        self.write_log(line)

    # -- the teacher ---------------------------------------------------------------------------

    def action_teacher(self) -> None:
        self.teacher_loading = True
        self.refresh_bindings()
        self.write_log(f"the scripted teacher drives {keys.TEACHER_DEMOS} demonstrations …")
        self._teach(self.model.seed, self.model.params)

    @work(thread=True, exclusive=True, group="teacher")
    def _teach(self, seed: int, params: Params) -> None:
        from hfdlab.core.demo_sets import NoSetError, default_set

        # The set hfdlab train and the training screen take: the first of the teacher
        # stream whose coverage (with the lab's τ, η and radius) lies within 64 ± 2 %.
        try:
            chosen = default_set(self.model.lab, params, seed, keys.TEACHER_DEMOS)
        except NoSetError as exc:
            self.app.call_from_thread(self._teacher_failed, str(exc))
            return
        self.post_message(TeacherReady(chosen.demonstrations, seed, chosen.describe()))

    def _teacher_failed(self, reason: str) -> None:
        self.teacher_loading = False
        self.refresh_bindings()
        self.write_log(f"no teacher set: {reason}")

    def on_teacher_ready(self, message: TeacherReady) -> None:
        self.teacher_loading = False
        first = self.model.next_number(self.number)
        self.write_log(f"{message.description} (seed {message.seed}: the first within 64 ± 2 %, "
                       f"as hfdlab train takes)")  # fmt: skip
        self.model.add_demonstrations([Recorded(first + n, d)
                                       for n, d in enumerate(message.demonstrations)])  # fmt: skip

    def action_demonstrations(self) -> None:
        self.app.toggle_modal("demos", self._demos_screen)

    def _demos_screen(self) -> DemosScreen:
        """The list of the demonstrations recorded now."""
        rows = []
        for r in self.model.demonstrations:
            d = r.demonstration
            x, y, k = d.poses[0]
            rows.append((r.number, f"{r.number:>3}  {d.source:<8} {len(d):>4} actions  from "
                         f"x {x:.2f} y {y:.2f} θ {k * BIN_DEGREES:g}°"))  # fmt: skip
        # Its deletions go up to the app, which hands them to the model.
        return DemosScreen(rows)

    # -- other keys ------------------------------------------------------------------------------

    def action_new(self) -> None:
        self.start_demonstration(*self.model.next_start())

    def action_discard(self) -> None:
        x, y, k = self.recorder.poses[0]
        steps = len(self.recorder.actions)
        self.recorder = None  # so that start_demonstration does not report it again
        self.write_log(f"demonstration {self.number} discarded after {steps} actions; again")
        self.start_demonstration(x, y, int(k), number=self.number)

    def on_lab_map_cell_clicked(self, message: LabMap.CellClicked) -> None:
        lab = self.model.lab
        if lab is None:
            return
        i, j = message.i, message.j
        if self.cells.active:  # the H inspector: a click selects, it starts nothing
            self._select_cell((i, j))
            return
        if not lab.reachable[j, i] or lab.goal[j, i]:
            self.write_log(f"cell ({i}, {j}) is no start cell: the robot does not fit there, "
                           f"it lies in the goal or the goal cannot be reached from "
                           f"it")  # fmt: skip
            return
        physics = self.model.physics
        k = physics.k if physics is not None else 0
        self.start_demonstration(*lab.centre(i, j), k)

    def action_overlay(self) -> None:
        self.overlay = not self.overlay
        self._later("heat")

    def action_heading(self, step: int) -> None:
        # max → 0 → 1 → … → 15 → max, and back
        order = [None, *range(HEADINGS)]
        self.heat_heading = order[(order.index(self.heat_heading) + step) % len(order)]
        self._later("heat")

    def action_param(self, name: str, step: int) -> None:
        p = self.model.params
        if name == "tau":
            value = round(min(max(p.tau + step * TAU_STEP, TAU_STEP), 1.0), 2)
        elif name == "eta":
            value = min(max(p.eta + step * ETA_STEP, 1.0), 100.0)
        else:
            value = min(max(p.radius + step, 0), 40)
        self.model.set_params(replace(p, **{name: value}))

    def show_view(self, view: str) -> None:
        """What a lesson's chapter shows here: the map, the heat map, the sonars or the
        H inspector (lessons.SCREENS["lab"])."""
        if view != "h-inspector" and self.cells.active:
            self.action_cells_off()
        self.overlay = view in ("heat", "h-inspector")
        self.sonar = view == "sonar"
        self._show_heat()
        self._show_robot()
        if view == "h-inspector" and not self.cells.active and self.model.ready:
            self.action_cells()
        self._refresh()

    # -- the H inspector ---------------------------------------------------------------------

    def action_cells(self) -> None:
        if self.cells.active:
            self.action_cells_off()
            return
        pose = self._pose()
        cell = self.model.lab.cell_of(*pose[:2]) if pose is not None else (0, 0)
        if not self.overlay:
            self.overlay = True
            self._show_heat()
        self.write_log("H inspector: the arrow keys (or a click) select a cell, Enter lists "
                       "every value with its source, c or Esc goes back to driving")  # fmt: skip
        self._select_cell(cell)

    def action_cells_off(self) -> None:
        self.cells.select(None)
        self.map.show_cursor(None)
        self.query_one("#side").set_class(False, "-cells")
        self._refresh()

    def action_cursor(self, direction: str) -> None:
        if self.cells.active:
            lab = self.model.lab
            self._select_cell(self.cells.move(direction, lab.nx, lab.ny))

    def _select_cell(self, cell: tuple[int, int]) -> None:
        self.cells.select(cell)
        self.map.show_cursor(cell)
        self.query_one("#side").set_class(True, "-cells")
        self._show_cell(log=True)
        self.post_message(LessonEvent("cell"))
        self.refresh_bindings()

    def _show_cell(self, log: bool = False) -> None:
        if not self.cells.active or self.model.lab is None:
            return
        heading = self._marks_heading()
        self.query_one("#hcell", Static).update(self.cells.panel(self.model, heading))
        if log and self.compact:  # no room beside the map: the log says it in one line
            i, j = self.cells.cell
            src = self.cells.sources(self.model)[heading]
            best = max(range(3), key=lambda a: 0.0 if src[a] is None else src[a].value)
            what = (src[best].formula() if src[best] is not None else "H = 0 here")
            self.write_log(f"cell ({i}, {j}), k {heading}: {what} · Enter: all 48")

    def action_cell_sources(self) -> None:
        from .h_cell import CellSourcesScreen

        if self.cells.active:
            i, j = self.cells.cell
            self.app.push_screen(CellSourcesScreen(i, j, self.cells.listing(self.model)))

    def action_sonar(self) -> None:
        self.sonar = not self.sonar
        self._later("robot")

    def action_trails(self) -> None:
        self.trails = not self.trails
        self._later("trails")

    def action_speed(self, step: int) -> None:
        speeds = teleop_mod.SPEEDS
        index = speeds.index(self.teleop.speed) if self.teleop.speed in speeds else 3
        speed = speeds[min(max(index + step, 0), len(speeds) - 1)]
        self.teleop.set_speed(speed, time.perf_counter())
        self._later()

    def action_training(self) -> None:
        self.app.open_training()

    def action_scroll_map(self, pages: int) -> None:
        view = self.map
        (view.scroll_page_down if pages > 0 else view.scroll_page_up)(animate=False)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Keys that make no sense now are greyed out in the footer and do nothing."""
        if not self.is_active:  # under help or a dialog: its keys, and quit, count
            return False
        if not self.model.ready:
            return None
        if action == "drive":
            enabled = self.recorder is not None
        elif action == "discard":
            enabled = self.recorder is not None and bool(self.recorder.actions)
        elif action == "teacher":
            enabled = not self.teacher_loading and not any(
                r.demonstration.source == "teacher" for r in self.model.demonstrations
            )
        elif action == "demonstrations":
            enabled = bool(self.model.demonstrations)
        elif action == "heading":
            enabled = self.overlay
        elif action in ("cursor", "cell_sources", "cells_off"):
            return self.cells.active
        elif action == "speed":
            enabled = self._speed_can_change(int(parameters[0]))
        else:
            enabled = True
        return True if enabled else None

    def _speed_can_change(self, step: int) -> bool:
        speeds = teleop_mod.SPEEDS
        return (step < 0 and self.teleop.speed > speeds[0]) or (
            step > 0 and self.teleop.speed < speeds[-1]
        )

    # -- the panel --------------------------------------------------------------------------------

    def _phase(self) -> tuple[str, str]:
        if self.recorder is not None:
            moving = " · moving" if self.teleop.busy else ""
            return "recording", f"#{self.number} recording{moving}"
        if self.model.demonstrations:
            return "demonstration recorded: n for a new one", f"#{self.number} at the goal"
        return "ready", ""

    def _refresh(self) -> None:
        self._later()

    def _later(self, *parts: str) -> None:
        """Redraw the status, the footer's keys and these parts ("robot", "trail",
        "trails", "heat") within a frame; a flood of changes redraws once a frame."""
        self._dirty.update(parts)
        self._redraw.request()

    def _draw_dirty(self) -> None:
        if not self.is_mounted:
            return
        dirty, self._dirty = self._dirty, set()
        if self._readings is None and self.model.physics is not None and not self.teleop.busy:
            self._readings = self.model.physics.readings()
        if "trails" in dirty:
            self._draw_trails()
        if "trail" in dirty:
            self._draw_trail()
        if "heat" in dirty:
            self._show_heat()
        if "robot" in dirty:
            self._show_robot()
        phase, demo = self._phase()
        self._show_status(phase, demo)
        self.refresh_keys()

    def _show_status(self, phase: str, demo: str = "") -> None:
        m = self.model
        pose = self._pose()
        state = None
        if pose is not None:
            s = m.lab.pose_state(*pose)
            state = (*m.lab.decode(s), s)
        p = m.params
        info = StatusInfo(
            phase=phase, demo=demo, pose=pose, state=state, readings=self._readings,
            reward=self.last_reward, ret=self.episode.ret, steps=self.episode.steps,
            robot_seconds=self.episode.seconds, backoff=self.backoff,
            demos=len(m.demonstrations),
            teacher=sum(r.demonstration.source == "teacher" for r in m.demonstrations),
            tau=p.tau, eta=p.eta, radius=p.radius, coverage=m.coverage,
            speed=self.teleop.speed if self.teleop else self._speed,
            overlay=self._heat_label() if self.overlay else "",
            h_here=tuple(float(v) for v in m.h[state[3]]) if state and m.h is not None else None,
            xi=p.xi,
        )  # fmt: skip
        self.query_one(StatusPanel).show(info)
        self._show_cell()

    @property
    def settled(self) -> bool:
        """Ready, not moving, the teacher not driving, H spread and everything drawn."""
        return (self.model.ready and not self.teleop.busy and not self.teacher_loading
                and not self._spreader.busy and not self._redraw.pending
                and not self.query_one(LabLog).pending)  # fmt: skip


def _preparing() -> str:
    """What the lab says while its worker loads the fast engine: a cold compile takes
    tens of seconds, which nobody should take for a hang."""
    if warm.is_warm():
        return "preparing the lab: loading the fast engine…"
    return (f"preparing the lab: compiling the fast engine, once on this machine "
            f"(usually {warm.USUAL}; later starts take about a second)…")


def _fmt(v: float) -> str:
    return f"{v:.2f}" if isinstance(v, float) and not float(v).is_integer() else f"{v:g}"
