"""The trained robot on the map: the greedy policy of one algorithm in one session at
one heading (an arrow or a turn per cell), V = max Q as a heat map beneath, and the
greedy robot running an episode on the physics engine.

The host gives the results (`show_results`) and forwards the keys; the widget learns
the Q table it needs in a worker (tui/policy.py), runs the greedy episode in another,
animates it on the clock, and posts GreedyRan up with the episode's poses.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.message import Message
from textual.widgets import Static

from hfdlab.core import influence, policy
from hfdlab.core.experiment import Results
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed
from hfdlab.sim.vocabulary import BIN_DEGREES

from .. import glyphs
from ..numbers import number
from ..workers import Latest, Throttle
from .legend import Legend
from .map_view import LabMap, Robot

if TYPE_CHECKING:
    from hfdlab.sim.physics import PhysicsEngine

MODES = ("policy and V", "policy", "V", "where H decides")
DECIDES = "where H decides"
GREEDY_SPEED = 8.0  # the greedy episode plays at 8 × robot time
FPS = 30
STREAM_GREEDY = 11  # derive_seed(seed, STREAM_GREEDY, n, part): the n-th greedy episode

Key = tuple[int, int, int]  # (id of the results, algorithm, session)


class PolicyView(Vertical):
    """A map with the greedy policy and V of one (algorithm, session) of a Results."""

    @dataclass
    class GreedyRan(Message):
        """The greedy episode just computed: its poses (n, 3: x, y, k), for the app."""

        poses: np.ndarray

    @dataclass
    class Learned(Message, bubble=False):
        key: Key
        learned: policy.Learned

    @dataclass
    class Decided(Message, bubble=False):
        key: Key
        snapshots: list[influence.Snapshot]

    @dataclass
    class GreedyReady(Message, bubble=False):
        key: Key
        learned: policy.Learned
        run: policy.GreedyRun

    def __init__(self, lab: Lab, **kwargs):
        super().__init__(**kwargs)
        self.lab = lab
        self.results: Results | None = None
        self.visible = False  # the host says when the tab is on view: Q is learned then
        self.algorithm, self.session, self.heading, self.mode = 0, 0, 0, MODES[0]
        self.learned: dict[Key, policy.Learned] = {}
        self.decided: dict[Key, list[influence.Snapshot]] = {}  # where H decides, by checkpoint
        self.checkpoint = 0  # which of them is shown
        self.actions: np.ndarray | None = None  # (ny, nx) the policy shown, -1: none
        self.values: np.ndarray | None = None  # (ny, nx) V shown
        self.greedy: policy.GreedyRun | None = None
        self.greedy_runs = 0
        self._physics: PhysicsEngine | None = None
        self._physics_lock = threading.Lock()
        self._play: tuple[float, list[float], list[float]] | None = None
        # A flood of keys (, . a [ ] v g) draws once a frame, learns only the Q shown last
        # and runs only the greedy episode asked for last.
        self._redraw = Throttle(self, self._draw)
        self._learner = Latest(self, self._learn_now, "policy")
        self._greedier = Latest(self, self._greedy_now, "greedy")

    def compose(self) -> ComposeResult:
        yield LabMap(self.lab.map, id="policy-map")
        yield Legend(id="policy-legend")
        yield Static(id="policy-info")

    def on_mount(self) -> None:
        self.map.show_lab(self.lab.free, self.lab.reachable)
        self.map.follow = True  # a small terminal scrolls the map to the greedy robot
        self._timer = self.set_interval(1 / FPS, self._play_tick, pause=True)
        self._draw()

    @property
    def map(self) -> LabMap:
        return self.query_one(LabMap)

    @property
    def busy(self) -> bool:
        """Learning a Q, computing or playing a greedy episode."""
        return self._play is not None or self._redraw.pending or any(
            w.is_running for w in self.workers if w.node is self)  # fmt: skip

    # -- what the host sets and forwards --------------------------------------------------

    def show_results(self, results: Results | None) -> None:
        if results is not self.results:
            self.results = results
            self.learned.clear()
            self.decided.clear()
            self.stop_greedy()
        self._draw()

    def show_now(self, visible: bool) -> None:
        self.visible = visible
        self._draw()

    def step_algorithm(self, step: int) -> None:
        if self.results is not None:
            self.algorithm = (self.algorithm + step) % len(self.results.experiment.algorithms)
            self._redraw.request()

    def step_session(self, step: int) -> None:
        if self.results is not None:
            self.session = (self.session + step) % self.results.experiment.sessions
            self._redraw.request()

    def step_heading(self, step: int) -> None:
        self.heading = (self.heading + step) % 16
        self._redraw.request()

    def next_mode(self) -> None:
        self.mode = MODES[(MODES.index(self.mode) + 1) % len(MODES)]
        self._redraw.request()

    def show_decides(self) -> None:
        """Where H decides: first at episode 1 of HfDAQL (if it ran), then each press the
        next checkpoint (10, 100, 500 or the run's last), then round again."""
        if self.mode != DECIDES:
            self.mode, self.checkpoint = DECIDES, 0
            if self.results is not None and "hfdaql" in self.results.experiment.algorithms:
                self.algorithm = self.results.experiment.algorithms.index("hfdaql")
        else:
            self.checkpoint += 1
        self._draw()

    def run_greedy(self, start: tuple[float, float, int] | None = None) -> None:
        """The greedy robot from `start` (x, y, heading bin), else from a seeded random one."""
        key = self._key()
        if key is None:
            return
        self.greedy_runs += 1
        seed = self.results.experiment.seed
        if start is None:
            start = policy.random_start(self.lab, derive_seed(seed, STREAM_GREEDY,
                                                              self.greedy_runs, 0))  # fmt: skip
        self.stop_greedy()
        self._inform(Text(self._title() + " · the greedy robot sets off …", style="bold"))
        self._greedy(key, self.results, self.learned.get(key), start,
                     derive_seed(seed, STREAM_GREEDY, self.greedy_runs, 1))  # fmt: skip

    def stop_greedy(self) -> None:
        self._play = None
        if self.is_mounted:
            self._timer.pause()
            self.map.show_robot(None)
            self.map.show_trail([])
        self.greedy = None

    def on_lab_map_cell_clicked(self, message: LabMap.CellClicked) -> None:
        message.stop()  # a click here starts the greedy robot, not a demonstration
        i, j = message.i, message.j
        if self.results is None:
            return
        if not self.lab.reachable[j, i] or self.lab.goal[j, i]:
            self._inform(f"cell ({i}, {j}) is no start cell: the robot does not fit there, it "
                         "is in the goal, or the goal cannot be reached from it")
            return
        self.run_greedy((*self.lab.centre(i, j), self.heading))

    # -- drawing --------------------------------------------------------------------------

    def _key(self) -> Key | None:
        if self.results is None:
            return None
        exp = self.results.experiment
        self.algorithm = min(self.algorithm, len(exp.algorithms) - 1)
        self.session = min(self.session, exp.sessions - 1)
        return (id(self.results), self.algorithm, self.session)

    def _draw(self) -> None:
        if not self.is_mounted:
            return
        key = self._key()
        if self.mode == DECIDES:
            self._draw_decides(key)
            return
        learned = self.learned.get(key) if key is not None else None
        self._draw_policy(learned)
        if key is None:
            self._inform("train first: the policy needs results")
        elif learned is None:
            self._inform(Text(self._title() + " · learning its Q again …", style="bold"))
            if self.visible:
                self._learn(key, self.results)
        else:
            self._inform(self._text(learned))

    def _draw_policy(self, learned: policy.Learned | None) -> None:
        legend = self.query_one(Legend)
        if learned is None:
            self.actions = self.values = None
            self.map.show_marks(None)
            self.map.show_heat(None, 1.0)
            legend.heat = ""
            return
        k = self.heading
        self.actions = policy.policy_at(self.lab, learned, k)
        self.values = policy.value_at(self.lab, learned, k)
        marks = {}
        if self.mode != "V":
            forward = glyphs.arrow(k * math.pi / 8)
            for (j, i), a in np.ndenumerate(self.actions):
                if a >= 0:
                    # Dim where V ≤ 0: the goal's reward has not reached the state yet.
                    look = glyphs.POLICY if self.values[j, i] > 0 else glyphs.POLICY_UNLEARNT
                    marks[(i, j)] = (glyphs.POLICY_TURNS.get(int(a), forward), look)
        self.map.show_marks(marks)
        if self.mode == "policy":
            self.map.show_heat(None, 1.0)
            legend.heat = ""
            return
        top = float(np.nanmax(self.values)) if np.isfinite(self.values).any() else 0.0
        top = top if top > 0 else 1.0
        self.map.show_heat(np.nan_to_num(self.values, nan=0.0), top, glyphs.VALUE)
        legend.symbol, legend.eta, legend.look = "V = max Q", top, glyphs.VALUE
        legend.heat = f"at θ {k * BIN_DEGREES:g}°; blank: V ≤ 0"

    def _draw_decides(self, key: Key | None) -> None:
        """The cells where H decides the greedy action, at one checkpoint episode."""
        legend = self.query_one(Legend)
        snaps = self.decided.get(key) if key is not None else None
        if snaps is None:
            self.map.show_marks(None)
            self.map.show_heat(None, 1.0)
            legend.heat = ""
            if key is None:
                self._inform("train first: where H decides needs results")
            else:
                self._inform(Text(self._title() + " · learning its Q again to see where H "
                                  "decides …", style="bold"))  # fmt: skip
                if self.visible:
                    self._decide(key, self.results)
            return
        self.checkpoint %= len(snaps)
        snap = snaps[self.checkpoint]
        k = self.heading
        counts = influence.per_cell(self.lab, snap.mask)
        self.map.show_heat(np.maximum(counts, 0).astype(np.float64), 16.0)
        legend.symbol, legend.eta, legend.look = "headings", 16.0, glyphs.HEAT
        legend.heat = f"headings of 16, episode {snap.episode}"
        actions = snap.actions.reshape(self.lab.ny, self.lab.nx, 16)[:, :, k]
        forward = glyphs.arrow(k * math.pi / 8)
        marks = {(int(i), int(j)): (glyphs.POLICY_TURNS.get(int(actions[j, i]), forward),
                                    glyphs.POLICY)
                 for j, i in zip(*np.nonzero(actions >= 0), strict=True)}  # fmt: skip
        self.map.show_marks(marks)
        text = Text(self._title(), style="bold")
        text.append(" · H decides (argmax Q + ξH ≠ argmax Q) in this share of states\n")
        text.append("after episode ")
        for n, other in enumerate(snaps):
            style = "bold reverse" if n == self.checkpoint else "bold"
            text.append(f"{other.episode}: {other.share:.0%}", style=style)
            text.append(" · ")
        text.append(f"d: next · arrows: H's pick at θ {k * BIN_DEGREES:g}°", style="dim")
        if not all(other.reproduced for other in snaps):
            text.append("\nQ learned again, but NOT with the run's records: a bug",
                        style="bold red")  # fmt: skip
        self._inform(text)

    def _title(self) -> str:
        exp = self.results.experiment
        name = ALGORITHMS[exp.algorithms[self.algorithm]]
        return f"{name} · session {self.session + 1}/{exp.sessions}"

    def _text(self, learned: policy.Learned) -> Text:
        text = Text(self._title(), style="bold")
        if learned.reproduced:
            text.append(f" · Q re-learned from {learned.episodes} episodes, records "
                        "identical\n")  # fmt: skip
        else:
            text.append(" · Q learned again, but NOT with the run's records: a bug\n",
                        style="bold red")  # fmt: skip
        text.append(f"θ {self.heading * BIN_DEGREES:g}° (, .) · {self.mode} (v) · "
                    f"→ ↻ ↺ = argmax Q + ξH; ")  # fmt: skip
        text.append("dim: V ≤ 0, not learnt yet\n" if self.mode != "V" else "a, [ ]\n")
        run = self.greedy
        if run is None:
            text.append("g: the greedy robot from a random start · click: from that cell",
                        style="dim")  # fmt: skip
        elif self._play is not None:
            text.append("the greedy robot drives …", style="italic")
        else:
            text.append(f"greedy robot: {run.steps} actions, {run.seconds:.0f} s robot time, "
                        f"{run.backoffs} back-offs, {self._ending(learned, run)}")  # fmt: skip
        return text

    def _ending(self, learned: policy.Learned, run: policy.GreedyRun) -> str:
        """How the greedy episode ended, and why when it looped."""
        if run.reached_goal:
            return "reached the goal"
        if not run.looped:
            return f"cut at {policy.GREEDY_CAP} actions"
        x, y, k = run.poses[-1]
        i, j = self.lab.cell_of(float(x), float(y))
        v = float(learned.q[self.lab.state(i, j, int(k))].max())
        gamma = self.results.experiment.params.gamma
        why = (f"V = {number(v, '.3g')} ≤ 0 there: with γ = {gamma:g} the goal's +1000 "
               f"outweighs the −1s only within {policy.reward_reach(gamma)} actions of it, "
               f"and Q has not learnt this far" if v <= 0
               else f"V = {number(v, '.3g')}: Q has not settled there")
        return (f"looped: back in state (i {i}, j {j}, k {int(k)}) a "
                f"{policy.LOOP_VISITS}th time; {why}")  # fmt: skip

    def _inform(self, text) -> None:
        self.query_one("#policy-info", Static).update(text)

    # -- workers --------------------------------------------------------------------------

    def _learn(self, key: Key, results: Results) -> None:
        self._learner.request(key, results)

    def _learn_now(self, key: Key, results: Results) -> None:
        """In a thread worker (see `_learner`)."""
        if key in self.learned:
            return  # learned meanwhile
        self.post_message(self.Learned(key, policy.rebuild_q(self.lab, results, key[1], key[2])))

    @work(thread=True, exclusive=True, group="decides")
    def _decide(self, key: Key, results: Results) -> None:
        snaps = influence.where_h_decides(self.lab, results, key[1], key[2])
        self.post_message(self.Decided(key, snaps))

    def on_policy_view_decided(self, message: Decided) -> None:
        self.decided[message.key] = message.snapshots
        if message.key == self._key():
            self._draw()

    def on_policy_view_learned(self, message: Learned) -> None:
        self.learned[message.key] = message.learned
        if message.key == self._key():
            self._draw()

    def _greedy(self, key: Key, results: Results, learned: policy.Learned | None,
                start: tuple[float, float, int], seed: int) -> None:  # fmt: skip
        self._greedier.request(key, results, learned, start, seed)

    def _greedy_now(self, key: Key, results: Results, learned: policy.Learned | None,
                    start: tuple[float, float, int], seed: int) -> None:  # fmt: skip
        """In a thread worker (see `_greedier`)."""
        from hfdlab.sim.physics import PhysicsEngine

        if learned is None:
            learned = policy.rebuild_q(self.lab, results, key[1], key[2])
        with self._physics_lock:
            if self._physics is None:
                self._physics = PhysicsEngine(self.lab)
            run = policy.greedy_episode(self.lab, self._physics, learned, start, seed,
                                        GREEDY_SPEED / FPS)  # fmt: skip
        self.post_message(self.GreedyReady(key, learned, run))

    def on_policy_view_greedy_ready(self, message: GreedyReady) -> None:
        self.learned[message.key] = message.learned
        if message.key != self._key():
            return
        run = self.greedy = message.run
        self.post_message(self.GreedyRan(run.poses))
        times = [t for t, _ in run.frames]
        ends = [t for t, frame in run.frames if frame.outcome is not None]
        self._play = (time.perf_counter(), times, ends)
        self._draw()  # "drives …": the result is told when the animation ends
        self._play_tick()
        self._timer.resume()

    # -- the animation ----------------------------------------------------------------------

    def _play_tick(self) -> None:
        run = self.greedy
        if run is None or self._play is None or not run.frames:
            self._play = None
            self._timer.pause()
            return
        started, times, ends = self._play
        robot_time = (time.perf_counter() - started) * GREEDY_SPEED
        n = max(bisect.bisect_right(times, robot_time) - 1, 0)
        t, frame = run.frames[n]
        done = bisect.bisect_right(ends, t)  # actions finished by this frame
        trail = [(float(x), float(y)) for x, y, _ in run.poses[: done + 1]] + [(frame.x, frame.y)]
        self.map.show_robot(Robot(frame.x, frame.y, frame.theta, flash=frame.phase == "backoff"))
        self.map.show_trail(trail)
        if n >= len(times) - 1:
            self._play = None
            self._timer.pause()
            self._draw()  # the result, now that the robot has arrived
