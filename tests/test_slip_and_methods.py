"""Slip, the learning methods, exact Bellman values, distances and reproducibility (`qroute check`:
test_check_command.py).

The yardsticks here are independent of qroute: slip frequencies counted from samples, Bellman
equations written down by hand and solved with numpy, networkx's Dijkstra for distances.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from fractions import Fraction

import networkx as nx
import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS

from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.mdp.environment import Environment
from qroute.mdp.exact import STAY, bellman_values, policy_values
from qroute.model.trained import load_model

SMALL = LAYOUTS / "small-warehouse.yaml"


# ----------------------------------------------------------------------------------------------
# Helpers: an MDP written out from a plain move table, independent of qroute.


def slip_outcomes(moves: dict[str, dict[str, float]], here: str, chosen: str, slip: float) -> dict[str, float]:
    """The slip model: the chosen move with probability 1 - P, each other move with P / (deg - 1);
    a location with a single move always makes it."""
    others = [t for t in moves[here] if t != chosen]
    if not others:
        return {chosen: 1.0}
    out = {t: slip / len(others) for t in others}
    out[chosen] = 1.0 - slip
    return out


def living_penalty_reward(moves, goal, goal_reward):
    return lambda s, t: -moves[s][t] + (goal_reward if t == goal else 0.0)


def solve_policy(moves, policy, slip, gamma, reward, goal, terminal=True, stay_reward=None):
    """V of a fixed policy by one linear solve of (I - gamma P_pi) V = R_pi.

    ``policy`` maps each location to the location it heads for (or to itself: stay, at the goal,
    under destination-bonus rewards). Under living-penalty (``terminal``) V(goal) = 0."""
    names = list(moves)
    states = [s for s in names if not (terminal and s == goal)]
    index = {s: i for i, s in enumerate(states)}
    a = np.eye(len(states))
    b = np.zeros(len(states))
    for s in states:
        if policy[s] == s:  # stay at the destination: stay_reward + gamma V(goal)
            b[index[s]] += stay_reward
            a[index[s], index[s]] -= gamma
            continue
        for t, p in slip_outcomes(moves, s, policy[s], slip).items():
            b[index[s]] += p * reward(s, t)
            if t in index:
                a[index[s], index[t]] -= gamma * p
    v = dict(zip(states, np.linalg.solve(a, b)))
    if terminal:
        v[goal] = 0.0
    return v


def q_of(moves, v, slip, gamma, reward):
    """Q(s, a) = sum_s' P(s'|s, a) (R(s, s') + gamma V(s')) for every move (s, a)."""
    return {
        (s, a): sum(p * (reward(s, t) + gamma * v[t]) for t, p in slip_outcomes(moves, s, a, slip).items()) for s in moves for a in moves[s]
    }


def assert_greedy_in_its_own_values(moves, v, q, goal, terminal=True, stay_value=None):
    """Policy improvement: a policy that is greedy with respect to its own values is optimal."""
    for s in moves:
        if terminal and s == goal:
            continue
        best = max(q[(s, a)] for a in moves[s])
        if s == goal and stay_value is not None:
            best = max(best, stay_value)
        assert v[s] == pytest.approx(best, abs=1e-12), f"{s}: V {v[s]} but the best action is worth {best}"


def qroute_q_by_move(layout, q_column) -> dict[tuple[str, str], float]:
    names = layout.names
    return {(names[int(s)], names[int(t)]): float(x) for s, t, x in zip(layout.sources, layout.targets, q_column)}


def moves_of(layout) -> dict[str, dict[str, float]]:
    """A layout's moves as a plain table (used only to read a layout whose moves the test did not write)."""
    names = layout.names
    table = {n: {} for n in names}
    for s, t, d in zip(layout.sources.tolist(), layout.targets.tolist(), layout.distances.tolist()):
        table[names[s]][names[t]] = d
    return table


def env_for(layout, goals, slip, **options):
    plan = plan_training(layout, TrainingOptions(slip=slip, goals=tuple(goals), **options))
    return Environment(layout, plan.goals, plan.rewards, plan.slip)


# ----------------------------------------------------------------------------------------------
# 1. The slip model, sampled


