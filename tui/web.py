"""The lab in a browser (``hfdlab serve``): a textual-serve server that gives each browser
tab its own app process, started from a command line in which every word is quoted.

textual-serve runs the tab's command through the shell with Textual's web driver and
relays the terminal over a websocket. This server keeps its page, static files and
process handling, and adds what a classroom needs: a page that loads nothing from the
internet, a websocket that only the page it served may open (no other web site, no
DNS-rebound name, can start a lab and type into it), and a shutdown that ends every
tab's process before the server exits.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import os
import shlex
import signal
import socket
import sys
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import aiohttp_jinja2
from aiohttp import WSCloseCode, web
from aiohttp.web_runner import GracefulExit
from rich.console import Console
from rich.text import Text
from textual_serve.app_service import AppService
from textual_serve.server import Server

log = logging.getLogger("hfdlab.serve")

TEMPLATES = Path(__file__).parent / "page"
QUIT_GRACE = 5.0  # seconds a tab's app has to quit before it is terminated
KILL_GRACE = 2.0  # seconds after SIGTERM before SIGKILL
MAX_SIZE = 1000  # terminal columns or rows a page may ask for


@dataclass(frozen=True)
class Tab:
    """What every browser tab runs: the app on a map (in lesson mode, if `lesson`) or a
    saved session, saving into
    `save_dir` only. Paths are absolute: the tab's process works in `save_dir`."""

    save_dir: Path
    map_path: Path | None = None
    session_path: Path | None = None
    seed: int = 0
    lesson: bool = False  # lesson mode: on `lesson_path`, else the built-in lesson
    lesson_path: Path | None = None
    server_pid: int = field(default_factory=os.getpid)  # the tab's app ends with it

    def argv(self) -> list[str]:
        """The tab's command as words; values are glued to their flags, and the session
        follows ``--``, so that no path is ever read as a flag."""
        words = [sys.executable, "-m", "hfdlab.tui.tab", f"--server-pid={self.server_pid}",
                 f"--save-dir={self.save_dir}", f"--seed={self.seed}"]  # fmt: skip
        if self.map_path is not None:
            words.append(f"--map={self.map_path}")
        if self.lesson:
            words.append("--lesson" if self.lesson_path is None else
                         f"--lesson={self.lesson_path}")  # fmt: skip
        if self.session_path is not None:
            words += ["--", str(self.session_path)]
        return words

    def command(self) -> str:
        """The shell command textual-serve runs: every word quoted, and ``exec`` so that
        the shell becomes the app and signals reach it."""
        return "exec " + shlex.join(self.argv())


def is_loopback(host: str) -> bool:
    """True when every address `host` names is a loopback one (127.0.0.0/8, ::1)."""
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except socket.gaierror:
        return False
    addresses = {info[4][0].split("%")[0] for info in infos}
    return bool(addresses) and all(ipaddress.ip_address(a).is_loopback for a in addresses)


def url_host(host: str) -> str:
    """`host` as it stands in a URL (an IPv6 literal in brackets)."""
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


def _loopback_name(name: str) -> bool:
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name.strip("[]")).is_loopback
    except ValueError:
        return False


