"""A class's store (``hfdlab serve --class DIR``): its students, their submitted
demonstration sets, the queue of training jobs and their results, in one SQLite file
(the standard library's ``sqlite3``, WAL mode, no server to start).

Every change is one transaction (``BEGIN IMMEDIATE``), so that two students submitting
in the same second, or a process killed mid-write, leave the file as it was before or
after the change, never between. The schema is versioned (``PRAGMA user_version``) and
migrated forward on open; a file from a newer hfdlab is refused, not touched.

The class code (in the students' URL), the teacher's token and each student's own key
are random (``secrets``) and only their SHA-256 digests are stored: whoever reads the
file cannot open the class with them. A server therefore issues a new code and token
each time it starts; a student's own key (kept by the browser) stays valid.

Demonstrations are stored as JSON numbers, never as pickles: reading the store runs
no code from it, and every set read back is checked against the lab.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import sqlite3
import time
import unicodedata
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

import numpy as np

from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.limits import MAX_DEMONSTRATION_ACTIONS, MAX_DEMONSTRATIONS

FILE = "class.sqlite"
NAME_MAX = 32  # characters of a display name
# The pooled set's row: a name no student can take (names lose their control
# characters when cleaned); the table shows POOLED_LABEL instead.
POOLED_NAME = "\x7fpooled"
POOLED_LABEL = "(the whole class, pooled)"
BUSY_MS = 30_000  # how long a writer waits for another's transaction


class JobStatus(StrEnum):
    """A class-table row's status (Row.status): its job's, as the jobs table stores it
    (the values are the stored strings), or NO_SET for a student with no set."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    NO_SET = "no set"


STATUSES = tuple(s.value for s in JobStatus if s is not JobStatus.NO_SET)  # a job's

# Each entry takes the schema from version n to n + 1, in one transaction.
MIGRATIONS = [
    """
    CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
    CREATE TABLE students (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE COLLATE NOCASE,
        key_hash TEXT NOT NULL UNIQUE,
        joined REAL NOT NULL
    );
    CREATE TABLE submissions (
        id INTEGER PRIMARY KEY,
        student INTEGER NOT NULL REFERENCES students(id),
        submitted REAL NOT NULL,
        demos INTEGER NOT NULL,
        actions INTEGER NOT NULL,
        demonstrations TEXT NOT NULL
    );
    CREATE INDEX submissions_by_student ON submissions(student, id);
    CREATE TABLE jobs (
        id INTEGER PRIMARY KEY,
        submission INTEGER NOT NULL UNIQUE REFERENCES submissions(id),
        status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed')),
        claim TEXT,
        worker INTEGER,
        progress REAL NOT NULL DEFAULT 0,
        started REAL,
        finished REAL,
        error TEXT
    );
    CREATE INDEX jobs_by_status ON jobs(status, id);
    CREATE TABLE results (
        job INTEGER PRIMARY KEY REFERENCES jobs(id),
        coverage REAL NOT NULL,
        summary TEXT NOT NULL
    );
    """,
    # The scripted teacher's demonstration study under the class's protocol (what
    # `hfdlab study` measures, beside the class's own): computed once by the pool.
    """
    CREATE TABLE scripted_studies (
        sessions INTEGER NOT NULL,
        episodes INTEGER NOT NULL,
        seed INTEGER NOT NULL,
        status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed')),
        claim TEXT,
        worker INTEGER,
        started REAL,
        finished REAL,
        error TEXT,
        study TEXT,
        PRIMARY KEY (sessions, episodes, seed)
    );
    """,
]
VERSION = len(MIGRATIONS)


class ClassStoreError(ValueError):
    """The store cannot be used: one line that says why."""


class StoreUnwritable(ClassStoreError):
    """A write that SQLite refused (a full disk, a read-only file): nothing of it was
    stored, and what was stored before is as it was."""


class NameRefused(ValueError):
    """A display name that is empty or already taken."""


class SubmissionRefused(ValueError):
    """A set of demonstrations that the class does not take (closed, empty, too big)."""


def digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def new_secret() -> str:
    return secrets.token_urlsafe(16)


def clean_name(raw: str) -> str:
    """A display name as the class shows it: control and format characters removed,
    runs of white space made one space, at most NAME_MAX characters; NameRefused
    when nothing is left."""
    if not isinstance(raw, str):
        raise NameRefused("a name is text")
    kept = "".join(" " if ch.isspace() else ch for ch in raw
                   if unicodedata.category(ch)[0] != "C" or ch.isspace())  # fmt: skip
    name = " ".join(kept.split())[:NAME_MAX].strip()
    if not name:
        raise NameRefused("type a name (letters or digits)")
    return name


