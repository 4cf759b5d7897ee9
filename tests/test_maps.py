"""Map files: the built-in lab, and every kind of bad map refused in one line."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import Map, MapError, Rect, load_map, parse_map

from .conftest import ROOM, make_lab


def test_default_map_is_the_papers_lab(lab):
    assert (lab.nx, lab.ny) == (40, 29)
    assert lab.n_states == 18_560
    assert lab.map.width == 10.0 and lab.map.height == 7.25
    kinds = {r.kind for r in lab.map.obstacles}
    assert {"desk", "locker"} <= kinds
    # The goal is the lower-right 1 m × 1 m and some of it holds the robot.
    assert lab.map.goal == Rect(9.0, 10.0, 0.0, 1.0)
    assert (lab.free & lab.goal).any()
    assert lab.unreachable == 0


def bad(text: str) -> str:
    with pytest.raises(MapError) as info:
        make_lab(text, "room.toml")
    message = str(info.value)
    assert message.startswith("room.toml: ")
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    "text, words",
    [
        ("width = = 3", "not valid TOML"),
        (ROOM.replace("width = 5.0", ""), "missing key 'width'"),
        (ROOM.replace("width = 5.0", 'width = "five"'), "'width' must be a positive number"),
        (ROOM.replace("width = 5.0", "width = -5.0"), "'width' must be a positive number"),
        (ROOM.replace("width = 5.0", "width = nan"), "'width' must be a positive number"),
        (ROOM.replace("width = 5.0", "width = 5.1"), "not a whole number of 0.25 m cells"),
        (ROOM + "obstacles = 3\n", "unknown key 'obstacles'"),
        (ROOM.split("[goal]")[0], "missing [goal] table"),
        (ROOM.replace("x = [4.0, 5.0]", "x = [4.0, 5.5]"), "[goal]: x = [4.0, 5.5] lies outside"),
        (ROOM.replace("x = [4.0, 5.0]", "x = [4.0]"), "[goal]: x must be [low, high]"),
        (ROOM.replace("x = [4.0, 5.0]", "x = [5.0, 4.0]"), "is empty"),
        (ROOM.replace("x = [4.0, 5.0]", 'x = ["a", 5.0]'), "must hold two numbers"),
        (ROOM + '[[obstacle]]\nkind = "desk"\nx = [1, 2]\ny = [3, 4.5]\n', "obstacle 1: y"),
        (ROOM + '[[obstacle]]\nkind = 3\nx = [1, 2]\ny = [1, 2]\n', "'kind' must be a string"),
        (ROOM + '[[obstacle]]\nx = [1, 2]\nyy = [1, 2]\n', "obstacle 1: unknown key 'yy'"),
        # The goal squeezed into the corner, where no centre can be.
        (ROOM.replace("x = [4.0, 5.0]", "x = [4.75, 5.0]").replace("y = [0.0, 1.0]",
                                                                   "y = [0.0, 0.25]"),
         "no cell of the goal"),
        # Furniture filling the room.
        (ROOM + '[[obstacle]]\nx = [0.0, 4.0]\ny = [0.0, 4.0]\n', "no free cell"),
    ],
)
def test_bad_maps_are_refused_with_one_line(text, words):
    assert words in bad(text)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(MapError, match="no such map file"):
        load_map(tmp_path / "nope.toml")
    with pytest.raises(MapError, match="is a directory"):
        load_map(tmp_path)
    binary = tmp_path / "map.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(MapError, match="not a text file"):
        load_map(binary)


def test_closed_off_cells_are_counted_and_never_starts():
    # A walled-off box in the north-west corner, big enough to hold free cells.
    box = ROOM + "".join(
        f'[[obstacle]]\nkind = "wall"\nx = [{x0}, {x1}]\ny = [{y0}, {y1}]\n'
        for x0, x1, y0, y1 in ((2.0, 2.1, 1.9, 4.0), (0.0, 2.1, 1.9, 2.0))
    )
    lab = make_lab(box)
    assert lab.unreachable > 0
    starts = set(lab.world.start_cells.tolist())
    for j, i in zip(*(lab.free & ~lab.reachable).nonzero(), strict=True):
        assert j * lab.nx + i not in starts
        assert lab.centre(i, j)[0] < 2.0  # they are inside the box


rects = st.builds(
    lambda x0, w, y0, h, kind: Rect(x0, min(x0 + w, 10.0), y0, min(y0 + h, 7.25), kind),
    st.floats(0.0, 9.0),
    st.floats(0.1, 3.0),
    st.floats(0.0, 6.0),
    st.floats(0.1, 3.0),
    st.text(max_size=12),
)


@given(st.lists(rects, max_size=6), st.text(max_size=20))
def test_to_toml_reads_back_to_the_same_map(obstacles, name):
    m = Map(name, 10.0, 7.25, 0.25, Rect(9.0, 10.0, 0.0, 1.0), tuple(obstacles), "x.toml")
    assert parse_map(m.to_toml(), "x.toml") == m


def test_the_default_map_file_round_trips(lab):
    again = Lab.from_map(parse_map(lab.map.to_toml(), lab.map.source))
    assert (again.free == lab.free).all()
