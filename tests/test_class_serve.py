"""`hfdlab serve --class`: the doors of a class (403 without the code or token, no app
started), whose tab a student gets, and a whole class in headless Chromium: students
record, hand in, the server trains, the teacher's table fills in, `hfdlab class report`
agrees, and a restarted server shows the same class."""

from __future__ import annotations

import asyncio
import csv
import http.client
import re
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

import psutil
import pytest

from hfdlab.saves.class_store import ClassStore

from .browser import CHROMIUM, CHROMIUM_FLAGS, PageTerminal, Served

pytestmark = [pytest.mark.browser, pytest.mark.process]

STARTUP = 180.0
BOUND = 240.0  # seconds any one wait may take (six labs start at once on a loaded machine)
STUDENTS = ("Ana", "Bo", "Chen", "Dara", "[red]Eve[/red]")
PROTOCOL = "2x10"
SLOW_PROTOCOL = "20x1000"  # 7.5 s a set on a core (load 7 on two)
TEACHER = re.compile(r"^teacher: +(http://\S+/)")
SCRIPTED = re.compile(r"the\s+scripted\s+teacher,\s+over\s+200\s+scripted\s+sets")
CLASS_STUDY = re.compile(rf"the\s+class,\s+over\s+{len(STUDENTS)}\s+students'\s+sets")


class ClassServed(Served):
    """A running ``hfdlab serve --class``; its two URLs, read from what it prints."""

    URL = re.compile(r"^students: +(http://\S+/)")

    def __init__(self, folder: Path, *args: str):
        self.folder = folder
        super().__init__("--class", str(folder), "--port", "0", "--save-dir", str(folder),
                         *args, cwd=folder)  # fmt: skip
        self.students = self.url
        end = time.monotonic() + STARTUP
        while not (teacher := [m.group(1) for m in map(TEACHER.match, list(self.lines)) if m]):
            assert time.monotonic() < end, f"no teacher's URL in {STARTUP:.0f} s: {self.lines}"
            assert self.process.poll() is None, f"the server exited: {self.lines}"
            time.sleep(0.05)
        self.teacher = teacher[0]
        self.base = f"http://127.0.0.1:{self.port}"

    def tabs(self) -> list:
        return self.children("hfdlab.tui.class_tab")


def _request(port: int, path: str, method: str = "GET", headers: dict | None = None,
             body: str | None = None):  # fmt: skip
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    try:
        connection.request(method, path, body=body, headers=headers or {})
        response = connection.getresponse()
        return response.status, response.getheaders(), response.read().decode("utf-8", "replace")
    finally:
        connection.close()


def _join(server: ClassServed, name: str) -> str:
    """Join as `name` the way the form does; the cookie the browser would keep."""
    code_path = urlsplit(server.students).path
    status, headers, _ = _request(
        server.port, code_path + "join", "POST",
        {"Origin": server.base, "Content-Type": "application/x-www-form-urlencoded"},
        f"name={name}")  # fmt: skip
    assert status == 303
    return next(v for k, v in headers if k.lower() == "set-cookie").split(";")[0]


UPGRADE = {"Connection": "Upgrade", "Upgrade": "websocket", "Sec-WebSocket-Version": "13",
           "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="}  # fmt: skip


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    folder = tmp_path_factory.mktemp("class")
    server = ClassServed(folder, "--class-protocol", PROTOCOL, "--class-workers", "1")
    yield server
    server.stop()


def test_without_the_code_or_the_token_every_request_is_refused_and_no_app_starts(served):
    code = urlsplit(served.students).path.split("/")[2]
    token = urlsplit(served.teacher).path.split("/")[2]
    origin = {"Origin": served.base}
    refused = ["/", "/ws", "/c/", "/c/wrong/", "/t/wrong/", f"/t/{code}/", f"/c/{token}/",
               f"/c/{code}x/", "/index.html", "/download/x"]  # fmt: skip
    for path in refused:
        assert _request(served.port, path)[0] == 403, path
    for path in ("/ws", "/c/wrong/ws", f"/t/{code}/ws", f"/c/{token}/ws", "/t/wrong/ws"):
        assert _request(served.port, path, headers={**UPGRADE, **origin})[0] == 403, path
    # The right code, but a browser that never joined: no lab.
    assert _request(served.port, f"/c/{code}/ws", headers={**UPGRADE, **origin})[0] == 403
    # A student's key does not open the teacher's door.
    cookie = _join(served, "Probe")
    for path in (f"/t/{code}/", f"/t/{code}/ws", "/t/wrong/ws"):
        headers = {**UPGRADE, **origin, "Cookie": cookie} if path.endswith("ws") else \
            {"Cookie": cookie}  # fmt: skip
        assert _request(served.port, path, headers=headers)[0] == 403, path
    # A browser that joined is not asked its name again: its page is the lab's.
    status, _, page = _request(served.port, f"/c/{code}/", headers={"Cookie": cookie})
    assert status == 200 and f"/c/{code}/ws" in page and "Join the class" not in page
    # Joining from another site's page (a forged form) is refused.
    assert _request(served.port, f"/c/{code}/join", "POST",
                    {"Origin": "http://evil.example",
                     "Content-Type": "application/x-www-form-urlencoded"}, "name=Mallory")[0] == 403
    # The pages themselves answer.
    assert _request(served.port, f"/c/{code}/")[0] == 200
    assert "Join the class" in _request(served.port, f"/c/{code}/")[2]
    assert _request(served.port, f"/t/{token}/")[0] == 200
    assert served.tabs() == []