def executed_frequencies(env, layout, chosen_move: int, samples: int, seed: int) -> dict[str, float]:
    made = env.executed(np.full(samples, chosen_move, dtype=np.int64), np.random.default_rng(seed))
    assert np.all(layout.sources[made] == layout.sources[chosen_move])  # a slip is another move of the same location
    counts = np.bincount(layout.targets[made], minlength=layout.size)
    return {layout.names[i]: counts[i] / samples for i in range(layout.size) if counts[i]}


def move_id(layout, a: str, b: str) -> int:
    s, t = layout.index(a), layout.index(b)
    return next(m for m in layout.moves_from(s) if layout.targets[m] == t)


def assert_within_sampling_error(freq: dict[str, float], expected: dict[str, float], samples: int):
    assert set(freq) == {k for k, p in expected.items() if p > 0}, (freq, expected)
    for k, p in expected.items():
        se = math.sqrt(p * (1 - p) / samples)
        assert abs(freq.get(k, 0.0) - p) <= 5 * se + 1e-12, f"{k}: {freq.get(k, 0.0)} vs {p} (5 SE = {5 * se:.4g})"


def test_seed_slip_is_80_10_10_at_a_location_with_three_moves():
    # The tutorial's slip: the chosen move 0.8, the other two 0.1 each, is P = 0.2 at a location with
    # three moves. Guitar L8 has three: L5, L7, L9.
    layout = load_layout(GUITAR)
    assert sorted(layout.names[t] for t in layout.targets[list(layout.moves_from(layout.index("L8")))]) == ["L5", "L7", "L9"]
    env = env_for(layout, ["L1"], 0.2)
    samples = 200_000
    for chosen, others in (("L5", ("L7", "L9")), ("L9", ("L5", "L7"))):
        freq = executed_frequencies(env, layout, move_id(layout, "L8", chosen), samples, seed=1)
        assert_within_sampling_error(freq, {chosen: 0.8, others[0]: 0.1, others[1]: 0.1}, samples)


def test_slip_spreads_evenly_over_the_other_moves_of_a_hub():
    layout = parse_layout_yaml("""
locations: [H, N, E, S, W]
adjacency:
  H: [N, E, S, W]
""")
    env = env_for(layout, ["N"], 0.3)
    samples = 200_000
    freq = executed_frequencies(env, layout, move_id(layout, "H", "E"), samples, seed=2)
    assert_within_sampling_error(freq, {"E": 0.7, "N": 0.1, "S": 0.1, "W": 0.1}, samples)


def test_a_location_with_a_single_move_always_makes_it():
    layout = load_layout(GUITAR)  # L1's only move is to L2
    env = env_for(layout, ["L9"], 0.5)
    made = env.executed(np.full(10_000, move_id(layout, "L1", "L2")), np.random.default_rng(0))
    assert np.all(made == move_id(layout, "L1", "L2"))


def test_slip_frequencies_for_every_move_at_once():
    # One batch mixing every move of the guitar layout; each chosen move's outcomes follow the model.
    layout = load_layout(GUITAR)
    slip, per_move = 0.2, 40_000
    env = env_for(layout, ["L1"], slip)
    chosen = np.repeat(np.arange(layout.move_count), per_move)
    made = env.executed(chosen, np.random.default_rng(3))
    table = moves_of(layout)
    names = layout.names
    for m in range(layout.move_count):
        here, there = names[layout.sources[m]], names[layout.targets[m]]
        outcome = made[chosen == m]
        counts = np.bincount(layout.targets[outcome], minlength=layout.size)
        freq = {names[i]: counts[i] / per_move for i in range(layout.size) if counts[i]}
        assert_within_sampling_error(freq, slip_outcomes(table, here, there, slip), per_move)


def test_no_slip_makes_exactly_the_chosen_moves():
    layout = load_layout(GUITAR)
    env = env_for(layout, ["L1"], 0.0)
    chosen = np.arange(layout.move_count)
    assert np.array_equal(env.executed(chosen, np.random.default_rng(0)), chosen)


# ----------------------------------------------------------------------------------------------
# 2. Value iteration against Bellman equations solved by hand

CORRIDOR = """
name: corridor
locations: [A, B, C]
adjacency:
  A: [B]
  B: [C]
rewards:
  scheme: {scheme}
  goal: 10
"""


