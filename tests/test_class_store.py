"""The class store (saves/class_store.py) and its training queue (saves/class_training.py):
what a class keeps, and that nothing a student handed in is lost or counted twice."""

from __future__ import annotations

import multiprocessing
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from hfdlab.core.demo_sets import teacher_set
from hfdlab.saves import class_store, class_training
from hfdlab.saves.class_store import (
    ClassStore,
    ClassStoreError,
    NameRefused,
    SubmissionRefused,
    clean_name,
)
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import load_map

BOUND = 60.0


@pytest.fixture(scope="module")
def lab():
    return Lab.from_map(load_map())


def _demos(lab, n=2, index=0):
    return teacher_set(lab, 0, n, index)


def _class(folder, lab=None, protocol=(2, 3)):
    store = ClassStore(folder)
    store.put(map=load_map().to_toml(), seed="0", sessions=str(protocol[0]),
              episodes=str(protocol[1]))  # fmt: skip
    return store


def test_a_new_store_is_wal_at_the_latest_schema_and_a_newer_one_is_refused(tmp_path):
    with ClassStore(tmp_path) as store:
        assert store.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert store.db.execute("PRAGMA user_version").fetchone()[0] == class_store.VERSION
        assert store.integrity() == "ok"
    # Opened again: migrated already, nothing changes.
    with ClassStore(tmp_path) as store:
        assert store.db.execute("PRAGMA user_version").fetchone()[0] == class_store.VERSION
    db = sqlite3.connect(tmp_path / class_store.FILE)
    db.execute("PRAGMA user_version = 99")
    db.close()
    with pytest.raises(ClassStoreError, match="newer hfdlab"):
        ClassStore(tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / class_store.FILE).write_bytes(b"not a database at all" * 100)
    with pytest.raises(ClassStoreError, match="not a class store"):
        ClassStore(other)
    with pytest.raises(ClassStoreError, match="no class here"):
        ClassStore(tmp_path / "nowhere", create=False)


def test_names_are_cleaned_bounded_and_unique(tmp_path):
    assert clean_name("  Ana\x1b[31m  Maria\u202e\n ") == "Ana[31m Maria"
    assert len(clean_name("x" * 500)) == class_store.NAME_MAX
    with pytest.raises(NameRefused):
        clean_name("\x00\x07 \t")
    with ClassStore(tmp_path) as store:
        ana, key = store.join("Ana")
        with pytest.raises(NameRefused, match="already"):
            store.join(" ana ")
        assert store.student_by_key(key) == ana
        assert store.student_by_key("guess") is None


def test_codes_tokens_and_keys_are_stored_only_as_digests(tmp_path):
    with ClassStore(tmp_path) as store:
        code, token = store.issue_secrets()
        _, key = store.join("Ana")
        assert store.is_code(code) and store.is_teacher(token)
        assert not store.is_code(token) and not store.is_teacher(code)
        new_code, _ = store.issue_secrets()
        assert not store.is_code(code) and store.is_code(new_code)
        store.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    raw = b"".join(p.read_bytes() for p in tmp_path.iterdir())
    for secret in (code, new_code, token, key):
        assert secret.encode() not in raw


def test_resubmitting_replaces_the_set_and_keeps_the_history(tmp_path, lab):
    with _class(tmp_path) as store:
        ana, _ = store.join("Ana")
        first = store.submit(ana.id, _demos(lab, 1))
        second = store.submit(ana.id, _demos(lab, 3))
        assert [h[0] for h in store.history(ana.id)] == [first, second]
        (row,) = store.table()
        assert (row.submission, row.demos, row.status) == (second, 3, "queued")
        # Only the latest set is trained: the replaced one stays queued in the history.
        job, submission, _ = store.claim()
        assert submission == second
        assert store.claim() is None
        assert len(store.demonstrations(first)) == 1
        with pytest.raises(SubmissionRefused):
            store.submit(ana.id, [])
        store.set_flag("closed", True)
        with pytest.raises(SubmissionRefused, match="closed"):
            store.submit(ana.id, _demos(lab, 1))


def _submit_at(folder, name, when, lab_demos):
    store = ClassStore(folder)
    student, _ = store.join(name)
    while time.time() < when:
        time.sleep(0.001)
    store.submit(student.id, lab_demos)
    store.close()


