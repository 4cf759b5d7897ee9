"""A class in the browser (``hfdlab serve --class DIR``): the lab server of ``hfdlab
serve`` with two doors and a training pool.

- ``/c/CODE/``: the students' door. A browser without a key of this class gets a form
  that asks a display name once; the key it then keeps (a cookie, only its digest
  stored) says whose tab it is. Each student's tab is the lab, with a key that hands in
  the demonstrations and a screen of the student's own results.
- ``/t/TOKEN/``: the teacher's door: the class table, live.
- Anything else, a wrong code or token included, is 403 and starts no app.

The training pool is `workers` processes (saves/class_training.py) that take the
store's queue in submission order; they end with the server, and jobs they left
running go back to the queue, on shutdown and on the next start.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlsplit

import aiohttp_jinja2
import jinja2
from aiohttp import web

from hfdlab.saves.class_store import ClassStore, ClassStoreError, NameRefused

from .web import SYSTEM_MEMORY, TAB_MEMORY, TEMPLATES, LabServer, Tab, TabRate, log

COOKIE = "hfdlab_{}"  # the student's key, one cookie per class
COOKIE_AGE = 30 * 24 * 3600  # seconds: a class's term
WATCH_POOL = 1.0  # seconds between looks at the workers
WORKER_GRACE = 5.0  # seconds a worker has to end on SIGTERM before SIGKILL
MAX_RESTARTS = 20  # workers started again after dying, before the server stops trying


class _Ended:
    """A place in the pool whose worker is not started again."""

    pid = -1
    returncode = None

    def poll(self) -> int:
        return 0

    def wait(self, timeout=None) -> int:
        return 0

    def send_signal(self, signum) -> None:
        pass

    def kill(self) -> None:
        pass


def tab_argv(tab: Tab, folder: Path, who: str) -> list[str]:
    """The command of a class tab, as words: `who` is "--student=ID" or "--teacher"."""
    return [sys.executable, "-m", "hfdlab.tui.class_tab", f"--server-pid={tab.server_pid}",
            f"--class-dir={folder}", f"--save-dir={tab.save_dir}", who]  # fmt: skip


CLASS_TABS = 100  # the most tabs a class server opens at once, whatever its memory


def class_max_tabs(memory: int | None = None) -> int:
    """The cap on a class's live tabs: what the memory holds ((memory − 1 GiB) / 256
    MiB), at most CLASS_TABS. Unlike a lab server's cap it is not bound to the cores: a
    class's tabs mostly wait for their students' keys."""
    if memory is None:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    return max(1, min(CLASS_TABS, (memory - SYSTEM_MEMORY) // TAB_MEMORY))


class ClassServer(LabServer):
    """The class's server on a listening socket; `code` and `token` are the secrets of
    this start (the store holds their digests)."""

    def __init__(self, tab: Tab, sock, *, loopback: bool, title: str, console, folder: Path,
                 code: str, token: str, workers: int, max_tabs: int | None = None):  # fmt: skip
        # A class comes from one address as often as not (a school's network): the cap
        # on live tabs bounds the machine, and one client may open as many as the cap.
        max_tabs = max_tabs or class_max_tabs()
        super().__init__(tab, sock, loopback=loopback, title=title, console=console,
                         max_tabs=max_tabs, rate=TabRate(burst=max_tabs, period=1.0))
        self.tab = tab
        self.folder = folder
        self.store = ClassStore(folder, create=False)
        self.code, self.token = code, token
        self.cookie = COOKIE.format(self.store.get("class_id"))
        self.workers = workers
        self.pool: list[subprocess.Popen] = []
        self.restarts = 0
        self._watch: asyncio.Task | None = None

    async def _make_app(self) -> web.Application:
        app = web.Application(client_max_size=64 * 1024)
        aiohttp_jinja2.setup(app, loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True)
        app.add_routes([
            web.get("/c/{code}/", self.student_page),
            web.post("/c/{code}/join", self.student_join),
            web.get("/c/{code}/ws", self.student_socket),
            web.get("/t/{token}/", self.teacher_page),
            web.get("/t/{token}/ws", self.teacher_socket),
            web.static("/static", self.statics_path, name="static"),
            web.route("*", "/{anything:.*}", self.refuse),
        ])  # fmt: skip
        app.on_startup.append(self.on_startup)
        app.on_shutdown.append(self.on_shutdown)
        return app

    # -- the doors ---------------------------------------------------------------------

    async def refuse(self, request: web.Request) -> web.Response:
        self._check_host(request)
        raise web.HTTPForbidden(text="this is a class: open the URL the teacher gave you\n")

    def _student_door(self, request: web.Request) -> None:
        self._check_host(request)
        if not self.store.is_code(request.match_info["code"]):
            raise web.HTTPForbidden(text="not this class's code\n")

    def _teacher_door(self, request: web.Request) -> None:
        self._check_host(request)
        if not self.store.is_teacher(request.match_info["token"]):
            raise web.HTTPForbidden(text="not this class's teacher token\n")

    def _student(self, request: web.Request):
        key = request.cookies.get(self.cookie)
        return None if not key else self.store.student_by_key(key)

    def _page(self, request: web.Request, websocket_path: str) -> web.Response:
        try:
            font_size = min(max(int(request.query.get("fontsize", "16")), 6), 64)
        except ValueError:
            font_size = 16
        context = {"title": self.title, "font_size": font_size, "static": "/static/",
                   "websocket": f"ws://{request.host}{websocket_path}"}  # fmt: skip
        response = aiohttp_jinja2.render_template("index.html", request, context)
        response.headers["Cache-Control"] = "no-store"
        return response

    def _join_form(self, request: web.Request, error: str = "", status: int = 200):
        context = {"title": self.title, "static": "/static/", "error": error,
                   "action": f"/c/{request.match_info['code']}/join",
                   "closed": self.store.flag("closed")}  # fmt: skip
        response = aiohttp_jinja2.render_template("join.html", request, context, status=status)
        response.headers["Cache-Control"] = "no-store"
        return response

    async def student_page(self, request: web.Request) -> web.Response:
        """The lab for a student this browser has joined as; else the name form."""
        self._student_door(request)
        if self._student(request) is None:
            return self._join_form(request)
        return self._page(request, f"/c/{request.match_info['code']}/ws")

    async def student_join(self, request: web.Request) -> web.Response:
        """A name from the form: the student joins, and the browser keeps their key."""
        self._student_door(request)
        origin = urlsplit(request.headers.get("Origin", "")).netloc.lower()
        if origin != request.host.lower():
            raise web.HTTPForbidden(text="only the class's own page may join it\n")
        form = await request.post()
        try:
            _, key = self.store.join(str(form.get("name", "")))
        except NameRefused as exc:
            return self._join_form(request, str(exc), status=400)
        except ClassStoreError as exc:
            log.warning("%s", exc)
            return self._join_form(request, "the class cannot take anyone just now: tell "
                                   "the teacher (the server's disk may be full)", status=503)
        self._say(f"a student joined ({len(self.store.students())} in the class)")
        response = web.HTTPSeeOther(f"/c/{request.match_info['code']}/")
        response.set_cookie(self.cookie, key, max_age=COOKIE_AGE, httponly=True,
                            samesite="Strict", path="/")  # fmt: skip
        raise response

    async def student_socket(self, request: web.Request) -> web.WebSocketResponse:
        """A student's tab: whose it is comes from their key alone, never from the URL."""
        self._student_door(request)
        student = self._student(request)
        if student is None:
            raise web.HTTPForbidden(text="join the class first (open its URL)\n")
        request["tab_argv"] = tab_argv(self.tab, self.folder, f"--student={student.id}")
        return await self.handle_websocket(request)

    async def teacher_page(self, request: web.Request) -> web.Response:
        self._teacher_door(request)
        return self._page(request, f"/t/{request.match_info['token']}/ws")

    async def teacher_socket(self, request: web.Request) -> web.WebSocketResponse:
        self._teacher_door(request)
        request["tab_argv"] = tab_argv(self.tab, self.folder, "--teacher")
        return await self.handle_websocket(request)

    def tab_argv(self, request: web.Request) -> list[str]:
        return request["tab_argv"]

    # -- the training pool --------------------------------------------------------------

    def _start_worker(self) -> subprocess.Popen:
        log = open(self.folder / "workers.log", "ab")  # noqa: SIM115 (the worker keeps it)
        try:
            return subprocess.Popen(
                [sys.executable, "-m", "hfdlab.saves.class_training",
                 f"--class-dir={self.folder}", f"--server-pid={os.getpid()}"],
                stdin=subprocess.DEVNULL, stdout=log, stderr=log,
            )  # fmt: skip
        finally:
            log.close()

    async def _watch_pool(self) -> None:
        """A worker that died (not the server's doing) is started again."""
        while True:
            await asyncio.sleep(WATCH_POOL)
            for n, worker in enumerate(self.pool):
                if worker.poll() is None:
                    continue
                with contextlib.suppress(Exception):
                    self.store.fail_worker(worker.pid, f"its training process ended (exit "
                                           f"{worker.returncode}): see workers.log")  # fmt: skip
                if self.restarts < MAX_RESTARTS:
                    self.restarts += 1
                    self._say(f"a training worker ended ({worker.returncode}); starting another")
                    self.pool[n] = self._start_worker()
                else:
                    self._say("training workers keep ending: no more are started (see "
                              "workers.log)")  # fmt: skip
                    self.pool[n] = _Ended()

    async def on_startup(self, app: web.Application) -> None:
        await super().on_startup(app)  # the pool of tabs
        self.store.requeue_orphans()
        self.pool = [self._start_worker() for _ in range(self.workers)]
        self._watch = asyncio.get_running_loop().create_task(self._watch_pool())

    async def on_shutdown(self, app: web.Application) -> None:
        if self._watch is not None:
            self._watch.cancel()
        for worker in self.pool:
            if worker.poll() is None:
                worker.send_signal(signal.SIGTERM)
        await super().on_shutdown(app)
        for worker in self.pool:
            try:
                await asyncio.to_thread(worker.wait, WORKER_GRACE)
            except subprocess.TimeoutExpired:
                worker.kill()
                await asyncio.to_thread(worker.wait)
        # The pool is gone: what it left running waits in the queue for the next start.
        with contextlib.suppress(Exception):
            self.store.requeue_orphans()
