"""'Did you mean ...?': the known names closest to a mistyped one, for error messages."""

from __future__ import annotations

import difflib
from typing import Iterable

from qroute.errors import shown

_FUZZY_LIMIT = 50_000  # beyond this many names, only names that differ in case are suggested


def close_names(name: str, known: Iterable[str], count: int = 3, cutoff: float = 0.6) -> list[str]:
    """Up to ``count`` of ``known`` that look like ``name``: those equal but for case first."""
    known = list(dict.fromkeys(known))
    folded = name.casefold()
    same_case = [k for k in known if k.casefold() == folded and k != name]
    if len(known) > _FUZZY_LIMIT:
        return same_case[:count]
    fuzzy = difflib.get_close_matches(name, known, n=count, cutoff=cutoff)
    return list(dict.fromkeys(same_case + [k for k in fuzzy if k != name]))[:count]


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'AisleB'?"`` (or ``'A' or 'B'``), or "" when nothing is close."""
    close = close_names(name, known)
    if not close:
        return ""
    return "; did you mean " + " or ".join(shown(k) for k in close) + "?"
