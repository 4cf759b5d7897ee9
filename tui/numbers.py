"""Numbers as the app shows them: the minus sign is U+2212 (−), as in the paper and in
the inspector's lines of eq. (1) (:mod:`hfdlab.core.explain`), never the hyphen-minus
that Python's formatting writes. Every number the app prints that can be negative
goes through :func:`number`."""

from __future__ import annotations

MINUS = "\u2212"  # as hfdlab.core.explain.MINUS (not imported: the lab's first frame
# must not wait for the learning code)


def number(value: float, spec: str = "g") -> str:
    """`value` formatted by `spec` (a format spec: "+g", ".3g", ".2f"), with − for minus.
    −0 is shown as 0."""
    text = format(value, spec)
    if text.lstrip("+-").strip("0.") == "" and text.startswith("-"):
        text = text[1:]  # -0, -0.00: no sign to show
    return text.replace("-", MINUS)
