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
location's other moves, uniformly (the chosen one when there is no other): ``slip_to: others``. On
compass grids ``slip_to: sides`` (their default) turns a slipping robot to each perpendicular
heading with P / 2 instead (Russell & Norvig's and FrozenLake's model). It is paid for the move it
actually made. Hazard cells end a trip for every goal: arriving pays the hazard's reward (plus the
move's cost) and the hazard is worth 0 from there on.

Q-values are float32. A training whose values float32 cannot hold or tell apart is refused before
it starts (``choose_rewards``): values beyond float32's range (under the living penalty, the floor
value included: ``FLOOR_FACTOR`` times all moves' costs and goal rewards), a move too cheap to
tell routes apart at the largest route value (on 8-connected grids, the smallest difference between
two octile route lengths, ``octile.smallest_octile_gap``), and a gamma whose route values come within 64
float32 steps of each other (``readable_hops``); each message names the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qroute.errors import LayoutError, OptionError, shown, shown_number
from qroute.layouts.layout import Layout
from qroute.mdp.octile import smallest_octile_gap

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


F32_MAX = float(np.finfo(Q_DTYPE).max)
FLOOR_FACTOR = 1000.0  # the floor value lies this many times all moves' costs and goal rewards below 0


def floor_value(terminal: bool, move_costs: float, goal_rewards: float) -> float:
    """The value of a location that cannot reach the goal, or whose route is not known yet.

    Under the living penalty: far below any route's value (``move_costs`` and ``goal_rewards`` are
    the sums of their absolute values); under destination-bonus rewards nothing is lost: 0."""
    return 0.0 if not terminal else -FLOOR_FACTOR * (move_costs + goal_rewards + 1.0)


def choose_rewards(
    layout: Layout,
    scheme: str | None,
    gamma: float | None,
    longest_route: int,
    goal: float,
    goal_count: int = 1,
    longest_distance: float | None = None,
) -> Rewards:
    """The reward scheme and discount to train with, refusing any that cannot tell routes apart.

    ``scheme`` None or "auto": living-penalty when the layout gives distances; otherwise the seed's
    destination-bonus if its values stay readable over ``longest_route`` hops at the chosen gamma,
    and living-penalty (gamma 1 unless given) if not. ``goal`` is the largest goal reward in use
    (absolute), ``goal_count`` how many goals, ``longest_distance`` the longest shortest route by
    distance (weighted layouts; else the hops count). A layout whose rewards or distances float32
    cannot hold, or cannot tell apart, is refused (LayoutError) with the limit it breaks.
    """
    requested = scheme or layout.rewards["scheme"]
    params = dict(move=layout.rewards["move"], goal=goal, living_penalty=layout.rewards["living_penalty"])
    if requested == "auto":
        candidates = ["living-penalty"] if layout.weighted else ["destination-bonus", "living-penalty"]
    else:
        candidates = [requested]
    if layout.hazards:
        if requested == "destination-bonus":
            raise OptionError("hazards end a trip with a reward of their own, which needs terminal rewards; use --rewards living-penalty")
        candidates = ["living-penalty"]
    if requested == "destination-bonus" and layout.weighted:
        raise OptionError(
            "destination-bonus rewards pay every move the same, so they would ignore this layout's distances; use --rewards living-penalty"
        )
    longest_distance = float(longest_route) if longest_distance is None else float(longest_distance)
    problem = None
    for name in candidates:
        g = DEFAULT_GAMMA[name] if gamma is None else gamma
        if name == "destination-bonus" and g >= 1.0:
            if requested == "auto":
                continue
            raise OptionError(
                "gamma = 1 makes destination-bonus values infinite (staying at the destination pays forever); "
                "use gamma below 1 or --rewards living-penalty"
            )
        rewards = Rewards(name, g, **params)
        problem = float32_problem(layout, rewards, goal_count, longest_distance)
        if problem is None and readable_hops(rewards, longest_route + 1) >= longest_route:
            return rewards
    if problem is not None:
        raise LayoutError(problem)
    name = candidates[-1]
    g = DEFAULT_GAMMA[name] if gamma is None else gamma
    rewards = Rewards(name, g, **params)
    readable = readable_hops(rewards, longest_route + 1)
    cannot = f"routes apart beyond {readable:,} hops" if readable >= 1 else "even the shortest routes apart"
    raise OptionError(
        f"gamma {shown_number(g)} with {name} rewards cannot tell {cannot} in float32, and this layout's longest route is "
        f"{longest_route:,} hops; use {_what_works(layout, rewards, longest_route, goal_count, longest_distance)}"
    )


