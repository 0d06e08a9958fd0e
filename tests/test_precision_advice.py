"""Every refusal of the precision and reward checks gives advice that works when followed.

For each refusal that ``qroute train`` can give for a layout's values (``qroute.mdp.precision``:
the octile gap, a move too cheap, routes too long, values beyond range, a gamma that cannot tell
routes apart, the scheme rules; ``learning.plan``: goal rewards not above a move's, option values
float32 cannot use), a small layout triggers it; the options the message names are read out of it
and each is followed on its own, literally, and the training then succeeds."""

from __future__ import annotations

import re

import pytest
from helpers import GUITAR, LAYOUTS

LARGE = LAYOUTS / "large-warehouse.yaml"
AIMA = LAYOUTS / "aima-4x3.yaml"
FROZEN = LAYOUTS / "frozen-lake-4x4.yaml"


def corridor_map(tmp_path, width: int = 340, rows: int = 2):
    """An open MovingAI map whose 8-connected routes are long enough for close octile lengths."""
    path = tmp_path / "corridor.map"
    path.write_text(f"type octile\nheight {rows}\nwidth {width}\nmap\n" + "\n".join(["." * width] * rows) + "\n")
    return path


def advice_of(message: str) -> list[list[str]]:
    """Each alternative the message advises, as the options it gives (option, value, ...)."""
    fixes: list[list[str]] = []
    option = message.split()[0]  # "--alpha must be at least ...", "--gamma 0.99999999 is 1 in float32 ..."
    for part in re.split(r"; use |; or train with |; give |, or train with ", message)[1:]:
        for alternative in re.split(r",? or (?=--|gamma|a living)|, (?=--)", part):
            number = re.match(r"([0-9][0-9.e+-]*)(?:,|$)", alternative)
            if option.startswith("--") and number:  # "...; use 1, or at most 0.99999994"
                fixes.append([option, number.group(1)])
            elif alternative.startswith("gamma below 1"):  # "use gamma below 1 (--gamma)": the default of destination-bonus
                fixes.append(["--gamma", "0.9"])
            elif alternative.startswith("a living penalty"):
                fixes.append(["--living-penalty", "1"])
            else:
                found = re.findall(r"(--[a-z][a-z0-9-]*)(?: (?!or\b)([^\s,;()]+))?", alternative)
                if found:
                    fixes.append([x for pair in found for x in pair if x])
    for bound in re.findall(r"must be (?:0 or )?at least ([0-9.e+-]+)|or at most ([0-9.e+-]+)", message):
        fixes.append([option, bound[0] or bound[1]])
    return fixes


def followed(args: list[str], fix: list[str]) -> list[str]:
    """``args`` with the options of ``fix`` given as it says (replacing the same options)."""
    given = dict(zip(fix[::2], fix[1::2])) if len(fix) % 2 == 0 else {fix[0]: None}
    out, skip = [], False
    for i, arg in enumerate(args):
        if skip:
            skip = False
            continue
        if arg in given:
            skip = i + 1 < len(args) and not args[i + 1].startswith("--")
            continue
        out.append(arg)
    return out + fix


def refused(run, args) -> str:
    result = run(["train", *map(str, args)])
    assert result.exit_code == 2, result.stderr
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1, result.stderr
    return result.stderr.removeprefix("error: ").rstrip("\n")


def follow_every_fix(run, args, message: str, expected: list[list[str]]) -> None:
    fixes = advice_of(message)
    assert fixes == expected, message
    for fix in fixes:
        result = run(["train", *followed([str(a) for a in args], fix)])
        assert result.exit_code == 0, f"{fix}: {result.stderr}"


# ----------------------------------------------------------------------------------------------
# qroute.mdp.precision


def test_octile_gap_on_a_map_forced_to_float32(run, tmp_path):
    path = corridor_map(tmp_path)
    args = [path, "--moves", "8", "--goal", "r0c0", "--precision", "float32"]
    message = refused(run, args)
    assert "two routes on this 8-connected grid may differ in length by only 0.00296" in message
    follow_every_fix(
        run, args, message, [["--goal-reward", "500"], ["--living-penalty", "2"], ["--moves", "4"], ["--precision", "float64"]]
    )