def test_value_iteration_corridor_living_penalty_by_hand():
    # A - B - C, goal C, slip 0.2, gamma 1; every move costs 1, arriving at C pays 10 more (9 net).
    # A and C have one move each, so they always make it; at B the chosen move is made with 0.8.
    #   V(C) = 0 (terminal)
    #   V(A) = Q(A->B) = -1 + V(B)
    #   Q(B->C) = 0.8 (-1 + 10 + V(C)) + 0.2 (-1 + V(A)) = 7 + 0.2 V(A)
    #   Q(B->A) = 0.8 (-1 + V(A)) + 0.2 (9 + V(C))      = 1 + 0.8 V(A)
    # With B -> C:  V(B) = 7 + 0.2 (V(B) - 1)  =>  V(B) = 6.8 / 0.8 = 8.5,  V(A) = 7.5.
    # Then Q(B->A) = 1 + 6 = 7 < 8.5, so B -> C is greedy in its own values: optimal.
    #   Q(C->B) = -1 + V(B) = 7.5 (the goal's own move, never taken)
    layout = parse_layout_yaml(CORRIDOR.format(scheme="living-penalty"))
    env = env_for(layout, ["C"], 0.2)
    assert env.rewards.scheme == "living-penalty" and env.rewards.gamma == 1.0
    q, q_stay, _ = bellman_values(env)
    got = qroute_q_by_move(layout, q[:, 0])
    assert got == pytest.approx({("A", "B"): 7.5, ("B", "C"): 8.5, ("B", "A"): 7.0, ("C", "B"): 7.5}, abs=1e-6)
    v = env.values(q, q_stay)[:, 0]
    assert v.tolist() == pytest.approx([7.5, 8.5, 0.0], abs=1e-6)


def test_value_iteration_corridor_destination_bonus_by_hand():
    # A - B - C, goal C, slip 0.2, gamma 0.75, every move pays 1, staying at C pays 10 (no slip on staying).
    #   Q(C, stay) = 10 + 0.75 V(C); staying forever: V(C) = 10 / 0.25 = 40
    #   V(A) = Q(A->B) = 1 + 0.75 V(B)
    #   V(B) = Q(B->C) = 0.8 (1 + 0.75 V(C)) + 0.2 (1 + 0.75 V(A)) = 25 + 0.15 V(A)
    #        = 25 + 0.15 (1 + 0.75 V(B))  =>  V(B) = 25.15 / 0.8875 = 2012/71,  V(A) = 1580/71
    #   Q(B->A) = 0.8 (1 + 0.75 V(A)) + 0.2 (1 + 0.75 V(C)) = 7 + 948/71 < V(B)
    #   Q(C->B) = 1 + 0.75 V(B) = 1580/71 < 40: so staying at C and B -> C are optimal.
    vb, va = Fraction(2012, 71), Fraction(1580, 71)
    assert vb == Fraction(25) + Fraction(15, 100) * (1 + Fraction(3, 4) * vb)  # the hand solution solves the equations
    layout = parse_layout_yaml(CORRIDOR.format(scheme="destination-bonus"))
    env = env_for(layout, ["C"], 0.2)
    assert env.rewards.scheme == "destination-bonus" and env.rewards.gamma == 0.75
    q, q_stay, _ = bellman_values(env)
    got = qroute_q_by_move(layout, q[:, 0])
    assert got == pytest.approx(
        {("A", "B"): float(va), ("B", "C"): float(vb), ("B", "A"): float(7 + Fraction(948, 71)), ("C", "B"): float(va)}, abs=1e-6
    )
    assert float(q_stay[0]) == pytest.approx(40.0, abs=1e-6)
    assert env.values(q, q_stay)[:, 0].tolist() == pytest.approx([float(va), float(vb), 40.0], abs=1e-6)


def test_train_value_iteration_cli_shows_the_hand_solved_q_values(run, write_layout, tmp_path):
    path = write_layout(CORRIDOR.format(scheme="destination-bonus"), name="corridor.yaml")
    model = tmp_path / "corridor.npz"
    result = run(["train", path, "--method", "value-iteration", "--slip", "0.2", "--goal", "C", "--model", model])
    assert result.exit_code == 0, result.stderr
    assert "value iteration converged in" in result.stderr
    shown = run(["show-qtable", "--goal", "C", "--format", "csv", "--model", model])
    rows = list(csv.reader(io.StringIO(shown.stdout)))
    assert rows[0] == ["goal", "from", "to", "q"]
    got = {(a, b): float(x) for _, a, b, x in rows[1:]}
    expected = {("A", "B"): 1580 / 71, ("B", "A"): 7 + 948 / 71, ("B", "C"): 2012 / 71, ("C", "B"): 1580 / 71, ("C", "C"): 40.0}
    assert got == pytest.approx(expected, rel=1e-6)  # float32 Q-values


