"""Replay mode: step through a saved session's demonstrations and recorded first
episodes, re-animated by the physics engine from the recorded actions and checked
against the recorded poses after each action; the session's curves, t-tests and
tables from the file, without training again; and a re-run that says whether the
experiment reproduces the saved results bit for bit.

The re-animation itself (`hfdlab.saves.replay`) lives below the app; this screen
plays it on the clock, at a chosen multiple of robot time, as the teleoperation
does: each action's frames come from the physics engine and are shown when due.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.containers import Container, Vertical
from textual.message import Message
from textual.screen import Screen
from textual.widgets import ContentSwitcher, OptionList, Static
from textual.widgets.option_list import Option

from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import BIN_DEGREES, HEADINGS

from .. import keys
from ..safe_text import printable
from ..teleop import FPS, Motion
from ..textual_leaks import Footer, Header
from ..widgets.legend import Legend
from ..widgets.map_view import LabMap, Robot
from ..workers import Throttle
from .help import HelpScreen

if TYPE_CHECKING:
    from hfdlab.saves.replay import Check, Reanimation, Track
    from hfdlab.saves.rerun import Reproduction
    from hfdlab.saves.session import Session
    from hfdlab.sim.physics import Frame


class Rerun(Enum):
    """Where the re-run of the file's experiment is (r starts it)."""

    NO_RESULTS = "no results"  # the file holds none: nothing to re-run
    NOT_RUN = "not run"
    RUNNING = "running"
    REPRODUCED = "reproduced"  # bit for bit
    DIFFERS = "differs"


SPEEDS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0)
DEFAULT_SPEED = 4.0
TAIL = 40  # the re-animated trail shows this many latest actions
# Each tick computes actions for at most this long (seconds of wall clock), so that a
# high speed plays as fast as the physics engine allows and the screen stays live.
TICK_BUDGET = 0.6 / FPS
ACTION_NAMES = {int(a): a.name for a in Action}
HELP_ABOUT = (
    "Replay mode: the saved demonstrations and the first episode of each algorithm and "
    "session, driven again by the physics engine from the recorded actions. After every "
    "action the robot's pose is compared with the recorded one; a difference over 1 cm, "
    "or another cell or heading, is shown as ⚠ DIFFERS. The results (v) are the file's, "
    "not trained again; r re-runs the experiment from the file's seeds and says whether "
    "it reproduces them bit for bit. Esc goes back to the lab with this session."
)