def test_octile_gap_on_a_map_trains_in_float64_by_default(run, tmp_path):
    result = run(["train", corridor_map(tmp_path), "--moves", "8", "--goal", "r0c0"])
    assert result.exit_code == 0, result.stderr
    assert "; Q-values in float64, twice the memory of float32" in result.stderr
    assert "shortest routes: 679 of 679 trained pairs (100.0%)" in result.stderr


def test_octile_gap_of_a_yaml_grid(run, write_layout):
    path = write_layout("grid: |\n  " + "." * 60 + "\n  " + "." * 60 + "\nmoves: 8\nrewards: {goal: 100000}\n")
    args = [path, "--precision", "float32", "--goal", "r0c0"]
    message = refused(run, args)
    follow_every_fix(
        run, args, message, [["--goal-reward", "2000"], ["--living-penalty", "50"], ["--moves", "4"], ["--precision", "float64"]]
    )


def test_a_move_too_cheap_in_float32(run, write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\nrewards: {living_penalty: 1.0e-45}\n")
    args = [path, "--rewards", "living-penalty", "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--living-penalty", "0.005"]])
    auto = [path, "--rewards", "living-penalty"]
    follow_every_fix(run, auto, refused(run, auto), [["--goal-reward", "0"], ["--living-penalty", "1e-11"]])


def test_a_move_too_short_for_either_precision(run, write_layout):
    path = write_layout("locations: [A, B]\nadjacency: {A: {B: 1.0e-45}}\n")
    follow_every_fix(run, [path], refused(run, [path]), [["--goal-reward", "0"]])


def test_a_goal_reward_too_large_for_float32(run, write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\nrewards: {goal: 1000000}\n")
    args = [path, "--rewards", "living-penalty", "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--goal-reward", "100000"], ["--living-penalty", "5"], ["--precision", "float64"]])


def test_costs_beyond_float32s_range(run, write_layout):
    path = write_layout("locations: [A, B]\nadjacency: {A: {B: 1.0e+39}}\n")
    args = [path, "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--precision", "float64"]])


def test_destination_bonus_values_beyond_float32s_range(run, write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: [B], B: [C]}\nrewards: {goal: 1.0e+38}\n")
    args = [path, "--rewards", "destination-bonus", "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--goal-reward", "5000000000000"], ["--precision", "float64"]])


def test_weighted_routes_too_long_for_float32(run, write_layout):
    path = write_layout("locations: [A, B, C]\nadjacency: {A: {B: 1}, B: {C: 200000}}\n")
    args = [path, "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--precision", "float64"]])


def test_gamma_too_low_for_destination_bonus(run):
    args = [LARGE, "--gamma", "0.3333333", "--rewards", "destination-bonus", "--goal", "Dock1"]
    follow_every_fix(run, args, refused(run, args), [["--gamma", "0.9"], ["--rewards", "living-penalty", "--gamma", "1"]])


def test_gamma_too_low_for_living_penalty(run):
    args = [LARGE, "--gamma", "0.3", "--rewards", "living-penalty", "--goal", "Dock1"]
    follow_every_fix(run, args, refused(run, args), [["--gamma", "1"]])


def test_gamma_too_close_to_1_for_float32(run):
    args = [GUITAR, "--gamma", "0.99999994", "--rewards", "destination-bonus", "--precision", "float32"]
    follow_every_fix(run, args, refused(run, args), [["--rewards", "living-penalty", "--gamma", "1"], ["--precision", "float64"]])


def test_the_scheme_rules(run, write_layout):
    hazards = [AIMA, "--rewards", "destination-bonus", "--episodes", "50"]
    follow_every_fix(run, hazards, refused(run, hazards), [["--rewards", "living-penalty"]])
    octile = write_layout("grid: |\n  ....\n  ....\nmoves: 8\n")
    weighted = [octile, "--rewards", "destination-bonus"]
    follow_every_fix(run, weighted, refused(run, weighted), [["--rewards", "living-penalty"]])
    infinite = [GUITAR, "--gamma", "1", "--rewards", "destination-bonus"]
    follow_every_fix(run, infinite, refused(run, infinite), [["--gamma", "0.9"], ["--rewards", "living-penalty"]])
    frozen = [FROZEN, "--episodes", "200"]
    follow_every_fix(run, frozen, refused(run, frozen), [["--gamma", "0.9"], ["--living-penalty", "1"]])


