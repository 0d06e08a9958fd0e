"""Graph layouts: named locations and the moves listed between them, as CSR arrays.

``adjacency`` lists moves allowed both ways, ``one_way`` moves allowed in the listed direction
only; a neighbour may carry a distance (1 when it has none). Moves are ordered by the location they
leave and, within it, in the order the layout first lists them (models store Q-values in this
order).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from qroute.errors import LayoutError, shown
from qroute.layouts.suggest import did_you_mean

Where = Callable[[tuple], str]


@dataclass(frozen=True)
class GraphMoves:
    names: tuple[str, ...]
    index: dict[str, int]
    indptr: np.ndarray  # (N + 1,) int64
    targets: np.ndarray  # (M,) int32
    distances: np.ndarray  # (M,) float64
    weighted: bool  # some move has a distance of its own


def location_index(names: list[str], where: Where) -> dict[str, int]:
    if not names:
        raise LayoutError(f"{where(('locations',))}: 'locations' is empty")
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in index:
            raise LayoutError(f"{where(('locations', i))}: location {shown(name)} is listed twice")
        index[name] = i
    return index


def count_graph(spec: dict) -> tuple[int, int]:
    """(locations, at most this many moves), without building anything."""
    listed = sum(len(targets) for targets in spec["adjacency"].values())
    return len(spec["locations"]), 2 * listed + sum(len(targets) for targets in spec["one_way"].values())


def build_graph(spec: dict, where: Where) -> GraphMoves:
    names = list(spec["locations"])
    index = location_index(names, where)
    found: dict[tuple[int, int], float] = {}  # one entry per ordered pair, in the order first listed

    def add(a: int, b: int, distance: float, at: tuple) -> None:
        if (a, b) in found and found[(a, b)] != distance:
            raise LayoutError(f"{where(at)}: the move {names[a]} -> {names[b]} is given two distances, {found[(a, b)]:g} and {distance:g}")
        found.setdefault((a, b), distance)

    weighted = False
    for section, both_ways in (("adjacency", True), ("one_way", False)):
        for origin, targets in spec[section].items():
            if origin not in index:
                raise LayoutError(
                    f"{where((section, origin))}: {shown(section)} names unknown location {shown(origin)}{did_you_mean(origin, names)}"
                )
            for target, distance in targets.items():
                at = (section, origin, target) if distance is not None else (section, origin)
                if target not in index:
                    raise LayoutError(
                        f"{where(at)}: {shown(section)} of {shown(origin)} names unknown location {shown(target)}"
                        f"{did_you_mean(target, names)}"
                    )
                if target == origin:
                    raise LayoutError(f"{where(at)}: {shown(origin)} lists a move to itself; a robot that stays put is not a move")
                weighted = weighted or distance is not None
                d = 1.0 if distance is None else float(distance)
                add(index[origin], index[target], d, at)
                if both_ways:
                    add(index[target], index[origin], d, at)
    pairs = np.array(list(found), dtype=np.int64).reshape(-1, 2)
    order = np.argsort(pairs[:, 0], kind="stable")
    indptr = np.zeros(len(names) + 1, dtype=np.int64)
    np.cumsum(np.bincount(pairs[:, 0], minlength=len(names)), out=indptr[1:])
    targets = pairs[order, 1].astype(np.int32)
    distances = np.fromiter(found.values(), dtype=np.float64, count=len(found))[order]
    return GraphMoves(tuple(names), index, indptr, targets, distances, weighted)
