"""The training settings as a list: ↑/↓ choose a row, -/+ change it by one step,
Enter types an exact value (or toggles an algorithm). The panel only holds the
values; the screen checks them (Experiment.check) and says what is wrong."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.message import Message
from textual.widgets import Input, Static

from hfdlab.core.experiment import Experiment
from hfdlab.core.params import ALGORITHMS, Params

from ..keys import SETTINGS_BINDINGS

# Episodes step along 1, 2, 5, 10, 20, 50, ... rather than by a fixed amount.
LADDER = tuple(m * 10**e for e in range(7) for m in (1, 2, 5))


@dataclass(frozen=True)
class Setting:
    key: str
    label: str
    kind: str  # "algorithm" | "int" | "float"
    step: float = 1.0  # 0: along LADDER

    @property
    def short(self) -> str:
        """The label in a narrow panel: the symbol alone."""
        return self.label.split()[0].rstrip(",")


SETTINGS = (
    *(Setting(a, label, "algorithm") for a, label in ALGORITHMS.items()),
    Setting("episodes", "episodes", "int", 0),
    Setting("sessions", "sessions", "int"),
    Setting("seed", "seed", "int"),
    Setting("alpha", "α learning rate", "float", 0.05),
    Setting("gamma", "γ discount", "float", 0.05),
    Setting("epsilon", "ε exploration", "float", 0.05),
    Setting("xi", "ξ weight of H", "float", 0.5),
    Setting("tau", "τ similarity", "float", 0.05),
    Setting("eta", "η per demo pair", "float", 1.0),
    Setting("radius", "radius, cells", "int"),
)
PARAMS = ("alpha", "gamma", "epsilon", "xi", "tau", "eta", "radius")


def values_of(exp: Experiment) -> dict[str, float | int | bool]:
    """The panel's values for an experiment."""
    values: dict[str, float | int | bool] = {a: a in exp.algorithms for a in ALGORITHMS}
    values |= {"episodes": exp.episodes, "sessions": exp.sessions, "seed": exp.seed}
    values |= {name: getattr(exp.params, name) for name in PARAMS}
    return values


def experiment_of(values: dict[str, float | int | bool], base: Experiment) -> Experiment:
    """The experiment the values describe (not yet checked); the rest from `base`."""
    params = {name: values[name] for name in PARAMS}
    return Experiment(
        algorithms=tuple(a for a in ALGORITHMS if values[a]),
        episodes=int(values["episodes"]), sessions=int(values["sessions"]),
        seed=int(values["seed"]), demos=base.demos, engine=base.engine,
        params=Params(**{**base.params.to_dict(), **params}),
    )  # fmt: skip