def float32_problem(layout: Layout, rewards: Rewards, goal_count: int, longest_distance: float) -> str | None:
    """Why float32 Q-values cannot hold this layout's route values under ``rewards``, or None.

    The values must stay within float32's range (under the living penalty the floor value too,
    ``FLOOR_FACTOR`` times all moves' costs and goal rewards), and under the living penalty the
    cheapest move must cost more than 64 float32 steps at the largest route value, the margin
    ``readable_hops`` keeps between the values of routes one hop apart."""
    where = layout.source
    goal = abs(rewards.goal)
    if not rewards.terminal:
        largest = (abs(rewards.move) + goal) / (1.0 - rewards.gamma) if rewards.gamma < 1 else math.inf
        if not largest <= F32_MAX:
            return (
                f"{where}: rewards of {shown_number(abs(rewards.move))} per move and {shown_number(goal)} at the goal reach Q-values of "
                f"{largest:.3g} with gamma {shown_number(rewards.gamma)}, beyond float32's range ({F32_MAX:.3g}); use smaller rewards "
                f"or --rewards living-penalty"
            )
        return None
    penalty = rewards.living_penalty
    distances = np.asarray(layout.distances, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        costs = penalty * float(distances.sum())
        total = costs + goal_count * goal
    limit = F32_MAX / FLOOR_FACTOR - 1.0
    if not total <= limit:
        return (
            f"{where}: the moves' costs (their distances, {float(distances.sum()):.6g} in all, times the living penalty "
            f"{shown_number(penalty)}) and the goal rewards ({goal_count * goal:.6g}) add up to {total:.6g}, more than float32 "
            f"Q-values can hold: at most {limit:.6g}"
        )
    if len(distances) == 0:
        return None
    if penalty == 0:  # routes differ only by their discount (readable_hops checks it), or not at all
        if rewards.gamma < 1.0:
            return None
        return (
            f"{where}: with no living penalty and gamma 1, every route to a goal is worth the goal reward, however long it is; "
            f"use gamma below 1 (--gamma) or a living penalty"
        )
    shortest = int(np.argmin(distances))
    cheapest = penalty * float(distances[shortest])
    reach = penalty * (longest_distance + float(distances.max()))  # a route, or one more move than it
    largest = max(goal, abs(goal - reach))
    if layout.spec.get("moves") == 8 and float(distances.max()) > float(distances.min()):
        # octile routes may differ by much less than a move (a map with no legal diagonal has none)
        close = smallest_octile_gap(longest_distance + float(distances.max()))
        step = _MARGIN_ULPS * float(np.spacing(Q_DTYPE(largest)))
        if step < penalty * close.gap:
            return None
        return (
            f"{where}: two routes on this 8-connected grid may differ in length by only {close.gap:.3g} ({close.straight:,} straight "
            f"moves against {close.diagonal:,} diagonal ones), and at the living penalty {shown_number(penalty)} that is too little for "
            f"float32 to tell apart at route values of {largest:.6g} (it needs {step / penalty:.3g}); use a smaller goal reward "
            f"(rewards.goal), a larger living penalty, or --moves 4"
        )
    if _MARGIN_ULPS * float(np.spacing(Q_DTYPE(largest))) < cheapest:
        return None
    # float32 tells values one move apart up to (not including) this magnitude, a power of 2
    readable = 2.0 ** math.ceil(math.log2(cheapest / _MARGIN_ULPS) + 23)
    if goal >= readable:
        if layout.weighted:
            source = int(np.searchsorted(layout.indptr, shortest, side="right") - 1)
            move = f"the move {shown(layout.names[source])} -> {shown(layout.names[int(layout.targets[shortest])])}"
            what = (
                f"{move} is {shown_number(distances[shortest])} long, so at the living penalty {shown_number(penalty)} "
                f"it costs {shown_number(cheapest)}"
            )
        else:
            what = f"every move costs the living penalty, {shown_number(penalty)}"
        need = _MARGIN_ULPS * float(np.spacing(Q_DTYPE(goal)))
        return (
            f"{where}: {what}: too little for float32 to tell routes apart next to the goal reward {shown_number(goal)}; "
            f"a move must cost more than {need:.3g} (64 float32 steps at {shown_number(goal)})"
        )
    longest_readable = (readable + goal) / penalty  # route values goal - penalty * length stay below readable
    if not layout.weighted:
        return (
            f"{where}: this layout's longest route is {int(longest_distance):,} hops, too long for float32 Q-values to tell it "
            f"from a route one hop longer: routes may be at most about {max(0, math.ceil(longest_readable) - 2):,} hops"
        )
    return (
        f"{where}: route values reach {largest:.6g} (the longest route is {shown_number(longest_distance)} long, the longest move "
        f"{shown_number(distances.max())}), too large for float32 Q-values to tell routes apart by the shortest move "
        f"({shown_number(distances[shortest])} long): the longest route plus the longest move may be at most about {longest_readable:.6g}"
    )


def _what_works(layout: Layout, rewards: Rewards, longest_route: int, goal_count: int, longest_distance: float) -> str:
    """Advice that really works for a layout whose routes ``rewards`` cannot tell apart."""

    def works(trial: Rewards) -> bool:
        return (
            float32_problem(layout, trial, goal_count, longest_distance) is None
            and readable_hops(trial, longest_route + 1) >= longest_route
        )

    living = Rewards("living-penalty", 1.0, rewards.move, rewards.goal, rewards.living_penalty)
    if rewards.scheme == "living-penalty":
        return "--gamma 1 (the default for living-penalty rewards)" if rewards.gamma != 1.0 and works(living) else "a smaller goal reward"
    for g in (0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9999):
        if g > rewards.gamma and works(Rewards(rewards.scheme, g, rewards.move, rewards.goal, rewards.living_penalty)):
            return f"--gamma {g:g} or more, or --rewards living-penalty" if works(living) else f"--gamma {g:g} or more"
    return "--rewards living-penalty" if works(living) else "a smaller goal reward"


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
        # Hazards end a trip for every goal: arriving pays their reward, and they are worth 0 after.
        self.hazards = np.array(sorted(layout.hazards), dtype=np.int64)
        self.hazard_reward = np.zeros(layout.size, dtype=Q_DTYPE)
        self.hazard_reward[self.hazards] = [layout.hazards[h] for h in self.hazards.tolist()]
        # A location with no way out: worth nothing more (bonus) or less than any route (penalty).
        # Under the penalty, values of locations that cannot reach the goal are held at this floor
        # too, so they stay finite while gamma = 1 would push them down forever.
        self.stuck_value = Q_DTYPE(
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
