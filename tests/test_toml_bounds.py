"""TOML is read with bounded work (issue 26.5): dotted keys (quadratic in tomllib), table
headers, and arrays or inline tables nested deep are refused by one linear scan
(sim/files.py, `parse_toml`) before tomllib sees the text, in every TOML the project
reads: map files, the map inside a session, lesson files. Each is one line, exit 2,
and costs a few MB; a valid file reads exactly as tomllib reads it."""

from __future__ import annotations

import tomllib
import tracemalloc

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hfdlab.core.experiment import Experiment
from hfdlab.saves.session import Session, save_session
from hfdlab.sim.files import (
    MAX_TOML_DOTS,
    MAX_TOML_KEY_PARTS,
    MAX_TOML_NESTING,
    MAX_TOML_TABLES,
    TomlProblem,
    parse_toml,
)
from hfdlab.sim.maps import default_map_path
from hfdlab.tui.cli import main

from .conftest import ROOM
from .hostile import manifest_edit, rewrite

PEAK = 8 * 2**20  # bytes that refusing a hostile file may take (tomllib took 22.8 GB)

# Each costs tomllib far more than its size: n²/2 for a key of n parts (6,000 parts here
# is ~18 million tuple items; the 200 KB of the issue was 22.8 GB), a table per header
# or dotted part, a stack frame per level of nesting.
HOSTILE = {
    "a dotted key": "a." * 6000 + "b = 1\n",
    "a dotted table name": "[" + "a." * 6000 + "b]\n",
    "dotted keys on many lines": "".join(f"k{n}.a.a.a.a = 1\n" for n in range(MAX_TOML_DOTS)),
    "dotted keys in inline tables": "x = {" + ", ".join(f"k{n}.a.a = 1" for n in
                                                      range(MAX_TOML_DOTS)) + "}\n",
    "many tables": "".join(f"[t{n}]\n" for n in range(MAX_TOML_TABLES + 1)),
    "nested arrays": "x = " + "[" * 50_000 + "]" * 50_000 + "\n",
    "nested inline tables": "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n",
}
WHY = {
    "a dotted key": f"more than {MAX_TOML_KEY_PARTS} dotted parts",
    "a dotted table name": f"more than {MAX_TOML_KEY_PARTS} dotted parts",
    "dotted keys on many lines": f"more than {MAX_TOML_DOTS:,} dots",
    "dotted keys in inline tables": f"more than {MAX_TOML_DOTS:,} dots",
    "many tables": f"more than {MAX_TOML_TABLES:,} [tables]",
    "nested arrays": "nested too deep",
    "nested inline tables": "nested too deep",
}


def one_line_exit_2(capsys, argv, *words) -> str:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (code, out[-300:], err[-300:])
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err[-500:]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("kind", HOSTILE)
def test_parse_toml_refuses_work_beyond_its_bounds_in_a_few_mb(kind):
    tracemalloc.start()
    try:
        with pytest.raises(TomlProblem) as info:
            parse_toml(HOSTILE[kind], "a test file")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert WHY[kind] in str(info.value) and "\n" not in str(info.value)
    assert str(info.value).startswith("line "), "the message says where"
    assert peak < PEAK, f"{kind}: {peak / 2**20:.0f} MiB to refuse"


@pytest.mark.parametrize("kind", HOSTILE)
def test_a_hostile_map_file_is_one_line_and_exit_2(tmp_path, capsys, kind):
    path = tmp_path / "hostile.toml"
    path.write_text(ROOM + HOSTILE[kind])
    one_line_exit_2(capsys, ["lab", "--map", str(path)], str(path), WHY[kind], "a map")


@pytest.mark.parametrize("kind", ["a dotted key", "many tables", "nested arrays"])
def test_a_hostile_map_inside_a_session_is_one_line_and_exit_2(tmp_path, capsys, lab, kind):
    good = tmp_path / "good.hfd"
    save_session(good, Session(lab, Experiment()))
    bad = rewrite(good, tmp_path / "bad.hfd",
                  manifest_edit(lambda m: m.update(map=m["map"] + HOSTILE[kind])))
    one_line_exit_2(capsys, ["info", str(bad)], f"{bad} (its map)", WHY[kind])


@pytest.mark.parametrize("kind", HOSTILE)
def test_a_hostile_lesson_file_is_one_line_and_exit_2(tmp_path, capsys, kind):
    path = tmp_path / "hostile.toml"
    path.write_text('[lesson]\ntitle = "t"\nformat = 1\n' + HOSTILE[kind])
    one_line_exit_2(capsys, ["lesson", str(path)], str(path), WHY[kind], "a lesson")


def test_what_the_project_writes_and_ships_reads_as_tomllib_reads_it(lab):
    from importlib import resources

    texts = [default_map_path().read_text(), lab.map.to_toml(),
             resources.files("hfdlab.tui").joinpath("data", "paper.toml").read_text()]
    for text in texts:
        assert parse_toml(text, "a test file") == tomllib.loads(text)


VALID = [
    'a = 1\nb = "x" # c\n[t]\nc.d = [1, [2, {e = 3, f.g = "h"}], ]\n[[arr]]\n'
    '"q k".\'l\' = """\nmulti "" \\"\n"""\nm = \'\'\'x\n\'\'\'\'\'\n',
    "d = 1979-05-27 07:32:00Z\ne = 1979-05-27T07:32:00-07:00\nf = 07:32:00.999\n"
    "g = 1979-05-27\nh = [\n 1, # c\n 2,\n]\ni = {}\nj = []\nk = -inf\nm = 0x1F\n"
    "n = 1_000\no = 1e+5\np = true\n",
    "x = {a = [1,\n 2]}\r\ny = 2\r\n",
    'x = """a"""""\ny = \'\'\'b\'\'\'\'\'\n',
    "[ a . b ]\n[[ c.d ]]\n[[c.d]]\ne = 1",
    "x = " + "[" * MAX_TOML_NESTING + "]" * MAX_TOML_NESTING,
    ".".join(["a"] * MAX_TOML_KEY_PARTS) + " = 1",
]


@pytest.mark.parametrize("text", VALID)
def test_valid_toml_at_the_bounds_reads_as_tomllib_reads_it(text):
    assert parse_toml(text, "a test file") == tomllib.loads(text)


# Text from TOML's own characters: whatever tomllib makes of it, parse_toml makes the
# same (the same document, or a refusal), so the scan is never stricter than tomllib.
PIECES = [*"ab1.=[]{},\"' #\n\t\\-:_+e", '"""', "'''", "\r\n", "1979-05-27 07:32", "a = ",
          "\n[t]\n", "\n[[t]]\n"]  # fmt: skip


@settings(max_examples=3000, deadline=None)
@given(st.lists(st.sampled_from(PIECES), max_size=40).map("".join))
def test_the_scan_agrees_with_tomllib_on_any_text(text):
    try:
        expected = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError):
        expected = None
    try:
        got = parse_toml(text, "a test file")
    except TomlProblem:
        got = None
    assert got == expected