def _show(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return ""
    if isinstance(value, int):
        return f"{value:,}" if abs(value) < 10**12 else f"{value:.3g}"
    return f"{value:.6g}"


def stepped(setting: Setting, value: float | int, step: int) -> float | int:
    """One step up or down; a value may leave its range (the screen says so)."""
    if setting.step == 0:  # the ladder: the next rung above or below
        rungs = [r for r in LADDER if (r > value if step > 0 else r < value)]
        return (min(rungs) if step > 0 else max(rungs)) if rungs else value
    if setting.kind == "int":
        return int(value) + step * int(setting.step)
    return round(float(value) + step * setting.step, 10)


def parsed(setting: Setting, text: str) -> float | int:
    """The typed value, or ValueError saying what is wrong with it."""
    text = text.strip().replace(",", "").replace("_", "")
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{setting.label}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{setting.label}: {text!r} is not a finite number")
    if setting.kind == "int":
        if value != int(value):
            raise ValueError(f"{setting.label}: {text!r} is not a whole number")
        return int(value)
    return value


class SettingsPanel(Vertical, can_focus=True):
    """The rows of SETTINGS with their values; posts Changed on every change."""

    BINDINGS = SETTINGS_BINDINGS

    @dataclass
    class Changed(Message):
        """The values now; `problem` says why the last typed value was refused."""

        values: dict[str, float | int | bool]
        problem: str = ""

    def __init__(self, exp: Experiment, **kwargs):
        super().__init__(**kwargs)
        self.values = values_of(exp)
        self.cursor = 0
        self.editing = False

    def compose(self) -> ComposeResult:
        yield Static(id="settings-rows")
        yield Input(id="settings-edit", compact=True, restrict=r"[0-9eE.,_+\-]*",
                    select_on_focus=True)  # fmt: skip

    def on_mount(self) -> None:
        self.query_one(Input).display = False
        self.border_title = "↑↓ choose -+ change ⏎ type"
        self._render_rows()

    @property
    def setting(self) -> Setting:
        return SETTINGS[self.cursor]

    def set_values(self, values: dict[str, float | int | bool]) -> None:
        """Take these values (attributes down); posts no message."""
        self.values = dict(values)
        self._render_rows()

    # -- keys -------------------------------------------------------------------------------

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if self.editing:
            return False  # the typing goes to the input
        if action == "toggle":
            return self.setting.kind == "algorithm" or None
        return True

    def action_move(self, step: int) -> None:
        self.cursor = (self.cursor + step) % len(SETTINGS)
        self._render_rows()

    def action_change(self, step: int) -> None:
        setting = self.setting
        if setting.kind == "algorithm":
            self.action_toggle()
            return
        self._set(setting.key, stepped(setting, self.values[setting.key], step))

    def action_toggle(self) -> None:
        if self.setting.kind == "algorithm":
            self._set(self.setting.key, not self.values[self.setting.key])

    def action_edit(self) -> None:
        setting = self.setting
        if setting.kind == "algorithm":
            self.action_toggle()
            return
        edit = self.query_one(Input)
        edit.value = str(self.values[setting.key])
        edit.border_title = setting.label
        edit.placeholder = f"{setting.label}: type a value, Enter to take it, Esc to cancel"
        edit.display = True
        self.editing = True
        self._render_rows()
        edit.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        try:
            value = parsed(self.setting, event.value)
        except ValueError as error:
            self._end_edit()
            self.post_message(self.Changed(dict(self.values), str(error)))
            return
        self._end_edit()
        self._set(self.setting.key, value)

    def on_key(self, event: events.Key) -> None:
        if self.editing and event.key == "escape":
            event.stop()
            self._end_edit()

    def cancel_edit(self) -> bool:
        """End typing without taking the value; True if there was any."""
        if not self.editing:
            return False
        self._end_edit()
        return True

    def on_click(self, event: events.Click) -> None:
        offset = event.get_content_offset(self)
        if offset is not None and 0 <= offset.y < len(SETTINGS) and not self.editing:
            self.cursor = offset.y
            self._render_rows()

    # -- bookkeeping ------------------------------------------------------------------------

    def _end_edit(self) -> None:
        self.editing = False
        self.query_one(Input).display = False
        self.focus()
        self._render_rows()

    def _set(self, key: str, value: float | int | bool) -> None:
        self.values[key] = value
        self._render_rows()
        self.post_message(self.Changed(dict(self.values)))

    def on_resize(self) -> None:
        self._render_rows()

    def _render_rows(self) -> None:
        text = Text(no_wrap=True, overflow="ellipsis")
        narrow = 0 < self.content_size.width < 27  # "▸ " + 16 + " " + 8
        for n, setting in enumerate(SETTINGS):
            here = n == self.cursor
            value = self.values[setting.key]
            if setting.kind == "algorithm":
                line = f"{'▸' if here else ' '} [{'x' if value else ' '}] {setting.label}"
            elif narrow:
                line = f"{'▸' if here else ' '} {setting.short:<9} {_show(value):>9}"
            else:
                line = f"{'▸' if here else ' '} {setting.label:<16} {_show(value):>8}"
            style = "reverse" if here and self.has_focus and not self.editing else (
                "bold" if here else "")  # fmt: skip
            text.append(line, style=style)
            if n < len(SETTINGS) - 1:
                text.append("\n")
        self.query_one("#settings-rows", Static).update(text)

    def on_focus(self) -> None:
        self._render_rows()

    def on_blur(self) -> None:
        self._render_rows()
