"""Heat maps on the terminal: every floor cell's background shaded by its value, a legend with the
value range, the goal and hazards marked, the numbers on request; colours only on a terminal
without NO_COLOR."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import LAYOUTS, ROOT
from rich.console import Console

from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.trained import location_values
from qroute.output import palette, render
from qroute.output.pictures.data import layout_hazards, policy_next_hops
from qroute.output.terminal import ARROWS, Streams

ANSI = re.compile(r"\x1b\[[0-9;]*m")
# Russell & Norvig's 4 x 3 world: the wall at row 1, column 1 (0-based from the top-left), +1 at
# r0c3, -1 at r1c3, and the book's utilities (gamma 1, living penalty 0.04).
AIMA = parse_layout_yaml("grid: |\n  ....\n  .#..\n  ....\n", "aima.yaml")
AIMA_VALUES = {
    "r0c0": 0.812,
    "r0c1": 0.868,
    "r0c2": 0.918,
    "r0c3": 1.0,
    "r1c0": 0.762,
    "r1c2": 0.660,
    "r1c3": -1.0,
    "r2c0": 0.705,
    "r2c1": 0.655,
    "r2c2": 0.611,
    "r2c3": 0.388,
}


def aima_values() -> np.ndarray:
    return np.array([AIMA_VALUES[name] for name in AIMA.names])


def printed(text, terminal: bool, no_color: bool = False) -> str:
    """What ``text`` looks like on stdout as qroute's Streams set it up."""
    out = io.StringIO()
    Streams(out, io.StringIO(), terminal, False, no_color).console().print(text, end="")
    return out.getvalue()


def truecolour(text) -> str:
    console = Console(file=io.StringIO(), force_terminal=True, color_system="truecolor", width=200)
    console.print(text, end="")
    return console.file.getvalue()


@pytest.fixture(autouse=True)
def truecolour_terminal(monkeypatch):
    """Terminals here announce true colour. (rich keeps the escape codes of a combined style for
    the colour system it was first drawn with, so one process must not mix colour systems.)"""
    monkeypatch.setenv("COLORTERM", "truecolor")
    monkeypatch.setenv("TERM", "xterm-256color")


@pytest.fixture(scope="module")
def warehouse():
    layout = load_layout(LAYOUTS / "small-warehouse.yaml")
    model = train(plan_training(layout, TrainingOptions(goals=("Packing",), rewards="living-penalty")))
    return layout, model


def test_numbers_map_in_the_books_shape():
    heat = render.value_heatmap(AIMA, aima_values(), goal=AIMA.index("r0c3"), hazards=[AIMA.index("r1c3")], numbers=True)
    assert heat.plain == (
        " 0.812 0.868 0.918     G\n"
        " 0.762###### 0.660     X\n"
        " 0.705 0.655 0.611 0.388\n"
        "value: 0.388                          0.918   G goal   X hazard\n"
    )


def test_colours_appear_on_a_terminal_and_none_with_no_color_or_a_pipe():
    heat = render.value_heatmap(AIMA, aima_values(), goal=AIMA.index("r0c3"), hazards=[AIMA.index("r1c3")], numbers=True)
    on_terminal = printed(heat, terminal=True)
    assert ANSI.search(on_terminal)
    backgrounds = set(re.findall(r"48;2;(\d+;\d+;\d+)", on_terminal))
    assert len(backgrounds) >= 3  # cells shaded in several colours
    assert ANSI.sub("", on_terminal) == heat.plain
    for terminal, no_color in ((True, True), (False, False), (False, True)):
        plain = printed(heat, terminal, no_color)
        assert "\x1b" not in plain
        assert plain == heat.plain


def test_shows_colour_only_on_a_terminal_without_no_color():
    def streams(terminal, no_color):
        return Streams(io.StringIO(), io.StringIO(), terminal, False, no_color)

    assert render.shows_colour(streams(True, False))
    assert not render.shows_colour(streams(True, True))
    assert not render.shows_colour(streams(False, False))


def test_each_cell_is_shaded_by_its_value_on_the_ramp():
    values = aima_values()
    heat = render.value_heatmap(AIMA, values, goal=AIMA.index("r0c3"), hazards=[AIMA.index("r1c3")])
    drawn = truecolour(heat)
    rows = drawn.split("\n")
    low, high = 0.388, 0.918
    for name, value in AIMA_VALUES.items():
        r, c = (int(x) for x in re.fullmatch(r"r(\d+)c(\d+)", name).groups())
        cell = _cell_background(rows[r], c)
        if name == "r0c3":
            assert cell == palette.rgb(palette.GOAL)
        elif name == "r1c3":
            assert cell == palette.rgb(palette.HAZARD)
        else:
            expected = palette.ramp_colours(np.array([(value - low) / (high - low)]))[0]
            assert np.abs(np.array(cell) - expected).max() <= 0.5, name
    assert _cell_background(rows[1], 1) == palette.rgb(palette.WALL)


