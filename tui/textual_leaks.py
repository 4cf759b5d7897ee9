"""Three leaks in Textual 8 and textual-plotext 1.0 that kept every widget the app ever
drew, and what the app does about them (its memory grew by megabytes per training run
and per session opened, with no plateau; `benchmarks/memory.py` measures it,
`benchmarks/library_leaks.py` reproduces each leak in a few lines).

- A watcher that a widget sets on a longer-lived object (`self.watch(app, ...)`,
  `data_bind`) is stored on that object and dropped only when the attribute watched
  changes again (Textual issue #6666). The Footer builds its keys anew at every
  change of the bindings (a training starting, a key switched off), each key bound
  to the footer's `compact`; the Header watches the app's title and sub-title. So
  every footer key ever shown, and the header of every replay screen ever closed,
  stayed with all they had drawn. `Header` and `Footer` here drop those watchers.
- `StylesCache.get_inner_outer` is an `lru_cache` on a method (Textual issue #6665):
  its 1,024 entries are keyed by the widget's styles cache, which holds every line
  the widget last rendered. `unpin_styles_caches` caches the same colours by colour
  alone.
- textual-plotext's plot subscribes to the app's theme signal and never unsubscribes;
  that fix is in `widgets/figure_plot.py`.

The two Textual fixes rely on its internals (`__watchers`, `_closing`, the cached
method); if a Textual release changes them, the fix does nothing and
tests/test_memory.py says that widgets pile up again.
"""

from __future__ import annotations

from functools import lru_cache

from textual.widgets import Footer as TextualFooter
from textual.widgets import Header as TextualHeader

WATCHERS = "__watchers"  # where textual.reactive keeps the watchers set on an object


def forget_watchers(observed: object, gone) -> None:
    """Drop the watchers on `observed` that the nodes `gone(node)` had set."""
    watchers = getattr(observed, WATCHERS, None)
    if not isinstance(watchers, dict):
        return
    for entries in watchers.values():
        entries[:] = [(node, callback) for node, callback in entries if not gone(node)]


def _closed(node: object) -> bool:
    return bool(getattr(node, "_closing", False) or getattr(node, "_closed", False))


class Footer(TextualFooter):
    """Textual's footer, without the keys it replaced."""

    async def recompose(self) -> None:
        await super().recompose()
        forget_watchers(self, _closed)  # the keys just removed


class Header(TextualHeader):
    """Textual's header, forgotten by the app when its screen goes."""

    def on_unmount(self) -> None:
        forget_watchers(self.app, lambda node: node is self)


_unpinned = False


def unpin_styles_caches() -> None:
    """Cache the inner and outer background of a widget by its colours only (what
    Textual's method computes), not by the widget's styles cache as well."""
    global _unpinned
    from textual._styles_cache import StylesCache

    cached = StylesCache.__dict__.get("get_inner_outer")
    original = getattr(cached, "__wrapped__", None)
    if _unpinned or original is None:
        return

    @lru_cache(maxsize=1024)
    def by_colour(base_background, background):
        return original(None, base_background, background)  # `cls` is not used

    def get_inner_outer(self, base_background, background):
        return by_colour(base_background, background)

    StylesCache.get_inner_outer = get_inner_outer
    _unpinned = True