def test_a_students_tab_is_their_own_whatever_the_url_asks(served):
    import aiohttp

    code = urlsplit(served.students).path.split("/")[2]
    cookie = _join(served, "Owner")
    _join(served, "Other")
    with ClassStore(served.folder, create=False) as store:
        ids = {s.name: s.id for s in store.students()}

    async def open_tab(query: str) -> list[str]:
        url = f"ws://127.0.0.1:{served.port}/c/{code}/ws?width=80&height=24{query}"
        async with aiohttp.ClientSession() as session, session.ws_connect(
                url, headers={"Origin": served.base, "Cookie": cookie}) as ws:  # fmt: skip
            end = time.monotonic() + BOUND
            while not served.tabs():
                assert time.monotonic() < end, "no tab process"
                await asyncio.sleep(0.1)
            lines = [" ".join(t.cmdline()) for t in served.tabs()]
            await ws.close()
        return lines

    for query in ("", f"&student={ids['Other']}", f"&student_id={ids['Other']}"):
        (line,) = asyncio.run(open_tab(query))
        assert f"--student={ids['Owner']}" in line and f"--student={ids['Other']}" not in line
        end = time.monotonic() + BOUND
        while served.tabs():
            assert time.monotonic() < end, "the tab outlived its page"
            time.sleep(0.1)


def test_a_student_who_closes_the_page_gets_their_driving_back_in_the_next(served):
    """The tab autosaves what the student has not handed in; the page closed, the next
    tab of the same browser (their key) offers it back; handed in, it is gone."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                             args=CHROMIUM_FLAGS)  # fmt: skip
        try:
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            page.goto(served.students)
            page.fill("#name", "Closer")
            page.click("#join")
            terminal = PageTerminal(page)
            terminal.wait_for(lambda t: "lab ready" in t, BOUND, "the lab")
            with ClassStore(served.folder, create=False) as store:
                (me,) = [s.id for s in store.students() if s.name == "Closer"]
            folder = served.folder / ".autosave"
            page.keyboard.press("t")
            # The file itself: the log line that names it wraps past the two lines the
            # log shows when the folder's path is long.
            terminal.wait_for(lambda t: "5 recorded" in t, BOUND, "the teacher's 5")
            _wait_for(lambda: list(folder.rglob("autosave-*.hfd")), "the autosave")
            page.close()
            _wait_gone(served)
            (kept,) = folder.rglob("autosave-*.hfd")
            assert kept.parent.name == f"student-{me}" and "Closer" not in str(kept)
            page = context.new_page()  # the same browser: the same student's key
            page.goto(served.students)
            terminal = PageTerminal(page)
            terminal.wait_for(lambda t: "Restore it?" in t, BOUND, "the offer")
            page.keyboard.press("r")
            terminal.wait_for(lambda t: "restored the autosave" in t, BOUND, "restored")
            page.keyboard.press("u")
            terminal.wait_for(lambda t: "handed in 5 demonstrations" in t, BOUND, "handed in")
            page.close()
            _wait_gone(served)
        finally:
            browser.close()
    assert not list(folder.rglob("autosave-*.hfd")), "the handed-in driving stayed autosaved"


def _terminal_rows(text: str) -> dict[str, str]:
    """The teacher table's lines by student name (the first cell)."""
    rows = {}
    for line in text.splitlines():
        for name in STUDENTS:
            if re.search(rf"(^|[\s│┃|]){re.escape(name)}\s", line):
                rows[name] = line
    return rows