# ----------------------------------------------------------------------------------------------
# qroute.learning.plan


def test_a_goal_reward_not_above_a_moves(run, tmp_path, write_layout):
    path = tmp_path / "open.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n....\n....\n")
    args = [path, "--rewards", "destination-bonus", "--goal-reward", "1"]
    message = refused(run, args)
    assert message == (
        f"{path}: the goal reward 1 (rewards.goal) of 'r0c0' is not above a move's reward 1: routes to 'r0c0' cannot be "
        "learned; give rewards.goal a larger number (--goal-reward 999), or train with --rewards living-penalty"
    )
    follow_every_fix(run, args, message, [["--goal-reward", "999"], ["--rewards", "living-penalty"]])
    ranked = "locations: [Pack, B, C]\nadjacency: {Pack: [B], B: [C]}\npriorities: {Pack: 1}\n"
    layout = write_layout(ranked)
    message = refused(run, [layout])
    assert message.endswith("give it a larger number (the tutorial uses 999), or train with --rewards living-penalty")
    follow_every_fix(run, [layout], message, [["--rewards", "living-penalty"]])
    assert run(["train", write_layout(ranked.replace("Pack: 1}", "Pack: 999}"), name="ranked.yaml")]).exit_code == 0


@pytest.mark.parametrize(
    "option, value, extra",
    [
        ("--alpha", "1e-8", ["--episodes", "2"]),
        ("--gamma", "1e-320", []),
        ("--gamma", "0.99999999", []),
        ("--epsilon", "1e-300", ["--episodes", "2"]),
        ("--decay", "1e-320", ["--episodes", "2"]),
        ("--slip", "5e-324", ["--episodes", "2"]),
        ("--temperature", "1e-320", ["--explore", "softmax", "--episodes", "2"]),
    ],
)
def test_option_values_float32_cannot_use(run, write_layout, option, value, extra):
    # the smallest gamma float32 can use: its routes must be short to be told apart (the gamma rule)
    layout = write_layout("locations: [A, B]\nadjacency: {A: [B]}\n") if option == "--gamma" else GUITAR
    args = [layout, option, value, *extra]
    message = refused(run, args)
    fixes = advice_of(message)
    assert fixes and all(fix[0] == option for fix in fixes), message
    for fix in fixes:
        result = run(["train", *followed([str(a) for a in args], fix)])
        assert result.exit_code == 0, f"{fix}: {result.stderr}"


# ----------------------------------------------------------------------------------------------
# A map without a legal diagonal move (maze512-1-9's kind: one-cell corridors)


def test_a_map_without_diagonals_trains_8_connected_and_checks_4_connected(run, tmp_path):
    import sys

    sys.path.insert(0, str(LAYOUTS.parent / "benchmarks"))
    from mazes import maze_rows

    rows = [row.replace("#", "@") for row in maze_rows(12, seed=3)]
    path = tmp_path / "maze.map"
    path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    scen = tmp_path / "maze.map.scen"
    # r0c0 to the far corner: corridors one cell wide, so the octile length is the 4-connected one
    eight = run(["train", path, "--moves", "8", "--goal", "r22c22", "--model", tmp_path / "eight.npz"])
    assert eight.exit_code == 0 and "float64" not in eight.stderr, eight.stderr
    length = run(["route", "r0c0", "r22c22", "--format", "json", "--model", tmp_path / "eight.npz"]).stdout
    hops = len(__import__("json").loads(length)["route"]) - 1
    scen.write_text(f"version 1\n0\tmaze.map\t{len(rows[0])}\t{len(rows)}\t0\t0\t22\t22\t{hops}.00000000\n")
    four = run(["train", path, "--scenarios", scen, "--model", tmp_path / "four.npz"])
    assert four.exit_code == 0, four.stderr
    checked = run(["check", "--scenarios", scen, "--model", tmp_path / "four.npz"])
    assert checked.exit_code == 0 and checked.stdout.startswith("matched 1 of 1 scenario lines")
    assert "--moves 8" not in checked.stderr + four.stderr  # no advice to train what gives the same routes
