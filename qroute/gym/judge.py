"""Both ways: a trained model's policy for Gymnasium code, and any policy judged by qroute's exact tools.

``policy(model, goal)`` gives the learned greedy action for an observation of a ``QrouteEnv`` of the
same layout. ``evaluate(env, policy)`` evaluates a policy (a table of actions per state, a Q-table of
states x actions, or a callable observation -> action) exactly on the environment's own model:
``qroute.mdp.exact.policy_values`` (iterative policy evaluation in float64, under the slip model) for its
values, ``qroute.mdp.exact.bellman_values`` (value iteration) for the optimum, and without slip the
shortest routes of ``qroute.mdp.exact.shortest_distances``, as ``qroute check`` judges a model.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qroute.checking.optimality import RELATIVE_TOLERANCE
from qroute.errors import OptionError, shown
from qroute.mdp.exact import STAY, bellman_values, policy_values, shortest_distances


class GreedyPolicy:
    """A trained model's greedy policy for one goal: ``policy(obs)`` -> action; ``actions`` holds
    the action of every location ((N,) int64, in ``QrouteEnv``'s numbering)."""

    def __init__(
        self,
        actions: np.ndarray,
        goal: int,
        goal_name: str,
        values: np.ndarray | None = None,
        layout_name: str | None = None,
        layout_hash: str | None = None,
    ):
        self.actions = actions
        self.goal = goal
        self.goal_name = goal_name
        self.layout_name = layout_name
        self.layout_hash = layout_hash  # the layout's content hash: a policy fits only its own layout
        self.values = values  # the model's own V(s) = max Q(s, a), as show-values prints it

    def __call__(self, observation) -> int:
        return int(self.actions[int(observation)])

    def __repr__(self) -> str:
        return f"GreedyPolicy(goal={self.goal_name!r}, locations={len(self.actions)})"


def policy(model, goal: str) -> GreedyPolicy:
    """The learned greedy action of ``model`` (``qroute.model.trained.open_model``) for ``goal`` at every
    location, numbered as ``QrouteEnv`` numbers actions (the move's place among the location's moves;
    on compass grids the heading). At the goal under destination-bonus rewards: stay when staying is
    worth at least the best move (as ``check`` judges it), else that move; where nothing is to be
    chosen (a terminal goal, a hazard, no move): 0. An untrained goal is refused as ``route``
    refuses it (``RouteError``)."""
    layout = model.layout
    goal_id = layout.index(goal)
    column = model.column(goal_id)
    q = np.asarray(model.q_column(column), dtype=np.float64)
    best = layout.move_table.best_moves(q)
    actions = np.where(best >= 0, best - layout.indptr[:-1], 0).astype(np.int64)
    if not model.rewards.terminal:
        moves = layout.moves_from(goal_id)
        best_q = q[moves.start : moves.stop].max(initial=-np.inf)
        if float(model.q_stay[column]) >= best_q:
            actions[goal_id] = len(moves)  # QrouteEnv.stay_action
        else:
            actions[goal_id] = int(best[goal_id] - layout.indptr[goal_id])
    else:
        actions[goal_id] = 0
    from qroute.model.trained import location_values

    values = location_values(model, goal_id)
    values[list(layout.hazards)] = 0.0  # terminal, as show-values prints them
    return GreedyPolicy(actions, goal_id, layout.names[goal_id], values, layout.name, layout.content_hash)


@dataclass(frozen=True)
class Evaluation:
    """What ``evaluate`` found. Arrays are per location (N,).

    ``values``: the policy's exact value V^pi(s) (float64; NaN where the goal cannot be reached at
    all, as ``show-values`` leaves it empty; 0 at terminal states; under living-penalty rewards
    qroute's floor value where the policy never arrives). ``optimal_values``: V*(s), the same way.
    ``actions``: the policy's action (-1 in terminal states). ``judged``: the states judged (not
    terminal, and the goal reachable from them). ``optimal``: judged states whose action is optimal
    (its exact Q*(s, a) within ``tolerance`` of V*(s), plus a millionth of the value).
    ``route_lengths`` / ``shortest_lengths`` (deterministic layouts only, else None): the length of
    the policy's route from each state (hops, or distance when the layout gives distances; inf when
    it never arrives) and the shortest; ``shortest`` marks the judged starts whose route is a
    shortest one (the goal itself excluded). ``estimates``: what the policy's own table believes,
    V(s) = max over the allowed actions of Q(s, a), for a Q-table (0 at terminal states) or a
    ``qroute.gym.policy`` (the model's values, exactly as ``show-values`` prints them); None for
    a table of actions or another callable; NaN where the goal cannot be reached."""

    names: Sequence[str]
    goal: int
    values: np.ndarray
    optimal_values: np.ndarray
    actions: np.ndarray
    judged: np.ndarray
    optimal: np.ndarray
    tolerance: float
    route_lengths: np.ndarray | None
    shortest_lengths: np.ndarray | None
    shortest: np.ndarray | None
    estimates: np.ndarray | None = None

    @property
    def optimal_share(self) -> float:
        """The share of judged states whose action is optimal (1.0 when none is judged)."""
        count = int(self.judged.sum())
        return float(self.optimal[self.judged].sum()) / count if count else 1.0

    @property
    def all_shortest(self) -> bool | None:
        """Whether every route is a shortest one (None under slip, where routes are not fixed)."""
        if self.shortest is None:
            return None
        starts = self._route_starts()
        return bool(self.shortest[starts].all())

    @property
    def shortest_share(self) -> float | None:
        if self.shortest is None:
            return None
        starts = self._route_starts()
        return float(self.shortest[starts].mean()) if starts.any() else 1.0

    def _route_starts(self) -> np.ndarray:
        starts = self.judged.copy()
        starts[self.goal] = False
        return starts

    def not_optimal(self) -> list[str]:
        """The names of the judged states whose action is not optimal."""
        return [self.names[s] for s in np.flatnonzero(self.judged & ~self.optimal).tolist()]

    def summary(self) -> str:
        text = f"optimal actions: {int(self.optimal[self.judged].sum())} of {int(self.judged.sum())} states ({self.optimal_share:.1%})"
        if self.shortest is not None:
            starts = self._route_starts()
            text += f"; shortest routes: {int(self.shortest[starts].sum())} of {int(starts.sum())}"
        return text


def evaluate(env, policy: Any) -> Evaluation:
    """Judge ``policy`` on ``env`` (a ``QrouteEnv``, wrapped or not) with qroute's exact tools.

    ``policy``: a table of actions, one per state ((N,) integers); a Q-table ((N, k) numbers, its
    greedy action over the allowed actions taken, the first on a tie); or a callable observation ->
    action (such as ``qroute.gym.policy``). Actions in terminal states are not used. A masked action
    means staying (see ``QrouteEnv``): under destination-bonus rewards it is worth 0 from there on,
    under living-penalty rewards the policy never arrives from there (qroute's floor value)."""
    base = env.unwrapped
    layout, model = base.layout, base.model
    n = layout.size
    if isinstance(policy, GreedyPolicy):
        if policy.layout_hash is not None and policy.layout_hash != layout.content_hash:
            raise OptionError(
                f"this policy was learned on layout {shown(policy.layout_name)}, not on this environment's layout {shown(layout.name)}"
            )
        if policy.goal != base.goal or len(policy.actions) != n:
            raise OptionError(f"this policy heads for {shown(policy.goal_name)}, the environment for {shown(base.goal_name)}")
    actions = _actions(base, policy)
    actions = np.where(base.terminal, -1, actions)
    goal = base.goal
    allowed = base.action_masks[np.arange(n), np.maximum(actions, 0)].astype(bool) & (actions >= 0)
    moves = np.where(allowed, layout.indptr[:-1] + np.maximum(actions, 0), STAY).astype(np.int64)
    if base.stay_action is not None and actions[goal] == base.stay_action:
        moves[goal] = STAY
    moves[base.terminal] = STAY
    judged_model = model
    if base.stay_action is not None and moves[goal] == STAY and actions[goal] != base.stay_action:
        # a masked action at the goal stays and pays nothing, where qroute's stay pays the goal reward
        judged_model = copy.copy(model)
        judged_model.goal_bonus = np.zeros_like(model.goal_bonus)
    values = policy_values(judged_model, moves[:, None])[:, 0]
    q_star, stay_star, _ = bellman_values(model)
    optimal_values = model.values(q_star, stay_star)[:, 0].astype(np.float64)
    reachable = np.isfinite(shortest_distances(layout, np.array([goal]), hops=True)[:, 0])
    judged = reachable & ~base.terminal

    # Q*(s, a) of the policy's action: a move's expected return, staying at the goal, or a masked action
    chosen_q = np.full(n, -np.inf)
    is_move = moves >= 0
    chosen_q[is_move] = q_star[moves[is_move], 0]
    stays = ~is_move & ~base.terminal
    if base.stay_action is not None and actions[goal] == base.stay_action:
        chosen_q[goal] = float(stay_star[0])
        stays[goal] = False
    chosen_q[stays] = base.masked_reward + float(model.gamma) * optimal_values[stays]  # the model discounts in float32
    tolerance = 0.0 if base.slip == 0 else 0.5 * float(np.abs(model.move_reward).min(initial=1.0))  # as qroute check
    allowed_gap = tolerance + RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(optimal_values))
    optimal = judged & (optimal_values - chosen_q <= allowed_gap)

    route_lengths = shortest_lengths = shortest = None
    if base.slip == 0:
        shortest_lengths = shortest_distances(layout, np.array([goal]), hops=not layout.weighted)[:, 0].astype(np.float64)
        route_lengths = _route_lengths(base, moves)
        with np.errstate(invalid="ignore"):
            shortest = judged & (route_lengths - shortest_lengths <= RELATIVE_TOLERANCE * np.maximum(1.0, shortest_lengths))
        shortest[goal] = judged[goal]

    values = values.astype(np.float64)
    nowhere = ~reachable & ~base.terminal  # hazards are terminal: worth 0, as show-values prints them
    values[nowhere] = np.nan
    optimal_values[nowhere] = np.nan
    values[base.terminal] = optimal_values[base.terminal] = 0.0
    estimates = _estimates(base, policy)
    if estimates is not None:
        estimates[nowhere] = np.nan
    return Evaluation(
        base.names, goal, values, optimal_values, actions, judged, optimal, tolerance, route_lengths, shortest_lengths, shortest, estimates
    )


