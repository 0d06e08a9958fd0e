"""Untrusted text (location names, strings from a model) made safe to show to a person.

A terminal acts on control characters: ESC starts a sequence that may retitle the window, clear
the screen or worse, C1 ``\\x9b`` does the same on many terminals, and bidi controls reorder what
is shown. ``escape_text`` writes every such character as a backslash escape in the style of
``qroute.errors.shown`` (``\\x1b``, ``\\n``, ``\\u2028``), without quotes; everything else, a
backslash too, is kept as it is. Machine formats keep the exact text where their quoting holds it
(CSV quoting, JSON's own escapes); see ``qroute.output.formats``.
"""

from __future__ import annotations

import re

# C0 controls, DEL, C1 controls, line and paragraph separators, bidi controls and marks, the
# zero-width space and the BOM.
UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200b\u200e\u200f\u2028\u2029\u202a-\u202e\u2066-\u2069\ufeff\ud800-\udfff]")

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(match: re.Match) -> str:
    ch = match.group()
    code = ord(ch)
    if ch in _NAMED:
        return _NAMED[ch]
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def escape_text(text: str) -> str:
    """``text`` with every character a terminal would act on written as an escape."""
    return UNSAFE.sub(_escape, text) if UNSAFE.search(text) else text


def has_unsafe(text: str) -> bool:
    return UNSAFE.search(text) is not None


def escape_lines(text: str) -> str:
    """``escape_text`` line by line: the ``\\n`` that end lines of a message are kept."""
    return "\n".join(escape_text(line) for line in text.split("\n"))
