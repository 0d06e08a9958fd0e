"""Output for people at a terminal: rich tables, the map with a route, the policy as arrows.

Nothing here decides anything; it only draws what the core computed. Colour and styles are rich's
to drop when the stream is not a terminal or NO_COLOR is set.
"""

from __future__ import annotations

import numpy as np
from rich.table import Table
from rich.text import Text

from qroute.layout import Layout
from qroute.model import Model
from qroute.terminal import ARROWS, ASCII_ARROWS  # noqa: F401 (drawn with either)

MATRIX_LIMIT = 16  # above this many locations, a Q-table is a list of moves, not a matrix


def route_line(names: list[str], arrow: str = " → ") -> str:
    return arrow.join(names)


def _value(v: float) -> str:
    return f"{v:.6g}"


def move_table(layout: Layout, per_move: np.ndarray, stay: float | None, goal: int, title: str, best: np.ndarray | None) -> Table:
    """One goal's values per move, in the seed's shape for small layouts, else one row per location.

    ``per_move``: (M,) values; ``stay``: the destination's stay value, if the scheme has one;
    ``best``: (N,) the marked move of each location, or None to mark nothing.
    """
    names = layout.names
    if layout.size <= MATRIX_LIMIT:
        table = Table(title=title, show_lines=False)
        table.add_column("from \\ to", style="bold")
        for name in names:
            table.add_column(name, justify="right")
        for s in range(layout.size):
            cells = [""] * layout.size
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
    best = model.best_moves[:, column].copy()
    title = f"Q-values for goal {model.layout.names[goal]} ({model.rewards.scheme} rewards, gamma {model.rewards.gamma:g})"
    return move_table(model.layout, model.q[:, column], stay, goal, title, best)


def rewards_table(layout: Layout, per_move: np.ndarray, stay: float | None, goal: int, scheme: str) -> Table:
    title = f"Rewards for goal {layout.names[goal]} ({scheme})"
    return move_table(layout, per_move, stay, goal, title, None)


def grid_picture(layout: Layout, marks: dict[int, str], path: set[int] | None = None) -> Text:
    """The grid drawn with ``marks`` (location -> character) over floor (.) and blocked (#) cells."""
    assert layout.grid is not None
    text = Text()
    for r, row in enumerate(layout.grid.rows):
        for c, char in enumerate(row):
            loc = int(layout.grid.cell_location[r, c])
            if loc >= 0 and loc in marks:
                style = "bold red" if marks[loc] in ("S", "G") else ("bold cyan" if path and loc in path else "bold")
                text.append(marks[loc], style=style)
            elif loc < 0:
                text.append("#", style="dim")
            else:
                text.append("." if char not in "<>^v" else char, style="dim")
        text.append("\n")
    return text


def route_marks(layout: Layout, stops: tuple[int, ...], arrows: dict = ARROWS) -> dict[int, str]:
    """Characters for a route drawn on a grid: S at the start, G at the goal, arrows between."""
    assert layout.grid is not None
    cells = layout.grid.location_cell
    marks: dict[int, str] = {}
    for a, b in zip(stops, stops[1:]):
        step = tuple(int(x) for x in (cells[b] - cells[a]))
        marks[a] = arrows.get(step, "*")
    marks[stops[0]] = "S"
    marks[stops[-1]] = "G"
    return marks


def policy_marks(layout: Layout, next_hops: np.ndarray, goal: int, arrows: dict = ARROWS) -> dict[int, str]:
    """An arrow on every floor cell for the greedy move toward ``goal``; G at the goal, ? if none."""
    assert layout.grid is not None
    cells = layout.grid.location_cell
    marks = {}
    for s in range(layout.size):
        n = int(next_hops[s])
        if s == goal:
            marks[s] = "G"
        elif n < 0:
            marks[s] = "?"
        else:
            marks[s] = arrows.get(tuple(int(x) for x in (cells[n] - cells[s])), "?")
    return marks
