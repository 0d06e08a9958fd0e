"""Grid layouts: text rows of floor and blocked cells turned into locations and moves, with numpy.

Every floor cell is a location, numbered row by row from the top-left; blocked cells are not
locations. A robot moves to a neighbouring floor cell; an arrow cell (``> < ^ v``) may be left only
in its arrow's direction. With 8 moves (``moves: 8``, octile grids as in MovingAI's benchmarks) a
robot may also step diagonally, but only when both orthogonal cells beside the diagonal are floor
(no corner cutting); a diagonal move is sqrt(2) long. Moves come in CSR order: sorted by the
location they leave, and within a location in the order of ``FOUR_STEPS`` (north, east, south,
west) or, with 8 moves, ``EIGHT_STEPS`` (N NE E SE S SW W NW). With compass actions every floor
cell has every heading, and a heading that is no move leads back to its own cell (``build_grid``). Models store their Q-values in
this order, so it must not change. Nothing here loops over cells in Python: a grid of a million
cells builds in a fraction of a second, because a model load rebuilds its layout every time.

A cell is named ``r<row>c<column>`` unless a station names it; ``GridNames`` gives those names
without building a million strings up front.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from qroute.errors import LayoutError, shown

FLOOR = "."
BLOCKED = "#@"
ONE_WAY = {"^": 0, ">": 1, "v": 2, "<": 3}  # the index of the only step allowed out of the cell
FOUR_STEPS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # north, east, south, west
EIGHT_STEPS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))  # N NE E SE S SW W NW
MOVE_COUNTS = (4, 8)
MAX_CELLS = 1 << 24  # 16,777,216 cells (4096 x 4096), blocked ones included

CELL_NAME = re.compile(r"r(0|[1-9][0-9]{0,17})c(0|[1-9][0-9]{0,17})")
CELL_FORM = re.compile(r"r[0-9]+c[0-9]+")  # what a station may not be called

Where = Callable[[tuple], str]

_CHARACTERS = "use . for floor, # or @ for blocked, > < ^ v for one-way floor"
_VALID = np.zeros(256, dtype=bool)
_VALID[[ord(ch) for ch in FLOOR + BLOCKED + "".join(ONE_WAY)]] = True
_IS_FLOOR = np.ones(256, dtype=bool)
_IS_FLOOR[[ord(ch) for ch in BLOCKED]] = False
_ARROW = np.full(256, -1, dtype=np.int8)
for _char, _step in ONE_WAY.items():
    _ARROW[ord(_char)] = _step


def cell_name(row: int, col: int) -> str:
    return f"r{row}c{col}"


@dataclass(frozen=True)
class Grid:
    """The drawing of a grid layout: its rows, and which location each floor cell is."""

    rows: tuple[str, ...]
    cell_location: np.ndarray  # (height, width) int32, -1 where blocked
    location_cell: np.ndarray  # (N, 2) int32: row, column of each location

    @property
    def shape(self) -> tuple[int, int]:
        return self.cell_location.shape

    def describe(self, row: int, col: int) -> str | None:
        """Why cell (row, col) is not a location ("is blocked (shelving)", "is outside the 6 x 12
        grid"), or None when it is a floor cell."""
        height, width = self.shape
        if not (0 <= row < height and 0 <= col < width):
            return f"is outside the {height} x {width} grid"
        if self.cell_location[row, col] < 0:
            return "is blocked (shelving)"
        return None


@dataclass(frozen=True)
class GridMoves:
    grid: Grid
    indptr: np.ndarray  # (N + 1,) int64
    targets: np.ndarray  # (M,) int32
    distances: np.ndarray  # (M,) float64: 1, or sqrt(2) for a diagonal move


def grid_size(rows: list[str], where: Where) -> tuple[int, int]:
    """(height, width) of text rows, every row as wide as the first, or a LayoutError."""
    if not rows:
        raise LayoutError(f"{where(('grid',))}: 'grid' is empty")
    width = len(rows[0])
    for r, row in enumerate(rows):
        if len(row) != width:
            raise LayoutError(f"{where(('grid', r))}: grid row {r} has {len(row)} cells, row 0 has {width}: every row must be as wide")
    height = len(rows)
    if height * width > MAX_CELLS:
        raise LayoutError(
            f"{where(('grid',))}: the grid has {height:,} x {width:,} = {height * width:,} cells, more than the {MAX_CELLS:,} qroute reads"
        )
    return height, width


def grid_codes(rows: list[str], where: Where) -> np.ndarray:
    """The rows as a (height, width) uint8 array of characters, each one a known grid character."""
    height, width = grid_size(rows, where)
    text = "".join(rows)
    if not text.isascii():
        first = next(i for i, ch in enumerate(text) if not ch.isascii())
        _unknown_character(text[first], *divmod(first, width), where)
    codes = np.frombuffer(text.encode("ascii"), dtype=np.uint8).reshape(height, width)
    valid = _VALID[codes]
    if not valid.all():
        r, c = np.unravel_index(int(np.argmin(valid)), valid.shape)
        _unknown_character(rows[r][c], int(r), int(c), where)
    return codes


def _unknown_character(char: str, r: int, c: int, where: Where):
    raise LayoutError(f"{where(('grid', r))}: unknown grid character {shown(char)} at row {r}, column {c} ({_CHARACTERS})")


def steps_of(moves: int) -> tuple[tuple[int, int], ...]:
    return EIGHT_STEPS if moves == 8 else FOUR_STEPS


def count_grid(rows: list[str], where: Where, moves: int = 4) -> tuple[int, int]:
    """(floor cells, moves) of a grid, without building it: for memory checks before a build."""
    codes = grid_codes(rows, where)
    floor = _IS_FLOOR[codes]
    return int(floor.sum()), int(_allowed_steps(codes, floor, moves).sum())


def _allowed_steps(codes: np.ndarray, floor: np.ndarray, moves: int = 4) -> np.ndarray:
    """(height, width, moves) bool: the step in ``steps_of(moves)`` order is a move out of the cell."""
    height, width = floor.shape
    padded = np.zeros((height + 2, width + 2), dtype=bool)
    padded[1:-1, 1:-1] = floor
    arrow = _ARROW[codes]
    steps = steps_of(moves)

    def into_floor(dr: int, dc: int) -> np.ndarray:
        return padded[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width]

    allowed = np.empty((height, width, len(steps)), dtype=bool)
    for step, (dr, dc) in enumerate(steps):
        if dr and dc:  # diagonal: never out of an arrow cell, never past a blocked corner
            allowed[:, :, step] = floor & into_floor(dr, dc) & into_floor(dr, 0) & into_floor(0, dc) & (arrow < 0)
        else:
            allowed[:, :, step] = floor & into_floor(dr, dc) & ((arrow < 0) | (arrow == FOUR_STEPS.index((dr, dc))))
    return allowed


def build_grid(rows: list[str], where: Where, moves: int = 4, compass: bool = False) -> GridMoves:
    """The locations and CSR moves of a grid (see the module docstring for the order).

    ``compass``: every floor cell has every heading, in step order; a heading that is not a move
    (into a wall, a blocked cell, the edge, a corner, or out of an arrow cell against its arrow)
    leads back to the cell itself, a bump that costs what the heading's move would."""
    codes = grid_codes(rows, where)
    height, width = codes.shape
    floor = _IS_FLOOR[codes]
    count = int(floor.sum())
    if count == 0:
        raise LayoutError(f"{where(('grid',))}: the grid has no floor cell")
    cell_location = np.full((height, width), -1, dtype=np.int32)
    cell_location[floor] = np.arange(count, dtype=np.int32)
    location_cell = np.argwhere(floor).astype(np.int32)
    steps = steps_of(moves)
    allowed = _allowed_steps(codes, floor, moves)[floor]  # (N, moves), locations in order
    padded = np.full((height + 2, width + 2), -1, dtype=np.int32)
    padded[1:-1, 1:-1] = cell_location
    rr, cc = location_cell[:, 0] + 1, location_cell[:, 1] + 1
    neighbours = np.stack([padded[rr + dr, cc + dc] for dr, dc in steps], axis=1)
    if compass:
        neighbours = np.where(allowed, neighbours, np.arange(count, dtype=np.int32)[:, None])
        allowed = np.ones_like(allowed)
    targets = neighbours[allowed]  # row-major: by origin, then by step
    step_length = np.array([math.sqrt(2.0) if dr and dc else 1.0 for dr, dc in steps])
    distances = np.broadcast_to(step_length, allowed.shape)[allowed]
    indptr = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(allowed.sum(axis=1), out=indptr[1:])
    return GridMoves(Grid(tuple(rows), cell_location, location_cell), indptr, targets.astype(np.int32), distances)


def place_stations(stations: dict[str, list[int]], grid: Grid, where: Where) -> dict[str, int]:
    """Station name -> location, each on its own floor cell."""
    height, width = grid.shape
    placed: dict[str, int] = {}
    named: dict[int, str] = {}
    for name, (r, c) in stations.items():
        at = ("stations", name)
        if CELL_FORM.fullmatch(name):
            raise LayoutError(f"{where(at)}: station name {shown(name)} has the form of a cell name (r<row>c<column>); choose another name")
        if not (0 <= r < height and 0 <= c < width):
            raise LayoutError(f"{where(at)}: station {shown(name)} at [{_number(r)}, {_number(c)}] is outside the {height} x {width} grid")
        location = int(grid.cell_location[r, c])
        if location < 0:
            raise LayoutError(f"{where(at)}: station {shown(name)} at [{r}, {c}] is on a blocked cell")
        if location in named:
            raise LayoutError(
                f"{where(at)}: station {shown(name)} at [{r}, {c}] is on the cell of station {shown(named[location])}; a cell has one name"
            )
        named[location] = name
        placed[name] = location
    return placed


def _number(value: int) -> str:
    text = str(value)
    return text if len(text) <= 20 else text[:20] + "..."


def parse_cell_name(name: str) -> tuple[int, int] | None:
    """(row, column) of a cell name ``r<row>c<column>``, or None when ``name`` is not one."""
    match = CELL_NAME.fullmatch(name)
    return (int(match[1]), int(match[2])) if match else None


class GridNames(Sequence):
    """The display names of a grid's locations, made when asked for: a station's name where the
    cell has one, else ``r<row>c<column>``. Compares equal to a tuple of the same names.

    A route needs a few names, so those are made one by one; a command that asks for many (a
    table of every move) gets them all made at once, after the first ``_FEW``."""

    __slots__ = ("_all", "_asked", "_cells", "_stations")
    _FEW = 64

    def __init__(self, location_cell: np.ndarray, station_at: dict[int, str]):
        self._cells = location_cell
        self._stations = station_at
        self._asked = 0
        self._all: tuple[str, ...] | None = None

    def __len__(self) -> int:
        return len(self._cells)

    def __getitem__(self, i):
        if self._all is not None:
            return self._all[i]
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        self._asked += 1
        if self._asked > self._FEW:
            self._all = tuple(self)
            return self._all[i]
        i = operator.index(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError("location index out of range")
        station = self._stations.get(i)
        if station is not None:
            return station
        r, c = self._cells[i]
        return f"r{r}c{c}"

    def __iter__(self) -> Iterator[str]:
        if self._all is not None:
            yield from self._all
            return
        stations = self._stations
        for i, (r, c) in enumerate(self._cells.tolist()):
            station = stations.get(i)
            yield f"r{r}c{c}" if station is None else station

    def __eq__(self, other) -> bool:
        if isinstance(other, (GridNames, tuple, list)):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        first = ", ".join(repr(n) for n in self[:4])
        return f"GridNames({first}{', ...' if len(self) > 4 else ''}; {len(self):,} locations)"
