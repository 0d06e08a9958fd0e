"""What a training will do, decided before any learning: the options (``TrainingOptions``), the
goals, the rewards, the episode budget and the memory it needs (``plan_training`` -> ``Plan``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from qroute.errors import LayoutError, OptionError, ResourceError, shown, shown_number
from qroute.layouts.layout import REWARD_SCHEMES, Layout
from qroute.mdp.environment import Q_DTYPE, Rewards, readable_hops
from qroute.mdp.exact import shortest_distances
from qroute.mdp.hazards import cut_off_warning
from qroute.mdp.precision import PRECISION_CHOICES, choose_representation
from qroute.progress import ProgressReport

METHODS = ("q-learning", "sarsa", "value-iteration")
MAX_EPISODES = 10**9  # --episodes above this is refused: days of training on the smallest layout
EXPLORATION = ("epsilon", "softmax")


@dataclass(frozen=True)
class TrainingOptions:
    method: str = "q-learning"
    alpha: float | None = None  # None: 0.9, or 0.1 under slip
    gamma: float | None = None  # None: the reward scheme's default
    episodes: int | None = None  # None: sized from the layout, stopping once converged
    epsilon: float | None = None  # None: 1.0 for Q-learning (every move tried), 0.1 for SARSA
    explore: str = "epsilon"
    temperature: float = 1.0
    decay: float | None = None  # epsilon or temperature is multiplied by this every episode;
    # None: 1 for Q-learning; for SARSA, down to 1/10,000 over the budget
    seed: int = 0
    rewards: str | None = None  # None: the layout's scheme, "auto" unless it says
    slip: float | None = None  # None: the layout's slip
    alpha_decay: bool = True  # under slip, lower alpha as episodes go by (see step_size)
    goals: tuple[str, ...] | None = None
    # how the command line read the layout and chose the goals, as (option, value) pairs of
    # model.records.AskedOptions (moves, slip_to, passable, blocked, scenarios, buckets): not used
    # to train, only recorded, so that advice to train again repeats them
    read_with: tuple[tuple[str, object], ...] = ()
    precision: str = "auto"  # the Q-values' dtype: auto (float32, or float64 where float32 cannot hold), float32, float64

    def check(self) -> None:
        if self.method not in METHODS:
            raise OptionError(f"--method must be one of {', '.join(METHODS)}, got '{self.method}'")
        if self.rewards is not None and self.rewards not in REWARD_SCHEMES:
            raise OptionError(f"--rewards must be one of {', '.join(REWARD_SCHEMES)}, got '{self.rewards}'")
        if self.explore not in EXPLORATION:
            raise OptionError(f"--explore must be one of {', '.join(EXPLORATION)}, got '{self.explore}'")
        if self.alpha is not None and not 0.0 < self.alpha <= 1.0:
            raise OptionError(f"--alpha must be in (0, 1], got {self.alpha:g}")
        if self.gamma is not None and not 0.0 <= self.gamma <= 1.0:
            raise OptionError(f"--gamma must be in [0, 1], got {self.gamma:g}")
        if self.episodes is not None and self.episodes < 1:
            raise OptionError(f"--episodes must be at least 1, got {self.episodes}")
        if self.episodes is not None and self.episodes > MAX_EPISODES:
            got = f"{self.episodes:,}" if self.episodes < 10**21 else f"a number of {len(str(self.episodes))} digits"
            raise OptionError(f"--episodes must be at most {MAX_EPISODES:,} (a billion episodes), got {got}")
        if self.epsilon is not None and not 0.0 <= self.epsilon <= 1.0:
            raise OptionError(f"--epsilon must be in [0, 1], got {self.epsilon:g}")
        if not self.temperature > 0.0:
            raise OptionError(f"--temperature must be positive, got {self.temperature:g}")
        if self.decay is not None and not 0.0 < self.decay <= 1.0:
            raise OptionError(f"--decay must be in (0, 1], got {self.decay:g}")
        if self.slip is not None and not 0.0 <= self.slip < 1.0:
            raise OptionError(f"--slip must be in [0, 1), got {self.slip:g}")
        if self.seed < 0:
            raise OptionError(f"--seed must be 0 or more, got {self.seed}")
        if self.precision not in PRECISION_CHOICES:
            raise OptionError(f"--precision must be one of {', '.join(PRECISION_CHOICES)}, got {shown(self.precision)}")
        self._check_float32()

    def _check_float32(self) -> None:
        """Values in range that training, in float32, could not use as given."""
        if self.alpha is not None and self.alpha < SMALLEST_ALPHA:
            raise OptionError(
                f"--alpha must be at least {SMALLEST_ALPHA:.8g} (float32's precision: a smaller step cannot move a Q-value), "
                f"got {shown_number(self.alpha)}"
            )
        if self.gamma is not None and self.gamma < 1.0 and Q_DTYPE(self.gamma) == 1.0:
            raise OptionError(
                f"--gamma {shown_number(self.gamma)} is 1 in float32, the Q-values' precision; use 1, "
                f"or at most {np.format_float_positional(np.nextafter(Q_DTYPE(1), Q_DTYPE(0)))}"
            )
        if not self.temperature <= LARGEST_TEMPERATURE:
            raise OptionError(f"--temperature must be at most {LARGEST_TEMPERATURE:g}, got {shown_number(self.temperature)}")
        if self.temperature < SMALLEST_TEMPERATURE:
            raise OptionError(
                f"--temperature must be at least {SMALLEST_TEMPERATURE:g} (the lowest temperature training uses), "
                f"got {shown_number(self.temperature)}"
            )
        for option, value in (("gamma", self.gamma), ("epsilon", self.epsilon), ("decay", self.decay), ("slip", self.slip)):
            if value is not None and 0.0 < value < SMALLEST_NORMAL:
                zero = "" if option == "decay" else "0 or "
                raise OptionError(
                    f"--{option} must be {zero}at least {SMALLEST_NORMAL:.3g} (float32's smallest normal number), got {shown_number(value)}"
                )


SMALLEST_ALPHA = float(np.finfo(Q_DTYPE).eps)  # 2**-23: alpha * delta must be able to move a Q-value
SMALLEST_NORMAL = float(np.finfo(Q_DTYPE).tiny)  # below it float32 keeps no precision (denormal) or 0
SMALLEST_TEMPERATURE = 1e-6  # training never cools below this
LARGEST_TEMPERATURE = 1e30  # (any finite value larger than every Q gap tries every move alike)


@dataclass
class Plan:
    """What a training will do, decided before any learning: shown to the user, checked for memory."""

    layout: Layout
    goals: np.ndarray
    rewards: Rewards
    slip: float
    alpha: float
    epsilon: float
    decay: float
    budget: int
    auto_stop: bool
    longest_route: int
    bytes_needed: int
    options: TrainingOptions
    # (N, G) shortest route in moves from every location to every goal, inf if none; None when the
    # routes were searched elsewhere (a cluster's shards keep theirs)
    hops: np.ndarray | None
    # what the user should hear before training (hazards that cut routes off)
    warnings: tuple[str, ...] = ()
    # why float32 could not hold this training, when its Q-values are float64 (else None)
    precision_reason: str | None = None


@dataclass(frozen=True)
class RouteExtent:
    """The longest of the shortest routes to some goals (from every location that reaches them):
    in moves, and in distance on a weighted layout (else None). It sizes the training."""

    moves: int
    distance: float | None

    @staticmethod
    def longest(extents: list[RouteExtent]) -> RouteExtent:
        """The extent of the goals of all ``extents`` together."""
        distances = [e.distance for e in extents if e.distance is not None]
        return RouteExtent(max((e.moves for e in extents), default=0), max(distances) if distances else None)


def search_routes(
    layout: Layout, goals: np.ndarray, progress: Callable[[ProgressReport], None] | None = None, phase: str = "planning"
) -> tuple[np.ndarray, RouteExtent]:
    """The exact shortest routes in moves to ``goals`` (N, G) and their extent."""
    hops = shortest_distances(layout, goals, hops=True, progress=progress, phase=phase)
    reachable = np.isfinite(hops)
    longest = int(np.max(hops, where=reachable, initial=0))
    longest_distance = None
    if layout.weighted:  # float32 must hold the longest route's value too
        distances = shortest_distances(layout, goals, progress=progress, phase=phase)
        longest_distance = float(np.max(distances, where=reachable, initial=0.0))
        del distances
    return hops, RouteExtent(longest, longest_distance)


def plan_training(
    layout: Layout,
    options: TrainingOptions,
    memory_limit: int | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
    search: Callable[[np.ndarray], RouteExtent] | None = None,
) -> Plan:
    """Check the options against the layout and decide the training (``Plan``), before any learning.

    Searches the exact shortest routes to every goal (phase "planning" of ``progress``), unless
    ``search(goals)`` finds their extent elsewhere (a cluster's shards); the plan then holds no
    routes."""
    options.check()
    goals = goal_ids(layout, options.goals)
    slip = layout.slip if options.slip is None else options.slip
    bytes_needed = check_memory(layout, len(goals), memory_limit, layout.name)
    if search is None:
        hops, extent = search_routes(layout, goals, progress)
    else:
        hops, extent = None, search(goals)
    longest, longest_distance = extent.moves, extent.distance
    goal_reward = max((abs(layout.goal_reward(g)) for g in goals), default=layout.rewards["goal"])
    if (options.rewards or layout.rewards["scheme"]) == "destination-bonus" and not (layout.hazards or layout.weighted):
        # a goal paying no more than a move, before the gamma rule, which it would trip with a gamma message
        check_goal_rewards(layout, goals, Rewards("destination-bonus", 0.75, layout.rewards["move"], goal_reward, 0.0), 0, readable=False)
    rewards, reason = choose_representation(
        layout, options.rewards, options.gamma, longest, goal_reward, len(goals), longest_distance, options.precision
    )
    try:
        check_goal_rewards(layout, goals, rewards, longest)
    except LayoutError as refusal:  # a goal reward too close to a move's for float32, perhaps not for float64
        if options.precision != "auto" or rewards.precision != "float32":
            raise
        rewards = replace(rewards, precision="float64")
        try:
            check_goal_rewards(layout, goals, rewards, longest)
        except LayoutError:
            raise refusal from None
        reason = str(refusal).removeprefix(f"{layout.source}: ").split("; ")[0]
    if rewards.precision != "float32":  # 8 bytes a value: the memory the check above counted at 4 is not enough
        bytes_needed = check_memory(layout, len(goals), memory_limit, layout.name, rewards.precision)
    alpha = options.alpha if options.alpha is not None else (0.1 if slip > 0 else 0.9)
    epsilon = options.epsilon if options.epsilon is not None else (0.1 if options.method == "sarsa" else 1.0)
    auto_stop = options.episodes is None
    budget = options.episodes or default_episodes(longest, alpha, epsilon, slip, options.method)
    if options.decay is not None:
        decay = options.decay
    else:  # SARSA learns the policy it follows: let exploration fade so that it ends near greedy
        decay = 1e-4 ** (1.0 / budget) if options.method == "sarsa" else 1.0
    warning = cut_off_warning(layout, goals, hops) if layout.hazards else None
    return Plan(
        layout,
        goals,
        rewards,
        slip,
        alpha,
        epsilon,
        decay,
        budget,
        auto_stop,
        longest,
        bytes_needed,
        options,
        hops,
        (warning,) if warning else (),
        reason,
    )


def check_goal_rewards(layout: Layout, goals: np.ndarray, rewards: Rewards, longest: int, readable: bool = True) -> None:
    """Refuse, before training, a goal that destination-bonus rewards cannot teach.

    Every move pays ``rewards.move`` and the destination's stay pays its goal reward, so a goal
    reward not above a move's reward makes wandering worth as much as arriving (every value the
    same): no number of episodes can learn routes to it. A reward just above it must still tell
    the layout's longest route from one hop longer in the Q-values' precision (unless not ``readable``)."""
    if rewards.scheme != "destination-bonus" or not len(goals):
        return
    reward = np.array([layout.goal_reward(g) for g in goals])
    weakest = int(np.argmin(reward))
    goal, value = int(goals[weakest]), float(reward[weakest])
    if goal in layout.priorities:
        what = f"priority {shown_number(value)} of {shown(layout.names[goal])}"
        fix = "give it a larger number (the tutorial uses 999), or train with --rewards living-penalty"
    else:  # rewards.goal, of the layout file or --goal-reward
        larger = 999.0 if rewards.move < 999.0 else 1000.0 * abs(rewards.move)
        what = f"the goal reward {shown_number(value)} (rewards.goal) of {shown(layout.names[goal])}"
        fix = f"give rewards.goal a larger number (--goal-reward {shown_number(larger)}), or train with --rewards living-penalty"
    if not value > rewards.move:
        raise LayoutError(
            f"{layout.source}: {what} is not above a move's reward {shown_number(rewards.move)}: routes to "
            f"{shown(layout.names[goal])} cannot be learned; {fix}"
        )
    if readable and readable_hops(rewards, longest + 1, goal=value) < longest:
        raise LayoutError(
            f"{layout.source}: {what} is so close to a move's reward {shown_number(rewards.move)} that {rewards.precision} cannot tell "
            f"routes to {shown(layout.names[goal])} of up to {longest:,} moves apart; {fix}"
        )


def check_memory(layout, goals: int, memory_limit: int | None, name: str, precision: str = "float32") -> int:
    """The bytes a training of ``goals`` goals needs, or a ResourceError that says how many fit.

    ``layout`` is a Layout or a ``LayoutSize`` (so the check can run before the layout is built);
    ``precision``: the Q-values' dtype, float32 (4 bytes a value) or float64 (8)."""
    itemsize = 8 if precision == "float64" else 4
    bytes_needed = estimate_bytes(layout, goals, itemsize)
    if memory_limit is None or bytes_needed <= memory_limit:
        return bytes_needed
    fixed = estimate_bytes(layout, 0, itemsize)
    per_goal = max(1, estimate_bytes(layout, 1, itemsize) - fixed)
    fits = (memory_limit - fixed) // per_goal
    values = " with float64 Q-values (float32 cannot hold its values)" if itemsize == 8 else ""
    needs = (
        f"training {goals:,} goals on '{name}' ({layout.size:,} locations, {layout.move_count:,} moves){values} "
        f"needs about {_gb(bytes_needed)} of memory, more than the {_gb(memory_limit)} available"
    )
    if fits < 1:
        raise ResourceError(f"{needs}; even one goal needs about {_gb(fixed + per_goal)}, so this layout is too large for this machine")
    raise ResourceError(f"{needs}; train at most about {fits:,} goals at a time with --goal")


