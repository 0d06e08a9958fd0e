"""Q-learning on the guitar layout: the routes it learns, reproducibility, options, Q and rewards."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR

from qroute.errors import OptionError
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.mdp.environment import Q_DTYPE, Environment
from qroute.routing.routes import plan_route


@pytest.fixture(scope="module")
def guitar():
    return load_layout(GUITAR)


@pytest.fixture(scope="module")
def guitar_model(guitar):
    return train(plan_training(guitar, TrainingOptions()))


def route_names(model, start: str, goal: str, via: tuple[str, ...] = ()) -> list[str]:
    layout = model.layout
    found = plan_route(model, layout.index(start), layout.index(goal), tuple(layout.index(v) for v in via))
    return [layout.names[s] for s in found.stops]


def test_default_training_learns_the_tutorial_route(guitar_model):
    assert route_names(guitar_model, "L9", "L1") == ["L9", "L8", "L5", "L2", "L1"]


def test_default_training_route_to_top_priority(guitar_model):
    assert route_names(guitar_model, "L9", "L6") == ["L9", "L8", "L5", "L2", "L3", "L6"]
    assert route_names(guitar_model, "L1", "L6") == ["L1", "L2", "L3", "L6"]


def test_default_training_trains_every_goal_and_converges(guitar_model, guitar):
    assert sorted(guitar_model.goals.tolist()) == list(range(guitar.size))
    assert guitar_model.training["converged"] is True
    assert guitar_model.rewards.scheme == "destination-bonus"
    assert guitar_model.rewards.gamma == 0.75


def test_route_from_goal_to_itself_is_one_stop(guitar_model):
    assert route_names(guitar_model, "L5", "L5") == ["L5"]


def test_same_seed_gives_byte_identical_q(guitar):
    options = TrainingOptions(seed=7, epsilon=0.3)
    a = train(plan_training(guitar, options))
    b = train(plan_training(guitar, options))
    assert a.q.tobytes() == b.q.tobytes()
    assert a.q_stay.tobytes() == b.q_stay.tobytes()
    assert a.training["episodes"] == b.training["episodes"]


def test_same_seed_identical_with_defaults(guitar):
    a = train(plan_training(guitar, TrainingOptions()))
    b = train(plan_training(guitar, TrainingOptions()))
    assert a.q.tobytes() == b.q.tobytes()


def test_different_seed_with_exploration_below_one_may_differ(guitar):
    # One goal, so that most moves are not greedy and exploration really is random.
    a = train(plan_training(guitar, TrainingOptions(seed=0, epsilon=0.2, goals=("L1",))))
    b = train(plan_training(guitar, TrainingOptions(seed=1, epsilon=0.2, goals=("L1",))))
    assert a.q.tobytes() != b.q.tobytes()
    # ... but both learn the same (correct) route
    assert route_names(a, "L9", "L1") == route_names(b, "L9", "L1") == ["L9", "L8", "L5", "L2", "L1"]


def test_fixed_episode_count_is_honoured(guitar):
    model = train(plan_training(guitar, TrainingOptions(episodes=5)))
    assert model.training["episodes"] == 5
    assert model.training["converged"] is False


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(alpha=0.0), "--alpha must be in (0, 1], got 0"),
        (dict(alpha=1.5), "--alpha must be in (0, 1], got 1.5"),
        (dict(gamma=-0.1), "--gamma must be in [0, 1], got -0.1"),
        (dict(gamma=1.1), "--gamma must be in [0, 1], got 1.1"),
        (dict(episodes=0), "--episodes must be at least 1, got 0"),
        (dict(epsilon=1.5), "--epsilon must be in [0, 1], got 1.5"),
        (dict(epsilon=-0.5), "--epsilon must be in [0, 1], got -0.5"),
        (dict(seed=-1), "--seed must be 0 or more, got -1"),
        (dict(decay=0.0), "--decay must be in (0, 1], got 0"),
        (dict(slip=1.0), "--slip must be in [0, 1), got 1"),
        (dict(temperature=0.0), "--temperature must be positive, got 0"),
        (dict(method="deep-q"), "--method must be one of q-learning, sarsa, value-iteration, got 'deep-q'"),
        (dict(alpha=float("nan")), "--alpha must be in (0, 1], got nan"),
        (
            dict(gamma=1.0, rewards="destination-bonus"),
            "gamma = 1 makes destination-bonus values infinite (staying at the destination pays forever); "
            "use gamma below 1 or --rewards living-penalty",
        ),
    ],
)
def test_out_of_range_options_are_refused(guitar, options, message):
    with pytest.raises(OptionError) as err:
        plan_training(guitar, TrainingOptions(**options))
    assert str(err.value) == message


def test_unknown_reward_scheme_is_refused(guitar):
    with pytest.raises(OptionError) as err:
        plan_training(guitar, TrainingOptions(rewards="bogus"))
    assert "bogus" in str(err.value)
    assert "living-penalty" in str(err.value)


def test_gamma_one_under_auto_rewards_switches_to_living_penalty(guitar):
    plan = plan_training(guitar, TrainingOptions(gamma=1.0))
    assert plan.rewards.scheme == "living-penalty"
    assert plan.rewards.gamma == 1.0
    model = train(plan)
    assert route_names(model, "L9", "L1") == ["L9", "L8", "L5", "L2", "L1"]


@pytest.mark.parametrize("options", [dict(rewards="living-penalty"), dict(method="value-iteration"), dict(explore="softmax")])
def test_other_training_settings_learn_the_same_route(guitar, options):
    model = train(plan_training(guitar, TrainingOptions(**options)))
    assert route_names(model, "L9", "L1") == ["L9", "L8", "L5", "L2", "L1"]
    assert route_names(model, "L9", "L6") == ["L9", "L8", "L5", "L2", "L3", "L6"]


def test_q_is_moves_by_goals_float32(guitar_model, guitar):
    q = guitar_model.q
    assert q.dtype == np.float32 == Q_DTYPE
    assert q.shape == (guitar.move_count, len(guitar_model.goals)) == (16, 9)
    assert q.shape != (guitar.size, guitar.size)
    assert guitar_model.q_stay.shape == (9,)
    assert guitar_model.q_stay.dtype == np.float32
    assert np.isfinite(q).all()


def test_q_for_some_goals_has_one_column_per_goal(guitar):
    model = train(plan_training(guitar, TrainingOptions(goals=("L1", "L6", "L1"))))
    assert model.q.shape == (16, 2)
    assert [guitar.names[g] for g in model.goals] == ["L1", "L6"]
    assert route_names(model, "L9", "L1") == ["L9", "L8", "L5", "L2", "L1"]


def test_q_values_rank_the_shorter_move_higher(guitar_model, guitar):
    # From L2 toward L1, moving to L1 (arrive) must beat going to L3 or L5.
    column = guitar_model.column(guitar.index("L1"))
    values = {guitar.names[int(guitar.targets[m])]: guitar_model.q[m, column] for m in guitar.moves_from(guitar.index("L2"))}
    assert values["L1"] > values["L3"]
    assert values["L1"] > values["L5"]


def test_reward_table_for_goal_l6(guitar):
    plan = plan_training(guitar, TrainingOptions(goals=("L6",)))
    env = Environment(guitar, plan.goals, plan.rewards, plan.slip)
    per_move, stay = env.reward_table(guitar.index("L6"))
    assert per_move.shape == (16,)
    assert per_move.tolist() == [1.0] * 16
    assert stay == 999.0


def test_reward_table_for_goal_without_priority_uses_goal_reward(guitar):
    plan = plan_training(guitar, TrainingOptions())
    env = Environment(guitar, plan.goals, plan.rewards, plan.slip)
    per_move, stay = env.reward_table(guitar.index("L1"))
    assert per_move.tolist() == [1.0] * 16
    assert stay == 999.0


def test_living_penalty_reward_table_pays_on_arrival(guitar):
    plan = plan_training(guitar, TrainingOptions(rewards="living-penalty", goals=("L6",)))
    env = Environment(guitar, plan.goals, plan.rewards, plan.slip)
    per_move, stay = env.reward_table(guitar.index("L6"))
    assert stay is None
    for m in range(guitar.move_count):
        into_l6 = guitar.names[int(guitar.targets[m])] == "L6"
        assert per_move[m] == (-1.0 + 999.0 if into_l6 else -1.0)
