"""Choosing the rewards and the Q-values' precision of a training, and refusing what none can hold.

A training's Q-values are float32 (4 bytes a value) when float32 can hold and tell apart the
layout's route values, and float64 (8 bytes, twice the memory) when only float64 can
(``choose_representation``, with ``precision`` "auto"). On 8-connected grids two octile routes can
differ by about 1 / L for routes of length L (``octile.smallest_octile_gap``), so float32 cannot
tell apart the routes of mazes and large maps once routes exceed a few hundred moves; float64 can
up to routes of millions of moves.

The rules a precision must meet (``precision_problem``): route values within its range (under the
living penalty the floor value too, ``FLOOR_FACTOR`` times all moves' costs and goal rewards), and
two routes' values more than 64 of its steps apart (``readable_hops`` for one hop more, the octile
gap on 8-connected grids). A training that no allowed precision can hold is refused in one line
naming the limit, with advice that was tried before it is given: options (``--goal-reward``,
``--living-penalty``, ``--move-reward``, ``--gamma``, ``--rewards``, ``--moves 4``,
``--precision``) with values that make the same check pass.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from qroute.errors import LayoutError, OptionError, QrouteError, shown, shown_number
from qroute.layouts.layout import Layout
from qroute.mdp.environment import DEFAULT_GAMMA, FLOOR_FACTOR, MARGIN_ULPS, Rewards, readable_hops
from qroute.mdp.octile import SQRT2, smallest_octile_gap

PRECISION_CHOICES = ("auto", "float32", "float64")


def choose_representation(
    layout: Layout,
    scheme: str | None,
    gamma: float | None,
    longest_route: int,
    goal: float,
    goal_count: int = 1,
    longest_distance: float | None = None,
    precision: str = "auto",
) -> tuple[Rewards, str | None]:
    """The reward scheme, discount and Q-value precision to train with, and why float32 could not
    hold the training when float64 was chosen (None otherwise).

    ``scheme`` None or "auto": living-penalty when the layout gives distances; otherwise the seed's
    destination-bonus if its values stay readable over ``longest_route`` hops at the chosen gamma,
    and living-penalty (gamma 1 unless given) if not. ``goal`` is the largest goal reward in use
    (absolute), ``goal_count`` how many goals, ``longest_distance`` the longest shortest route by
    distance (weighted layouts; else the hops count). ``precision`` "auto" tries float32 first and
    float64 only where float32 cannot hold the training; "float32" or "float64" forces one. A
    training that no allowed precision can hold is refused (LayoutError or OptionError) with the
    limit it breaks and advice that works."""
    allowed = ("float32", "float64") if precision == "auto" else (precision,)
    context = _Context(
        layout, goal_count, longest_route, float(longest_route) if longest_distance is None else float(longest_distance), gamma is not None
    )
    try:
        return _choose(context, scheme, gamma, goal, allowed[0], allowed, advise=precision != "auto"), None
    except (LayoutError, OptionError) as refusal:
        if precision == "auto":
            try:
                return _choose(context, scheme, gamma, goal, "float64", allowed, advise=False), why(str(refusal), layout)
            except (LayoutError, OptionError):
                pass
            _choose(context, scheme, gamma, goal, "float32", allowed, advise=True)  # raises, with advice that works
        elif precision == "float32" and _is_precision_refusal(refusal):
            try:
                _choose(context, scheme, gamma, goal, "float64", ("float64",), advise=False)
            except (LayoutError, OptionError):
                pass
            else:
                raise type(refusal)(f"{refusal}; or train with --precision float64 (twice the memory)") from None
        raise


def why(refusal: str, layout: Layout) -> str:
    """The limit a refusal names, without the file's name and the advice (for the summary)."""
    text = refusal.removeprefix(f"{layout.source}: ")
    return text.split("; use ")[0].split("; or train with")[0]


def _is_precision_refusal(refusal: QrouteError) -> bool:
    return "float32" in str(refusal)


class _Context:
    """What every trial of a training's rewards shares: the layout and its routes' extent."""

    def __init__(self, layout: Layout, goal_count: int, longest_route: int, longest_distance: float, gamma_given: bool):
        self.layout = layout
        # --gamma given: advice to switch to living-penalty rewards must set their gamma too
        self.living = "--rewards living-penalty --gamma 1" if gamma_given else "--rewards living-penalty"
        self.goal_count = goal_count
        self.longest_route = longest_route
        self.longest_distance = longest_distance

    def holds(self, rewards: Rewards) -> bool:
        return (
            precision_problem(self.layout, rewards, self.goal_count, self.longest_distance) is None
            and readable_hops(rewards, self.longest_route + 1) >= self.longest_route
        )

    def works(self, rewards: Rewards, allowed: tuple[str, ...]) -> bool:
        """Whether some allowed precision holds the training under ``rewards``."""
        return any(self.holds(replace(rewards, precision=p)) for p in allowed)


