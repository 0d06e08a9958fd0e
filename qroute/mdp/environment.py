"""The learning environment: what a move pays, where it leads, and when values stay readable.

Two reward schemes, chosen per training (see ``qroute.mdp.precision.choose_representation``):

``destination-bonus`` (the seed's): every allowed move pays ``rewards.move`` (1). The destination
    has one more action, *stay*, that pays its goal reward (999, or its priority) and keeps the robot
    there, so its value is goal / (1 - gamma). Nothing is terminal; gamma must be below 1.
``living-penalty``: every move costs ``rewards.living_penalty`` times its distance; the move that
    arrives at the destination also pays the goal reward, and the destination is terminal (value 0
    from there on). With gamma = 1 a Q-value is exactly goal - distance-to-go, which float32 holds
    exactly for routes of millions of steps, so routes stay distinguishable at any warehouse size.

With slip P, a robot makes its chosen move with probability 1 - P, and otherwise one of the
location's other moves, uniformly (the chosen one when there is no other): ``slip_to: others``. On
compass grids ``slip_to: sides`` (their default) turns a slipping robot to each perpendicular
heading with P / 2 instead (Russell & Norvig's and FrozenLake's model). It is paid for the move it
actually made. Hazard cells end a trip for every goal: arriving pays the hazard's reward (plus the
move's cost) and the hazard is worth 0 from there on.

Q-values are float32 (``Q_DTYPE``), or float64 where float32 cannot hold or tell apart a
training's values (``Rewards.precision``, chosen by ``qroute.mdp.precision.choose_representation``:
values beyond float32's range, a move too cheap to tell routes apart at the largest route value, on
8-connected grids the smallest difference between two octile route lengths, and a gamma whose
route values come within 64 steps of each other, ``readable_hops``). A training that neither can
hold is refused there, naming the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qroute.layouts.layout import Layout

Q_DTYPE = np.float32  # the default precision; float64 where float32 cannot hold a training (``qroute.mdp.precision``)
PRECISIONS: dict[str, type[np.floating]] = {"float32": np.float32, "float64": np.float64}
DEFAULT_GAMMA = {"destination-bonus": 0.75, "living-penalty": 1.0}
MARGIN_ULPS = 64  # a gap between two route values must exceed this many steps of the Q-values' precision


@dataclass(frozen=True)
class Rewards:
    scheme: str
    gamma: float
    move: float
    goal: float
    living_penalty: float
    precision: str = "float32"  # the Q-values' dtype: "float32", or "float64" where float32 cannot hold the training

    @property
    def terminal(self) -> bool:
        return self.scheme == "living-penalty"

    @property
    def dtype(self) -> type[np.floating]:
        return PRECISIONS[self.precision]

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
    """The longest route, in hops, whose values the Q-values' precision (float32, or float64)
    still tells apart from one hop more."""
    # Under living-penalty rewards the destination itself is terminal, so routes start at 1 hop.
    first = 1 if rewards.terminal else 0
    hops = np.arange(first, min(limit, 1 << 24) + 2, dtype=np.float64)
    values = route_values(rewards, hops, goal)
    dtype = rewards.dtype
    stored = values.astype(dtype).astype(np.float64)
    ulp = np.spacing(np.abs(values).astype(dtype)).astype(np.float64)
    gap = stored[:-1] - stored[1:]
    bad = np.flatnonzero(~(gap > MARGIN_ULPS * np.maximum(ulp[:-1], ulp[1:])))
    return int(bad[0]) + first - 1 if len(bad) else int(hops[-2])


F32_MAX = float(np.finfo(Q_DTYPE).max)
FLOOR_FACTOR = 1000.0  # the floor value lies this many times all moves' costs and goal rewards below 0


def floor_value(terminal: bool, move_costs: float, goal_rewards: float) -> float:
    """The value of a location that cannot reach the goal, or whose route is not known yet.

    Under the living penalty: far below any route's value (``move_costs`` and ``goal_rewards`` are
    the sums of their absolute values); under destination-bonus rewards nothing is lost: 0."""
    return 0.0 if not terminal else -FLOOR_FACTOR * (move_costs + goal_rewards + 1.0)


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
        self.dtype = dtype = rewards.dtype  # float32, or float64 where float32 cannot hold the training
        self.gamma = dtype(rewards.gamma)
        self.goal_column = np.full(layout.size, -1, dtype=np.int64)
        self.goal_column[self.goals] = np.arange(len(self.goals))
        self.goal_bonus = np.array([layout.goal_reward(g) for g in self.goals], dtype=dtype)
        if rewards.terminal:
            self.move_reward = (-rewards.living_penalty * layout.distances).astype(dtype)
        else:
            self.move_reward = np.full(layout.move_count, rewards.move, dtype=dtype)
        self.sources = layout.sources
        # Hazards end a trip for every goal: arriving pays their reward, and they are worth 0 after.
        self.hazards = np.array(sorted(layout.hazards), dtype=np.int64)
        self.hazard_reward = np.zeros(layout.size, dtype=dtype)
        self.hazard_reward[self.hazards] = [layout.hazards[h] for h in self.hazards.tolist()]
        # A location with no way out: worth nothing more (bonus) or less than any route (penalty).
        # Under the penalty, values of locations that cannot reach the goal are held at this floor
        # too, so they stay finite while gamma = 1 would push them down forever.
        self.stuck_value = dtype(
            floor_value(
                rewards.terminal,
                float(np.abs(self.move_reward.astype(np.float64)).sum()),
                float(np.abs(self.goal_bonus.astype(np.float64)).sum()) + float(np.abs(self.hazard_reward.astype(np.float64)).sum()),
            )
        )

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
            return np.zeros((m, g), self.dtype), np.zeros(g, self.dtype)
        if self.rewards.terminal:
            best = self.goal_bonus + float(self.move_reward.max(initial=0.0))
            return np.broadcast_to(best, (m, g)).astype(self.dtype), np.zeros(g, self.dtype)
        best = np.maximum(self.goal_bonus, float(self.move_reward.max(initial=0.0))) / (1.0 - self.gamma)
        return np.broadcast_to(best, (m, g)).astype(self.dtype), best.astype(self.dtype)

    def values(self, q: np.ndarray, q_stay: np.ndarray) -> np.ndarray:
        """V(s) = max_a Q(s, a) for every location and goal, (N, G)."""
        v = self.moves.reduce(q, np.maximum, self.stuck_value)
        self.settle_goals(v, q_stay)
        return v

    def settle_goals(self, v: np.ndarray, q_stay: np.ndarray) -> None:
        """Give each goal its own value at its destination: 0 if terminal, else at least staying."""
        at_goal = (self.goals, np.arange(self.goal_count))
        if len(self.hazards):
            v[self.hazards] = 0.0
        if self.rewards.terminal:
            v[at_goal] = 0.0
        else:
            v[at_goal] = np.maximum(v[at_goal], q_stay)

    def executed(self, moves: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The moves robots actually make when they choose ``moves``, under slip."""
        if self.slip <= 0.0:
            return moves
        src = self.sources[moves]
        if self.layout.slip_to == "sides":
            sideways = self.side_moves(moves, src, rng.random(len(moves)) < 0.5)
            return np.where(rng.random(len(moves)) < self.slip, sideways, moves)
        degree = self.moves.degrees[src]
        slipped = (rng.random(len(moves)) < self.slip) & (degree > 1)
        other = (rng.random(len(moves)) * np.maximum(degree - 1, 1)).astype(np.int64)
        own = moves - self.layout.indptr[src]
        other += other >= own  # skip the chosen move
        return np.where(slipped, self.layout.indptr[src] + other, moves)

    def side_moves(self, moves: np.ndarray, src: np.ndarray, left: np.ndarray | bool) -> np.ndarray:
        """The move at a right angle to each of ``moves`` (compass grids): to the left where ``left``,
        else to the right. With 8 headings, the headings at -90 and +90 degrees."""
        headings = self.layout.headings
        quarter = headings // 4
        first = self.layout.indptr[src]
        turned = (moves - first + np.where(left, -quarter, quarter)) % headings
        return first + turned

    def td_targets(self, executed: np.ndarray, next_values: np.ndarray) -> np.ndarray:
        """R + gamma * V(s') for each executed move and every goal, (len(executed), G).

        Works in place: ``next_values`` (a fresh array from the caller) becomes the result."""
        target = next_values
        if self.gamma != 1.0:
            target *= self.gamma
        target += self.move_reward[executed][:, None]
        if len(self.hazards):
            target += self.hazard_reward[self.layout.targets[executed]][:, None]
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
        reward = self.move_reward.astype(np.float64) + self.hazard_reward.astype(np.float64)[self.layout.targets]
        if self.rewards.terminal:
            reward = reward + np.where(self.layout.targets == goal, self.layout.goal_reward(goal), 0.0)
            return reward, None
        return reward, self.layout.goal_reward(goal)
