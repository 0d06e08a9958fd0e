"""Output for people at a terminal: rich tables, the map with a route, the policy as arrows, and
heat maps of values (``value_heatmap``, colours from ``qroute.output.palette``).

Nothing here decides anything; it only draws what the core computed. Colour and styles are rich's
to drop when the stream is not a terminal or NO_COLOR is set.
"""

from __future__ import annotations

import math

import numpy as np
from rich.style import Style
from rich.table import Table
from rich.text import Text

from qroute.layouts.layout import Layout
from qroute.model.trained import Model
from qroute.output import palette
from qroute.output.formats import HEADINGS, heading_names  # noqa: F401 (used by callers of render)
from qroute.output.terminal import ARROWS, ASCII_ARROWS  # noqa: F401 (drawn with either)

MATRIX_LIMIT = 16  # above this many locations, a Q-table is a list of moves, not a matrix


def route_line(names: list[str], arrow: str = " → ") -> str:
    return arrow.join(names)


def _value(v: float) -> str:
    return f"{v:.6g}"


DIAGONALS = {(-1, 1): "↗", (1, 1): "↘", (1, -1): "↙", (-1, -1): "↖"}
ASCII_DIAGONALS = {(-1, 1): "/", (1, 1): "\\", (1, -1): "/", (-1, -1): "\\"}
BUMP, HAZARD = "o", "X"  # a greedy heading into a wall (the robot stays); a hazard cell


def _heading_table(layout: Layout, per_move: np.ndarray, goal: int, title: str, best: np.ndarray | None) -> Table:
    """One row per location, one column per compass heading (every cell has every heading)."""
    headings = heading_names(layout)
    table = Table(title=title)
    table.add_column("from", style="bold")
    for heading in headings:
        table.add_column(heading, justify="right")
    for s in range(layout.size):
        moves = layout.moves_from(s)
        cells: list[Text | str] = [""] * len(headings)
        for j, m in enumerate(moves):
            text = _value(per_move[m])
            cells[j] = Text(text + " *", style="bold green") if best is not None and best[s] == m and s != goal else text
        label = f"{layout.names[s]} (hazard)" if s in layout.hazards else layout.names[s]
        table.add_row(label, *cells)
    table.caption = "* the best heading from each location" if best is not None else None
    return table


def move_table(layout: Layout, per_move: np.ndarray, stay: float | None, goal: int, title: str, best: np.ndarray | None) -> Table:
    """One goal's values per move, in the seed's shape for small layouts, else one row per location;
    on compass grids one column per heading.

    ``per_move``: (M,) values; ``stay``: the destination's stay value, if the scheme has one;
    ``best``: (N,) the marked move of each location, or None to mark nothing.
    """
    names = layout.names
    if layout.headings:
        return _heading_table(layout, per_move, goal, title, best)
    if layout.size <= MATRIX_LIMIT:
        table = Table(title=title, show_lines=False)
        table.add_column("from \\ to", style="bold")
        for name in names:
            table.add_column(name, justify="right")
        for s in range(layout.size):
            cells: list[Text | str] = [""] * layout.size
            for m in layout.moves_from(s):
                text = _value(per_move[m])
                cells[layout.targets[m]] = Text(text + " *", style="bold green") if best is not None and best[s] == m else text
            if stay is not None and s == goal:
                cells[s] = Text(_value(stay) + " (stay)", style="bold yellow")
            table.add_row(names[s], *cells)
        table.caption = "* the best move from each location" if best is not None else None
        return table
    table = Table(title=title)
    table.add_column("from", style="bold")
    if best is not None:
        table.add_column("best move", style="green")
    table.add_column("moves (to: value)")
    for s in range(layout.size):
        moves = [f"{names[layout.targets[m]]}: {_value(per_move[m])}" for m in layout.moves_from(s)]
        if stay is not None and s == goal:
            moves.append(f"(stay): {_value(stay)}")
        row = [names[s]]
        if best is not None:
            row.append("(destination)" if s == goal else (names[layout.targets[best[s]]] if best[s] >= 0 else "-"))
        table.add_row(*row, ", ".join(moves))
    return table


def qtable(model: Model, goal: int) -> Table:
    column = model.column(goal)
    stay = None if model.rewards.terminal else float(model.q_stay[column])
    best = model.best_moves_for(column).copy()
    title = f"Q-values for goal {model.layout.names[goal]} ({model.rewards.scheme} rewards, gamma {model.rewards.gamma:g})"
    return move_table(model.layout, model.q_column(column), stay, goal, title, best)