# The trap: from S the short route S -> H -> G (2 moves) passes the hub H, whose slips (0.1 each)
# go back to S or into a one-way detour T1 -> ... -> T6 -> S; the safe route S -> A -> B -> G
# (3 moves) is one-way, so A and B always make their move. Without slip the hub route wins; with
# slip 0.2 the detour's cost makes the safe route better.
TRAP = """
name: trap
locations: [S, H, A, B, G, T1, T2, T3, T4, T5, T6]
adjacency:
  S: [H]
  H: [G]
one_way:
  S: [A]
  A: [B]
  B: [G]
  H: [T1]
  T1: [T2]
  T2: [T3]
  T3: [T4]
  T4: [T5]
  T5: [T6]
  T6: [S]
rewards:
  scheme: living-penalty
  goal: 10
"""
TRAP_MOVES = {
    "S": {"H": 1.0, "A": 1.0},
    "H": {"S": 1.0, "G": 1.0, "T1": 1.0},
    "A": {"B": 1.0},
    "B": {"G": 1.0},
    "G": {"H": 1.0},
    "T1": {"T2": 1.0},
    "T2": {"T3": 1.0},
    "T3": {"T4": 1.0},
    "T4": {"T5": 1.0},
    "T5": {"T6": 1.0},
    "T6": {"S": 1.0},
}
TRAP_POLICY = {"S": "A", "H": "G", "A": "B", "B": "G", "T1": "T2", "T2": "T3", "T3": "T4", "T4": "T5", "T5": "T6", "T6": "S"}


def test_trap_layout_moves_are_as_written():
    assert moves_of(parse_layout_yaml(TRAP)) == TRAP_MOVES


def test_value_iteration_trap_gamma_one_by_hand():
    # Bellman equations of the policy S -> A, H -> G (goal G, slip 0.2, gamma 1, move -1, arrival +10):
    #   V(B) = -1 + 10 = 9,  V(A) = -1 + V(B) = 8
    #   V(T6) = -1 + V(S), ..., V(T1) = -6 + V(S)
    #   V(H) = 0.8 * 9 + 0.1 (-1 + V(S)) + 0.1 (-1 + V(T1)) = 6.4 + 0.2 V(S)
    #   V(S) = 0.8 (-1 + V(A)) + 0.2 (-1 + V(H)) = 5.4 + 0.2 V(H)
    # so V(S) = 5.4 + 0.2 (6.4 + 0.2 V(S)) => 0.96 V(S) = 6.68 => V(S) = 167/24, V(H) = 187/24.
    # Written as a linear system in (V(S), V(H)) and solved with numpy:
    a = np.array([[1.0, -0.2], [-0.2, 1.0]])
    b = np.array([5.4, 6.4])
    vs, vh = np.linalg.solve(a, b)
    assert (vs, vh) == pytest.approx((167 / 24, 187 / 24), abs=1e-12)
    v = {"S": vs, "H": vh, "A": 8.0, "B": 9.0, "G": 0.0, **{f"T{i}": vs - (7 - i) for i in range(1, 7)}}
    reward = living_penalty_reward(TRAP_MOVES, "G", 10.0)
    # the same values from the general fixed-policy solve, and the policy is greedy in them: optimal
    assert solve_policy(TRAP_MOVES, TRAP_POLICY, 0.2, 1.0, reward, "G") == pytest.approx(v, abs=1e-9)
    hand_q = q_of(TRAP_MOVES, v, 0.2, 1.0, reward)
    assert_greedy_in_its_own_values(TRAP_MOVES, v, hand_q, "G")
    assert hand_q[("S", "H")] < v["S"]  # with slip, the short route through the hub is worse
    layout = parse_layout_yaml(TRAP)
    env = env_for(layout, ["G"], 0.2)
    q, q_stay, _ = bellman_values(env)
    assert qroute_q_by_move(layout, q[:, 0]) == pytest.approx(hand_q, abs=1e-6)
    values = env.values(q, q_stay)[:, 0]
    assert dict(zip(layout.names, values.tolist())) == pytest.approx(v, abs=1e-6)


