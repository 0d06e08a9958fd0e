"""Monte Carlo: `qroute simulate` (trips under slip) and `qroute values` (prediction from a trip log).

The simulated statistics are judged against exact answers of the same policy, computed here
independently of qroute from the layout's moves (a linear solve of the Markov chain the greedy
policy makes under slip); the values command against hand-computed returns.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from helpers import GUITAR

# A small weighted, slippery layout. Distances are multiples of 0.25, so every reward and every
# return is exact in binary floating point and sums do not depend on their order.
SLIPPERY_MOVES = {  # two-way moves with their distances
    ("Dock", "A"): 1.0,
    ("Dock", "B"): 2.5,
    ("A", "C"): 1.5,
    ("A", "B"): 0.5,
    ("B", "D"): 1.0,
    ("C", "Pack"): 2.0,
    ("D", "Pack"): 1.25,
}
SLIPPERY_ONE_WAY = {("C", "D"): 0.75}
SLIPPERY_NAMES = ["Dock", "A", "B", "C", "D", "Pack"]
SLIP = 0.2
GOAL_REWARD = 50.0
SLIPPERY = """
    name: slippery-aisles
    locations: [Dock, A, B, C, D, Pack]
    adjacency:
      Dock: {A: 1, B: 2.5}
      A: {C: 1.5, B: 0.5}
      B: {D: 1}
      C: {Pack: 2}
      D: {Pack: 1.25}
    one_way:
      C: {D: 0.75}
    slip: 0.2
    rewards:
      goal: 50
