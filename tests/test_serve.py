"""`hfdlab serve`: the lab in a real browser, the server's answers, and its refusals."""

from __future__ import annotations

import asyncio
import http.client
import re
import shlex
import socket
import time
from pathlib import Path

import psutil
import pytest

from hfdlab.saves.session import load_session
from hfdlab.tui.cli import main
from hfdlab.tui.glyphs import ARROWS
from hfdlab.tui.web import Tab, is_loopback

from .browser import PageTerminal, Served, launch_chromium

pytestmark = [pytest.mark.browser, pytest.mark.process]

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "tests" / "artifacts"
BOUND = 60.0  # seconds any one wait in a browser may take before the test fails


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    saves = tmp_path_factory.mktemp("saves")
    server = Served("--port", "0", "--save-dir", str(saves), cwd=saves)
    yield server
    server.stop()


def _request(server: Served, path: str = "/", headers: dict | None = None):
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    try:
        connection.request("GET", path, headers=headers or {})
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()


def test_serve_answers_a_get_with_the_page_on_loopback_only(served):
    assert served.url == f"http://127.0.0.1:{served.port}/"
    status, body = _request(served)
    assert status == 200
    assert "hfdlab · FEI robotics lab" in body and "/static/js/textual.js" in body
    assert "googleapis" not in body  # a classroom may have no internet
    status, _ = _request(served, "/static/js/textual.js")
    assert status == 200
    listening = [c for c in psutil.Process(served.process.pid).net_connections("tcp")
                 if c.status == psutil.CONN_LISTEN]  # fmt: skip
    assert [(c.laddr.ip, c.laddr.port) for c in listening] == [("127.0.0.1", served.port)]


def test_only_the_labs_own_page_opens_a_tab(served):
    upgrade = {"Connection": "Upgrade", "Upgrade": "websocket", "Sec-WebSocket-Version": "13",
               "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="}  # fmt: skip
    # Another web site's page (cross-site websocket), and none at all.
    assert _request(served, "/ws", {**upgrade, "Origin": "http://evil.example"})[0] == 403
    assert _request(served, "/ws", upgrade)[0] == 403
    # A name re-bound to 127.0.0.1 by another site's DNS: not this lab's name.
    assert _request(served, "/", {"Host": f"evil.example:{served.port}"})[0] == 421
    rebound = {**upgrade, "Host": f"evil.example:{served.port}",
               "Origin": f"http://evil.example:{served.port}"}  # fmt: skip
    assert _request(served, "/ws", rebound)[0] == 421
    assert served.tabs() == []
    # The page's websocket follows the name the browser used.
    status, body = _request(served, "/", {"Host": f"localhost:{served.port}"})
    assert status == 200 and f"ws://localhost:{served.port}/ws" in body
    assert f"ws://127.0.0.1:{served.port}/ws" in _request(served)[1]