def _estimates(base, policy: Any) -> np.ndarray | None:
    """The policy's own belief of each state's value, when it has one (see ``Evaluation``)."""
    if isinstance(policy, GreedyPolicy) and policy.values is not None:
        return np.array(policy.values, dtype=np.float64)
    if callable(policy) and not isinstance(policy, np.ndarray):
        return None
    table = np.asarray(policy)
    if table.ndim != 2:
        return None
    masked = np.where(base.action_masks.astype(bool), table.astype(np.float64), -np.inf)
    estimates = masked.max(axis=1)
    estimates[base.terminal] = 0.0
    return estimates


def _actions(base, policy: Any) -> np.ndarray:
    """The policy's action at every location, (N,) int64."""
    n, k = base.layout.size, base.action_count
    if callable(policy) and not isinstance(policy, np.ndarray):
        actions = np.array([_one_action(policy(s), k, s) for s in range(n)], dtype=np.int64)
        return actions
    table = np.asarray(policy)
    if table.ndim == 2:
        if table.shape != (n, k):
            raise OptionError(f"a Q-table for this environment has {n} states x {k} actions, got {table.shape[0]} x {table.shape[1]}")
        if not np.issubdtype(table.dtype, np.number) or np.issubdtype(table.dtype, np.complexfloating):
            raise OptionError(f"a Q-table holds numbers, got {table.dtype}")
        masked = np.where(base.action_masks.astype(bool), table.astype(np.float64), -np.inf)
        return np.argmax(masked, axis=1).astype(np.int64)
    if table.ndim == 1:
        if table.shape[0] != n:
            raise OptionError(f"a table of actions for this environment has one action for each of its {n} states, got {table.shape[0]}")
        return np.array([_one_action(a, k, s) for s, a in enumerate(table.tolist())], dtype=np.int64)
    raise OptionError(
        f"a policy is a table of actions (states,), a Q-table (states x actions) or a callable; got an array of {table.ndim} dimensions"
    )


