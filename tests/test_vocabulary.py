"""One source per vocabulary. The lab's words: one rule gives a cell its kind, and every
renderer draws every kind (a kind without a look would be a crash on the first map that
has it). The open choices: one table gives Params its defaults, its check, the flags and
the sweep preset."""

from __future__ import annotations

import numpy as np
import pytest

from hfdlab.sim import vocabulary
from hfdlab.sim.vocabulary import CellKind, cell_kind, cell_kinds, reward


@pytest.mark.parametrize(("map_kind", "free", "reachable", "kind"), [
    ("wall", True, True, CellKind.WALL),
    ("desk", False, False, CellKind.DESK),
    ("locker", True, False, CellKind.LOCKER),
    ("bookcase", False, False, CellKind.OBSTACLE),  # a label of the map's own
    ("goal", True, True, CellKind.GOAL),
    ("", True, True, CellKind.FREE),
    ("", True, False, CellKind.CUT_OFF),
    ("", False, True, CellKind.FLOOR),
    ("", None, False, CellKind.FLOOR),  # the lab not ready yet
])  # fmt: skip
def test_one_rule_gives_a_cell_its_kind(map_kind, free, reachable, kind):
    assert cell_kind(map_kind, free, reachable) is kind


def test_the_rule_over_a_grid_reads_the_masks_by_row_and_column():
    kinds = [["", "desk"], ["", "goal"]]
    free = np.array([[True, False], [False, True]])
    reachable = np.array([[False, False], [False, True]])
    assert cell_kinds(kinds, free, reachable) == [
        [CellKind.CUT_OFF, CellKind.DESK], [CellKind.FLOOR, CellKind.GOAL]]
    assert cell_kinds(kinds, None, None)[0][0] is CellKind.FLOOR


def test_every_renderer_has_a_look_for_every_kind():
    from hfdlab.sim.gym import render
    from hfdlab.tui import drawing, glyphs

    for table in (vocabulary.GLYPHS, render.COLOURS, drawing.GLYPHS, glyphs.ROOM):
        assert set(table) == set(CellKind)
    assert all(len(look) == glyphs.CELL_WIDTH for look, _ in glyphs.ROOM.values())
    assert {len(g) for g in vocabulary.GLYPHS.values()} == {1}


def test_the_rewards_are_the_papers():
    assert (reward(True, True), reward(False, True), reward(False, False)) == (1000, -50, -1)


def test_the_heading_bins_and_the_arrows_agree():
    assert vocabulary.HEADINGS * vocabulary.BIN_DEGREES == 360.0
    for k in range(vocabulary.HEADINGS):
        theta = k * vocabulary.BIN
        assert vocabulary.heading_bin(theta) == k
        if k % 2 == 0:  # a bin on a 45° arrow (an odd bin lies on the line between two)
            assert vocabulary.arrow(theta) == vocabulary.ARROWS[k // 2]


def test_the_flags_and_the_sweep_preset_are_built_from_params_experiment_and_the_choices():
    from dataclasses import fields

    from hfdlab.core.params import OPEN_CHOICES, Experiment, Params
    from hfdlab.core.sweep import PRESETS
    from hfdlab.tui.cli import build_parser
    from hfdlab.tui.commands.options import experiment_from, params_from

    train = build_parser().parse_args(["train"])
    assert params_from(train) == Params()
    assert experiment_from(train, "train") == Experiment()  # the flags' defaults are its own
    assert experiment_from(build_parser().parse_args(
        ["train", "--eval-every", "5", "--target-coverage", "any", "--demo-sets", "2"]),
        "train") == Experiment(eval_every=5, target_coverage=None, demo_sets=2)  # fmt: skip
    for name, values in OPEN_CHOICES.items():
        assert getattr(Params(), name) == values[0] == getattr(train, name), name
        if isinstance(values[0], str):
            flag = f"--{name.replace('_', '-')}"
            for value in values:
                assert getattr(build_parser().parse_args(["train", flag, value]), name) == value
            with pytest.raises(ValueError, match=f"{name} = 'other' is not one of"):
                Params(**{name: "other"}).check()
    designs = [axes[0] for axes in PRESETS["open-choices"].designs]
    assert designs == list(OPEN_CHOICES.items())
    # Every parameter but HAQL's ad hoc value is a flag of its own name.
    flagged = {f.name for f in fields(Params) if hasattr(train, f.name)}
    assert flagged == set(Params.names()) - {"adhoc"}