class LabServer(Server):
    """Serves the lab on a socket that is already listening (so that a port in use is
    found before anything starts). With `loopback`, only requests to a loopback name are
    answered."""

    def __init__(self, tab: Tab, sock: socket.socket, *, loopback: bool, title: str,
                 console: Console | None = None):  # fmt: skip
        host, port = sock.getsockname()[:2]
        super().__init__(tab.command(), host=url_host(host), port=port, title=title,
                         templates_path=TEMPLATES)  # fmt: skip
        self.sock = sock
        self.loopback = loopback
        self.console = console or Console()
        self.tabs: dict[AppService, web.WebSocketResponse] = {}
        self.ended: list[int | None] = []  # exit status of each tab's app, in order

    # -- requests --------------------------------------------------------------------

    def _check_host(self, request: web.Request) -> None:
        """On loopback, a request must name a loopback host: a web page whose own name
        was re-bound to 127.0.0.1 gets nothing."""
        name = (request.url.host or "").lower()
        if self.loopback and not _loopback_name(name):
            raise web.HTTPMisdirectedRequest(text="this lab answers on 127.0.0.1 only\n")

    async def handle_index(self, request: web.Request) -> web.Response:
        self._check_host(request)
        try:
            font_size = min(max(int(request.query.get("fontsize", "16")), 6), 64)
        except ValueError:
            font_size = 16
        context = {
            "title": self.title,
            "font_size": font_size,
            "static": "/static/",
            "websocket": f"ws://{request.host}/ws",
        }
        response = aiohttp_jinja2.render_template("index.html", request, context)
        response.headers["Cache-Control"] = "no-store"
        return response

    async def handle_download(self, request: web.Request) -> web.StreamResponse:
        self._check_host(request)
        return await super().handle_download(request)

    async def handle_websocket(self, request: web.Request) -> web.WebSocketResponse:
        """One tab: its own app process, for as long as its websocket is open."""
        self._check_host(request)
        origin = request.headers.get("Origin", "")
        if urlsplit(origin).netloc.lower() != request.host.lower():
            raise web.HTTPForbidden(text="only the lab's own page may open a tab\n")
        width = _size(request.query.get("width"), 80)
        height = _size(request.query.get("height"), 24)
        websocket = web.WebSocketResponse(heartbeat=15)
        await websocket.prepare(request)
        service = AppService(self.tab_command(request), write_bytes=websocket.send_bytes,
                             write_str=websocket.send_str, close=websocket.close,
                             download_manager=self.download_manager)  # fmt: skip
        self.tabs[service] = websocket
        self._say(f"tab opened ({len(self.tabs)} open)")
        try:
            await service.start(width, height)
            await self._process_messages(websocket, service)
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        except Exception as exc:  # a message the page would never send: this tab ends
            log.warning("tab ended on a bad message from its page: %s", exc)
        finally:
            # Shielded: the tab's process ends even when this handler is cancelled.
            await asyncio.shield(self._end_tab(service))
        return websocket

    def tab_command(self, request: web.Request) -> str:
        """The shell command of the tab that `request` opens (a subclass may choose
        one per request: the class server's students and teacher)."""
        return self.command

    async def _end_tab(self, service: AppService) -> None:
        """Ask the tab's app to quit; terminate, then kill it, if it does not."""
        with contextlib.suppress(Exception):
            await asyncio.wait_for(asyncio.shield(service.stop()), QUIT_GRACE)
        if service._process is not None:
            self.ended.append(await _reap(service._process))
        websocket = self.tabs.pop(service, None)
        if websocket is not None and not websocket.closed:
            with contextlib.suppress(Exception):
                await websocket.close()
        self._say(f"tab closed ({len(self.tabs)} open)")

    # -- starting and stopping --------------------------------------------------------

    def _say(self, line: str) -> None:
        self.console.print(Text(line, style="dim"))

    async def on_startup(self, app: web.Application) -> None:
        """The caller has said where the server listens; nothing more to print."""

    async def on_shutdown(self, app: web.Application) -> None:
        """Close every tab's websocket, which ends its app process, and wait for them."""
        for websocket in list(self.tabs.values()):
            with contextlib.suppress(Exception):
                await websocket.close(code=WSCloseCode.GOING_AWAY, message=b"server stopped")
        for _ in range(int((QUIT_GRACE + KILL_GRACE + 2) / 0.05)):
            if not self.tabs:
                break
            await asyncio.sleep(0.05)

    def serve(self, debug: bool = False) -> None:
        """Serve until SIGINT or SIGTERM, then end every tab's app and return."""
        logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
        loop = asyncio.new_event_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, self.request_exit)
        try:
            web.run_app(self._make_app(), sock=self.sock, loop=loop, handle_signals=False,
                        print=None, access_log=None,
                        shutdown_timeout=QUIT_GRACE + KILL_GRACE + 3)  # fmt: skip
        except GracefulExit:
            pass
        finally:
            if not loop.is_closed():
                loop.close()

    def request_exit(self) -> None:
        raise GracefulExit()


async def _reap(process: asyncio.subprocess.Process) -> int | None:
    """Wait for `process` to end, terminating and then killing it if it will not."""
    for send, grace in ((None, 1.0), (process.terminate, KILL_GRACE),
                        (process.kill, KILL_GRACE)):  # fmt: skip
        if send is not None and process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                send()
        with contextlib.suppress(TimeoutError):
            return await asyncio.wait_for(process.wait(), grace)
    return process.returncode


def _size(value: str | None, default: int) -> int:
    try:
        return min(max(int(value or default), 1), MAX_SIZE)
    except ValueError:
        return default