"""


def slippery_moves() -> dict[str, dict[str, float]]:
    """Every allowed move, from -> {to: distance}, read from the tables above (not from qroute)."""
    moves: dict[str, dict[str, float]] = {name: {} for name in SLIPPERY_NAMES}
    for (a, b), d in SLIPPERY_MOVES.items():
        moves[a][b] = d
        moves[b][a] = d
    for (a, b), d in SLIPPERY_ONE_WAY.items():
        moves[a][b] = d
    return moves


def outcome_probabilities(moves: dict[str, dict[str, float]], here: str, chosen: str) -> dict[str, float]:
    """Where a robot at ``here`` that chooses to go to ``chosen`` ends up, under slip."""
    others = [t for t in moves[here] if t != chosen]
    if not others:
        return {chosen: 1.0}
    probs = {t: SLIP / len(others) for t in others}
    probs[chosen] = 1.0 - SLIP
    return probs


def exact_policy_expectations(policy: dict[str, str], goal: str) -> tuple[dict[str, float], dict[str, float]]:
    """Expected moves and expected (gamma 1, living-penalty) return of following ``policy`` to ``goal``.

    E[steps(s)] = 1 + sum_s' P(s'|s, pi(s)) E[steps(s')] and
    V(s) = sum_s' P(s'|s, pi(s)) (-d(s, s') + 50 [s' = goal] + V(s')), with the goal absorbing
    (E[steps(goal)] = V(goal) = 0): two linear systems over the other locations.
    """
    moves = slippery_moves()
    states = [s for s in SLIPPERY_NAMES if s != goal]
    index = {s: i for i, s in enumerate(states)}
    a = np.eye(len(states))
    steps_rhs = np.ones(len(states))
    return_rhs = np.zeros(len(states))
    for s in states:
        for t, p in outcome_probabilities(moves, s, policy[s]).items():
            return_rhs[index[s]] += p * (-moves[s][t] + (GOAL_REWARD if t == goal else 0.0))
            if t != goal:
                a[index[s], index[t]] -= p
    steps = np.linalg.solve(a, steps_rhs)
    values = np.linalg.solve(a, return_rhs)
    return dict(zip(states, steps)), dict(zip(states, values))


@pytest.fixture
def slippery_model(run, write_layout, tmp_path):
    path = write_layout(SLIPPERY, name="slippery.yaml")
    model = tmp_path / "slippery.npz"
    result = run(["train", path, "--goal", "Pack", "--model", model])
    assert result.exit_code == 0, result.stderr
    assert "living-penalty rewards" in result.stderr.splitlines()[0]
    assert "slip 0.2" in result.stderr.splitlines()[0]
    return model


def learned_policy(run, model, goal: str) -> dict[str, str]:
    result = run(["show-policy", "--goal", goal, "--format", "csv", "--model", model])
    assert result.exit_code == 0, result.stderr
    rows = list(csv.reader(io.StringIO(result.stdout)))
    assert rows[0] == ["location", "next"]
    return {loc: nxt for loc, nxt in rows[1:] if loc != goal}


def parse_log(text: str) -> list[tuple[int, str, float]]:
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["trip", "location", "reward"]
    return [(int(t), loc, float(r)) for t, loc, r in rows[1:]]


def trips_of(log: list[tuple[int, str, float]]) -> dict[int, list[tuple[str, float]]]:
    trips: dict[int, list[tuple[str, float]]] = {}
    for t, loc, r in log:
        trips.setdefault(t, []).append((loc, r))
    return trips


# ----------------------------------------------------------------------------------------------
# simulate


def test_simulate_json_report_has_exactly_the_documented_keys(run, slippery_model):
    result = run(["simulate", "Dock", "Pack", "--trips", "200", "--seed", "1", "--format", "json", "--model", slippery_model])
    assert result.exit_code == 0, result.stderr
    assert result.stderr == ""
    assert result.stdout.endswith("\n") and result.stdout.count("\n") == 1
    report = json.loads(result.stdout)
    assert set(report) == {"trips", "success_rate", "mean_steps", "p95_steps", "mean_return"}
    assert report["trips"] == 200
    assert report["success_rate"] == 1.0
    # every trip makes at least the 3 moves of the shortest route Dock -> A -> C -> Pack
    assert report["mean_steps"] >= 3 and report["p95_steps"] >= 3


def test_simulate_text_report_lists_the_same_statistics(run, slippery_model):
    text = run(["simulate", "Dock", "Pack", "--trips", "300", "--seed", "4", "--model", slippery_model])
    js = run(["simulate", "Dock", "Pack", "--trips", "300", "--seed", "4", "--format", "json", "--model", slippery_model])
    assert text.exit_code == 0 and js.exit_code == 0
    report = json.loads(js.stdout)
    lines = text.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["trips", "success_rate", "mean_steps", "p95_steps", "mean_return"]
    shown = {line.split()[0]: float(line.split()[1]) for line in lines}
    for key, value in report.items():
        assert shown[key] == pytest.approx(value, rel=1e-5)


def test_simulate_mean_steps_and_return_agree_with_the_exact_expectation(run, slippery_model):
    policy = learned_policy(run, slippery_model, "Pack")
    # The shortest-distance route Dock -> A -> C -> Pack (4.5), and the learned policy is optimal under slip.
    assert policy["Dock"] == "A" and policy["A"] == "C" and policy["C"] == "Pack"
    exact_steps, exact_return = exact_policy_expectations(policy, "Pack")
    trips = 4000
    result = run(
        ["simulate", "Dock", "Pack", "--trips", trips, "--seed", "11", "--format", "json", "--log", "-", "--model", slippery_model]
    )
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stderr)
    per_trip = trips_of(parse_log(result.stdout))
    assert sorted(per_trip) == list(range(1, trips + 1))
    steps = np.array([len(per_trip[t]) for t in range(1, trips + 1)], dtype=float)
    returns = np.array([sum(r for _, r in per_trip[t]) for t in range(1, trips + 1)])
    # the report describes exactly the logged trips
    assert report["mean_steps"] == pytest.approx(steps.mean(), rel=1e-12)
    assert report["p95_steps"] == pytest.approx(np.percentile(steps, 95), rel=1e-12)
    assert report["mean_return"] == pytest.approx(returns.mean(), rel=1e-9)
    # and agrees with the exact expectation of the same policy within 4 standard errors
    se_steps = steps.std(ddof=1) / math.sqrt(trips)
    assert abs(report["mean_steps"] - exact_steps["Dock"]) < 4 * se_steps, (report["mean_steps"], exact_steps["Dock"], se_steps)
    se_return = returns.std(ddof=1) / math.sqrt(trips)
    assert abs(report["mean_return"] - exact_return["Dock"]) < 4 * se_return, (report["mean_return"], exact_return["Dock"], se_return)
    # slip really happens: more moves on average than the 3 of the route itself
    assert exact_steps["Dock"] > 3.2 and report["mean_steps"] > 3.2


def test_simulate_same_seed_same_output_other_seed_other_trips(run, slippery_model):
    args = ["simulate", "Dock", "Pack", "--trips", "500", "--format", "json", "--model", slippery_model]
    a = run(args + ["--seed", "7", "--log", "-"])
    b = run(args + ["--seed", "7", "--log", "-"])
    c = run(args + ["--seed", "8", "--log", "-"])
    assert a.exit_code == b.exit_code == c.exit_code == 0
    assert a.stdout == b.stdout and a.stderr == b.stderr
    assert a.stdout != c.stdout


def test_simulate_log_rows_are_the_moves_made_with_their_rewards(run, slippery_model):
    moves = slippery_moves()
    result = run(["simulate", "Dock", "Pack", "--trips", "400", "--seed", "3", "--log", "-", "--model", slippery_model])
    assert result.exit_code == 0, result.stderr
    log = parse_log(result.stdout)
    trips = trips_of(log)
    assert [t for t, _, _ in log] == sorted(t for t, _, _ in log)  # each trip's rows are together, in order
    slipped = 0
    for t, rows in trips.items():
        assert rows[0][0] == "Dock"
        visited = [loc for loc, _ in rows] + ["Pack"]
        assert "Pack" not in visited[:-1]  # the trip ends on arrival
        for (here, reward), there in zip(rows, visited[1:]):
            assert there in moves[here], f"trip {t}: {here} -> {there} is not an allowed move"
            expected = -moves[here][there] + (GOAL_REWARD if there == "Pack" else 0.0)
            assert reward == expected, f"trip {t}: leaving {here} for {there} paid {reward}, expected {expected}"
        slipped += visited[:4] != ["Dock", "A", "C", "Pack"]
    assert slipped > 0  # some trips slipped off the route


def test_simulate_log_dash_keeps_stdout_for_the_csv_only(run, slippery_model):
    result = run(["simulate", "Dock", "Pack", "--trips", "50", "--seed", "2", "--format", "json", "--log", "-", "--model", slippery_model])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "trip,location,reward"
    assert all(len(row) == 3 for row in csv.reader(io.StringIO(result.stdout)))
    report = json.loads(result.stderr)  # the whole of stderr is the report
    assert report["trips"] == 50
    assert len(lines) - 1 == round(report["mean_steps"] * 50)  # one row per move


def test_simulate_log_file_has_the_same_rows_and_the_report_stays_on_stdout(run, slippery_model, tmp_path):
    log_file = tmp_path / "trips.csv"
    args = ["simulate", "Dock", "Pack", "--trips", "120", "--seed", "5", "--format", "json", "--model", slippery_model]
    to_file = run(args + ["--log", log_file])
    to_stdout = run(args + ["--log", "-"])
    assert to_file.exit_code == 0 and to_stdout.exit_code == 0
    assert to_file.stderr == ""
    assert json.loads(to_file.stdout) == json.loads(to_stdout.stderr)
    assert log_file.read_text(encoding="utf-8") == to_stdout.stdout
    assert log_file.read_text(encoding="utf-8").startswith("trip,location,reward\n")


def test_simulate_piped_into_values_first_visit_of_start_is_the_mean_return(run, slippery_model):
    sim = run(["simulate", "Dock", "Pack", "--trips", "1000", "--seed", "9", "--format", "json", "--log", "-", "--model", slippery_model])
    assert sim.exit_code == 0, sim.stderr
    report = json.loads(sim.stderr)
    values = run(["values", "-", "--first-visit"], input=sim.stdout)
    assert values.exit_code == 0, values.stderr
    assert values.stderr == ""
    rows = list(csv.reader(io.StringIO(values.stdout)))  # csv is the default when piped
    assert rows[0] == ["location", "value"]
    table = {loc: float(v) for loc, v in rows[1:]}
    assert rows[1][0] == "Dock"  # locations in order of first appearance
    assert set(table) <= set(SLIPPERY_NAMES) - {"Pack"}
    # Dock starts every trip, so its first-visit value is the mean (gamma 1) return of the trips.
    assert table["Dock"] == pytest.approx(report["mean_return"], rel=1e-9, abs=1e-9)


def test_simulate_destination_bonus_return_is_discounted_with_the_model_gamma(run, tmp_path):
    model = tmp_path / "guitar-slip.npz"
    assert run(["train", GUITAR, "--slip", "0.2", "--model", model]).exit_code == 0
    sim = run(["simulate", "L9", "L1", "--trips", "300", "--seed", "1", "--format", "json", "--log", "-", "--model", model])
    assert sim.exit_code == 0, sim.stderr
    report = json.loads(sim.stderr)
    log = parse_log(sim.stdout)
    assert {r for _, _, r in log} == {1.0}  # destination-bonus: every move pays rewards.move
    values = run(["values", "-", "--gamma", "0.75"], input=sim.stdout)
    table = {loc: float(v) for loc, v in list(csv.reader(io.StringIO(values.stdout)))[1:]}
    assert table["L9"] == pytest.approx(report["mean_return"], rel=1e-8)
    # a return of at least 4 moves: 1 + 0.75 + 0.75^2 + 0.75^3
    assert report["mean_return"] >= 1 + 0.75 + 0.75**2 + 0.75**3 - 1e-9


@pytest.mark.parametrize(
    "args, message",
    [
        (["--trips", "0"], "--trips must be at least 1, got 0"),
        (["--seed", "-1"], "--seed must be 0 or more, got -1"),
        (["--max-steps", "0"], "--max-steps must be at least 1, got 0"),
    ],
)
def test_simulate_bad_options(run, slippery_model, args, message):
    result = run(["simulate", "Dock", "Pack", "--model", slippery_model, *args])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr == f"error: {message}\n"


def test_simulate_step_cap_reports_trips_that_did_not_arrive(run, slippery_model):
    result = run(["simulate", "Dock", "Pack", "--trips", "100", "--max-steps", "2", "--format", "json", "--model", slippery_model])
    assert result.exit_code == 0
    report = json.loads(result.stdout)
    assert report["success_rate"] == 0.0  # no route arrives in 2 moves
    assert report["mean_steps"] == 2.0
    assert result.stderr == "warning: 100.0% of the trips did not arrive within 2 moves\n"


COMMA_LAYOUT = """
    locations: ["Aisle 1, Bay 2", Dock, Pack]
    adjacency:
      Dock: ["Aisle 1, Bay 2"]
      "Aisle 1, Bay 2": [Pack]
    slip: 0.2
"""


def test_values_reads_the_log_simulate_writes_for_names_with_commas(run, write_layout, tmp_path):
    path = write_layout(COMMA_LAYOUT, name="comma.yaml")
    model = tmp_path / "comma.npz"
    assert run(["train", path, "--model", model]).exit_code == 0
    sim = run(["simulate", "Dock", "Pack", "--trips", "3", "--log", "-", "--model", model])
    assert sim.exit_code == 0
    assert '"Aisle 1, Bay 2"' in sim.stdout  # csv quoting, as it should be
    values = run(["values", "-"], input=sim.stdout)
    assert values.exit_code == 0, values.stderr
    assert [row[0] for row in csv.reader(io.StringIO(values.stdout))][1:] == ["Dock", "Aisle 1, Bay 2"]


# ----------------------------------------------------------------------------------------------
# values

# The seed's worked example, two trips of (location, reward):
#   trip 1: A+3, A+2, B-4, A+4, B-3      returns (gamma 1), from the end: B -3, A 1, B -3, A -1, A 2
#   trip 2: B-2, A+3, B-3                                                 B -3, A 0, B -2
# first visit: A = (2 + 0) / 2 = 1,  B = (-3 + -2) / 2 = -2.5
# every visit: A = (2 - 1 + 1 + 0) / 4 = 0.5,  B = (-3 - 3 - 3 - 2) / 4 = -2.75
WORKED = """trip,location,reward
1,A,3
1,A,2
1,B,-4
1,A,4
1,B,-3
2,B,-2
2,A,3
2,B,-3
"""


@pytest.fixture
def worked_log(tmp_path):
    path = tmp_path / "trips.csv"
    path.write_text(WORKED, encoding="utf-8")
    return path


def test_values_first_visit_worked_example(run, worked_log):
    result = run(["values", worked_log, "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == "location,value\nA,1\nB,-2.5\n"
    assert result.stderr == ""


def test_values_first_visit_is_the_default(run, worked_log):
    assert run(["values", worked_log, "--format", "csv"]).stdout == run(["values", worked_log, "--first-visit", "--format", "csv"]).stdout


def test_values_every_visit_worked_example(run, worked_log):
    result = run(["values", worked_log, "--every-visit", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == "location,value\nA,0.5\nB,-2.75\n"


def test_values_json_lines(run, worked_log):
    result = run(["values", worked_log, "--format", "json"])
    assert result.exit_code == 0
    assert [json.loads(line) for line in result.stdout.splitlines()] == [{"location": "A", "value": 1}, {"location": "B", "value": -2.5}]
    every = run(["values", worked_log, "--every-visit", "--format", "json"])
    assert every.stdout == '{"location": "A", "value": 0.5}\n{"location": "B", "value": -2.75}\n'


def test_values_tsv_and_default_csv_when_piped(run, worked_log):
    assert run(["values", worked_log, "--format", "tsv"]).stdout == "location\tvalue\nA\t1\nB\t-2.5\n"
    assert run(["values", worked_log]).stdout == "location,value\nA,1\nB,-2.5\n"


def test_values_gamma_discounts_the_returns(run, worked_log):
    # gamma 0.5, first visit:
    #   trip 1 returns from the end: B -3, A 4 - 1.5 = 2.5, B -4 + 1.25 = -2.75, A 2 - 1.375 = 0.625, A 3 + 0.3125 = 3.3125
    #   trip 2:                      B -3, A 3 - 1.5 = 1.5, B -2 + 0.75 = -1.25
    #   A = (3.3125 + 1.5) / 2 = 2.40625,  B = (-2.75 + -1.25) / 2 = -2
    result = run(["values", worked_log, "--gamma", "0.5", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == "location,value\nA,2.40625\nB,-2\n"
    # every visit: A = (3.3125 + 0.625 + 2.5 + 1.5) / 4 = 1.984375, B = (-2.75 - 3 - 1.25 - 3) / 4 = -2.5
    every = run(["values", worked_log, "--gamma", "0.5", "--every-visit", "--format", "csv"])
    assert every.stdout == "location,value\nA,1.984375\nB,-2.5\n"


def test_values_gamma_zero_is_the_mean_immediate_reward(run, worked_log):
    result = run(["values", worked_log, "--gamma", "0", "--every-visit", "--format", "csv"])
    # A: (3 + 2 + 4 + 3) / 4 = 3, B: (-4 - 3 - 2 - 3) / 4 = -3
    assert result.stdout == "location,value\nA,3\nB,-3\n"


def test_values_reads_stdin(run):
    result = run(["values", "-", "--format", "csv"], input=WORKED)
    assert result.exit_code == 0
    assert result.stdout == "location,value\nA,1\nB,-2.5\n"


def test_values_table_format_has_a_title_and_visits(run, worked_log):
    result = run(["values", worked_log, "--format", "table"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "Monte Carlo values (first-visit, gamma 1)"
    cells = [[c.strip() for c in line.strip("│").split("│")] for line in lines if line.startswith("│")]
    assert cells == [["A", "1", "2"], ["B", "-2.5", "2"]]  # location, value, visits (first visit per trip)
    every = run(["values", worked_log, "--format", "table", "--every-visit", "--gamma", "0.5"])
    assert every.stdout.splitlines()[0] == "Monte Carlo values (every-visit, gamma 0.5)"
    cells = [[c.strip() for c in line.strip("│").split("│")] for line in every.stdout.splitlines() if line.startswith("│")]
    assert cells == [["A", "1.98438", "4"], ["B", "-2.5", "4"]]


def assert_input_error(result, message: str) -> None:
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr == f"error: {message}\n"


@pytest.mark.parametrize(
    "text, where, problem",
    [
        ("trip,loc,reward\n1,A,3\n", ":1", "expected the header 'trip,location,reward', got 'trip,loc,reward'"),
        ("\n\ntrip;location;reward\n", ":3", "expected the header 'trip,location,reward', got 'trip;location;reward'"),
        ("trip,location,reward\n1,A,3\n1,B,three\n", ":3", "reward 'three' is not a number"),
        ("trip,location,reward\n1,A,nan\n", ":2", "reward 'nan' is not a finite number"),
        ("trip,location,reward\n1,A\n", ":2", "expected 3 fields (trip,location,reward), got 2: '1,A'"),
        ("trip,location,reward\n1,A,3\n\n1,A,3,4\n", ":4", "expected 3 fields (trip,location,reward), got 4: '1,A,3,4'"),
        ("", "", "the trip log is empty"),
        ("\n  \n", "", "the trip log is empty"),
        ("trip,location,reward\n", "", "the trip log has a header but no trips"),
        (
            "trip,location,reward\n1,A,1\n2,B,1\n1,C,1\n",
            ":4",
            "trip '1' goes on after another trip started; a trip's rows must be together",
        ),
        ("trip,location,reward\n1,,1\n", ":2", "the trip and the location must not be empty"),
    ],
)
def test_values_malformed_log_names_the_file_and_line(run, tmp_path, text, where, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    assert_input_error(run(["values", path]), f"{path}{where}: {problem}")
    # the same log on stdin is labelled 'stdin'
    assert_input_error(run(["values", "-"], input=text), f"stdin{where}: {problem}")


@pytest.mark.parametrize("gamma, shown", [("1.5", "1.5"), ("-0.1", "-0.1")])
def test_values_gamma_out_of_range(run, worked_log, gamma, shown):
    assert_input_error(run(["values", worked_log, "--gamma", gamma]), f"--gamma must be in [0, 1], got {shown}")


def test_values_missing_file(run, tmp_path):
    path = tmp_path / "nope.csv"
    assert_input_error(run(["values", path]), f"{path}: no such file")


def test_readme_pipeline_on_the_guitar_layout(run, tmp_path):
    # README: qroute simulate L9 L1 --trips 1000 --log - | qroute values - --first-visit
    # Without slip every trip is the route L9 -> L8 -> L5 -> L2 -> L1, each move paying 1: with
    # values' default gamma 1 the returns are 4, 3, 2, 1.
    model = tmp_path / "guitar.npz"
    assert run(["train", GUITAR, "--model", model]).exit_code == 0
    sim = run(["simulate", "L9", "L1", "--trips", "1000", "--log", "-", "--model", model])
    assert sim.exit_code == 0
    assert sim.stderr.splitlines()[:3] == ["trips 1000", "success_rate 1", "mean_steps 4"]
    assert sim.stdout.count("\n") == 1 + 4 * 1000
    values = run(["values", "-", "--first-visit"], input=sim.stdout)
    assert values.stdout == "location,value\nL9,4\nL8,3\nL5,2\nL2,1\n"
