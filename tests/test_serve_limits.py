"""`hfdlab serve` against a client that sends what it likes: many tabs at once, sizes
and messages no page sends, requests without a Host header or with a broken one, and
tabs whose app fails. The machine stays usable and the console gets one line at most."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import re
import socket
import sys
import time

import pytest
from rich.console import Console

from hfdlab.tui.cli import main
from hfdlab.tui.web import TAB_BURST, LabServer, Tab, TabRate, terminal_size

from .browser import Served
from .test_serve import BOUND, _running, _wait

pytestmark = [pytest.mark.browser, pytest.mark.process]

CONNECTIONS = 40


async def _connect_many(server: Served, count: int, sessions: list):
    """`count` websockets opened at once as the page opens them (its Origin), each in
    its own client session; [(websocket, first message)] once each has answered."""
    import aiohttp

    origin = f"http://127.0.0.1:{server.port}"
    url = f"ws://127.0.0.1:{server.port}/ws?width=120&height=40"

    async def one():
        session = aiohttp.ClientSession()
        sessions.append(session)
        websocket = await session.ws_connect(url, origin=origin)
        return websocket, await websocket.receive(timeout=BOUND)

    return await asyncio.gather(*(one() for _ in range(count)))


def _refusals(answers, code: int = 1013) -> list[str]:
    import aiohttp

    return [ws.close_code == code and m.extra for ws, m in answers
            if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)]  # fmt: skip


def test_forty_connections_start_at_most_the_cap_and_each_tab_ends_with_its_connection(
        tmp_path):  # fmt: skip
    """40 websockets at once from one client, --max-tabs 2: two tabs start, 38 are told
    the lab is full; the server answers a request meanwhile; each tab's process ends
    when its connection does, cleanly closed or just dropped."""
    import aiohttp

    server = Served("--port", "0", "--max-tabs", "2", "--save-dir", str(tmp_path),
                    cwd=tmp_path)  # fmt: skip
    most, seen = [0], {}

    async def watch(stop: asyncio.Event) -> None:
        while not stop.is_set():  # bounded: the whole scenario is under wait_for
            tabs = await asyncio.to_thread(server.tabs)
            most[0] = max(most[0], len(tabs))
            seen.update((t.pid, t) for t in tabs)
            await asyncio.sleep(0.1)

    async def scenario():
        sessions: list = []
        stop = asyncio.Event()
        watcher = asyncio.create_task(watch(stop))
        try:
            connecting = asyncio.create_task(_connect_many(server, CONNECTIONS, sessions))
            async with aiohttp.ClientSession() as plain, plain.get(server.url) as response:
                page = response.status, await response.text()
            answers = await connecting
            full = await asyncio.to_thread(server.tabs)
            open_ = [ws for ws, m in answers if m.type == aiohttp.WSMsgType.BINARY]
            # One connection closed as a page closes it, one dropped without a word.
            await open_[0].close()
            for session in sessions:
                if not session.closed:
                    await session.close()
            await asyncio.to_thread(_wait, lambda: server.tabs() == [],
                                    "every tab's app to end with its connection")  # fmt: skip
            return page, answers, full, open_
        finally:
            stop.set()
            await watcher
            for session in sessions:
                await session.close()

    try:
        page, answers, full, open_ = asyncio.run(asyncio.wait_for(scenario(), 4 * BOUND))
        # Room again once the server has reaped both (a moment after they are gone).
        _wait(lambda: _request_status(server)[0] == 200, "the page to offer a tab again")
        status, body = _request_status(server)
    finally:
        assert server.stop() == 0
    refused = _refusals(answers)
    assert len(open_) == 2 and len(refused) == CONNECTIONS - 2
    assert all(reason.startswith("The lab is full: 2 tabs are open") for reason in refused)
    assert len(full) == 2 and most[0] == 2, most
    assert page[0] in (200, 503) and "hfdlab" in page[1]  # answered while tabs started
    assert status == 200 and "The lab is full" not in body  # room again
    assert not [pid for pid, p in seen.items() if _running(p)]
    printed = "\n".join(server.lines)
    assert "Traceback" not in printed
    assert printed.count("the lab is full (2 tabs open)") == 1, printed


def _request_status(server: Served, path: str = "/") -> tuple[int, str]:
    import http.client

    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=BOUND)
    try:
        connection.request("GET", path)
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()


class InProcess:
    """A LabServer of the test's own making (its cap and rate set at will), serving
    from a thread of this process on a free loopback port."""

    def __init__(self, tab: Tab, **kwargs):
        import threading

        self.printed = io.StringIO()
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen(8)
        self.port = sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}/"
        console = Console(file=self.printed, width=300)
        self.server = LabServer(tab, sock, loopback=True, title="hfdlab · test",
                                console=console, **kwargs)  # fmt: skip
        self.sock = sock
        self.loop = asyncio.new_event_loop()
        self.runner = None
        started = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(started,), daemon=True)
        self.thread.start()
        assert started.wait(BOUND), "the in-process server did not start"

    def _run(self, started) -> None:
        from aiohttp import web

        async def start():
            self.runner = web.AppRunner(await self.server._make_app())
            await self.runner.setup()
            await web.SockSite(self.runner, self.sock).start()

        self.loop.run_until_complete(start())
        started.set()
        self.loop.run_forever()

    def open_a_tab_until_it_closes(self) -> None:
        """Open a tab's websocket as a page does, read until the server closes it, and
        wait until the server has reaped the tab."""
        import aiohttp

        async def scenario():
            async with aiohttp.ClientSession() as session, session.ws_connect(
                f"ws://127.0.0.1:{self.port}/ws", origin=f"http://127.0.0.1:{self.port}"
            ) as websocket:
                while (await websocket.receive(timeout=BOUND)).type not in (
                        aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):  # fmt: skip
                    pass

        asyncio.run(asyncio.wait_for(scenario(), 2 * BOUND))
        _wait(lambda: not self.server.tabs, "the failed tab to be reaped")

    def stop(self) -> None:
        asyncio.run_coroutine_threadsafe(self.runner.cleanup(), self.loop).result(BOUND)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(BOUND)


def test_a_full_lab_or_a_refused_tab_says_so_on_the_page(tmp_path):
    """In a browser: a lab with every place taken says so on its page (HTTP 503, no
    websocket opened); a tab refused once the page has loaded (here, too many from
    this address) says why, not that its lab has ended."""
    from playwright.sync_api import sync_playwright

    from .browser import launch_chromium

    served = InProcess(Tab(save_dir=tmp_path), max_tabs=0)
    try:
        with sync_playwright() as playwright:
            browser = launch_chromium(playwright, tmp_path / "profile")
            page = browser.new_page()
            sockets = []
            page.on("websocket", sockets.append)
            answer = page.goto(served.url)
            assert answer.status == 503
            page.wait_for_selector("#refused", state="visible", timeout=BOUND * 1000)
            assert page.inner_text("#refused-why").startswith("The lab is full: 0 tabs")
            assert sockets == []
            # Room now, but no new tab for this address for a minute.
            served.server.max_tabs = 4
            served.server.rate = TabRate(burst=0, period=60.0)
            page.click("#refused button")
            page.wait_for_selector("#refused", state="visible", timeout=BOUND * 1000)
            page.wait_for_function("document.body.classList.contains('-refused')",
                                   timeout=BOUND * 1000)  # fmt: skip
            assert len(sockets) == 1 and page.is_hidden("#closed")
            assert page.inner_text("#refused-why") == (
                "Too many new tabs from your address: try again in 61 s.")
            browser.close()
    finally:
        served.stop()
    assert served.server.ended == []  # no tab's process started


def test_one_client_opens_new_tabs_at_a_bounded_rate(tmp_path):
    """Room for 10, but one address opens TAB_BURST tabs at once; the others are told
    to wait, and no process starts for them."""
    server = Served("--port", "0", "--max-tabs", "10", "--save-dir", str(tmp_path),
                    cwd=tmp_path)  # fmt: skip

    async def scenario():
        sessions: list = []
        try:
            return await _connect_many(server, 12, sessions), server.tabs()
        finally:
            for session in sessions:
                await session.close()

    try:
        answers, tabs = asyncio.run(asyncio.wait_for(scenario(), 3 * BOUND))
        _wait(lambda: server.tabs() == [], "every tab's app to end")
    finally:
        assert server.stop() == 0
    refused = _refusals(answers)
    assert len(refused) == 12 - TAB_BURST and len(tabs) == TAB_BURST
    assert all(re.fullmatch(r"Too many new tabs from your address: try again in \d+ s\.", r)
               for r in refused), refused  # fmt: skip
    assert not [t.pid for t in tabs if _running(t)]


def test_the_rate_refills_and_forgets_clients():
    rate = TabRate(burst=2, period=5.0)
    assert [rate.wait("a", 0.0), rate.wait("a", 0.0)] == [0.0, 0.0]
    assert rate.wait("a", 0.0) == pytest.approx(5.0)
    assert rate.wait("b", 0.0) == 0.0  # another address has its own
    assert rate.wait("a", 5.0) == 0.0 and rate.wait("a", 5.0) > 0
    for n in range(2000):
        rate.wait(f"10.0.{n // 256}.{n % 256}", 100.0 + n)
    assert len(rate.clients) <= 1025


BAD_MESSAGES = [
    ["resize", {"width": -5, "height": 10}],
    ["resize", {"width": 0, "height": -1}],
    ["resize", {"width": "abc", "height": 24}],
    ["resize", "abc"],
    ["resize", {"width": 80}],
    ["resize", {}],
    ["resize"],
    ["resize", None],
    ["resize", [120, 40]],
    ["resize", {"width": True, "height": 40}],
    ["resize", {"width": 1.5, "height": 40}],
    ["resize", {"width": 10**30, "height": "10"}],
    ["resize", {"width": None, "height": None}],
    ["stdin", 5],
    ["stdin"],
    ["stdin", "\udcff"],
    ["stdin", ""],
    ["ping", {"x": 1}],
    ["ping", "x" * 100_000],
    [],
    [5, 6],
    "resize",
    {"resize": {"width": 10}},
    None,
]  # fmt: skip
RAW_MESSAGES = ["{[", "", "[" * 100_000 + "]" * 100_000, '["resize", {"width": 1e999}]']


def test_a_size_or_message_no_page_sends_never_reaches_the_app(tmp_path):
    """Every malformed resize (negative, text, missing, of the wrong type) and message is
    dropped or clamped: the tab draws on and answers a key, and nothing reaches the
    console. Then 100,000 × 100,000: the app draws at most 1,000 × 1,000 and stays
    under 1 GiB (unclamped, it grew to 2.5 GB in a minute)."""
    import aiohttp
    import pyte

    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)

    async def read_until(websocket, stream, screen, pattern: str) -> None:
        end = time.monotonic() + BOUND
        while time.monotonic() < end and not re.search(pattern, "\n".join(screen.display)):
            message = await websocket.receive(timeout=BOUND)
            assert message.type == aiohttp.WSMsgType.BINARY, (message, server.lines)
            stream.feed(message.data)
        assert re.search(pattern, "\n".join(screen.display)), screen.display

    async def scenario():
        screen = pyte.Screen(120, 40)
        stream = pyte.ByteStream(screen)
        origin = f"http://127.0.0.1:{server.port}"
        url = f"ws://127.0.0.1:{server.port}/ws?width=120&height=40"
        async with aiohttp.ClientSession() as session, session.ws_connect(
            url, origin=origin, max_msg_size=0
        ) as websocket:
            await read_until(websocket, stream, screen, "lab ready")
            for message in BAD_MESSAGES:
                await websocket.send_str(json.dumps(message))
            for raw in RAW_MESSAGES:
                await websocket.send_str(raw)
            await websocket.send_bytes(b"\x00\xff")
            await websocket.send_str(json.dumps(["resize", {"width": 120, "height": 40}]))
            await websocket.send_str(json.dumps(["stdin", "\x1b[D"]))  # ←: one step
            await read_until(websocket, stream, screen, r"steps +1\b")
            # The huge size last: what the app draws is read and dropped (pyte would
            # take minutes over a 1,000 × 1,000 screen), for a bounded while.
            await websocket.send_str(json.dumps(["resize", {"width": 100000,
                                                            "height": 100000}]))  # fmt: skip
            received, end = 0, time.monotonic() + 15
            while time.monotonic() < end:
                with contextlib.suppress(TimeoutError):
                    message = await websocket.receive(timeout=1)
                    assert message.type == aiohttp.WSMsgType.BINARY, (message, server.lines)
                    received += len(message.data)
            tab = server.tabs()
            return tab, [t.memory_info().rss for t in tab], received

    try:
        tab, memory, received = asyncio.run(asyncio.wait_for(scenario(), 3 * BOUND))
        _wait(lambda: server.tabs() == [], "the tab's app to end")
    finally:
        assert server.stop() == 0
    assert len(tab) == 1 and memory[0] < 2**30, memory
    assert received > 0  # it drew at the new size
    printed = "\n".join(server.lines)
    assert "Traceback" not in printed and "Error" not in printed, printed
    assert "failed" not in printed and "bad message" not in printed, printed


@pytest.mark.parametrize("data, clamped", [
    ({"width": -5, "height": 10}, (1, 10)),
    ({"width": 100000, "height": 100000}, (1000, 1000)),
    ({"width": 120, "height": 40}, (120, 40)),
    ({"width": "abc", "height": 4}, None),
    ({"width": 80}, None),
    ({"width": True, "height": 4}, None),
    ({"width": 80.0, "height": 24}, None),
    ("abc", None),
    ([80, 24], None),
    (None, None),
])  # fmt: skip
def test_a_terminal_size_is_two_whole_numbers_clamped(data, clamped):
    assert terminal_size(data) == clamped


class FailingTab(Tab):
    """A tab whose app fails as an app can: a long traceback with locals on its
    standard error, and exit status 3; before or after it greets textual-serve."""

    def __init__(self, greets: bool, **kwargs):
        super().__init__(**kwargs)
        object.__setattr__(self, "greets", greets)

    def argv(self) -> list[str]:
        code = ("import sys\n"
                + ("print('__GANGLION__', flush=True)\n" if self.greets else "")
                + "sys.stderr.write('Traceback (most recent call last):\\n'"
                  " + '  locals: secret = 42\\n' * 60 + 'ValueError: the tab broke\\n')\n"
                "sys.exit(3)\n")  # fmt: skip
        return [sys.executable, "-c", code]  # not a tab of the pool's: a fresh process


@pytest.mark.parametrize("greets", [False, True], ids=["before-start", "after-start"])
def test_a_failing_tab_is_one_line_on_the_console(tmp_path, capfd, greets):
    """textual-serve copies a tab's whole standard error onto the console; here it is
    one line, with the error's last line, and the page's websocket closes."""

    served = InProcess(FailingTab(greets, save_dir=tmp_path))

    try:
        served.open_a_tab_until_it_closes()
    finally:
        served.stop()
    server, printed = served.server, served.printed
    out, err = capfd.readouterr()
    lines = printed.getvalue().strip().splitlines()
    assert lines[0] == "tab opened (1 open)"
    assert lines[1:] == ["tab closed (0 open); its app failed (exit status 3): ValueError: "
                         "the tab broke"], lines  # fmt: skip
    assert "secret" not in out + err and "Traceback" not in out + err, (out, err)
    assert server.ended == [3]


def test_requests_without_a_host_or_with_a_broken_one_are_answered_in_one_line(tmp_path):
    """HTTP/1.0 without Host gets the page (its websocket on this server's address); a
    Host that is not UTF-8, a port past 65,535 or an open bracket is a 400; the console
    prints nothing of any of them."""
    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)
    before = len(server.lines)

    def ask(request: bytes) -> bytes:
        with socket.create_connection(("127.0.0.1", server.port), timeout=BOUND) as sock:
            sock.sendall(request)
            answer = b""
            while chunk := sock.recv(65536):
                answer += chunk
            return answer

    try:
        plain = ask(b"GET / HTTP/1.0\r\n\r\n")
        broken = [ask(b"GET %s HTTP/1.1\r\nHost: %s\r\nConnection: close\r\n\r\n" % (path, host))
                  for path in (b"/", b"/ws", b"/download/k")
                  for host in (b"\xff\xfe", b"127.0.0.1:99999", b"[::1", b"a b", b"")]  # fmt: skip
        time.sleep(0.5)
        printed = server.lines[before:]
    finally:
        assert server.stop() == 0
    assert plain.startswith(b"HTTP/1.0 200")
    assert f"ws://127.0.0.1:{server.port}/ws".encode() in plain
    assert [answer.split(b"\r\n")[0] for answer in broken] == [b"HTTP/1.1 400 Bad Request"] * 15
    assert printed == [], printed


@pytest.mark.parametrize("argv", [
    ["serve", "--port", "0", "--host", "a..b"],
    ["serve", "--port", "0", "--host", "x" * 64],
    ["serve", "--port", "0", "--host", "lab." + "x" * 64 + ".example"],
    ["sweep", "--grid", "tau=0.5", "--scheduler", "tcp://a..b:8786"],
    ["sweep", "--grid", "tau=0.5", "--scheduler", "tcp://" + "x" * 64 + ":8786"],
    ["sweep", "--grid", "tau=0.5", "--scheduler", "tcp://[a..b]:8786"],
])  # fmt: skip
def test_a_host_name_the_resolver_refuses_is_one_line_and_exit_2(capsys, tmp_path,
                                                                 monkeypatch, argv):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "is not a host name (label" in err and ("--host" in err or "--scheduler" in err)
    assert list(tmp_path.iterdir()) == []  # no store was made