def rewards_table(layout: Layout, per_move: np.ndarray, stay: float | None, goal: int, scheme: str) -> Table:
    title = f"Rewards for goal {layout.names[goal]} ({scheme})"
    return move_table(layout, per_move, stay, goal, title, None)


def grid_picture(layout: Layout, marks: dict[int, str], path: set[int] | None = None) -> Text:
    """The grid drawn with ``marks`` (location -> character) over floor (.), hazard (X) and blocked
    (#) cells."""
    assert layout.grid is not None
    hazards = getattr(layout, "hazards", None) or {}
    text = Text()
    for r, row in enumerate(layout.grid.rows):
        for c, char in enumerate(row):
            loc = int(layout.grid.cell_location[r, c])
            if loc >= 0 and loc in marks:
                style = "bold red" if marks[loc] in ("S", "G") else ("bold cyan" if path and loc in path else "bold")
                text.append(marks[loc], style=style)
            elif loc < 0:
                text.append("#", style="dim")
            elif loc in hazards:
                text.append("X", style="bold magenta")
            else:
                text.append("." if char not in "<>^v" else char, style="dim")
        text.append("\n")
    return text


def route_marks(layout: Layout, stops: tuple[int, ...], arrows: dict = ARROWS) -> dict[int, str]:
    """Characters for a route drawn on a grid: S at the start, G at the goal, arrows between."""
    assert layout.grid is not None
    cells = layout.grid.location_cell
    arrows = _with_diagonals(arrows)
    marks: dict[int, str] = {}
    for a, b in zip(stops, stops[1:]):
        step = tuple(int(x) for x in (cells[b] - cells[a]))
        marks[a] = arrows.get(step, "*")
    marks[stops[0]] = "S"
    marks[stops[-1]] = "G"
    return marks


def policy_marks(layout: Layout, next_hops: np.ndarray, goal: int, arrows: dict = ARROWS) -> dict[int, str]:
    """An arrow on every floor cell for the greedy move toward ``goal``; G at the goal, X on a
    hazard, o where the greedy heading bumps into a wall, ? if none."""
    assert layout.grid is not None
    cells = layout.grid.location_cell
    arrows = _with_diagonals(arrows)
    marks = {}
    for s in range(layout.size):
        n = int(next_hops[s])
        if s == goal:
            marks[s] = "G"
        elif s in layout.hazards:
            marks[s] = HAZARD
        elif n == s:
            marks[s] = BUMP
        elif n < 0:
            marks[s] = "?"
        else:
            marks[s] = arrows.get(tuple(int(x) for x in (cells[n] - cells[s])), "?")
    return marks


def _with_diagonals(arrows: dict) -> dict:
    """``arrows`` (the terminal's four) with the four diagonal steps of 8-connected grids added."""
    unicode = arrows.get((-1, 0)) == "↑"
    return {**(DIAGONALS if unicode else ASCII_DIAGONALS), **arrows}


# ----------------------------------------------------------------------------------------------
# Heat maps on the terminal


def values_table(layout: Layout, values: np.ndarray, goal: int) -> Table:
    """V(s) of every location of a graph layout for ``goal``, one row each."""
    table = Table(title=f"values for goal {layout.names[goal]}")
    table.add_column("location")
    table.add_column("value", justify="right")
    for s, v in enumerate(np.asarray(values, dtype=np.float64).tolist()):
        table.add_row(layout.names[s], "" if not math.isfinite(v) else _value(v))
    return table


def shows_colour(streams) -> bool:
    """Whether stdout shows colours (a terminal, NO_COLOR unset): heat maps need them, and the
    plain forms (the map of numbers, the arrows) are printed instead where it does not."""
    return bool(streams.out_is_terminal and not streams.no_color)


