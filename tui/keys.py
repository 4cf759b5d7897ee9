"""Every key of the app: the bindings (with their alternates) and what the help
screen says about them."""

from __future__ import annotations

from textual.binding import Binding

TEACHER_DEMOS = 5  # the paper's number of demonstrations
DRIVE = Binding.Group("drive", compact=True)

# The lab screen's keys (tui/screens/lab.py).
LAB_BINDINGS = [
    Binding("up,w,k", "drive('forward')", "forward", key_display="↑", group=DRIVE),
    Binding("left,a,h", "drive('ccw')", "turn ccw", key_display="←", group=DRIVE),
    Binding("right,d,l", "drive('cw')", "turn cw", key_display="→", group=DRIVE),
    Binding("n", "new", "new demo"),
    Binding("x", "discard", "discard", show=False),
    Binding("t", "teacher", "teacher"),
    Binding("m", "demonstrations", "demos", show=False),
    Binding("o", "overlay", "heat map"),
    Binding("comma,less_than_sign", "heading(-1)", "heat: previous heading", show=False),
    Binding("full_stop,greater_than_sign", "heading(1)", "heat: next heading", show=False),
    Binding("1", "param('tau', -1)", "τ down", show=False),
    Binding("2", "param('tau', 1)", "τ up", show=False),
    Binding("3", "param('eta', -1)", "η down", show=False),
    Binding("4", "param('eta', 1)", "η up", show=False),
    Binding("5", "param('radius', -1)", "radius down", show=False),
    Binding("6", "param('radius', 1)", "radius up", show=False),
    Binding("s", "sonar", "sonar"),
    Binding("p", "trails", "trails", show=False),
    Binding("minus,underscore", "speed(-1)", "slower", show=False),
    Binding("plus,equals_sign", "speed(1)", "faster", show=False),
    Binding("T,f5", "training", "train", key_display="T"),
    # The H inspector: a cell selected; the arrow keys move it instead of driving.
    Binding("c", "cells", "H cells"),
    Binding("down,j", "cursor('down')", "cell down", show=False),
    Binding("enter", "cell_sources", "sources", show=False),
    Binding("escape", "cells_off", "cells off", show=False),
    Binding("pageup,shift+up", "scroll_map(-1)", "scroll up", show=False),
    Binding("pagedown,shift+down", "scroll_map(1)", "scroll down", show=False),
]

# The app's own keys (tui/app.py), on every screen: the footer lists them after the
# screen's, so in an 80-column footer help stays in view.
# Each ctrl and F key has a letter too: a browser keeps ctrl+w, ctrl+t and ctrl+n to
# itself and may take F1, F3, F5, ctrl+s, ctrl+o or ctrl+q before the page sees them.
APP_BINDINGS = [
    Binding("question_mark,f1", "help", "help", key_display="?"),
    Binding("ctrl+s,f2,S", "save_session", "save", key_display="^s"),
    Binding("ctrl+o,f3,O", "open_session", "open", key_display="^o"),
    Binding("ctrl+q", "quit", "quit", key_display="^q"),
    Binding("Q", "ask_quit", "quit (asks first)", show=False),
]

