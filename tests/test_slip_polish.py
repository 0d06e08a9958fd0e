"""Issue 18: a default Q-learning training under slip is judged as ``check`` judges it at its
budget's end, and the goals that fail learn on (``qroute.learning.polish``) until they pass or
the budget has run again. small-warehouse at slip 0.2, 4-connected, seed 2 ends its budget with
three pairs to r4c11 off their optimum (a near-tie of 1.21 in exact value at r5c4, decided by
sampling noise); polished, every pair is optimal. A training that passes at its budget's end is
left exactly as the budget made it."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS

from qroute.checking.optimality import check_model
from qroute.layouts.layout import load_layout
from qroute.learning import polish
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.trained import open_model
from qroute.output.reports import polish_text

SMALL_WAREHOUSE = LAYOUTS / "small-warehouse.yaml"
SEED_2 = TrainingOptions(slip=0.2, seed=2)


@pytest.fixture(scope="module")
def seed_2():
    plan = plan_training(load_layout(SMALL_WAREHOUSE), SEED_2)
    return plan, train(plan)


def test_small_warehouse_slip_02_seed_2_ends_with_every_pair_optimal(seed_2):
    plan, model = seed_2
    report = check_model(model, yardstick="optimal")
    assert report.pairs == 2256 and report.optimal_fraction == 1.0
    assert model.training["polish"] == {"episodes": 734, "goals": 1, "failing": 0}  # 2 rounds of 4,405 // 12
    assert model.training["episodes"] == plan.budget + 734 == 5139
    assert model.training["budget"] == plan.budget == 4405
    rounds = model.training["history"][-2:]
    assert [(c["first"], c["last"]) for c in rounds] == [(4406, 4772), (4773, 5139)]


def test_only_the_failing_goal_learned_on_and_alone_it_learns_the_same(seed_2, monkeypatch):
    plan, model = seed_2
    column = list(model.goals).index(plan.layout.index("r4c11"))
    monkeypatch.setattr(polish, "applies", lambda plan: False)
    budget_end = train(plan)
    report = check_model(budget_end)
    names = plan.layout.names
    assert [(names[s], names[g], round(gap, 2)) for s, g, gap in report.worst_pairs] == [
        ("r5c4", "r4c11", 1.42),
        ("r5c3", "r4c11", 0.95),
        ("r5c2", "r4c11", 0.63),
    ]
    assert "polish" not in budget_end.training
    others = np.arange(len(model.goals)) != column
    assert np.array_equal(budget_end.q[:, others], model.q[:, others])
    assert np.array_equal(budget_end.q_stay[others], model.q_stay[others])
    assert not np.array_equal(budget_end.q[:, column], model.q[:, column])
    monkeypatch.undo()
    alone = train(plan, columns=np.array([column]))  # a shard of one goal: the same draws, the same values
    assert alone.training["polish"] == {"episodes": 734, "goals": 1, "failing": 0}
    assert np.array_equal(alone.q[:, 0], model.q[:, column])
    assert alone.q_stay[0] == model.q_stay[column]


def test_a_training_that_passes_at_its_budgets_end_is_left_as_it_was(monkeypatch):
    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.1))
    model = train(plan)
    assert model.training["polish"] == {"episodes": 0, "goals": 0, "failing": 0}
    assert model.training["episodes"] == plan.budget
    monkeypatch.setattr(polish, "applies", lambda plan: False)
    unpolished = train(plan)
    assert np.array_equal(model.q, unpolished.q) and np.array_equal(model.q_stay, unpolished.q_stay)
    assert model.q.tobytes() == unpolished.q.tobytes()


def test_goals_that_keep_failing_learn_until_the_budget_has_run_again(monkeypatch):
    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.1, goals=("L5",)))
    real = polish.judge_model

    def always_failing(model, **kw):
        report, failing = real(model, **kw)
        return report, np.ones_like(failing)

    monkeypatch.setattr(polish, "judge_model", always_failing)
    model = train(plan)
    assert model.training["polish"] == {"episodes": plan.budget, "goals": 1, "failing": 1}
    assert model.training["episodes"] == 2 * plan.budget
    extra = [(c["first"], c["last"]) for c in model.training["history"] if c["first"] > plan.budget]
    length = plan.budget // polish.ROUNDS  # 281: 12 rounds, and the 11 episodes left
    assert extra == [(plan.budget + 1 + i * length, plan.budget + min((i + 1) * length, plan.budget)) for i in range(13)]


def test_what_is_polished_sarsa_and_explicit_episodes_are_not():
    layout = load_layout(GUITAR)
    assert polish.applies(plan_training(layout, TrainingOptions(slip=0.1)))
    assert not polish.applies(plan_training(layout, TrainingOptions(slip=0.1, episodes=500)))
    assert not polish.applies(plan_training(layout, TrainingOptions(slip=0.1, method="sarsa")))
    assert not polish.applies(plan_training(layout, TrainingOptions()))


def test_the_summary_words_the_extra_episodes():
    assert polish_text(None) == ""
    assert polish_text({"episodes": 0, "goals": 0, "failing": 0}) == "; every goal passed check at its end"
    assert (
        polish_text({"episodes": 734, "goals": 1, "failing": 0}) == ", then 734 more for the 1 goal failing check at its end: all pass now"
    )
    assert (
        polish_text({"episodes": 4405, "goals": 3, "failing": 2})
        == ", then 4,405 more for the 3 goals failing check at its end: 2 still failing"
    )


def test_train_and_info_say_how_many_episodes_the_failing_goals_took(run, model_path):
    result = run(["train", SMALL_WAREHOUSE, "--slip", "0.2", "--seed", "2"])
    assert result.exit_code == 0, result.stderr
    lines = result.stderr.splitlines()
    assert lines[0].endswith(", slip 0.2, up to 4,405 episodes (then up to as many more for the goals failing check)")
    assert lines[1].startswith(
        "trained 5,139 episodes (budget used, then 734 more for the 1 goal failing check at its end: all pass now) in "
    )
    assert "optimal routes: 2,256 of 2,256 trained pairs (100.0%) follow an optimal policy" in result.stderr
    assert "warning" not in result.stderr
    with open_model(model_path) as saved:
        assert saved.training["polish"] == {"episodes": 734, "goals": 1, "failing": 0}
    info = run(["info", "--model", model_path])
    assert "q-learning, 5,139 episodes (budget used, then 734 more for the 1 goal failing check at its end: all pass now)" in info.stdout
    shown = run(["show-training", "--model", model_path, "--format", "csv"])
    assert shown.stdout.splitlines()[-2:] == [line for line in shown.stdout.splitlines() if line.startswith(("4406,4772,", "4773,5139,"))]


def test_shards_merge_their_extra_episodes():
    assert polish.merged_record([None, None]) == {}
    records = [
        {"episodes": 0, "goals": 0, "failing": 0},
        {"episodes": 734, "goals": 1, "failing": 0},
        {"episodes": 367, "goals": 2, "failing": 1},
    ]
    assert polish.merged_record(records) == {"polish": {"episodes": 734, "goals": 3, "failing": 1}}


def test_the_warning_counts_the_extra_episodes_when_goals_still_fail():
    from qroute.checking.optimality import CheckReport
    from qroute.output.reports import default_training_warning

    plan = plan_training(load_layout(GUITAR), TrainingOptions(slip=0.1, goals=("L5",), episodes=10))
    model = train(plan)
    model.training.update(budget=3383, episodes=6766, converged=False, polish={"episodes": 3383, "goals": 1, "failing": 1})
    still = CheckReport(8, 7, 0, 1.4, [(0, 4, 1.4)], "value", "optimal")
    assert default_training_warning(still, model, " -> ").startswith(
        "the training ran its whole budget of 3,383 episodes and 3,383 more for the goals failing check "
        "with only 87.5% of the trained pairs following an optimal policy (e.g. 'L1' -> 'L5': gap 1.4)"
    )
