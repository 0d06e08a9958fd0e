"""Reading routes out of a trained model: follow the greedy policy, never loop, never hang.

From the start, the robot takes the allowed move with the highest Q-value for the goal, until it
arrives. Only allowed moves are candidates, so a route cannot jump through a wall. A route visits a
location at most once: the first repeat (or more steps than the layout has locations) ends the
walk with an error that suggests more training. A goal the layout cannot reach at all is refused
as unreachable instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qroute.errors import RouteError
from qroute.mdp.exact import shortest_distances
from qroute.model.advice import more_episodes, retrain_command
from qroute.model.trained import Model


@dataclass(frozen=True)
class Route:
    start: int
    goal: int
    via: tuple[int, ...]
    stops: tuple[int, ...]
    distance: float

    @property
    def hops(self) -> int:
        return len(self.stops) - 1


def plan_route(model: Model, start: int, goal: int, via: tuple[int, ...] = ()) -> Route:
    """The learned route from ``start`` through each of ``via`` in order to ``goal``."""
    stops = [start]
    for leg_goal in (*via, goal):
        stops.extend(_leg(model, stops[-1], leg_goal)[1:])
    return Route(start, goal, tuple(via), tuple(stops), _distance(model, stops))


def _leg(model: Model, start: int, goal: int) -> list[int]:
    column = model.column(goal)
    next_hops = model.next_hops_for(column)
    path = [start]
    seen = {start}
    here = start
    while here != goal:
        here = int(next_hops[here])
        if here < 0 or here in seen:
            raise _failure(model, start, goal, path)
        path.append(here)
        seen.add(here)
    return path


def _failure(model: Model, start: int, goal: int, path: list[int]) -> RouteError:
    names = model.layout.names
    reachable = np.isfinite(shortest_distances(model.layout, np.array([goal]), hops=True)[start, 0])
    if not reachable:
        return RouteError(
            f"no route from {names[start]} to {names[goal]}: {names[goal]} cannot be reached from {names[start]} in this layout"
        )
    episodes = model.training.get("episodes")
    more = f" (it ran {episodes} episodes)" if episodes else ""
    return RouteError(
        f"the learned route from {names[start]} to {names[goal]} goes round in a loop at {names[path[-1]]} "
        f"after {len(path) - 1} moves: the model is under-trained{more}; train again with more episodes: "
        + retrain_command(model, episodes=more_episodes(model))
    )


def _distance(model: Model, stops: list[int]) -> float:
    layout = model.layout
    total = 0.0
    for a, b in zip(stops, stops[1:]):
        moves = layout.moves_from(a)
        total += float(layout.distances[moves.start + int(np.flatnonzero(layout.targets[moves.start : moves.stop] == b)[0])])
    return total


def plan_routes(model: Model, pairs: list[tuple[int, int]]) -> list[Route | RouteError]:
    """Many routes at once: all walkers step together as numpy arrays, each step taking the best of
    its location's moves for its goal (the first on a tie, as ``best_moves``). Only the goals the
    pairs name are read. Each entry is the route, or the error the single-route path would raise."""
    if not pairs:
        return []
    layout = model.layout
    starts = np.array([p[0] for p in pairs], dtype=np.int64)
    goals = np.array([p[1] for p in pairs], dtype=np.int64)
    columns = np.empty(len(pairs), dtype=np.int64)
    results: list[Route | RouteError | None] = [None] * len(pairs)
    for i, g in enumerate(goals.tolist()):
        try:
            columns[i] = model.column(g)
        except RouteError as exc:
            results[i] = exc
            columns[i] = -1
    needed, slot = np.unique(columns[columns >= 0], return_inverse=True)
    rows = np.ascontiguousarray(model.q_columns(needed).T).reshape(-1)  # the goals asked for only, row after row
    slots = np.full(len(pairs), -1, dtype=np.int64)
    slots[columns >= 0] = slot.reshape(-1)
    choose = _GreedyChoice(layout, rows)
    targets = layout.targets
    here = starts.astype(np.int32)
    distance = np.zeros(len(pairs))
    steps = [here.copy()]
    arrived_at = np.where(here == goals, 0, -1)
    going = np.flatnonzero((slots >= 0) & (arrived_at < 0))
    for step in range(1, layout.size):
        if not len(going):
            break
        move = choose(here[going], slots[going])
        stuck = move < 0
        going, move = going[~stuck], move[~stuck]
        here = here.copy()
        here[going] = targets[move]
        distance[going] += layout.distances[move]
        steps.append(here)
        arrived = here[going] == goals[going]
        arrived_at[going[arrived]] = step
        going = going[~arrived]
    walked = np.stack(steps, axis=1)  # (pairs, steps): each walk one contiguous row
    for i, last in enumerate(arrived_at.tolist()):
        if results[i] is not None:
            continue
        if last < 0:
            results[i] = _checked_single(model, int(starts[i]), int(goals[i]))
            continue
        stops = walked[i, : last + 1].tolist()  # the policy is deterministic: no repeats
        hops = len(stops) - 1
        results[i] = Route(int(starts[i]), int(goals[i]), (), tuple(stops), float(distance[i]) if layout.weighted else float(hops))
    return results  # type: ignore[return-value]


class _GreedyChoice:
    """The best move out of each walker's location for its goal, the first on a tie (as
    ``MoveTable.best_moves``), for walkers anywhere: ``rows`` holds the goals' Q rows one after
    another (k x M, flat), and a walker's slot says which row is its goal's. One gather per move
    slot of the layout's MoveTable (its dense slots for all walkers, its sparse ones for the few
    walkers at locations with that many moves)."""

    def __init__(self, layout, rows: np.ndarray):
        table = layout.move_table
        self.rows, self.move_count = rows, layout.move_count
        self.dense = table.dense
        self.sparse = []
        for owners, moves in table.sparse:
            position = np.full(layout.size, -1, dtype=np.int64)
            position[owners] = np.arange(len(owners))
            self.sparse.append((position, moves))
        self.stuck = np.diff(layout.indptr) == 0

    def __call__(self, locations: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(W,) move ids; -1 where the location has no move."""
        if not self.dense:
            return np.full(len(locations), -1, dtype=np.int64)
        base = slots * self.move_count
        best = self.dense[0][locations]
        value = self.rows[base + best]
        for moves in self.dense[1:]:
            candidate = moves[locations]
            candidate_value = self.rows[base + candidate]
            better = candidate_value > value
            value = np.where(better, candidate_value, value)
            best = np.where(better, candidate, best)
        for position, moves in self.sparse:
            at = position[locations]
            has = np.flatnonzero(at >= 0)
            candidate = moves[at[has]]
            candidate_value = self.rows[base[has] + candidate]
            better = candidate_value > value[has]
            value[has[better]] = candidate_value[better]
            best[has[better]] = candidate[better]
        return np.where(self.stuck[locations], -1, best)


def _checked_single(model: Model, start: int, goal: int) -> Route | RouteError:
    try:
        return plan_route(model, start, goal)
    except RouteError as exc:
        return exc


def arriving_next_hops(model: Model, goal: int) -> np.ndarray:
    """The learned next location from every location toward ``goal``, -1 where the layout gives no
    route to it at all (no next step worth showing). Reads this goal only."""
    next_hops = model.next_hops_for(model.column(goal))
    arrives = np.isfinite(shortest_distances(model.layout, np.array([goal]), hops=True)[:, 0])
    return np.where(arrives, next_hops, -1)