def test_a_browser_tab_drives_the_lab_and_the_server_stops_cleanly(tmp_path):
    from playwright.sync_api import sync_playwright

    saves = tmp_path / "saves"
    saves.mkdir()
    server = Served("--port", "0", "--save-dir", str(saves), cwd=tmp_path)
    tab_processes = []
    try:
        with sync_playwright() as playwright:
            browser = launch_chromium(playwright, tmp_path / "profile")
            page = browser.new_page()
            terminal = PageTerminal(page)
            page.goto(server.url)
            terminal.wait_for(lambda t: "lab ready" in t and "start at" in t, BOUND, "the lab")
            tab_processes += server.tabs()
            assert len(tab_processes) == 1  # this tab's own app

            # Keys reach the app without a click first; ← turns, ↑ drives.
            x, y, theta, *_ = terminal.status()
            page.keyboard.press("ArrowLeft")
            terminal.wait_for(lambda t: terminal.steps() == 1, BOUND, "the turn")
            assert terminal.status()[2] == pytest.approx((theta + 22.5) % 360)
            page.keyboard.press("ArrowUp")
            terminal.wait_for(lambda t: terminal.steps() == 2, BOUND, "the forward")
            assert terminal.status()[:2] != (x, y)

            # A click on a free cell of the map starts a demonstration there.
            row, column = _a_free_cell_far_from_the_robot(terminal.lines())
            left, top, width, height = terminal.cell_box()
            page.mouse.click(left + (column + 0.5) * width, top + (row + 0.5) * height)
            terminal.wait_for(lambda t: "demonstration 2: start" in t, BOUND, "the click")
            robot_row = terminal.lines()[row]
            assert any(ch in ARROWS for ch in robot_row[column - 1:column + 2]), robot_row

            # The footer shows the letters a browser leaves to the page; S saves, into
            # the save folder.
            footer = terminal.lines()[-1]
            assert "Q quit" in footer and "S save" in footer and "^" not in footer, footer
            page.keyboard.press("t")  # the teacher's demonstrations, for the heat map
            # The log names the teacher's default set: "teacher set 2: 5 demonstrations of ...".
            terminal.wait_for(lambda t: re.search(r"teacher set \d+: 5 demonstrations", t),
                              BOUND, "the teacher")  # fmt: skip
            page.keyboard.press("S")
            terminal.wait_for(lambda t: "Save the session to" in t, BOUND, "the save dialog")
            page.keyboard.press("Enter")
            terminal.wait_for(lambda t: "saved the session to session.hfd" in t, BOUND,
                              "the save")  # fmt: skip
            # Beside it only the tabs' own autosave folder (tui/tab.py).
            assert [p.name for p in saves.iterdir() if p.name != ".autosave"] == ["session.hfd"]
            assert len(load_session(saves / "session.hfd").demonstrations) == 5
            page.keyboard.press("o")  # the heat map, for the screenshot
            terminal.wait_for(lambda t: "##" in t, BOUND, "the heat map")
            page.wait_for_timeout(6000)  # the save's notification fades
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "serve-lab.png"))

            # Closing (or reloading) the page while its lab runs asks first: ctrl+w and
            # F5 belong to the browser, and leaving ends the lab.
            with page.expect_event("dialog", timeout=BOUND * 1000) as leaving:
                page.close(run_before_unload=True)
            assert leaving.value.type == "beforeunload"
            leaving.value.dismiss()
            page.wait_for_timeout(200)
            assert not page.is_closed() and len(server.tabs()) == 1

            # A second tab gets its own app, which ends when the tab closes.
            other = browser.new_page()
            other_terminal = PageTerminal(other)
            other.goto(server.url)
            other_terminal.wait_for(lambda t: "lab ready" in t, BOUND, "the second lab")
            both = server.tabs()
            assert len({p.pid for p in both}) == 2
            tab_processes += both
            other.close()
            _wait(lambda: len(server.tabs()) == 1, "the closed tab's app to end")

            # Ctrl+C with a tab open: every app ends, then the server; the page says so.
            assert server.stop() == 0
            page.wait_for_function("document.body.classList.contains('-closed')",
                                   timeout=BOUND * 1000)  # fmt: skip
            browser.close()
    finally:
        if server.process.poll() is None:
            server.process.kill()
    assert "server stopped" in server.lines
    alive = [p.pid for p in tab_processes if _running(p)]
    assert alive == [], f"tab processes left running: {alive}"
    # Every tab's work was saved or empty: no autosave is left to offer.
    assert not list((saves / ".autosave").glob("autosave-*.hfd"))


def _a_free_cell_far_from_the_robot(lines: list[str]) -> tuple[int, int]:
    """(row, column) of a free cell's dot on the map, away from the robot's row."""
    robot = next(n for n, line in enumerate(lines) if any(ch in ARROWS for ch in line[:80]))
    for distance in range(4, 12):
        for row in (robot + distance, robot - distance):
            if 0 <= row < len(lines) and "· · · ·" in lines[row][:80]:
                column = lines[row].index("· · · ·") + 2
                return row, column
    raise AssertionError("no free cell in view:\n" + "\n".join(lines))


def _wait(condition, what: str, timeout: float = BOUND) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f"waited {timeout:.0f} s for {what}")


async def _open_a_tab(server: Served, until: str, then=None) -> str:
    """Open a tab as the page does (its Origin, 120 × 40) and read its terminal until
    `until` shows; then await `then()` with the tab still open. The terminal's text.
    The whole of it is bounded (a tab that never closes cannot hold the test)."""
    return await asyncio.wait_for(_read_a_tab(server, until, then), 3 * BOUND)


