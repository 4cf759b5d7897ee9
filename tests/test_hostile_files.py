"""Hostile maps and session files (issue 10): what is not a regular file, what never
ends, what is nested or numbered past reason, what the screens could not show, and
what contradicts itself. Each is one line and exit 2, read within a memory limit
and a timeout, and nothing on disk changes."""

from __future__ import annotations

import json
import os
import re
import zipfile

import numpy as np
import pytest

from hfdlab.core import stats
from hfdlab.core.experiment import Experiment, finished_part, run_experiment
from hfdlab.core.params import Params
from hfdlab.saves.container import Archive, SessionError
from hfdlab.saves.session import Session, load_session, save_session
from hfdlab.sim.maps import MAX_CELLS, MapError, load_map, parse_map
from hfdlab.tui.cli import main

from .conftest import ROOM, make_lab
from .hostile import hfdlab_many, manifest_edit, member_swap, one_line, rewrite, snapshot

SMALL = Experiment(episodes=6, sessions=2, demos=2, seed=3, params=Params(max_steps=20_000))
CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")  # what may not reach a terminal


@pytest.fixture(scope="module")
def saved(tmp_path_factory, lab):
    results = run_experiment(lab, SMALL)
    path = tmp_path_factory.mktemp("s") / "paper.hfd"
    session = Session.from_results(lab, results)
    session.greedy = results.paths[(0, 0)][:10].copy()
    save_session(path, session)
    return path, session


def cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def refused(path, *words) -> str:
    with pytest.raises(SessionError) as info:
        load_session(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    for word in words:
        assert word in message
    return message


# -- items 8 and 9: what is not a regular file, and what never ends ----------------


def test_fifos_devices_folders_and_links_to_them_are_refused_unread(tmp_path):
    fifo = tmp_path / "pipe.hfd"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.hfd"
    folder.mkdir()
    links = {}
    for name, target in (("to-fifo", fifo), ("to-zero", "/dev/zero"),
                         ("to-urandom", "/dev/urandom"), ("to-folder", folder)):  # fmt: skip
        links[name] = tmp_path / f"{name}.hfd"
        links[name].symlink_to(target)
    # Sparse files, larger than a map or a session may be: refused from their size.
    big_map = tmp_path / "big.toml"
    with big_map.open("wb") as f:
        f.truncate(2 * 2**20)
    big_session = tmp_path / "big.hfd"
    with big_session.open("wb") as f:
        f.truncate(900 * 2**20)
    kinds = {fifo: "FIFO", folder: "directory", links["to-fifo"]: "FIFO",
             links["to-zero"]: "character device", links["to-urandom"]: "character device",
             links["to-folder"]: "directory", "/dev/zero": "character device",
             "/dev/urandom": "character device"}  # fmt: skip
    before = snapshot(tmp_path)
    argvs, expected = [], []
    for path, kind in kinds.items():
        for argv in (["lab", "--map", str(path)], ["info", str(path)], ["rerun", str(path)],
                     ["replay", str(path)]):  # fmt: skip
            argvs.append(argv)
            expected.append((str(path), kind))
    argvs += [["lab", "--map", str(big_map)], ["info", str(big_session)]]
    expected += [(str(big_map), "larger than the 1 MiB"), (str(big_session), "larger than")]
    for (code, err), (path, words) in zip(hfdlab_many(argvs), expected, strict=True):
        line = one_line(err)
        assert code == 2, (path, err)
        assert path in line and words in line, line
    assert snapshot(tmp_path) == before
    assert fifo.is_fifo()


def test_loading_opens_no_fifo_even_when_one_replaces_the_file(tmp_path, monkeypatch):
    # The file is checked once more on the open descriptor (opened without blocking):
    # a FIFO swapped in after the first check is refused, not waited on.
    fifo = tmp_path / "swapped.toml"
    os.mkfifo(fifo)
    real_stat = os.stat
    monkeypatch.setattr(os, "stat", lambda p, *a, **k: real_stat(__file__) if str(p) == str(
        fifo) else real_stat(p, *a, **k))  # fmt: skip
    with pytest.raises(MapError, match="is a FIFO"):
        load_map(fifo)


# -- item 4: what the screens need is checked when loading ---------------------------


def _jump(path):
    path = path.copy()
    path[1, 2] = (path[0, 2] + 5) % 16
    return path


@pytest.mark.parametrize("change, words", [
    (lambda s: member_swap("results/paths/0/0.npy", np.zeros((0, 3))), "holds no pose"),
    (lambda s: member_swap("greedy.npy", np.zeros((0, 3))), "greedy.npy holds no pose"),
    (lambda s: member_swap("results/paths/1/0.npy", _jump(s.results.paths[(1, 0)])),
     "its actions cannot be read back"),
    (lambda s: member_swap("results/paths/2/1.npy", s.results.paths[(2, 1)][:-1]),
     "but its episode took"),
    (lambda s: member_swap("greedy.npy", _jump(s.greedy)), "its actions cannot be read back"),
    (lambda s: manifest_edit(lambda m: m["results"].update(heuristic=False)),
     "HfDAQL's heuristic if, and only if, HfDAQL ran"),
])  # fmt: skip
def test_a_session_the_screens_cannot_show_is_one_line_before_any_screen(
    saved, tmp_path, capsys, change, words
):
    path, session = saved
    bad = rewrite(path, tmp_path / "bad.hfd", change(session))
    refused(bad, words)
    for command in ("replay", "info"):
        code, out, err = cli(capsys, command, str(bad))
        assert code == 2 and words in one_line(err) and not out


# -- item 11: duplicates and contradictions, and work bounded by what a file holds ---


def test_duplicate_member_names_are_refused(saved, tmp_path):
    path, _ = saved
    for member in ("manifest.json", "results/paths/0/0.npy"):
        refused(rewrite(path, tmp_path / "dup.hfd", duplicate=(member,)),
                f"holds two members named {member}")  # fmt: skip


def test_paths_must_be_exactly_those_of_the_first_episodes_that_ran(saved, tmp_path):
    path, session = saved
    twice = manifest_edit(lambda m: m["results"]["paths"].append([0, 0]))
    refused(rewrite(path, tmp_path / "twice.hfd", twice), "listed twice")
    missing = manifest_edit(lambda m: m["results"]["paths"].remove([1, 1]))
    refused(rewrite(path, tmp_path / "missing.hfd", missing), "no path for the first episode")
    done = session.results.done.copy()
    done[2, 1] = 0
    records = session.results.records.copy()
    records[2, 1] = 0.0
    never = rewrite(path, tmp_path / "never.hfd",
                    lambda n, d: member_swap("results/done.npy", done)(
                        n, member_swap("results/records.npy", records)(n, d)))  # fmt: skip
    refused(never, "which results/done.npy says never ran")
    done[2, 1] = 3  # records past the third episode say they ran
    refused(rewrite(path, tmp_path / "ghost.hfd", member_swap("results/done.npy", done)),
            "figures for episodes that results/done.npy says never ran")  # fmt: skip


def test_each_member_is_read_once(saved):
    path, _ = saved
    with Archive(path) as archive:
        archive.read("results/done.npy")
        with pytest.raises(SessionError, match="named twice"):
            archive.read("results/done.npy")


def test_info_counts_only_the_episodes_that_ran(saved, tmp_path, capsys):
    path, _ = saved
    session = load_session(path)
    r = session.results
    r.done[:, 1] = 3  # session 2 stopped after its third episode
    r.records[:, 1, 3:] = 0.0
    stopped = tmp_path / "stopped.hfd"
    save_session(stopped, session)
    loaded = load_session(stopped).results
    part, note = finished_part(loaded)
    assert part.experiment.sessions == 1 and "the 1 sessions that finished" in note
    code, out, _ = cli(capsys, "info", str(stopped))
    assert code == 0 and note in out
    honest = {row.label: row for row in stats.summary(part)}
    diluted = {row.label: row for row in stats.summary(loaded)}
    # The summary has a column per algorithm; its early mean row holds each one's mean.
    line = next(x for x in out.splitlines() if "ep. 1-" in x and ": mean" in x and "│" in x)
    for label, row in honest.items():
        assert f"{row.early_steps:,.0f}" in line
        if f"{diluted[label].early_steps:,.0f}" != f"{row.early_steps:,.0f}":
            assert f"{diluted[label].early_steps:,.0f}" not in line


def test_hostile_files_cost_one_line_and_little(saved, tmp_path, lab):
    """Deep nesting, huge numbers, a manifest that names one member thousands of times,
    a tiny file declaring a million cells: each one line and exit 2 within its alarm
    and the memory limit (run in one subprocess)."""
    path, _ = saved
    room = ROOM.strip().splitlines()

    def toml(name, text):
        p = tmp_path / name
        p.write_text(text)
        return ["lab", "--map", str(p)]

    def session(name, change):
        return ["info", str(rewrite(path, tmp_path / name, change))]

    def raw_manifest(text):
        return lambda n, d: text.encode() if n == "manifest.json" else d

    huge_grid = "\n".join(["width = 250.0", "height = 250.0", "cell = 0.25", *room[4:]])
    cases = [
        (toml("deep.toml", "width = " + "[" * 1000 + "]" * 1000), "nested too deep"),
        (toml("deep-tables.toml", "goal = " + "{a = " * 600 + "1" + "}" * 600),
         "nested too deep"),
        (toml("digits.toml", "\n".join(room).replace("5.0", "1" * 400, 1)),
         "'width' must be a positive number"),
        (toml("more-digits.toml", "\n".join(room).replace("5.0", "1" * 5000, 1)),
         "an integer too long to read"),
        (toml("hex.toml", "\n".join(room).replace("5.0", "0x" + "f" * 5000, 1)),
         "'width' must be a positive number of metres, not a number of thousands of digits"),
        (toml("million.toml", huge_grid), f"more than {MAX_CELLS:,} cells"),
        (session("million.hfd", manifest_edit(lambda m: m.update(map=huge_grid))),
         f"more than {MAX_CELLS:,} cells"),
        (session("deep.hfd", raw_manifest("[" * 3000 + "]" * 3000)), "nested too deep"),
        (session("deep-object.hfd", raw_manifest('{"a": ' * 3000 + "1" + "}" * 3000)),
         "nested too deep"),
        (session("listed.hfd", manifest_edit(
            lambda m: m["results"]["paths"].extend([[0, 0]] * 5000))), "listed twice"),
        (session("int.hfd", manifest_edit(lambda m: m["experiment"].update(seed=10**400))),
         "seed ="),
        (session("float.hfd", manifest_edit(lambda m: m["params"].update(alpha=10**400))),
         "parameter 'alpha' is out of range"),
    ]  # fmt: skip
    before = snapshot(tmp_path)
    for (code, err), (argv, words) in zip(hfdlab_many([a for a, _ in cases]), cases,
                                          strict=True):  # fmt: skip
        assert code == 2, (argv, err)
        assert words in one_line(err), err
    assert snapshot(tmp_path) == before


def test_a_text_member_is_not_called_pickled_data(saved, tmp_path):
    path, _ = saved
    text = rewrite(path, tmp_path / "text.hfd",
                   lambda n, d: b"just some text\n" if n == "results/done.npy" else d)
    message = refused(text, "results/done.npy is not a numpy .npy array")
    assert "pickle" not in message


def test_a_header_that_lies_about_its_shape_allocates_nothing(saved, tmp_path):
    path, _ = saved

    def lie(name, data):
        if name != "results/heuristic.npy":
            return data
        # As long as the header was (its padding gives the room): only the shape lies.
        return data.replace(b"(18560, 3), }      ", b"(18560000000, 3), }")

    refused(rewrite(path, tmp_path / "lie.hfd", lie), "results/heuristic.npy has shape")


# -- item 10 (files): escape sequences in a map or a session never reach the terminal


EVIL = "\x1b[2J\x1b]0;pwned\x07[bold red]x[/]"


def test_escape_sequences_in_a_map_and_a_session_are_printed_escaped(tmp_path, capsys, lab):
    evil_map = tmp_path / "evil.toml"
    evil_map.write_text(ROOM.replace('name = "test room"', f"name = {json.dumps(EVIL)}"))
    code, out, err = cli(capsys, "lab", "--map", str(evil_map))
    assert code == 0, err
    assert not CONTROL.search(out) and "\\x1b[2J\\x1b]0;pwned\\x07[bold red]x[/]" in out

    room = make_lab(ROOM.replace('name = "test room"', f"name = {json.dumps(EVIL)}"))
    exp = Experiment(("q",), episodes=2, sessions=1, demos=0, seed=1,
                     params=Params(max_steps=2000))  # fmt: skip
    results = run_experiment(room, exp, [])
    session = Session.from_results(room, results)
    session.app_version = "\x1b[31m6.6.6\x9b2J"
    target = tmp_path / "evil.hfd"
    save_session(target, session)
    for command in ("info", "rerun"):
        code, out, err = cli(capsys, command, str(target))
        assert code == 0, err
        assert not CONTROL.search(out), out
        assert "\\x1b[2J" in out and "\\x1b[31m6.6.6\\x9b2J" in out
    member = "\x1b]0;pwned\x07[/].npy"
    bad = rewrite(target, tmp_path / "evil-member.hfd", add={member: b""}, duplicate=(member,))
    code, _, err = cli(capsys, "info", str(bad))
    assert code == 2 and not CONTROL.search(err)
    assert "two members named \\x1b]0;pwned\\x07[/].npy" in one_line(err)


# -- small things --------------------------------------------------------------------


def test_a_map_with_a_byte_order_mark_is_read_as_without(tmp_path):
    plain, bom = tmp_path / "plain.toml", tmp_path / "bom.toml"
    plain.write_text(ROOM)
    bom.write_bytes(b"\xef\xbb\xbf" + ROOM.encode())
    assert load_map(bom) == parse_map(ROOM, str(bom))
    assert load_map(plain).width == load_map(bom).width


def test_a_zip_of_too_many_members_is_refused_before_zipfile_reads_them(tmp_path):
    many = tmp_path / "many.hfd"
    with zipfile.ZipFile(many, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("manifest.json", b"{}")
    data = bytearray(many.read_bytes())
    end = data.rfind(b"PK\x05\x06")
    data[end + 8:end + 12] = (0xFFFE).to_bytes(2, "little") * 2  # 65,534 members, it says
    many.write_bytes(bytes(data))
    refused(many, "65,534 members")