class ReplayScreen(Screen[None]):
    """Replays a :class:`Session`'s tracks; Esc goes back to the lab."""

    BINDINGS = keys.REPLAY_BINDINGS

    @dataclass
    class RerunProgress(Message):
        """Episodes re-run so far, of `total`."""

        done: int
        total: int

        def can_replace(self, message: Message) -> bool:
            return isinstance(message, ReplayScreen.RerunProgress)

    @dataclass
    class RerunDone(Message):
        """The re-run finished: what it found, and how long it took."""

        reproduction: Reproduction
        seconds: float

    def __init__(self, session: Session, path: str | Path | None = None,
                 speed: float = DEFAULT_SPEED):  # fmt: skip
        from hfdlab.saves.replay import tracks
        from hfdlab.sim.physics import PhysicsEngine

        super().__init__()
        self.session = session
        self.path = Path(path) if path is not None else None
        self.tracks: list[Track] = tracks(session)
        # Its own engine: the lab's robot stays where the teacher left it.
        self.physics = PhysicsEngine(session.lab)
        self.speed = speed if speed in SPEEDS else DEFAULT_SPEED
        self.index: int | None = None  # of the track being replayed
        self.reanimation: Reanimation | None = None
        self.playing = False
        self.motion: Motion | None = None
        self._motion_check: Check | None = None
        self._frame: Frame | None = None
        self._warned = False  # a disagreement was announced for this track
        self.reproduction: Reproduction | None = None
        self.rerun_state = Rerun.NOT_RUN if session.results is not None else Rerun.NO_RESULTS
        self._rerun_progress = (0, 0)
        self._rerun_seconds = 0.0
        self._cancel = threading.Event()
        # Keys change what is wanted at once; the drawing, the seeking and the switching
        # follow within a frame, so that a flood of keys (] ] ] …, v v v …) costs a few
        # redraws and at most the track's own length of re-animation.
        self._redraw = Throttle(self, self._show)
        self._target: int | None = None  # the position the keys asked for, not reached yet
        self._view_wanted = "replay-pane"
        self._view_drawing = False
        self._track_wanted: int | None = None
        self._track_apply = Throttle(self, self._load_wanted_track)
        name = self.path.name if self.path is not None else "session"
        self.sub_title = f"replay: {printable(name)}"

    # -- layout -------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        # The figures need scipy and the lab's compiled code: loaded when replay opens,
        # not when the app starts.
        from ..widgets.results_view import ResultsView

        yield Header(icon="◆")
        with ContentSwitcher(initial="replay-pane", id="replay-switcher"):
            with Container(id="replay-pane"):
                with Vertical(id="left"):
                    # the same look as the lab's map (the stylesheet's #map)
                    yield LabMap(self.session.lab.map, id="map")
                    yield Legend(id="legend")
                with Vertical(id="replay-side"):
                    options = [Option(self._track_line(t), id=str(n))
                               for n, t in enumerate(self.tracks)]  # fmt: skip
                    tracks = OptionList(*options, id="replay-tracks")
                    tracks.border_title = "track · actions (↑↓ Enter)"
                    yield tracks
                    with Vertical(id="replay-info"):
                        yield Static(id="replay-status")
                        yield Static(id="replay-check")
                        yield Static(id="replay-rerun")
            with Container(id="replay-results"):
                yield ResultsView(self.session.lab, id="replay-results-view")
        yield Footer()

    @staticmethod
    def _track_line(track: Track, loaded: bool = False) -> Text:
        """A line of the list; the track being replayed is marked (not by colour alone).
        Its label may quote the file (a demonstration's source): plain text."""
        name = printable(track.short or track.label)
        return Text(f"{'▸' if loaded else ' '}{name:<20}{len(track):>9,}")

    def on_mount(self) -> None:
        self._timer = self.set_interval(1 / FPS, self._on_tick, pause=True)
        lab = self.session.lab
        self.query_one("#map", LabMap).show_lab(lab.free, lab.reachable)
        # The file's figures and tables, from its results: nothing is trained again.
        self.query_one("#replay-results-view").show(self.session.results)
        if self.tracks:
            self.load_track(0)
        self.query_one(OptionList).focus()
        self._show()

    def on_unmount(self) -> None:
        self.stop_now()

    def stop_now(self) -> None:
        """A re-run still going stops at its next chunk of episodes."""
        self._cancel.set()

    def on_resize(self) -> None:
        self.call_after_refresh(self._show)  # the app decides compact or wide first

    @property
    def compact(self) -> bool:
        return self.app.has_class("compact")

    # -- tracks -------------------------------------------------------------------------

    def load_track(self, index: int) -> None:
        """Replay track `index` from its recorded start pose; it plays if a track was
        playing (Enter then space, typed at once, plays the new track), else it waits."""
        from hfdlab.saves.replay import Reanimation

        self._stop_motion()
        self._target = None
        previous, self.index = self.index, index
        track = self.tracks[index]
        self.reanimation = Reanimation(self.physics, track)
        self._warned = False
        view = self.query_one("#map", LabMap)
        view.show_trails([track.poses])
        view.show_trail([])
        options = self.query_one(OptionList)
        for n in {index, index if previous is None else previous}:
            options.replace_option_prompt_at_index(n, self._track_line(self.tracks[n], n == index))
        if options.highlighted != index:
            options.highlighted = index
        if self.playing:
            self._timer.resume()
        self._redraw.request()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self._track_wanted = int(event.option.id)
        self._track_apply.request()

    def _load_wanted_track(self) -> None:
        if self._track_wanted is not None and self.is_mounted:
            index, self._track_wanted = self._track_wanted, None
            self.load_track(index)

    # -- playing ------------------------------------------------------------------------

    def action_play(self) -> None:
        r = self.reanimation
        if r is None:
            return
        if self.playing:
            self.playing = False
        else:
            if r.at_end and self.motion is None:
                r.seek(0)
                self.query_one("#map", LabMap).show_trail([])
            self._target = None
            self.playing = True
            self._timer.resume()
            self._on_tick()
        self._redraw.request()

    def action_step(self, count: int) -> None:
        """`count` actions on (or back): one is animated, more are re-animated without
        frames; presses that come faster add up, and the track gets there within its
        ticks (a tick re-animates for TICK_BUDGET at most)."""
        r = self.reanimation
        if r is None:
            return
        self.playing = False
        if count == 1 and self.motion is None and self._target is None and not r.at_end:
            self._start_motion(time.perf_counter())
            self._timer.resume()
            self._on_tick()
            return
        base = self._target if self._target is not None else r.position
        self._stop_motion()
        self._target = min(max(base + count, 0), len(r.track))
        self._seek_some()
        self._redraw.request()

    def _seek_some(self) -> None:
        """Towards the position asked for: back at once, on for at most TICK_BUDGET."""
        r, target = self.reanimation, self._target
        if r is None or target is None:
            return
        if target <= r.position:
            r.seek(target)
        else:
            deadline = time.perf_counter() + TICK_BUDGET
            while r.position < target and time.perf_counter() < deadline:
                _, check = r.advance()
                if not check.agrees:
                    self._announce(check)
            r.seek(r.position)  # the robot where the re-animation stands
        if r.position == target:
            self._target = None
        else:
            self._timer.resume()  # the rest in the next ticks

    def action_restart(self) -> None:
        if self.reanimation is not None:
            self.playing = False
            self._target = None
            self._stop_motion()
            self.reanimation.seek(0)
            self._redraw.request()

    def action_speed(self, step: int) -> None:
        index = SPEEDS.index(self.speed) + step
        speed = SPEEDS[min(max(index, 0), len(SPEEDS) - 1)]
        m, now = self.motion, time.perf_counter()
        if m is not None:  # keep the action under way where it is
            m.started = now - (now - m.started) * self.speed / speed
        self.speed = speed
        self._redraw.request()

    def _start_motion(self, started: float) -> None:
        """Run the next action on the physics engine; its frames are shown when due."""
        frames, check = self.reanimation.advance(self.speed / FPS)
        self.motion = Motion(self.reanimation.track.actions[check.action], frames,
                             started - frames[0].seconds / self.speed)  # fmt: skip
        self._motion_check = check

    def _finish_motion(self) -> None:
        check = self._motion_check
        self.motion, self._motion_check, self._frame = None, None, None
        if check is not None and not check.agrees:
            self._announce(check)

    def _stop_motion(self) -> None:
        """End the action under way at once (its outcome is already known)."""
        if self.motion is not None:
            self._finish_motion()

    def _on_tick(self) -> None:
        if self._target is not None:
            self._seek_some()
            if self._target is None:
                self._timer.pause()
            self._show()
            return
        r = self.reanimation
        now = time.perf_counter()
        deadline = now + TICK_BUDGET
        if self.motion is None and self.playing and r is not None and not r.at_end:
            self._start_motion(now)
        while self.motion is not None:
            m = self.motion
            robot_time = (now - m.started) * self.speed
            last = m.frames[-1]
            if robot_time + 1e-9 < last.seconds:
                due = m.shown
                while due + 1 < len(m.frames) and m.frames[due + 1].seconds <= robot_time + 1e-9:
                    due += 1
                m.shown = max(due, 0)
                self._frame = m.frames[m.shown]
                break
            ended = m.started + last.seconds / self.speed
            self._finish_motion()
            if self.playing and not r.at_end and time.perf_counter() < deadline:
                # Next action from where this one ended on the clock, unless the engine
                # has fallen behind: then from now (it plays as fast as it can).
                self._start_motion(max(ended, now - 1 / FPS))
        if r is not None and r.at_end and self.motion is None:
            self.playing = False
        if self.motion is None and not self.playing:
            self._timer.pause()
        self._show()

    # -- checking -----------------------------------------------------------------------

    def _announce(self, check: Check) -> None:
        """A re-animated pose that disagrees with the recording: said once per track as
        a notification; the check line keeps showing it."""
        if self._warned:
            return
        self._warned = True
        self.notify(f"the physics engine and the recording disagree at {check.describe()}",
                    title="replay", severity="warning", timeout=8, markup=False)  # fmt: skip

    def check_text(self) -> Text:
        """The verdict on the re-animation so far: agreement, or the first difference."""
        r = self.reanimation
        if r is None or not r.checks:
            return Text("physics vs recording: nothing re-animated yet", style="dim")
        bad = r.disagreements
        if not bad and self.compact:
            return Text(f"✓ physics agrees: {len(r.checks):,} checked, "
                        f"max {r.worst * 1000:.3f} mm")  # fmt: skip
        if not bad:
            return Text(f"✓ physics = recording: {len(r.checks):,} actions checked, "
                        f"largest difference {r.worst * 1000:.3f} mm")  # fmt: skip
        first = bad[0]
        text = Text(f"⚠ DIFFERS: {len(bad)} of {len(r.checks):,} actions; first at "
                    f"{first.describe()}",
                    style="bold")  # fmt: skip
        return text

    # -- re-running ---------------------------------------------------------------------

    def action_rerun(self) -> None:
        exp = self.session.experiment
        self.rerun_state = Rerun.RUNNING
        self.reproduction = None
        self._rerun_progress = (0, len(exp.algorithms) * exp.runs * exp.episodes)
        self.refresh_bindings()
        self._rerun()
        self._redraw.request()

    @work(thread=True, exclusive=True, group="rerun")
    def _rerun(self) -> None:
        from hfdlab.core.experiment import LiveRecords
        from hfdlab.saves.rerun import rerun

        live = LiveRecords(self.session.experiment)

        def on_chunk(a: int, g: int, first: int, records) -> None:
            live(a, g, first, records)
            self.post_message(self.RerunProgress(live.episodes(), live.total))

        started = time.perf_counter()
        outcome = rerun(self.session, on_chunk, self._cancel)
        if not self._cancel.is_set():
            self.post_message(self.RerunDone(outcome, time.perf_counter() - started))

    def on_replay_screen_rerun_progress(self, message: RerunProgress) -> None:
        if self.rerun_state is Rerun.RUNNING:
            self._rerun_progress = (message.done, message.total)
            self._redraw.request()

    def on_replay_screen_rerun_done(self, message: RerunDone) -> None:
        self.reproduction = message.reproduction
        self.rerun_state = Rerun.REPRODUCED if message.reproduction.identical else Rerun.DIFFERS
        self._rerun_seconds = message.seconds
        self.refresh_bindings()
        self._redraw.request()

    def rerun_text(self) -> Text:
        exp = self.session.experiment
        if self.rerun_state is Rerun.NO_RESULTS:
            return Text("no results in this file to re-run", style="dim")
        if self.rerun_state is Rerun.RUNNING:
            done, total = self._rerun_progress
            return Text(f"re-running … {done:,} of {total:,} episodes")
        if self.rerun_state is Rerun.REPRODUCED and self.compact:
            return Text(f"✓ reproduced bit for bit ({self._rerun_seconds:.1f} s)", style="bold")
        if self.rerun_state is Rerun.REPRODUCED:
            return Text(f"✓ reproduced: the re-run equals the saved results bit for bit "
                        f"({self._rerun_seconds:.1f} s)", style="bold")  # fmt: skip
        if self.rerun_state is Rerun.DIFFERS:
            why = "; ".join(self.reproduction.differences)
            return Text(f"✗ not reproduced: {why}", style="bold")
        if self.compact:
            return Text(f"r re-runs {len(exp.algorithms)} × {exp.sessions} × {exp.episodes} "
                        "from the file's seeds", style="dim")  # fmt: skip
        return Text(f"r: re-run {len(exp.algorithms)} × {exp.sessions} sessions × "
                    f"{exp.episodes} episodes from the file's seeds", style="dim")  # fmt: skip

    # -- showing ------------------------------------------------------------------------

    def _pose(self) -> tuple[float, float, float] | None:
        if self._frame is not None:
            return self._frame.x, self._frame.y, self._frame.theta
        r = self.reanimation
        if r is None:
            return None
        x, y, k = r.pose()
        return x, y, k * 2 * math.pi / 16

    def _show(self) -> None:
        if not self.is_mounted:
            return
        view = self.query_one("#map", LabMap)
        pose = self._pose()
        flash = self._frame is not None and self._frame.phase == "backoff"
        view.show_robot(None if pose is None else Robot(*pose, flash=flash))
        r = self.reanimation
        if r is not None:
            done = r.position - (self.motion is not None)
            start = max(0, done - TAIL)
            view.show_trail([p[:2] for p in r.replayed[start : done + 1]])
        self.query_one("#replay-status", Static).update(self.status_text())
        check = self.query_one("#replay-check", Static)
        check.update(self.check_text())
        check.set_class(r is not None and bool(r.disagreements), "-differs")
        self.query_one("#replay-rerun", Static).update(self.rerun_text())

    def status_text(self) -> Text:
        r = self.reanimation
        if r is None:
            return Text("nothing to replay: the file holds no demonstrations or episodes")
        track = r.track
        moving = self.motion is not None
        done = r.position - moving
        if self.playing:
            mode = "▶ playing"
        elif done >= len(track):
            mode = "■ at the end"
        else:
            mode = "❚❚ paused"
        if moving:
            doing = f"action {r.position:,} of {len(track):,}: " \
                    f"{ACTION_NAMES[self.motion.action]}"
        elif done:
            doing = f"after action {done:,} of {len(track):,} " \
                    f"({ACTION_NAMES[track.actions[done - 1]]})"
        else:
            doing = f"at the start, {len(track):,} actions"
        x, y, theta = self._pose()
        i, j = self.session.lab.cell_of(x, y)
        k = round(math.degrees(theta) / BIN_DEGREES) % HEADINGS
        # Between actions the recorded pose there; during one, where it ended.
        rx, ry, rk = track.poses[r.position]
        recorded = "→ recorded" if moving else "recorded  "
        seconds = r.seconds(done)
        if self.compact:
            return Text(f"{mode} {self.speed:g}× · {printable(track.short or track.label)}\n"
                        f"{doing}\n"
                        f"x {x:.2f} y {y:.2f} θ {math.degrees(theta) % 360:.1f}° "
                        f"({i},{j},{k}) · {seconds:,.1f} s")  # fmt: skip
        return Text(
            f"{mode} at {self.speed:g}× robot time\n{printable(track.label)}\n{doing}\n"
            f"robot time {seconds:,.1f} s\n"
            f"physics   x {x:.3f} y {y:.3f} θ {math.degrees(theta) % 360:.1f}°\n"
            f"{recorded}x {rx:.3f} y {ry:.3f} θ {rk * BIN_DEGREES:.1f}°\n"
            f"state     i {i} j {j} k {k}"
        )  # fmt: skip

    # -- other keys ---------------------------------------------------------------------

    def action_scroll_map(self, pages: int) -> None:
        view = self.query_one("#map", LabMap)
        (view.scroll_page_down if pages > 0 else view.scroll_page_up)(animate=False)

    def action_view(self) -> None:
        """Switch between the replay and the results; the switch follows once the last one
        has been drawn (each redraws the whole screen): a flood of v ends as its last
        press would."""
        self._view_wanted = ("replay-results" if self._view_wanted == "replay-pane"
                             else "replay-pane")  # fmt: skip
        self._apply_view()

    def _apply_view(self) -> None:
        if self._view_drawing or not self.is_mounted:
            return
        switcher = self.query_one(ContentSwitcher)
        if switcher.current == self._view_wanted:
            return
        if self._view_wanted == "replay-results":
            self.playing = False
            self._target = None
            self._stop_motion()
            switcher.current = "replay-results"
            # the figures' own keys (1-4, a, [ ]) and ← → between their tabs
            self.query_one("#replay-results-view Tabs").focus()
        else:
            switcher.current = "replay-pane"
            self.query_one(OptionList).focus()
        self.refresh_bindings()
        self._redraw.request()
        self._view_drawing = True
        self.call_after_refresh(self._view_drawn)

    def _view_drawn(self) -> None:
        self._view_drawing = False
        self._apply_view()

    def action_help(self) -> None:
        rows = [*keys.help_rows(self.BINDINGS), keys.REPLAY_LIST,
                *keys.help_rows(keys.RESULTS_BINDINGS, "the results (v): ")]
        self.app.toggle_modal("help", lambda: HelpScreen(rows, about=HELP_ABOUT,
                              foot="Esc, ? or F1 closes this screen."))  # fmt: skip

    def action_tracks(self) -> None:
        """Esc in the results goes back to the tracks, not out of replay mode."""
        if self._showing_results():
            self.action_view()

    def action_close(self) -> None:
        self.dismiss(None)

    def _showing_results(self) -> bool:
        return self.is_mounted and self.query_one(ContentSwitcher).current == "replay-results"

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in ("tracks", "close") and self.is_mounted:
            # One Esc: back to the tracks from the results, back to the lab from the tracks.
            return self._showing_results() == (action == "tracks")
        replaying = self.is_mounted and self.query_one(ContentSwitcher).current == "replay-pane"
        if action in ("play", "step", "restart", "speed") and not replaying:
            return False  # the results are shown
        if action in ("play", "step", "restart"):
            return True if self.reanimation is not None else None
        if action == "rerun":
            if self.rerun_state is Rerun.NO_RESULTS:
                return False  # no results in the file
            return True if self.rerun_state is not Rerun.RUNNING else None
        return True
