"""'Did you mean ...?': the known names closest to a mistyped one, for error messages."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from qroute.errors import shown

_FUZZY_LIMIT = 50_000  # beyond this many names, only names that differ in case are suggested


def close_names(name: str, known: Iterable[str], count: int = 3, cutoff: float = 0.6) -> list[str]:
    """Up to ``count`` of ``known`` that look like ``name``: the ones equal but for case if there
    are any, else the closest by spelling (those nearly as close as the best one)."""
    known = list(dict.fromkeys(known))
    folded = name.casefold()
    same_case = [k for k in known if k.casefold() == folded and k != name]
    if same_case or len(known) > _FUZZY_LIMIT:
        return same_case[:count]
    scored = []
    for candidate in difflib.get_close_matches(name, known, n=count, cutoff=cutoff):
        scored.append((difflib.SequenceMatcher(None, name, candidate).ratio(), candidate))
    best = max((score for score, _ in scored), default=0.0)
    return [candidate for score, candidate in scored if score >= best - 0.1 and candidate != name]


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'AisleB'?"`` (or ``'A' or 'B'``), or "" when nothing is close."""
    close = close_names(name, known)
    if not close:
        return ""
    return "; did you mean " + " or ".join(shown(k) for k in close) + "?"