def test_a_class_in_the_browser_from_joining_to_the_report_and_a_restart(tmp_path):
    from playwright.sync_api import sync_playwright

    assert CHROMIUM.exists(), f"{CHROMIUM} is missing: `apt-get install -y chromium`"
    folder = tmp_path / "class"
    folder.mkdir()
    server = ClassServed(folder, "--class-protocol", PROTOCOL, "--class-workers", "2")
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                                 args=CHROMIUM_FLAGS)  # fmt: skip
            try:
                teacher = _teacher_page(browser, server.teacher)
                students = []
                for name in STUDENTS:  # each student in a browser of their own (cookies)
                    page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
                    page.goto(server.students)
                    page.fill("#name", name)
                    page.click("#join")
                    students.append((name, page, PageTerminal(page)))
                for name, _page, terminal in students:
                    terminal.wait_for(lambda t: "lab ready" in t, BOUND, f"{name}'s lab")
                assert len(server.tabs()) == len(STUDENTS) + 1
                for _, page, _ in students:
                    page.keyboard.press("t")  # the scripted teacher drives for them
                for name, page, terminal in students:
                    # (The status panel: the log's last line may be the autosave's.)
                    terminal.wait_for(lambda t: re.search(r"demos +5 recorded, 5 by teacher", t),
                                      BOUND, f"{name}'s teacher demonstrations")  # fmt: skip
                    page.keyboard.press("u")
                    terminal.wait_for(lambda t: "handed in 5 demonstrations" in t, BOUND,
                                      f"{name}'s hand-in")  # fmt: skip
                shown = teacher.wait_for(
                    lambda t: t.count(" done") >= len(STUDENTS)
                    and len(_terminal_rows(t)) == len(STUDENTS), BOUND, "the trained class")
                # The class's study beside the scripted teacher's, which the pool
                # computed under the class's protocol.
                teacher.wait_for(lambda t: SCRIPTED.search(t) and CLASS_STUDY.search(t),
                                 BOUND, "both studies on the teacher's screen")  # fmt: skip
                # A student sees their own results, and their rank.
                name, page, terminal = students[0]
                page.keyboard.press("y")
                mine = terminal.wait_for(lambda t: "Your rank in the class" in t, BOUND,
                                         "Ana's results")  # fmt: skip
                assert "Coverage of your heuristic" in mine and "HAQL" in mine
                assert not any(other in mine for other in STUDENTS[1:])  # names hidden
            finally:
                browser.close()
        assert server.tabs() == [] or _wait_gone(server)
        # Every student handed in what they drove: no autosave is left of it.
        assert not list((folder / ".autosave").rglob("autosave-*.hfd"))
    finally:
        assert server.stop() == 0
    teacher_rows = _terminal_rows(shown)
    with ClassStore(folder, create=False) as store:
        scripted = store.db.execute("SELECT status, finished FROM scripted_studies").fetchall()
    assert len(scripted) == 1 and scripted[0][0] == "done"
    # The teacher's table and the report agree, cell for cell (coverage, early steps).
    report = subprocess.run([sys.executable, "-m", "hfdlab.tui.cli", "class", "report",
                             str(folder), "--csv", str(tmp_path / "class.csv")],
                            capture_output=True, text=True, timeout=BOUND)  # fmt: skip
    assert report.returncode == 0, report.stderr
    with open(tmp_path / "class.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    assert sorted(r["student"] for r in table) == sorted(STUDENTS)
    for row in table:
        line = teacher_rows[row["student"]]
        assert row["status"] == "done"
        for column in ("coverage", "HfDAQL early steps", "HAQL ÷ HfDAQL"):
            assert row[column].split(" [")[0] in line, (column, row, line)
    # The class on a restarted server: the same table, to a new teacher token.
    again = ClassServed(folder, "--class-workers", "1")
    try:
        assert again.teacher != server.teacher
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                                 args=CHROMIUM_FLAGS)  # fmt: skip
            try:
                assert _request(again.port, urlsplit(server.teacher).path)[0] == 403
                teacher = _teacher_page(browser, again.teacher)
                shown_again = teacher.wait_for(
                    lambda t: len(_terminal_rows(t)) == len(STUDENTS), BOUND, "the class again")
            finally:
                browser.close()
        for row in table:
            assert row["coverage"] in _terminal_rows(shown_again)[row["student"]]
    finally:
        assert again.stop() == 0
    with ClassStore(folder, create=False) as store:
        assert store.integrity() == "ok"
        assert store.counts()["done"] == len(STUDENTS)  # nothing trained twice
        # The scripted study, kept: the restart did not compute it again.
        assert store.db.execute("SELECT status, finished FROM scripted_studies").fetchall() \
            == scripted
    with open(tmp_path / "class.study.csv", newline="", encoding="utf-8") as f:
        study = {(r["figure"], r["measure"]): r for r in csv.DictReader(f)}
    assert study[("the scripted teacher", "quality")]["sets"] == "200"
    assert study[("the class", "quality")]["sets"] == str(len(STUDENTS))


