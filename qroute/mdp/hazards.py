"""Hazards that cut locations off from a goal: found before training, since no training can help.

A hazard ends the trip of a robot that arrives on it, so a location whose every route to a goal
crosses a hazard can never arrive there, however long a training runs. ``cut_off_warning`` names
such pairs (the layout's moves connect them, the hazards do not) so that ``train`` says so before
it starts instead of reporting routes that never arrive.
"""

from __future__ import annotations

import numpy as np

from qroute.errors import shown, shown_number
from qroute.layouts.layout import Layout, build_layout
from qroute.mdp.exact import shortest_distances


def _name(layout: Layout, location: int) -> str:
    stations = {v: k for k, v in layout.stations.items()}
    return stations.get(location) or layout.cell_name(location) or layout.names[location]


def cut_off_warning(layout: Layout, goals: np.ndarray, hops: np.ndarray | None = None) -> str | None:
    """A one-line warning if hazards cut some locations off from a trained goal, else None.

    ``hops``: the layout's shortest routes (N, G) to ``goals`` counted through hazards, if known."""
    if not layout.hazards or not len(goals):
        return None
    goals = np.asarray(goals, dtype=np.int64)
    hazard = np.zeros(layout.size, dtype=bool)
    hazard[list(layout.hazards)] = True
    if hops is None or hops.shape != (layout.size, len(goals)):
        hops = shortest_distances(layout, goals, hops=True)
    # The layout has no moves out of a hazard (the trip ends there); the same layout without its
    # hazards says which locations its moves connect with the goal.
    open_floor = build_layout({k: v for k, v in layout.spec.items() if k != "hazards"}, layout.source)
    if open_floor.size != layout.size:  # not the same locations: nothing to compare
        return None
    connected = np.isfinite(shortest_distances(open_floor, goals, hops=True))
    cut = connected & ~np.isfinite(hops) & ~hazard[:, None]
    cut[:, hazard[goals]] = False  # a hazard as a goal: arriving on it is the trip's end anyway
    if not cut.any():
        return None
    start, column = (int(i) for i in np.argwhere(cut)[0])
    # prefer a named station as the example
    named = [s for s in layout.stations.values() if cut[s].any()]
    if named:
        start = named[0]
        column = int(np.flatnonzero(cut[start])[0])
    goal = int(goals[column])
    rewards = sorted(set(layout.hazards.values()))
    worth = ", ".join(shown_number(r) for r in rewards[:3]) + (", ..." if len(rewards) > 3 else "")
    pairs = int(np.count_nonzero(cut))
    return (
        f"{layout.source}: the hazards ({len(layout.hazards):,} cells, worth {worth}) cut {pairs:,} (start, goal) "
        f"pair{'s' if pairs != 1 else ''} off, e.g. {shown(_name(layout, start))} -> {shown(_name(layout, goal))}: every route "
        f"between them crosses a hazard, so no training can learn one; leave a gap in the hazards to keep those routes"
    )