@pytest.mark.parametrize("gamma", [0.9, 0.99])
def test_value_iteration_trap_discounted_matches_linear_solve(gamma):
    # Same layout, gamma below 1: V = (I - gamma P_pi)^-1 R_pi for the policy that is greedy in its own values.
    reward = living_penalty_reward(TRAP_MOVES, "G", 10.0)
    best = None
    for choice in itertools.product(*(TRAP_MOVES[s] for s in ("S", "H"))):  # the only locations with a choice
        policy = dict(TRAP_POLICY, S=choice[0], H=choice[1])
        v = solve_policy(TRAP_MOVES, policy, 0.2, gamma, reward, "G")
        hand_q = q_of(TRAP_MOVES, v, 0.2, gamma, reward)
        if all(v[s] >= max(hand_q[(s, a)] for a in TRAP_MOVES[s]) - 1e-12 for s in TRAP_MOVES if s != "G"):
            best = (v, hand_q)
    assert best is not None, "some policy is greedy in its own values"
    v, hand_q = best
    layout = parse_layout_yaml(TRAP)
    env = env_for(layout, ["G"], 0.2, gamma=gamma)
    assert env.rewards.gamma == gamma
    q, q_stay, _ = bellman_values(env)
    assert qroute_q_by_move(layout, q[:, 0]) == pytest.approx(hand_q, abs=1e-6)
    assert dict(zip(layout.names, env.values(q, q_stay)[:, 0].tolist())) == pytest.approx(v, abs=1e-6)


def test_train_value_iteration_cli_takes_the_safe_route_under_slip(run, write_layout, tmp_path):
    path = write_layout(TRAP, name="trap.yaml")
    for slip, expected in (("0", "S → H → G\n"), ("0.2", "S → A → B → G\n")):
        model = tmp_path / f"trap-{slip}.npz"
        result = run(["train", path, "--method", "value-iteration", "--slip", slip, "--model", model])
        assert result.exit_code == 0, result.stderr
        assert run(["route", "S", "G", "--model", model]).stdout == expected
        check = run(["check", "--format", "json", "--model", model])
        assert check.exit_code == 0 and json.loads(check.stdout)["optimal_fraction"] == 1.0
    shown = run(["show-qtable", "--goal", "G", "--format", "csv", "--model", tmp_path / "trap-0.2.npz"])
    got = {(a, b): float(x) for _, a, b, x in list(csv.reader(io.StringIO(shown.stdout)))[1:]}
    assert got[("S", "A")] == pytest.approx(167 / 24, rel=1e-6)
    assert got[("H", "G")] == pytest.approx(187 / 24, rel=1e-6)


@pytest.mark.parametrize("method", ["q-learning", "sarsa"])
def test_learning_under_slip_takes_the_safe_route_too(run, write_layout, tmp_path, method):
    path = write_layout(TRAP, name="trap.yaml")
    model = tmp_path / "trap.npz"
    assert run(["train", path, "--method", method, "--slip", "0.2", "--goal", "G", "--model", model]).exit_code == 0
    assert run(["route", "S", "G", "--model", model]).stdout == "S → A → B → G\n"


# ----------------------------------------------------------------------------------------------
# 3. policy_values against a direct linear solve


def direct_policy_values(layout, model, column: int, slip: float, stay_at_goal: bool) -> np.ndarray:
    """(I - gamma P_pi) V = R_pi for the model's greedy policy toward one goal, built from the layout."""
    goal = int(model.goals[column])
    gamma = model.rewards.gamma
    n = layout.size
    a, b = np.eye(n), np.zeros(n)
    for s in range(n):
        if s == goal:
            if stay_at_goal:
                a[s, s] -= gamma
                b[s] = layout.goal_reward(goal)
            continue  # living-penalty: V(goal) = 0
        chosen = int(model.best_moves[s, column])
        own = list(layout.moves_from(s))
        for m in own:
            p = 1.0 if len(own) == 1 else ((1 - slip) if m == chosen else slip / (len(own) - 1))
            t = int(layout.targets[m])
            if model.rewards.terminal:
                b[s] += p * (-layout.distances[m] + (layout.goal_reward(goal) if t == goal else 0.0))
                if t != goal:
                    a[s, t] -= gamma * p
            else:
                b[s] += p * model.rewards.move
                a[s, t] -= gamma * p
    return np.linalg.solve(a, b)


