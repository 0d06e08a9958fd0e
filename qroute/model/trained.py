"""The trained model, and its file.

A model holds the Q-values (one per allowed move per trained goal), the layout (rebuilt from the
spec the file stores, so ``route`` needs no layout file), the reward scheme, the slip, the options
and seed, what the training did, and the qroute version that wrote it.

The Q-values are in memory after a training (``q``, moves x goals), or read from a model file one
goal at a time as they are asked for (``open_model``): ``q_column``, ``best_moves_for`` and
``next_hops_for`` read and check only that goal's row, so a route on a model of thousands of goals
reads one of them. ``q``, ``best_moves`` and ``next_hops`` give every goal at once, reading them
all. The file format is ``qroute.model.store``'s.
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path

import numpy as np

from qroute.errors import UntrainedGoalError
from qroute.layouts.layout import Layout
from qroute.mdp.environment import Environment, Rewards
from qroute.mdp.exact import shortest_distances
from qroute.model.location import MODEL_ENV, default_model_path  # noqa: F401 (part of this module's API)
from qroute.model.records import ModelOptions, TrainingRecord
from qroute.model.store import ModelFile, ModelTarget, ModelWriter, model_metadata
from qroute.model.values import LocationValues, QTable
from qroute.version import __version__

_CACHED_ROWS = 8  # rows of a file-backed model kept after reading (a route with stops reads a few)
_WRITE_CHUNK = 16 << 20  # bytes of rows handed to the writer at a time


class Model:
    def __init__(
        self,
        layout: Layout,
        goals: np.ndarray,
        q: np.ndarray | None,
        q_stay: np.ndarray,
        rewards: Rewards,
        slip: float,
        options: ModelOptions,
        training: TrainingRecord | None = None,
        version: str = __version__,
        source: ModelFile | None = None,
        environment: Environment | None = None,
    ):
        """``q``: (M, G) Q(s, move) for each goal (float32, or float64 as ``rewards.precision`` says),
        or None with ``source``, the open file
        whose rows are read as asked. ``q_stay``: (G,) Q(goal, stay), 0 under living-penalty rewards.
        ``environment``: the one the model was trained in, when it is not the one its goals alone
        make (a shard's check uses the floor value of the whole training)."""
        if q is None and source is None:
            raise ValueError("a model needs its Q-values or the file to read them from")
        self.layout = layout
        self.goals = np.asarray(goals, dtype=np.int64)
        self.q_stay = q_stay
        self.rewards = rewards
        self.slip = slip
        self.options = options  # what the user asked for: method, alpha, episodes, epsilon, seed, ...
        self.training: TrainingRecord = training if training is not None else {}  # what happened: episodes run, seconds, history
        self.version = version
        self.source = source
        self._q = q
        self._rows: dict[int, np.ndarray] = {}
        self._best: dict[int, np.ndarray] = {}
        self._environment = environment

    @property
    def environment(self) -> Environment:
        if self._environment is None:
            self._environment = Environment(self.layout, self.goals, self.rewards, self.slip)
        return self._environment

    @cached_property
    def _columns(self) -> dict[int, int]:
        return {int(g): i for i, g in enumerate(self.goals)}

    def column(self, goal: int) -> int:
        """The Q column of ``goal``, or an error that says how to train for it and keep the rest."""
        if goal not in self._columns:
            raise untrained_goal_error(self, goal)
        return self._columns[goal]

    # One goal at a time

    def q_column(self, column: int) -> np.ndarray:
        """Q(s, move) of every move for the goal in ``column``, (M,) float32."""
        if self._q is not None:
            return self._q[:, column]
        row = self._rows.get(column)
        if row is None:
            assert self.source is not None  # without its Q-values a model has its file (__init__)
            row = self.source.read_rows([column])[0]
            if len(self._rows) >= _CACHED_ROWS:
                self._rows.pop(next(iter(self._rows)))
            self._rows[column] = row
        return row

    def q_columns(self, columns) -> np.ndarray:
        """The Q-values of these goal columns, (M, k), as ``q[:, columns]`` (reading only those)."""
        columns = np.asarray(columns, dtype=np.int64).reshape(-1)
        if self._q is not None:
            return self._q[:, columns]
        assert self.source is not None  # without its Q-values a model has its file (__init__)
        return self.source.read_rows(columns).T

    def best_moves_for(self, column: int) -> np.ndarray:
        """The greedy move from every location toward the goal in ``column``, (N,); -1 at the goal
        (where the route ends) and where there is no move."""
        if "best_moves" in self.__dict__:
            return self.best_moves[:, column]
        best = self._best.get(column)
        if best is None:
            best = self.layout.move_table.best_moves(self.q_column(column))
            best[self.goals[column]] = -1
            if len(self._best) >= _CACHED_ROWS:
                self._best.pop(next(iter(self._best)))
            self._best[column] = best
        return best

    def next_hops_for(self, column: int) -> np.ndarray:
        """Where the greedy policy goes next from every location, (N,); the goal maps to itself, -1 where stuck."""
        targets = np.append(self.layout.targets, -1)  # best == -1 (no move) reads the -1 at the end
        nxt = targets[self.best_moves_for(column)]
        nxt[self.goals[column]] = self.goals[column]
        return nxt

    # Every goal at once

    @property
    def q(self) -> np.ndarray:
        """Q(s, move) for every goal, (M, G) float32 (a file-backed model reads and checks every row)."""
        if self._q is None:
            assert self.source is not None  # without its Q-values a model has its file (__init__)
            self._q = self.source.read_all().T
            self._rows.clear()
        return self._q

    @cached_property
    def best_moves(self) -> np.ndarray:
        """The greedy move from every location for every goal, (N, G); -1 where none."""
        best = self.layout.move_table.best_moves(self.q)
        best[self.goals, np.arange(len(self.goals))] = -1  # at the destination the route ends
        return best

    @cached_property
    def next_hops(self) -> np.ndarray:
        """Where the greedy policy goes next, (N, G); the goal maps to itself, -1 where stuck."""
        best = self.best_moves
        targets = np.append(self.layout.targets, -1)
        nxt = targets[best]
        nxt[self.goals, np.arange(len(self.goals))] = self.goals
        return nxt

    def verify(self) -> None:
        """Check every goal's row now, keeping none (a file-backed model), so that a command that
        goes through all goals fails before it prints anything rather than halfway."""
        if self._q is None:
            assert self.source is not None  # without its Q-values a model has its file (__init__)
            self.source.verify()

    def close(self) -> None:
        """Close the file a file-backed model reads from (what was read stays usable)."""
        if self.source is not None:
            self.source.close()

    def __enter__(self) -> Model:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # The Python API (``qroute.open_model``, ``qroute.train``): names in, arrays with names out.

    @property
    def goal_names(self) -> list[str]:
        """The trained goals, by name."""
        return [self.layout.names[g] for g in self.goals.tolist()]

    def q_table(self, goal: str) -> QTable:
        """The learned Q-values of ``goal`` (a location name), move by move; ``.matrix()`` gives the
        from x to table. An untrained goal raises ``UnknownLocationError`` with the advice ``route`` gives."""
        return q_table(self, self.layout.index(goal))

    def values(self, goal: str) -> LocationValues:
        """V(s) = max_a Q(s, a) of every location for ``goal``, as ``qroute show-values`` prints it."""
        target = self.layout.index(goal)
        return LocationValues(goal, tuple(self.layout.names), goal_values(self, target))

    def save(self, path: str | os.PathLike) -> Path:
        """Save to ``path`` (checked first as ``--model`` is: only a qroute model or nothing is replaced)."""
        return save_model(self, path)


# ----------------------------------------------------------------------------------------------


def untrained_goal_message(model: Model, goal: int) -> str:
    """What a user asking for an untrained goal needs: which goals there are, and the command that
    trains this one without dropping them or any other option the model was trained with."""
    return str(untrained_goal_error(model, goal))


def untrained_goal_error(model: Model, goal: int) -> UntrainedGoalError:
    from qroute.model.advice import ADVISED_GOALS, retrain_command

    names = model.layout.names
    trained = [names[g] for g in model.goals.tolist()]
    listed = ", ".join(trained[:ADVISED_GOALS]) + (f" and {len(trained) - ADVISED_GOALS:,} more" if len(trained) > ADVISED_GOALS else "")
    what = f"the model was not trained for goal '{names[goal]}' (trained: {listed})"
    return UntrainedGoalError(what, f"to keep those and add it: {retrain_command(model, add_goals=[names[goal]])}")


def open_model(path: str | os.PathLike) -> Model:
    """The model at ``path``, checked, its Q-values read one goal at a time as they are asked for.
    A missing, corrupt, truncated, altered or foreign file is refused with one line (ModelError)."""
    source = ModelFile(path)
    return Model(
        source.layout,
        source.goals,
        None,
        source.q_stay,
        source.rewards,
        source.slip,
        source.options,
        source.training,
        source.version,
        source=source,
    )


def load_model(path: str | os.PathLike) -> Model:
    """The model at ``path`` with every goal read and checked now (for ``check``, which needs them all)."""
    model = open_model(path)
    model.q  # noqa: B018 (reads every row)
    model.close()
    return model


def save_model(model: Model, path: str | os.PathLike | ModelTarget) -> Path:
    """Write ``model`` to ``path`` atomically, a few goals at a time (``qroute.model.store.ModelWriter``).

    ``path`` may be a ``ModelTarget`` from ``qroute.model.store.model_target``, which says whether the
    model was saved if the write is interrupted, and whether folders may be created."""
    meta = model_metadata(model.layout, model.rewards, model.slip, model.options, model.training)
    goals = len(model.goals)
    step = max(1, _WRITE_CHUNK // max(1, model.layout.move_count * np.dtype(model.rewards.dtype).itemsize))
    with ModelWriter(path, meta, model.goals, model.layout.move_count, layout=model.layout) as writer:
        for first in range(0, goals, step):
            stop = min(first + step, goals)
            rows = model.q[:, first:stop].T if model.source is None else model.q_columns(np.arange(first, stop)).T
            writer.write(rows, model.q_stay[first:stop])
    return writer.target.path


# ----------------------------------------------------------------------------------------------
# What a model says a location is worth


def q_table(model: Model, goal: int) -> QTable:
    """The learned Q-values of one goal (reads that goal only)."""
    column = model.column(goal)
    layout = model.layout
    stay = None if model.rewards.terminal else float(model.q_stay[column])
    return QTable(
        layout.names[goal],
        tuple(layout.names),
        layout.sources.copy(),
        layout.targets.copy(),
        model.q_column(column).astype(np.float64),
        stay,
    )


def reaches(layout: Layout, goal: int) -> np.ndarray:
    """(N,) bool: which locations have a route to ``goal``."""
    return np.isfinite(shortest_distances(layout, np.array([goal]), hops=True)[:, 0])


def location_values(model: Model, goal: int) -> np.ndarray:
    """(N,) float64: V(s) for ``goal`` at every location, NaN where the goal cannot be reached."""
    column = model.column(goal)
    env = Environment(model.layout, model.goals[[column]], model.rewards, model.slip)
    values = env.values(model.q_column(column)[:, None], model.q_stay[[column]])[:, 0].astype(np.float64)  # this goal only
    values[~reaches(model.layout, goal)] = np.nan
    return values


def goal_values(model: Model, goal: int) -> np.ndarray:
    """(N,) float64: what ``qroute show-values`` prints: ``location_values`` with hazards worth 0
    (terminal, like the goal: nothing more is earned after arriving)."""
    values = location_values(model, goal)
    values[list(model.layout.hazards)] = 0.0
    return values