def test_two_students_submitting_in_the_same_second_both_count(tmp_path, lab):
    _class(tmp_path).close()
    when = time.time() + 1.0
    context = multiprocessing.get_context("spawn")
    workers = [context.Process(target=_submit_at, args=(tmp_path, n, when, _demos(lab, 2, i)))
               for i, n in enumerate(("Ana", "Bo"))]  # fmt: skip
    for w in workers:
        w.start()
    for w in workers:
        w.join(BOUND)
        assert w.exitcode == 0
    with ClassStore(tmp_path) as store:
        assert sorted(r.name for r in store.table()) == ["Ana", "Bo"]
        assert all(r.status == "queued" for r in store.table())
        assert store.integrity() == "ok"


KILLED_MID_WRITE = textwrap.dedent("""
    import os, sys, time
    from hfdlab.saves.class_store import ClassStore
    store = ClassStore(sys.argv[1])
    with store.transaction() as db:
        db.execute("INSERT INTO submissions (student, submitted, demos, actions, "
                   "demonstrations) VALUES (1, 0, 1, 1, '[]')")
        print("inside", flush=True)
        time.sleep(60)
""")


def test_a_process_killed_mid_write_leaves_the_store_as_it_was(tmp_path, lab):
    with _class(tmp_path) as store:
        ana, _ = store.join("Ana")
        store.submit(ana.id, _demos(lab, 1))
    child = subprocess.Popen([sys.executable, "-c", KILLED_MID_WRITE, str(tmp_path)],
                             stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert child.stdout.readline().strip() == "inside"
    os.kill(child.pid, signal.SIGKILL)
    child.wait(BOUND)
    with ClassStore(tmp_path) as store:
        assert store.integrity() == "ok"
        assert len(store.history(ana.id)) == 1
        store.submit(ana.id, _demos(lab, 2))  # and it takes writes again
        assert len(store.history(ana.id)) == 2


def test_a_set_is_trained_once_and_a_requeued_job_writes_nothing_stale(tmp_path, lab):
    with _class(tmp_path) as store:
        ana, _ = store.join("Ana")
        store.submit(ana.id, _demos(lab, 2))
        job, submission, claim = store.claim()
        # The server died with the job running: its restart queues it again.
        assert store.requeue_orphans() == 1
        job2, _, claim2 = store.claim()
        assert job2 == job and claim2 != claim
        assert class_training.train(store, job, submission, claim2)
        # The old worker, had it lived on, writes nothing.
        assert not store.finish(job, claim, 0.5, {"stale": True})
        (row,) = store.table()
        assert row.status == "done" and "stale" not in row.summary
        assert 0 < row.coverage <= 1
        early = row.summary["early"]
        assert set(early) == {"q", "haql", "hfdaql"}
        assert len(row.summary["sessions"]) == 2
        assert early["hfdaql"][0] == pytest.approx(np.mean(row.summary["sessions"]))
        assert store.counts()["done"] == 1 and store.requeue_orphans() == 0
        # A worker that died fails the job it ran (this process claimed it), alone.
        bo, _ = store.join("Bo")
        store.submit(bo.id, _demos(lab, 1))
        store.claim()
        assert store.fail_worker(os.getpid() + 1, "not this one") == 0
        assert store.fail_worker(os.getpid(), "its training process ended") == 1
        assert [r.status for r in store.table()] == ["done", "failed"]


def test_the_same_set_trains_to_the_same_numbers(tmp_path, lab):
    summaries = []
    for n in range(2):
        with _class(tmp_path / str(n)) as store:
            student, _ = store.join("Ana")
            store.submit(student.id, _demos(lab, 2))
            class_training.train(store, *store.claim())
            summaries.append(store.table()[0].summary)
    assert summaries[0] == summaries[1]


def test_the_protocol_is_read_as_sessions_by_episodes():
    assert class_training.parse_protocol("10x100") == (10, 100)
    assert class_training.parse_protocol(" 3 × 7 ") == (3, 7)
    for bad in ("10", "x100", "1x100", "10x0", "10x100x2", "-1x5"):
        with pytest.raises(ValueError):
            class_training.parse_protocol(bad)


def test_a_full_disk_refuses_the_write_and_keeps_what_was_stored(tmp_path, lab):
    with _class(tmp_path) as store:
        ana, _ = store.join("Ana")
        store.submit(ana.id, _demos(lab, 1))
        # SQLite's own "database or disk is full", as a full disk gives it.
        pages = store.db.execute("PRAGMA page_count").fetchone()[0]
        store.db.execute(f"PRAGMA max_page_count = {pages}")
        big = _demos(lab, 8, 3)
        with pytest.raises(class_store.StoreUnwritable, match="took nothing"):
            for _ in range(50):
                store.submit(ana.id, big)
        kept = len(store.history(ana.id))
        store.db.execute("PRAGMA max_page_count = 1073741823")
        assert store.integrity() == "ok"
        assert store.demonstrations(store.history(ana.id)[0][0])[0].actions.size > 0
        store.submit(ana.id, big)  # room again: it takes writes
        assert len(store.history(ana.id)) == kept + 1


# -- the scripted teacher's study, kept; a store of the first schema; the store's version ----

SCHEMA_1 = Path(__file__).parent / "data" / "class-schema1.sqlite"


def test_a_store_made_before_the_scripted_study_opens_migrated_with_its_class(tmp_path, lab):
    """tests/data/class-schema1.sqlite was made by the class store of schema 1 (hfdlab
    before the scripted study's table): three students, Bo's set trained, Chen's queued.
    It opens at the latest schema, keeps all of it, and its queue trains on."""
    shutil.copyfile(SCHEMA_1, tmp_path / class_store.FILE)
    before = sqlite3.connect(tmp_path / class_store.FILE)
    assert before.execute("PRAGMA user_version").fetchone()[0] == 1
    before.close()
    with ClassStore(tmp_path, create=False) as store:
        assert store.db.execute("PRAGMA user_version").fetchone()[0] == class_store.VERSION
        assert store.integrity() == "ok"
        rows = store.table()
        assert [(r.name, r.demos, r.status) for r in rows] == [
            ("Ana", 0, "no set"), ("Bo", 2, "done"), ("Chen", 3, "queued")]
        assert rows[1].summary["early"]["hfdaql"][0] > 0
        key = class_training.scripted_key(store)
        assert key == (2, 4, 0) and store.scripted(key) is None
        class_training.train(store, *store.claim())
        assert [r.status for r in store.table()] == ["no set", "done", "done"]
        assert class_training.ensure_scripted(store, threads=1)
    with ClassStore(tmp_path, create=False) as store:  # and opened again, as it was left
        assert store.scripted(key).status == "done"


def test_the_scripted_study_is_computed_once_and_kept_across_restarts(tmp_path, lab):
    with _class(tmp_path, protocol=(2, 3)) as store:
        key = class_training.scripted_key(store)
        store.want_scripted(key)
        claim = store.claim_scripted(key)
        assert claim is not None and store.claim_scripted(key) is None  # one worker only
        # The server died while a worker computed it: the restart queues it again, and
        # the old worker, had it lived on, writes nothing.
        store.requeue_orphans()
        assert store.scripted(key).status == "queued"
        assert class_training.ensure_scripted(store, threads=1)
        assert not store.finish_scripted(key, claim, {"stale": True})
        kept = store.scripted(key)
        assert kept.study["sets"] == 200 and kept.study["sessions"] == 2
        assert kept.study["episodes"] == 3 and len(kept.study["rows"]) == 200 * 2
        assert all(np.isfinite(kept.study[m]).all() for m in ("quality", "quantity"))
        finished = store.db.execute("SELECT finished FROM scripted_studies").fetchone()
        store.requeue_orphans()  # a restart: nothing to do again
        store.want_scripted(key)
        assert store.claim_scripted(key) is None
        assert store.db.execute("SELECT finished FROM scripted_studies").fetchone() == finished
    # The same protocol and seed in another class: the same study, bit for bit.
    with _class(tmp_path / "again", protocol=(2, 3)) as other:
        class_training.ensure_scripted(other, threads=2)
        assert other.scripted(key).study == kept.study


def test_the_store_version_changes_with_every_write_and_only_then(tmp_path, lab):
    with _class(tmp_path) as store, ClassStore(tmp_path) as other:
        seen = store.version()
        store.table(), store.counts(), store.claim()  # reads, and a claim of nothing
        other.table(), other.claim(), other.claim_scripted((2, 3, 0))
        assert store.version() == seen
        other.join("Ana")  # another connection's write
        assert store.version() != seen
        seen = store.version()
        store.set_flag("revealed", True)  # this connection's own
        assert store.version() != seen