def default_episodes(longest: int, alpha: float, epsilon: float, slip: float, method: str = "q-learning") -> int:
    """Enough episodes for values to cross the longest route and settle, with room to spare.

    Under slip ten times more, and twice that again for SARSA, whose targets also carry the noise
    of its sampled next actions while its exploration fades; plus, before those, the episodes at
    the full learning rate that carry the values across the layout (``full_step_episodes``)."""
    episodes = 2 * longest + math.ceil(30.0 / alpha) + 10
    if epsilon < 1.0:
        episodes += math.ceil(5.0 / max(epsilon, 0.02))
    if slip > 0:
        episodes = episodes * (20 if method == "sarsa" else 10) + full_step_episodes(longest, alpha, slip)
    elif method == "sarsa":  # a cap: SARSA stops once its greedy routes are stable and arrive
        episodes *= 4
    return episodes


def full_step_episodes(longest: int, alpha: float, slip: float) -> int:
    """Under slip, the episodes that learn at the full rate alpha before it is lowered (see
    ``qroute.learning.training.step_size``); none without slip.

    A Q-value moves alpha of the way to its target in an episode, so a value learned at the goal
    needs summed steps of about one per move to reach a location: the summed steps must pass the
    longest route, lengthened by the slips (L / (1 - P) moves), before the lowered rate averages
    the slips out, or values far from the goal are still climbing from their start when alpha
    has become too small to carry them (random-32-32-10, slip 0.1: values 60 moves from the goal
    were short by a quarter of the goal reward, and some greedy routes detoured). Twice that."""
    if slip <= 0:
        return 0
    return math.ceil(2.0 * max(10, longest) / ((1.0 - slip) * alpha))


def estimate_bytes(layout: Layout, goals: int, itemsize: int = 4) -> int:
    """Peak memory of a training: the Q table, TD targets and values, ``itemsize`` bytes each (4:
    float32, 8: float64), plus bookkeeping."""
    per_goal = itemsize * (3 * layout.move_count + 3 * layout.size) + 8 * 2 * layout.size
    return goals * per_goal + 64 * layout.move_count + (64 << 20)


def _gb(n: int) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def goal_ids(layout: Layout, names: tuple[str, ...] | None) -> np.ndarray:
    """The locations of the goals ``names`` (in order, each once), or every location but the hazards."""
    if not names:  # every location but the hazards, which are never destinations
        keep = np.ones(layout.size, dtype=bool)
        keep[list(layout.hazards)] = False
        return np.flatnonzero(keep).astype(np.int64)
    ids = dict.fromkeys(layout.index(name) for name in names)  # in order, each once
    for location in ids:
        if location in layout.hazards:
            raise OptionError(
                f"goal {shown(layout.names[location])} is a hazard: a trip that arrives there ends, so it is never a destination"
            )
    return np.array(list(ids), dtype=np.int64)
