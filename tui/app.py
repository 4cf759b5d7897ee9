"""The lab in the terminal: drive the Pioneer to record demonstrations and watch the
heuristic that HfDAQL spreads from them.

The first frame draws the room from the map file alone; a thread worker builds the
lab (its free cells need the compiled fast engine) and warms up numba, and the
app says so until it is ready. Everything the app computes comes from `sim` and
`core`; this module only wires keys, workers and widgets together.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from textual import events, work
from textual.app import App, ComposeResult
from textual.containers import Container, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Footer, Header, RichLog

from hfdlab.core.params import Params
from hfdlab.sim.maps import Map, MapError
from hfdlab.sim.robot import Action

from . import keys
from . import teleop as teleop_mod
from .messages import (
    DeleteDemonstration,
    HeuristicReady,
    LabFailed,
    LabReady,
    SessionFailed,
    SessionOpened,
    SessionSaved,
    TeacherReady,
)
from .screens.demos import DemosScreen
from .screens.dialogs import ConfirmScreen, PathScreen
from .screens.help import HelpScreen
from .screens.replay import ReplayScreen
from .widgets.legend import Legend
from .widgets.map_view import LabMap, Robot
from .widgets.status_panel import StatusInfo, StatusPanel

if TYPE_CHECKING:
    from hfdlab.core.demonstrations import Demonstration, Recorder
    from hfdlab.core.experiment import Experiment, Results
    from hfdlab.saves.session import Session
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.physics import Frame, Outcome, PhysicsEngine

HEADINGS = 16
STREAM_STARTS = 7  # derive_seed(seed, STREAM_STARTS, n): the app's n-th random start
# Wide layout from this size on: the 82 × 31 map beside the panel, the log below.
WIDE = (110, 36)
TAU_STEP, ETA_STEP = 0.05, 1.0
ACTIONS = {"forward": Action.FORWARD, "ccw": Action.TURN_CCW, "cw": Action.TURN_CW}
DEFAULT_SESSION = "session.hfd"  # what ctrl+s offers first, in the current folder
SUFFIX = ".hfd"


@dataclass
class Recorded:
    """A recorded demonstration and the number the user knows it by."""

    number: int
    demonstration: Demonstration


class HfdLabApp(App[None]):
    """Teleoperate the Pioneer, record demonstrations, show H spread from them."""

    CSS_PATH = "app.tcss"
    TITLE = "hfdlab"
    ENABLE_COMMAND_PALETTE = False

    BINDINGS = keys.BINDINGS

    def __init__(
        self,
        room: Map | None = None,
        *,
        lab: Lab | None = None,
        seed: int = 0,
        start: tuple[float, float, int] | None = None,
        speed: float = teleop_mod.DEFAULT_SPEED,
        launched: float | None = None,
        session: Session | None = None,
        session_path: str | Path | None = None,
    ):
        """`room` is the map to open (or the lab itself, ready made); `start` the pose
        (x, y, heading bin) of the first demonstration, else a seeded random one. A
        `session` (loaded from `session_path`) is adopted once the lab is ready and
        opens in replay mode; pass its lab as `lab`."""
        super().__init__()
        if room is None and lab is None:
            raise ValueError("HfdLabApp needs a map or a lab")
        self.room = lab.map if lab is not None else room
        self.seed = seed
        self.params = Params()
        self.metrics: dict[str, float | list[float]] = {"key_to_motion": []}
        self.error: str | None = None  # why the map was refused, for the command line
        self._given_lab = lab
        self._first_start = start
        self._speed = speed
        self._launched = time.perf_counter() if launched is None else launched
        # Set once the lab is ready.
        self.lab: Lab | None = None
        self.physics: PhysicsEngine | None = None
        self.teleop: teleop_mod.Teleop | None = None
        # The demonstration under way and the recorded ones.
        self.recorder: Recorder | None = None
        self.number = 0  # of the demonstration under way (or the last one)
        self.demonstrations: list[Recorded] = []
        self.episode = {"steps": 0, "return": 0.0, "seconds": 0.0}
        self.last_reward: float | None = None
        self.backoff = False
        self.starts = 0  # random starts drawn so far
        # The heuristic and what is shown.
        self.h: np.ndarray | None = None
        self.coverage: float | None = None
        self.overlay = False
        self.heat_heading: int | None = None  # None: max over headings
        self.sonar = False
        self.trails = True
        self.teacher_loading = False
        self._frame: Frame | None = None  # the latest pose shown while moving
        self._readings: np.ndarray | None = None
        self._key_time: float | None = None
        # Saved sessions: the results and greedy run that a save writes (the training
        # screen sets them), the file last saved or opened, the protocol it held.
        self.results: Results | None = None
        self.greedy: np.ndarray | None = None  # (n, 3) poses x, y, k
        self.session_path: Path | None = Path(session_path) if session_path else None
        self.saved_experiment: Experiment | None = None
        self.session_busy = False  # saving or opening in a worker
        self._opening = session

    # -- layout -------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        yield Header(icon="◆")
        with Container(id="main"):
            with Vertical(id="left"):
                yield LabMap(self.room, id="map")
                yield Legend(id="legend")
            side = VerticalScroll(id="side")
            side.can_focus = False
            with side:
                yield StatusPanel(id="status")
        log = RichLog(id="log", max_lines=500, wrap=True)
        log.can_focus = False
        yield log
        yield Footer()

    @property
    def map(self) -> LabMap:
        return self.query_one(LabMap)

    def on_mount(self) -> None:
        self.sub_title = self.room.name
        self._timer = self.set_interval(1 / teleop_mod.FPS, self._on_tick, pause=True)
        self._layout_for(self.size.width, self.size.height)
        self._show_status("preparing the lab: compiling the fast engine (numba)…")
        self._log(f"opening {self.room.name} ({Path(self.room.source).name}); preparing the lab …")
        self.call_after_refresh(self._first_frame_shown)
        self._prepare_lab()

    def _first_frame_shown(self) -> None:
        self.metrics["first_frame"] = time.perf_counter() - self._launched

    def on_resize(self, event: events.Resize) -> None:
        self._layout_for(event.size.width, event.size.height)

    def _layout_for(self, width: int, height: int) -> None:
        compact = width < WIDE[0] or height < WIDE[1]
        self.set_class(compact, "compact")
        self.query_one(StatusPanel).compact = compact

    # -- preparing the lab (a thread: numba compiles or loads its cache) -------------------

    @work(thread=True, exclusive=True, group="lab")
    def _prepare_lab(self) -> None:
        started = time.perf_counter()
        try:
            from hfdlab.sim import engine
            from hfdlab.sim.lab import Lab
            from hfdlab.sim.physics import PhysicsEngine
            from hfdlab.sim.rng import seed_state

            lab = self._given_lab or Lab.from_map(self.room)
            # Compile (or load from numba's cache) every compiled function the app calls.
            x, y, k = engine.random_start(lab.world, seed_state(0))
            engine.step(lab.world, x, y, k, int(Action.FORWARD))
            engine.state_index(lab.world, x, y, k)
            physics = PhysicsEngine(lab)
        except MapError as exc:
            self.post_message(LabFailed(str(exc)))
            return
        self.post_message(LabReady(lab, physics, time.perf_counter() - started))

    def on_lab_failed(self, message: LabFailed) -> None:
        self.error = message.error
        self.exit(return_code=2)

    def on_lab_ready(self, message: LabReady) -> None:
        self.lab, self.physics = message.lab, message.physics
        self.metrics["lab_ready"] = time.perf_counter() - self._launched
        self.teleop = teleop_mod.Teleop(self.physics, self._speed)
        self.map.show_lab(self.lab.free, self.lab.reachable)
        free = int(self.lab.free.sum())
        self.metrics["lab_worker"] = message.seconds
        self._log(f"lab ready: {free} free cells, "
                  f"{len(self.lab.world.start_cells)} start cells. Drive with ↑ ← →, "
                  f"? for every key.")  # fmt: skip
        if self._opening is not None:
            session, self._opening = self._opening, None
            self.adopt_session(session, self.session_path)
            self.open_replay(session, self.session_path)
            return
        if self._first_start is not None:
            self.start_demonstration(*self._first_start)
        else:
            self.start_demonstration(*self._random_start())
        self._recompute_heuristic()

    @property
    def ready(self) -> bool:
        return self.lab is not None

    # -- demonstrations -------------------------------------------------------------------

    def _random_start(self) -> tuple[float, float, int]:
        from hfdlab.sim import engine
        from hfdlab.sim.rng import derive_seed, seed_state

        self.starts += 1
        rng = seed_state(derive_seed(self.seed, STREAM_STARTS, self.starts))
        x, y, k = engine.random_start(self.lab.world, rng)
        return float(x), float(y), int(k)

    def start_demonstration(self, x: float, y: float, k: int, number: int | None = None) -> None:
        """Place the robot at (x, y), heading bin k, and start recording from there."""
        from hfdlab.core.demonstrations import Recorder

        if self.recorder is not None and self.recorder.actions:
            self._log(f"demonstration {self.number} dropped after "
                      f"{len(self.recorder.actions)} actions")  # fmt: skip
        self.teleop.stop()
        self._timer.pause()
        self.physics.reset(x, y, k)
        self.recorder = Recorder(self.lab, x, y, k)
        self.number = self._next_number() if number is None else number
        self.episode = {"steps": 0, "return": 0.0, "seconds": 0.0}
        self.last_reward, self.backoff, self._frame = None, False, None
        self._readings = self.physics.readings()
        self._log(f"demonstration {self.number}: start at x {x:.2f} m, y {y:.2f} m, "
                  f"θ {k * 22.5:g}°")  # fmt: skip
        self._show_robot()
        self.map.show_trail([(x, y)])
        self._refresh()

    def _next_number(self) -> int:
        return max([r.number for r in self.demonstrations] + [self.number]) + 1

    def _finish_demonstration(self) -> None:
        demo = self.recorder.finish("keyboard")
        self.demonstrations.append(Recorded(self.number, demo))
        self.recorder = None
        self._log(f"goal! demonstration {self.number} recorded: {len(demo)} actions, return "
                  f"{self.episode['return']:+g}, {self.episode['seconds']:.1f} s of robot "
                  f"time. n for a new one.")  # fmt: skip
        self._trails_changed()
        self._recompute_heuristic()

    def _trails_changed(self) -> None:
        trails = [r.demonstration.poses for r in self.demonstrations] if self.trails else []
        self.map.show_trails(trails)

    # -- driving ----------------------------------------------------------------------------

    def action_drive(self, name: str) -> None:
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
        self.episode["steps"] += 1
        self.episode["return"] += outcome.reward
        self.episode["seconds"] += outcome.seconds
        self.last_reward = outcome.reward
        self.backoff = bool(outcome.backed_off)
        self._frame = None
        self.map.show_trail([p[:2] for p in self.recorder.poses])
        if outcome.backed_off:
            self._log(f"back-off: a sonar read under its threshold, reward {outcome.reward:+g}")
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
                self._log(f"{n} key press{'es' if n != 1 else ''} dropped while the robot moved")
                self.teleop.dropped = 0
        self._readings = self.physics.readings() if not self.teleop.busy else self._readings
        self._show_robot()
        self._refresh()

    def _end_flash(self) -> None:
        self.backoff = False
        self._show_robot()
        self._refresh()

    def _pose(self) -> tuple[float, float, float] | None:
        if self.physics is None:
            return None
        if self._frame is not None:
            return self._frame.x, self._frame.y, self._frame.theta
        return self.physics.pose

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

    def pairs(self) -> list[tuple[int, int]]:
        """Every recorded (state, action) pair, in recording order."""
        return [p for r in self.demonstrations for p in r.demonstration.pairs()]

    def _recompute_heuristic(self) -> None:
        self._spread(self.pairs(), self.params)

    @work(thread=True, exclusive=True, group="heuristic")
    def _spread(self, pairs: list[tuple[int, int]], params: Params) -> None:
        from textual.worker import get_current_worker

        from hfdlab.core.heuristics import coverage, spread

        h = spread(self.lab, pairs, params.eta, params.tau, params.radius)
        if not get_current_worker().is_cancelled:
            self.post_message(HeuristicReady(h, coverage(self.lab, h), params, len(pairs)))

    def on_heuristic_ready(self, message: HeuristicReady) -> None:
        if message.params != self.params or message.pairs_count != len(self.pairs()):
            return  # a newer spreading is on its way
        self.h, self.coverage = message.h, message.coverage
        self._show_heat()
        self._refresh()

    def heat_values(self) -> np.ndarray | None:
        """Per cell (ny, nx): H's max over headings and actions, or over actions at the
        chosen heading."""
        if self.h is None:
            return None
        h = self.h.reshape(self.lab.ny, self.lab.nx, HEADINGS, -1)
        if self.heat_heading is None:
            return h.max(axis=(2, 3))
        return h[:, :, self.heat_heading, :].max(axis=2)

    def _heat_label(self) -> str:
        if self.heat_heading is None:
            return "max over θ, a"
        return f"θ {self.heat_heading * 22.5:g}° (k {self.heat_heading}), max over a"

    def _show_heat(self) -> None:
        legend = self.query_one(Legend)
        if not self.overlay or self.h is None:
            self.map.show_heat(None, self.params.eta)
            legend.heat = ""
            legend.set_class(False, "-heat")
            return
        self.map.show_heat(self.heat_values(), self.params.eta)
        legend.eta = self.params.eta
        legend.heat = self._heat_label()
        legend.set_class(True, "-heat")

    # -- the teacher ---------------------------------------------------------------------------

    def action_teacher(self) -> None:
        self.teacher_loading = True
        self.refresh_bindings()
        self._log(f"the scripted teacher drives {keys.TEACHER_DEMOS} demonstrations …")
        self._teach(self.seed)

    @work(thread=True, exclusive=True, group="teacher")
    def _teach(self, seed: int) -> None:
        from hfdlab.core.demonstrations import teacher_demonstrations

        demos = teacher_demonstrations(self.lab, keys.TEACHER_DEMOS, seed)
        self.post_message(TeacherReady(demos, seed))

    def on_teacher_ready(self, message: TeacherReady) -> None:
        self.teacher_loading = False
        for demo in message.demonstrations:
            self.demonstrations.append(Recorded(self._next_number(), demo))
        lengths = ", ".join(str(len(d)) for d in message.demonstrations)
        self._log(f"teacher: {len(message.demonstrations)} demonstrations of {lengths} "
                  f"actions (seed {message.seed})")  # fmt: skip
        self._trails_changed()
        self._recompute_heuristic()
        self._refresh()

    def action_demonstrations(self) -> None:
        rows = []
        for r in self.demonstrations:
            d = r.demonstration
            x, y, k = d.poses[0]
            rows.append((r.number, f"{r.number:>3}  {d.source:<8} {len(d):>4} actions  from "
                         f"x {x:.2f} y {y:.2f} θ {k * 22.5:g}°"))  # fmt: skip
        self.push_screen(DemosScreen(rows))

    def on_delete_demonstration(self, message: DeleteDemonstration) -> None:
        self.demonstrations = [r for r in self.demonstrations if r.number != message.number]
        self._log(f"demonstration {message.number} deleted")
        self._trails_changed()
        self._recompute_heuristic()
        self._refresh()

    # -- other keys ------------------------------------------------------------------------------

    def action_new(self) -> None:
        self.start_demonstration(*self._random_start())

    def action_discard(self) -> None:
        x, y, k = self.recorder.poses[0]
        steps = len(self.recorder.actions)
        self.recorder = None  # so that start_demonstration does not report it again
        self._log(f"demonstration {self.number} discarded after {steps} actions; again")
        self.start_demonstration(x, y, int(k), number=self.number)

    def on_lab_map_cell_clicked(self, message: LabMap.CellClicked) -> None:
        if not self.ready:
            return
        i, j = message.i, message.j
        if not self.lab.reachable[j, i] or self.lab.goal[j, i]:
            self._log(f"cell ({i}, {j}) is no start cell: the robot does not fit there, "
                      f"it lies in the goal or the goal cannot be reached from it")  # fmt: skip
            return
        k = self.physics.k if self.physics is not None else 0
        self.start_demonstration(*self.lab.centre(i, j), k)

    def action_overlay(self) -> None:
        self.overlay = not self.overlay
        self._show_heat()
        self._refresh()

    def action_heading(self, step: int) -> None:
        # max → 0 → 1 → … → 15 → max, and back
        order = [None, *range(HEADINGS)]
        self.heat_heading = order[(order.index(self.heat_heading) + step) % len(order)]
        self._show_heat()
        self._refresh()

    def action_param(self, name: str, step: int) -> None:
        p = self.params
        if name == "tau":
            value = round(min(max(p.tau + step * TAU_STEP, TAU_STEP), 1.0), 2)
        elif name == "eta":
            value = min(max(p.eta + step * ETA_STEP, 1.0), 100.0)
        else:
            value = min(max(p.radius + step, 0), 40)
        self.params = replace(p, **{name: value})
        self._recompute_heuristic()
        self._refresh()

    def action_sonar(self) -> None:
        self.sonar = not self.sonar
        self._show_robot()

    def action_trails(self) -> None:
        self.trails = not self.trails
        self._trails_changed()

    def action_speed(self, step: int) -> None:
        speeds = teleop_mod.SPEEDS
        index = speeds.index(self.teleop.speed) if self.teleop.speed in speeds else 3
        speed = speeds[min(max(index + step, 0), len(speeds) - 1)]
        self.teleop.set_speed(speed, time.perf_counter())
        self._refresh()

    def action_help(self) -> None:
        self.push_screen(HelpScreen(self.key_rows()))

    # -- training (tui/training_screen.py): one screen, kept while the app runs ----------------

    def action_training(self) -> None:
        from .screens.training import TrainingScreen  # imports the learning code

        # Installed, so that going back to the lab keeps it (and a training running).
        screen = getattr(self, "_training", None)
        if screen is not None and screen.lab is not self.lab:  # a session brought another map
            self.uninstall_screen(screen)
            screen = None
        if screen is None:
            screen = self._training = TrainingScreen(self.lab, self.params)
            self.install_screen(screen, "training")
        screen.take_lab([r.demonstration for r in self.demonstrations], self.params,
                        self.results)  # fmt: skip
        self.push_screen(screen)

    def on_training_screen_results_ready(self, message) -> None:
        self.results = message.results
        self.greedy = None  # a greedy run belongs to the results it was run on
        self._log(f"training {'stopped' if not message.results.complete else 'finished'}: "
                  f"the results are the session's (ctrl+s saves them)")  # fmt: skip

    def on_policy_view_greedy_ran(self, message) -> None:
        self.greedy = message.poses

    def key_rows(self) -> list[tuple[str, str]]:
        return keys.key_rows()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Keys that make no sense now are greyed out in the footer and do nothing."""
        if action == "quit":
            return True
        if action in ("save_session", "open_session"):
            return self._session_keys(action)
        if len(self.screen_stack) > 1:  # help or the list is open: it has the keys
            return False
        if action == "help":
            return True
        if not self.ready:
            return None
        if action == "drive":
            enabled = self.recorder is not None
        elif action == "discard":
            enabled = self.recorder is not None and bool(self.recorder.actions)
        elif action == "teacher":
            enabled = not self.teacher_loading and not any(
                r.demonstration.source == "teacher" for r in self.demonstrations
            )
        elif action == "demonstrations":
            enabled = bool(self.demonstrations)
        elif action == "heading":
            enabled = self.overlay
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

    # -- saved sessions: ctrl+s saves, ctrl+o opens ------------------------------------------

    def current_session(self) -> tuple[Session, str]:
        """The session as it stands, and a note on what the file will hold: the lab, the
        recorded demonstrations (with results: those the results were trained on, so that
        a re-run reproduces them), the results and the greedy run, if any."""
        from hfdlab.core.experiment import Experiment
        from hfdlab.saves.session import Session

        demos = [r.demonstration for r in self.demonstrations]
        if self.results is not None:
            trained = list(self.results.demonstrations)
            note = ""
            if not _same_demonstrations(trained, demos):
                note = (f"it holds the {len(trained)} demonstrations the results were trained "
                        f"on, not the {len(demos)} in the lab now")  # fmt: skip
            exp = self.results.experiment
            return Session(self.lab, exp, trained, self.results, self.greedy), note
        exp = replace(self.saved_experiment or Experiment(), seed=self.seed, params=self.params)
        return Session(self.lab, exp, demos, None, self.greedy), ""

    def action_save_session(self) -> None:
        default = str(self.session_path or DEFAULT_SESSION)
        hint = "The lab, the demonstrations and any results; a .hfd file."
        self.push_screen(PathScreen("Save the session to", default, hint), self._save_to)

    def _save_to(self, answer: str | None) -> None:
        if answer is None:
            return
        path = Path(answer).expanduser()
        if not path.suffix:
            path = path.with_suffix(SUFFIX)
        if path.is_dir():
            self._session_failed(f"{path}: is a folder, not a file", "save")
        elif not (path.parent if str(path.parent) else Path(".")).is_dir():
            self._session_failed(f"{path}: no such folder {path.parent}", "save")
        elif path.exists():
            question = f"{path} exists. Overwrite it?"
            self.push_screen(ConfirmScreen(question, "overwrite", "keep it"),
                             lambda yes: self._save(path) if yes else None)  # fmt: skip
        else:
            self._save(path)

    def _save(self, path: Path) -> None:
        session, note = self.current_session()
        try:
            session.experiment.check()
        except ValueError as exc:
            self._session_failed(f"{path}: cannot save this session ({exc})", "save")
            return
        self.session_busy = True
        self.refresh_bindings()
        self._write_session(session, path, note)

    @work(thread=True, exclusive=True, group="session")
    def _write_session(self, session: Session, path: Path, note: str) -> None:
        from hfdlab.saves.session import save_session

        started = time.perf_counter()
        try:
            save_session(path, session)
        except OSError as exc:
            self.post_message(SessionFailed(f"{path}: cannot write ({exc.strerror or exc})",
                                            "save"))  # fmt: skip
            return
        self.post_message(SessionSaved(path, path.stat().st_size,
                                       time.perf_counter() - started, note))  # fmt: skip

    def on_session_saved(self, message: SessionSaved) -> None:
        self.session_busy = False
        self.session_path = message.path
        what = f"{len(self.demonstrations)} demonstrations" if not self.results else "results"
        line = (f"saved the session to {message.path} ({message.size / 1e6:.2f} MB, "
                f"{message.seconds:.2f} s)")  # fmt: skip
        self._log(line + (f"; {message.note}" if message.note else ""))
        self.notify(f"{message.path.name}: {what} saved" + (f"; {message.note}"
                    if message.note else ""), title="saved")  # fmt: skip
        self.refresh_bindings()

    def action_open_session(self) -> None:
        default = str(self.session_path or DEFAULT_SESSION)
        hint = "A .hfd file: it replaces the session in the lab (save it first)."
        self.push_screen(PathScreen("Open a session file", default, hint), self._open_from)

    def _open_from(self, answer: str | None) -> None:
        if answer is None:
            return
        path = Path(answer).expanduser()
        self.session_busy = True
        self.refresh_bindings()
        self._log(f"opening {path} …")
        self._read_session(path)

    @work(thread=True, exclusive=True, group="session")
    def _read_session(self, path: Path) -> None:
        from hfdlab.saves.container import SessionError
        from hfdlab.saves.session import load_session

        started = time.perf_counter()
        try:
            session = load_session(path)
        except SessionError as exc:
            self.post_message(SessionFailed(str(exc), "open"))
            return
        except Exception as exc:  # a hole in the checks: say so, and lose nothing
            self.post_message(SessionFailed(f"{path}: cannot be read ({type(exc).__name__}: "
                                            f"{exc})", "open"))  # fmt: skip
            return
        self.post_message(SessionOpened(session, path, time.perf_counter() - started))

    def on_session_opened(self, message: SessionOpened) -> None:
        self.session_busy = False
        self.adopt_session(message.session, message.path)
        self._log(f"opened {message.path} in {message.seconds:.2f} s")
        self.open_replay(message.session, message.path)

    def on_session_failed(self, message: SessionFailed) -> None:
        self._session_failed(message.error, message.doing)

    def _session_failed(self, error: str, doing: str) -> None:
        """One line, as a notification and in the log; the session in the app is as it was."""
        self.session_busy = False
        title = "cannot save" if doing == "save" else "cannot open"
        self.notify(error, title=title, severity="error", timeout=10)
        self._log(f"{title}: {error}")
        self.refresh_bindings()

    def adopt_session(self, session: Session, path: Path | None = None) -> None:
        """Make a session the app's own: its lab, demonstrations, parameters, seed, results
        and greedy run replace what the app held."""
        from hfdlab.sim.physics import PhysicsEngine

        self.teleop.stop()
        self._timer.pause()
        # The same room keeps the app's lab (and the training screen made for it).
        if session.lab.map.to_toml() != self.lab.map.to_toml():
            self.lab, self.room = session.lab, session.lab.map
            self.physics = PhysicsEngine(self.lab)
            self.teleop = teleop_mod.Teleop(self.physics, self.teleop.speed)
            self.map.show_room(self.room)
            self.map.show_lab(self.lab.free, self.lab.reachable)
            self.sub_title = self.room.name
        exp = session.experiment
        self.params, self.seed, self.saved_experiment = exp.params, exp.seed, exp
        self.results, self.greedy = session.results, session.greedy
        self.demonstrations = [Recorded(n, d) for n, d in enumerate(session.demonstrations, 1)]
        self.recorder, self.number, self.starts = None, 0, 0
        self.h, self.coverage = None, None
        self.session_path = path
        results = "with results" if session.results is not None else "without results"
        self._log(f"session {path.name if path else ''}: {self.room.name}, "
                  f"{len(self.demonstrations)} demonstrations, {results}")  # fmt: skip
        self.start_demonstration(*self._random_start())
        self._trails_changed()
        self._show_heat()
        self._recompute_heuristic()
        self._refresh()

    def open_replay(self, session: Session, path: Path | None = None) -> None:
        """Replay mode on `session` (in place of a replay already open)."""
        screen = ReplayScreen(session, path, self.teleop.speed)
        if not screen.tracks and session.results is None:
            self.notify("the session holds no demonstrations, episodes or results to replay",
                        title="opened")  # fmt: skip
            return
        if isinstance(self.screen, ReplayScreen):
            self.pop_screen()
        self.push_screen(screen)

    def _session_keys(self, action: str) -> bool | None:
        """ctrl+s and ctrl+o work in the lab and in replay mode; ctrl+s also on the other
        full screens (training, once it is not running), never under a dialog."""
        top = self.screen
        if isinstance(top, ModalScreen):
            return False
        if not (top is self.screen_stack[0] or isinstance(top, ReplayScreen)):
            if action == "open_session":
                return False  # the screen would keep working on the old lab
            if getattr(top, "running", False):
                return None
        if not self.ready or self.session_busy or self.teacher_loading:
            return None
        if action == "open_session" and any(
            w.group == "training" and w.is_running for w in self.workers
        ):
            return None  # its results would land in the session opened
        return True

    # -- the panel and the log ------------------------------------------------------------------

    def _log(self, line: str) -> None:
        self.query_one(RichLog).write(line)

    def _phase(self) -> tuple[str, str]:
        if self.recorder is not None:
            moving = " · moving" if self.teleop.busy else ""
            return "recording", f"#{self.number} recording{moving}"
        if self.demonstrations:
            return "demonstration recorded: n for a new one", f"#{self.number} at the goal"
        return "ready", ""

    def _refresh(self) -> None:
        phase, demo = self._phase()
        self._show_status(phase, demo)
        self.refresh_bindings()

    def _show_status(self, phase: str, demo: str = "") -> None:
        pose = self._pose()
        state = None
        if pose is not None:
            s = self.lab.pose_state(*pose)
            state = (*self.lab.decode(s), s)
        p = self.params
        info = StatusInfo(
            phase=phase, demo=demo, pose=pose, state=state, readings=self._readings,
            reward=self.last_reward, ret=self.episode["return"], steps=self.episode["steps"],
            robot_seconds=self.episode["seconds"], backoff=self.backoff,
            demos=len(self.demonstrations),
            teacher=sum(r.demonstration.source == "teacher" for r in self.demonstrations),
            tau=p.tau, eta=p.eta, radius=p.radius, coverage=self.coverage,
            speed=self.teleop.speed if self.teleop else self._speed,
            overlay=self._heat_label() if self.overlay else "",
        )  # fmt: skip
        self.query_one(StatusPanel).show(info)

    @property
    def settled(self) -> bool:
        """Ready, not moving, and no worker running: what tests and snapshots wait for."""
        return (
            self.ready
            and not self.teleop.busy
            and not any(w.is_running for w in self.workers)
            and not self.teacher_loading
        )


def _same_demonstrations(a: list[Demonstration], b: list[Demonstration]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions)
        and np.array_equal(x.poses, y.poses) for x, y in zip(a, b, strict=True)
    )  # fmt: skip
