"""`qroute check`: the learned routes against the exact optimum, its reports and --min-optimal."""

from __future__ import annotations

import json

import networkx as nx
import pytest
from helpers import GUITAR, LAYOUTS
from test_slip_and_methods import moves_of

from qroute.layouts.layout import load_layout

SMALL = LAYOUTS / "small-warehouse.yaml"


# ----------------------------------------------------------------------------------------------
# 6. qroute check

CHECK_KEYS = {"optimal_fraction", "pairs", "optimal", "worst_gap", "worst_pairs", "measure", "tolerance", "yardstick", "never_arrive"}


def check_json(run, model, *args):
    result = run(["check", "--format", "json", "--model", model, *args])
    assert result.stdout.endswith("\n") and result.stdout.count("\n") == 1
    return result, json.loads(result.stdout)


TRAININGS = (
    ["--method", "q-learning"],
    ["--method", "sarsa"],
    ["--method", "value-iteration"],
    ["--method", "q-learning", "--slip", "0.2"],
    ["--method", "sarsa", "--slip", "0.2"],
    ["--method", "value-iteration", "--slip", "0.2"],
    ["--explore", "softmax"],
    ["--explore", "softmax", "--slip", "0.2"],
)
KNOWN_FAILURES: dict = {}  # (layout, training) -> reason, for a default training that fails check
PASSING = [
    pytest.param(
        layout,
        args,
        id=f"{layout.stem}-{'-'.join(a.lstrip('-') for a in args)}",
        marks=[pytest.mark.xfail(reason=KNOWN_FAILURES[(layout, tuple(args))], strict=True)]
        if (layout, tuple(args)) in KNOWN_FAILURES
        else [],
    )
    for layout in (GUITAR, SMALL)
    for args in TRAININGS
]


@pytest.mark.parametrize("layout, args", PASSING)
def test_check_passes_for_default_trainings(run, tmp_path, layout, args):
    model = tmp_path / "m.npz"
    trained = run(["train", layout, *args, "--model", model])
    assert trained.exit_code == 0, trained.stderr
    # judged by the shortest route (the optimal value under slip) even where the default yardstick is arrival (SARSA)
    yardstick = "optimal" if "--slip" in args else "shortest"
    result, report = check_json(run, model, "--yardstick", yardstick)
    assert set(report) == CHECK_KEYS and report["yardstick"] == yardstick and report["never_arrive"] == 0
    expected_pairs = 72 if layout == GUITAR else 48 * 47
    assert report["pairs"] == expected_pairs
    assert report["measure"] == ("value" if "--slip" in args else "hops")
    assert (report["optimal_fraction"], report["optimal"], report["worst_pairs"]) == (1.0, expected_pairs, []), report["worst_pairs"]
    assert result.exit_code == 0
    assert result.stderr == ""


def test_check_fails_for_an_under_trained_model_and_lists_the_worst_pairs(run, tmp_path):
    model = tmp_path / "m.npz"
    assert run(["train", GUITAR, "--episodes", "2", "--model", model]).exit_code == 0
    result, report = check_json(run, model)
    assert result.exit_code == 1
    assert set(report) == CHECK_KEYS
    assert report["pairs"] == 72 and report["measure"] == "hops" and report["tolerance"] == 0
    assert 0 < report["optimal_fraction"] < 1
    assert report["optimal_fraction"] == report["optimal"] / 72
    assert result.stderr == f"error: optimal fraction {report['optimal_fraction']:.6g} is below --min-optimal 1\n"
    assert len(report["worst_pairs"]) == 5
    assert report["worst_gap"] is None  # some pair never arrives
    # Every listed pair really is served badly: `route` refuses it as a loop (gap None) or is longer.
    graph = nx.DiGraph([(s, t) for s, targets in moves_of(load_layout(GUITAR)).items() for t in targets])
    for pair in report["worst_pairs"]:
        assert set(pair) == {"start", "goal", "gap"}
        routed = run(["route", pair["start"], pair["goal"], "--format", "json", "--model", model])
        if pair["gap"] is None:
            assert routed.exit_code == 1 and "goes round in a loop" in routed.stderr
        else:
            hops = json.loads(routed.stdout)["hops"]
            assert hops - nx.shortest_path_length(graph, pair["start"], pair["goal"]) == pair["gap"] > 0


def test_check_optimal_count_matches_the_routes_a_user_gets(run, tmp_path):
    # Independently of check: route every pair and count those whose route is a shortest one.
    model = tmp_path / "m.npz"
    assert run(["train", GUITAR, "--episodes", "3", "--model", model]).exit_code == 0
    _, report = check_json(run, model)
    layout = load_layout(GUITAR)
    graph = nx.DiGraph([(s, t) for s, targets in moves_of(layout).items() for t in targets])
    pairs = [(a, b) for a in layout.names for b in layout.names if a != b]
    routed = run(["route", "--pairs", "-", "--format", "json", "--model", model], input="".join(f"{a}\t{b}\n" for a, b in pairs))
    records = [json.loads(line) for line in routed.stdout.splitlines()]
    shortest = sum(1 for r in records if r["route"] is not None and r["hops"] == nx.shortest_path_length(graph, r["start"], r["goal"]))
    assert report["optimal"] == shortest < 72


def test_check_text_report(run, tmp_path):
    model = tmp_path / "m.npz"
    assert run(["train", GUITAR, "--episodes", "2", "--model", model]).exit_code == 0
    _, report = check_json(run, model)
    text = run(["check", "--model", model, "--worst", "2"])
    assert text.exit_code == 1
    lines = text.stdout.splitlines()
    assert (
        lines[0]
        == f"optimal_fraction {report['optimal_fraction']:.6g} ({report['optimal']} of 72 pairs optimal against shortest routes (hops), tolerance 0)"
    )
    assert lines[1] == "worst_gap never arrives"
    assert lines[2:] == [f"  {p['start']} → {p['goal']}: gap never arrives" for p in report["worst_pairs"][:2]]


def test_check_min_optimal_lets_a_partly_trained_model_pass(run, tmp_path):
    model = tmp_path / "m.npz"
    assert run(["train", GUITAR, "--episodes", "3", "--model", model]).exit_code == 0
    _, report = check_json(run, model)
    assert 0.5 <= report["optimal_fraction"] < 1
    passed = run(["check", "--format", "json", "--min-optimal", "0.5", "--model", model])
    assert passed.exit_code == 0 and passed.stderr == ""
    assert json.loads(passed.stdout) == report
    bar = f"{report['optimal_fraction'] + 0.01:.2f}"
    failed = run(["check", "--format", "json", "--min-optimal", bar, "--model", model])
    assert failed.exit_code == 1
    assert failed.stderr == f"error: optimal fraction {report['optimal_fraction']:.6g} is below --min-optimal {float(bar):g}\n"


@pytest.mark.parametrize("value", ["1.5", "-0.1"])
def test_check_min_optimal_out_of_range(run, tmp_path, value):
    model = tmp_path / "m.npz"
    assert run(["train", GUITAR, "--model", model]).exit_code == 0
    result = run(["check", "--min-optimal", value, "--model", model])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr == f"error: --min-optimal must be in [0, 1], got {value}\n"
