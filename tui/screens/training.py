"""Training in the terminal: choose the algorithms and parameters, train Q-learning,
HAQL and HfDAQL side by side on the fast engine, watch the learning curves grow,
then read the paper's figures, the greedy policy and a greedy episode.

Training is core.experiment.run_experiment in a thread worker, with a cancel event
of its own, so the screen stays live and a stop lands between chunks of 25 episodes.
Start and stop are a small state machine (RunState: idle → running → stopping → idle) that
only the worker's last message, or the worker's end, takes back to idle: however
fast F5 and F6 come, it cannot stay "stopping".

run_experiment hands out each chunk of records as it ends (`on_chunk`): the worker
gathers them and, at most 4 times a second, sends the records so far, which the
figures draw (the sessions that every algorithm finished, until the whole run is
there). Every session runs once.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from enum import Enum
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Static, TabPane
from textual.worker import Worker

from hfdlab.core.experiment import Experiment, LiveRecords, Results, run_experiment
from hfdlab.core.params import ALGORITHMS, Params

from .. import keys
from ..safe_text import printable
from ..textual_leaks import Footer, Header
from ..widgets.policy_view import PolicyView
from ..widgets.results_view import ResultsView
from ..widgets.settings_panel import SettingsPanel, experiment_of
from ..workers import SteadyKeys
from .help import HelpScreen

if TYPE_CHECKING:
    from hfdlab.core.demonstrations import Demonstration
    from hfdlab.sim.lab import Lab

REDRAW = 0.25  # seconds: the worker sends the records so far at most 4 times a second
LIVE_REDRAW = 1.0  # seconds: the live figures are drawn again at most once a second,
# counted from when the last ones were there
PROGRESS_EVERY = 0.05  # seconds between progress messages from the worker
INSPECTOR = "inspector"  # the name the one-step inspector's screen is installed under

ABOUT = (
    "Train Q-learning, HAQL (ad hoc heuristic) and HfDAQL (heuristic spread from the "
    "demonstrations recorded in the lab) side by side, as the paper does: the same start "
    "poses for every algorithm of a session. The curves grow while it trains; afterwards "
    "the tabs show the paper's Figures 3, 4 and 5, the summary of `hfdlab train`, and "
    "the greedy policy learned in one session, which the robot can follow."
)


class RunState(Enum):
    """Where the screen's training run is: idle → running → stopping → idle. Only the
    worker's last message, or the worker's end, takes a run back to idle."""

    IDLE = "idle"
    RUNNING = "running"
    STOPPING = "stopping"  # F6 asked: the run ends at the end of its chunk


class TrainingScreen(SteadyKeys, Screen[None]):
    """Settings and progress on the left, the figures on the right."""

    KEYS_THAT_CHANGE = (("start", ()), ("stop", ()), ("greedy", ()))

    BINDINGS = keys.TRAINING_BINDINGS

    # -- messages: from the worker (not bubbling) and up to the app ---------------------

    @dataclass
    class Progress(Message, bubble=False):
        """Episodes done per algorithm."""

        run: int
        done: dict[str, int]

        def can_replace(self, message: Message) -> bool:
            return isinstance(message, TrainingScreen.Progress) and message.run == self.run

    @dataclass
    class Live(Message, bubble=False):
        """The records so far (a copy: the worker goes on filling its own)."""

        run: int
        results: Results

        def can_replace(self, message: Message) -> bool:
            return isinstance(message, TrainingScreen.Live) and message.run == self.run

    @dataclass
    class Trained(Message, bubble=False):
        """The run ended: finished, or stopped (then `results` are partial or None), or
        failed (`error` says why)."""

        run: int
        results: Results | None
        stopped: bool
        seconds: float
        error: str = ""
        refused: str = ""  # why it could not start (no teacher set at the target coverage)

    @dataclass
    class ResultsReady(Message):
        """For the app: the results of a training that finished or was stopped."""

        results: Results

    # -- set up ---------------------------------------------------------------------------

    def __init__(self, lab: Lab, params: Params | None = None, **kwargs):
        super().__init__(**kwargs)
        self.lab = lab
        self.base = Experiment(params=params or Params())
        self.experiment: Experiment | None = self.base  # None while a setting is bad
        self.problem = ""
        self.demonstrations: list[Demonstration] = []  # the lab's, set by the app
        self.lab_params = self.base.params  # the lab's τ, η, radius last taken over
        self.state = RunState.IDLE
        self._cancel = threading.Event()  # of the run under way
        self.run = 0  # number of the latest training run
        self.error = ""  # why the last run failed, if it did
        self.done: dict[str, int] = {}
        self.training: Experiment | None = None  # the experiment under way or last run
        self.results: Results | None = None  # the last run's, finished or stopped
        self.seconds: float | None = None
        self.trained_from = ""  # where HfDAQL's demonstrations came from
        self.stopped = False  # the last run was stopped
        self.offered: Results | None = None  # results the app holds, shown when mounted
        self._pending: Results | None = None
        self._live_part: tuple | None = None  # what the live figures show, see below
        self._drawn_at = 0.0
        self._progress_shape: tuple | None = None  # what the progress lines last looked like
        self.inspector = None  # the one-step inspector, kept once opened
        self._side_lent = False  # the settings' column hidden while Figure 5 is shown

    def compose(self) -> ComposeResult:
        yield Header(icon="◆")
        with Horizontal(id="train-main"):
            with Vertical(id="train-side"):
                yield Static("Training settings", id="train-title")
                yield SettingsPanel(self.base, id="settings")
                yield Static(id="train-error")
                yield Static(id="train-demos")
                yield Static(id="train-progress")
            with Vertical(id="train-right"):
                yield Static(id="train-status")
                policy_pane = TabPane("policy", PolicyView(self.lab, id="policy"),
                                      id="results-policy")  # fmt: skip
                yield ResultsView(self.lab, policy_pane, id="results")
        yield Footer()

    @property
    def view(self) -> ResultsView:
        return self.query_one(ResultsView)

    @property
    def policy_view(self) -> PolicyView:
        return self.query_one(PolicyView)

    def on_mount(self) -> None:
        self.sub_title = f"training · {printable(self.lab.map.name)}"
        self._redraw_timer = self.set_interval(REDRAW, self._redraw_pending, pause=True)
        self.query_one(SettingsPanel).focus()
        self._show_demos()
        self._show_problem()
        self._show_progress()
        self._show_status()
        self._take_offered()

    def on_screen_resume(self) -> None:
        self._show_demos()
        self._show_status()
        self._redraw_pending()  # the records that came while another screen was on top

    def take_lab(self, demonstrations: list[Demonstration], params: Params,
                 results: Results | None = None) -> None:  # fmt: skip
        """What the lab has now (attributes down): its demonstrations; τ, η and the radius
        if the lab changed them since the last time; and its results, when they are not
        this screen's own (a session opened from a file)."""
        self.demonstrations = list(demonstrations)
        lab_params = (params.tau, params.eta, params.radius)
        if lab_params != (self.lab_params.tau, self.lab_params.eta, self.lab_params.radius):
            self.lab_params = params
            if self.is_mounted:
                panel = self.query_one(SettingsPanel)
                panel.set_values(panel.values | dict(zip(("tau", "eta", "radius"), lab_params,
                                                         strict=True)))  # fmt: skip
                self._settings_changed(panel.values, "")
            else:
                self.base = replace(self.base, params=replace(
                    self.base.params, tau=params.tau, eta=params.eta, radius=params.radius))
                self.experiment = self.base
        if results is not None and results is not self.results and not self.running:
            self.offered = results
        if self.is_mounted:
            self._take_offered()
            self._show_demos()

    def _take_offered(self) -> None:
        if self.offered is None:
            return
        results, self.offered = self.offered, None
        self.training, self.seconds, self.stopped = results.experiment, None, False
        self.trained_from = "the opened session's demonstrations"
        self._draw(results)
        self._show_progress()

    # -- settings -------------------------------------------------------------------------

    def on_settings_panel_changed(self, message: SettingsPanel.Changed) -> None:
        self._settings_changed(message.values, message.problem)

    def _settings_changed(self, values: dict, problem: str) -> None:
        self.problem = problem
        exp = experiment_of(values, self.base)
        if not problem:
            try:
                exp.check()
            except ValueError as error:
                self.problem = str(error)
        self.experiment = None if self.problem else exp
        self._show_problem()
        self._show_demos()
        self.refresh_keys()

    def _show_problem(self) -> None:
        error = self.query_one("#train-error", Static)
        error.update(Text(f"! {self.problem}", style="bold red") if self.problem else "")
        error.set_class(bool(self.problem), "-problem")

    def _show_demos(self) -> None:
        n = len(self.demonstrations)
        exp = self.experiment or self.base
        if "hfdaql" not in exp.algorithms:
            text = "HfDAQL is off: no demonstrations needed"
        elif n:
            actions = sum(len(d) for d in self.demonstrations)
            text = f"HfDAQL learns from the lab's {n} demonstrations ({actions} actions)"
        else:
            text = (f"no demonstrations recorded in the lab: HfDAQL uses the scripted "
                    f"teacher's {exp.demos}, the first set of the teacher stream within "
                    f"64 ± 2 % coverage (as hfdlab train and the lab's t take)")  # fmt: skip
        self.query_one("#train-demos", Static).update(Text(text, style="italic"))

    # -- training -------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        """A run is under way (or stopping)."""
        return self.state is not RunState.IDLE

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "start":
            return (self.state is RunState.IDLE and self.experiment is not None) or None
        if action == "stop":
            return self.state is RunState.RUNNING or None
        if action in ("greedy", "heading", "mode", "decides", "save_figure", "play"):
            return self.results is not None or None
        return True

    def action_start(self) -> None:
        exp = self.experiment
        if exp is None or self.state is not RunState.IDLE:
            return
        self.run += 1
        self.state = RunState.RUNNING
        self._cancel = threading.Event()
        self.error = ""
        self.training = exp
        self.done = {a: 0 for a in exp.algorithms}
        self.seconds = None
        self.stopped = False
        self._live_part = None
        self.policy_view.stop_greedy()
        demos = list(self.demonstrations) if "hfdaql" in exp.algorithms else []
        self.trained_from = (f"the lab's {len(demos)} demonstrations" if demos else
                             f"the scripted teacher's {exp.demos} demonstrations")  # fmt: skip
        if self.app.has_class("compact"):
            self.query_one("#train-side").display = False
            self.view.focus_figure()  # ↑ ↓ scroll the figures
        self.run_worker(partial(self._train, self.run, exp, demos or None, self._cancel),
                        name=f"training {self.run}", group="training", thread=True,
                        exit_on_error=False)  # fmt: skip
        self._redraw_timer.resume()
        self._show_progress()
        self._show_status()
        self.refresh_bindings()

    def _train(self, run: int, exp: Experiment, demonstrations: list | None,
               cancel: threading.Event) -> None:  # fmt: skip
        """In a thread worker: one run; its last message is always Trained."""
        from hfdlab.core.demo_sets import NoSetError, make_set
        from hfdlab.core.experiment import demonstration_sets

        started = time.perf_counter()
        try:
            # The statistics' scipy loaded here, while the sessions run, not in the event
            # loop when the first live figures are drawn (seconds on a busy machine).
            import hfdlab.core.stats  # noqa: F401

            # The demonstration set first (the lab's, or the teacher's at the paper's
            # coverage), so that the live figures and the status can name it at once.
            if demonstrations:
                sets = [make_set(self.lab, exp.params, demonstrations, None,
                                 "the lab's demonstrations", "hfdaql" in exp.algorithms)]
            else:
                try:
                    sets = demonstration_sets(self.lab, exp)
                except NoSetError as exc:  # e.g. a radius at which no set covers 64 %
                    self.post_message(self.Trained(run, None, False, 0.0, refused=str(exc)))
                    return
            live = _Live(self, run, exp, sets)
            results = run_experiment(self.lab, exp, cancel=cancel, on_chunk=live, sets=sets)
            live.flush()
        except Exception as exc:  # a bug: said on the screen; the screen goes on
            self.post_message(self.Trained(run, None, True, time.perf_counter() - started,
                                           f"{type(exc).__name__}: {exc}"))  # fmt: skip
            raise
        stopped = cancel.is_set()
        self.post_message(self.Trained(run, results, stopped, time.perf_counter() - started))

    def on_worker_state_changed(self, event: Worker.StateChanged) -> None:
        # The worker's end takes a run back to idle even if its message never came.
        worker = event.worker
        if worker.group != "training" or not worker.is_finished:
            return
        if worker.name == f"training {self.run}" and self.state is not RunState.IDLE:
            self._ended(None, True, None, f"its worker ended ({worker.state.name.lower()}) "
                        f"before its last message")  # fmt: skip

    def on_training_screen_progress(self, message: Progress) -> None:
        if message.run != self.run or not self.running:
            return
        self.done = message.done
        self._show_progress()
        self._show_status()

    def on_training_screen_live(self, message: Live) -> None:
        if message.run == self.run and self.running:
            used = message.results.sets[0] if message.results.sets else None
            if used is not None and used.index is not None:  # which teacher set, its coverage
                self.trained_from = used.describe()
                self._show_status()
            self._pending = message.results
            self._redraw_pending()

    def _redraw_pending(self) -> None:
        if self._pending is None or not self.running:
            return
        if not self.is_current:  # the lab (or a dialog) is on top: drawn when it is back
            return
        if not self.view.settled:
            # The last live figures are still being built (in a worker, sharing the GIL
            # with the event loop): the interval starts once they are there.
            self._drawn_at = time.perf_counter()
            return
        if time.perf_counter() - self._drawn_at < LIVE_REDRAW:
            return  # the timer comes back to it
        results, self._pending = self._pending, None
        # The figures show the sessions every algorithm finished (else the episodes
        # every session reached): drawn again only when that part grows.
        done, episodes = results.done, results.experiment.episodes
        part = (tuple(np.flatnonzero((done == episodes).all(axis=0))), int(done.min()))
        if part != self._live_part:
            self._live_part = part
            if part != ((), 0):  # a note alone is cheap: only figures count
                self._drawn_at = time.perf_counter()
            self.view.show(results, live=True)

    def _draw(self, results: Results | None) -> None:
        self._drawn_at = time.perf_counter()
        self.results = results
        self.view.show(results)
        self.policy_view.show_results(results)
        self._show_status()

    def on_training_screen_trained(self, message: Trained) -> None:
        if message.run != self.run or self.state is RunState.IDLE:
            return  # an older run, replaced by this one
        self._ended(message.results, message.stopped, message.seconds, message.error,
                    message.refused)  # fmt: skip

    def _ended(self, results: Results | None, stopped: bool, seconds: float | None,
               error: str = "", refused: str = "") -> None:  # fmt: skip
        self.state = RunState.IDLE
        self.seconds = seconds
        self.error = error
        self._pending = None
        self._redraw_timer.pause()
        if refused:
            self.problem = refused
            self._show_problem()
            self.training = None
            self._show_progress()
            self._show_status()
            self.refresh_bindings()
            return
        self._draw(results)
        if results is not None:
            self.post_message(self.ResultsReady(results))
        self.stopped = stopped
        self._show_progress()
        self._show_status()
        self.refresh_bindings()

    def action_stop(self) -> None:
        if self.state is RunState.RUNNING:
            self.state = RunState.STOPPING
            self._cancel.set()
            self._show_status()
            self.refresh_bindings()

    def stop_now(self) -> None:
        """Stop a run under way at its next chunk (the app is quitting)."""
        self._cancel.set()

    def on_unmount(self) -> None:
        self._cancel.set()

    def _show_progress(self) -> None:
        exp = self.training
        widget = self.query_one("#train-progress", Static)
        if exp is None:
            widget.update(Text("F5 or r starts training", style="dim"))
            self._progress_shape = None
            return
        text = Text()
        total = exp.runs * exp.episodes
        width = 14
        for a in exp.algorithms:
            done = self.done.get(a, 0) if self.running else total
            filled = round(width * done / total) if total else 0
            text.append(f"{ALGORITHMS[a]:<14}", style="bold")
            text.append("█" * filled + "░" * (width - filled))
            text.append(f" {100 * done / total:3.0f}%\n" if self.running else " done\n")
        if not self.running and self.seconds is not None:
            text.append(f"{'stopped after' if self.stopped else 'trained in'} "
                        f"{self.seconds:.1f} s", style="italic")  # fmt: skip
        # 20 times a second while it trains, the same lines as wide: no layout of the
        # whole screen for them (that cost the event loop tens of milliseconds a time).
        shape = (self.running, len(exp.algorithms), self.seconds is None)
        widget.update(text, layout=shape != self._progress_shape)
        self._progress_shape = shape

    def _show_status(self, override: str | None = None) -> None:
        exp = self.training
        if override is not None:
            text = Text(override, style="bold")
        elif exp is None:
            text = Text("choose the algorithms and parameters, then F5 (or r) to train",
                        style="italic")  # fmt: skip
        else:
            shape = f"{len(exp.algorithms)} × {exp.sessions} sessions × {exp.episodes} episodes"
            if self.state is RunState.STOPPING:
                state = f"stopping {shape} … at the end of its chunk of episodes"
            elif self.running:
                done = sum(self.done.values())
                state = f"training {shape} …  {done:,} episodes · F6 stops"
            elif self.error:
                state = f"training failed ({self.error}) · {self.view.note}"
            elif self.stopped:
                state = f"stopped: {shape} · {self.view.note}"
            elif self.seconds is None:
                state = f"results of {shape}"
            else:
                state = f"trained {shape} in {self.seconds:.1f} s"
            text = Text(f"{state} · HfDAQL from {self.trained_from}"
                        if "hfdaql" in exp.algorithms else state)  # fmt: skip
        # One row, whatever it says (app.tcss): 20 times a second while training, and no
        # layout of the whole screen for it.
        self.query_one("#train-status", Static).update(text, layout=False)

    # -- the figures' keys (the results view has them too, when it has focus) ---------------

    def action_figure(self, name: str) -> None:
        self.view.action_figure(name)
        if not self.query_one("#train-side").display:
            self.view.focus_figure()  # no settings on view: ↑ ↓ scroll the figure

    def action_spread(self) -> None:
        self.view.action_spread()

    def action_smooth(self) -> None:
        self.view.action_smooth()

    def action_zoom(self) -> None:
        self.view.action_zoom()

    def action_play(self) -> None:
        self.view.action_play()

    def action_save_figure(self) -> None:
        self.view.action_save_figure()  # the policy: the screen only, no publication figure

    def action_scroll(self, key: str) -> None:
        self.view.action_scroll(key)

    def action_one_map(self) -> None:
        self.view.action_one_map()

    def action_algorithm(self, step: int) -> None:
        if self.view.figure == "policy":
            self.policy_view.step_algorithm(step)
        else:
            self.view.action_algorithm(step)

    def action_session(self, step: int) -> None:
        if self.view.figure == "policy":
            self.policy_view.step_session(step)
        else:
            self.view.action_session(step)

    def on_tabbed_content_tab_activated(self, event) -> None:
        self.policy_view.show_now(event.pane.id == "results-policy")
        # Figure 5 puts three rooms side by side: it takes the settings' column while
        # it is shown (e brings the settings back).
        side = self.query_one("#train-side")
        if event.pane.id == "results-footprint" and side.display:
            side.display = False
            self._side_lent = True
            self.view.focus_figure()
        elif event.pane.id != "results-footprint" and self._side_lent:
            self._side_lent = False
            side.display = not (self.running and self.app.has_class("compact"))
            if side.display:
                self.query_one(SettingsPanel).focus()

    def action_heading(self, step: int) -> None:
        self.view.action_figure("policy")
        self.policy_view.step_heading(step)

    def action_mode(self) -> None:
        self.view.action_figure("policy")
        self.policy_view.next_mode()

    def action_decides(self) -> None:
        self.view.action_figure("policy")
        self.policy_view.show_decides()

    def action_greedy(self) -> None:
        self.view.action_figure("policy")
        self.policy_view.run_greedy()

    def show_view(self, view: str, algorithm: str = "hfdaql") -> None:
        """What a lesson's chapter shows here (lessons.SCREENS["training"]): the one-step
        inspector on `algorithm`, a figure, the policy or where H decides."""
        if view == "inspector":
            self.action_inspect(algorithm)
        elif not self.is_mounted:  # just pushed: shown once it is mounted
            self.call_after_refresh(self.show_view, view, algorithm)
        elif view == "decides":
            self.action_decides()
        else:
            self.view.action_figure(view)

    def action_inspect(self, algorithm: str | None = None) -> None:
        """The one-step inspector with these settings and the lab's demonstrations."""
        from .inspector import InspectorScreen

        exp = self.experiment or self.base
        if self.inspector is None:
            first = "hfdaql" if "hfdaql" in exp.algorithms else exp.algorithms[0]
            self.inspector = InspectorScreen(self.lab, exp, self.demonstrations,
                                             algorithm or first)  # fmt: skip
            # Installed, so that going back keeps it (and the episode under way).
            if self.app.is_screen_installed(INSPECTOR):
                self.app.uninstall_screen(INSPECTOR)  # a training screen of an older lab's
            self.app.install_screen(self.inspector, INSPECTOR)
        else:
            self.inspector.configure(exp, self.demonstrations, algorithm)
        self.app.push_screen(self.inspector)

    # -- other keys ---------------------------------------------------------------------------

    def action_settings(self) -> None:
        side = self.query_one("#train-side")
        side.display = not side.display
        self._side_lent = False
        if side.display:
            self.query_one(SettingsPanel).focus()
        else:
            self.view.focus_figure()

    def action_help(self) -> None:
        rows = [*keys.help_rows(keys.SETTINGS_BINDINGS, "settings: "),
                *keys.help_rows(self.BINDINGS), keys.TRAINING_CLICK]
        self.app.toggle_modal("help", lambda: HelpScreen(rows, ABOUT,
                                                         "Esc, ? or F1 closes this screen."))

    def action_back(self) -> None:
        if self.query_one(SettingsPanel).cancel_edit():
            return
        self.app.pop_screen()

    def on_key(self, event: events.Key) -> None:
        # Escape while typing a value cancels the typing, not the screen.
        if event.key == "escape" and self.query_one(SettingsPanel).editing:
            event.stop()
            self.query_one(SettingsPanel).cancel_edit()

    @property
    def settled(self) -> bool:
        """No training, no Q being learned, no greedy episode computing or playing, and
        the figures drawn."""
        return not self.running and not self.policy_view.busy and self.view.settled and not any(
            w.is_running for w in self.workers if w.node is self
        )


class _Live:
    """run_experiment's `on_chunk`, called from the session threads: core's LiveRecords
    gathers the chunks; this posts the episodes done at most every PROGRESS_EVERY
    seconds and a copy of the records so far at most every REDRAW seconds."""

    def __init__(self, screen: TrainingScreen, run: int, exp: Experiment, sets: list):
        self.screen, self.run = screen, run
        self.records = LiveRecords(exp, sets)
        self.lock = threading.Lock()  # of the two times below
        self.posted = self.sent = 0.0

    def __call__(self, a: int, g: int, first: int, records: np.ndarray) -> None:
        self.records(a, g, first, records)
        with self.lock:
            now = time.perf_counter()
            progress, snapshot = now - self.posted >= PROGRESS_EVERY, now - self.sent >= REDRAW
            if progress:
                self.posted = now
            if snapshot:
                self.sent = now
        if progress:
            self._post_progress()
        if snapshot:
            # Records and the demonstration sets: the paths and the greedy evaluation
            # come with the results.
            self.screen.post_message(TrainingScreen.Live(self.run, self.records.results()))

    def flush(self) -> None:
        self._post_progress()

    def _post_progress(self) -> None:
        self.screen.post_message(TrainingScreen.Progress(self.run, self.records.by_algorithm()))