def value_heatmap(
    layout: Layout,
    values: np.ndarray,
    goal: int | None = None,
    hazards=(),
    marks: dict[int, str] | None = None,
    numbers: bool = False,
    digits: int = 3,
    label: str = "value",
) -> Text:
    """A grid with every floor cell's background shaded by its value (viridis: dark purple low,
    yellow high), and a legend line with the value range and the marks.

    ``values``: (N,) floats, NaN where a cell has none (it cannot reach the goal: drawn ``?`` on
    grey). The goal (``G`` on red) and ``hazards`` (location ids, ``X`` on brown) do not stretch
    the range. ``marks`` (location -> character, e.g. ``policy_marks``) are written in their cells;
    ``numbers`` writes each value instead, with ``digits`` significant digits on the largest.
    Walls are ``#``. Without colour (NO_COLOR, a pipe) only the characters remain."""
    assert layout.grid is not None
    values = np.asarray(values, dtype=np.float64)
    hazard_ids = {int(h) for h in hazards}
    ranged = np.isfinite(values)
    ranged[list(hazard_ids)] = False
    if goal is not None:
        ranged[goal] = False
    low, high = (float(values[ranged].min()), float(values[ranged].max())) if ranged.any() else (0.0, 1.0)
    spread = high - low if high > low else 1.0
    shares = np.where(ranged, (np.nan_to_num(values) - low) / spread, 0.0)
    backgrounds = palette.ramp_colours(shares)
    decimals = _decimals(values[ranged], digits)
    width = 2
    if numbers:
        width = 1 + max([len(_fixed(v, decimals)) for v in values[ranged]] + [1])
    text = Text()
    cells = layout.grid.cell_location
    for r in range(cells.shape[0]):
        for c in range(cells.shape[1]):
            loc = int(cells[r, c])
            text.append(*_heat_cell(loc, values, ranged, backgrounds, goal, hazard_ids, marks, numbers, decimals, width))
        text.append("\n")
    text.append_text(_heat_legend(low, high, decimals, label, goal is not None, bool(hazard_ids), bool((~np.isfinite(values)).any())))
    text.append("\n")
    return text


def _heat_cell(loc, values, ranged, backgrounds, goal, hazard_ids, marks, numbers, decimals, width) -> tuple[str, Style]:
    if loc < 0:
        return "#" * width, _style(palette.hex_colour(80, 80, 80), palette.WALL)
    if loc == goal:
        return "G".rjust(width) if numbers else "G ", _style("#ffffff", palette.GOAL, bold=True)
    if loc in hazard_ids:
        return "X".rjust(width) if numbers else "X ", _style("#ffffff", palette.HAZARD, bold=True)
    if not ranged[loc]:
        return "?".rjust(width) if numbers else "? ", _style("#000000", palette.NO_VALUE)
    red, green, blue = backgrounds[loc]
    style = _style(palette.readable_text_colour(red, green, blue), palette.hex_colour(red, green, blue))
    if numbers:
        return _fixed(values[loc], decimals).rjust(width), style
    mark = marks.get(loc, " ") if marks else " "
    return mark + " ", style


def _heat_legend(low: float, high: float, decimals: int, label: str, goal: bool, hazards: bool, unreachable: bool) -> Text:
    legend = Text(f"{label}: {_fixed(low, decimals)} ")
    for red, green, blue in palette.ramp_colours(np.linspace(0.0, 1.0, 12)):
        legend.append("  ", style=_style(None, palette.hex_colour(red, green, blue)))
    legend.append(f" {_fixed(high, decimals)}")
    for shown_, char, colour, meaning in (
        (goal, "G", palette.GOAL, "goal"),
        (hazards, "X", palette.HAZARD, "hazard"),
        (unreachable, "?", palette.NO_VALUE, "cannot reach the goal"),
    ):
        if shown_:
            legend.append("   ")
            legend.append(char, style=_style("#000000" if char == "?" else "#ffffff", colour, bold=True))
            legend.append(f" {meaning}")
    return legend


def _style(colour: str | None, background: str, bold: bool = False) -> Style:
    return Style(color=colour, bgcolor=background, bold=bold or None)


def _decimals(values: np.ndarray, digits: int) -> int:
    """Decimals that give the largest magnitude ``digits`` significant digits (0 to 6)."""
    biggest = float(np.abs(values).max(initial=0.0))
    if biggest == 0.0:
        return 0
    return int(min(6, max(0, digits - 1 - math.floor(math.log10(biggest)))))


def _fixed(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    return f"{0.0:.{decimals}f}" if text.lstrip("-").strip("0.") == "" else text


def history_table(columns: tuple[str, ...], rows: list[tuple]) -> Table:
    """``qroute show-training`` on a terminal: one row per chunk of episodes."""
    table = Table(title="training history (per chunk of episodes)")
    for c in columns:
        table.add_column(c, justify="right")
    for row in rows:
        table.add_row(*("" if v is None else f"{v:.6g}" if isinstance(v, float) else str(v) for v in row))
    return table


def monte_carlo_table(values: list, first_visit: bool, gamma: float) -> Table:
    """``qroute values`` on a terminal: each location's value and visits (``montecarlo.LocationValue``)."""
    table = Table(title=f"Monte Carlo values ({'first' if first_visit else 'every'}-visit, gamma {gamma:g})")
    table.add_column("location", style="bold")
    table.add_column("value", justify="right")
    table.add_column("visits", justify="right")
    for v in values:
        table.add_row(v.location, f"{v.value:.6g}", str(v.visits))
    return table
