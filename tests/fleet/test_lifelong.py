"""qroute fleet --lifelong and check-fleet --lifelong: the competition's files read (and refused in
one line), the assignment rules, plans held against the independent validator, the finished tasks
recounted by the checker, hand-broken plans caught, late steps and Ctrl-C."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fleetcheck import guitar_graph, map_graph, validate
from helpers import GUITAR

from qroute.fleet.lifelong.assign import Assigner

# a competition map: T and @ blocked, E and S free (14 x 10, one component)
COMP_MAP = [
    "..........",
    ".TT.@@.E..",
    "..........",
    "..@@..TT..",
    "...S......",
    ".@@..@@.E.",
    "..........",
]
FLOOR = ["".join("." if ch in ".ES" else "@" for ch in row) for row in COMP_MAP]
WIDTH = len(COMP_MAP[0])


def cell(r: int, c: int) -> int:
    return r * WIDTH + c


def free_cells() -> list[int]:
    return [cell(r, c) for r, row in enumerate(FLOOR) for c, ch in enumerate(row) if ch == "."]


def write_problem(tmp_path: Path, starts: list[int], tasks: list[str], team: int | None = None, strategy: str = "roundrobin") -> Path:
    (tmp_path / "maps").mkdir(exist_ok=True)
    (tmp_path / "maps" / "comp.map").write_text(f"type octile\nheight {len(COMP_MAP)}\nwidth {WIDTH}\nmap\n" + "\n".join(COMP_MAP) + "\n")
    (tmp_path / "comp.agents").write_text(f"{len(starts)}\n" + "".join(f"{s}\n" for s in starts))
    (tmp_path / "comp.tasks").write_text(f"{len(tasks)}\n" + "".join(f"{t}\n" for t in tasks))
    spec = {
        "mapFile": "maps/comp.map",
        "agentFile": "comp.agents",
        "taskFile": "comp.tasks",
        "teamSize": team if team is not None else len(starts),
        "numTasksReveal": 1,
        "taskAssignmentStrategy": strategy,
    }
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(spec))
    return path


@pytest.fixture
def comp(run, tmp_path, model_path):
    """The competition map trained for every floor cell; 8 robots, 40 random single-cell tasks."""
    (tmp_path / "maps").mkdir()
    map_path = tmp_path / "maps" / "comp.map"
    map_path.write_text(f"type octile\nheight {len(COMP_MAP)}\nwidth {WIDTH}\nmap\n" + "\n".join(COMP_MAP) + "\n")
    result = run(["train", map_path, "--passable", "E", "-q"])
    assert result.exit_code == 0, result.stderr
    rng = np.random.default_rng(3)
    cells = free_cells()
    starts = [int(c) for c in rng.choice(cells, 8, replace=False)]
    tasks = [str(int(c)) for c in rng.choice(cells, 40)]
    return write_problem(tmp_path, starts, tasks)


def named(path: list[int]) -> list[str]:
    return [f"r{c // WIDTH}c{c % WIDTH}" for c in path]


def test_assignment_rules():
    rr = Assigner("roundrobin", 3, 7)
    assert [rr.next(0), rr.next(0), rr.next(0)] == [0, 3, 6]
    assert [rr.next(2), rr.next(2), rr.next(2)] == [2, 5, 1]  # (j * 3 + 2) mod 7
    greedy = Assigner("greedy", 2, 3)
    assert [greedy.next(1), greedy.next(0), greedy.next(1), greedy.next(0)] == [0, 1, 2, None]


def test_lifelong_positions_valid_and_recounted(run, comp, tmp_path):
    result = run(["fleet", "--lifelong", comp, "--steps", "60", "--format", "positions", "--seed", "4"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert plan["steps"] == 60 and len(plan["paths"]) == 8 and all(len(p) == 61 for p in plan["paths"])
    graph = map_graph(FLOOR)
    robots = [{"start": named(p)[0], "goal": named(p)[-1], "path": named(p)} for p in plan["paths"]]
    assert validate(graph, robots) == []
    assert len(plan["finished"]) > 10  # 8 robots on a 61-cell map do finish tasks
    # the same seed, the same plan
    again = run(["fleet", "--lifelong", comp, "--steps", "60", "--format", "positions", "--seed", "4"])
    assert again.stdout == result.stdout
    summary = result.stderr.strip().splitlines()[-1]
    assert summary.startswith(f"lifelong: 8 robots, 60 steps (roundrobin), {len(plan['finished'])} tasks finished")
    assert "0 late steps" in summary
    # the checker's own recount agrees
    saved = tmp_path / "positions.json"
    saved.write_text(result.stdout)
    checked = run(["check-fleet", saved, "--lifelong", "--problem", comp, "--format", "json"])
    assert checked.exit_code == 0, checked.stderr
    report = json.loads(checked.stdout)
    assert report["valid"] and report["finished"] == len(plan["finished"]) == report["claimed"]


def test_competition_output_file(run, comp, tmp_path):
    out = tmp_path / "result.json"
    result = run(["fleet", "--lifelong", comp, "--steps", "30", "--output", out])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    data = json.loads(out.read_text())
    for key in ("numTaskFinished", "sumOfCost", "makespan", "actualPaths", "events", "plannerTimes", "errors"):
        assert key in data
    assert data["makespan"] == 30 and len(data["plannerTimes"]) == 30 and data["errors"] == []
    assert all(len(a.split(",")) == 30 and set(a.split(",")) <= set("NSEOW") for a in data["actualPaths"])
    finished = sum(1 for events in data["events"] for e in events if e[2] == "finished")
    assert finished == data["numTaskFinished"]
    assert data["sumOfCost"] == sum(sum(1 for a in p.split(",") if a != "W") for p in data["actualPaths"])


def test_greedy_runs_out_of_tasks(run, tmp_path, comp):
    cells = free_cells()
    problem = write_problem(tmp_path, cells[:3], [str(cells[-1]), str(cells[-2]), f"{cells[-3]},{cells[0]}"], strategy="greedy")
    result = run(["fleet", "--lifelong", problem, "--steps", "80", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert sorted(f["task"] for f in plan["finished"]) == [0, 1, 2]  # every task once, the errand pair in order
    rr = run(["fleet", "--lifelong", problem, "--steps", "80", "--format", "positions", "--assign", "roundrobin"])
    assert len(json.loads(rr.stdout)["finished"]) > 3  # round robin repeats tasks


def test_named_robots_and_tasks_on_a_graph_layout(run, trained_guitar, tmp_path):
    robots = tmp_path / "robots.txt"
    robots.write_text("L1\nL9\n")
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("L9\nL1, L7\nL3\n# a comment\nL5\n")
    result = run(["fleet", "--lifelong", "--robots", robots, "--tasks", tasks, "--steps", "40", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert plan["paths"][0][0] == "L1" and plan["paths"][1][0] == "L9"
    robots_ = [{"start": p[0], "goal": p[-1], "path": p} for p in plan["paths"]]
    assert validate(guitar_graph(GUITAR), robots_) == []
    assert plan["finished"][0]["task"] in (0, 1)
    saved = tmp_path / "plan.json"
    saved.write_text(result.stdout)
    checked = run(["check-fleet", saved, "--lifelong", "--robots", robots, "--tasks", tasks])
    assert checked.exit_code == 0, checked.stderr
    assert f"{len(plan['finished'])} tasks finished (roundrobin)" in checked.stdout


@pytest.mark.parametrize(
    "starts, tasks, team, message",
    [
        ([0, 1], ["11"], None, "comp.tasks:2: task cell 11 (row 1, column 1) is an obstacle"),
        ([0, 999], ["2"], None, "comp.agents:3: robot start cell 999 is outside the 7 x 10 map"),
        ([0, 1], ["2"], 3, "problem.json: teamSize 3 asks for more robots than the 2 starts of"),
        ([0, 1], ["2", "x3"], None, "comp.tasks:3: expected a cell (row * 10 + col), got 'x3'"),
        ([0, 0], ["2"], None, "robots 1 and 2 start on one location: r0c0"),
    ],
)
def test_bad_problem_files(run, comp, tmp_path, starts, tasks, team, message):
    problem = write_problem(tmp_path, starts, tasks, team)
    result = run(["fleet", "--lifelong", problem, "--steps", "5"])
    assert result.exit_code == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines


def test_a_model_of_another_layout(run, comp, trained_guitar):
    result = run(["fleet", "--lifelong", comp, "--steps", "5"])
    assert result.exit_code == 2
    assert "is not this map; train the map first: qroute train" in result.stderr and "--passable E" in result.stderr


def test_count_mismatch(run, comp, tmp_path):
    problem = write_problem(tmp_path, [0, 1], ["2"])
    (tmp_path / "comp.tasks").write_text("3\n2\n5\n")
    result = run(["fleet", "--lifelong", problem, "--steps", "5"])
    assert result.exit_code == 2 and "comp.tasks:1: the count says 3 lines, the file has 2" in result.stderr


def broken(plan: dict, how: str) -> dict:
    paths = [list(p) for p in plan["paths"]]
    if how == "jump":
        paths[0][5] = paths[0][4] + 2 * WIDTH if paths[0][4] + 2 * WIDTH in free_cells() else paths[0][4] + 2
    elif how == "vertex":
        paths[1][7] = paths[0][7]
    elif how == "blocked":
        paths[2][3] = cell(1, 1)
    elif how == "edge":
        a, b = paths[0][9], paths[1][9]
        paths[0][10], paths[1][10] = b, a
    return {**plan, "paths": paths}


@pytest.mark.parametrize("how", ["jump", "vertex", "blocked", "edge"])
def test_checker_catches_broken_plans(run, comp, tmp_path, how):
    result = run(["fleet", "--lifelong", comp, "--steps", "20", "--format", "positions"])
    plan = broken(json.loads(result.stdout), how)
    saved = tmp_path / "broken.json"
    saved.write_text(json.dumps(plan))
    checked = run(["check-fleet", saved, "--lifelong", "--problem", comp, "--format", "json"])
    assert checked.exit_code == 1, checked.stderr
    report = json.loads(checked.stdout)
    assert not report["valid"] and report["violations"].get(how), report["violations"]
    assert "error: the plan breaks the rules" in checked.stderr


def test_checker_recounts_a_false_claim(run, comp, tmp_path):
    result = run(["fleet", "--lifelong", comp, "--steps", "20", "--format", "positions"])
    plan = json.loads(result.stdout)
    real = len(plan["finished"])
    plan["finished"] = plan["finished"] * 2
    saved = tmp_path / "claim.json"
    saved.write_text(json.dumps(plan))
    checked = run(["check-fleet", saved, "--lifelong", "--problem", comp])
    assert checked.exit_code == 0
    assert f"the plan claims {2 * real} finished tasks; replayed under roundrobin, it finishes {real}" in checked.stderr


def test_late_steps_make_everyone_wait(run, comp):
    result = run(["fleet", "--lifelong", comp, "--steps", "10", "--step-time", "1e-9", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert all(len(set(p)) == 1 for p in plan["paths"]) and plan["lateSteps"] == 10
    assert "10 late steps" in result.stderr
    # with rotation a late step turns nobody either
    result = run(["fleet", "--lifelong", comp, "--steps", "10", "--step-time", "1e-9", "--rotation", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert all(len(set(p)) == 1 for p in plan["paths"]) and all(set(h) == {0} for h in plan["headings"])


def test_ctrl_c_writes_the_plan_so_far(run, comp, monkeypatch):
    from qroute.fleet.pibt import Pibt

    real = Pibt.step
    calls = []

    def step(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 6:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Pibt, "step", step)
    result = run(["fleet", "--lifelong", comp, "--steps", "50", "--format", "positions"])
    assert result.exit_code == 130, result.stderr
    plan = json.loads(result.stdout)
    assert plan["steps"] == 5
    assert result.stderr.strip().splitlines()[-1] == "error: interrupted at step 5 of 50: the plan so far is written"


def test_option_errors(run, comp):
    assert (
        "--robots, --tasks, --assign, --rotation and --per-robot go with --lifelong" in run(["fleet", "x.txt", "--assign", "greedy"]).stderr
    )
    assert "--assign must be greedy or roundrobin" in run(["fleet", "--lifelong", comp, "--assign", "nearest"]).stderr
    assert "--steps must be in" in run(["fleet", "--lifelong", comp, "--steps", "0"]).stderr
    assert "--lifelong needs a problem JSON" in run(["fleet", "--lifelong"]).stderr


def test_rotation_model(run, comp, tmp_path):
    result = run(["fleet", "--lifelong", comp, "--steps", "60", "--rotation", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    assert "(roundrobin, rotation)" in result.stderr and plan["finished"]
    steps = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}
    for path, heads in zip(plan["paths"], plan["headings"]):
        assert heads[0] == 0
        for t in range(1, len(path)):
            (r0, c0), (r1, c1) = divmod(path[t - 1], WIDTH), divmod(path[t], WIDTH)
            if path[t] != path[t - 1]:
                assert heads[t] == heads[t - 1] and (r1 - r0, c1 - c0) == steps[heads[t]]  # forward only
            else:
                assert (heads[t] - heads[t - 1]) % 4 in (0, 1, 3)  # a wait or a 90-degree turn
    robots = [{"start": named(p)[0], "goal": named(p)[-1], "path": named(p)} for p in plan["paths"]]
    assert validate(map_graph(FLOOR), robots) == []
    saved = tmp_path / "rot.json"
    saved.write_text(result.stdout)
    checked = run(["check-fleet", saved, "--lifelong", "--problem", comp, "--format", "json"])
    assert checked.exit_code == 0 and json.loads(checked.stdout)["finished"] == len(plan["finished"])
    # a half turn in one step, and a sideways move, are caught
    moved = next(t for t in range(1, 61) if plan["paths"][0][t] != plan["paths"][0][t - 1])
    plan["headings"][0][moved] = (plan["headings"][0][moved] + 1) % 4
    plan["headings"][1][1] = (plan["headings"][1][0] + 2) % 4
    saved.write_text(json.dumps(plan))
    checked = run(["check-fleet", saved, "--lifelong", "--problem", comp, "--format", "json"])
    assert checked.exit_code == 1
    assert json.loads(checked.stdout)["violations"]["turn"] >= 2
    out = tmp_path / "result.json"
    assert run(["fleet", "--lifelong", comp, "--steps", "20", "--rotation", "--output", out]).exit_code == 0
    data = json.loads(out.read_text())
    assert data["actionModel"] == "MAPF_T" and all(set(a.split(",")) <= set("FRCW") for a in data["actualPaths"])


def test_rotation_needs_a_grid(run, trained_guitar, tmp_path):
    robots = tmp_path / "robots.txt"
    robots.write_text("L1\n")
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("L9\n")
    result = run(["fleet", "--lifelong", "--robots", robots, "--tasks", tasks, "--rotation"])
    assert result.exit_code == 2 and "--rotation needs a grid layout" in result.stderr


def test_an_untrained_task_cell(run, tmp_path):
    assert run(["train", GUITAR, "--goal", "L9", "-q"]).exit_code == 0
    robots = tmp_path / "robots.txt"
    robots.write_text("L1\n")
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("L9\nL3\n")
    result = run(["fleet", "--lifelong", "--robots", robots, "--tasks", tasks, "--steps", "5"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "a task cell is not a trained goal: the model was not trained for goal 'L3'" in lines[0]
    assert "(or just the task cells, each with --goal)" in lines[0]


def test_lifelong_gif(run, comp, tmp_path):
    image = tmp_path / "run.gif"
    result = run(["fleet", "--lifelong", comp, "--steps", "12", "--image", image, "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    assert image.read_bytes()[:4] == b"GIF8"
    assert "the first 12 steps; squares: each robot's first errand" in result.stderr
    refused = run(["fleet", "--lifelong", comp, "--image", tmp_path / "run.png"])
    assert refused.exit_code == 2 and "give a file name ending in .gif" in refused.stderr


def test_per_robot_figures(run, comp):
    result = run(["fleet", "--lifelong", comp, "--steps", "30", "--per-robot", "--format", "positions"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(result.stdout)
    lines = [line for line in result.stderr.splitlines() if line.startswith("robot ")]
    assert len(lines) == 8
    for k, line in enumerate(lines):
        mine = sum(1 for f in plan["finished"] if f["robot"] == k)
        moves = sum(1 for a, b in zip(plan["paths"][k], plan["paths"][k][1:]) if a != b)
        assert line.startswith(f"robot {k}: {mine} tasks finished") and f", {moves} moves, {30 - moves} waits" in line


@pytest.mark.parametrize("kind", ["fifo", "folder", "missing", "not utf-8"])
def test_a_hostile_problem_file_is_one_line(run, comp, tmp_path, kind):
    import os

    path = tmp_path / "hostile.json"
    if kind == "fifo":
        os.mkfifo(path)
        expected = f"error: {path}: is not a regular file (it is a FIFO); give a problem file\n"
    elif kind == "folder":
        path.mkdir()
        expected = f"error: {path}: is a directory, not a problem file\n"
    elif kind == "missing":
        expected = f"error: {path}: no such problem file\n"
    else:
        path.write_bytes(b"\xff\xfe{")
        expected = f"error: {path}: not a text file (it is not UTF-8)\n"
    result = run(["fleet", "--lifelong", path, "--steps", "5"])
    assert (result.exit_code, result.stdout, result.stderr) == (2, "", expected)


def test_a_real_sigint_writes_the_plan_so_far(run, comp, tmp_path, model_path):
    """qroute fleet --lifelong in its own process, its stderr a terminal (so the progress bar shows
    the steps): SIGINT once it is stepping; exit 130, the one line naming the step, a valid plan."""
    import os
    import pty
    import re
    import signal
    import subprocess
    import sys
    import time

    from helpers import ROOT

    out = tmp_path / "plan.json"
    master, slave = pty.openpty()
    args = [sys.executable, "-m", "qroute", "fleet", "--lifelong", str(comp), "--steps", "100000", "--format", "positions"]
    child = subprocess.Popen(
        [*args, "--output", str(out)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=slave,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT), QROUTE_MODEL=str(model_path)),
    )
    os.close(slave)
    seen = b""
    try:
        deadline = time.monotonic() + 120
        while not re.search(r" [1-9][\d,]*/100,?000", re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", seen.decode(errors="replace"))):  # the bar
            assert time.monotonic() < deadline and child.poll() is None, seen
            seen += os.read(master, 4096)
        child.send_signal(signal.SIGINT)
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed its terminal
                break
            if not chunk:
                break
            seen += chunk
        assert child.wait(timeout=60) == 130
    finally:
        if child.poll() is None:
            child.kill()
        os.close(master)
    text = seen.decode()
    assert "Traceback" not in text and "KeyboardInterrupt" not in text
    last = re.split(r"[\r\n]+", re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", text).strip())[-1]
    match = re.fullmatch(r"error: interrupted at step ([\d,]+) of 100,000: the plan so far is written", last)
    assert match, last
    plan = json.loads(out.read_text())
    done = int(match.group(1).replace(",", ""))
    assert 0 < done < 100_000 and plan["steps"] == done and all(len(p) == done + 1 for p in plan["paths"])
    checked = run(["check-fleet", out, "--lifelong", "--problem", comp, "--format", "json"])
    assert checked.exit_code == 0, checked.stdout + checked.stderr
    report = json.loads(checked.stdout)
    assert report["valid"] and report["finished"] == len(plan["finished"]) > 0


def rotation_bfs(goal: int, shortest_only: bool) -> dict[tuple[int, int], int]:
    """Steps to the goal from every (cell, heading), by a plain BFS backwards over forward moves and
    turns; ``shortest_only``: forward moves only onto a cell nearer the goal (as the learned values rank them)."""
    from collections import deque

    floor = {cell(r, c) for r, row in enumerate(FLOOR) for c, ch in enumerate(row) if ch == "."}
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))

    def ahead(v: int, h: int) -> int | None:
        r, c = divmod(v, WIDTH)
        r, c = r + steps[h][0], c + steps[h][1]
        return cell(r, c) if 0 <= r < len(FLOOR) and 0 <= c < WIDTH and cell(r, c) in floor else None

    near = {goal: 0}  # cell distances, for the shortest-only moves
    queue = deque([goal])
    while queue:
        v = queue.popleft()
        for h in range(4):
            u = ahead(v, h)
            if u is not None and u not in near:
                near[u] = near[v] + 1
                queue.append(u)
    into: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for v in floor:
        for h in range(4):
            for nxt in [(v, (h + 1) % 4), (v, (h + 3) % 4)]:
                into.setdefault(nxt, []).append((v, h))
            u = ahead(v, h)
            if u is not None and (not shortest_only or near[u] < near[v]):
                into.setdefault((u, h), []).append((v, h))
    dist = {(goal, h): 0 for h in range(4)}
    queue = deque(dist)
    while queue:
        s = queue.popleft()
        for p in into.get(s, []):
            if p not in dist:
                dist[p] = dist[s] + 1
                queue.append(p)
    return dist


def test_heading_guidance_counts_turns(comp, model_path, tmp_path):
    from qroute.fleet.guidance import Guidance
    from qroute.fleet.lifelong.files import named_problem
    from qroute.fleet.lifelong.headings import HeadingGuidance
    from qroute.fleet.lifelong.rotation import check_layout
    from qroute.fleet.lifelong.simulate import simulate
    from qroute.model.trained import open_model

    with open_model(model_path) as model:
        layout = model.layout
        cells = check_layout(layout)
        at = {cell(int(r), int(c)): i for i, (r, c) in enumerate(cells.tolist())}
        learned, exact = HeadingGuidance(Guidance(model), cells), HeadingGuidance(Guidance(model), cells, learned=False)
        for goal in (cell(0, 0), cell(4, 3), cell(6, 9)):
            for shortest_only, guide in ((True, learned), (False, exact)):
                want = rotation_bfs(goal, shortest_only)
                got = guide.dist(at[goal])
                assert {(v, h): int(got[at[v] * 4 + h]) for v, h in want} == want
        # one robot, facing east at (0, 9), sent to (6, 0): it arrives in exactly the steps the guidance says
        start, goal = cell(0, 9), cell(6, 0)
        problem = named_problem("r0c9\n", "robots.txt", "r6c0\n", "tasks.txt", layout)
        run = simulate(model, problem, "greedy", 40, 1.0, 0, rotation=True)
        expected = rotation_bfs(goal, True)[(start, 0)]
        assert expected > 6 + 9  # 15 moves and the turns
        assert run.finished == [(0, 0, expected)]
