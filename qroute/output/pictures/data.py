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
- ``curve_series(training)``: the learning curve's lines (relative TD error, optimal share, values
  still unlearned) from a training record.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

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


YARDSTICK_WORDS = {
    "shortest": "pairs on a shortest route",
    "optimal": "pairs on an optimal route under slip",
    "arrival": "pairs whose greedy route arrives",
}


def curve_series(training: Mapping[str, Any]) -> dict[str, Any] | None:
    """What ``train --curve`` draws from a training record's ``curve`` (``qroute.learning.curve``),
    as arrays; None for a record without one (a model trained before it was recorded).

    ``episodes``/``td``: the points from the reference episode on, each point's largest learned
    TD error divided by the reference's (1 at the reference); ``reference``: that episode, or None
    when no learned value ever changed; ``share_episodes``/``shares``: the share in % at every
    chunk's end (the chunks' own when every pair is measured; else the curve's sampled ones, which
    also has them at the first chunk's points); none when neither was measured; ``share_label``: what the share counts and on which pairs;
    ``unlearned_episodes``/``unlearned``: % of values still at the floor value at every point
    (trainings from the floor), else None."""
    curve = training.get("curve")
    if not isinstance(curve, Mapping) or not curve.get("points"):
        return None
    points = list(curve["points"])
    episodes = np.array([float(p["episode"]) for p in points])
    reference = curve.get("reference")
    if reference and float(reference["td_error"]) > 0:
        start = float(reference["episode"])
        later = episodes >= start
        td = np.array([float(p["td_error"]) for p in points])[later] / float(reference["td_error"])
        td_episodes = episodes[later]
        reference_episode: int | None = int(reference["episode"])
    else:
        td, td_episodes, reference_episode = np.zeros(0), np.zeros(0), None
    label = YARDSTICK_WORDS.get(str(curve.get("yardstick")), YARDSTICK_WORDS["shortest"])
    sample = curve.get("sample")
    if sample:  # the chunks hold no share: the points do (at the chunks' ends, and in the first chunk)
        measured = [p for p in points if p.get("optimal_share") is not None]
        share_episodes = np.array([float(p["episode"]) for p in measured])
        shares = np.array([100.0 * float(p["optimal_share"]) for p in measured])
        goals = int(sample["goals"])
        label += f" (sampled {int(sample['pairs']):,} pairs: every start of {goals:,} goal{'s' if goals != 1 else ''})"
    else:  # every pair: the chunks' own shares
        history = [c for c in training.get("history") or [] if c.get("optimal_share") is not None]
        share_episodes = np.array([float(c["last"]) for c in history])
        shares = np.array([100.0 * float(c["optimal_share"]) for c in history])
        label += " (every trained pair)"
    unlearned = None
    if all("unlearned" in p for p in points):
        unlearned = 100.0 * np.array([float(p["unlearned"]) for p in points])
    return {
        "episodes": td_episodes,
        "td": td,
        "reference": reference_episode,
        "unlearned_episodes": episodes,
        "share_episodes": share_episodes,
        "shares": shares,
        "share_label": label,
        "unlearned": unlearned,
    }
