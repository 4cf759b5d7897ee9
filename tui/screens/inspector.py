"""The one-step inspector in the app: one episode of one algorithm in one session, one
action per key press, the robot moving on the map and every number of the choice and
of the update in the panel under it (:mod:`hfdlab.core.inspector`: the real learning,
bit for bit what training does with the same seeds).

Opened from the training screen (i) with its settings and the lab's demonstrations,
and by the lesson. Many actions at once (the rest of an episode, ten episodes) run in
a thread worker; the screen stays live, shows their progress, and Esc stops them.
Auto-step (p) runs the same one-action steps on a timer, a batch per tick, so that
keys still answer; keys pressed while a worker runs are queued and done after it.

The map paints what the inspector has learnt (v cycles the overlays of
:mod:`..inspector_overlay`: H, V = max Q, the greedy action, where H decides, the
visits) at the heading shown (, .), redrawn after every step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.screen import Screen
from textual.widgets import RichLog, Static

from hfdlab.core import explain
from hfdlab.core.experiment import default_demonstrations
from hfdlab.core.inspector import EpisodeRecord, Inspector, StepRecord
from hfdlab.core.params import ALGORITHMS, Experiment

from .. import inspector_overlay as overlay
from .. import keys
from ..textual_leaks import Footer
from ..widgets.inspector_panel import InspectorInfo, InspectorPanel
from ..widgets.map_view import LabMap, Robot
from .help import HelpScreen

if TYPE_CHECKING:
    from hfdlab.core.demonstrations import Demonstration
    from hfdlab.sim.lab import Lab

MAX_SESSIONS = 10_000
# Auto-step's speeds, steps a second; None: as fast as it goes (a batch per tick
# for as long as FAST_BUDGET allows, so the screen still answers).
SPEEDS: tuple[int | None, ...] = (1, 10, 100, 1000, None)
TICK = 1 / 20  # seconds between auto-step ticks
FAST_BUDGET = 0.025  # seconds of stepping in one tick at full speed
MAX_QUEUED = 50  # keys held for after a run of many actions
# Keys that wait for a run of many actions to end (the rest are done at once).
QUEUED = {"step", "finish", "next_episode", "skip", "restart", "algorithm", "session",
          "play"}  # fmt: skip

ABOUT = (
    "The one-step inspector runs the learning loop of the training one action at a time: "
    "the same seeds, the same random draws, the same Q. For the step that just happened "
    "the panel shows the state and its index, the draw q against ε, Q, ξ·H and Q + ξH of "
    "the three actions and why the action was chosen, the reward and s′, and the update "
    "of eq. (1) with its numbers, which you can redo by hand (`hfdlab explain` prints the "
    "same steps as text)."
)


class InspectorScreen(Screen[None]):
    """The map, the inspector's panel, and the last steps in a log."""

    BINDINGS = keys.INSPECTOR_BINDINGS

    @dataclass
    class Stepped(Message):
        """For the app (the lesson): actions inspected since the last such message, one
        (space) or many (f, n), and how many of their choices H decided."""

        steps: int
        h_decided: int

    @dataclass
    class ManyDone(Message, bubble=False):
        """A worker finished many actions: the last record, the episodes that ended."""

        run: int
        record: StepRecord | None
        ended: list[EpisodeRecord]

    @dataclass
    class Progress(Message, bubble=False):
        """A worker's progress: how far a run of many actions got."""

        run: int
        text: str

        def can_replace(self, message: Message) -> bool:
            return isinstance(message, type(self)) and message.run == self.run

    def __init__(self, lab: Lab, experiment: Experiment,
                 demonstrations: list[Demonstration] | None = None, algorithm: str = "hfdaql",
                 session: int = 1, **kwargs):  # fmt: skip
        super().__init__(**kwargs)
        self.lab = lab
        self.experiment = experiment
        self.demonstrations = list(demonstrations or [])
        self.algorithm = algorithm
        self.session = session
        self.exact = False
        self.busy = ""
        self.run_number = 0
        self.record: StepRecord | None = None
        self.ended: EpisodeRecord | None = None
        self.inspector = self._new_inspector()
        self._told = (0, 0)  # the inspector's (taken, decided_by_h) the app was told of
        self.mode = overlay.MODES[0]  # the map's overlay
        self.heading = 0  # the heading the overlay is drawn at
        self.playing = False
        self.speed = SPEEDS[1]
        self._due = 0.0  # auto-step: steps owed to the clock, with their fraction
        self.queued: list[tuple[str, tuple]] = []  # keys held while a worker runs
        self.note = ""  # the last thing said about a key (queued, ignored)
        self._composed = False  # on_mount has run: the widgets can be queried

    def _new_inspector(self) -> Inspector:
        demos = self.demonstrations
        if self.algorithm == "hfdaql" and not demos:
            demos = default_demonstrations(self.lab, self.experiment)
        self._demos_used = demos
        return Inspector.for_session(self.lab, self.experiment, self.algorithm, self.session,
                                     demos)  # fmt: skip

    def compose(self) -> ComposeResult:
        with Horizontal(id="insp-main"):
            yield LabMap(self.lab.map, id="insp-map")
            with Vertical(id="insp-side"):
                yield Static(id="insp-about")
                log = RichLog(id="insp-log", max_lines=200, wrap=False)
                log.can_focus = False
                yield log
        yield Static(id="insp-legend")
        yield InspectorPanel(id="insp-panel")
        yield Footer()

    @property
    def map(self) -> LabMap:
        return self.query_one("#insp-map", LabMap)

    def on_mount(self) -> None:
        self.map.show_lab(self.lab.free, self.lab.reachable)
        self.map.border_title = "one-step inspector"
        self._composed = True
        self._timer = self.set_interval(TICK, self._tick, pause=True)
        self._begin()

    # -- what the host sets ------------------------------------------------------------

    def configure(self, experiment: Experiment, demonstrations: list[Demonstration],
                  algorithm: str | None = None) -> None:  # fmt: skip
        """New settings (attributes down): the inspector starts over if they changed."""
        algorithm = algorithm or self.algorithm
        same = (experiment == self.experiment and algorithm == self.algorithm
                and _same(demonstrations, self.demonstrations))  # fmt: skip
        self.experiment, self.demonstrations = experiment, list(demonstrations)
        self.algorithm = algorithm
        if not same:
            self._start_over()

    # -- keys --------------------------------------------------------------------------

    def _held(self, action: str, *args) -> bool:
        """While a worker runs, a key that would change the learning waits for it (said
        in the panel); True if this one was held."""
        if not self.busy:
            return False
        if len(self.queued) >= MAX_QUEUED:
            self.note = f"{MAX_QUEUED} keys already wait: this one is ignored"
        else:
            self.queued.append((action, args))
            self.note = f"queued for after this run: {self._queue_text()}"
        self._show()
        return True

    def _queue_text(self) -> str:
        names = {"step": "space", "finish": "f", "next_episode": "n", "skip": "N",
                 "restart": "0", "algorithm": "a", "play": "p"}  # fmt: skip
        words = [names.get(a, "]" if args and args[0] > 0 else "[") for a, args in self.queued]
        return " ".join(words[:12]) + (" …" if len(words) > 12 else "")

    def _drain(self) -> None:
        """The keys queued while a worker ran, in order, until one starts another."""
        while self.queued and not self.busy:
            action, args = self.queued.pop(0)
            getattr(self, f"action_{action}")(*args)
        if not self.queued and not self.busy:
            self.note = ""

    def action_step(self) -> None:
        if self._held("step"):
            return
        self._one_step()
        self._show()
        self._tell_steps()

    def _one_step(self, log: bool = True) -> StepRecord:
        ins = self.inspector
        if not ins.under_way and log:
            self._begin_log()
        record = ins.step()
        ended = [ins.finished[-1]] if not ins.under_way else []
        self._stepped(record, ended, log=log)
        return record

    def _tell_steps(self) -> None:
        """Tell the app how many actions the inspector took since it last told it."""
        ins = self.inspector
        steps, decided = ins.taken - self._told[0], ins.decided_by_h - self._told[1]
        self._told = (ins.taken, ins.decided_by_h)
        if steps:
            self.post_message(self.Stepped(steps, decided))

    def action_finish(self) -> None:
        if not self._held("finish"):
            self._run_many("the rest of the episode", episodes=0)

    def action_next_episode(self) -> None:
        if self._held("next_episode"):
            return
        if self.inspector.under_way:
            self._run_many("the rest of this episode, unseen", episodes=0, then_begin=True)
        else:
            self._begin()

    def action_skip(self, episodes: int) -> None:
        if not self._held("skip", episodes):
            self._run_many(f"{episodes} episodes", episodes=episodes, then_begin=True)

    def action_restart(self) -> None:
        if not self._held("restart"):
            self._start_over()

    def action_algorithm(self, step: int) -> None:
        if self._held("algorithm", step):
            return
        names = list(ALGORITHMS)
        self.algorithm = names[(names.index(self.algorithm) + step) % len(names)]
        self._start_over()

    def action_session(self, step: int) -> None:
        if self._held("session", step):
            return
        self.session = min(max(self.session + step, 1), MAX_SESSIONS)
        self._start_over()

    def action_exact(self) -> None:
        self.exact = not self.exact
        self._show()

    def action_overlay(self) -> None:
        self.mode = overlay.MODES[(overlay.MODES.index(self.mode) + 1) % len(overlay.MODES)]
        self._show()

    def action_heading(self, step: int) -> None:
        self.heading = (self.heading + step) % 16
        self._show()

    def action_play(self) -> None:
        if self._held("play"):
            return
        self.playing = not self.playing
        self._due = 0.0
        self._clock = time.perf_counter()
        if self.playing:
            self._timer.resume()
        else:
            self._timer.pause()
        self._show()

    def action_speed(self, step: int) -> None:
        n = min(max(SPEEDS.index(self.speed) + step, 0), len(SPEEDS) - 1)
        self.speed = SPEEDS[n]
        self._due = 0.0
        self._show()

    def _tick(self) -> None:
        """Auto-step: the steps the clock owes since the last tick, one at a time (the
        real learner), the panel and the map drawn once for the batch."""
        now = time.perf_counter()
        elapsed, self._clock = now - self._clock, now
        if not self.playing or self.busy:
            return
        record = None
        if self.speed is None:
            deadline = now + FAST_BUDGET
            while time.perf_counter() < deadline:
                record = self._one_step(log=False)
        else:
            # At most a second's worth at once, so a stalled loop does not burst.
            self._due = min(self._due + elapsed * self.speed, float(self.speed))
            n = int(self._due)
            self._due -= n
            for _ in range(n):
                record = self._one_step(log=self.speed <= 10)
        if record is not None:
            if self.speed is None or self.speed > 10:
                self._log_step(record)
            self._show()
            self._tell_steps()

    def action_help(self) -> None:
        rows = keys.help_rows(self.BINDINGS)
        self.app.push_screen(HelpScreen(rows, ABOUT, "Esc, ? or F1 closes this screen."))

    def action_back(self) -> None:
        if self.busy:
            self.workers.cancel_group(self, "inspector")
            if self.queued:
                self.note = (f"stopped: the {explain.plural(len(self.queued), 'key')} queued "
                             "meanwhile will not be done")  # fmt: skip
                self.queued.clear()
            return
        if self.playing:
            self.action_play()
        self.app.pop_screen()

    # -- running -----------------------------------------------------------------------

    def _start_over(self) -> None:
        if self.busy:
            self.workers.cancel_group(self, "inspector")
            self.busy = ""
        self.run_number += 1
        self.inspector = self._new_inspector()
        self._told = (0, 0)
        self.queued.clear()
        if self._composed:
            self.query_one("#insp-log", RichLog).clear()
            self._begin()

    def _begin(self) -> None:
        """The start pose of the next episode, before its first step."""
        self._begin_log()
        self.record, self.ended = None, None
        self._show()

    def _begin_log(self) -> None:
        ins = self.inspector
        ins.begin()
        self._log(f"episode {ins.episode + 1} begins at {_pose_text(ins.pose)}", "bold")

    def _run_many(self, what: str, episodes: int, then_begin: bool = False) -> None:
        self.busy = f"running {what} …  (Esc stops)"
        self.run_number += 1
        self._what = what
        self._show()
        self._many(self.run_number, episodes, then_begin)

    # Not exclusive: `busy` keeps to one run at a time, and a run queued keys start at
    # the end of the last must not cancel that one as it returns.
    @work(thread=True, group="inspector")
    def _many(self, run: int, episodes: int, then_begin: bool) -> None:
        from textual.worker import get_current_worker

        worker = get_current_worker()
        ins = self.inspector
        before = len(ins.finished)
        first = ins.episode + 1

        def stop() -> bool:  # asked every 1,000 actions, or every episode
            done = len(ins.finished) - before
            text = (f"episode {first}: {ins.steps:,} actions so far" if episodes == 0
                    else f"{done} of {episodes} episodes done")  # fmt: skip
            self.post_message(self.Progress(run, text))
            return worker.is_cancelled

        record = None
        if episodes == 0:
            if not ins.under_way:
                ins.begin()
            # The last step is worth showing: all but it unseen, then it recorded.
            ended = ins.finish_episode(stop=stop)
            record = None if ended is None else ins.last
        else:
            ins.run_episodes(episodes, stop=stop)
        if then_begin and not ins.under_way and not worker.is_cancelled:
            ins.begin()
            record = None
        self.post_message(self.ManyDone(run, record, ins.finished[before:]))

    def on_inspector_screen_progress(self, message: Progress) -> None:
        if message.run == self.run_number and self.busy:
            self.busy = f"running {self._what} … {message.text}  (Esc stops)"
            self._show()

    def on_inspector_screen_many_done(self, message: ManyDone) -> None:
        if message.run != self.run_number:
            return
        self.busy = ""
        self._tell_steps()
        for e in message.ended:
            self._log(explain.episode_line(e), "green")
        if message.record is not None:
            self._stepped(message.record, message.ended[-1:])
            self._show()
        else:
            self.record, self.ended = None, None
            if self.inspector.under_way and self.inspector.steps == 0:
                self._log(f"episode {self.inspector.episode + 1} begins at "
                          f"{_pose_text(self.inspector.pose)}", "bold")  # fmt: skip
            self._show()
        self._drain()

    def _stepped(self, record: StepRecord, ended: list[EpisodeRecord], log: bool = True) -> None:
        """The step just taken is the one shown (the caller draws it); `log`: its line
        in the log (auto-step at speed logs one a batch)."""
        self.record = record
        self.ended = ended[-1] if ended else None
        if log:
            self._log_step(record)
        if self.ended is not None:
            self._log(explain.episode_line(self.ended), "bold green")

    def _log_step(self, record: StepRecord) -> None:
        why = "random" if record.explored else ("H" if record.h_decided else "greedy")
        self._log(f"{record.step:>4} {explain.NAMES[record.action]:<8} {why:<6} "
                  f"{explain.num(record.reward):>4} {explain.num(record.new)}")  # fmt: skip

    # -- showing -----------------------------------------------------------------------

    def _show(self) -> None:
        if not self._composed:
            return
        ins = self.inspector
        under_way = ins.under_way
        episode = ins.episode + (1 if under_way else 0)
        steps = ins.steps if under_way or self.ended is not None else 0
        info = InspectorInfo(self.algorithm, self.session, max(episode, 1), steps, ins.total,
                             self.record, self.ended, self.busy, self.exact)  # fmt: skip
        self.query_one(InspectorPanel).show(info)
        self._show_about()
        self._show_legend()
        if self.busy:
            return
        self._show_robot()
        # With an overlay on, the trail would hide half of each cell's glyphs.
        self.map.show_trail(list(ins.trail) if self.mode == "none" else [])
        self.map.show_overlay(self.overlay().cells)

    def overlay(self) -> overlay.Overlay:
        """The overlay shown, from the inspector's own Q, H and visits."""
        ins, p = self.inspector, self.experiment.params
        updated = None
        if self.record is not None:
            updated = (self.record.state.i, self.record.state.j)
        return overlay.build(self.mode, self.lab, ins.q, ins.h, p.xi, p.eta, ins.visits,
                             self.heading, updated)  # fmt: skip

    def _show_legend(self) -> None:
        text = Text()
        speed = "as fast as it goes" if self.speed is None else f"{self.speed:,} steps/s"
        text.append("▶ " if self.playing else "■ paused, ", style="bold")
        text.append(f"{speed} (p + -) · ")
        if self.busy and self.mode != "none":
            text.append(f"v {overlay.TITLES[self.mode]}: drawn when the run ends")
        else:
            text.append_text(self.overlay().legend)
        if self.note:
            text.append(f"\n{self.note}", style="bold yellow")
        self.query_one("#insp-legend", Static).update(text)

    def _show_robot(self) -> None:
        ins = self.inspector
        pose = ins.pose or (self.record.next_pose if self.record is not None else None)
        if pose is not None and not self.busy:
            flash = self.record is not None and self.record.backed_off
            x, y, k = pose
            self.map.show_robot(Robot(x, y, k * math.pi / 8, flash=flash))

    def _show_about(self) -> None:
        p = self.experiment.params
        text = Text()
        text.append(f"{ALGORITHMS[self.algorithm]}", style="bold")
        text.append(f", session {self.session} (seed {self.experiment.seed})\n")
        text.append(f"α {p.alpha:g}  γ {p.gamma:g}  ε {p.epsilon:g}  ξ {p.xi:g}\n")
        if self.algorithm == "q":
            text.append("H = 0: eq. (4) is eq. (2)\n")
        elif self.algorithm == "haql":
            text.append(f"ad hoc H = {p.adhoc:g} for FORWARD heading\neast or south-east\n")
        else:
            source = "the lab's" if self.demonstrations else "the teacher's"
            text.append(f"H from {source} {len(self._demos_used)} demonstrations\n"
                        f"η {p.eta:g}  τ {p.tau:g}  radius {p.radius}\n")  # fmt: skip
        text.append("space step · f rest · n next episode · p play\na algorithm · [ ] session"
                    " · v overlay · ? keys", style="dim")  # fmt: skip
        self.query_one("#insp-about", Static).update(text)

    def _log(self, line: str, style: str = "") -> None:
        if self._composed:
            self.query_one("#insp-log", RichLog).write(Text(line, style=style))

    def on_resize(self) -> None:
        self.call_after_refresh(self._show_robot)

    def on_screen_resume(self) -> None:
        if self._composed:
            self.call_after_refresh(self._show_robot)

    @property
    def settled(self) -> bool:
        return not self.busy and not any(w.is_running for w in self.workers if w.node is self)


def _pose_text(pose) -> str:
    if pose is None:
        return "—"
    x, y, k = pose
    return f"x {x:.2f} m, y {y:.2f} m, θ {k * 22.5:g}°"


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))