@pytest.mark.parametrize(
    "layout_path, options",
    [
        (GUITAR, dict(rewards="living-penalty")),
        (GUITAR, dict(rewards="destination-bonus")),
        (GUITAR, dict(rewards="living-penalty", episodes=3)),  # an under-trained, far from optimal policy
        (SMALL, dict(rewards="living-penalty", goals=("Packing", "Dock", "r3c5"))),
    ],
)
def test_policy_values_is_the_exact_solution_for_the_greedy_policy(layout_path, options):
    layout = load_layout(layout_path)
    model = train(plan_training(layout, TrainingOptions(slip=0.2, **options)))
    env = model.environment
    policy = model.best_moves.copy()
    stay = not model.rewards.terminal
    if stay:
        policy[model.goals, np.arange(len(model.goals))] = STAY
    got = policy_values(env, policy)
    for column in range(len(model.goals)):
        exact = direct_policy_values(layout, model, column, 0.2, stay)
        # policy_values iterates until a sweep changes values by 1e-10 of the largest: its error is
        # that over (1 - the chain's contraction), ~1e-9 of the value for these policies; check()
        # allows 1e-6 of the value for rounding.
        assert got[:, column] == pytest.approx(exact, rel=1e-8, abs=1e-6)


# ----------------------------------------------------------------------------------------------
# 7. Distances

DETOUR = """
name: detour
locations: [A, B, C, D]
adjacency:
  A: {B: 3.5, C: 1}
  C: {D: 0.5}
one_way:
  D: {B: 1}
"""


def test_distance_layout_trains_with_living_penalty_and_takes_the_shorter_detour(run, write_layout, tmp_path):
    # A -> B directly is 1 move of 3.5; A -> C -> D -> B is 3 moves of 1 + 0.5 + 1 = 2.5.
    path = write_layout(DETOUR, name="detour.yaml")
    model = tmp_path / "detour.npz"
    result = run(["train", path, "--model", model])
    assert result.exit_code == 0, result.stderr
    first = result.stderr.splitlines()[0]
    assert "living-penalty rewards" in first and "gamma 1" in first
    assert "follow a shortest route (distance)" in result.stderr
    routed = run(["route", "A", "B", "--format", "json", "--model", model])
    assert routed.stdout == '{"start": "A", "goal": "B", "via": [], "route": ["A", "C", "D", "B"], "hops": 3, "distance": 2.5}\n'
    # D -> B is one-way: the way back is the direct 3.5
    back = run(["route", "B", "A", "--format", "json", "--model", model])
    assert json.loads(back.stdout)["route"] == ["B", "A"] and json.loads(back.stdout)["distance"] == 3.5
    assert run(["route", "B", "D", "--model", model]).stdout == "B → A → C → D\n"


def test_destination_bonus_on_a_weighted_layout_is_refused(run, write_layout, model_path):
    path = write_layout(DETOUR, name="detour.yaml")
    result = run(["train", path, "--rewards", "destination-bonus"])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr == (
        "error: destination-bonus rewards pay every move the same, so they would ignore this "
        "layout's distances; use --rewards living-penalty\n"
    )
    assert not model_path.exists()


