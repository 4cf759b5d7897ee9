"""The lab in a browser (``hfdlab serve``): a textual-serve server that gives each browser
tab its own app process, started from a command line in which every word is quoted.

textual-serve runs the tab's command through the shell with Textual's web driver and
relays the terminal over a websocket. This server keeps its page, static files and
process handling, and adds what a classroom needs: a page that loads nothing from the
internet, a websocket that only the page it served may open (no other web site, no
DNS-rebound name, can start a lab and type into it), and a shutdown that ends every
tab's process before the server exits.

A page can send anything, so nothing it sends is trusted: the server starts at most
`max_tabs` tab processes (more is refused, and the page says that the lab is full), a
client opens new tabs at a bounded rate, every message is checked (a terminal size is
clamped to 1..1,000) before it reaches the tab's app, and the console gets one line per
request or tab that went wrong, never a traceback.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import logging
import os
import re
import shlex
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import aiohttp_jinja2
from aiohttp import WSCloseCode, WSMsgType, web
from aiohttp.web_runner import GracefulExit
from rich.console import Console
from rich.text import Text
from textual_serve.app_service import AppService
from textual_serve.server import Server

from .forkserver import TabPool
from .safe_text import printable

log = logging.getLogger("hfdlab.serve")

TEMPLATES = Path(__file__).parent / "page"
QUIT_GRACE = 5.0  # seconds a tab's app has to quit before it is terminated
KILL_GRACE = 2.0  # seconds after SIGTERM before SIGKILL
MAX_SIZE = 1000  # terminal columns or rows a page may ask for
# The default cap on live tabs: a tab's app takes about 230 MiB and, while it starts or
# trains, a core; beyond a few per core none of them draws a frame.
TAB_MEMORY = 256 * 2**20
SYSTEM_MEMORY = 2**30  # left to the system and to the server itself
TABS_PER_CORE = 4
# New tabs from one client (address): this many at once, then one per TAB_PERIOD seconds.
TAB_BURST = 4
TAB_PERIOD = 5.0
TRY_AGAIN_LATER = 1013  # the websocket close code the page shows as a refusal
# Set to 0, tabs start as fresh processes (benchmarks/class.py measures the two ways).
POOL_SWITCH = "HFDLAB_TAB_POOL"


def default_max_tabs(memory: int | None = None, cores: int | None = None) -> int:
    """The cap on live tabs for a machine of `memory` bytes and `cores` cores (this
    machine's, by default): min(4 × cores, (memory − 1 GiB) / 256 MiB), at least 1."""
    if memory is None:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    if cores is None:
        cores = len(os.sched_getaffinity(0))
    return max(1, min(TABS_PER_CORE * cores, (memory - SYSTEM_MEMORY) // TAB_MEMORY))


@dataclass
class TabRate:
    """A token bucket per client: `burst` new tabs at once, then one every `period`
    seconds. Clients whose bucket is full again are forgotten, so memory stays bounded."""

    burst: int = TAB_BURST
    period: float = TAB_PERIOD
    clients: dict[str, tuple[float, float]] = field(default_factory=dict)  # tokens, when

    def wait(self, client: str, now: float | None = None) -> float:
        """0 if `client` may open a tab now (and it is counted), else the seconds it
        has to wait."""
        now = time.monotonic() if now is None else now
        tokens, when = self.clients.get(client, (float(self.burst), now))
        tokens = min(float(self.burst), tokens + (now - when) / self.period)
        if tokens < 1:
            self.clients[client] = (tokens, now)
            return (1 - tokens) * self.period
        self.clients[client] = (tokens - 1, now)
        if len(self.clients) > 1024:
            full = now - self.burst * self.period
            self.clients = {c: v for c, v in self.clients.items() if v[1] > full}
        return 0.0


def terminal_size(data: object) -> tuple[int, int] | None:
    """(width, height) of a page's ``["resize", {"width": W, "height": H}]``, each
    clamped to 1..MAX_SIZE; None if `data` is not a dict of two whole numbers."""
    if not isinstance(data, dict):
        return None
    width, height = data.get("width"), data.get("height")
    if not all(type(v) is int for v in (width, height)):  # a bool, float or str is not
        return None
    return min(max(width, 1), MAX_SIZE), min(max(height, 1), MAX_SIZE)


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
    except (socket.gaierror, UnicodeError):  # UnicodeError: a name IDNA refuses
        return False
    addresses = {info[4][0].split("%")[0] for info in infos}
    return bool(addresses) and all(ipaddress.ip_address(a).is_loopback for a in addresses)


def url_host(host: str) -> str:
    """`host` as it stands in a URL (an IPv6 literal in brackets)."""
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


# A Host header: a name (letters, digits, dots, hyphens) or an IPv6 literal in brackets,
# and perhaps a port. Read here, not through aiohttp's request.url (yarl), which raises
# on what any client may send: a port of 99999, bytes that are not UTF-8.
_HOST = re.compile(r"(?P<name>[A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\])(?::(?P<port>[0-9]{1,5}))?")


def _loopback_name(name: str) -> bool:
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name.strip("[]")).is_loopback
    except ValueError:
        return False


def web_environment() -> dict[str, str]:
    """The environment textual-serve gives every tab's app (at its default size)."""
    return AppService("", write_bytes=None, write_str=None, close=None,
                      download_manager=None)._build_environment()  # fmt: skip


class TabService(AppService):
    """textual-serve's AppService, but the tab's app is forked from `pool` when it can
    be (`argv`: its command as words; else `command` starts a fresh process), and its
    standard error never reaches the server's console (textual-serve copies all of it
    there: a crash's traceback, with its locals, which a page could provoke as often as
    it likes). Its last 4 KiB are kept, and their last line is what the server says of
    a tab that failed."""

    TAIL = 4096

    def __init__(self, *args, argv: list[str] | None = None, pool: TabPool | None = None,
                 **kwargs):  # fmt: skip
        super().__init__(*args, **kwargs)
        self.argv, self.pool = argv, pool
        self.errors = bytearray()
        self._errors_task: asyncio.Task | None = None

    async def _open_app_process(self, width: int = 80, height: int = 24):
        process = None
        if self.pool is not None and self.argv is not None:
            environment = self._build_environment(width=width, height=height)
            process = await self.pool.spawn(self.argv, environment)
        if process is None:
            process = await super()._open_app_process(width, height)
        else:
            self._process, self._stdin = process, process.stdin
        self._errors_task = asyncio.create_task(self._keep_errors(process.stderr))
        # What AppService.run reads and copies to the console: a stream already ended.
        ended = asyncio.StreamReader()
        ended.feed_eof()
        process.stderr = ended
        return process

    async def run(self) -> None:
        """As textual-serve's; then the page's websocket is closed, so that an app that
        ended without a word (killed, or dead before its driver ran) ends its tab too."""
        await super().run()
        with contextlib.suppress(Exception):
            await self.remote_close()

    async def _keep_errors(self, stream: asyncio.StreamReader) -> None:
        while chunk := await stream.read(65536):
            self.errors += chunk
            del self.errors[: -self.TAIL]

    async def last_error(self) -> str:
        """The last line the tab's app wrote on its standard error ('' if none), shown
        safe to print and at most 200 characters long; call it once the app has ended."""
        if self._errors_task is not None:
            with contextlib.suppress(TimeoutError):  # a grandchild may hold the pipe
                await asyncio.wait_for(self._errors_task, 1.0)
        text = self.errors.decode("utf-8", "replace")
        lines = [line.strip(" \t│╰╯─") for line in text.splitlines()]  # Rich's frames
        return printable(next((line for line in reversed(lines) if line), ""))[:200]


class OneLine(logging.Formatter):
    """A log record as one line: an exception is its type and message, never its
    traceback (a client's bad request must not fill the lecturer's console)."""

    def format(self, record: logging.LogRecord) -> str:
        line = f"{record.name}: {record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            line += f" ({type(exc).__name__}: {exc})"
        return printable(line)[:300]


class LabServer(Server):
    """Serves the lab on a socket that is already listening (so that a port in use is
    found before anything starts). With `loopback`, only requests to a loopback name are
    answered. At most `max_tabs` tabs run at once (default_max_tabs() if None), and
    `rate` bounds how fast one client opens them. Tabs are forked from a warm pool
    (tui/forkserver.py) that the server starts at launch, unless HFDLAB_TAB_POOL=0.

    Hooks for a subclass: `_check_host` (the host a request names, or an HTTP error),
    `_refusal` (why a new tab may not open now), `tab_argv` (the command of the tab a
    request opens), `_process_messages` (every message a page sends, checked),
    `_end_tab` (a tab's app ended and reaped)."""

    def __init__(self, tab: Tab, sock: socket.socket, *, loopback: bool, title: str,
                 console: Console | None = None, max_tabs: int | None = None,
                 rate: TabRate | None = None):  # fmt: skip
        host, port = sock.getsockname()[:2]
        super().__init__(tab.command(), host=url_host(host), port=port, title=title,
                         templates_path=TEMPLATES)  # fmt: skip
        self.tab = tab
        self.sock = sock
        self.loopback = loopback
        self.console = console or Console()
        self.max_tabs = default_max_tabs() if max_tabs is None else max_tabs
        self.rate = rate or TabRate()
        self.tabs: dict[AppService, web.WebSocketResponse] = {}
        self.ended: list[int | None] = []  # exit status of each tab's app, in order
        self._said_full = False
        self.tab_pool = None if os.environ.get(POOL_SWITCH) == "0" else \
            TabPool(self._say, web_environment())  # fmt: skip

    # -- requests --------------------------------------------------------------------

    def _check_host(self, request: web.Request) -> str:
        """The host a request names (``name[:port]``). A malformed Host header is a 400;
        on loopback, a name that is not a loopback one is a 421 (a web page whose own
        name was re-bound to 127.0.0.1 gets nothing). A request without one (HTTP/1.0:
        no browser) names this server's own address."""
        given = request.headers.get("Host")
        if given is None:
            return f"{self.host}:{self.port}"
        found = _HOST.fullmatch(given)
        if found is None or int(found["port"] or 0) > 65535:
            raise web.HTTPBadRequest(text="bad Host header\n")
        if self.loopback and not _loopback_name(found["name"].lower()):
            raise web.HTTPMisdirectedRequest(text="this lab answers on 127.0.0.1 only\n")
        return given

    def _full(self) -> str | None:
        if len(self.tabs) < self.max_tabs:
            return None
        return (f"The lab is full: {len(self.tabs)} tabs are open, as many as this server "
                "takes. Close one, or try again later.")  # fmt: skip

    def _refusal(self, request: web.Request) -> str | None:
        """Why a new tab may not open now (the page shows it), or None, in which case
        the tab is counted against its client's rate. At most 123 bytes (a websocket's
        close reason)."""
        if (full := self._full()) is not None:
            if not self._said_full:
                self._say(f"the lab is full ({len(self.tabs)} tabs open): new tabs are "
                          "refused until one closes")  # fmt: skip
                self._said_full = True
            return full
        wait = self.rate.wait(request.remote or "")
        if wait > 0:
            return f"Too many new tabs from your address: try again in {int(wait) + 1} s."
        return None

    async def handle_index(self, request: web.Request) -> web.Response:
        host = self._check_host(request)
        try:
            font_size = min(max(int(request.query.get("fontsize", "16")), 6), 64)
        except ValueError:
            font_size = 16
        full = self._full()
        context = {
            "title": self.title,
            "font_size": font_size,
            "static": "/static/",
            "websocket": f"ws://{host}/ws",
            "refused": full,
        }
        response = aiohttp_jinja2.render_template("index.html", request, context,
                                                  status=200 if full is None else 503)  # fmt: skip
        response.headers["Cache-Control"] = "no-store"
        if full is not None:
            response.headers["Retry-After"] = "30"
        return response

    async def handle_download(self, request: web.Request) -> web.StreamResponse:
        self._check_host(request)
        return await super().handle_download(request)

    async def handle_websocket(self, request: web.Request) -> web.WebSocketResponse:
        """One tab: its own app process, for as long as its websocket is open. A tab
        refused (full, or too many from its client) is a websocket closed at once with
        code 1013 and the reason, which the page shows."""
        host = self._check_host(request)
        origin = request.headers.get("Origin", "")
        if urlsplit(origin).netloc.lower() != host.lower():
            raise web.HTTPForbidden(text="only the lab's own page may open a tab\n")
        width = _size(request.query.get("width"), 80)
        height = _size(request.query.get("height"), 24)
        websocket = web.WebSocketResponse(heartbeat=15)
        refusal = self._refusal(request)
        if refusal is not None:
            await websocket.prepare(request)
            await websocket.close(code=TRY_AGAIN_LATER, message=refusal.encode())
            return websocket
        argv = self.tab_argv(request)
        service = TabService("exec " + shlex.join(argv), argv=argv, pool=self.tab_pool,
                             write_bytes=websocket.send_bytes,
                             write_str=websocket.send_str, close=websocket.close,
                             download_manager=self.download_manager)  # fmt: skip
        self.tabs[service] = websocket  # counted at once: the cap holds across awaits
        try:
            await websocket.prepare(request)
        except Exception:  # the client left before its tab opened
            del self.tabs[service]
            return websocket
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

    def tab_argv(self, request: web.Request) -> list[str]:
        """The command, as words, of the tab that `request` opens (a subclass may
        choose one per request: the class server's students and teacher)."""
        return self.tab.argv()

    async def _process_messages(self, websocket: web.WebSocketResponse,
                                app_service: AppService) -> None:  # fmt: skip
        """Relay what the page sends to the tab's app, as textual-serve does, but only
        messages of the page's own shapes; anything else is dropped. A size is clamped
        (terminal_size): the app allocates its screen from it."""
        async for message in websocket:
            if message.type != WSMsgType.TEXT:
                continue
            try:
                envelope = json.loads(message.data)
            except (ValueError, RecursionError):  # not JSON, or nested past the stack
                continue
            if not isinstance(envelope, list) or not envelope:
                continue
            kind, data = envelope[0], envelope[1] if len(envelope) > 1 else None
            if kind == "stdin" and isinstance(data, str):
                # A lone surrogate is no key: dropped ("replace" would type "?": help).
                # Nothing left sends nothing: Textual's driver reads an empty packet as
                # the end of its input, and the tab would never answer a key again.
                if keys := data.encode("utf-8", "ignore"):
                    await app_service.send_bytes(keys)
            elif kind == "resize" and (size := terminal_size(data)) is not None:
                await app_service.set_terminal_size(*size)
            elif kind == "ping" and isinstance(data, str) and len(data) <= 64:
                await websocket.send_json(["pong", data])
            elif kind == "blur":
                await app_service.blur()
            elif kind == "focus":
                await app_service.focus()

    async def _end_tab(self, service: AppService) -> None:
        """Ask the tab's app to quit; terminate, then kill it, if it does not. One line
        on the console, with the last line of the app's errors if it failed."""
        with contextlib.suppress(Exception):
            await asyncio.wait_for(asyncio.shield(service.stop()), QUIT_GRACE)
        code = None
        if service._process is not None:
            code = await _reap(service._process)
            self.ended.append(code)
        websocket = self.tabs.pop(service, None)
        if websocket is not None and not websocket.closed:
            with contextlib.suppress(Exception):
                await websocket.close()
        self._said_full = False
        line = f"tab closed ({len(self.tabs)} open)"
        if code:
            why = await service.last_error() if isinstance(service, TabService) else ""
            if code > 0:
                line += f"; its app failed (exit status {code}){': ' + why if why else ''}"
            else:  # one that did not quit in time, or killed (out of memory, say)
                line += f"; its app ended by {_signal_name(-code)}"
        self._say(line)

    # -- starting and stopping --------------------------------------------------------

    def _say(self, line: str) -> None:
        self.console.print(Text(line, style="dim"), soft_wrap=True)

    async def on_startup(self, app: web.Application) -> None:
        """Start the pool of tabs; the caller has said where the server listens."""
        if self.tab_pool is not None:
            try:
                await self.tab_pool.start()
            except OSError as exc:
                self.tab_pool = None
                self._say(f"the tab pool cannot start ({exc}): tabs start as fresh processes")

    async def on_shutdown(self, app: web.Application) -> None:
        """Close every tab's websocket, which ends its app process, and wait for them."""
        for websocket in list(self.tabs.values()):
            with contextlib.suppress(Exception):
                await websocket.close(code=WSCloseCode.GOING_AWAY, message=b"server stopped")
        for _ in range(int((QUIT_GRACE + KILL_GRACE + 2) / 0.05)):
            if not self.tabs:
                break
            await asyncio.sleep(0.05)
        if self.tab_pool is not None:
            await self.tab_pool.close()

    def serve(self, debug: bool = False) -> None:
        """Serve until SIGINT or SIGTERM, then end every tab's app and return."""
        handler = logging.StreamHandler()
        handler.setFormatter(OneLine())
        logging.basicConfig(level=logging.WARNING, handlers=[handler])
        # textual-serve's own lines ("Application failed to start") say less than the
        # one line _end_tab prints for that tab.
        logging.getLogger("textual-serve").setLevel(logging.CRITICAL)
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


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


def _size(value: str | None, default: int) -> int:
    try:
        return min(max(int(value or default), 1), MAX_SIZE)
    except ValueError:
        return default
