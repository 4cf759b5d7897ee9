"""Forty websockets at once from one client against `hfdlab serve` (issue 26.6).

Run: .venv/bin/python benchmarks/serve_flood.py [--connections 40] [--max-tabs N]

`hfdlab serve --port 0` (the default cap, unless --max-tabs) gets CONNECTIONS websocket
connections at once, with the lab's own Origin, as any script can send them. Printed:
the cap, how many were refused and why, the most tab processes alive at once and the
memory of the server and its tabs (RSS, sampled every 0.1 s), the time a plain GET /
takes meanwhile beside the same GET on the idle server (the reference, in this run),
and the time from closing every connection until no tab process is left.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import tempfile
import time
from pathlib import Path

import aiohttp
import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.browser import Served  # noqa: E402


async def _get(url: str) -> float:
    start = time.perf_counter()
    async with aiohttp.ClientSession() as session, session.get(url) as response:
        await response.read()
    return time.perf_counter() - start


async def flood(server: Served, connections: int) -> dict:
    root = psutil.Process(server.process.pid)
    origin = f"http://127.0.0.1:{server.port}"
    url = f"ws://127.0.0.1:{server.port}/ws?width=120&height=40"
    peak = {"tabs": 0, "rss": 0}
    done = asyncio.Event()

    async def sample() -> None:
        while not done.is_set():
            tabs = server.tabs()
            rss = 0
            for p in [root, *tabs]:
                with contextlib.suppress(psutil.NoSuchProcess):
                    rss += p.memory_info().rss
            peak["tabs"], peak["rss"] = max(peak["tabs"], len(tabs)), max(peak["rss"], rss)
            await asyncio.sleep(0.1)

    sessions = []

    async def one():
        session = aiohttp.ClientSession()
        sessions.append(session)
        websocket = await session.ws_connect(url, origin=origin)
        return websocket, await websocket.receive(timeout=120)

    idle = await _get(server.url)
    sampler = asyncio.create_task(sample())
    connecting = asyncio.gather(*(one() for _ in range(connections)))
    await asyncio.sleep(0.5)
    during = await _get(server.url)
    answers = await connecting
    await asyncio.sleep(5)  # the accepted tabs draw their lab
    closed = time.perf_counter()
    for session in sessions:
        await session.close()
    while server.tabs() and time.perf_counter() - closed < 60:
        await asyncio.sleep(0.1)
    ended = time.perf_counter() - closed
    done.set()
    await sampler
    refused = [ws.close_code for ws, m in answers if m.type != aiohttp.WSMsgType.BINARY]
    reasons = sorted({str(m.extra).split(":")[0] for ws, m in answers
                      if m.type != aiohttp.WSMsgType.BINARY})  # fmt: skip
    return {"idle": idle, "during": during, "ended": ended, "refused": len(refused),
            "reasons": reasons, "left": len(server.tabs()), **peak}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connections", type=int, default=40)
    parser.add_argument("--max-tabs", type=int)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        extra = [] if args.max_tabs is None else ["--max-tabs", str(args.max_tabs)]
        server = Served("--port", "0", "--save-dir", folder, *extra, cwd=Path(folder))
        try:
            figures = asyncio.run(asyncio.wait_for(flood(server, args.connections), 600))
        finally:
            server.stop()
    cap = next(line for line in server.lines if "at most" in line).split("at most ")[1]
    print(f"cap: at most {cap.split(' tabs')[0]} tabs (load {psutil.getloadavg()[0]:.1f})")
    print(f"{args.connections} connections: {figures['refused']} refused "
          f"({', '.join(figures['reasons'])})")  # fmt: skip
    print(f"most tab processes alive at once: {figures['tabs']}; "
          f"server + tabs RSS at most {figures['rss'] / 2**20:.0f} MiB")
    print(f"GET / during the flood {figures['during'] * 1000:.0f} ms, idle "
          f"{figures['idle'] * 1000:.0f} ms (ratio {figures['during'] / figures['idle']:.1f})")
    print(f"every tab process ended {figures['ended']:.1f} s after its connection closed; "
          f"left: {figures['left']}")


if __name__ == "__main__":
    main()
