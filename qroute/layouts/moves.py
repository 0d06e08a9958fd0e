"""Per-location reductions over a layout's moves, vectorised over goals.

Q-values are stored one row per move and one column per goal, shape ``(M, G)``. Many steps need a
reduction over the moves of each location, for every goal at once: the value of a location is the
max of its moves' Q-values, an exact solver takes the min, a greedy policy the argmax.

``MoveTable`` works by *slot*: slot j holds the j-th move of every location. A location with
fewer moves repeats its first move in the slots it lacks, which changes no max, min or argmax, so
each slot is one whole-array gather. Slots that few locations reach (a hub with many more moves
than the rest) are done for just those locations, so the cost stays O(M x G) whatever the degrees.
"""

from __future__ import annotations

from typing import cast

import numpy as np


class MoveTable:
    """Reductions over the moves of every location, or (``locations``) of just those, in that order."""

    def __init__(self, indptr: np.ndarray, locations: np.ndarray | None = None, all_degrees: np.ndarray | None = None):
        self.move_count = int(indptr[-1])
        self.indptr = indptr
        if all_degrees is None:  # (callers that build many tables pass one shared array)
            all_degrees = np.diff(indptr)
        starts = indptr[:-1] if locations is None else indptr[locations]
        degrees = all_degrees if locations is None else all_degrees[locations]
        self.size = len(degrees)
        self.degrees = all_degrees
        self.stuck = np.flatnonzero(degrees == 0)  # locations with no move out
        first = np.where(degrees > 0, starts, 0)
        self.dense: list[np.ndarray] = []  # move id per location, padded
        self.sparse: list[tuple[np.ndarray, np.ndarray]] = []  # (locations, their j-th move)
        for j in range(int(degrees.max(initial=0))):
            has = degrees > j
            if j == 0 or has.mean() >= 0.25:  # slot 0 dense: every reduction starts from a full array
                self.dense.append(np.where(has, starts + j, first))
            else:
                rows = np.flatnonzero(has)
                self.sparse.append((rows, starts[rows] + j))

    def reduce(self, per_move: np.ndarray, ufunc: np.ufunc, empty: float | np.generic) -> np.ndarray:
        """``ufunc``-reduce ``per_move`` (M, ...) over each location's moves, for an idempotent
        ``ufunc`` (maximum, minimum, logical_or); ``empty`` for locations without moves."""
        if not self.dense:
            return np.full((self.size,) + per_move.shape[1:], empty, dtype=per_move.dtype)
        out = per_move[self.dense[0]]
        for moves in self.dense[1:]:
            ufunc(out, per_move[moves], out=out)
        for rows, moves in self.sparse:
            out[rows] = ufunc(out[rows], per_move[moves])
        if len(self.stuck):
            out[self.stuck] = empty
        return out

    def total(self, per_move: np.ndarray) -> np.ndarray:
        """Sum ``per_move`` (M, ...) over each location's moves."""
        out = np.zeros((self.size,) + per_move.shape[1:], dtype=per_move.dtype)
        has_moves = self.degrees > 0
        if self.move_count:
            sums = np.add.reduceat(per_move, self.indptr[:-1][has_moves], axis=0)
            out[has_moves] = sums
        return out

    def best_moves(self, per_move: np.ndarray) -> np.ndarray:
        """For every location and goal, the move with the highest value (first on a tie); -1 if none."""
        shape = (self.size,) + per_move.shape[1:]
        if not self.dense:
            return np.full(shape, -1, dtype=np.int64)
        best_value = per_move[self.dense[0]]
        best_move = np.broadcast_to(self.dense[0].reshape((-1,) + (1,) * (per_move.ndim - 1)), shape).copy()
        for moves in self.dense[1:]:
            candidate = per_move[moves]
            better = candidate > best_value
            np.copyto(best_value, candidate, where=better)
            np.copyto(best_move, moves.reshape((-1,) + (1,) * (per_move.ndim - 1)), where=better)
        for rows, moves in self.sparse:
            candidate = per_move[moves]
            better = candidate > best_value[rows]
            best_value[rows] = np.where(better, candidate, best_value[rows])
            best_move[rows] = np.where(better, moves.reshape((-1,) + (1,) * (per_move.ndim - 1)), best_move[rows])
        if len(self.stuck):
            best_move[self.stuck] = -1
        return best_move

    def is_greedy(self, per_move: np.ndarray, location_best: np.ndarray) -> np.ndarray:
        """Which moves are the best of their location for at least one goal: (M,) bool."""
        sources = np.repeat(np.arange(self.size), self.degrees)
        return cast(np.ndarray, (per_move >= location_best[sources]).any(axis=1))  # numpy's stubs allow a scalar
