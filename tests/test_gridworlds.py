"""The textbook grid worlds: compass actions, sideways slip, hazards, values.

Judged by numbers nobody on the project computed: Russell & Norvig's 4x3 utilities and policy,
Gymnasium's FrozenLake transition model (``env.unwrapped.P``) and its exact values, the
on-policy/off-policy contrast of Sutton & Barto's cliff walking."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from helpers import LAYOUTS, assert_clean_error

from qroute.errors import LayoutError
from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.mdp.environment import Environment, Rewards
from qroute.mdp.exact import expected_move_values
from qroute.model.trained import load_model

AIMA = LAYOUTS / "aima-4x3.yaml"
FROZEN = LAYOUTS / "frozen-lake-4x4.yaml"
CLIFF = LAYOUTS / "cliff-walking.yaml"

# AIMA (3rd ed.), figure 17.3: utilities of the 4x3 world, gamma 1, R = -0.04; top row first
BOOK_UTILITIES = {
    "r0c0": 0.812,
    "r0c1": 0.868,
    "r0c2": 0.918,
    "r1c0": 0.762,
    "r1c2": 0.660,
    "r2c0": 0.705,
    "r2c1": 0.655,
    "r2c2": 0.611,
    "r2c3": 0.388,
}
# figure 17.2 (R = -0.04): the optimal policy
BOOK_POLICY = {
    "r0c0": "r0c1",
    "r0c1": "r0c2",
    "r0c2": "r0c3",
    "r1c0": "r0c0",
    "r1c2": "r0c2",
    "r2c0": "r1c0",
    "r2c1": "r2c0",
    "r2c2": "r2c1",
    "r2c3": "r2c2",
}


def trained(run, tmp_path, layout, *extra, name="m.npz"):
    model = tmp_path / name
    result = run(["train", layout, "--model", model, *extra])
    assert result.exit_code == 0, result.stderr
    return model


def values_csv(run, model, *extra) -> dict[str, str]:
    result = run(["show-values", "--model", model, "--format", "csv", *extra])
    assert result.exit_code == 0, result.stderr
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert list(rows[0]) == ["location", "value"]
    return {row["location"]: row["value"] for row in rows}


# ----------------------------------------------------------------------------------------------
# AIMA 4x3


def test_aima_value_iteration_prints_the_books_utilities(run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", "value-iteration")
    values = values_csv(run, model)
    assert {k: round(float(v), 3) for k, v in values.items() if k in BOOK_UTILITIES} == BOOK_UTILITIES
    assert values["r0c3"] == values["r1c3"] == "0"  # the goal and the hazard are terminal: worth 0 after arriving
    table = run(["show-values", "--model", model, "--format", "table"])
    assert table.stdout.splitlines() == [
        " 0.812 0.868 0.918     G",
        " 0.762###### 0.660     X",
        " 0.705 0.655 0.611 0.388",
        "value: 0.388                          0.918   G goal   X hazard",
    ]
    as_json = [json.loads(line) for line in run(["show-values", "--model", model, "--format", "json"]).stdout.splitlines()]
    assert as_json[0] == {"location": "r0c0", "value": pytest.approx(0.8115582, abs=1e-6)}


def test_aima_policy_is_the_books(run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", "value-iteration")
    result = run(["show-policy", "--model", model, "--format", "csv"])
    policy = {row["location"]: row["next"] for row in csv.DictReader(io.StringIO(result.stdout))}
    assert {k: policy[k] for k in BOOK_POLICY} == BOOK_POLICY


@pytest.mark.parametrize("method", ["q-learning", "sarsa"])
def test_aima_learned_by_default_passes_check(method, run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", method)
    result = run(["check", "--model", model, "--yardstick", "optimal"])  # SARSA's default yardstick is arrival
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("optimal_fraction 1 (90 of 90 pairs optimal against the exact Bellman values under slip")


def test_aima_simulate_reports_hazard_rate_beside_success(run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", "value-iteration")
    result = run(["simulate", "r2c3", "r0c3", "--trips", "4000", "--model", model, "--format", "json"])
    assert result.exit_code == 0, result.stderr
    stats = json.loads(result.stdout)
    # from r2c3 the book's policy heads west, away from the -1 cell: some trips still slip into it
    assert stats["success_rate"] + stats["hazard_rate"] == pytest.approx(1.0)
    assert 0.0 < stats["hazard_rate"] < 0.2
    # the mean return of the trips estimates the exact utility 0.388
    assert stats["mean_return"] == pytest.approx(0.388, abs=0.03)


def test_sampled_sideways_slip_matches_the_exact_expectation():
    layout = load_layout(AIMA)
    env = Environment(layout, np.array([layout.index("r0c3")]), Rewards("living-penalty", 1.0, 1.0, 1.0, 0.04), 0.2)
    v = np.arange(layout.size, dtype=np.float64)[:, None] * 0.01
    exact = expected_move_values(env, v)[:, 0]
    rng = np.random.default_rng(3)
    moves = np.repeat(np.arange(layout.move_count), 40_000)
    made = env.executed(moves, rng)
    sampled = env.td_targets(made, v[layout.targets[made]].copy())[:, 0].reshape(layout.move_count, -1).mean(axis=1)
    assert np.abs(sampled - exact).max() < 0.01
    # each chosen heading: itself with 0.8, the two at right angles with 0.1 each, never backwards
    here = layout.index("r2c1")
    north = layout.indptr[here]
    counts = np.bincount(env.executed(np.full(100_000, north), rng) - north, minlength=4) / 100_000
    assert counts[[0, 1, 3]] == pytest.approx([0.8, 0.1, 0.1], abs=0.01) and counts[2] == 0


# ----------------------------------------------------------------------------------------------
# FrozenLake against Gymnasium

gymnasium = pytest.importorskip("gymnasium")
GYM_HEADING = {0: 3, 1: 2, 2: 1, 3: 0}  # gym's LEFT DOWN RIGHT UP -> qroute's W S E N


def frozen_lake():
    env = gymnasium.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    return env.unwrapped.P, ["".join(ch.decode() for ch in row) for row in env.unwrapped.desc.tolist()]


def test_frozen_lake_transitions_match_gymnasium_one_by_one():
    P, desc = frozen_lake()
    layout = load_layout(FROZEN)
    env = Environment(layout, np.array([layout.index("Goal")]), Rewards("living-penalty", 1.0, 1.0, 1.0, 0.0), layout.slip)
    compared = 0
    for state, actions in P.items():
        r, c = divmod(state, 4)
        if desc[r][c] in "HG":  # gym keeps terminal states with a self-loop; qroute ends the trip there
            assert all(len(outcomes) == 1 and outcomes[0][3] for outcomes in actions.values())
            continue
        here = layout.index(f"r{r}c{c}")
        for action, outcomes in actions.items():
            move = layout.indptr[here] + GYM_HEADING[action]
            expected: dict[int, float] = {}
            reward = 0.0
            for p, nxt, r_, _ in outcomes:
                expected[nxt] = expected.get(nxt, 0.0) + p
                reward += p * r_
            got = {}
            for target in range(layout.size):  # P(target) = E[V(s')] with V the indicator of target
                v = np.zeros((layout.size, 1))
                v[target] = 1.0
                v[env.hazards] = 0.0
                probability = expected_move_values(env, v)[move, 0] - expected_move_values(env, np.zeros_like(v))[move, 0]
                if probability > 0:
                    tr, tc = layout.grid.location_cell[target]
                    got[int(tr) * 4 + int(tc)] = probability
            hazards = {nxt: p for nxt, p in expected.items() if desc[nxt // 4][nxt % 4] == "H"}
            assert {k: pytest.approx(p, abs=1e-15) for k, p in expected.items() if k not in hazards} == got
            assert sum(hazards.values()) == pytest.approx(1.0 - sum(got.values()), abs=1e-15)  # the rest falls into holes
            # arriving in a hole pays 0, at the goal 1: the expected reward of the move is gym's
            assert expected_move_values(env, np.zeros((layout.size, 1)))[move, 0] == pytest.approx(reward, abs=1e-15)
            compared += 1
    assert compared == 11 * 4


def gym_value_iteration(P, gamma: float) -> np.ndarray:
    v = np.zeros(len(P))
    for _ in range(10_000):
        new = np.array([max(sum(p * (r + gamma * v[n] * (not done)) for p, n, r, done in P[s][a]) for a in P[s]) for s in P])
        if np.abs(new - v).max() < 1e-13:
            break
        v = new
    return new


def test_frozen_lake_values_match_value_iteration_on_gymnasiums_model(run, tmp_path):
    P, desc = frozen_lake()
    model = trained(run, tmp_path, FROZEN, "--method", "value-iteration", "--gamma", "0.9")
    values = values_csv(run, model)
    oracle = gym_value_iteration(P, 0.9)
    for state in range(16):
        r, c = divmod(state, 4)
        name = {(0, 0): "Start", (3, 3): "Goal"}.get((r, c), f"r{r}c{c}")
        if desc[r][c] in "HG":
            assert values[name] == "0"
        else:
            assert float(values[name]) == pytest.approx(oracle[state], abs=1e-6), name


def test_frozen_lake_without_discount_is_refused(run, model_path):
    result = run(["train", FROZEN])
    assert_clean_error(
        result,
        2,
        f"{FROZEN}: with no living penalty and gamma 1, every route to a goal is worth the goal reward, "
        "however long it is; use gamma below 1 (--gamma) or a living penalty",
    )
    assert not model_path.exists()


# ----------------------------------------------------------------------------------------------
# Cliff walking: off-policy Q-learning along the edge, on-policy SARSA further away


def route_of(run, model) -> list[str]:
    result = run(["route", "Start", "Goal", "--model", model, "--format", "json"])
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout)["route"]


def test_cliff_walking_q_learning_runs_along_the_edge(run, tmp_path):
    model = trained(run, tmp_path, CLIFF, "--goal", "Goal")
    route = route_of(run, model)
    assert route == ["Start"] + [f"r2c{c}" for c in range(12)] + ["Goal"]
    assert len(route) - 1 == 13


def test_cliff_walking_sarsa_learns_the_safer_path(run, tmp_path):
    model = trained(run, tmp_path, CLIFF, "--goal", "Goal", "--method", "sarsa", "--epsilon", "0.1", "--decay", "1")
    route = route_of(run, model)
    assert len(route) - 1 > 13
    rows = [int(name[1:].split("c")[0]) for name in route[1:-1]]
    assert min(rows) <= 1  # it climbs away from the edge
    assert "r2c5" not in route and "r2c6" not in route  # the middle of the edge is avoided


# ----------------------------------------------------------------------------------------------
# Compass moves and bad input


def test_compass_cells_have_every_heading_and_bumps_stay():
    layout = parse_layout_yaml("grid: |\n  ..\n  #.\nactions: compass\n")
    names = layout.names
    assert [
        [names[int(t)] for t in layout.targets[layout.moves_from(s).start : layout.moves_from(s).stop]] for s in range(layout.size)
    ] == [
        ["r0c0", "r0c1", "r0c0", "r0c0"],  # N (edge) E S (blocked) W (edge)
        ["r0c1", "r0c1", "r1c1", "r0c0"],
        ["r0c1", "r1c1", "r1c1", "r1c1"],
    ]
    eight = parse_layout_yaml("grid: |\n  ..\n  ..\nactions: compass\nmoves: 8\n")
    assert eight.headings == 8 and np.all(np.diff(eight.indptr) == 8)
    assert eight.distances[:8].tolist() == [1.0, 2**0.5] * 4
    plain = parse_layout_yaml("grid: |\n  ..\n  #.\n")
    assert plain.headings == 0 and plain.slip_to == "others" and plain.move_count == 4


def test_slip_as_a_fraction_is_exact():
    layout = load_layout(FROZEN)
    assert layout.slip == 2 / 3 and layout.slip_to == "sides" and layout.spec["slip"] == "2/3"


@pytest.mark.parametrize(
    "line, message",
    [
        ("actions: headings", "'actions' must be moves or compass, got 'headings'"),
        ("slip_to: back", "'slip_to' must be others or sides, got 'back'"),
        ("moves: 6", "'moves' must be 4 (north, east, south, west) or 8 (with the diagonals), got '6'"),
        ("slip: 2/0", "slip must be a number or a fraction such as 2/3, got '2/0'"),
        ("hazards: {r0c1: -1}", "a hazard names 'r0c1', a cell that is blocked (shelving)"),
        ("hazards: {r0c2: -1}", "hazard 'r0c2' has a priority: a hazard ends a trip and is never a destination"),
        ("hazards: {Dock: -1}", "a hazard names unknown location 'Dock'"),
    ],
)
def test_bad_grid_world_keys_are_refused_with_their_line(line, message, write_layout, run, model_path):
    compass = "" if line.startswith("actions") else "actions: compass\n"
    path = write_layout(f"grid: |\n  .#.\n  ...\n{line}\npriorities: {{r0c2: 5}}\nrewards: {{scheme: living-penalty}}\n{compass}")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value).startswith(f"{path}:4: {message}")
    assert_clean_error(run(["train", path]), 2, startswith=f"{path}:4: {message}")
    assert not model_path.exists()


def test_sideways_slip_needs_compass_actions(write_layout):
    path = write_layout("grid: |\n  ...\nslip: 0.2\nslip_to: sides\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == (
        f"{path}:4: slip_to: sides needs actions: compass (a robot slipping sideways into a wall stays "
        "where it is, so every cell needs every heading)"
    )


def test_a_hazard_is_never_a_goal(run, model_path):
    assert_clean_error(
        run(["train", AIMA, "--goal", "r1c3"]), 2, "goal 'r1c3' is a hazard: a trip that arrives there ends, so it is never a destination"
    )
    result = run(["train", AIMA, "--method", "value-iteration"])
    assert "11 locations, 10 goals" in result.stderr
    assert "r1c3" not in [load_model(model_path).layout.names[g] for g in load_model(model_path).goals]


def test_hazards_refuse_destination_bonus_rewards(run, model_path):
    assert_clean_error(
        run(["train", AIMA, "--rewards", "destination-bonus"]),
        2,
        "hazards end a trip with a reward of their own, which needs terminal rewards; use --rewards living-penalty",
    )


# ----------------------------------------------------------------------------------------------
# Headings in the tables and maps


def test_qtable_and_rewards_name_compass_headings(run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", "value-iteration")
    rows = list(csv.DictReader(io.StringIO(run(["show-qtable", "--model", model, "--goal", "r0c3", "--format", "csv"]).stdout)))
    assert list(rows[0]) == ["goal", "from", "heading", "to", "q"]
    assert [(r["heading"], r["to"]) for r in rows if r["from"] == "r0c0"] == [("N", "r0c0"), ("E", "r0c1"), ("S", "r1c0"), ("W", "r0c0")]
    assert not [r for r in rows if r["from"] == "r1c3"]  # nothing leaves the hazard
    rewards = list(csv.DictReader(io.StringIO(run(["show-rewards", "--model", model, "--goal", "r0c3", "--format", "csv"]).stdout)))
    into_goal = [r for r in rewards if r["from"] == "r0c2" and r["heading"] == "E"]
    into_hazard = [r for r in rewards if r["from"] == "r1c2" and r["heading"] == "E"]
    assert float(into_goal[0]["reward"]) == pytest.approx(0.96) and float(into_hazard[0]["reward"]) == pytest.approx(-1.04)
    table = run(["show-qtable", "--model", model, "--goal", "r0c3", "--format", "table"]).stdout
    assert "┃ from          ┃          N ┃          E ┃         S ┃          W ┃" in table


def test_policy_map_marks_the_hazard(run, tmp_path):
    model = trained(run, tmp_path, AIMA, "--method", "value-iteration")
    result = run(["show-policy", "--model", model, "--format", "map"])
    assert result.stdout == "→→→G\n↑#↑X\n↑←←←\n"


def test_slip_to_option_changes_the_model(run, tmp_path):
    sides = values_csv(run, trained(run, tmp_path, AIMA, "--method", "value-iteration", name="s.npz"))
    others = values_csv(run, trained(run, tmp_path, AIMA, "--method", "value-iteration", "--slip-to", "others", name="o.npz"))
    assert round(float(sides["r0c0"]), 3) == 0.812 and float(others["r0c0"]) != pytest.approx(float(sides["r0c0"]), abs=1e-3)
    small = LAYOUTS / "small-warehouse.yaml"
    assert_clean_error(
        run(["train", small, "--slip-to", "sides"]),
        2,
        f"--slip-to sides needs a grid with 'actions: compass' (a robot slipping sideways into a wall stays where it is, "
        f"so every cell needs every heading); {small} has none",
    )


@pytest.mark.parametrize(
    "key, value, what",
    [
        ("moves", 5, "'moves' is not 8"),
        ("actions", "steps", "'actions' is not 'compass'"),
        ("slip_to", "back", "'slip_to' is not 'sides' or 'others'"),
        ("hazards", {"r0c0": "deep"}, "'hazards' is not a mapping of names to numbers"),
        ("slip", "two thirds", "'slip' is not a number"),
    ],
)
def test_a_crafted_model_spec_with_bad_grid_world_keys_is_refused(key, value, what):
    from qroute.layouts.layout import build_layout

    spec = dict(load_layout(AIMA).spec)
    spec[key] = value
    with pytest.raises(LayoutError) as err:
        build_layout(spec, source="model.npz")
    assert str(err.value) == f"model.npz: the layout spec is malformed: {what}"


def test_grid_world_keys_survive_the_model_file(run, tmp_path):
    model = trained(run, tmp_path, FROZEN, "--method", "value-iteration", "--gamma", "0.9")
    layout = load_model(model).layout
    assert (layout.headings, layout.slip_to, layout.slip, sorted(layout.hazards.values())) == (4, "sides", 2 / 3, [0.0] * 4)
