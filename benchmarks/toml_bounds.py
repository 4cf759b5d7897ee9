"""What reading TOML costs with `sim.files.parse_toml`: the time and peak memory to refuse
each hostile kind of text (issue 26.5), beside tomllib reading a valid map of 10,000
obstacles (600 KB, the largest kind of file the project reads) in the same run.

    .venv/bin/python benchmarks/toml_bounds.py

Prints, per case, milliseconds and peak MiB (tracemalloc), and the ratio to tomllib.
"""

from __future__ import annotations

import time
import tomllib
import tracemalloc

from hfdlab.sim.files import TomlProblem, parse_toml
from hfdlab.sim.maps import Map, Rect

HOSTILE = {
    "200 KB dotted key (a.a.….b = 1)": "a." * 100_000 + "b = 1\n",
    "dotted keys on 20,000 lines": "".join(f"k{n}.a.a.a.a = 1\n" for n in range(20_000)),
    "40,000 [tables]": "".join(f"[t{n}]\n" for n in range(40_000)),
    "arrays nested 50,000 deep": "x = " + "[" * 50_000 + "]" * 50_000 + "\n",
}


def once(read, text) -> str:
    try:
        read(text)
    except TomlProblem as exc:
        return str(exc)[:60]
    return "read"


def measure(read, text) -> tuple[float, float, str]:
    """Seconds (untraced: tracemalloc slows Python down), then the peak traced MiB."""
    start = time.perf_counter()
    outcome = once(read, text)
    seconds = time.perf_counter() - start
    tracemalloc.start()
    once(read, text)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return seconds, peak / 2**20, outcome


def main() -> None:
    big = Map("big", 10.0, 7.25, 0.25, Rect(9, 10, 0, 1),
              tuple(Rect(0.5, 0.75, 0.5, 0.75, "desk") for _ in range(10_000))).to_toml()
    ref, ref_mib, _ = measure(tomllib.loads, big)
    print(f"reference: tomllib on a valid {len(big) / 1e3:.0f} KB map: {ref * 1e3:.0f} ms, "
          f"{ref_mib:.0f} MiB")
    mine, mib, _ = measure(lambda t: parse_toml(t, "a map"), big)
    print(f"parse_toml on the same map: {mine * 1e3:.0f} ms ({mine / ref:.2f}×), {mib:.0f} MiB")
    for name, text in HOSTILE.items():
        seconds, mib, outcome = measure(lambda t: parse_toml(t, "a map"), text)
        print(f"{name}: {seconds * 1e3:.1f} ms ({seconds / ref:.3f}×), {mib:.1f} MiB: {outcome}")


if __name__ == "__main__":
    main()