def _teacher_page(browser, url: str) -> PageTerminal:
    page = browser.new_context(viewport={"width": 1900, "height": 700}).new_page()
    terminal = PageTerminal(page)
    page.goto(url + "?fontsize=10")
    terminal.wait_for(lambda t: "students ·" in t, BOUND, "the teacher's table")
    return terminal


def _wait_for(moment, what: str) -> None:
    end = time.monotonic() + BOUND
    while not moment():
        assert time.monotonic() < end, f"{what}: not within {BOUND:.0f} s"
        time.sleep(0.1)


def _wait_gone(server: ClassServed) -> bool:
    end = time.monotonic() + BOUND
    while server.tabs():
        assert time.monotonic() < end, "tabs outlived their pages"
        time.sleep(0.1)
    return True


def test_a_server_killed_mid_training_resumes_the_queue_and_trains_nothing_twice(tmp_path):
    from hfdlab.core.demo_sets import teacher_set
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import load_map

    folder = tmp_path / "class"
    folder.mkdir()
    # Long enough per set that the kill lands mid-training: seconds, with the kernels
    # already loaded (the pool's scripted study loads them before the first set).
    server = ClassServed(folder, "--class-protocol", SLOW_PROTOCOL, "--class-workers", "1")
    lab = Lab.from_map(load_map())
    with ClassStore(folder, create=False) as store:
        for n, name in enumerate(("Ana", "Bo")):
            student, _ = store.join(name)
            store.submit(student.id, teacher_set(lab, 0, 2, n))
        end = time.monotonic() + BOUND
        while store.counts()["running"] == 0:
            assert time.monotonic() < end, "no set began training"
            time.sleep(0.1)
        workers = server.children("hfdlab.saves.class_training")
        assert len(workers) == 1
        server.process.kill()  # SIGKILL: the server closes nothing
        server.process.wait(BOUND)
        gone, alive = psutil.wait_procs(workers, timeout=BOUND)
        assert not alive, "a training worker outlived its server"
        assert store.counts()["done"] == 0 and store.counts()["running"] == 1
    again = ClassServed(folder, "--class-workers", "1")
    try:
        assert any("interrupted sets queued again" in line for line in again.lines)
        with ClassStore(folder, create=False) as store:
            end = time.monotonic() + 3 * BOUND
            while store.counts()["done"] < 2:
                assert time.monotonic() < end, f"the queue did not finish: {store.counts()}"
                assert store.counts()["failed"] == 0, store.table()
                time.sleep(0.5)
            assert store.counts() == {"queued": 0, "running": 0, "done": 2, "failed": 0}
            assert store.db.execute("SELECT COUNT(*) FROM results").fetchone()[0] == 2
            assert store.integrity() == "ok"
    finally:
        assert again.stop() == 0


def test_a_worker_that_dies_fails_its_set_alone_and_another_takes_the_queue(tmp_path):
    from hfdlab.core.demo_sets import teacher_set
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import load_map

    folder = tmp_path / "class"
    folder.mkdir()
    server = ClassServed(folder, "--class-protocol", SLOW_PROTOCOL, "--class-workers", "1")
    lab = Lab.from_map(load_map())
    try:
        with ClassStore(folder, create=False) as store:
            for n, name in enumerate(("Ana", "Bo")):
                student, _ = store.join(name)
                store.submit(student.id, teacher_set(lab, 0, 2, n))
            end = time.monotonic() + BOUND
            while store.counts()["running"] == 0:
                assert time.monotonic() < end, "no set began training"
                time.sleep(0.1)
            (worker,) = server.children("hfdlab.saves.class_training")
            worker.kill()  # as the kernel's OOM killer would
            while store.counts()["done"] + store.counts()["failed"] < 2:
                assert time.monotonic() < end + BOUND, f"the queue stalled: {store.counts()}"
                time.sleep(0.2)
            ana, bo = store.table()
            assert ana.status == "failed" and "training process ended" in ana.error
            assert bo.status == "done"
            assert store.integrity() == "ok"
        assert any("starting another" in line for line in server.lines)
    finally:
        assert server.stop() == 0
