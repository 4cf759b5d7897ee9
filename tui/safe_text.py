"""Text from a user or a file, made safe to print: never read as Rich or Textual markup,
and with every control character escaped where it can be seen.

A map's name, a path, a zip member's name or a flag's value may hold ``[bold]`` or
``[/]`` (markup that would eat part of a message or end it with a MarkupError) or
``ESC[2J`` and ``ESC]0;title BEL`` (a terminal's escape sequences, which clear the
viewer's screen or set its window title). :func:`printable` turns each control
character into a visible escape (``\\x1b``, ``\\u202e``) and :func:`safe_text`
makes a :class:`rich.text.Text` of the result, which Rich and Textual print as it
is, brackets and all. The command line prints file text through these; the app's
notifications and log can use them the same way.
"""

from __future__ import annotations

import re

from rich.text import Text

# C0 and C1 controls and DEL; line and paragraph separators; the bidirectional
# overrides and isolates (they reorder what follows them on screen); lone
# surrogates (undecodable bytes of a file name, which no terminal can print).
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u2028-\u202e\u2066-\u2069"
                     "\ud800-\udfff]")  # fmt: skip
_UNSAFE_BUT_NEWLINE = re.compile(_UNSAFE.pattern.replace("\x00-\x1f", "\x00-\x09\x0b-\x1f"))


def _escape(match: re.Match) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def printable(text: object, *, lines: bool = False) -> str:
    """`text` (any object, as str() gives it) with every control character shown as
    an escape such as ``\\x1b``: one line, or several if `lines` keeps the newlines."""
    return (_UNSAFE_BUT_NEWLINE if lines else _UNSAFE).sub(_escape, str(text))


def safe_text(text: object, style: str = "", *, lines: bool = False) -> Text:
    """A Rich Text of :func:`printable` `text`: brackets print as brackets."""
    return Text(printable(text, lines=lines), style=style)
