"""The leaks in the libraries that made the app's memory grow without a plateau (issue
10), each reproduced in a few lines without hfdlab, and the same with the app's
workaround (tui/textual_leaks.py, tui/widgets/figure_plot.py). For each it prints
how many objects are still alive after N repetitions (after a full collection):
a leak grows with N, a fix stays flat.

- Footer: Textual's footer builds its keys anew whenever the bindings change; each
  key's data binding leaves a watcher on the footer (Textual issue #6666).
- Header: a screen with a header, pushed and popped; the header's watchers on the
  app's title stay (Textual issue #6666).
- StylesCache: widgets mounted and removed; `StylesCache.get_inner_outer` is an
  lru_cache on a method and keeps up to 1,024 styles caches with what they drew
  (Textual issue #6665).
- PlotextPlot: a screen with a plot, pushed and popped; textual-plotext subscribes
  the plot to the app's theme signal and never unsubscribes.

    .venv/bin/python benchmarks/library_leaks.py [--times 40]
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def alive(cls: type) -> int:
    gc.collect()
    return sum(isinstance(thing, cls) for thing in gc.get_objects())


async def footer_keys(times: int, fixed: bool) -> int:
    from textual.app import App
    from textual.binding import Binding
    from textual.widgets import Footer
    from textual.widgets._footer import FooterKey

    from hfdlab.tui.textual_leaks import Footer as FixedFooter

    class Keys(App):
        BINDINGS = [Binding("a", "noop", "a"), Binding("b", "noop", "b")]

        def compose(self):
            yield FixedFooter() if fixed else Footer()

    app = Keys()
    async with app.run_test() as pilot:
        for _ in range(times):
            app.screen.refresh_bindings()  # what a key switched on or off does
            await pilot.pause()
            await pilot.pause()
        return alive(FooterKey)


async def headers(times: int, fixed: bool) -> int:
    from textual.app import App
    from textual.screen import Screen
    from textual.widgets import Header

    from hfdlab.tui.textual_leaks import Header as FixedHeader

    class Page(Screen):
        def compose(self):
            yield FixedHeader() if fixed else Header()

    app = App()
    async with app.run_test() as pilot:
        for _ in range(times):
            await app.push_screen(Page())
            await pilot.pause()
            await app.pop_screen()
            await pilot.pause()
        return alive(Header)


async def styles_caches(times: int, fixed: bool) -> int:
    from textual._styles_cache import StylesCache
    from textual.app import App
    from textual.containers import Vertical
    from textual.widgets import Label

    from hfdlab.tui.textual_leaks import unpin_styles_caches

    if fixed:
        unpin_styles_caches()

    class Cards(App):
        def compose(self):
            yield Vertical(id="list")

    app = Cards()
    async with app.run_test() as pilot:
        box = app.query_one("#list")
        for n in range(times):
            await box.remove_children()
            await box.mount_all(Label(f"card {n} {k}", classes=f"c{k % 3}") for k in range(20))
            await pilot.pause()
        return alive(StylesCache)


async def plots(times: int, fixed: bool) -> int:
    from textual.app import App
    from textual.screen import Screen
    from textual_plotext import PlotextPlot

    from hfdlab.tui.widgets.figure_plot import FigurePlot

    class Page(Screen):
        def compose(self):
            yield FigurePlot() if fixed else PlotextPlot()

    app = App()
    async with app.run_test() as pilot:
        for _ in range(times):
            await app.push_screen(Page())
            await pilot.pause()
            await app.pop_screen()
            await pilot.pause()
        return alive(PlotextPlot)


CASES = (
    ("Footer: FooterKey alive", footer_keys, "Textual #6666"),
    ("Header: Header alive", headers, "Textual #6666"),
    ("widgets remounted: StylesCache alive", styles_caches, "Textual #6665"),
    ("plot screens: PlotextPlot alive", plots, "textual-plotext, not reported"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--times", type=int, default=40)
    args = parser.parse_args()
    n = args.times
    print(f"{'after':<38} {n // 4:>7} {n:>7} times   with the app's fix ({n // 4}, {n})")
    # As the libraries are first: the styles-cache fix, once made, holds for the process.
    rows = {name: [asyncio.run(case(k, False)) for k in (n // 4, n)] for name, case, _ in CASES}
    for name, case, _ in CASES:
        rows[name] += [asyncio.run(case(k, True)) for k in (n // 4, n)]
    for name, _, issue in CASES:
        few, many, few_fixed, many_fixed = rows[name]
        print(f"{name:<38} {few:>7} {many:>7}         {few_fixed:>7} {many_fixed:>7}   {issue}")


if __name__ == "__main__":
    main()