def demonstrations_json(demos: Sequence[Demonstration]) -> str:
    return json.dumps([{"states": d.states.tolist(), "actions": d.actions.tolist(),
                        "poses": d.poses.tolist(), "source": d.source}
                       for d in demos])  # fmt: skip


def demonstrations_from_json(text: str) -> list[Demonstration]:
    """The demonstrations of a stored set; ValueError when the text is not one."""
    raw = json.loads(text)
    if not isinstance(raw, list) or len(raw) > MAX_DEMONSTRATIONS:
        raise ValueError("not a list of demonstrations")
    out = []
    for item in raw:
        if not isinstance(item, dict) or not isinstance(item.get("source"), str):
            raise ValueError("a demonstration is not a table with a source")
        states = np.asarray(item["states"], dtype=np.int64)
        actions = np.asarray(item["actions"], dtype=np.int64)
        poses = np.asarray(item["poses"], dtype=np.float64).reshape(-1, 3)
        out.append(Demonstration(states, actions, poses, item["source"][:40]))
    return out


@dataclass(frozen=True)
class Student:
    id: int
    name: str


@dataclass(frozen=True)
class Scripted:
    """The scripted teacher's study of a protocol, as far as it has come."""

    status: str  # "queued", "running", "done" or "failed"
    error: str | None
    study: dict | None  # see hfdlab.saves.class_training.scripted_summary


@dataclass(frozen=True)
class Row:
    """One student's line of the class table: their latest set and its training."""

    student: int
    name: str
    submission: int | None
    submitted: float | None
    demos: int
    actions: int
    job: int | None
    status: str  # a JobStatus value: "no set", or a job's status
    progress: float
    coverage: float | None
    summary: dict | None  # see hfdlab.saves.class_training.summary
    error: str | None
    pooled: bool = False  # the whole class's pooled set, not a student's