def _one_action(action: Any, k: int, state: int) -> int:
    if isinstance(action, (bool, np.bool_)) or (
        not isinstance(action, (int, np.integer))
        and not (isinstance(action, (float, np.floating)) and float(action).is_integer())
        and not (isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer))
    ):
        raise OptionError(f"the policy's action at state {state} is {action!r}, not an action number 0..{k - 1}")
    a = int(action)
    if not 0 <= a < k:
        raise OptionError(f"the policy's action at state {state} is {a}, not an action number 0..{k - 1}")
    return a


def _route_lengths(base, moves: np.ndarray) -> np.ndarray:
    """Without slip: the length of the policy's route from every location (inf where it never arrives)."""
    layout = base.layout
    n = layout.size
    step = np.where(moves >= 0, (layout.distances if layout.weighted else np.ones(layout.move_count))[np.maximum(moves, 0)], 0.0)
    nxt = np.where(moves >= 0, layout.targets[np.maximum(moves, 0)], np.arange(n)).astype(np.int64)
    ends = base.terminal.copy()
    ends[base.goal] = True
    nxt[ends] = np.arange(n)[ends]
    step[ends] = 0.0
    length = step.astype(np.float64)
    pointer = nxt
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        length = length + length[pointer]
        pointer = pointer[pointer]
    return np.where(pointer == base.goal, length, np.inf)
