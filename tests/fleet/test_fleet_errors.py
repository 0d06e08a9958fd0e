"""qroute fleet and check-fleet: bad input refused in one line with its exit code, and check-fleet
naming every kind of violation in hand-made broken plans."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import assert_clean_error
from test_fleet_plans import GUITAR_THREE, SMALL_MAP, write_map, write_scen

TWO_ROOMS = ["...@...", "...@...", "...@..."]


@pytest.fixture
def robots_file(tmp_path):
    def write(text: str, name: str = "robots.txt") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


@pytest.mark.parametrize(
    "text, message",
    [
        ("L9 L1\nL9 L7\n", "robots.txt:2: robot 'robot2' has the same start as robot 'robot1' (line 1): L9"),
        ("L9 L1\nL3 L1\n", "robots.txt:2: robot 'robot2' has the same goal as robot 'robot1' (line 1): L1"),
        ("L9 L1\nL10 L7\n", "robots.txt:2: robot 'robot2': the start: unknown location 'L10' in layout 'guitar-factory'; did you mean L1?"),
        ("L9\n", "robots.txt:1: expected 'START<TAB>GOAL', got 'L9'"),
        ("# nothing\n", "robots.txt: no robots (expected START GOAL lines, csv/tsv with start and goal columns, or JSON lines)"),
        ("robot,start,goal\nA,L9,L1\nA,L1,L9\n", "robots.txt:3: robot 'A': two robots have this name (the first on line 2)"),
    ],
)
def test_bad_robots_are_refused_naming_the_line(run, trained_guitar, robots_file, text, message):
    path = robots_file(text)
    result = run(["fleet", path])
    assert_clean_error(result, 2, message.replace("robots.txt", str(path)))


def test_csv_robot_names_are_used(run, trained_guitar, robots_file):
    result = run(["fleet", robots_file("robot,start,goal\nAda,L9,L1\nBob,L1,L9\n")])
    assert result.exit_code == 0
    assert [line.split()[0] for line in result.stdout.splitlines()] == ["Ada", "Bob"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--time-limit", "0"], "--time-limit must be in (0, 3600] seconds, got 0"),
        (["--time-limit", "3601"], "--time-limit must be in (0, 3600] seconds, got 3601"),
        (["--time-limit", "nan"], "--time-limit must be in (0, 3600] seconds, got nan"),
        (["--format", "result"], "--format result writes grid cells (x, y); layout 'guitar-factory' lists its locations: use json or csv"),
        (["--agents", "2"], "--agents N takes the first N lines of a --scenario file: give it with --scenario"),
    ],
)
def test_bad_options_are_refused(run, trained_guitar, robots_file, args, message):
    result = run(["fleet", robots_file(GUITAR_THREE), *args])
    assert_clean_error(result, 2, message)


def test_robots_and_scenario_together_or_neither(run, trained_guitar, robots_file, tmp_path):
    assert_clean_error(
        run(["fleet"]), 2, "give the robots: a file of START GOAL lines (ROBOTS, '-' for stdin), or --scenario FILE.scen --agents N"
    )
    scen = tmp_path / "x.scen"
    scen.write_text("version 1\n")
    assert_clean_error(
        run(["fleet", robots_file(GUITAR_THREE), "--scenario", scen]), 2, "give the robots as a file (ROBOTS) or with --scenario, not both"
    )


def test_unreachable_goal(run, tmp_path, robots_file):
    map_path = write_map(tmp_path / "rooms.map", TWO_ROOMS)
    assert run(["train", map_path, "-q"]).exit_code == 0
    path = robots_file("r0c0 r0c6\n")
    assert_clean_error(run(["fleet", path]), 2, f"{path}:1: robot 'robot1': its goal r0c6 cannot be reached from its start r0c0")


def test_blocked_location(run, tmp_path, robots_file):
    map_path = write_map(tmp_path / "rooms.map", TWO_ROOMS)
    assert run(["train", map_path, "-q"]).exit_code == 0
    path = robots_file("r0c0 r1c1\nr0c3 r0c1\n")
    assert_clean_error(
        run(["fleet", path]), 2, f"{path}:2: robot 'robot2': the start: location 'r0c3' in layout 'rooms' is blocked (shelving)"
    )


def test_untrained_goal_gets_the_route_advice(run, tmp_path, robots_file):
    map_path = write_map(tmp_path / "small.map", SMALL_MAP)
    assert run(["train", map_path, "-q", "--goal", "r0c0"]).exit_code == 0
    result = run(["fleet", robots_file("r4c7 r0c0\nr0c0 r4c0\n")])
    assert_clean_error(
        result, 1, startswith="the model was not trained for goal 'r4c0' (trained: r0c0); to keep those and add it: qroute train"
    )
    scen = write_scen(tmp_path / "small.scen", "small.map", SMALL_MAP, [((7, 4), (0, 0)), ((0, 0), (0, 4))])
    result = run(["fleet", "--scenario", scen, "--agents", "2"])
    assert_clean_error(
        result,
        1,
        f"the model was not trained for goal 'r4c0' (trained: r0c0); train the scenario's goals: "
        f"qroute train {map_path} --scenarios {scen}",
    )


def test_scenario_lines(run, tmp_path):
    map_path = write_map(tmp_path / "small.map", SMALL_MAP)
    assert run(["train", map_path, "-q"]).exit_code == 0
    scen = write_scen(tmp_path / "small.scen", "small.map", SMALL_MAP, [((7, 4), (0, 0)), ((0, 0), (0, 4))])
    assert_clean_error(
        run(["fleet", "--scenario", scen, "--agents", "3"]), 2, f"{scen}: --agents 3 asks for more robots than the scenario's 2 lines"
    )
    assert_clean_error(run(["fleet", "--scenario", scen, "--agents", "0"]), 2, "--agents must be 1 or more, got 0")
    bad = tmp_path / "bad.scen"
    bad.write_text("version 1\n0\tsmall.map\t9\t5\t0\t0\t1\t1\t0\n")
    assert_clean_error(
        run(["fleet", "--scenario", bad]), 2, f"{bad}:2: the line says the map is 9 wide and 5 high, but 'small' is 8 wide and 5 high"
    )
    ok = run(["fleet", "--scenario", scen, "--agents", "1"])
    assert ok.exit_code == 0 and ok.stdout.startswith("robot1  r4c7 → ")


def test_no_plan_exists(run, tmp_path, robots_file):
    corridor = ["....."]
    map_path = write_map(tmp_path / "line.map", corridor)
    assert run(["train", map_path, "-q"]).exit_code == 0
    result = run(["fleet", robots_file("r0c0 r0c4\nr0c4 r0c0\n")])
    assert_clean_error(result, 1, startswith="no plan exists: the search tried every configuration it could reach")
    assert "in the best attempt 0 of 2 robots reached their goals" in result.stderr


# ----------------------------------------------------------------------------------------------
# check-fleet against hand-made broken plans (guitar: L1-L2-L3-L6, L2-L5-L8, L4-L7-L8-L9)


def csv_plan(paths: dict[str, list[str]]) -> str:
    return "robot,t,location\n" + "".join(f"{name},{t},{v}\n" for name, path in paths.items() for t, v in enumerate(path))


@pytest.mark.parametrize(
    "paths, robots, expected",
    [
        ({"a": ["L1", "L2", "L3"], "b": ["L5", "L2", "L2"]}, "L1 L3\nL5 L2\n", ["b t=1: vertex: is on L2 with robot a"]),
        ({"a": ["L1", "L2"], "b": ["L2", "L1"]}, "L1 L2\nL2 L1\n", ["a t=1: edge: swaps places with robot b along L1 <-> L2"]),
        ({"a": ["L1", "L5"]}, "L1 L5\n", ["a t=1: jump: moves L1 -> L5, which is not an allowed move"]),
        ({"a": ["L2", "L3"]}, "L1 L3\n", ["a t=0: wrong start: starts at L2, not at its start L1"]),
        ({"a": ["L1", "L2"]}, "L1 L3\n", ["a t=1: goal not reached: ends at L2, not at its goal L3"]),
        (
            {"a": ["L1", "L0", "L1"]},
            "L1 L1\n",
            ["a t=1: blocked: names 'L0', which is no floor location (blocked, outside the map or unknown)"],
        ),
    ],
)
def test_check_fleet_names_each_violation(run, trained_guitar, robots_file, paths, robots, expected):
    result = run(["check-fleet", "-", "--robots", robots_file(robots)], input=csv_plan(paths))
    assert result.exit_code == 1
    lines = result.stdout.splitlines()
    assert lines[:-1] == expected
    assert lines[-1].startswith("invalid plan: ")
    kind = expected[0].split(": ")[1]
    assert result.stderr == f"error: the plan breaks the rules: 1 violation ({kind} 1)\n"


def test_check_fleet_lists_every_violation_in_json(run, trained_guitar):
    plan = {
        "robots": [
            {"name": "a", "start": "L1", "goal": "L3", "path": ["L1", "L2", "L6"]},
            {"name": "b", "start": "L3", "goal": "L2", "path": ["L3", "L2", "L1"]},
        ]
    }
    result = run(["check-fleet", "-", "--format", "json"], input=json.dumps(plan))
    assert result.exit_code == 1
    report = json.loads(result.stdout)
    assert report["valid"] is False
    assert [(p["robot"], p["t"], p["kind"]) for p in report["problems"]] == [
        ("b", 1, "vertex"),
        ("a", 2, "jump"),
        ("a", 2, "goal not reached"),
        ("b", 2, "goal not reached"),
    ]
    assert report["violations"] == {"vertex": 1, "jump": 1, "goal not reached": 2}


def test_check_fleet_reads_a_result_file_from_another_solver(run, tmp_path):
    map_path = write_map(tmp_path / "small.map", SMALL_MAP)
    assert run(["train", map_path, "-q"]).exit_code == 0
    scen = write_scen(tmp_path / "small.scen", "small.map", SMALL_MAP, [((0, 0), (2, 0)), ((1, 0), (0, 0))])
    # robot 2 walks into the shelving at (1,1) and never reaches its goal; robot 1 jumps two cells
    text = (
        "agents=2\nmap_file=small.map\nsolver=other\nsolved=1\nsoc=2\nsoc_lb=2\nmakespan=1\nmakespan_lb=1\n"
        "sum_of_loss=2\nsum_of_loss_lb=2\ncomp_time=1\nseed=0\nstarts=(0,0),(1,0),\ngoals=(2,0),(0,0),\nsolution=\n"
        "0:(0,0),(1,0),\n1:(2,0),(1,1),\n"
    )
    result = run(["check-fleet", "-", "--scenario", scen], input=text)
    assert result.exit_code == 1
    assert result.stdout.splitlines()[:2] == [
        "robot2 t=1: blocked: names '(1,1)', which is no floor location (blocked, outside the map or unknown)",
        "robot1 t=1: jump: moves r0c0 -> r0c2, which is not an allowed move",
    ]


def test_check_fleet_bad_plan_files(run, trained_guitar, tmp_path):
    assert_clean_error(
        run(["check-fleet", "-"], input="robot,step,where\n"),
        2,
        "stdin:1: a csv plan has the header robot,t,location, got 'robot,step,where'",
    )
    assert_clean_error(
        run(["check-fleet", "-"], input="robot,t,location\na,0,L1\na,2,L2\n"),
        2,
        "stdin:3: robot 'a': expected t=1 (its steps in order from 0), got 2",
    )
    assert_clean_error(run(["check-fleet", tmp_path / "none.json"]), 2, startswith=f"{tmp_path / 'none.json'}: ")
