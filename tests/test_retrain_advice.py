"""Advice to train again repeats every option the model was trained with (issue 18): the exact
advice, and following it (the command run as a user would paste it) trains the model that was
asked for: the same options as before, plus the change."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
from helpers import GUITAR, LAYOUTS, assert_clean_error
from test_movingai import header
from test_scenarios import write_scenario

from qroute.model.advice import retrain_command
from qroute.model.trained import Model, load_model

SMALL = LAYOUTS / "small-warehouse.yaml"
ROWS = ["........", "..@@....", "........", "....@...", "........", "..@.....", "........"]  # 7 x 8, 8-connected below
KEPT = ("method", "explore", "temperature", "seed", "episodes", "asked")  # what the user asked, besides the goals


def follow(run, command: str, model: Path) -> Model:
    """Run advised ``command`` as a user pastes it (with --model, to keep the first model too)."""
    words = shlex.split(command)
    assert words[:2] == ["qroute", "train"]
    result = run([*words[1:], "--model", model, "-q"])
    assert result.exit_code == 0, result.stderr
    return load_model(model)


def asked(model: Model) -> dict:
    return {key: model.options.get(key) for key in KEPT}


def goal_names(model: Model) -> list[str]:
    return [model.layout.names[g] for g in model.goals.tolist()]


def same_training(before: Model, after: Model) -> None:
    """The layout read the same way (8 moves, slip model), the same rewards and slip."""
    assert after.layout.spec == before.layout.spec
    assert after.rewards.as_dict() == before.rewards.as_dict() and after.slip == before.slip


# ----------------------------------------------------------------------------------------------
# An 8-connected MovingAI map trained with one bucket of a scenario file


def test_check_scenarios_on_other_buckets_advises_the_map_s_moves_and_the_scenario(run, tmp_path):
    """The reproducer: `train MAP --moves 8 --scenarios S --bucket 1`, then `check --scenarios S`
    (every bucket) advised a training without --moves 8."""
    path = tmp_path / "open.map"
    path.write_text(header(7, 8) + "\n".join(ROWS) + "\n")
    scen = tmp_path / "open.scen"
    problems = write_scenario(scen, ROWS, "open.map", 3, 3, seed=1)  # buckets 0, 1, 2: one goal and 3 lines each
    goals = list(dict.fromkeys(goal for _, goal, _ in problems))
    first = tmp_path / "bucket1.npz"
    assert run(["train", path, "--moves", "8", "--scenarios", scen, "--bucket", "1", "--model", first, "-q"]).exit_code == 0
    trained = load_model(first)
    assert trained.options["asked"] == {"moves": 8, "scenarios": str(scen), "buckets": [1]}

    result = run(["check", "--scenarios", scen, "--model", first])
    assert result.exit_code == 1
    command = f"qroute train {path} --moves 8 --scenarios {scen}"
    assert result.stderr.splitlines()[-1] == (
        "error: 6 of 9 scenario lines were not routed at their optimal length; 6 of them go to goals the model was not "
        f"trained for; to train the goals of these lines: {command}"
    )
    report = json.loads(run(["check", "--scenarios", scen, "--model", first, "--format", "json"]).stdout)
    assert report["unroutable"][0]["error"] == (
        f"the model was not trained for goal '{goals[0]}' (trained: {goals[1]}); to keep those and add it: "
        f"qroute train {path} --moves 8 --goal {goals[1]} --goal {goals[0]}"
    )

    followed = follow(run, command, tmp_path / "all.npz")
    same_training(trained, followed)
    assert goal_names(followed) == goals
    assert asked(followed) == asked(trained) | {"asked": {"moves": 8, "scenarios": str(scen)}}
    assert run(["check", "--scenarios", scen, "--model", tmp_path / "all.npz"]).exit_code == 0

    # one bucket checked: the advice trains that bucket's goals (and the per-line advice, followed, too)
    result = run(["check", "--scenarios", scen, "--bucket", "2", "--model", first])
    assert result.stderr.splitlines()[-1].endswith(f"to train the goals of these lines: {command} --bucket 2")
    added = follow(run, report["unroutable"][0]["error"].split("to keep those and add it: ")[1], tmp_path / "two.npz")
    same_training(trained, added)
    assert goal_names(added) == [goals[1], goals[0]]
    assert asked(added) == asked(trained) | {"asked": {"moves": 8}}


# ----------------------------------------------------------------------------------------------
# A YAML layout trained with slip, SARSA and a discount


def test_route_to_an_untrained_goal_repeats_slip_method_and_gamma(run, tmp_path):
    first = tmp_path / "sarsa.npz"
    options = ["--method", "sarsa", "--gamma", "0.9", "--slip", "0.1", "--seed", "3"]
    assert run(["train", GUITAR, "--goal", "L1", *options, "--model", first, "-q"]).exit_code == 0
    result = run(["route", "L9", "L6", "--model", first])
    command = f"qroute train {GUITAR} --goal L1 --goal L6 --method sarsa --gamma 0.9 --slip 0.1 --seed 3"
    assert_clean_error(result, 1, f"the model was not trained for goal 'L6' (trained: L1); to keep those and add it: {command}")
    trained = load_model(first)
    followed = follow(run, command, tmp_path / "two.npz")
    same_training(trained, followed)
    assert goal_names(followed) == ["L1", "L6"]
    assert (
        asked(followed)
        == asked(trained)
        == {
            "method": "sarsa",
            "explore": "epsilon",
            "temperature": 1.0,
            "seed": 3,
            "episodes": None,
            "asked": {"gamma": 0.9, "slip": 0.1},
        }
    )
    assert run(["route", "L9", "L6", "--model", tmp_path / "two.npz"]).exit_code == 0


def test_every_option_that_differs_from_its_default_is_repeated(run, tmp_path):
    """Each option once: the advised command trains a model with the same options."""
    first = tmp_path / "all.npz"
    options = (
        "--moves 8 --slip-to others --goal Dock --rewards living-penalty --gamma 0.95 --alpha 0.5 --explore softmax "
        "--temperature 2.5 --decay 0.99 --slip 0.05 --seed 7 --episodes 40"
    ).split()
    assert run(["train", SMALL, *options, "--model", first, "-q"]).exit_code == 0
    trained = load_model(first)
    command = retrain_command(trained, add_goals=["Packing"])
    assert command == (
        f"qroute train {SMALL} --moves 8 --slip-to others --goal Dock --goal Packing --explore softmax --temperature 2.5 "
        "--rewards living-penalty --gamma 0.95 --alpha 0.5 --decay 0.99 --slip 0.05 --seed 7 --episodes 40"
    )
    followed = follow(run, command, tmp_path / "two.npz")
    same_training(trained, followed)
    assert asked(followed) == asked(trained)
    assert {k: v for k, v in followed.options.items() if k != "goals"} == {k: v for k, v in trained.options.items() if k != "goals"}
    assert goal_names(followed) == ["Dock", "Packing"]
    more = retrain_command(trained, episodes=200)
    assert more.endswith("--seed 7 --episodes 200") and " --goal Dock " in more and "Packing" not in more


def test_a_map_s_reading_options_are_repeated(run, tmp_path):
    path = tmp_path / "odd.map"
    path.write_text(header(3, 4) + "..x.\n.x..\n....\n")  # 'x' is not a MovingAI character
    first = tmp_path / "odd.npz"
    assert run(["train", path, "--passable", "x", "--goal", "r0c0", "--model", first, "-q"]).exit_code == 0
    trained = load_model(first)
    command = retrain_command(trained, every_goal=True)
    assert command == f"qroute train {path} --passable x"
    followed = follow(run, command, tmp_path / "every.npz")
    same_training(trained, followed)
    assert len(followed.goals) == followed.layout.size == 12


# ----------------------------------------------------------------------------------------------
# Many goals, more episodes


def test_many_goals_are_abbreviated_and_the_options_kept(run, tmp_path, model_path):
    goals = [f"r0c{c}" for c in range(10)]
    assert run(["train", SMALL, *[w for g in goals for w in ("--goal", g)], "--moves", "8", "--seed", "2", "-q"]).exit_code == 0
    result = run(["route", "r5c5", "Dock"])
    listed = ", ".join(goals[:8])
    assert_clean_error(
        result,
        1,
        f"the model was not trained for goal 'Dock' (trained: {listed} and 2 more); to keep those and add it: "
        f"qroute train {SMALL} --moves 8 --seed 2 with a --goal for each of the 10 trained goals ('qroute info' lists them) "
        "and --goal Dock",
    )
    # following it: the goals 'qroute info' lists, and Dock
    info = json.loads(run(["info", "--format", "json"]).stdout)
    command = f"qroute train {SMALL} --moves 8 --seed 2 " + " ".join(f"--goal {g}" for g in [*info["goals"], "Dock"])
    trained = load_model(model_path)
    followed = follow(run, command, tmp_path / "more.npz")
    same_training(trained, followed)
    assert asked(followed) == asked(trained)
    assert run(["route", "r5c5", "Dock", "--model", tmp_path / "more.npz"]).exit_code == 0


def test_an_under_trained_route_advises_more_episodes_with_the_same_options(run, tmp_path, model_path):
    assert run(["train", SMALL, "--moves", "8", "--alpha", "0.5", "--episodes", "1", "-q"]).exit_code == 0
    result = run(["route", "r5c5", "r0c0"])
    assert result.exit_code == 1
    message = result.stderr.strip()
    assert message.startswith("error: the learned route from r5c5 to r0c0 goes round in a loop at ")
    assert message.endswith(
        f"the model is under-trained (it ran 1 episodes); train again with more episodes: "
        f"qroute train {SMALL} --moves 8 --alpha 0.5 --episodes 101"
    )
    trained = load_model(model_path)
    followed = follow(run, message.split("more episodes: ")[1], tmp_path / "more.npz")
    same_training(trained, followed)
    assert asked(followed) == asked(trained) | {"episodes": 101}
    assert run(["route", "r5c5", "r0c0", "--model", tmp_path / "more.npz"]).exit_code == 0


def test_a_model_without_recorded_options_gets_what_it_can_tell(run, model_path, tmp_path):
    """A model written before qroute recorded the options as given: the options whose default is
    one value, and a map's 8 moves."""
    path = tmp_path / "open.map"
    path.write_text(header(7, 8) + "\n".join(ROWS) + "\n")
    assert run(["train", path, "--moves", "8", "--goal", "r0c0", "--seed", "5", "--gamma", "0.8", "-q"]).exit_code == 0
    model = load_model(model_path)
    del model.options["asked"]
    assert retrain_command(model, add_goals=["r1c1"]) == f"qroute train {path} --moves 8 --goal r0c0 --goal r1c1 --seed 5"
    model.options["asked"] = {"moves": "8; rm -rf ~", "buckets": "1", "gamma": float("nan"), "alpha": True}  # a crafted file
    assert retrain_command(model) == f"qroute train {path} --moves '8; rm -rf ~' --goal r0c0 --seed 5"
    assert np.array_equal(model.goals, load_model(model_path).goals)


def test_reward_and_precision_options_are_repeated_and_followed(run, tmp_path):
    """A .map trained with --goal-reward, --living-penalty and --precision float64: the advice for
    an untrained goal repeats them, and following it trains the same rewards in float64."""
    path = tmp_path / "open.map"
    path.write_text(header(7, 8) + "\n".join(ROWS) + "\n")
    first = tmp_path / "first.npz"
    given = ["--goal-reward", "50", "--living-penalty", "2", "--precision", "float64"]
    assert run(["train", path, "--goal", "r0c0", *given, "--model", first, "-q"]).exit_code == 0
    trained = load_model(first)
    assert trained.options["asked"] == {"goal_reward": 50.0, "living_penalty": 2.0, "precision": "float64"}
    result = run(["route", "r6c7", "r6c6", "--model", first])
    command = f"qroute train {path} --goal-reward 50 --living-penalty 2 --goal r0c0 --goal r6c6 --precision float64"
    assert result.exit_code == 1 and result.stderr.strip().endswith(command), result.stderr
    followed = follow(run, command, tmp_path / "second.npz")
    same_training(trained, followed)
    assert followed.rewards.precision == "float64" and followed.rewards.goal == 50.0
    assert goal_names(followed) == ["r0c0", "r6c6"]