async def _read_a_tab(server: Served, until: str, then=None) -> str:
    import aiohttp
    import pyte

    screen = pyte.Screen(120, 40)
    stream = pyte.ByteStream(screen)
    origin = f"http://127.0.0.1:{server.port}"
    url = f"ws://127.0.0.1:{server.port}/ws?width=120&height=40"
    async with aiohttp.ClientSession() as session, session.ws_connect(
        url, origin=origin
    ) as websocket:
        end = time.monotonic() + BOUND
        while time.monotonic() < end and until not in "\n".join(screen.display):
            message = await websocket.receive(timeout=BOUND)
            if message.type == aiohttp.WSMsgType.BINARY:
                stream.feed(message.data)
            elif message.type != aiohttp.WSMsgType.TEXT:
                break
        if then is not None:
            await then()
    return "\n".join(screen.display)


def test_paths_reach_the_tab_quoted_never_run_by_the_shell(tmp_path):
    """A map and a save folder whose names are shell code: the tab opens that map, and
    the shell runs nothing of them."""
    import asyncio

    hostile = tmp_path / "lab $(touch PWNED1); `touch PWNED2` 'q\" & touch PWNED3"
    hostile.mkdir()
    room = hostile / "-m; touch PWNED4.toml"
    room.write_text('name = "quoted lab"\nwidth = 5.0\nheight = 4.0\ncell = 0.25\n'
                    "[goal]\nx = [4.0, 5.0]\ny = [0.0, 1.0]\n")  # fmt: skip
    server = Served("--port", "0", f"--map={room}", "--save-dir", str(hostile), cwd=tmp_path)
    try:
        text = asyncio.run(_open_a_tab(server, "lab ready"))
    finally:
        assert server.stop() == 0
    assert "quoted lab" in text and "lab ready" in text, text
    assert not list(tmp_path.rglob("PWNED*"))


def test_a_killed_server_leaves_no_tab_running(tmp_path):
    """SIGKILL closes nothing and ends nothing: each tab's app sees its server gone
    and quits by itself."""
    import asyncio
    import signal

    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)
    tabs = []

    async def kill_the_server() -> None:
        tabs.extend(server.tabs())
        server.process.send_signal(signal.SIGKILL)
        await asyncio.sleep(0.5)

    try:
        asyncio.run(_open_a_tab(server, "lab ready", then=kill_the_server))
    finally:
        if server.process.poll() is None:
            server.process.kill()
        server.process.wait(10)
    assert len(tabs) == 1
    _wait(lambda: not [t for t in tabs if _running(t)], "the orphaned tab to quit")


def test_a_served_session_opens_in_replay_mode_in_every_tab(tmp_path):
    import asyncio

    session = tmp_path / "lecture.hfd"
    assert main(["train", "--episodes", "2", "--sessions", "1", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(session)]) == 0  # fmt: skip
    saves = tmp_path / "saves"
    saves.mkdir()
    server = Served("--port", "0", "--save-dir", str(saves), str(session), cwd=tmp_path)
    try:
        text = asyncio.run(_open_a_tab(server, "track · actions"))
    finally:
        assert server.stop() == 0
    assert "replay: lecture.hfd" in text and "ep. 1 HfDAQL s1" in text, text


def test_a_served_lesson_opens_every_tab_on_its_first_chapter(tmp_path):
    """--lesson FILE: each tab is in lesson mode on that lesson, its pane beside the map."""
    import asyncio

    lesson = tmp_path / "week 3.toml"
    lesson.write_text('[lesson]\ntitle = "Week 3"\nformat = 1\n\n[[chapter]]\n'
                      'title = "The state of the robot"\nscreen = "lab"\n'
                      'text = "Cell {i}, {j}, heading {k}."\n')  # fmt: skip
    server = Served("--port", "0", "--lesson", str(lesson), "--save-dir", str(tmp_path),
                    cwd=tmp_path)  # fmt: skip
    try:
        text = asyncio.run(_open_a_tab(server, "chapter 1 of 1"))
    finally:
        assert server.stop() == 0
    assert "chapter 1 of 1: The state of the" in text and "Week 3" in text, text
    printed = "\n".join(server.lines)
    assert "hfdlab serves" in printed and "Week 3" in printed, printed


