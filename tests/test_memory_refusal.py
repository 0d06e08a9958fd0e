"""Not enough memory: a training that would not fit is refused before it starts, with how much it
needs and a --goal suggestion that fits; the model on disk is kept.
"""

from __future__ import annotations

import re

import pytest
from helpers import GUITAR, LAYOUTS
from test_grid import train_ok
from test_grid_pictures import LOOP

from qroute.errors import ResourceError
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training

# ----------------------------------------------------------------------------------------------
# Not enough memory: refused before training, with how much is needed and a --goal suggestion

MEMORY_MESSAGE = re.compile(
    r"training (?P<goals>[\d,]+) goals on '(?P<name>[^']+)' \((?P<size>[\d,]+) locations, (?P<moves>[\d,]+) moves\) "
    r"needs about (?P<need>[\d.]+) (?P<need_unit>GB|MB) of memory, more than the (?P<have>[\d.]+) (?P<have_unit>GB|MB) available; "
    r"train at most about (?P<fits>[\d,]+) goals at a time with --goal"
)
UNIT = {"MB": 1e6, "GB": 1e9}


def test_plan_training_refuses_when_memory_is_short():
    layout = load_layout(LAYOUTS / "large-warehouse.yaml")
    with pytest.raises(ResourceError) as err:
        plan_training(layout, TrainingOptions(), memory_limit=200_000_000)
    assert err.value.exit_code == 1
    message = str(err.value)
    match = MEMORY_MESSAGE.fullmatch(message)
    assert match, message
    assert (match["goals"], match["name"], match["size"], match["moves"]) == ("3,410", "large-warehouse", "3,410", f"{layout.move_count:,}")
    assert (match["have"], match["have_unit"]) == ("0.2", "GB")
    need = float(match["need"]) * UNIT[match["need_unit"]]
    assert need > 200_000_000
    assert need >= 4 * layout.move_count * layout.size  # at least one float32 Q-value per move per goal
    assert int(match["fits"].replace(",", "")) >= 1


def test_plan_training_with_enough_memory_is_not_refused():
    layout = load_layout(LAYOUTS / "small-warehouse.yaml")
    plan = plan_training(layout, TrainingOptions(), memory_limit=10**12)
    assert len(plan.goals) == 48


def largest_accepted_goal_count(layout, limit: int) -> int:
    """The most goals plan_training itself accepts under ``limit`` (0 if not even one)."""
    low, high = 0, layout.size
    while low < high:
        mid = (low + high + 1) // 2
        try:
            plan_training(layout, TrainingOptions(goals=layout.names[:mid]), memory_limit=limit)
            low = mid
        except ResourceError:
            high = mid - 1
    return low


def test_memory_refusal_suggests_about_as_many_goals_as_fit():
    layout = load_layout(LAYOUTS / "large-warehouse.yaml")
    with pytest.raises(ResourceError) as err:
        plan_training(layout, TrainingOptions(), memory_limit=200_000_000)
    suggested = int(MEMORY_MESSAGE.fullmatch(str(err.value))["fits"].replace(",", ""))
    fits = largest_accepted_goal_count(layout, 200_000_000)
    assert fits // 2 <= suggested <= fits


def test_memory_refusal_advice_can_be_followed():
    layout = load_layout(GUITAR)
    with pytest.raises(ResourceError) as err:
        plan_training(layout, TrainingOptions(), memory_limit=1_000_000)
    match = MEMORY_MESSAGE.fullmatch(str(err.value))
    if match:  # it suggests a number of goals: that many must then be accepted
        suggested = int(match["fits"].replace(",", ""))
        plan_training(layout, TrainingOptions(goals=layout.names[:suggested]), memory_limit=1_000_000)


def test_train_refused_for_memory_exits_1_and_keeps_the_model(run, write_layout, model_path, monkeypatch):
    train_ok(run, write_layout(LOOP))
    before = model_path.read_bytes()
    monkeypatch.setattr("qroute.learning.memory.available_memory", lambda: 200_000_000)
    result = run(["train", LAYOUTS / "large-warehouse.yaml"])
    assert result.exit_code == 1, result.stderr
    assert result.stdout == ""
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    match = MEMORY_MESSAGE.fullmatch(result.stderr[len("error: ") : -1])
    assert match, result.stderr
    assert (match["goals"], match["name"], match["size"], match["have"], match["have_unit"]) == (
        "3,410",
        "large-warehouse",
        "3,410",
        "0.2",
        "GB",
    )
    assert model_path.read_bytes() == before
    assert sorted(p.name for p in model_path.parent.iterdir() if p.name.startswith("model")) == ["model.npz"]
    assert run(["route", "Hook"]).stdout.endswith(" → Home\n")  # the old model still answers


def test_train_refused_for_memory_takes_goal_to_fit(run, model_path, monkeypatch):
    """The suggested way out: with --goal, the same memory is enough."""
    monkeypatch.setattr("qroute.learning.memory.available_memory", lambda: 200_000_000)
    assert run(["train", LAYOUTS / "large-warehouse.yaml"]).exit_code == 1
    result = run(["train", LAYOUTS / "large-warehouse.yaml", "--goal", "Dock1", "--goal", "Packing"])
    assert result.exit_code == 0, result.stderr
    assert model_path.is_file()
