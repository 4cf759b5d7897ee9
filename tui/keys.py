"""Every key of the app, its one source: each screen's bindings, each with its help
(`tooltip=`, what the help screens list and the footer shows on hover; the footer
shows the short `description`) and an `id=` (a keymap or a lesson names it by that),
and the one builder of help rows."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import replace

from textual.binding import Binding

from hfdlab.core.figures import EARLY, SMOOTHING

TEACHER_DEMOS = 5  # the paper's number of demonstrations
JUMP = 100  # actions that replay's [ and ] skip
SKIP = 10  # episodes that the inspector's N learns unseen
DRIVE = Binding.Group("drive", compact=True)
FIGURE_KEYS = Binding.Group("figures", compact=True)


def bind(keys: str, action: str, description: str, tooltip: str = "", **kw) -> Binding:
    """A Binding whose help is `tooltip` (the description where that says it all)."""
    return Binding(keys, action, description, tooltip=tooltip or description, **kw)


# [ ] step the session back and on, , . the heading, on every screen that has them.
STEP_KEYS = {"session": ("left_square_bracket", "right_square_bracket"),
             "heading": ("comma,less_than_sign", "full_stop,greater_than_sign")}


def steps(which: str, screen: str, tooltips: tuple[str, str] = ("", ""),
          say: str = "") -> list[Binding]:
    """The two hidden keys of STEP_KEYS[which] (previous, next) on `screen`."""
    return [bind(k, f"{which}({way})", f"{say}{word} {which}", tip, show=False,
                 id=f"{screen}.{which}_{word}")
            for k, way, word, tip in zip(STEP_KEYS[which], (-1, 1), ("previous", "next"),
                                         tooltips, strict=True)]  # fmt: skip


# The lab screen's keys (tui/screens/lab.py).
LAB_BINDINGS = [
    bind("up,w,k", "drive('forward')", "forward", "FORWARD: drive until the cell changes",
         key_display="↑", group=DRIVE, id="lab.forward"),
    bind("left,a,h", "drive('ccw')", "turn ccw", "TURN_CCW: turn 22.5° counter-clockwise",
         key_display="←", group=DRIVE, id="lab.turn_ccw"),
    bind("right,d,l", "drive('cw')", "turn cw", "TURN_CW: turn 22.5° clockwise",
         key_display="→", group=DRIVE, id="lab.turn_cw"),
    bind("n", "new", "new demo", "new demonstration from a random start pose", id="lab.new"),
    bind("x", "discard", "discard", "discard the demonstration under way (back to its start)",
         show=False, id="lab.discard"),
    bind("t", "teacher", "teacher",
         f"load the scripted teacher's {TEACHER_DEMOS} demonstrations", id="lab.teacher"),
    bind("m", "demonstrations", "demos", "list recorded demonstrations (delete one there)",
         show=False, id="lab.demonstrations"),
    bind("o", "overlay", "heat map", "show / hide the heat map of the heuristic H",
         id="lab.overlay"),
    *steps("heading", "lab", say="heat: "),
    # 1 2 τ, 3 4 η, 5 6 radius: down, up.
    *(bind(str(2 * i + 1 + way), f"param('{name}', {2 * way - 1})", f"{shown} {word}",
           show=False, id=f"lab.{name}_{word}")
      for i, (name, shown) in enumerate((("tau", "τ"), ("eta", "η"), ("radius", "radius")))
      for way, word in enumerate(("down", "up"))),
    bind("s", "sonar", "sonar", "show / hide the 16 sonar rays", id="lab.sonar"),
    bind("p", "trails", "trails", "show / hide the recorded demonstrations' trails",
         show=False, id="lab.trails"),
    bind("minus,underscore", "speed(-1)", "slower", "slower animation (0.5× … 32× robot time)",
         show=False, id="lab.slower"),
    bind("plus,equals_sign", "speed(1)", "faster", "faster animation", show=False,
         id="lab.faster"),
    bind("T,f5", "training", "train",
         "training: Q-learning, HAQL and HfDAQL, their curves, t tests and policy",
         key_display="T", id="lab.training"),
    # The H inspector: a cell selected; the arrow keys move it instead of driving.
    bind("c", "cells", "H cells", "the H inspector: select a cell (arrows or a click) to see "
         "H of its 16 headings × 3 actions and where each value came from; c again leaves",
         id="lab.cells"),
    bind("down,j", "cursor('down')", "cell down", "the H inspector: the cell below",
         show=False, id="lab.cell_down"),
    bind("enter", "cell_sources", "sources",
         "the H inspector: every value of the cell with its source", show=False,
         id="lab.cell_sources"),
    bind("escape", "cells_off", "cells off", "leave the H inspector (back to driving)",
         show=False, id="lab.cells_off"),
    bind("pageup,shift+up", "scroll_map(-1)", "scroll up", "scroll the map up (a small "
         "terminal: it follows the robot again when it moves)", show=False,
         id="lab.scroll_up"),
    bind("pagedown,shift+down", "scroll_map(1)", "scroll down", "scroll the map down",
         show=False, id="lab.scroll_down"),
]
# The lab screen's own quit goes before its keys (the app's after them).
LAB_SCREEN_BINDINGS = [bind("ctrl+q", "app.quit", "quit", key_display="^q", id="lab.quit"),
                       *LAB_BINDINGS]
LAB_CLICK = ("click", "start a demonstration from the free cell clicked (in the H "
             "inspector: select the cell)")

# The app's own keys (tui/app.py), on every screen: the footer lists them after the
# screen's, so in an 80-column footer help stays in view.
# Each ctrl and F key has a letter too: a browser keeps ctrl+w, ctrl+t and ctrl+n to
# itself and may take F1, F3, F5, ctrl+s, ctrl+o or ctrl+q before the page sees them.
APP_BINDINGS = [
    bind("question_mark,f1", "help", "help", "this screen", key_display="?", id="app.help"),
    bind("ctrl+s,f2,S", "save_session", "save",
         "save the session (lab, demonstrations, results) to a .hfd file", key_display="^s",
         id="app.save"),
    bind("ctrl+o,f3,O", "open_session", "open",
         "open a saved session (.hfd) or a Minari dataset (minari:ID), replay it",
         key_display="^o", id="app.open"),
    bind("ctrl+q", "quit", "quit", key_display="^q", id="app.quit"),
    bind("Q", "ask_quit", "quit (asks first)",
         "quit, after a yes (the browser's way: ctrl+q may close the browser)", show=False,
         id="app.ask_quit"),
]

# The lesson's keys (tui/lesson_mode.py), on every screen: priority, so that a list or a
# scrolling pane with focus does not take PgDn; the app switches them off under a dialog.
LESSON_BINDINGS = [
    bind("L,f4", "lesson", "lesson",
         "the lesson: open / close its pane, on any screen (hfdlab lesson opens it)",
         key_display="L", priority=True, id="lesson.pane"),
    bind("pagedown,ctrl+n", "chapter(1)", "next chapter",
         "the lesson's next chapter (it opens the screen the chapter shows)", show=False,
         priority=True, id="lesson.next_chapter"),
    bind("pageup,ctrl+p", "chapter(-1)", "previous chapter", "the lesson's previous chapter",
         show=False, priority=True, id="lesson.previous_chapter"),
    # The pane's own scrolling: keys no screen uses ({ }, and ctrl+↑ ↓ where it reaches).
    bind("right_curly_bracket,ctrl+down", "lesson_scroll(1)", "scroll the lesson down",
         "scroll the lesson pane down (a chapter longer than the pane)", show=False,
         priority=True, id="lesson.scroll_down"),
    bind("left_curly_bracket,ctrl+up", "lesson_scroll(-1)", "scroll the lesson up",
         "scroll the lesson pane up", show=False, priority=True, id="lesson.scroll_up"),
]
APP_BINDINGS = [*APP_BINDINGS, *LESSON_BINDINGS]
# What the footer shows in a browser (`hfdlab serve`): the letters, for every screen.
BROWSER_KEYS = {"save_session": "S", "open_session": "O", "quit": "Q", "app.quit": "Q",
                "training": "T", "start": "r", "stop": "s", "help": "?"}  # fmt: skip
BROWSER_NOTE = (
    "In a browser: the browser keeps ctrl+w, ctrl+t and ctrl+n, and may take F1, F3, F5 "
    "(reload), ctrl+s, ctrl+o or ctrl+q. The letters always reach the lab: S saves, O "
    "opens, Q quits (after a yes: it ends this tab's lab), T trains (there r starts, s "
    "stops), ? helps. Sessions are saved on the server, in its save folder."
)

BINDINGS = LAB_BINDINGS + APP_BINDINGS  # what the lab's help screen lists

# The figures' keys, the same in the training screen and in the results view of replay
# mode (tui/widgets/results_view.py).
FIGURE_BINDINGS = [
    bind("1", "figure('curves')", "Fig. 3",
         "Figure 3: learning curves, mean steps per episode (log)", id="figures.curves"),
    bind("2", "figure('t')", "Fig. 4", "Figure 4: Student's t of each algorithm against "
         "HfDAQL", id="figures.t"),
    bind("3", "figure('footprint')", "Fig. 5",
         "Figure 5: the footprint of each algorithm's first episode", id="figures.footprint"),
    bind("4", "figure('summary')", "summary", "the summary table of hfdlab train",
         id="figures.summary"),
    bind("b", "spread", "band", "Figure 3: the band of one algorithm after another (least "
         "to most over sessions), then none", show=False, id="figures.band"),
    bind("m", "smooth", "moving mean",
         f"Figure 3: a moving mean over {SMOOTHING} episodes, or the plain mean",
         show=False, id="figures.moving_mean"),
    bind("z", "zoom", "zoom",
         f"Figures 3 and 4: episodes 1–{EARLY} (where the paper's claim lives), or all",
         show=False, id="figures.zoom"),
    bind("p", "play", "play first episodes",
         "Figure 5: play the first episodes together, step by step (again: stop)",
         show=False, id="figures.play"),
]
ONE_MAP = bind("o", "one_map", "one map", "Figure 5: the three first episodes on one map, "
               "or one room each", show=False, id="figures.one_map")
SAVE_FIGURE = bind("f", "save_figure", "save figure", "save the figure shown: SVG of the "
                   "screen; PNG and PDF with matplotlib", show=False, id="figures.save")

# The training screen's keys (tui/screens/training.py).
TRAINING_BINDINGS = [
    bind("f5,r", "start", "start", "start training with these settings", key_display="F5",
         id="training.start"),
    bind("f6,s", "stop", "stop", "stop training (within a chunk of 25 episodes)",
         key_display="F6", id="training.stop"),
    *(replace(b, group=FIGURE_KEYS) for b in FIGURE_BINDINGS[:4]),
    bind("5", "figure('policy')", "policy",
         "the greedy policy and V = max Q learned in one session", group=FIGURE_KEYS,
         id="training.policy"),
    *FIGURE_BINDINGS[4:],
    replace(SAVE_FIGURE, show=True),
    bind("pageup", "scroll('pageup')", "scroll",
         "scroll the figure shown (↑ ↓ too, once a figure has the keys)", show=False,
         id="training.scroll_up"),
    bind("pagedown", "scroll('pagedown')", "scroll", "scroll the figure shown", show=False,
         id="training.scroll_down"),
    bind("a", "algorithm(1)", "algorithm",
         "Figure 5 one under the other, and the policy: the next algorithm", show=False,
         id="training.algorithm"),
    ONE_MAP,
    *steps("session", "training", ("Figure 5 and the policy: the previous session",
                                   "Figure 5 and the policy: the next session")),
    *steps("heading", "training", ("the policy: the previous heading",
                                   "the policy: the next heading")),
    bind("v", "mode", "policy / V",
         "the policy: arrows and V, arrows only, V only, where H decides", show=False,
         id="training.mode"),
    bind("d", "decides", "where H decides", "where H decides (argmax Q + ξH ≠ argmax Q) at "
         "episodes 1, 10, 100, 500", show=False, id="training.decides"),
    bind("g", "greedy", "greedy",
         "the trained robot runs an episode from a random start (greedy)",
         id="training.greedy"),
    bind("i", "inspect", "inspect",
         "the one-step inspector: the learning loop one action at a time",
         id="training.inspect"),
    bind("e", "settings", "settings", "show / hide the settings", show=False,
         id="training.settings"),
    bind("question_mark,f1", "help", "help", "this screen", key_display="?",
         id="training.help"),
    bind("escape", "back", "lab", "back to the lab (training goes on)", key_display="Esc",
         id="training.back"),
]
TRAINING_CLICK = ("click", "the policy map: the greedy robot starts from that cell")

# The training screen's settings panel (tui/widgets/settings_panel.py); its help rows
# say "settings: ".
SETTINGS_BINDINGS = [
    bind("up,k", "move(-1)", "previous setting", show=False, id="settings.previous"),
    bind("down,j", "move(1)", "next setting", show=False, id="settings.next"),
    # Said in the panel's border rather than in the footer, which has no room.
    bind("left,minus,underscore", "change(-1)", "less", show=False, id="settings.less"),
    bind("right,plus,equals_sign", "change(1)", "more", show=False, id="settings.more"),
    bind("enter", "edit", "type a value", show=False, id="settings.edit"),
    bind("space", "toggle", "on / off", show=False, id="settings.toggle"),
]

# The figures of saved results (tui/widgets/results_view.py, in replay mode); its
# help rows say "the results (v): ". Keys side by side with one help share its row.
SCROLLS = {"up": "scroll_up", "down": "scroll_down", "pageup": "scroll_page_up",
           "pagedown": "scroll_page_down", "home": "scroll_home", "end": "scroll_end"}
RESULTS_BINDINGS = [
    *FIGURE_BINDINGS,
    *steps("session", "results", ("Figure 5: the previous / next session",) * 2),
    bind("a", "algorithm(1)", "algorithm", "Figure 5, one under the other: the next "
         "algorithm", show=False, id="results.algorithm"),
    ONE_MAP,
    SAVE_FIGURE,
    *(bind(k, f"scroll('{k}')", "scroll", "scroll the figure shown", show=False,
           id=f"results.scroll_{k}") for k in SCROLLS),
]

# Replay mode's keys (tui/screens/replay.py).
REPLAY_BINDINGS = [
    bind("space,p", "play", "play", "play / pause the track", key_display="space",
         id="replay.play"),
    bind("right,l,full_stop", "step(1)", "+1",
         "one action forward (re-animated by the physics engine)", key_display="→",
         id="replay.forward"),
    bind("left,h,comma", "step(-1)", "-1", "one action back", key_display="←",
         id="replay.back"),
    bind("right_square_bracket", f"step({JUMP})", f"+{JUMP} actions",
         f"{JUMP} actions forward (each re-animated and checked)", show=False,
         id="replay.jump_forward"),
    bind("left_square_bracket", f"step(-{JUMP})", f"-{JUMP} actions", f"{JUMP} actions back",
         show=False, id="replay.jump_back"),
    bind("0,backspace", "restart", "to the track's start", "back to the start of the track",
         show=False, id="replay.restart"),
    # The speeds are replay.SPEEDS (tests hold the text to them).
    bind("minus,underscore", "speed(-1)", "slower", "slower (0.5× … 1024× robot time)",
         show=False, id="replay.slower"),
    bind("plus,equals_sign", "speed(1)", "faster",
         "faster (as fast as the physics engine allows at the top)", show=False,
         id="replay.faster"),
    bind("shift+up", "scroll_map(-1)", "scroll the map up", show=False, id="replay.scroll_up"),
    bind("shift+down", "scroll_map(1)", "scroll the map down", show=False,
         id="replay.scroll_down"),
    bind("v", "view", "results",
         "switch between the replay and the saved results (curves, t, tables)",
         id="replay.view"),
    bind("r", "rerun", "re-run",
         "re-run the experiment from the file's seeds: does it reproduce?", id="replay.rerun"),
    bind("escape", "tracks", "tracks", "in the results: back to the list of tracks",
         key_display="esc", id="replay.tracks"),
    bind("escape,q", "close", "lab",
         "back to the lab, with this session's demonstrations and parameters",
         key_display="esc", id="replay.close"),
    bind("question_mark,f1", "help", "help", "this screen", key_display="?", id="replay.help"),
]
# The list of tracks is Textual's OptionList, with its own keys.
REPLAY_LIST = ("↑ ↓ Enter", "choose a demonstration or episode in the list and jump to it")

# The one-step inspector's keys (tui/screens/inspector.py).
INSPECTOR_BINDINGS = [
    bind("space,j", "step", "step",
         "one action: the choice of eq. (2)/(4), the outcome, the update of eq. (1)",
         key_display="space", id="inspector.step"),
    bind("f", "finish", "rest of episode", "the rest of the episode (the last step is shown)",
         id="inspector.finish"),
    bind("n", "next_episode", "next episode",
         "the next episode: the rest of this one unseen, then its start pose",
         id="inspector.next_episode"),
    bind("N", f"skip({SKIP})", f"+{SKIP} episodes",
         f"learn {SKIP} episodes unseen (compiled, as training does)", show=False,
         id="inspector.skip"),
    bind("0", "restart", "start over", "start over: Q = 0, episode 1", show=False,
         id="inspector.restart"),
    bind("a", "algorithm(1)", "algorithm",
         "the next algorithm: Q-learning, HAQL, HfDAQL (starts over)",
         id="inspector.algorithm"),
    *steps("session", "inspector", ("the previous session: its seeds (starts over)",
                                    "the next session (starts over)")),
    bind("x", "exact", "exact numbers", "every digit of every number, or 4 decimals",
         show=False, id="inspector.exact"),
    bind("v", "overlay", "overlay",
         "the map: none, H, V = max Q, the greedy action, where H decides, visits",
         id="inspector.overlay"),
    *steps("heading", "inspector", ("the overlay's heading: 22.5° less",
                                    "the overlay's heading: 22.5° more")),
    bind("p", "play", "play/pause",
         "auto-step: play / pause (the same steps as space, on a timer)", id="inspector.play"),
    # The speeds are inspector.SPEEDS (tests hold the text to them).
    bind("plus,equals_sign", "speed(1)", "faster",
         "auto-step faster: 1, 10, 100, 1,000 steps a second, as fast as it goes",
         show=False, id="inspector.faster"),
    bind("minus,underscore", "speed(-1)", "slower", "auto-step slower", show=False,
         id="inspector.slower"),
    bind("question_mark,f1", "help", "help", "this screen", key_display="?",
         id="inspector.help"),
    bind("escape", "back", "back", "back (a run of many actions is stopped first)",
         key_display="Esc", id="inspector.back"),
]

# A class (tui/class_tab.py): the keys a student's lab adds to the app's, and the
# teacher's table's keys (its footer's only: it has no help screen).
STUDENT_BINDINGS = [
    bind("u", "hand_in", "hand in", "hand in the demonstrations recorded, for the class to "
         "train on", id="class.hand_in"),
    bind("y", "class_results", "my results", "my set and its results in the class, and my "
         "rank", id="class.my_results"),
]
CLASS_BINDINGS = [
    bind("n", "names", "reveal / hide names", "reveal / hide the names to the students",
         id="class.names"),
    bind("c", "submissions", "close / open submissions", id="class.submissions"),
    bind("g", "scatter", "scatter",
         "the class's coverage against HfDAQL's early steps, one point per set",
         id="class.scatter"),
    bind("p", "pool", "train on the pooled class",
         "train on every student's latest set as one", id="class.pool"),
    bind("h", "heat", "H of the selected set",
         "H spread from the selected student's latest set, on the room", id="class.heat"),
    bind("Q,ctrl+q", "quit", "quit", id="class.quit"),
]

KEY_NAMES = {"up": "↑", "left": "←", "right": "→", "down": "↓", "question_mark": "?",
             "plus": "+", "minus": "-", "equals_sign": "=", "underscore": "_", "comma": ",",
             "full_stop": ".", "less_than_sign": "<", "greater_than_sign": ">",
             "delete": "Del", "escape": "Esc", "right_square_bracket": "]",
             "left_square_bracket": "[", "backspace": "Backspace", "enter": "Enter",
             "pageup": "PgUp", "pagedown": "PgDn", "home": "Home", "end": "End",
             "shift+up": "shift+↑", "shift+down": "shift+↓", "space": "space",
             "right_curly_bracket": "}", "left_curly_bracket": "{", "ctrl+down": "ctrl+↓",
             "ctrl+up": "ctrl+↑"}  # fmt: skip


def key_name(k: str) -> str:
    """One key as the help screens and lessons name it (F keys in capitals)."""
    return KEY_NAMES.get(k, k.upper() if re.fullmatch(r"f\d+", k) else k)


def key_names(binding: Binding) -> str:
    """Every key of `binding`, as the help screens name them."""
    return " ".join(key_name(k) for k in binding.key.split(","))


def help_rows(bindings: Iterable[Binding], say: str = "") -> list[tuple[str, str]]:
    """(keys, what they do) for the help screens: each binding's tooltip (after `say`);
    bindings side by side with the same tooltip share one row."""
    rows: list[tuple[str, str]] = []
    for binding in bindings:
        what = say + binding.tooltip
        if rows and rows[-1][1] == what:
            rows[-1] = (f"{rows[-1][0]} {key_names(binding)}", what)
        else:
            rows.append((key_names(binding), what))
    return rows


def key_rows() -> list[tuple[str, str]]:
    """The lab's help: its keys, the app's and the lesson's, and the click."""
    return [*help_rows(BINDINGS), LAB_CLICK]


