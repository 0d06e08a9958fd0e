"""Octile route lengths (8-connected grids): how close two of them can come.

A route on an octile grid is ``p`` straight moves and ``q`` diagonal ones, ``p + q * sqrt(2)`` long.
Two routes from the same cell to the same goal have straight-move counts of the same parity (a
straight move changes row + column by one, a diagonal by zero or two), so their lengths differ by
``2m - b * sqrt(2)`` for whole m, b; that is ``sqrt(2) * |m * sqrt(2) - b|``. The smallest such
difference among routes up to a length ``R`` comes from the best rational approximation ``b / m``
of sqrt(2) with ``2m <= R``: a continued-fraction convergent (1/1, 3/2, 7/5, 17/12, 41/29, ...,
``b' = b + 2m``, ``m' = b + m``), for which ``|b^2 - 2m^2| = 1`` and so
``|m * sqrt(2) - b| = 1 / (b + m * sqrt(2))`` exactly. The two routes are ``2m`` straight moves and
``b`` diagonal ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class OctileGap:
    gap: float  # the smallest difference between two route lengths
    straight: int  # one route: this many straight moves
    diagonal: int  # the other: this many diagonal moves


def smallest_octile_gap(longest: float) -> OctileGap:
    """The smallest nonzero difference between the lengths of two octile routes from one cell to
    one goal, both at most ``longest`` long (see the module docstring). Routes shorter than 2
    differ by whole numbers only: then the gap is 1 (a route of 1 vs 2 straight moves)."""
    b, m = 1, 1
    best = OctileGap(1.0, 1, 0)
    while max(2 * m, b * SQRT2) <= longest:
        gap = SQRT2 / (b + m * SQRT2)
        if gap < best.gap:
            best = OctileGap(gap, 2 * m, b)
        b, m = b + 2 * m, b + m
    return best
