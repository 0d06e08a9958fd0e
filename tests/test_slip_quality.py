"""Issue 18: default learning under slip ends with every trained pair optimal within check's
tolerance: the learning rate stays at its full value until values have crossed the layout, the
last third of Q-learning's budget averages more robots per move, and deterministic trainings keep
their schedule exactly. The yardstick is the exact Bellman solution (``qroute check``)."""

from __future__ import annotations

import math

import pytest
from helpers import GUITAR, LAYOUTS

from qroute.checking.optimality import check_model
from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.learning.plan import TrainingOptions, default_episodes, full_step_episodes, plan_training
from qroute.learning.training import LATE_ROBOTS, ROBOTS_PER_MOVE, robots_per_move, step_size, train


def test_under_slip_alpha_stays_full_until_values_cross_the_layout_then_falls():
    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.2))
    full = full_step_episodes(plan.longest_route, plan.alpha, plan.slip)
    # twice the longest route (at least 10 moves), lengthened by slip, in summed steps of alpha 0.1
    assert full == math.ceil(2 * max(10, plan.longest_route) / (0.8 * 0.1)) == 250
    assert plan.budget == 10 * (2 * plan.longest_route + 300 + 10) + full
    assert [step_size(plan, e) for e in (1, full, full + 1)] == [0.1, 0.1, 0.1]
    tau = 4 * max(10, plan.longest_route)
    assert step_size(plan, full + 2) == pytest.approx(0.1 * tau / (tau + 1))
    assert step_size(plan, plan.budget) == pytest.approx(0.1 * tau / (tau + plan.budget - 1 - full))


def test_explicit_episodes_under_slip_keep_half_of_them_for_the_lowered_rate():
    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.2, episodes=100))
    assert step_size(plan, 50) == 0.1 and step_size(plan, 51) == 0.1 and step_size(plan, 52) < 0.1


def test_without_slip_the_schedules_and_budgets_are_unchanged():
    # SARSA without slip lowers alpha from the first episode, as before issue 18's slip work
    plan = plan_training(load_layout(GUITAR), TrainingOptions(method="sarsa"))
    tau = 4 * max(10, plan.longest_route)
    assert [step_size(plan, e) for e in (1, 2, 77)] == [plan.alpha * tau / (tau + e - 1) for e in (1, 2, 77)]
    assert full_step_episodes(plan.longest_route, plan.alpha, 0.0) == 0
    assert default_episodes(6, 0.9, 1.0, 0.0) == 2 * 6 + 34 + 10
    assert robots_per_move(plan_training(load_layout(GUITAR), TrainingOptions()), 1) == 1
    assert {robots_per_move(plan, e) for e in range(1, plan.budget + 1)} == {ROBOTS_PER_MOVE}


def test_q_learning_under_slip_averages_more_robots_in_the_last_third():
    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.1))
    late = plan.budget - plan.budget // 3
    assert [robots_per_move(plan, e) for e in (1, late, late + 1, plan.budget)] == [8, 8, 8 * LATE_ROBOTS, 8 * LATE_ROBOTS]
    sarsa = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.1, method="sarsa"))
    assert robots_per_move(sarsa, sarsa.budget) == ROBOTS_PER_MOVE  # judged by arrival: no extra cost


@pytest.mark.parametrize("longest", [6, 29, 62, 200, 1000])
@pytest.mark.parametrize("slip", [0.1, 0.2])
def test_the_summed_steps_of_a_default_budget_cross_the_longest_route_twice(longest, slip):
    # A Q-value moves alpha of the way to its target in an episode, so the goal's value needs summed
    # steps of about one per move to reach a location L moves away (L / (1 - P) under slip). Lowering
    # alpha from the first episode summed to 1.2 L at L = 62 (random-32-32-10: values 60 moves from
    # the goal ended short by up to 385 of 999) and to 0.9 L at L = 200.
    layout = parse_layout_yaml("name: g\ngrid: |\n  " + "." * (longest + 1) + "\n", "g.yaml")
    plan = plan_training(layout, TrainingOptions(slip=slip, goals=("r0c0",)))
    assert plan.longest_route == longest
    summed = sum(step_size(plan, e) for e in range(1, plan.budget + 1))
    assert summed >= 2 * longest / (1 - slip)


@pytest.mark.parametrize("path, slip", [(GUITAR, 0.1), (LAYOUTS / "aima-4x3.yaml", None)])
def test_default_q_learning_under_slip_is_optimal_for_every_pair(path, slip):
    model = train(plan_training(load_layout(path), TrainingOptions(slip=slip)))
    report = check_model(model)
    assert report.pairs > 0 and report.optimal == report.pairs