def random_weighted_layout(seed: int) -> tuple[str, list[tuple[str, str, float]]]:
    """A connected layout of 15-40 locations: a random two-way spanning tree, extra two-way moves and
    some one-way moves, with distances that are multiples of 0.25. Returns the YAML and the moves."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(15, 41))
    names = [f"P{i}" for i in range(n)]
    two_way: dict[tuple[int, int], float] = {}
    one_way: dict[tuple[int, int], float] = {}
    for i in range(1, n):
        two_way[(int(rng.integers(0, i)), i)] = float(rng.integers(1, 21)) / 4
    for _ in range(n):
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        if (a, b) not in two_way and (b, a) not in two_way:
            two_way[(a, b)] = float(rng.integers(1, 21)) / 4
    for _ in range(n // 2):
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        if (a, b) not in two_way and (b, a) not in two_way and (a, b) not in one_way:
            one_way[(a, b)] = float(rng.integers(1, 9)) / 4

    def section(pairs):
        by_origin: dict[int, list[str]] = {}
        for (a, b), d in pairs.items():
            by_origin.setdefault(a, []).append(f"{names[b]}: {d}")
        return "".join(f"  {names[a]}: {{{', '.join(items)}}}\n" for a, items in sorted(by_origin.items()))

    text = f"name: weighted-{seed}\nlocations: [{', '.join(names)}]\nadjacency:\n{section(two_way)}"
    if one_way:
        text += f"one_way:\n{section(one_way)}"
    edges = [(names[a], names[b], d) for (a, b), d in two_way.items()] + [(names[b], names[a], d) for (a, b), d in two_way.items()]
    edges += [(names[a], names[b], d) for (a, b), d in one_way.items()]
    return text, edges


@pytest.mark.parametrize("seed", range(6))
def test_random_weighted_layout_every_route_has_the_dijkstra_distance(run, write_layout, tmp_path, seed):
    text, edges = random_weighted_layout(seed)
    path = write_layout(text, name=f"weighted-{seed}.yaml")
    model = tmp_path / "w.npz"
    result = run(["train", path, "--model", model])
    assert result.exit_code == 0, result.stderr
    assert "living-penalty rewards" in result.stderr.splitlines()[0]
    graph = nx.DiGraph()
    graph.add_weighted_edges_from(edges)
    names = sorted(graph.nodes)
    pairs = [(a, b) for a in names for b in names if a != b]
    routed = run(["route", "--pairs", "-", "--format", "json", "--model", model], input="".join(f"{a}\t{b}\n" for a, b in pairs))
    assert routed.exit_code == 0, routed.stderr
    records = [json.loads(line) for line in routed.stdout.splitlines()]
    assert len(records) == len(pairs)
    lengths = dict(nx.all_pairs_dijkstra_path_length(graph))
    fewer_hops_longer = 0
    for record, (a, b) in zip(records, pairs):
        stops = record["route"]
        assert (record["start"], record["goal"], stops[0], stops[-1]) == (a, b, a, b)
        walked = sum(graph[x][y]["weight"] for x, y in zip(stops, stops[1:]))  # raises if a move is not allowed
        assert walked == lengths[a][b], f"{' -> '.join(stops)} is {walked}, Dijkstra says {lengths[a][b]}"
        assert record["distance"] == pytest.approx(walked, rel=1e-12)
        assert record["hops"] == len(stops) - 1
        fewer_hops_longer += record["hops"] > nx.shortest_path_length(graph, a, b)
    assert fewer_hops_longer > 0  # the distances matter: some shortest routes are not the fewest-hops ones


# ----------------------------------------------------------------------------------------------
# 8. Reproducibility


def trained_q(run, tmp_path, name, args):
    model = tmp_path / f"{name}.npz"
    result = run(["train", GUITAR, *args, "--model", model])
    assert result.exit_code == 0, result.stderr
    m = load_model(model)
    return m.q, m.q_stay


def test_same_seed_identical_q_for_sarsa(run, tmp_path):
    # (Without slip SARSA's exploration fades to greedy and its float32 values settle on the same
    # fixed point whatever the seed, so only sameness is asserted here.)
    q1, stay1 = trained_q(run, tmp_path, "a", ["--method", "sarsa", "--seed", "5"])
    q2, stay2 = trained_q(run, tmp_path, "b", ["--method", "sarsa", "--seed", "5"])
    assert q1.tobytes() == q2.tobytes() and stay1.tobytes() == stay2.tobytes()


@pytest.mark.parametrize(
    "args",
    [
        ["--method", "sarsa", "--slip", "0.2"],
        ["--slip", "0.2"],
        ["--slip", "0.2", "--explore", "softmax"],
    ],
    ids=["sarsa-slip", "q-learning-slip", "softmax-slip"],
)
def test_under_slip_same_seed_identical_q_other_seed_different_q(run, tmp_path, args):
    q1, stay1 = trained_q(run, tmp_path, "a", [*args, "--seed", "5"])
    q2, stay2 = trained_q(run, tmp_path, "b", [*args, "--seed", "5"])
    q3, _ = trained_q(run, tmp_path, "c", [*args, "--seed", "6"])
    assert q1.tobytes() == q2.tobytes() and stay1.tobytes() == stay2.tobytes()
    assert not np.array_equal(q1, q3)


def test_check_readme_example(run):
    # README: qroute train layouts/guitar.yaml --slip 0.2 && qroute check
    assert run(["train", GUITAR, "--slip", "0.2"]).exit_code == 0
    result = run(["check"])
    assert result.exit_code == 0
    assert result.stdout == (
        "optimal_fraction 1 (72 of 72 pairs optimal against the exact Bellman values under slip, tolerance 0.5)\nworst_gap 0\n"
    )
