"""Monte Carlo: simulated trips under slip, and values estimated from logged trips.

A trip is a robot following the model's greedy policy from a start until it arrives at the goal,
falls into a hazard, or reaches a step cap, slipping as the model's slip says. Its log has one row per move made:
``trip,location,reward``, the reward being what the robot received on leaving that location.
Under living-penalty rewards that is minus the move's cost, plus the goal reward on the arriving
move; under destination-bonus rewards, the move reward (the stay at the destination is not part of
a trip).

Monte Carlo prediction turns such a log into values: the value of a location is the average
return G_t = r_t + gamma * G_{t+1} observed after visiting it, over its first visit in each trip
(first-visit) or over every visit (every-visit).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from qroute.errors import InputError, OptionError, shown
from qroute.model.trained import Model
from qroute.routing.pairs import csv_records

LOG_COLUMNS = ("trip", "location", "reward")


@dataclass(frozen=True)
class TripStats:
    trips: int
    success_rate: float  # share of trips that arrived within the step cap
    mean_steps: float  # over all trips; a trip that did not arrive counts the steps it made
    p95_steps: float
    mean_return: float  # discounted with the model's gamma
    hazard_rate: float = 0.0  # share of trips that ended in a hazard


@dataclass(frozen=True)
class Trips:
    stats: TripStats
    visits: np.ndarray  # (N,) int64: how often a trip was at each location (every location
    # left, and the goal once per trip that arrived)


TRIPS_PER_BATCH = 1 << 16  # trips stepped together; the log of one batch is what is held in memory
MAX_TRIPS = 1_000_000_000

LogRows = Callable[[np.ndarray, np.ndarray, np.ndarray], None]


def run_trips(
    model: Model, start: int, goal: int, trips: int, rng: np.random.Generator, max_steps: int, log: LogRows | None = None
) -> Trips:
    """Run ``trips`` trips, a batch of them at a time as numpy arrays, each step one move of every
    trip still going. ``log(trip, location, reward)`` receives each batch's moves, trip by trip
    (trip numbers 1-based), in order; nothing is kept when there is no log. Memory is bounded by one
    batch whatever ``trips`` is; the batches use one generator in turn, so the figures do not
    depend on whether a log is written."""
    if trips < 1:
        raise OptionError(f"--trips must be at least 1, got {trips}")
    if trips > MAX_TRIPS:
        raise OptionError(f"--trips must be at most {MAX_TRIPS:,}, got {trips:,}")
    layout = model.layout
    env = model.environment
    column = model.column(goal)
    best = model.best_moves_for(column)  # reads this goal only
    bonus = float(env.goal_bonus[column]) if env.rewards.terminal else 0.0
    arrived = in_hazard = 0
    total_return = 0.0
    step_counts: dict[int, int] = {}
    visits = np.zeros(layout.size, dtype=np.int64)
    for first in range(0, trips, TRIPS_PER_BATCH):
        size = min(TRIPS_PER_BATCH, trips - first)
        here = np.full(size, start, dtype=np.int64)
        going = np.full(size, start != goal)
        steps = np.zeros(size, dtype=np.int64)
        returns = np.zeros(size)
        discount = np.ones(size)
        logged: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for _ in range(max_steps):
            ids = np.flatnonzero(going)
            if not len(ids):
                break
            chosen = best[here[ids]]
            stuck = chosen < 0
            if stuck.any():  # no move out of here: the trip cannot go on
                going[ids[stuck]] = False
                ids, chosen = ids[~stuck], chosen[~stuck]
                if not len(ids):
                    break
            made = env.executed(chosen, rng)
            arrived_at = layout.targets[made]
            reward = env.move_reward[made].astype(np.float64) + np.where(arrived_at == goal, bonus, 0.0)
            if len(env.hazards):
                reward += env.hazard_reward[arrived_at]
            np.add.at(visits, here[ids], 1)
            if log is not None:
                logged.append((ids, here[ids].copy(), reward))
            returns[ids] += discount[ids] * reward
            discount[ids] *= env.rewards.gamma
            steps[ids] += 1
            here[ids] = arrived_at
            going[ids] = arrived_at != goal
        if len(env.hazards):
            in_hazard += int(np.isin(here, env.hazards).sum())
        arrived_now = int((here == goal).sum())
        arrived += arrived_now
        visits[goal] += arrived_now
        total_return += float(returns.sum())
        values, counts = np.unique(steps, return_counts=True)
        for v, c in zip(values.tolist(), counts.tolist()):
            step_counts[v] = step_counts.get(v, 0) + c
        if log is not None and logged:
            trip = np.concatenate([t for t, _, _ in logged])
            order = np.argsort(trip, kind="stable")  # steps were logged in time order: keep it per trip
            log(
                trip[order] + first + 1,
                np.concatenate([loc for _, loc, _ in logged])[order],
                np.concatenate([r for _, _, r in logged])[order],
            )
    lengths = np.array(sorted(step_counts), dtype=np.float64)
    counts = np.array([step_counts[v] for v in sorted(step_counts)], dtype=np.int64)
    return Trips(
        TripStats(
            trips=trips,
            success_rate=arrived / trips,
            mean_steps=float((lengths * counts).sum() / trips),
            p95_steps=_percentile(lengths, counts, 95.0),
            mean_return=total_return / trips,
            hazard_rate=in_hazard / trips,
        ),
        visits,
    )


def _percentile(values: np.ndarray, counts: np.ndarray, q: float) -> float:
    """``np.percentile`` (linear interpolation) of the sample that holds ``counts[i]`` of ``values[i]``."""
    n = int(counts.sum())
    position = q / 100.0 * (n - 1)
    below = int(np.floor(position))
    ends = np.cumsum(counts)  # the sample's sorted order: values[i] fills ranks ends[i-1] .. ends[i]-1
    low = values[np.searchsorted(ends, below, side="right")]
    high = values[np.searchsorted(ends, min(below + 1, n - 1), side="right")]
    return float(low + (position - below) * (high - low))


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LocationValue:
    location: str
    value: float
    visits: int


def read_trip_log(text: str, source: str) -> Iterator[tuple[str, list[tuple[str, float]]]]:
    """The trips of a ``trip,location,reward`` log, in order, each as (trip, [(location, reward)]).

    The log is CSV as ``simulate --log`` writes it: a quoted field may hold commas, quotes and line
    breaks, so any location name reads back; line numbers in messages count ``\\n`` only."""
    rows = csv_records(text, ",", source)
    header = next(rows, None)
    if header is None:
        raise InputError(f"{source}: the trip log is empty")
    if [h.strip().lstrip("\ufeff") for h in header[1]] != list(LOG_COLUMNS):
        raise InputError(f"{source}:{header[0]}: expected the header '{','.join(LOG_COLUMNS)}', got {shown(','.join(header[1]))}")
    seen: set[str] = set()
    current: str | None = None
    moves: list[tuple[str, float]] = []
    any_row = False
    for number, fields in rows:
        if len(fields) != 3:
            raise InputError(f"{source}:{number}: expected 3 fields (trip,location,reward), got {len(fields)}: {shown(','.join(fields))}")
        trip, location, text_reward = fields[0].strip(), fields[1], fields[2].strip()
        try:
            reward = float(text_reward)
        except ValueError:
            raise InputError(f"{source}:{number}: reward {shown(text_reward)} is not a number") from None
        if not math.isfinite(reward):
            raise InputError(f"{source}:{number}: reward {shown(text_reward)} is not a finite number")
        if not trip or not location:
            raise InputError(f"{source}:{number}: the trip and the location must not be empty")
        if trip != current:
            if trip in seen:
                raise InputError(
                    f"{source}:{number}: trip {shown(trip)} goes on after another trip started; a trip's rows must be together"
                )
            if current is not None:
                yield current, moves
            seen.add(trip)
            current, moves = trip, []
        moves.append((location, reward))
        any_row = True
    if not any_row:
        raise InputError(f"{source}: the trip log has a header but no trips")
    yield current, moves  # type: ignore[misc]


def monte_carlo_values(trips: Iterable[tuple[str, list[tuple[str, float]]]], gamma: float, first_visit: bool) -> list[LocationValue]:
    """Each location's mean return after visiting it (first visit per trip, or every visit)."""
    totals: dict[str, float] = {}
    counts: dict[str, int] = {}
    for _, moves in trips:
        returns = [0.0] * len(moves)
        following = 0.0
        for t in range(len(moves) - 1, -1, -1):
            following = moves[t][1] + gamma * following
            returns[t] = following
        counted: set[str] = set()
        for (location, _), g in zip(moves, returns):
            if first_visit and location in counted:
                continue
            counted.add(location)
            totals[location] = totals.get(location, 0.0) + g
            counts[location] = counts.get(location, 0) + 1
    return [LocationValue(loc, totals[loc] / counts[loc], counts[loc]) for loc in totals]
