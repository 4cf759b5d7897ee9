"""`hfdlab class report` and `hfdlab class export`, and the class flags of `hfdlab serve`:
what they write, and one line with exit status 2 for what a user gets wrong."""

from __future__ import annotations

import csv
import json

import pytest

from hfdlab.core.demo_sets import teacher_set
from hfdlab.saves import class_training
from hfdlab.saves.class_store import FILE, ClassStore
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import load_map
from hfdlab.tui.cli import main

NAMES = ("Ana", "B|o [b]x[/b]", "Chen")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A class of three whose sets (1, 2 and 3 teacher demonstrations) are trained."""
    folder = tmp_path_factory.mktemp("class")
    lab = Lab.from_map(load_map())
    with ClassStore(folder) as store:
        store.put(class_id="test", map=load_map().to_toml(), seed="0", sessions="2",
                  episodes="4")  # fmt: skip
        for n, name in enumerate(NAMES, 1):
            student, _ = store.join(name)
            store.submit(student.id, teacher_set(lab, 0, n, 0))
        while (taken := store.claim()) is not None:
            class_training.train(store, *taken)
    return folder


def test_the_report_prints_and_writes_the_class_table(trained, tmp_path, capsys):
    assert main(["class", "report", str(trained), "--csv", str(tmp_path / "c.csv"),
                 "--markdown", str(tmp_path / "c.md")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "Chen" in out and "study" in out
    with open(tmp_path / "c.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [r["student"] for r in rows] == list(NAMES)
    assert [r["demos"] for r in rows] == ["1", "2", "3"]
    assert all(r["status"] == "done" and r["coverage"].endswith("%") for r in rows)
    ranks = sorted(int(r["rank"]) for r in rows)
    assert ranks[0] == 1 and set(ranks) <= {1, 2, 3}
    markdown = (tmp_path / "c.md").read_text(encoding="utf-8")
    assert "B\\|o [b]x[/b]" in markdown  # a name's bar does not split the row
    table = [line for line in markdown.splitlines() if line.startswith("|")]
    assert len(table) == 2 + len(NAMES) + 2 + 2 and table[2].startswith("| Ana |")
    # The study: the class's (too few sets yet, and it says so) beside the scripted
    # teacher's, each saying what it is over, in the text, the CSV and the Markdown.
    assert "needs ≥ 4 trained sets; 3 trained" in " ".join(out.split())
    assert "200 scripted sets" in " ".join(out.split()) and "nan" not in out.lower()
    assert "| the class | 3 students' sets | " in markdown
    scripted_md = next(line for line in table if line.startswith("| the scripted teacher |"))
    assert "200 scripted sets (1–10 demonstrations, 20 of each), 2 sessions each" in scripted_md
    with open(tmp_path / "c.study.csv", newline="", encoding="utf-8") as f:
        study = list(csv.DictReader(f))
    assert [(r["figure"], r["measure"]) for r in study] == [
        (who, m) for who in ("the class", "the scripted teacher")
        for m in ("quality", "quantity", "difference")]  # fmt: skip
    klass, scripted = study[:3], study[3:]
    assert all(r["estimate"] == "" and "needs ≥ 4" in r["note"] for r in klass)
    assert all(r["sets"] == "200" and float(r["low"]) <= float(r["estimate"]) <= float(r["high"])
               for r in scripted)  # fmt: skip
    # Kept in the store: the next report does not compute it again.
    with ClassStore(trained, create=False) as store:
        assert store.scripted(class_training.scripted_key(store)).status == "done"


def test_a_small_class_says_why_it_has_no_interval_never_nan(tmp_path, capsys):
    """Five sets: estimates of the class's partial correlations, no interval, and why."""
    lab = Lab.from_map(load_map())
    with ClassStore(tmp_path / "small") as store:
        store.put(class_id="s", map=load_map().to_toml(), seed="0", sessions="2", episodes="4")
        for n, (count, index) in enumerate(((2, 0), (3, 0), (4, 0), (3, 5), (2, 4))):
            student, _ = store.join(f"student {n}")
            store.submit(student.id, teacher_set(lab, 0, count, index))
        while (taken := store.claim()) is not None:
            class_training.train(store, *taken)
    assert main(["class", "report", str(tmp_path / "small"), "--csv",
                 str(tmp_path / "s.csv")]) == 0  # fmt: skip
    out = " ".join(capsys.readouterr().out.split())
    assert "nan" not in out.lower()
    with open(tmp_path / "s.study.csv", newline="", encoding="utf-8") as f:
        klass = [r for r in csv.DictReader(f) if r["figure"] == "the class"]
    assert all(r["estimate"] and r["sets"] == "5" for r in klass)
    assert all(r["low"] == r["high"] == "" for r in klass)
    assert "no interval yet:" in klass[0]["note"] and "of these 5 sets" in klass[0]["note"]
    assert "no interval yet:" in out


def test_the_export_writes_every_set_with_the_students_number_not_name(trained, tmp_path):
    import h5py

    assert main(["class", "export", str(trained), "--minari", "class/test-v0",
                 "--path", str(tmp_path)]) == 0  # fmt: skip
    data = next(tmp_path.rglob("*.hdf5"))
    with h5py.File(data) as f:
        episodes = [f[k] for k in sorted(f, key=lambda k: int(k.split("_")[-1]))]
        students = [int(e.attrs["student"]) for e in episodes]
        text = json.dumps({k: str(v) for e in episodes for k, v in e.attrs.items()})
    assert students == [1, 2, 2, 3, 3, 3]  # one episode per demonstration
    raw = b"".join(p.read_bytes() for p in tmp_path.rglob("*") if p.is_file())
    for name in NAMES:
        assert name not in text and name.encode() not in raw


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


def test_what_a_user_gets_wrong_is_one_line_and_status_2(trained, tmp_path, capsys):
    assert main(["class", "report", str(tmp_path)]) == 2
    assert "no class here" in _error(capsys)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / FILE).write_bytes(b"\x00garbage" * 512)
    assert main(["class", "report", str(broken)]) == 2
    assert "not a class store" in _error(capsys)
    assert (broken / FILE).read_bytes() == b"\x00garbage" * 512  # left as it was
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert main(["serve", "--class", str(a_file), "--port", "0"]) == 2
    assert "not a folder" in _error(capsys)
    assert main(["serve", "--class", str(tmp_path / "new"), "--class-protocol", "1x5",
                 "--port", "0"]) == 2  # fmt: skip
    assert "--class-protocol" in _error(capsys)
    assert main(["serve", "--class", str(trained), "--class-protocol", "10x100",
                 "--port", "0"]) == 2  # fmt: skip
    assert "fixed when it was made" in _error(capsys)
    assert main(["class", "export", str(trained), "--minari", "no version"]) == 2
    assert "--minari" in _error(capsys)
    empty = tmp_path / "empty"
    with ClassStore(empty) as store:
        store.put(class_id="e", map=load_map().to_toml(), seed="0", sessions="2", episodes="4")
    assert main(["class", "export", str(empty), "--minari", "class/e-v0",
                 "--path", str(tmp_path / "m")]) == 2  # fmt: skip
    assert "no student has handed in" in _error(capsys)
