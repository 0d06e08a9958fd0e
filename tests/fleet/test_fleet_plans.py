"""qroute fleet: plans that follow the rules (held against an independent validator), their output
formats, reproducibility, and the result file parsed back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fleetcheck import guitar_graph, json_robots, map_graph, parse_result, validate
from helpers import GUITAR, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

GUITAR_THREE = "L9 L1\nL1 L9\nL3 L7\n"

GUITAR_PLAN = (
    "robot1  L9 → L8 → L5 → L2 → L1   (arrives at t=4)\n"
    "robot2  L1 → L2 → L2 (wait) → L3 → L2 → L5 → L8 → L9   (arrives at t=7)\n"
    "robot3  L3 → L3 (wait) → L3 (wait) → L6 → L3 → L2 → L5 → L8 → L7   (arrives at t=8)\n"
)

SMALL_MAP = [
    "........",
    ".@@.@@..",
    "........",
    "..@..@@.",
    "........",
]


def write_map(path: Path, rows: list[str]) -> Path:
    path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    return path


def write_scen(path: Path, map_name: str, rows: list[str], pairs: list[tuple[tuple[int, int], tuple[int, int]]]) -> Path:
    lines = ["version 1"] + [f"0\t{map_name}\t{len(rows[0])}\t{len(rows)}\t{sx}\t{sy}\t{gx}\t{gy}\t0" for (sx, sy), (gx, gy) in pairs]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def small_map(run, tmp_path, model_path):
    """SMALL_MAP trained for every floor cell, and a scenario of 6 robots on it."""
    map_path = write_map(tmp_path / "small.map", SMALL_MAP)
    assert run(["train", map_path, "-q"]).exit_code == 0
    scen = write_scen(
        tmp_path / "small.scen",
        "small.map",
        SMALL_MAP,
        [((0, 0), (7, 4)), ((7, 4), (0, 0)), ((3, 1), (0, 4)), ((0, 4), (3, 0)), ((6, 2), (1, 2)), ((1, 2), (7, 3))],
    )
    return map_path, scen


def test_guitar_three_robots_printout(run, trained_guitar):
    result = run(["fleet", "-"], input=GUITAR_THREE)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == GUITAR_PLAN
    summary = result.stderr.strip().splitlines()
    assert len(summary) == 1 and summary[0].startswith("fleet: 3 robots, solved (proven optimal (sum of loss)); soc 19 (lower bound 12")
    assert "first solution in" in summary[0] and "configurations searched" in summary[0]


def test_guitar_plan_passes_the_independent_validator_and_check_fleet(run, trained_guitar, tmp_path):
    result = run(["fleet", "-", "--format", "json"], input=GUITAR_THREE)
    assert result.exit_code == 0, result.stderr
    record = json.loads(result.stdout)
    robots = record["robots"]
    assert [(r["name"], r["start"], r["goal"]) for r in robots] == [("robot1", "L9", "L1"), ("robot2", "L1", "L9"), ("robot3", "L3", "L7")]
    assert validate(guitar_graph(GUITAR), robots) == []
    assert record["soc"] == sum(r["arrival"] for r in robots)
    assert record["makespan"] == max(r["arrival"] for r in robots)
    assert (record["soc_lb"], record["makespan_lb"]) == (12, 4)
    assert record["optimal"] is True and record["solved"] is True
    plan = tmp_path / "plan.json"
    plan.write_text(result.stdout)
    checked = run(["check-fleet", plan])
    assert checked.exit_code == 0, checked.stdout + checked.stderr
    assert checked.stdout.startswith("valid plan: 3 robots, 8 steps, 3 at their goals; soc 19, makespan 8")


def test_csv_rows_and_their_check(run, trained_guitar, tmp_path):
    result = run(["fleet", "-", "--format", "csv"], input=GUITAR_THREE)
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[:3] == ["robot,t,location", "robot1,0,L9", "robot1,1,L8"]
    assert len(lines) == 1 + 5 + 8 + 9  # each robot's steps up to its arrival
    robots = tmp_path / "robots.txt"
    robots.write_text(GUITAR_THREE)
    checked = run(["check-fleet", "-", "--robots", robots], input=result.stdout)
    assert checked.exit_code == 0, checked.stdout


def test_the_same_seed_gives_the_same_plan(run, small_map):
    _, scen = small_map
    # the search ends by its own budgets (about 6 s here); the time limit is far above that so that a
    # starved machine does not cut one run short (a deadline decides how far along the search gets)
    first = run(["fleet", "--scenario", scen, "--agents", "6", "--format", "json", "--seed", "3", "--time-limit", "120"])
    again = run(["fleet", "--scenario", scen, "--agents", "6", "--format", "json", "--seed", "3", "--time-limit", "120"])
    assert first.exit_code == 0 and again.exit_code == 0
    assert json_robots(first.stdout) == json_robots(again.stdout)


def test_result_file_parses_back(run, small_map):
    map_path, scen = small_map
    result = run(["fleet", "--scenario", scen, "--agents", "6", "--format", "result", "--time-limit", "5"])
    assert result.exit_code == 0, result.stderr
    header, steps = parse_result(result.stdout)
    keys = [
        "agents",
        "map_file",
        "solver",
        "solved",
        "soc",
        "soc_lb",
        "makespan",
        "makespan_lb",
        "sum_of_loss",
        "sum_of_loss_lb",
        "comp_time",
        "seed",
        "starts",
        "goals",
    ]
    assert list(header) == keys
    assert header["agents"] == "6" and header["map_file"] == "small.map" and header["solved"] == "1"
    assert int(header["makespan"]) == len(steps) - 1
    starts = [(0, 0), (7, 4), (3, 1), (0, 4), (6, 2), (1, 2)]
    goals = [(7, 4), (0, 0), (0, 4), (3, 0), (1, 2), (7, 3)]
    assert header["starts"] == "".join(f"({x},{y})," for x, y in starts)
    assert header["goals"] == "".join(f"({x},{y})," for x, y in goals)
    assert steps[0] == starts and steps[-1] == goals
    graph = map_graph(SMALL_MAP)
    robots = [
        {"start": f"r{sy}c{sx}", "goal": f"r{gy}c{gx}", "path": [f"r{y}c{x}" for x, y in (s[i] for s in steps)]}
        for i, ((sx, sy), (gx, gy)) in enumerate(zip(starts, goals))
    ]
    assert validate(graph, robots) == []
    arrivals = [next(t for t in range(len(steps)) if all(s[i] == goals[i] for s in steps[t:])) for i in range(6)]
    assert int(header["soc"]) == sum(arrivals)
    assert int(header["soc_lb"]) <= int(header["sum_of_loss"]) <= int(header["soc"])
    checked = run(["check-fleet", "-", "--scenario", scen], input=result.stdout)
    assert checked.exit_code == 0, checked.stdout


def test_output_file_is_written_and_inputs_refused(run, trained_guitar, tmp_path, model_path):
    robots = tmp_path / "robots.txt"
    robots.write_text(GUITAR_THREE)
    out = tmp_path / "plan.txt"
    result = run(["fleet", robots, "--output", out])
    assert result.exit_code == 0 and result.stdout == ""
    assert out.read_text(encoding="utf-8") == GUITAR_PLAN
    for target, what in ((robots, "the robots file"), (model_path, "the model")):
        refused = run(["fleet", robots, "--output", target])
        assert refused.exit_code == 2 and refused.stdout == ""
        assert refused.stderr == f"error: --output '{target}': is {what} of this run; choose another file for --output\n"
    assert robots.read_text() == GUITAR_THREE


GRIDS = st.lists(st.lists(st.sampled_from(".....@"), min_size=5, max_size=7), min_size=3, max_size=5)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=GRIDS, robots=st.integers(2, 6), seed=st.integers(0, 1000))
def test_random_grids_get_plans_that_follow_the_rules(run, tmp_path, rows, robots, seed):
    rows = ["".join(r[: len(rows[0])]).ljust(len(rows[0]), ".") for r in rows]
    graph = map_graph(rows)
    if graph.number_of_nodes() == 0:
        return
    component = max(nx_components(graph), key=len)
    if len(component) < robots:
        return
    rng = np.random.default_rng(seed)
    cells = sorted(component)
    starts = [cells[i] for i in rng.permutation(len(cells))[:robots]]
    goals = [cells[i] for i in rng.permutation(len(cells))[:robots]]
    map_path = write_map(tmp_path / f"g{seed}.map", rows)
    model = tmp_path / f"g{seed}.npz"
    assert run(["train", map_path, "--model", model, "-q", "--method", "value-iteration"]).exit_code == 0
    text = "".join(f"{s} {g}\n" for s, g in zip(starts, goals))
    result = run(["fleet", "-", "--model", model, "--format", "json", "--time-limit", "3", "--seed", str(seed)], input=text)
    if result.exit_code == 1:  # no plan: only where none exists or the limit ended the search
        assert result.stderr.startswith(("error: no plan exists", "error: no plan within")), result.stderr
        return
    assert result.exit_code == 0, result.stderr
    robots_out = json_robots(result.stdout)
    assert [(r["start"], r["goal"]) for r in robots_out] == list(zip(starts, goals))
    assert validate(graph, robots_out) == []


def nx_components(graph):
    import networkx as nx

    return nx.strongly_connected_components(graph)


def test_ctrl_c_prints_the_best_plan_so_far(tmp_path):
    rows = ["".join("@" if (r * 7 + c * 13) % 11 == 0 else "." for c in range(24)) for r in range(24)]
    map_path = write_map(tmp_path / "busy.map", rows)
    graph = map_graph(rows)
    cells = sorted(max(nx_components(graph), key=len))
    rng = np.random.default_rng(1)
    pairs = list(zip((cells[i] for i in rng.permutation(len(cells))[:80]), (cells[i] for i in rng.permutation(len(cells))[:80])))
    robots = tmp_path / "robots.txt"
    robots.write_text("".join(f"{s} {g}\n" for s, g in pairs))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(tmp_path / "m.npz")}
    subprocess.run([sys.executable, "-m", "qroute", "train", str(map_path), "-q"], env=env, check=True)
    # a run started in the background by a non-interactive shell inherits SIGINT ignored; Python
    # then installs no Ctrl-C handler, so the child gets the default disposition back first
    proc = subprocess.Popen(
        [sys.executable, "-m", "qroute", "fleet", str(robots), "--time-limit", "120"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(10)  # the first plan comes within a second or two; the improvement runs on
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)  # generous: the machine may be shared and loaded
    assert proc.returncode == 130, err
    assert len(out.splitlines()) == 80 and all("arrives at t=" in line for line in out.splitlines())
    assert err.splitlines()[-1] == "error: interrupted: the plan above is the best found so far"
    assert "solved (interrupted)" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".gif", b"GIF8"), (".svg", b"<?xml")])
def test_pictures_of_the_plan(run, trained_guitar, tmp_path, suffix, magic):
    image = tmp_path / f"fleet{suffix}"
    result = run(["fleet", "-", "--image", image], input=GUITAR_THREE)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == GUITAR_PLAN
    assert image.read_bytes().startswith(magic)
    assert result.stderr.splitlines()[-1] == f"picture written to {image}"


def test_a_picture_format_qroute_cannot_write_is_refused_before_planning(run, trained_guitar, tmp_path):
    result = run(["fleet", "-", "--image", tmp_path / "fleet.bmp"], input=GUITAR_THREE)
    assert result.exit_code == 2 and result.stdout == ""
    assert (
        result.stderr
        == f"error: --image '{tmp_path / 'fleet.bmp'}': the picture's format is told by its extension, .gif (animated), .png or .svg\n"
    )


def test_pibt_steps_one_at_a_time_with_changing_goals(run, small_map, model_path):
    """The step issue 20 reuses: goals change between steps; every step keeps the rules."""
    from qroute.fleet.guidance import Guidance
    from qroute.fleet.pibt import Pibt
    from qroute.fleet.rules import Rules
    from qroute.model.trained import open_model

    with open_model(model_path) as model:
        layout = model.layout
        guidance = Guidance(model)
        pibt = Pibt(layout, np.random.default_rng(0))
        rules = Rules(layout)
        rng = np.random.default_rng(1)
        positions = np.array([layout.index(n) for n in ("r0c0", "r4c7", "r2c3")])
        goals = np.array([layout.index(n) for n in ("r4c7", "r0c0", "r0c3")])
        priorities = np.zeros(3)
        finished = 0
        history = [positions]
        for _ in range(120):
            ranks, columns = guidance.table(goals)
            steps = np.stack([guidance.steps(int(g)) for g in np.unique(goals)]).astype(np.int32)
            positions = pibt.step(positions, ranks, columns, priorities, steps, goals)
            history.append(positions)
            priorities = np.where(positions == goals, 0.0, priorities + 1)
            for i in np.flatnonzero(positions == goals).tolist():  # a new task: a free cell no other robot wants
                taken = set(goals.tolist()) | set(positions.tolist())
                goals[i] = int(rng.choice([v for v in range(layout.size) if v not in taken]))
                finished += 1
        assert rules.check(np.array(history), None, None) == []
        assert finished >= 6