def _choose(
    context: _Context, scheme: str | None, gamma: float | None, goal: float, precision: str, allowed: tuple[str, ...], advise: bool
) -> Rewards:
    """The first candidate scheme that ``precision`` holds, or the refusal (with advice that works
    in one of the ``allowed`` precisions when ``advise``)."""
    layout = context.layout
    requested = scheme or layout.rewards["scheme"]
    params = dict(move=layout.rewards["move"], goal=goal, living_penalty=layout.rewards["living_penalty"], precision=precision)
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
    problem = None
    failed = None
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
        problem = precision_problem(layout, rewards, context.goal_count, context.longest_distance)
        if problem is None and readable_hops(rewards, context.longest_route + 1) >= context.longest_route:
            return rewards
        failed = rewards
    if problem is not None:
        assert failed is not None  # the last candidate tried gave the problem
        advice = _reward_advice(context, failed, allowed) if advise and "; use " not in problem else []
        raise LayoutError(problem if not advice else f"{problem}; use {_listed(advice)}")
    name = candidates[-1]
    g = DEFAULT_GAMMA[name] if gamma is None else gamma
    rewards = Rewards(name, g, **params)
    readable = readable_hops(rewards, context.longest_route + 1)
    cannot = f"routes apart beyond {readable:,} hops" if readable >= 1 else "even the shortest routes apart"
    raise OptionError(
        f"gamma {shown_number(g)} with {name} rewards cannot tell {cannot} in {precision}, and this layout's longest route is "
        f"{context.longest_route:,} hops; use {_gamma_advice(context, rewards, allowed) if advise else '...'}"
    )


