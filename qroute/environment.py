"""The learning environment: what a move pays, where it leads, and when values stay readable.

Two reward schemes, chosen per training (see ``choose_rewards``):

``destination-bonus`` (the seed's): every allowed move pays ``rewards.move`` (1). The destination
    has one more action, *stay*, that pays its goal reward (999, or its priority) and keeps the robot
    there, so its value is goal / (1 - gamma). Nothing is terminal; gamma must be below 1.
``living-penalty``: every move costs ``rewards.living_penalty`` times its distance; the move that
    arrives at the destination also pays the goal reward, and the destination is terminal (value 0
    from there on). With gamma = 1 a Q-value is exactly goal - distance-to-go, which float32 holds
    exactly for routes of millions of steps, so routes stay distinguishable at any warehouse size.

With slip P, a robot makes its chosen move with probability 1 - P, and otherwise one of the
location's other moves, uniformly (the chosen one when there is no other). It is paid for the move
it actually made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qroute.errors import OptionError
from qroute.layout import Layout

Q_DTYPE = np.float32
DEFAULT_GAMMA = {"destination-bonus": 0.75, "living-penalty": 1.0}
_MARGIN_ULPS = 64  # a gap between two route values must exceed this many float32 steps


@dataclass(frozen=True)
class Rewards:
    scheme: str
    gamma: float
    move: float
    goal: float
    living_penalty: float

    @property
    def terminal(self) -> bool:
        return self.scheme == "living-penalty"

    def as_dict(self) -> dict:
        return {"scheme": self.scheme, "gamma": self.gamma, "move": self.move, "goal": self.goal, "living_penalty": self.living_penalty}


def route_values(rewards: Rewards, hops: np.ndarray, goal: float | None = None) -> np.ndarray:
    """The value of a location ``hops`` unit moves from the destination, along the best route."""
    gamma, goal = rewards.gamma, rewards.goal if goal is None else goal
    hops = np.asarray(hops, dtype=np.float64)
    if gamma == 1.0:
        walked = hops
    else:
        walked = (1.0 - gamma**hops) / (1.0 - gamma)
    if rewards.scheme == "destination-bonus":
        return rewards.move * walked + gamma**hops * goal / (1.0 - gamma)
    arrival = np.where(hops > 0, gamma ** np.maximum(hops - 1, 0) * goal, 0.0)
    return -rewards.living_penalty * walked + arrival


def readable_hops(rewards: Rewards, limit: int = 10_000_000, goal: float | None = None) -> int:
    """The longest route, in hops, whose values float32 still tells apart from one hop more."""
    # Under living-penalty rewards the destination itself is terminal, so routes start at 1 hop.
    first = 1 if rewards.terminal else 0
    hops = np.arange(first, min(limit, 1 << 24) + 2, dtype=np.float64)
    values = route_values(rewards, hops, goal)
    stored = values.astype(Q_DTYPE).astype(np.float64)
    ulp = np.spacing(np.abs(values).astype(Q_DTYPE)).astype(np.float64)
    gap = stored[:-1] - stored[1:]
    bad = np.flatnonzero(~(gap > _MARGIN_ULPS * np.maximum(ulp[:-1], ulp[1:])))
    return int(bad[0]) + first - 1 if len(bad) else int(hops[-2])


def choose_rewards(layout: Layout, scheme: str | None, gamma: float | None, longest_route: int, goal: float) -> Rewards:
    """The reward scheme and discount to train with, refusing any that cannot tell routes apart.

    ``scheme`` None or "auto": living-penalty when the layout gives distances; otherwise the seed's
    destination-bonus if its values stay readable over ``longest_route`` hops at the chosen gamma,
    and living-penalty (gamma 1 unless given) if not. ``goal`` is the largest goal reward in use.
    """
    requested = scheme or layout.rewards["scheme"]
    params = dict(move=layout.rewards["move"], goal=goal, living_penalty=layout.rewards["living_penalty"])
    if requested == "auto":
        candidates = ["living-penalty"] if layout.weighted else ["destination-bonus", "living-penalty"]
    else:
        candidates = [requested]
    if requested == "destination-bonus" and layout.weighted:
        raise OptionError("destination-bonus rewards pay every move the same, so they would ignore this layout's distances; use --rewards living-penalty")
    for name in candidates:
        g = DEFAULT_GAMMA[name] if gamma is None else gamma
        if name == "destination-bonus" and g >= 1.0:
            if requested == "auto":
                continue
            raise OptionError("gamma = 1 makes destination-bonus values infinite (staying at the destination pays forever); use gamma below 1 or --rewards living-penalty")
        rewards = Rewards(name, g, **params)
        if readable_hops(rewards, longest_route + 1) >= longest_route:
            return rewards
    name = candidates[-1]
    g = DEFAULT_GAMMA[name] if gamma is None else gamma
    better = _gamma_that_works(Rewards(name, g, **params), longest_route)
    raise OptionError(
        f"gamma {g:g} with {name} rewards cannot tell routes apart beyond "
        f"{readable_hops(Rewards(name, g, **params), longest_route + 1)} hops in float32, and this layout's longest route is "
        f"{longest_route} hops; use {better}"
    )


def _gamma_that_works(rewards: Rewards, longest_route: int) -> str:
    if rewards.scheme == "living-penalty":
        return "--gamma 1 (the default for living-penalty rewards)"
    for g in (0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9999):
        trial = Rewards(rewards.scheme, g, rewards.move, rewards.goal, rewards.living_penalty)
        if readable_hops(trial, longest_route + 1) >= longest_route:
            return f"--gamma {g:g} or more, or --rewards living-penalty"
    return "--rewards living-penalty"


class Environment:
    """The MDP for one layout, one reward scheme and a set of goals, vectorised over the goals.

    Locations 0..N-1; an action at a location is one of its allowed moves (CSR move ids). ``goals``
    are the destinations being learned, one Q column each. Rewards: see the module docstring.
    """

    def __init__(self, layout: Layout, goals: np.ndarray, rewards: Rewards, slip: float):
        self.layout = layout
        self.moves = layout.move_table
        self.goals = np.asarray(goals, dtype=np.int64)
        self.rewards = rewards
        self.slip = slip
        self.gamma = Q_DTYPE(rewards.gamma)
        self.goal_column = np.full(layout.size, -1, dtype=np.int64)
        self.goal_column[self.goals] = np.arange(len(self.goals))
        self.goal_bonus = np.array([layout.goal_reward(g) for g in self.goals], dtype=Q_DTYPE)
        if rewards.terminal:
            self.move_reward = (-rewards.living_penalty * layout.distances).astype(Q_DTYPE)
        else:
            self.move_reward = np.full(layout.move_count, rewards.move, dtype=Q_DTYPE)
        self.sources = layout.sources
        # A location with no way out: worth nothing more (bonus) or less than any route (penalty).
        # Under the penalty, values of locations that cannot reach the goal are held at this floor
        # too, so they stay finite while gamma = 1 would push them down forever.
        worst = 1000.0 * float(np.abs(self.move_reward).sum() + np.abs(self.goal_bonus).sum() + 1.0)
        self.stuck_value = Q_DTYPE(0.0 if not rewards.terminal else -worst)

    @property
    def goal_count(self) -> int:
        return len(self.goals)

    def new_q(self, optimistic: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Initial Q-values: (M, G) for the moves and (G,) for staying at the destination.

        Zero, or ``optimistic``: for every goal, the most any route could be worth (arriving in one
        move of the shortest distance, or staying at the destination for ever).
        """
        m, g = self.layout.move_count, self.goal_count
        if not optimistic:
            return np.zeros((m, g), Q_DTYPE), np.zeros(g, Q_DTYPE)
        if self.rewards.terminal:
            best = self.goal_bonus + float(self.move_reward.max(initial=0.0))
            return np.broadcast_to(best, (m, g)).astype(Q_DTYPE), np.zeros(g, Q_DTYPE)
        best = np.maximum(self.goal_bonus, float(self.move_reward.max(initial=0.0))) / (1.0 - self.gamma)
        return np.broadcast_to(best, (m, g)).astype(Q_DTYPE), best.astype(Q_DTYPE)

    def values(self, q: np.ndarray, q_stay: np.ndarray) -> np.ndarray:
        """V(s) = max_a Q(s, a) for every location and goal, (N, G)."""
        v = self.moves.reduce(q, np.maximum, self.stuck_value)
        self.settle_goals(v, q_stay)
        return v

    def settle_goals(self, v: np.ndarray, q_stay: np.ndarray) -> None:
        """Give each goal its own value at its destination: 0 if terminal, else at least staying."""
        at_goal = (self.goals, np.arange(self.goal_count))
        if self.rewards.terminal:
            v[at_goal] = 0.0
        else:
            v[at_goal] = np.maximum(v[at_goal], q_stay)

    def executed(self, moves: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The moves robots actually make when they choose ``moves``, under slip."""
        if self.slip <= 0.0:
            return moves
        src = self.sources[moves]
        degree = self.moves.degrees[src]
        slipped = (rng.random(len(moves)) < self.slip) & (degree > 1)
        other = (rng.random(len(moves)) * np.maximum(degree - 1, 1)).astype(np.int64)
        own = moves - self.layout.indptr[src]
        other += other >= own  # skip the chosen move
        return np.where(slipped, self.layout.indptr[src] + other, moves)

    def td_targets(self, executed: np.ndarray, next_values: np.ndarray) -> np.ndarray:
        """R + gamma * V(s') for each executed move and every goal, (len(executed), G).

        Works in place: ``next_values`` (a fresh array from the caller) becomes the result."""
        target = next_values
        if self.gamma != 1.0:
            target *= self.gamma
        target += self.move_reward[executed][:, None]
        if self.rewards.terminal:
            arrived_at = self.layout.targets[executed]
            column = self.goal_column[arrived_at]
            rows = np.flatnonzero(column >= 0)
            target[rows, column[rows]] += self.goal_bonus[column[rows]]
        return target

    def stay_targets(self, v: np.ndarray) -> np.ndarray:
        """Targets for the destination's stay action (destination-bonus only)."""
        return self.goal_bonus + self.gamma * v[self.goals, np.arange(self.goal_count)]

    def reward_table(self, goal: int) -> tuple[np.ndarray, float | None]:
        """The reward of every move when heading to ``goal``, and of staying there (or None)."""
        reward = self.move_reward.astype(np.float64)
        if self.rewards.terminal:
            reward = reward + np.where(self.layout.targets == goal, self.layout.goal_reward(goal), 0.0)
            return reward, None
        return reward, self.layout.goal_reward(goal)
