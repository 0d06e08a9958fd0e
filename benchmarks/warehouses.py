"""Generated grid warehouses of a chosen size: blocks of shelving between one-cell aisles.

Shelf blocks are ``shelf_rows`` deep and ``shelf_cols`` long, separated by aisles one cell wide,
inside a floor border. ``warehouse_rows(cells)`` picks the outer size so that the floor has about
``cells`` cells.
"""

from __future__ import annotations


def warehouse_grid(height: int, width: int, shelf_rows: int = 2, shelf_cols: int = 6) -> list[str]:
    grid = [["."] * width for _ in range(height)]
    r = 1
    while r + shelf_rows < height - 1:
        c = 1
        while c + shelf_cols < width - 1:
            for rr in range(r, r + shelf_rows):
                for cc in range(c, c + shelf_cols):
                    grid[rr][cc] = "#"
            c += shelf_cols + 1
        r += shelf_rows + 1
    return ["".join(row) for row in grid]


def floor_cells(rows: list[str]) -> int:
    return sum(row.count(".") for row in rows)


def warehouse_rows(cells: int) -> list[str]:
    """A warehouse about twice as wide as deep whose floor has close to ``cells`` cells."""
    best = None
    for height in range(4, 400):
        width = 2 * height
        rows = warehouse_grid(height, width)
        n = floor_cells(rows)
        if best is None or abs(n - cells) < abs(floor_cells(best) - cells):
            best = rows
        if n > cells * 1.2:
            break
    return best


def write_layout(path, cells: int, name: str | None = None) -> int:
    rows = warehouse_rows(cells)
    with open(path, "w") as f:
        f.write(f"name: {name or f'warehouse-{cells}'}\ngrid: |\n")
        for row in rows:
            f.write(f"  {row}\n")
    return floor_cells(rows)