def precision_problem(layout: Layout, rewards: Rewards, goal_count: int, longest_distance: float) -> str | None:
    """Why Q-values of ``rewards.precision`` cannot hold this layout's route values, or None.

    The values must stay within the precision's range (under the living penalty the floor value
    too, ``FLOOR_FACTOR`` times all moves' costs and goal rewards), and under the living penalty
    the cheapest move must cost more than 64 of its steps at the largest route value, the margin
    ``readable_hops`` keeps between the values of routes one hop apart (on 8-connected grids the
    smallest difference between two octile routes instead). The message names the limit; the
    advice is the caller's."""
    where = layout.source
    kind = rewards.precision
    dtype = rewards.dtype
    top = float(np.finfo(dtype).max)
    goal = abs(rewards.goal)
    if not rewards.terminal:
        largest = (abs(rewards.move) + goal) / (1.0 - rewards.gamma) if rewards.gamma < 1 else math.inf
        if not largest <= top:
            return (
                f"{where}: rewards of {shown_number(abs(rewards.move))} per move and {shown_number(goal)} at the goal reach Q-values of "
                f"{largest:.3g} with gamma {shown_number(rewards.gamma)}, beyond {kind}'s range ({top:.3g})"
            )
        return None
    penalty = rewards.living_penalty
    distances = np.asarray(layout.distances, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        costs = penalty * float(distances.sum())
        total = costs + goal_count * goal
    limit = top / FLOOR_FACTOR - 1.0
    if not total <= limit:
        return (
            f"{where}: the moves' costs (their distances, {float(distances.sum()):.6g} in all, times the living penalty "
            f"{shown_number(penalty)}) and the goal rewards ({goal_count * goal:.6g}) add up to {total:.6g}, more than {kind} "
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
        step = MARGIN_ULPS * float(np.spacing(dtype(largest)))
        if step < penalty * close.gap:
            return None
        return (
            f"{where}: two routes on this 8-connected grid may differ in length by only {close.gap:.3g} ({close.straight:,} straight "
            f"moves against {close.diagonal:,} diagonal ones), and at the living penalty {shown_number(penalty)} that is too little for "
            f"{kind} to tell apart at route values of {largest:.6g} (it needs {step / penalty:.3g})"
        )
    if MARGIN_ULPS * float(np.spacing(dtype(largest))) < cheapest:
        return None
    # the precision tells values one move apart up to (not including) this magnitude, a power of 2
    readable = 2.0 ** math.ceil(math.log2(cheapest / MARGIN_ULPS) + np.finfo(dtype).nmant)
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
        need = MARGIN_ULPS * float(np.spacing(dtype(goal)))
        return (
            f"{where}: {what}: too little for {kind} to tell routes apart next to the goal reward {shown_number(goal)}; "
            f"a move must cost more than {need:.3g} (64 {kind} steps at {shown_number(goal)})"
        )
    longest_readable = (readable + goal) / penalty  # route values goal - penalty * length stay below readable
    if not layout.weighted:
        return (
            f"{where}: this layout's longest route is {int(longest_distance):,} hops, too long for {kind} Q-values to tell it "
            f"from a route one hop longer: routes may be at most about {max(0, math.ceil(longest_readable) - 2):,} hops"
        )
    return (
        f"{where}: route values reach {largest:.6g} (the longest route is {shown_number(longest_distance)} long, the longest move "
        f"{shown_number(distances.max())}), too large for {kind} Q-values to tell routes apart by the shortest move "
        f"({shown_number(distances[shortest])} long): the longest route plus the longest move may be at most about {longest_readable:.6g}"
    )


def float32_problem(layout: Layout, rewards: Rewards, goal_count: int, longest_distance: float) -> str | None:
    """Why float32 Q-values cannot hold this layout's route values under ``rewards``, or None."""
    return precision_problem(layout, replace(rewards, precision="float32"), goal_count, longest_distance)


# ----------------------------------------------------------------------------------------------
# Advice, each piece tried before it is given


def _nice_numbers() -> list[float]:
    """1, 2 and 5 times the powers of ten from 1e-12 to 1e12, ascending."""
    return [m * 10.0**e for e in range(-12, 13) for m in (1.0, 2.0, 5.0)]


_NICE = _nice_numbers()


def _reward_advice(context: _Context, rewards: Rewards, allowed: tuple[str, ...]) -> list[str]:
    """Options that make the training hold, each tried: a goal reward, a living penalty, a move
    reward, another scheme, 4 moves a cell, the other precision."""
    layout = context.layout
    advice = []
    if not layout.priorities:  # a priority is the goal reward of its location: --goal-reward does not change it
        goal = abs(rewards.goal)
        smaller = [x for x in reversed(_NICE) if x < goal] + [0.0]
        if not rewards.terminal:  # a destination must pay more than a move (``plan.check_goal_rewards``)
            smaller = [x for x in smaller if x > abs(rewards.move)]
        for x in smaller:
            if context.works(replace(rewards, goal=x), allowed):
                advice.append(f"--goal-reward {shown_number(x)}")
                break
    if rewards.terminal:
        larger = [1.0] if rewards.living_penalty == 0 else []  # the default first, not the least that works
        for y in larger + [y for y in _NICE if y > rewards.living_penalty]:
            if context.works(replace(rewards, living_penalty=y), allowed):
                advice.append(f"--living-penalty {shown_number(y)}")
                break
    else:
        for x in (x for x in reversed(_NICE) if x < abs(rewards.move)):
            if context.works(replace(rewards, move=x), allowed):
                advice.append(f"--move-reward {shown_number(x)}")
                break
        living = Rewards("living-penalty", 1.0, rewards.move, rewards.goal, rewards.living_penalty, rewards.precision)
        if context.works(living, allowed):
            advice.append(context.living)
    if layout.spec.get("moves") == 8 and rewards.terminal and _four_moves_hold(context, rewards, allowed):
        advice.append("--moves 4")
    return advice


def _four_moves_hold(context: _Context, rewards: Rewards, allowed: tuple[str, ...]) -> bool:
    """Whether the same grid with 4 moves a cell would hold: its moves are 1 long, its routes at
    most sqrt(2) times as long as the octile ones (a diagonal becomes two straight moves)."""
    hops = math.ceil(SQRT2 * context.longest_distance) + 1
    unit = Rewards("living-penalty", rewards.gamma, rewards.move, rewards.goal, rewards.living_penalty)
    for p in allowed:
        trial = replace(unit, precision=p)
        if readable_hops(trial, hops + 1) >= hops and _unit_range_holds(context, trial):
            return True
    return False


def _unit_range_holds(context: _Context, rewards: Rewards) -> bool:
    top = float(np.finfo(rewards.dtype).max) / FLOOR_FACTOR - 1.0
    moves = len(context.layout.distances)
    return rewards.living_penalty * moves + context.goal_count * abs(rewards.goal) <= top


def _gamma_advice(context: _Context, rewards: Rewards, allowed: tuple[str, ...]) -> str:
    """Advice that really works for a layout whose routes ``rewards`` cannot tell apart."""
    living = Rewards("living-penalty", 1.0, rewards.move, rewards.goal, rewards.living_penalty, rewards.precision)
    if rewards.scheme == "living-penalty":
        if rewards.gamma != 1.0 and context.works(living, allowed):
            return "--gamma 1 (the default for living-penalty rewards)"
        return _goal_advice(context, rewards, allowed)
    for g in (0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9999):
        if g > rewards.gamma and context.works(replace(rewards, gamma=g), allowed):
            return f"--gamma {g:g} or more, or {context.living}" if context.works(living, allowed) else f"--gamma {g:g} or more"
    return context.living if context.works(living, allowed) else _goal_advice(context, rewards, allowed)


def _goal_advice(context: _Context, rewards: Rewards, allowed: tuple[str, ...]) -> str:
    """A goal reward that works, tried (the last resort of the gamma advice)."""
    advice = [a for a in _reward_advice(context, rewards, allowed) if a.startswith("--goal-reward")]
    return advice[0] if advice else "a smaller goal reward (--goal-reward)"


def _listed(options: list[str]) -> str:
    return options[0] if len(options) == 1 else ", ".join(options[:-1]) + f", or {options[-1]}"
