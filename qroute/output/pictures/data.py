"""What the pictures and heat maps show, computed from a model: no drawing here, no matplotlib.

- ``location_values(model, goal)``: V(s) = max over the location's moves of Q(s, a) for the goal,
  with the goal's own value as the environment defines it (0 when terminal, else at least
  staying there), and NaN where the goal cannot be reached at all.
- ``policy_next_hops(model, goal)``: where the greedy policy goes next from every location, -1 at
  the goal and where the goal cannot be reached.
- ``visit_counts(layout, trips, goal)``: how many times the simulated robots were in each location,
  over all trips (every location a trip left, plus the goal for every trip that arrived).
- ``layout_hazards(layout)``: the layout's hazard cells as {location: reward}, empty for layouts
  without hazards.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from qroute.model.trained import location_values, reaches  # noqa: F401 (shown in pictures and heat maps)

if TYPE_CHECKING:
    from qroute.checking.montecarlo import Trips
    from qroute.layouts.layout import Layout
    from qroute.model.trained import Model


def policy_next_hops(model: Model, goal: int) -> np.ndarray:
    """(N,) int64: the greedy next location toward ``goal``; -1 at the goal and where it cannot be reached."""
    next_hops = model.next_hops_for(model.column(goal)).astype(np.int64)  # this goal only
    next_hops = np.where(reaches(model.layout, goal), next_hops, -1)
    next_hops[goal] = -1
    return next_hops


def visit_counts(layout: Layout, trips: Trips, goal: int) -> np.ndarray:
    """(N,) int64: visits of every location over all simulated trips."""
    return trips.visits.astype(np.int64)


def layout_hazards(layout: Layout) -> dict[int, float]:
    """The layout's hazards as {location id: reward}; {} when it has none (or no hazards at all yet)."""
    hazards = getattr(layout, "hazards", None)
    if not hazards:
        return {}
    items = hazards.items() if isinstance(hazards, dict) else ((k, float("nan")) for k in hazards)
    return {_location(layout, k): float(v) for k, v in items}


def _location(layout: Layout, key) -> int:
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return int(key)
    return layout.index(key)