# A lesson's {key:name} (tui/lessons.py KEY_PLACEHOLDERS): the id of the binding (of
# two, for a pair of keys) whose key it names, as the footer names it; in a browser,
# BROWSER_KEYS's letter for its action where there is one.
LESSON_KEYS = {
    "train": "training.start", "stop": "training.stop", "training": "lab.training",
    "inspect": "training.inspect", "help": "app.help", "lesson": "lesson.pane",
    "next_chapter": "lesson.next_chapter", "previous_chapter": "lesson.previous_chapter",
    "back": "training.back", "step": "inspector.step", "finish": "inspector.finish",
    "next_episode": "inspector.next_episode", "skip": "inspector.skip",
    "overlay": "inspector.overlay",
    "heading": ("inspector.heading_previous", "inspector.heading_next"),
    "play": "inspector.play", "faster": "inspector.faster", "slower": "inspector.slower",
    "figure3": "figures.curves", "figure4": "figures.t", "figure5": "figures.footprint",
    "decides": "training.decides", "moving_mean": "figures.moving_mean",
    "zoom": "figures.zoom", "band": "figures.band",
    "teacher": "lab.teacher", "cells": "lab.cells",
}  # fmt: skip
ALL_BINDINGS = [*LAB_SCREEN_BINDINGS, *APP_BINDINGS, *TRAINING_BINDINGS, *SETTINGS_BINDINGS,
                *RESULTS_BINDINGS, *REPLAY_BINDINGS, *INSPECTOR_BINDINGS, *STUDENT_BINDINGS,
                *CLASS_BINDINGS]  # fmt: skip
BY_ID = {b.id: b for b in ALL_BINDINGS}


def lesson_key_values(browser: bool = False) -> dict[str, str]:
    """The values of a lesson's {key:name} placeholders: the keys in use."""
    values = {}
    for name, ids in LESSON_KEYS.items():
        bindings = [BY_ID[i] for i in ((ids,) if isinstance(ids, str) else ids)]
        shown = [b.key_display or key_name(b.key.split(",")[0]) for b in bindings]
        label = " ".join(shown)
        if browser:
            label = BROWSER_KEYS.get(bindings[0].action, label)
        values[f"key:{name}"] = label
    return values