def _running(process) -> bool:
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.fixture
def busy_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        yield sock.getsockname()[1]


def _serve(capsys, *argv):
    code = main(["serve", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_port_in_use_is_one_line_and_exit_2(capsys, busy_port, tmp_path):
    code, out, err = _serve(capsys, "--port", str(busy_port), "--save-dir", str(tmp_path))
    assert code == 2 and "serves" not in out
    assert f"port {busy_port} on 127.0.0.1 is in use" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("make, argv, words", [
    (lambda d: (d / "bad.toml").write_text("width = ["), ["--map", "{d}/bad.toml"],
     "bad.toml: not valid TOML"),
    (lambda d: (d / "shut.toml").write_text(
        'name = "shut"\nwidth = 5.0\nheight = 4.0\ncell = 0.25\n[goal]\nx = [4.5, 5.0]\n'
        'y = [0.0, 0.25]\n'), ["--map", "{d}/shut.toml"], "shut.toml"),
    (lambda d: (d / "s.hfd").write_bytes(b"not a session"), ["{d}/s.hfd"], "s.hfd"),
    (lambda d: None, ["{d}/missing.hfd"], "missing.hfd"),
    (lambda d: None, ["--save-dir", "{d}/nowhere"], "--save-dir {d}/nowhere: no such folder"),
    (lambda d: (d / "f").write_text(""), ["--save-dir", "{d}/f"], "not a folder"),
    (lambda d: None, ["--port", "70000"], "--port: 70000 is not between 0 and 65,535"),
    (lambda d: None, ["--seed", "-1"], "--seed: -1 is not between 0 and 2**63 - 1"),
    (lambda d: None, ["--host", "no-such-host.invalid"], "--host no-such-host.invalid"),
    (lambda d: None, ["--host", "192.0.2.1"], "cannot listen on 192.0.2.1"),  # not ours
    (lambda d: (d / "m.toml").write_text(""), ["--map", "{d}/m.toml", "{d}/x.hfd"],
     "exclude each other"),
    (lambda d: None, ["--lesson", "{d}/no-lesson.toml"], "no-lesson.toml: no such lesson file"),
    (lambda d: (d / "l.toml").write_text("[lesson\n"), ["--lesson", "{d}/l.toml"], "l.toml"),
    (lambda d: None, ["--lesson=/dev/zero"], "/dev/zero: is a character device"),
    (lambda d: (d / "s.hfd").write_bytes(b""), ["--lesson", "--", "{d}/s.hfd"],
     "--lesson and a session file exclude each other"),
])  # fmt: skip
def test_bad_input_is_one_line_and_exit_2_before_the_server_starts(capsys, tmp_path, make,
                                                                   argv, words):  # fmt: skip
    make(tmp_path)
    argv = [word.format(d=tmp_path) for word in argv]
    code, out, err = _serve(capsys, "--port", "0", *argv)
    assert code == 2, (out, err)
    assert words.format(d=tmp_path) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "serves" not in out


def test_a_server_for_the_network_says_who_gets_the_app():
    from hfdlab.tui.commands.serve import exposure_warning

    line = exposure_warning("0.0.0.0", "http://lab:8000/", "/srv/class").plain
    assert line.startswith("warning: ") and "\n" not in line
    assert "anyone who can reach http://lab:8000/ gets the app" in line
    assert "written into /srv/class on this machine" in line


def test_only_loopback_addresses_count_as_this_machine_alone():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert is_loopback("127.0.0.2")
    assert not is_loopback("0.0.0.0") and not is_loopback("::")
    assert not is_loopback("no-such-host.invalid")


def test_the_tab_command_quotes_every_word_and_reads_no_path_as_a_flag(tmp_path):
    odd = tmp_path / "-rf $(x)"
    tab = Tab(save_dir=odd, map_path=odd / "--help.toml", session_path=odd / "-s.hfd")
    words = shlex.split(tab.command())
    assert words[0] == "exec" and words[1:] == tab.argv()
    assert f"--save-dir={odd}" in words and f"--map={odd}/--help.toml" in words
    assert words[-2:] == ["--", f"{odd}/-s.hfd"]
