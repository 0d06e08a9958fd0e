"""Generated depth-first-search mazes: one-cell corridors, one route between any two cells.

``maze_rows(cells_per_side, seed)`` carves a perfect maze (a spanning tree of the cell lattice,
by randomised depth-first search with an explicit stack) on ``cells_per_side`` x
``cells_per_side`` cells at even rows and columns, the walls between them knocked out along the
tree; the drawing is ``2 * cells_per_side`` characters square (the last row and column are wall).
256 cells per side give a 512 x 512 grid with 65,536 + 65,535 = 131,071 floor cells.
``far_apart(rows, k)`` picks k floor cells far apart (farthest-point sampling by BFS distance).
"""

from __future__ import annotations

from collections import deque

import numpy as np


def maze_rows(cells_per_side: int, seed: int = 0) -> list[str]:
    k = cells_per_side
    size = 2 * k
    grid = np.full((size, size), "#", dtype="<U1")
    rng = np.random.default_rng(seed)
    visited = np.zeros((k, k), dtype=bool)
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))
    stack = [(0, 0)]
    visited[0, 0] = True
    grid[0, 0] = "."
    while stack:
        r, c = stack[-1]
        options = [(dr, dc) for dr, dc in steps if 0 <= r + dr < k and 0 <= c + dc < k and not visited[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        dr, dc = options[int(rng.integers(len(options)))]
        nr, nc = r + dr, c + dc
        visited[nr, nc] = True
        grid[2 * r + dr, 2 * c + dc] = "."
        grid[2 * nr, 2 * nc] = "."
        stack.append((nr, nc))
    return ["".join(row) for row in grid]


def _bfs(rows: list[str], start: tuple[int, int]) -> dict[tuple[int, int], int]:
    height, width = len(rows), len(rows[0])
    dist = {start: 0}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            cell = (r + dr, c + dc)
            if 0 <= cell[0] < height and 0 <= cell[1] < width and rows[cell[0]][cell[1]] == "." and cell not in dist:
                dist[cell] = dist[(r, c)] + 1
                queue.append(cell)
    return dist


def far_apart(rows: list[str], count: int) -> list[tuple[int, int]]:
    """``count`` floor cells, each as far (in moves) from the ones before as possible."""
    first = max(_bfs(rows, (0, 0)).items(), key=lambda kv: kv[1])[0]
    chosen = [first]
    nearest = _bfs(rows, first)
    while len(chosen) < count:
        cell = max(nearest, key=lambda c: (nearest[c], c))
        chosen.append(cell)
        for other, d in _bfs(rows, cell).items():
            nearest[other] = min(nearest[other], d)
    return chosen


def write_maze(path, cells_per_side: int, goals: int = 5, seed: int = 0) -> tuple[int, list[str]]:
    """Write a maze layout; return its floor cell count and the names of ``goals`` cells far apart."""
    rows = maze_rows(cells_per_side, seed)
    with open(path, "w") as f:
        f.write(f"name: maze-{2 * cells_per_side}\ngrid: |\n")
        for row in rows:
            f.write(f"  {row}\n")
    names = [f"r{r}c{c}" for r, c in far_apart(rows, goals)]
    return sum(row.count(".") for row in rows), names