class ClassStore:
    """The class in DIR/class.sqlite; created (and migrated) on open."""

    def __init__(self, folder: str | Path, *, create: bool = True):
        self.folder = Path(folder)
        self.path = self.folder / FILE
        if not create and not self.path.is_file():
            raise ClassStoreError(f"{self.folder}: no class here (no {FILE})")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, timeout=BUSY_MS / 1000,
                                      isolation_level=None, check_same_thread=False)  # fmt: skip
            self.db.execute(f"PRAGMA busy_timeout = {BUSY_MS}")
            mode = self.db.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            self.db.execute("PRAGMA synchronous = FULL")
            self.db.execute("PRAGMA foreign_keys = ON")
            self._migrate()
        except (sqlite3.DatabaseError, OSError) as exc:
            with contextlib.suppress(Exception):
                self.db.close()
            raise ClassStoreError(f"{self.path}: not a class store ({exc})") from None
        if mode.lower() != "wal":
            raise ClassStoreError(f"{self.path}: the store cannot use WAL mode here")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> ClassStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One write: all of it or none, whatever stops the process."""
        try:
            self.db.execute("BEGIN IMMEDIATE")
            try:
                yield self.db
                self.db.execute("COMMIT")
            except BaseException:
                if self.db.in_transaction:  # SQLite may have rolled back already
                    self.db.execute("ROLLBACK")
                raise
        except sqlite3.OperationalError as exc:
            raise StoreUnwritable(f"{self.path}: the class store took nothing ({exc})") from None

    def _migrate(self) -> None:
        with self.transaction() as db:
            version = db.execute("PRAGMA user_version").fetchone()[0]
            if version > VERSION:
                raise ClassStoreError(f"{self.path}: made by a newer hfdlab (schema "
                                      f"{version}; this one knows {VERSION})")  # fmt: skip
            for step in MIGRATIONS[version:]:
                for statement in step.split(";"):
                    if statement.strip():
                        db.execute(statement)
            db.execute(f"PRAGMA user_version = {VERSION}")

    def version(self) -> tuple[int, int]:
        """A value that changes whenever the store may have: a commit of another
        connection, in any process (SQLite's ``PRAGMA data_version``), or a row this
        one changed (which data_version leaves out). Reading it costs no table read, so
        an idle class costs nothing to watch."""
        return self.db.execute("PRAGMA data_version").fetchone()[0], self.db.total_changes

    def integrity(self) -> str:
        """SQLite's own check of the file: "ok" when sound."""
        return self.db.execute("PRAGMA integrity_check").fetchone()[0]

    # -- the class's settings ----------------------------------------------------------

    def get(self, key: str, default: str | None = None) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else row[0]

    def put(self, **values: str) -> None:
        with self.transaction() as db:
            db.executemany("INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) "
                           "DO UPDATE SET value = excluded.value",
                           [(k, str(v)) for k, v in values.items()])  # fmt: skip

    def settings(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT key, value FROM meta").fetchall())

    def flag(self, key: str) -> bool:
        return self.get(key, "0") == "1"

    def set_flag(self, key: str, on: bool) -> None:
        self.put(**{key: "1" if on else "0"})

    def issue_secrets(self) -> tuple[str, str]:
        """A new class code and teacher token (the old ones stop working); only their
        digests are stored."""
        code, token = new_secret(), new_secret()
        self.put(code_hash=digest(code), teacher_hash=digest(token))
        return code, token

    def is_code(self, code: str) -> bool:
        return secrets.compare_digest(digest(code), self.get("code_hash", ""))

    def is_teacher(self, token: str) -> bool:
        return secrets.compare_digest(digest(token), self.get("teacher_hash", ""))

    # -- students ----------------------------------------------------------------------

    def join(self, raw_name: str) -> tuple[Student, str]:
        """A new student under a cleaned, unique name, and the key their browser keeps."""
        name = clean_name(raw_name)
        key = new_secret()
        try:
            with self.transaction() as db:
                cursor = db.execute("INSERT INTO students (name, key_hash, joined) "
                                    "VALUES (?, ?, ?)", (name, digest(key), time.time()))
        except sqlite3.IntegrityError:
            raise NameRefused(f"someone in the class is already called {name!r}") from None
        return Student(cursor.lastrowid, name), key

    def student_by_key(self, key: str) -> Student | None:
        row = self.db.execute("SELECT id, name FROM students WHERE key_hash = ?",
                              (digest(key),)).fetchone()  # fmt: skip
        return None if row is None else Student(*row)

    def student(self, student_id: int) -> Student | None:
        row = self.db.execute("SELECT id, name FROM students WHERE id = ?",
                              (student_id,)).fetchone()  # fmt: skip
        return None if row is None else Student(*row)

    def students(self) -> list[Student]:
        """The class's students (not the pooled set's row)."""
        pooled = self.pooled_id()
        return [Student(*r) for r in self.db.execute("SELECT id, name FROM students ORDER BY id")
                if r[0] != pooled]  # fmt: skip

    # -- submissions and the queue -----------------------------------------------------

    def submit(self, student_id: int, demos: Sequence[Demonstration], *,
               teacher: bool = False) -> int:  # fmt: skip
        """Store `demos` as the student's set (their earlier sets stay in the history)
        and queue its training; the submission's id. The `teacher` hands in even when
        submissions are closed."""
        demos = [d for d in demos if len(d) > 0]
        if not demos:
            raise SubmissionRefused("no demonstration to hand in: record one (or t)")
        actions = sum(len(d) for d in demos)
        if len(demos) > MAX_DEMONSTRATIONS or actions > MAX_DEMONSTRATION_ACTIONS:
            raise SubmissionRefused(f"more than {MAX_DEMONSTRATIONS} demonstrations or "
                                    f"{MAX_DEMONSTRATION_ACTIONS:,} actions")  # fmt: skip
        text = demonstrations_json(demos)
        with self.transaction() as db:
            if self.flag("closed") and not teacher:
                raise SubmissionRefused("the teacher has closed submissions")
            cursor = db.execute("INSERT INTO submissions (student, submitted, demos, actions, "
                                "demonstrations) VALUES (?, ?, ?, ?, ?)",
                                (student_id, time.time(), len(demos), actions, text))  # fmt: skip
            submission = cursor.lastrowid
            db.execute("INSERT INTO jobs (submission, status) VALUES (?, 'queued')",
                       (submission,))  # fmt: skip
        return submission

    def history(self, student_id: int) -> list[tuple[int, float, int, int]]:
        """(submission, time, demonstrations, actions) of each set, oldest first."""
        return self.db.execute("SELECT id, submitted, demos, actions FROM submissions "
                               "WHERE student = ? ORDER BY id", (student_id,)).fetchall()

    def demonstrations(self, submission: int) -> list[Demonstration]:
        row = self.db.execute("SELECT demonstrations FROM submissions WHERE id = ?",
                              (submission,)).fetchone()  # fmt: skip
        if row is None:
            raise KeyError(submission)
        return demonstrations_from_json(row[0])

    def requeue_orphans(self) -> int:
        """Jobs left 'running' by a server that died go back to the queue (their
        results were never written); how many. A scripted study left running, or
        failed, is tried again too."""
        with self.transaction() as db:
            db.execute("UPDATE scripted_studies SET status = 'queued', claim = NULL, "
                       "started = NULL, error = NULL WHERE status IN ('running', 'failed')")
            return db.execute("UPDATE jobs SET status = 'queued', claim = NULL, progress = 0, "
                              "started = NULL WHERE status = 'running'").rowcount

    def fail_worker(self, worker: int, why: str) -> int:
        """The jobs that worker process `worker` was running when it died fail with `why`
        (not queued again: a set that kills its worker would kill the next one too)."""
        with self.transaction() as db:
            db.execute("UPDATE scripted_studies SET status = 'failed', finished = ?, error = ? "
                       "WHERE status = 'running' AND worker = ?", (time.time(), why, worker))
            return db.execute("UPDATE jobs SET status = 'failed', finished = ?, error = ? "
                              "WHERE status = 'running' AND worker = ?",
                              (time.time(), why, worker)).rowcount  # fmt: skip

    def claim(self) -> tuple[int, int, str] | None:
        """The oldest queued job, now running under a new claim: (job, submission,
        claim), or None when the queue is empty. Only the latest set of each student is
        trained: a queued job of a replaced set is skipped (it stays in the history)."""
        claim = new_secret()
        worker = os.getpid()
        with self.transaction() as db:
            row = db.execute(
                "SELECT j.id, j.submission FROM jobs j JOIN submissions s ON s.id = j.submission "
                "WHERE j.status = 'queued' AND s.id = (SELECT MAX(id) FROM submissions "
                "WHERE student = s.student) ORDER BY j.id LIMIT 1").fetchone()
            if row is None:
                return None
            db.execute("UPDATE jobs SET status = 'running', claim = ?, worker = ?, started = ?, "
                       "progress = 0 WHERE id = ?", (claim, worker, time.time(), row[0]))
        return row[0], row[1], claim

    def progress(self, job: int, claim: str, share: float) -> None:
        with self.transaction() as db:
            db.execute("UPDATE jobs SET progress = ? WHERE id = ? AND claim = ? AND "
                       "status = 'running'", (float(share), job, claim))

    def finish(self, job: int, claim: str, coverage: float, summary: dict) -> bool:
        """Write a job's results, once: False (nothing written) when the claim is no
        longer the job's (it was requeued, or another worker finished it)."""
        with self.transaction() as db:
            updated = db.execute("UPDATE jobs SET status = 'done', progress = 1, finished = ? "
                                 "WHERE id = ? AND claim = ? AND status = 'running'",
                                 (time.time(), job, claim)).rowcount  # fmt: skip
            if updated:
                db.execute("INSERT INTO results (job, coverage, summary) VALUES (?, ?, ?)",
                           (job, float(coverage), json.dumps(summary)))
        return bool(updated)

    def fail(self, job: int, claim: str, error: str) -> None:
        with self.transaction() as db:
            db.execute("UPDATE jobs SET status = 'failed', finished = ?, error = ? "
                       "WHERE id = ? AND claim = ? AND status = 'running'",
                       (time.time(), error[:500], job, claim))  # fmt: skip

    def counts(self) -> dict[str, int]:
        """Jobs by status (of every set, the replaced ones too)."""
        out = dict.fromkeys(STATUSES, 0)
        out.update(self.db.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status"))
        return out

    def queue_position(self, job: int) -> int:
        """How many queued jobs come before `job` (0: it is next)."""
        return self.db.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued' AND id < ?",
                               (job,)).fetchone()[0]  # fmt: skip

    # -- the scripted teacher's study, once per protocol --------------------------------

    def scripted(self, key: tuple[int, int, int]) -> Scripted | None:
        """The scripted teacher's study of `key` (sessions, episodes, seed); None when
        no one has asked for it yet."""
        row = self.db.execute("SELECT status, error, study FROM scripted_studies WHERE "
                              "sessions = ? AND episodes = ? AND seed = ?", key).fetchone()
        if row is None:
            return None
        return Scripted(row[0], row[1], None if row[2] is None else json.loads(row[2]))

    def want_scripted(self, key: tuple[int, int, int]) -> None:
        """Queue the scripted teacher's study of `key` unless it is queued or known."""
        with self.transaction() as db:
            db.execute("INSERT INTO scripted_studies (sessions, episodes, seed, status) "
                       "VALUES (?, ?, ?, 'queued') ON CONFLICT DO NOTHING", key)

    def claim_scripted(self, key: tuple[int, int, int]) -> str | None:
        """The claim under which this worker now computes the queued study of `key`;
        None when it is not queued (done, failed, another worker's, or not asked for)."""
        found = self.db.execute("SELECT status FROM scripted_studies WHERE sessions = ? AND "
                                "episodes = ? AND seed = ?", key).fetchone()  # fmt: skip
        if found is None or found[0] != "queued":  # no write: an idle pool writes nothing
            return None
        claim = new_secret()
        with self.transaction() as db:
            taken = db.execute("UPDATE scripted_studies SET status = 'running', claim = ?, "
                               "worker = ?, started = ? WHERE sessions = ? AND episodes = ? "
                               "AND seed = ? AND status = 'queued'",
                               (claim, os.getpid(), time.time(), *key)).rowcount  # fmt: skip
        return claim if taken else None

    def finish_scripted(self, key: tuple[int, int, int], claim: str, study: dict) -> bool:
        """Write the study of `key`, once (False: the claim is no longer the study's)."""
        with self.transaction() as db:
            return bool(db.execute("UPDATE scripted_studies SET status = 'done', study = ?, "
                                   "finished = ? WHERE sessions = ? AND episodes = ? AND "
                                   "seed = ? AND claim = ? AND status = 'running'",
                                   (json.dumps(study), time.time(), *key, claim)).rowcount)

    def fail_scripted(self, key: tuple[int, int, int], claim: str, error: str) -> None:
        with self.transaction() as db:
            db.execute("UPDATE scripted_studies SET status = 'failed', finished = ?, "
                       "error = ? WHERE sessions = ? AND episodes = ? AND seed = ? AND "
                       "claim = ? AND status = 'running'",
                       (time.time(), error[:500], *key, claim))  # fmt: skip

    # -- the whole class's demonstrations, pooled --------------------------------------

    def pooled_id(self) -> int | None:
        """The row that stands for the whole class's pooled set (not a student)."""
        value = self.get("pooled_student")
        return None if value is None else int(value)

    def submit_pooled(self) -> tuple[int, int]:
        """Every student's latest set as one set, queued under the class's own row:
        (students pooled, demonstrations). SubmissionRefused when there is nothing to
        pool or too much for one set."""
        pooled, students = self.pooled_id(), 0
        demos: list[Demonstration] = []
        for row in self.table():
            if row.student != pooled and row.submission is not None:
                demos += self.demonstrations(row.submission)
                students += 1
        if students < 2:
            raise SubmissionRefused("pooling needs the sets of two students at least")
        if pooled is None:
            with self.transaction() as db:
                # A key no browser holds, and a name no student can take (a control
                # character, which names lose when they are cleaned).
                cursor = db.execute("INSERT INTO students (name, key_hash, joined) VALUES "
                                    "(?, ?, ?)", (POOLED_NAME, digest(new_secret()), time.time()))
                pooled = cursor.lastrowid
                db.execute("INSERT INTO meta (key, value) VALUES ('pooled_student', ?)",
                           (str(pooled),))  # fmt: skip
        self.submit(pooled, demos, teacher=True)
        return students, len(demos)

    # -- the class table ---------------------------------------------------------------

    def table(self) -> list[Row]:
        """One row per student, in the order they joined: their latest set."""
        rows = self.db.execute(
            "SELECT st.id, st.name, s.id, s.submitted, s.demos, s.actions, j.id, j.status, "
            "j.progress, r.coverage, r.summary, j.error FROM students st "
            "LEFT JOIN submissions s ON s.id = (SELECT MAX(id) FROM submissions "
            "WHERE student = st.id) LEFT JOIN jobs j ON j.submission = s.id "
            "LEFT JOIN results r ON r.job = j.id ORDER BY st.id").fetchall()
        out, pooled = [], self.pooled_id()
        for (sid, name, sub, when, demos, actions, job, status, progress, coverage, summary,
             error) in rows:  # fmt: skip
            out.append(Row(sid, POOLED_LABEL if sid == pooled else name, sub, when, demos or 0,
                           actions or 0, job, status or "no set", progress or 0.0, coverage,
                           None if summary is None else json.loads(summary), error,
                           sid == pooled))  # fmt: skip
        return out
