"""Issue 18: a default training never ends with routes that loop without saying so, and every
warning tells the truth (SARSA on the cliff on every seed, a rank-like priority refused before
training, check's yardstick for on-policy learning, 8-connected stop rule exact)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import LAYOUTS, assert_clean_error

from qroute.checking.optimality import check_model, route_lengths
from qroute.layouts.layout import load_layout
from qroute.learning import training
from qroute.learning.plan import TrainingOptions, plan_training

CLIFF = LAYOUTS / "cliff-walking.yaml"
SHARED = Path("/work/shared/maps/mapf/random-32-32-10.map")

RANK = """
locations: [Dock, A, B, C, Pack]
adjacency:
  Dock: [A]
  A: [B]
  B: [C]
  C: [Pack]
priorities: {Pack: PRIORITY}
"""


def _cliff_route(seed: int) -> tuple[float, dict]:
    layout = load_layout(CLIFF)
    plan = plan_training(layout, TrainingOptions(method="sarsa", epsilon=0.1, decay=1.0, seed=seed, goals=("Goal",)))
    model = training.train(plan)
    lengths = route_lengths(model)
    return float(lengths[layout.index("Start"), 0]), model


def test_sarsa_on_the_cliff_arrives_on_every_seed_and_mostly_keeps_away_from_the_edge():
    safer = 0
    for seed in range(10):
        length, model = _cliff_route(seed)
        assert np.isfinite(length), f"seed {seed}: the route Start -> Goal never arrives"
        report = check_model(model)
        assert report.yardstick == "arrival" and report.never_arrive == 0 and report.optimal == report.pairs, seed
        assert model.training["converged"], f"seed {seed}: ran out of its budget"
        safer += length > 13
    assert safer >= 9, f"only {safer} of 10 seeds take the safer path"


def test_sarsa_cliff_from_the_command_line_is_clean(run, model_path):
    result = run(["train", CLIFF, "--goal", "Goal", "--method", "sarsa", "--epsilon", "0.1", "--decay", "1", "--seed", "8"])
    assert result.exit_code == 0, result.stderr
    assert "warning" not in result.stderr
    assert "arriving routes: 37 of 37 trained pairs (100.0%)" in result.stderr
    assert "(converged)" in result.stderr
    route = run(["route", "Start", "Goal"])
    assert route.exit_code == 0, route.stderr
    checked = run(["check"])
    assert checked.exit_code == 0, checked.stdout
    assert "37 of 37 pairs arrive: yardstick arrival" in checked.stdout
    record = json.loads(run(["check", "--format", "json"]).stdout)
    assert record["yardstick"] == "arrival" and record["never_arrive"] == 0
    # judged by the shortest route the safer path is off by two moves: --yardstick says so, and exits 1
    shortest = run(["check", "--yardstick", "shortest", "--format", "json"])
    assert shortest.exit_code == 1
    assert json.loads(shortest.stdout)["yardstick"] == "shortest"
    assert_clean_error(run(["check", "--yardstick", "longest"]), 2, "--yardstick must be one of shortest, optimal, arrival, got 'longest'")


def test_a_rank_like_priority_is_refused_before_training_naming_value_and_fix(run, write_layout, model_path):
    layout = write_layout(RANK.replace("PRIORITY", "1"), "rank.yaml")
    result = run(["train", layout])
    assert_clean_error(
        result,
        2,
        f"{layout}: priority 1 of 'Pack' is not above a move's reward 1: routes to 'Pack' cannot be learned; "
        "give it a larger number (the tutorial uses 999), or train with --rewards living-penalty",
    )
    assert not model_path.exists()
    # both fixes work when followed
    followed = run(["train", layout, "--rewards", "living-penalty"])
    assert followed.exit_code == 0 and "warning" not in followed.stderr
    assert run(["route", "Dock"]).exit_code == 0
    larger = write_layout(RANK.replace("PRIORITY", "999"), "rank999.yaml")
    other = model_path.parent / "rank999.npz"
    trained = run(["train", larger, "--model", other])
    assert trained.exit_code == 0 and "warning" not in trained.stderr
    assert "20 of 20 trained pairs (100.0%)" in trained.stderr
    assert run(["route", "Dock", "--model", other]).stdout.strip().endswith("Pack")


def test_a_priority_below_the_goal_reward_is_refused_only_where_destination_bonus_is_used(run, write_layout):
    layout = write_layout(RANK.replace("PRIORITY", "0.5"), "rank.yaml")
    assert run(["train", layout]).exit_code == 2
    assert run(["train", layout, "--goal", "Dock"]).exit_code == 0  # Pack is not trained


def test_a_default_training_that_runs_out_of_budget_says_so(run, model_path, monkeypatch):
    from qroute.learning import plan as planning

    monkeypatch.setattr(planning, "default_episodes", lambda *args, **kwargs: 2)
    result = run(["train", CLIFF, "--goal", "Goal", "--method", "sarsa", "--epsilon", "0.1", "--decay", "1"])
    assert result.exit_code == 0
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, result.stderr
    assert warnings[0].startswith("warning: the training ran its whole budget of 2 episodes with only ")
    assert "% of the trained pairs following a route that arrives; " in warnings[0]
    assert "pairs' greedy routes never arrive (e.g. " in warnings[0] and "goes round in a loop" in warnings[0]
    assert warnings[0].endswith(
        f"; train again with more episodes: qroute train {CLIFF} --goal Goal --method sarsa --epsilon 0.1 --decay 1 --episodes 102"
    )  # the advice repeats every option given (issue 18)
    followed = run(["train", CLIFF, "--goal", "Goal", "--method", "sarsa", "--epsilon", "0.1", "--decay", "1", "--episodes", "102"])
    assert followed.exit_code == 0 and "warning" not in followed.stderr, followed.stderr


def test_the_8_connected_stop_rule_waits_for_values_exact_in_float32(write_layout):
    # three diagonals against four straight moves differ by 0.243, less than the old quarter-move tolerance
    layout = load_layout(LAYOUTS / "small-warehouse.yaml", moves=8)
    plan = plan_training(layout, TrainingOptions())
    env = training.goal_environment(plan, plan.goals)
    assert training._tolerance(env, plan) < 0.01
    model = training.train(plan)
    report = check_model(model)
    assert model.training["converged"] and report.optimal == report.pairs


@pytest.mark.skipif(not SHARED.is_file(), reason="/work/shared/maps not present")
def test_a_real_8_connected_map_trains_to_every_route_shortest():
    layout = load_layout(SHARED, moves=8)
    rng = np.random.default_rng(1)
    goals = tuple(layout.names[i] for i in rng.choice(layout.size, 120, replace=False))
    plan = plan_training(layout, TrainingOptions(goals=goals))
    model = training.train(plan)
    report = check_model(model)
    assert model.training["converged"]
    assert report.optimal == report.pairs, (report.optimal, report.pairs, report.worst_gap)


def test_scenario_training_checks_memory_for_the_scenarios_goals_only(run, tmp_path, monkeypatch, model_path):
    from qroute.learning import memory
    from qroute.learning.plan import estimate_bytes

    side = 40
    grid = tmp_path / "open.map"
    grid.write_text(f"type octile\nheight {side}\nwidth {side}\nmap\n" + ("." * side + "\n") * side)
    scen = tmp_path / "open.map.scen"
    scen.write_text(
        "version 1\n" + "".join(f"{b}\topen.map\t{side}\t{side}\t0\t0\t{x}\t{x}\t{x * 2**0.5:.8f}\n" for b, x in ((0, 5), (0, 9), (1, 20)))
    )
    layout = load_layout(grid, moves=8)
    fits = estimate_bytes(layout, 3)
    assert estimate_bytes(layout, layout.size) > fits
    monkeypatch.setattr(memory, "available_memory", lambda: fits)
    trained = run(["train", grid, "--moves", "8", "--scenarios", scen])
    assert trained.exit_code == 0, trained.stderr
    assert "1,600 locations, 3 goals" in trained.stderr
    assert run(["check", "--scenarios", scen]).exit_code == 0
    # one goal more than fits is refused before training, counting the scenario's goals
    monkeypatch.setattr(memory, "available_memory", lambda: estimate_bytes(layout, 2))
    refused = run(["train", grid, "--moves", "8", "--scenarios", scen])
    assert refused.exit_code == 1
    assert "training 3 goals on 'open'" in refused.stderr and "train at most about 2 goals" in refused.stderr
    monkeypatch.setattr(memory, "available_memory", lambda: estimate_bytes(layout, 2))
    bucket = run(["train", grid, "--moves", "8", "--scenarios", scen, "--bucket", "0"])
    assert bucket.exit_code == 0, bucket.stderr


def test_a_map_without_a_legal_diagonal_is_not_refused_for_diagonals(run, tmp_path, model_path):
    side = 41  # a one-cell-wide serpentine: no diagonal move is legal without cutting a corner
    rows = ["." * side if r % 2 == 0 else ("@" * (side - 1) + "." if (r // 2) % 2 == 0 else "." + "@" * (side - 1)) for r in range(side)]
    path = tmp_path / "serpentine.map"
    path.write_text(f"type octile\nheight {side}\nwidth {side}\nmap\n" + "\n".join(rows) + "\n")
    layout = load_layout(path, moves=8)
    assert float(layout.distances.max()) == 1.0
    result = run(["train", path, "--moves", "8", "--goal", "r0c0"])
    assert result.exit_code == 0, result.stderr
    assert "880 of 880 trained pairs (100.0%)" in result.stderr and "warning" not in result.stderr


def test_check_scenarios_bucket_judges_only_the_trained_buckets(run, tmp_path, model_path):
    side = 12
    grid = tmp_path / "open.map"
    grid.write_text(f"type octile\nheight {side}\nwidth {side}\nmap\n" + ("." * side + "\n") * side)
    scen = tmp_path / "open.map.scen"
    scen.write_text(
        "version 1\n" + "".join(f"{b}\topen.map\t{side}\t{side}\t0\t0\t{x}\t{x}\t{x * 2**0.5:.8f}\n" for b, x in ((0, 5), (0, 9), (1, 11)))
    )
    assert run(["train", grid, "--moves", "8", "--scenarios", scen, "--bucket", "0"]).exit_code == 0
    assert run(["check", "--scenarios", scen]).exit_code == 1  # bucket 1's goal was not trained
    only = run(["check", "--scenarios", scen, "--bucket", "0"])
    assert only.exit_code == 0, only.stdout
    assert only.stdout.startswith("matched 2 of 2 scenario lines")
    assert_clean_error(run(["check", "--bucket", "0"]), 2, "--bucket picks lines of a scenario file: give it with --scenarios")
