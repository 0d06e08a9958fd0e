"""Issue 18's property: random layouts (graphs and grids, with and without slip), every method and
exploration rule, random seeds, trained with default options: every trained pair's greedy route
arrives, or train warns (and without slip, it arrives)."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qroute.checking.optimality import check_model
from qroute.errors import QrouteError
from qroute.layouts.layout import parse_layout_yaml
from qroute.learning import training
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.output import reports


@st.composite
def graph_layouts(draw) -> str:
    n = draw(st.integers(2, 7))
    names = [f"L{i}" for i in range(n)]
    lines = [f"locations: [{', '.join(names)}]", "adjacency:"]
    for i in range(1, n):  # a spanning tree keeps it connected; extra moves both ways or one way
        lines.append(f"  L{i}: [L{draw(st.integers(0, i - 1))}]")
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=n))
    one_way = [f"  L{a}: [L{b}]" for a, b in extra if a != b]
    if one_way:
        lines += ["one_way:"] + one_way
    return "\n".join(lines) + "\n"


@st.composite
def grid_layouts(draw) -> str:
    rows, columns = draw(st.integers(1, 4)), draw(st.integers(2, 5))
    cells = [["#" if draw(st.integers(0, 9)) < 2 else "." for _ in range(columns)] for _ in range(rows)]
    cells[0][0] = cells[0][1] = "."  # at least one move
    text = "grid: |\n" + "".join(f"  {''.join(row)}\n" for row in cells)
    return text + ("moves: 8\n" if draw(st.booleans()) else "")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    text=st.one_of(graph_layouts(), grid_layouts()),
    slip=st.sampled_from([0.0, 0.0, 0.1, 0.2]),
    method=st.sampled_from(["q-learning", "sarsa", "value-iteration"]),
    explore=st.sampled_from(["epsilon", "softmax"]),
    seed=st.integers(0, 2**16),
)
def test_default_trainings_arrive_or_warn(text, slip, method, explore, seed):
    try:
        layout = parse_layout_yaml(text)
        plan = plan_training(layout, TrainingOptions(method=method, explore=explore, seed=seed, slip=slip))
    except QrouteError:  # refused before training, with its reason: nothing trained
        return
    model = training.train(plan)
    report = check_model(model)
    warned = reports.default_training_warning(report, model, "->")
    assert report.never_arrive == 0 or warned is not None
    if slip == 0:
        assert report.never_arrive == 0, (text, method, explore, seed, model.training["episodes"], plan.budget)
