"""Options and layouts that float32 Q-values cannot use are refused before training, in one line
that names the limit, and the model on disk is left as it was."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS, assert_clean_error

from qroute.errors import LayoutError, OptionError
from qroute.errors import shown_number as number
from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.mdp.environment import Rewards, readable_hops

LARGE = LAYOUTS / "large-warehouse.yaml"


@pytest.fixture
def previous_model(run, model_path):
    """A good model already at the model path: a refused training must leave it byte for byte."""
    assert run(["train", GUITAR]).exit_code == 0
    return model_path.read_bytes()


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--alpha", "1e-320"],
            "--alpha must be at least 1.1920929e-07 (float32's precision: a smaller step cannot move a Q-value), got 1e-320",
        ),
        (
            ["--alpha", "1e-8"],
            "--alpha must be at least 1.1920929e-07 (float32's precision: a smaller step cannot move a Q-value), got 1e-08",
        ),
        (["--gamma", "1e-320"], "--gamma must be 0 or at least 1.18e-38 (float32's smallest normal number), got 1e-320"),
        (["--gamma", "0.99999999"], "--gamma 0.99999999 is 1 in float32, the Q-values' precision; use 1, or at most 0.99999994"),
        (["--epsilon", "1e-300"], "--epsilon must be 0 or at least 1.18e-38 (float32's smallest normal number), got 1e-300"),
        (["--decay", "1e-320"], "--decay must be at least 1.18e-38 (float32's smallest normal number), got 1e-320"),
        (["--slip", "5e-324"], "--slip must be 0 or at least 1.18e-38 (float32's smallest normal number), got 5e-324"),
        (["--temperature", "1e-320"], "--temperature must be at least 1e-06 (the lowest temperature training uses), got 1e-320"),
        (["--temperature", "inf"], "--temperature must be at most 1e+30, got inf"),
        (["--temperature", "nan"], "--temperature must be positive, got nan"),
    ],
)
def test_denormal_and_extreme_option_values_are_refused(run, previous_model, model_path, args, message):
    result = run(["train", GUITAR, *args])
    assert_clean_error(result, 2, message)
    assert model_path.read_bytes() == previous_model


@pytest.mark.parametrize(
    "args",
    [
        ["--alpha", "1.2e-07", "--episodes", "2"],
        ["--gamma", "0.99999994", "--rewards", "living-penalty"],
        ["--epsilon", "1.2e-38", "--episodes", "2"],
        ["--temperature", "1e-06", "--explore", "softmax", "--episodes", "2"],
        ["--slip", "1.2e-38", "--episodes", "2"],
    ],
)
def test_the_smallest_accepted_values_train(run, args):
    result = run(["train", GUITAR, *args])
    assert result.exit_code == 0, result.stderr


@pytest.mark.parametrize(
    "distance, message",
    [
        (
            "1.0e+39",
            "the moves' costs (their distances, 2e+39 in all, times the living penalty 1) and the goal rewards (1998) "
            "add up to 2e+39, more than float32 Q-values can hold: at most 3.40282e+35; or train with --precision float64 "
            "(twice the memory)",
        ),
        (
            "1.0e+300",
            "the moves' costs (their distances, 2e+300 in all, times the living penalty 1) and the goal rewards (1998) "
            "add up to 2e+300, more than float32 Q-values can hold: at most 3.40282e+35; or train with --precision float64 "
            "(twice the memory)",
        ),
        (
            "1.0e-45",
            "the move 'A' -> 'B' is 1e-45 long, so at the living penalty 1 it costs 1e-45: too little for float32 to tell "
            "routes apart next to the goal reward 999; a move must cost more than 0.00391 (64 float32 steps at 999)",
        ),
        (
            "1.0e-300",
            "the move 'A' -> 'B' is 1e-300 long, so at the living penalty 1 it costs 1e-300: too little for float32 to "
            "tell routes apart next to the goal reward 999; a move must cost more than 0.00391 (64 float32 steps at 999)",
        ),
    ],
)
def test_distances_float32_cannot_hold_are_refused_before_training(run, write_layout, previous_model, model_path, distance, message):
    path = write_layout(f"locations: [A, B]\nadjacency: {{A: {{B: {distance}}}}}\n")
    with pytest.raises(LayoutError) as err:
        plan_training(load_layout(path), TrainingOptions(precision="float32"))
    assert str(err.value) == f"{path}: {message}"
    assert_clean_error(run(["train", path, "--precision", "float32"]), 2, f"{path}: {message}")
    assert model_path.read_bytes() == previous_model


@pytest.mark.parametrize("distance", ["1.0e+39", "1.0e+300"])
def test_distances_float64_can_hold_train_in_float64(write_layout, distance):
    path = write_layout(f"locations: [A, B]\nadjacency: {{A: {{B: {distance}}}}}\n")
    plan = plan_training(load_layout(path), TrainingOptions())
    assert plan.rewards.precision == "float64"
    assert plan.precision_reason is not None and plan.precision_reason.startswith("the moves' costs (their distances")
    model = train(plan)
    assert model.q.dtype == np.float64 and model.q[0, 1] == 999.0 - float(distance)


@pytest.mark.parametrize("distance", ["1.0e-45", "1.0e-300"])
def test_distances_neither_precision_can_tell_apart_are_refused_with_advice(write_layout, distance):
    path = write_layout(f"locations: [A, B]\nadjacency: {{A: {{B: {distance}}}}}\n")
    with pytest.raises(LayoutError) as err:
        plan_training(load_layout(path), TrainingOptions())
    assert str(err.value) == (
        f"{path}: the move 'A' -> 'B' is {number(float(distance))} long, so at the living penalty 1 it costs "
        f"{number(float(distance))}: too little for float32 to tell routes apart next to the goal reward 999; a move must "
        "cost more than 0.00391 (64 float32 steps at 999); use --goal-reward 0"
    )


def test_distances_at_the_float32_limit_train_and_give_models_that_load(run, write_layout):
    # 64 float32 steps at 999 are 2**-8: a move just longer trains, one of exactly that is refused
    path = write_layout("locations: [A, B]\nadjacency: {A: {B: 0.0039063}}\n")
    assert run(["train", path]).exit_code == 0
    assert run(["route", "A", "B"]).stdout == "A → B\n"
    exact = write_layout("locations: [A, B]\nadjacency: {A: {B: 0.00390625}}\n", name="exact.yaml")
    assert run(["train", exact, "--precision", "float32"]).exit_code == 2
    trained = run(["train", exact])  # float64 tells them apart
    assert trained.exit_code == 0 and "; Q-values in float64, twice the memory of float32" in trained.stderr
    assert run(["route", "A", "B"]).stdout == "A → B\n"


def test_a_tiny_living_penalty_names_the_penalty(write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\nrewards: {living_penalty: 1.0e-45}\n")
    layout = load_layout(path)
    plan = plan_training(layout, TrainingOptions())  # auto: destination-bonus pays no penalty, fine
    assert plan.rewards.scheme == "destination-bonus"
    with pytest.raises(LayoutError) as err:
        plan_training(layout, TrainingOptions(rewards="living-penalty"))
    assert str(err.value) == (
        f"{path}: every move costs the living penalty, 1e-45: too little for float32 to tell routes apart next "
        "to the goal reward 999; a move must cost more than 0.00391 (64 float32 steps at 999); use --goal-reward 0, "
        "or --living-penalty 1e-11"
    )
    assert "--gamma" not in str(err.value)
    with pytest.raises(LayoutError) as err:
        plan_training(layout, TrainingOptions(rewards="living-penalty", precision="float32"))
    assert str(err.value).endswith("a move must cost more than 0.00391 (64 float32 steps at 999); use --living-penalty 0.005")


def test_a_goal_reward_too_large_for_its_moves_is_named(write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\npriorities: {C: 1000000}\n")
    with pytest.raises(LayoutError) as err:
        plan_training(load_layout(path), TrainingOptions(rewards="living-penalty", precision="float32"))
    assert str(err.value) == (
        f"{path}: every move costs the living penalty, 1: too little for float32 to tell routes apart next to "
        "the goal reward 1000000; a move must cost more than 4 (64 float32 steps at 1000000); use --living-penalty 5; "
        "or train with --precision float64 (twice the memory)"
    )
    assert plan_training(load_layout(path), TrainingOptions(rewards="living-penalty")).rewards.precision == "float64"


def test_destination_bonus_values_beyond_float32_are_refused(write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\npriorities: {C: 1.0e+38}\n")
    with pytest.raises(LayoutError) as err:
        plan_training(load_layout(path), TrainingOptions(rewards="destination-bonus", precision="float32"))
    assert str(err.value) == (
        f"{path}: rewards of 1 per move and 1e+38 at the goal reach Q-values of 4e+38 with gamma 0.75, beyond "
        "float32's range (3.4e+38); or train with --precision float64 (twice the memory)"
    )
    assert plan_training(load_layout(path), TrainingOptions(rewards="destination-bonus")).rewards.precision == "float64"


def test_routes_too_long_for_float32_name_the_longest_route_that_works():
    # the same limit readable_hops gives for unit moves at gamma 1
    limit = readable_hops(Rewards("living-penalty", 1.0, 1.0, 999.0, 1.0), 300_000)
    assert limit == 132_069
    row = parse_layout_yaml("grid: |\n  " + "." * (limit + 2) + "\n", "row.yaml")
    with pytest.raises(LayoutError) as err:
        plan_training(row, TrainingOptions(goals=("r0c0",), precision="float32"))
    assert str(err.value) == (
        "row.yaml: this layout's longest route is 132,070 hops, too long for float32 Q-values to tell it from a "
        "route one hop longer: routes may be at most about 132,069 hops; use --living-penalty 5; or train with --precision "
        "float64 (twice the memory)"
    )
    assert plan_training(row, TrainingOptions(goals=("r0c0",))).rewards.precision == "float64"
    fits = parse_layout_yaml("grid: |\n  " + "." * (limit + 1) + "\n", "fits.yaml")
    model = train(plan_training(fits, TrainingOptions(goals=("r0c0",))))
    assert model.training["converged"] is True and model.training["episodes"] <= 4


def test_weighted_routes_too_long_for_float32(write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: {B: 1}, B: {C: 200000}}\n")
    with pytest.raises(LayoutError) as err:
        plan_training(load_layout(path), TrainingOptions(precision="float32"))
    assert str(err.value) == (
        f"{path}: route values reach 399002 (the longest route is 200001 long, the longest move 200000), too large "
        "for float32 Q-values to tell routes apart by the shortest move (1 long): the longest route plus the "
        "longest move may be at most about 132071; or train with --precision float64 (twice the memory)"
    )
    assert plan_training(load_layout(path), TrainingOptions()).rewards.precision == "float64"


# ----------------------------------------------------------------------------------------------
# Wording of the gamma advice


def test_gamma_is_shown_as_given_not_rounded():
    layout = load_layout(LARGE)
    with pytest.raises(OptionError) as err:
        plan_training(layout, TrainingOptions(gamma=0.3333333, rewards="destination-bonus", goals=("Dock1",)))
    assert str(err.value) == (
        "gamma 0.3333333 with destination-bonus rewards cannot tell routes apart beyond 17 hops in float32, and "
        "this layout's longest route is 125 hops; use --gamma 0.9 or more, or --rewards living-penalty --gamma 1"
    )
    assert number(0.9999999) == "0.9999999" and number(1.0) == "1" and number(1e-320) == "1e-320"


def test_no_advice_to_use_the_gamma_already_in_use():
    layout = load_layout(LARGE)
    with pytest.raises(OptionError) as err:
        plan_training(layout, TrainingOptions(gamma=0.3, rewards="living-penalty", goals=("Dock1",)))
    assert str(err.value) == (
        "gamma 0.3 with living-penalty rewards cannot tell routes apart beyond 16 hops in float32, and this "
        "layout's longest route is 125 hops; use --gamma 1 (the default for living-penalty rewards)"
    )


def test_no_negative_hop_counts_when_even_the_shortest_routes_look_alike():
    with pytest.raises(OptionError) as err:
        plan_training(load_layout(GUITAR), TrainingOptions(gamma=0.99999994, rewards="destination-bonus", precision="float32"))
    assert str(err.value) == (
        "gamma 0.99999994 with destination-bonus rewards cannot tell even the shortest routes apart in float32, "
        "and this layout's longest route is 6 hops; use --rewards living-penalty --gamma 1; or train with --precision float64 "
        "(twice the memory)"
    )
    assert "-1" not in str(err.value)
