"""Each goal's ranking of locations, read from the model's learned values (no search of its own).

For a goal, a robot standing at ``v`` prefers the candidate next location ``u`` (one of ``v``'s
moves, or ``v`` itself) with the highest learned value V(u) = max_a Q(u, a) for that goal. Far
from a goal, float32 values can tie (a discount that has underflowed, a plateau that training left
flat); such ties are broken by the length of the greedy policy's walk from ``u`` to the goal (the
moves the learned values themselves choose), then, inside the planner, by the seeded generator.

``Guidance.rank(goal)`` is that order as one int32 per location: 0 at the best location (the goal),
equal numbers for true ties, larger for worse. Only the goal's own Q row is read, once, and kept:
a lifelong run (issue 20) asks for new goals as tasks arrive.
"""

from __future__ import annotations

import numpy as np

from qroute.mdp.environment import Environment

UNREACHED = np.iinfo(np.int32).max // 4  # greedy walk that never arrives


CHUNK_BYTES = 64 << 20  # Q-values read at a time when building many goals' ranks


class Guidance:
    def __init__(self, model):
        self.model = model
        self.layout = model.layout
        self._ranks: dict[int, np.ndarray] = {}
        self._steps: dict[int, np.ndarray] = {}

    def rank(self, goal: int) -> np.ndarray:
        """(N,) int32: the goal's order of locations, smaller is better (raises the untrained-goal advice)."""
        if goal not in self._ranks:
            self.prepare([goal])
        return self._ranks[goal]

    def steps(self, goal: int) -> np.ndarray:
        """(N,) int64: moves of the greedy learned walk to the goal (UNREACHED where it never arrives)."""
        self.rank(goal)
        return self._steps[goal]

    def table(self, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ranks of these goals stacked, (G, N) int32, and each given goal's row in it."""
        distinct, column = np.unique(np.asarray(goals, dtype=np.int64), return_inverse=True)
        self.prepare(distinct.tolist())
        return np.stack([self._ranks[int(g)] for g in distinct]), column.reshape(-1)

    def prepare(self, goals: list[int]) -> None:
        """Read and rank these goals (those not yet known), a chunk of goals' Q rows at a time."""
        model = self.model
        missing = [g for g in dict.fromkeys(int(g) for g in goals) if g not in self._ranks]
        columns = [model.column(g) for g in missing]  # the "untrained goal" advice first, as route gives it
        chunk = max(1, CHUNK_BYTES // max(1, 4 * self.layout.move_count))
        for first in range(0, len(missing), chunk):
            self._build(np.array(missing[first : first + chunk], dtype=np.int64), np.array(columns[first : first + chunk]))

    def _build(self, goals: np.ndarray, columns: np.ndarray) -> None:
        model, layout = self.model, self.layout
        n, k = layout.size, len(goals)
        q = model.q_columns(columns)
        env = Environment(layout, goals, model.rewards, model.slip)
        values = env.values(q, model.q_stay[columns]).astype(np.float64)
        values[~np.isfinite(values)] = -np.inf
        values[goals, np.arange(k)] = np.inf  # the goal is where the robot wants to be, whatever its stored value
        best = layout.move_table.best_moves(q)
        targets = np.append(layout.targets, -1)
        next_hops = np.ascontiguousarray(targets[best].T)  # (k, N): one row per goal
        steps = greedy_steps(next_hops, goals)
        vrank = dense_ranks(np.ascontiguousarray(-values.T))
        ranks = dense_ranks(vrank * (n + 1) + np.minimum(steps, n)).astype(np.int32)
        for i, g in enumerate(goals.tolist()):
            self._ranks[g] = ranks[i]
            self._steps[g] = steps[i]


def dense_ranks(keys: np.ndarray) -> np.ndarray:
    """Per row, 0 for the smallest key, equal keys equal ranks, 1 more for each larger key."""
    order = np.argsort(keys, axis=1)
    ordered = np.take_along_axis(keys, order, axis=1)
    new = np.ones(keys.shape, dtype=np.int64)
    new[:, 0] = 0
    new[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    ranks = np.empty(keys.shape, dtype=np.int64)
    np.put_along_axis(ranks, order, np.cumsum(new, axis=1), axis=1)
    return ranks


def greedy_steps(next_hops: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(G, N) moves of the greedy walk from every location to each goal (``next_hops`` (G, N),
    -1 where stuck), UNREACHED where it never arrives (stuck or in a loop): pointer doubling."""
    k, n = next_hops.shape
    rows = np.arange(k)
    jump = np.full((k, n + 1), n, dtype=np.int64)  # column n: a sink for stuck walks
    jump[:, :n] = next_hops
    jump[jump < 0] = n
    jump[rows, goals] = goals
    cost = np.ones((k, n + 1), dtype=np.int64)
    cost[rows, goals] = 0
    cost[:, n] = 0
    base = (rows * (n + 1))[:, None]
    for _ in range(max(1, int(n).bit_length() + 1)):
        flat = (jump + base).ravel()
        cost = cost + cost.ravel()[flat].reshape(k, n + 1)
        jump = jump.ravel()[flat].reshape(k, n + 1)
        np.minimum(cost, UNREACHED, out=cost)
    return np.where(jump[:, :n] == goals[:, None], cost[:, :n], UNREACHED)