# The lesson's keys (tui/lesson_mode.py), on every screen: priority, so that a list or a
# scrolling pane with focus does not take PgDn; the app switches them off under a dialog.
LESSON_BINDINGS = [
    Binding("L,f4", "lesson", "lesson", key_display="L", priority=True),
    Binding("pagedown,ctrl+n", "chapter(1)", "next chapter", show=False, priority=True),
    Binding("pageup,ctrl+p", "chapter(-1)", "previous chapter", show=False, priority=True),
    # The pane's own scrolling: keys no screen uses ({ }, and ctrl+↑ ↓ where it reaches).
    Binding("right_curly_bracket,ctrl+down", "lesson_scroll(1)", "scroll the lesson down",
            show=False, priority=True),
    Binding("left_curly_bracket,ctrl+up", "lesson_scroll(-1)", "scroll the lesson up",
            show=False, priority=True),
]
LESSON_ROWS = [
    ("L F4", "the lesson: open / close its pane, on any screen (hfdlab lesson opens it)"),
    ("PgDn ctrl+n", "the lesson's next chapter (it opens the screen the chapter shows)"),
    ("PgUp ctrl+p", "the lesson's previous chapter"),
    ("} ctrl+↓", "scroll the lesson pane down (a chapter longer than the pane)"),
    ("{ ctrl+↑", "scroll the lesson pane up"),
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

# A lesson's {key:name} (tui/lessons.py KEY_PLACEHOLDERS): the binding's action and the
# key a terminal user presses, as the footer names it; in a browser, BROWSER_KEYS's
# letter for that action where there is one (tests hold both to the bindings).
LESSON_KEYS = {
    "train": ("start", "F5"), "stop": ("stop", "F6"), "training": ("training", "T"),
    "inspect": ("inspect", "i"), "help": ("help", "?"), "lesson": ("lesson", "L"),
    "next_chapter": ("chapter(1)", "PgDn"), "previous_chapter": ("chapter(-1)", "PgUp"),
    "back": ("back", "Esc"), "step": ("step", "space"), "finish": ("finish", "f"),
    "next_episode": ("next_episode", "n"), "skip": ("skip(10)", "N"),
    "overlay": ("overlay", "v"), "heading": ("heading(1)", ", ."), "play": ("play", "p"),
    "faster": ("speed(1)", "+"), "slower": ("speed(-1)", "-"),
    "figure3": ("figure('curves')", "1"), "figure4": ("figure('t')", "2"),
    "figure5": ("figure('footprint')", "3"), "decides": ("decides", "d"),
    "moving_mean": ("smooth", "m"), "zoom": ("zoom", "z"), "band": ("spread", "b"),
    "teacher": ("teacher", "t"), "cells": ("cells", "c"),
}  # fmt: skip


def lesson_key_values(browser: bool = False) -> dict[str, str]:
    """The values of a lesson's {key:name} placeholders: the keys in use."""
    return {f"key:{name}": BROWSER_KEYS.get(action, key) if browser else key
            for name, (action, key) in LESSON_KEYS.items()}  # fmt: skip

KEY_NAMES = {"up": "↑", "left": "←", "right": "→", "down": "↓", "question_mark": "?",
             "plus": "+", "minus": "-", "equals_sign": "=", "underscore": "_", "comma": ",",
             "full_stop": ".", "less_than_sign": "<", "greater_than_sign": ">",
             "delete": "Del", "escape": "Esc", "f1": "F1", "f2": "F2", "f5": "F5", "f3": "F3",
             "right_square_bracket": "]", "left_square_bracket": "[",
             "backspace": "Backspace", "enter": "Enter", "pageup": "PgUp",
             "pagedown": "PgDn", "shift+up": "shift+↑", "shift+down": "shift+↓", "f4": "F4",
             "space": "space", "right_curly_bracket": "}", "left_curly_bracket": "{",
             "ctrl+down": "ctrl+↓", "ctrl+up": "ctrl+↑"}  # fmt: skip

LONG = {
    "drive('forward')": "FORWARD: drive until the cell changes",
    "drive('ccw')": "TURN_CCW: turn 22.5° counter-clockwise",
    "drive('cw')": "TURN_CW: turn 22.5° clockwise",
    "new": "new demonstration from a random start pose",
    "discard": "discard the demonstration under way (back to its start)",
    "teacher": f"load the scripted teacher's {TEACHER_DEMOS} demonstrations",
    "demonstrations": "list recorded demonstrations (delete one there)",
    "overlay": "show / hide the heat map of the heuristic H",
    "sonar": "show / hide the 16 sonar rays",
    "trails": "show / hide the recorded demonstrations' trails",
    "speed(-1)": "slower animation (0.5× … 32× robot time)",
    "speed(1)": "faster animation",
    "save_session": "save the session (lab, demonstrations, results) to a .hfd file",
    "open_session": "open a saved session (.hfd) or a Minari dataset (minari:ID), replay it",
    "training": "training: Q-learning, HAQL and HfDAQL, their curves, t tests and policy",
    "cells": "the H inspector: select a cell (arrows or a click) to see H of its 16 "
             "headings × 3 actions and where each value came from; c again leaves",
    "cursor('down')": "the H inspector: the cell below",
    "cell_sources": "the H inspector: every value of the cell with its source",
    "cells_off": "leave the H inspector (back to driving)",
    "scroll_map(-1)": "scroll the map up (a small terminal: it follows the robot again when "
                      "it moves)",
    "scroll_map(1)": "scroll the map down",
    "help": "this screen",
    "quit": "quit",
    "lesson": LESSON_ROWS[0][1],
    "chapter(1)": LESSON_ROWS[1][1],
    "chapter(-1)": LESSON_ROWS[2][1],
    "lesson_scroll(1)": LESSON_ROWS[3][1],
    "lesson_scroll(-1)": LESSON_ROWS[4][1],
    "ask_quit": "quit, after a yes (the browser's way: ctrl+q may close the browser)",
}


def key_rows() -> list[tuple[str, str]]:
    """(keys, what they do) for every binding, for the help screen."""
    rows = []
    for binding in BINDINGS:
        keys = " ".join(KEY_NAMES.get(k, k) for k in binding.key.split(","))
        rows.append((keys, LONG.get(binding.action, binding.description)))
    rows.append(("click", "start a demonstration from the free cell clicked (in the H "
                 "inspector: select the cell)"))
    return rows