def _cell_background(row: str, column: int) -> tuple[int, int, int]:
    """The background of the column-th two-character cell of a truecolour row."""
    position, cells = 0, []
    for match in re.finditer(r"\x1b\[([0-9;]*)m([^\x1b]*)", row):
        codes, text = match.groups()
        background = re.search(r"48;2;(\d+);(\d+);(\d+)", codes)
        for _ in range(len(text)):
            cells.append(tuple(int(x) for x in background.groups()) if background else None)
            position += 1
    return cells[2 * column]


def test_values_rise_toward_the_goal_on_the_terminal(warehouse):
    layout, model = warehouse
    goal = layout.index("Packing")
    values = location_values(model, goal)
    drawn = truecolour(render.value_heatmap(layout, values, goal=goal)).split("\n")
    ramp = palette.ramp_colours(np.linspace(0, 1, 1001))
    # Along the top aisle, r0c0 .. r0c10, toward Packing at r0c11: 11 hops down to 1.
    shares = []
    for c in range(11):
        colour = np.array(_cell_background(drawn[0], c))
        shares.append(int(np.argmin(np.abs(ramp - colour).sum(axis=1))))
    assert all(a < b for a, b in zip(shares, shares[1:])), shares
    assert shares[-1] == 1000
    assert values[layout.index("r0c10")] == 998.0


def test_numbers_for_a_trained_warehouse_and_the_legend_range(warehouse):
    layout, model = warehouse
    goal = layout.index("Packing")
    heat = render.value_heatmap(layout, location_values(model, goal), goal=goal, numbers=True)
    lines = heat.plain.split("\n")
    assert lines[0] == " 988 989 990 991 992 993 994 995 996 997 998   G"
    assert lines[1] == " 987############ 991############ 995######## 998"
    assert lines[6].startswith("value: 983 ") and lines[6].endswith(" 998   G goal")


def test_policy_heat_map_writes_the_arrows_on_the_shaded_cells(warehouse):
    layout, model = warehouse
    goal = layout.index("Packing")
    marks = render.policy_marks(layout, policy_next_hops(model, goal), goal, ARROWS)
    heat = render.value_heatmap(layout, location_values(model, goal), goal=goal, marks=marks)
    lines = heat.plain.split("\n")
    assert lines[0] == "→ → → → → → → → → → → G "
    assert lines[3] == "→ → → → → → → → → → → ↑ "  # the one-way aisle, eastward
    assert ANSI.search(printed(heat, terminal=True))


def test_cells_that_cannot_reach_the_goal_are_marked_and_left_out_of_the_range():
    layout = parse_layout_yaml("grid: |\n  ..#.\n", "island.yaml")
    values = np.array([0.0, 5.0, np.nan])
    heat = render.value_heatmap(layout, values, goal=layout.index("r0c0"), numbers=True)
    assert heat.plain == "    G 5.00#####    ?\nvalue: 5.00                          5.00   G goal   ? cannot reach the goal\n"


def test_hazards_of_a_layout_are_read_when_it_has_them():
    assert layout_hazards(AIMA) == {}

    class WithHazards:
        hazards = {"r1c3": -1.0}

        def index(self, name):
            return AIMA.index(name)

    assert layout_hazards(WithHazards()) == {AIMA.index("r1c3"): -1.0}


HEAT_SCRIPT = """
from qroute.output import render
from qroute.layouts.layout import parse_layout_yaml
from qroute.output.terminal import Streams
layout = parse_layout_yaml("grid: |\\n  ...\\n", "row.yaml")
streams = Streams.current()
streams.console().print(render.value_heatmap(layout, [0.0, 1.0, 2.0], goal=0, numbers=True), end="")
print("colour" if render.shows_colour(streams) else "plain")
"""


def _run_heat_script(pseudo_terminal: bool, **env) -> str:
    environment = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "FORCE_COLOR")}
    environment.update(PYTHONPATH=str(ROOT), **env)
    if not pseudo_terminal:
        return subprocess.run([sys.executable, "-c", HEAT_SCRIPT], capture_output=True, text=True, env=environment, check=True).stdout
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-c", HEAT_SCRIPT], stdout=slave, stderr=subprocess.PIPE, env=environment)
    os.close(slave)
    chunks = []
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the other end closed (Linux: EIO)
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(master)
    assert proc.wait(timeout=60) == 0, proc.stderr.read()
    return b"".join(chunks).decode("utf-8").replace("\r\n", "\n")


def test_under_a_pseudo_terminal_the_heat_map_is_coloured_and_plain_with_no_color_or_a_pipe():
    coloured = _run_heat_script(True)
    assert ANSI.search(coloured) and coloured.endswith("colour\n")
    assert ANSI.sub("", coloured).startswith("    G 1.00 2.00\n")
    no_color = _run_heat_script(True, NO_COLOR="1")
    assert "\x1b" not in no_color and no_color.startswith("    G 1.00 2.00\n") and no_color.endswith("plain\n")
    piped = _run_heat_script(False)
    assert "\x1b" not in piped and piped.startswith("    G 1.00 2.00\n") and piped.endswith("plain\n")
