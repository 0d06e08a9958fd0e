"""What a model says, per goal, as numpy arrays with the names of their rows (the Python API's
answers; ``trained.Model.q_table`` and ``Model.values`` make them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QTable:
    """A goal's learned Q-values: ``values[m]`` is the value of move ``m``, from ``names[sources[m]]``
    to ``names[targets[m]]`` (the layout's move order); ``stay`` the value of staying at the goal
    (None where arriving ends the trip). ``matrix()`` is the classic from x to table."""

    goal: str
    names: tuple[str, ...]
    sources: np.ndarray
    targets: np.ndarray
    values: np.ndarray
    stay: float | None

    def matrix(self) -> np.ndarray:
        """(N, N) float64: Q(from, to), NaN where no move goes from ``from`` to ``to``; the goal's
        stay on the diagonal. For layouts small enough to hold N x N numbers."""
        n = len(self.names)
        table = np.full((n, n), np.nan)
        table[self.sources, self.targets] = self.values
        if self.stay is not None:
            goal = self.names.index(self.goal)
            table[goal, goal] = self.stay
        return table


@dataclass(frozen=True)
class LocationValues:
    """V(s) = max_a Q(s, a) of every location for ``goal`` (what ``qroute show-values`` prints);
    NaN where the goal cannot be reached."""

    goal: str
    names: tuple[str, ...]
    values: np.ndarray

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])
