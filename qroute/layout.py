"""Warehouse layouts: the locations, the moves allowed between them, priorities and rewards.

A layout comes from a YAML file (a list of locations with their connections, or a ``grid:``
of floor and shelving), or from a MovingAI ``.map`` file. Whatever the source, it is first turned
into a *spec*: a plain, JSON-ready dict in one canonical shape. ``build_layout`` validates a spec
and builds the ``Layout`` the rest of qroute works with. The model file stores the spec, so a model
rebuilds exactly the layout it was trained on.

Moves are kept as CSR arrays: the moves out of location ``s`` are ``indptr[s]:indptr[s+1]``, each
with a target location and a distance. Nothing here is ever a dense locations x locations matrix.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from qroute.errors import LayoutError, UnknownLocationError
from qroute.moves import MoveTable

REWARD_SCHEMES = ("auto", "destination-bonus", "living-penalty")
DEFAULT_REWARDS = {"scheme": "auto", "move": 1.0, "goal": 999.0, "living_penalty": 1.0}

GRID_FLOOR = "."
GRID_BLOCKED = "#@"
GRID_ONE_WAY = {">": (0, 1), "<": (0, -1), "^": (-1, 0), "v": (1, 0)}
GRID_STEPS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # north, east, south, west

Where = Callable[[tuple], str]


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


@dataclass(frozen=True, eq=False)
class Layout:
    """A validated warehouse layout.

    Locations are numbered 0..N-1 in ``names`` order. Moves are CSR arrays: the moves out of
    location ``s`` are ``indptr[s]:indptr[s+1]``; ``targets[m]`` is where move ``m`` leads and
    ``distances[m]`` how long it is (1 unless the layout gives distances).
    """

    name: str
    names: tuple[str, ...]
    indptr: np.ndarray
    targets: np.ndarray
    distances: np.ndarray
    priorities: dict[int, float]
    rewards: dict[str, Any]
    slip: float
    weighted: bool
    stations: dict[str, int]
    grid: Grid | None
    spec: dict
    source: str
    _index: dict[str, int] = field(repr=False, default_factory=dict)

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def move_count(self) -> int:
        return len(self.targets)

    @property
    def sources(self) -> np.ndarray:
        """The location each move starts from, aligned with ``targets``."""
        return np.repeat(np.arange(self.size, dtype=np.int32), np.diff(self.indptr))

    @cached_property
    def move_table(self) -> MoveTable:
        return MoveTable(self.indptr)

    @property
    def degrees(self) -> np.ndarray:
        return np.diff(self.indptr)

    def moves_from(self, location: int) -> range:
        return range(int(self.indptr[location]), int(self.indptr[location + 1]))

    @property
    def top_priority(self) -> int | None:
        """The default destination: the highest priority, the first listed on a tie."""
        if not self.priorities:
            return None
        best = max(self.priorities.values())
        return next(loc for loc, p in self.priorities.items() if p == best)

    def goal_reward(self, location: int) -> float:
        return float(self.priorities.get(location, self.rewards["goal"]))

    @property
    def content_hash(self) -> str:
        return spec_hash(self.spec)

    def index(self, name: Any) -> int:
        """The location called ``name`` (a location or station name), or a helpful error."""
        key = str(name)
        if key in self._index:
            return self._index[key]
        if key in self.stations:
            return self.stations[key]
        known = list(self._index) + list(self.stations)
        close = difflib.get_close_matches(key, known, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        if not close and len(known) <= 12:
            hint = f"; known locations: {', '.join(known)}"
        raise UnknownLocationError(f"unknown location '{key}' in layout '{self.name}'{hint}")


def spec_hash(spec: dict) -> str:
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ----------------------------------------------------------------------------------------------
# Reading YAML with line numbers


@dataclass
class _Document:
    """A YAML document as plain values, remembering where each value stands in the file."""

    value: Any
    path: str
    marks: dict[tuple, tuple[int, str]]  # path in the document -> (line, scalar text)

    def where(self, at: tuple = ()) -> str:
        while at and at not in self.marks:
            at = at[:-1]
        line = self.marks.get(at, (None, None))[0]
        return f"{self.path}:{line}" if line else self.path

    def text(self, at: tuple, value: Any) -> str:
        """A scalar as the user typed it: ``007`` stays ``007``, ``1.50`` stays ``1.50``."""
        mark = self.marks.get(at)
        if mark and mark[1] is not None:
            return mark[1]
        return str(value)


def _read_yaml(text: str, path: str) -> _Document:
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else path
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise LayoutError(f"{where}: not valid YAML: {problem}") from None
    marks: dict[tuple, tuple[int, str]] = {}
    constructor = yaml.SafeLoader("")

    def convert(node: yaml.Node, at: tuple) -> Any:
        line = node.start_mark.line + 1
        if isinstance(node, yaml.ScalarNode):
            if node.style in ("|", ">"):
                line += 1  # a block scalar's text starts on the line after its indicator
            marks[at] = (line, node.value)
            return constructor.construct_object(node, deep=True)
        marks[at] = (line, None)
        if isinstance(node, yaml.SequenceNode):
            return [convert(item, at + (i,)) for i, item in enumerate(node.value)]
        if isinstance(node, yaml.MappingNode):
            result: dict[str, Any] = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, yaml.ScalarNode):
                    raise LayoutError(f"{path}:{key_node.start_mark.line + 1}: a key must be a plain name")
                key = key_node.value
                if key in result:
                    raise LayoutError(f"{path}:{key_node.start_mark.line + 1}: key '{key}' is given twice")
                result[key] = convert(value_node, at + (key,))
                if not isinstance(value_node, yaml.ScalarNode):
                    marks[at + (key,)] = (key_node.start_mark.line + 1, None)
            return result
        raise LayoutError(f"{path}:{line}: unsupported YAML node")

    value = convert(node, ()) if node is not None else None
    return _Document(value, path, marks)


# ----------------------------------------------------------------------------------------------
# Loading


def load_layout(path: str | Path, legend: dict[str, str] | None = None) -> Layout:
    """Load a YAML layout or a MovingAI ``.map`` file, validated.

    ``legend`` maps map characters to ``"floor"`` or ``"blocked"``, overriding the MovingAI
    meaning of a character (for maps that use characters outside the standard set).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LayoutError(f"{path}: no such layout file") from None
    except IsADirectoryError:
        raise LayoutError(f"{path}: is a directory, not a layout file") from None
    except UnicodeDecodeError:
        raise LayoutError(f"{path}: not a text file (it is not UTF-8)") from None
    except OSError as exc:
        raise LayoutError(f"{path}: cannot read: {exc.strerror}") from None
    if path.suffix.lower() == ".map":
        from qroute.movingai import parse_movingai

        rows = parse_movingai(text, str(path), legend or {})
        spec = {"name": path.stem, "grid": rows}
        return build_layout(spec, source=str(path))
    if legend:
        raise LayoutError(f"{path}: --passable and --blocked apply to MovingAI .map files only")
    return parse_layout_yaml(text, str(path))


def parse_layout_yaml(text: str, path: str = "<layout>") -> Layout:
    doc = _read_yaml(text, path)
    if doc.value is None:
        raise LayoutError(f"{path}: the layout is empty")
    if not isinstance(doc.value, dict):
        raise LayoutError(f"{doc.where()}: the layout must be a mapping of keys such as 'locations' and 'adjacency'")
    spec = _spec_from_document(doc, Path(path).parent)
    return build_layout(spec, source=path, where=doc.where)


_GRAPH_KEYS = {"name", "locations", "adjacency", "one_way", "priorities", "rewards", "slip"}
_GRID_KEYS = {"name", "grid", "map", "passable", "blocked", "stations", "priorities", "rewards", "slip"}


def _spec_from_document(doc: _Document, base: Path) -> dict:
    data: dict = doc.value
    is_grid = "grid" in data or "map" in data
    allowed = _GRID_KEYS if is_grid else _GRAPH_KEYS
    for key in data:
        if key not in allowed:
            if is_grid and key == "locations":
                why = "does not apply to a grid layout: its cells are named r<row>c<column>; name cells with 'stations'"
            elif is_grid and key in _GRAPH_KEYS:
                why = "does not apply to a grid layout: its moves are the floor cells' neighbours (draw one-way cells with > < ^ v)"
            elif not is_grid and key in _GRID_KEYS:
                why = "applies only to a grid layout (with 'grid:' or 'map:')"
            else:
                why = f"is not a layout key (known keys: {', '.join(sorted(allowed))})"
            raise LayoutError(f"{doc.where((key,))}: '{key}' {why}")
    spec: dict[str, Any] = {}
    if "name" in data:
        spec["name"] = doc.text(("name",), data["name"])
    if is_grid:
        spec["grid"] = _grid_rows_from_document(doc, base)
        spec["stations"] = _stations_from_document(doc)
    else:
        spec["locations"] = _locations_from_document(doc)
        for key in ("adjacency", "one_way"):
            spec[key] = _moves_from_document(doc, key)
    spec["priorities"] = _priorities_from_document(doc)
    spec["rewards"] = _rewards_from_document(doc)
    if "slip" in data:
        spec["slip"] = _number(doc, ("slip",), "slip")
    return spec


def _number(doc: _Document, at: tuple, what: str) -> float:
    value = _lookup(doc.value, at)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LayoutError(f"{doc.where(at)}: {what} must be a number, got '{doc.text(at, value)}'")
    if not math.isfinite(value):
        raise LayoutError(f"{doc.where(at)}: {what} must be a finite number, got '{doc.text(at, value)}'")
    return float(value)


def _lookup(value: Any, at: tuple) -> Any:
    for key in at:
        value = value[key]
    return value


def _locations_from_document(doc: _Document) -> list[str]:
    if "locations" not in doc.value:
        raise LayoutError(f"{doc.path}: 'locations' is missing: list the location names")
    items = doc.value["locations"]
    if not isinstance(items, list):
        raise LayoutError(f"{doc.where(('locations',))}: 'locations' must be a list of names")
    if not items:
        raise LayoutError(f"{doc.where(('locations',))}: 'locations' is empty")
    names = []
    for i, item in enumerate(items):
        if isinstance(item, (dict, list)) or item is None:
            raise LayoutError(f"{doc.where(('locations', i))}: a location name must be a plain name, got {_kind(item)}")
        names.append(doc.text(("locations", i), item))
    return names


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return f"'{value}'"


def _moves_from_document(doc: _Document, key: str) -> dict[str, dict[str, float | None]]:
    section = doc.value.get(key)
    if section is None:
        if key in doc.value:
            raise LayoutError(f"{doc.where((key,))}: '{key}' is empty; leave it out or list moves")
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where((key,))}: '{key}' must map each location to its neighbours")
    moves: dict[str, dict[str, float | None]] = {}
    for origin, neighbours in section.items():
        at = (key, origin)
        if isinstance(neighbours, list):
            listed = {}
            for i, item in enumerate(neighbours):
                if isinstance(item, (dict, list)) or item is None:
                    raise LayoutError(f"{doc.where(at + (i,))}: a neighbour of '{origin}' must be a name, got {_kind(item)}")
                listed[doc.text(at + (i,), item)] = None
        elif isinstance(neighbours, dict):
            listed = {}
            for target in neighbours:
                distance = _number(doc, at + (target,), f"the distance from '{origin}' to '{target}'")
                if distance <= 0:
                    raise LayoutError(f"{doc.where(at + (target,))}: the distance from '{origin}' to '{target}' must be positive, got {doc.text(at + (target,), distance)}")
                listed[target] = distance
        else:
            raise LayoutError(
                f"{doc.where(at)}: the neighbours of '{origin}' must be a list of names "
                f"(or a mapping of name to distance), got {_kind(neighbours)}"
            )
        moves[origin] = listed
    return moves


def _priorities_from_document(doc: _Document) -> dict[str, float]:
    section = doc.value.get("priorities")
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('priorities',))}: 'priorities' must map locations to numbers")
    return {name: _number(doc, ("priorities", name), f"the priority of '{name}'") for name in section}


def _rewards_from_document(doc: _Document) -> dict[str, Any]:
    rewards = dict(DEFAULT_REWARDS)
    section = doc.value.get("rewards")
    if section is None:
        return rewards
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('rewards',))}: 'rewards' must be a mapping with keys such as 'move' and 'goal'")
    for key, value in section.items():
        at = ("rewards", key)
        if key == "scheme":
            if value not in REWARD_SCHEMES:
                raise LayoutError(f"{doc.where(at)}: reward scheme must be one of {', '.join(REWARD_SCHEMES)}, got '{value}'")
            rewards[key] = value
        elif key in DEFAULT_REWARDS:
            rewards[key] = _number(doc, at, f"the '{key}' reward")
        else:
            raise LayoutError(f"{doc.where(at)}: '{key}' is not a reward key (known: {', '.join(DEFAULT_REWARDS)})")
    if rewards["living_penalty"] <= 0:
        raise LayoutError(f"{doc.where(('rewards', 'living_penalty'))}: the living penalty is a cost per unit of distance and must be positive")
    return rewards


def _grid_rows_from_document(doc: _Document, base: Path) -> list[str]:
    data = doc.value
    if "grid" in data and "map" in data:
        raise LayoutError(f"{doc.where(('map',))}: give either 'grid' or 'map', not both")
    if "map" in data:
        from qroute.movingai import parse_movingai

        map_path = base / doc.text(("map",), data["map"])
        legend = {}
        for key, meaning in (("passable", "floor"), ("blocked", "blocked")):
            if key in data:
                chars = data[key]
                if not isinstance(chars, str):
                    raise LayoutError(f"{doc.where((key,))}: '{key}' must be a string of map characters")
                legend.update({c: meaning for c in chars})
        try:
            text = map_path.read_text(encoding="utf-8")
        except OSError:
            raise LayoutError(f"{doc.where(('map',))}: cannot read the map file {map_path}") from None
        return parse_movingai(text, str(map_path), legend, from_layout=doc.path)
    for key in ("passable", "blocked"):
        if key in data:
            raise LayoutError(f"{doc.where((key,))}: '{key}' applies to a 'map:' file, not to a drawn 'grid'")
    grid = data["grid"]
    if isinstance(grid, str):
        rows = grid.splitlines()
        first_line = doc.marks[("grid",)][0]
        for i, row in enumerate(rows):
            doc.marks[("grid", i)] = (first_line + i, row)
    elif isinstance(grid, list) and all(isinstance(r, str) for r in grid):
        rows = list(grid)
    else:
        raise LayoutError(f"{doc.where(('grid',))}: 'grid' must be text rows (a block of lines, or a list of strings)")
    rows = [r.rstrip("\r") for r in rows]
    while rows and not rows[-1].strip():
        rows.pop()
    if not rows:
        raise LayoutError(f"{doc.where(('grid',))}: 'grid' is empty")
    width = len(rows[0])
    for r, row in enumerate(rows):
        if len(row) != width:
            raise LayoutError(f"{doc.where(('grid', r))}: grid row {r} has {len(row)} cells, row 0 has {width}: every row must be as wide")
        for c, char in enumerate(row):
            if char not in GRID_FLOOR + GRID_BLOCKED and char not in GRID_ONE_WAY:
                raise LayoutError(
                    f"{doc.where(('grid', r))}: unknown grid character '{char}' at row {r}, column {c} "
                    "(use . for floor, # or @ for blocked, > < ^ v for one-way floor)"
                )
    return rows


def _stations_from_document(doc: _Document) -> dict[str, list[int]]:
    section = doc.value.get("stations")
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('stations',))}: 'stations' must map names to [row, column]")
    stations = {}
    for name, cell in section.items():
        at = ("stations", name)
        if not (isinstance(cell, list) and len(cell) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in cell)):
            raise LayoutError(f"{doc.where(at)}: station '{name}' must be [row, column] as two whole numbers")
        stations[name] = list(cell)
    return stations


# ----------------------------------------------------------------------------------------------
# Building


def build_layout(spec: dict, source: str = "<layout>", where: Where | None = None) -> Layout:
    """Validate a spec (see the module docstring) and build its Layout."""
    where = where or (lambda at=(): source)
    spec = _canonical(spec)
    if "grid" in spec:
        names, moves, grid, stations = _grid_moves(spec, where)
    else:
        names, moves = _graph_moves(spec, where)
        grid, stations = None, {}
    index = {name: i for i, name in enumerate(names)}
    n = len(names)
    origins = np.array([m[0] for m in moves], dtype=np.int64)
    order = np.argsort(origins, kind="stable")
    targets = np.array([moves[i][1] for i in order], dtype=np.int32)
    distances = np.array([moves[i][2] for i in order], dtype=np.float64)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(origins, minlength=n), out=indptr[1:])

    def resolve(name: str, at: tuple, what: str) -> int:
        if name in index:
            return index[name]
        if name in stations:
            return stations[name]
        raise LayoutError(f"{where(at)}: {what} names unknown location '{name}'")

    priorities = {resolve(name, ("priorities", name), "a priority"): float(p) for name, p in spec["priorities"].items()}
    slip = float(spec.get("slip", 0.0))
    if not 0.0 <= slip < 1.0:
        raise LayoutError(f"{where(('slip',))}: slip is a probability and must be in [0, 1), got {slip:g}")
    weighted = any(d is not None for section in ("adjacency", "one_way") for targets_ in spec.get(section, {}).values() for d in targets_.values())
    layout = Layout(
        name=spec.get("name") or Path(source).stem,
        names=tuple(names),
        indptr=indptr,
        targets=targets,
        distances=distances,
        priorities=priorities,
        rewards=dict(spec["rewards"]),
        slip=slip,
        weighted=weighted,
        stations=stations,
        grid=grid,
        spec=spec,
        source=source,
        _index=index,
    )
    return layout


def _canonical(spec: dict) -> dict:
    spec = dict(spec)
    spec.setdefault("priorities", {})
    rewards = dict(DEFAULT_REWARDS)
    rewards.update(spec.get("rewards") or {})
    spec["rewards"] = rewards
    if "grid" in spec:
        spec.setdefault("stations", {})
    else:
        spec.setdefault("adjacency", {})
        spec.setdefault("one_way", {})
    return spec


def _graph_moves(spec: dict, where: Where) -> tuple[list[str], list[tuple[int, int, float]]]:
    names = list(spec["locations"])
    if not names:
        raise LayoutError(f"{where(('locations',))}: 'locations' is empty")
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in index:
            raise LayoutError(f"{where(('locations', i))}: location '{name}' is listed twice")
        index[name] = i
    # One entry per ordered pair; a pair given twice keeps its first distance unless they differ.
    found: dict[tuple[int, int], float] = {}

    def add(a: int, b: int, distance: float, at: tuple) -> None:
        if (a, b) in found and found[(a, b)] != distance:
            raise LayoutError(f"{where(at)}: the move {names[a]} -> {names[b]} is given two distances, {found[(a, b)]:g} and {distance:g}")
        found.setdefault((a, b), distance)

    for section, both_ways in (("adjacency", True), ("one_way", False)):
        for origin, targets in spec[section].items():
            if origin not in index:
                raise LayoutError(f"{where((section, origin))}: '{section}' names unknown location '{origin}'")
            for target, distance in targets.items():
                at = (section, origin, target) if distance is not None else (section, origin)
                if target not in index:
                    raise LayoutError(f"{where(at)}: '{section}' of '{origin}' names unknown location '{target}'")
                if target == origin:
                    raise LayoutError(f"{where(at)}: '{origin}' lists a move to itself; a robot that stays put is not a move")
                d = 1.0 if distance is None else float(distance)
                add(index[origin], index[target], d, at)
                if both_ways:
                    add(index[target], index[origin], d, at)
    moves = [(a, b, d) for (a, b), d in found.items()]
    return names, moves


def _grid_moves(spec: dict, where: Where):
    rows = list(spec["grid"])
    height, width = len(rows), len(rows[0]) if rows else 0
    cell_location = np.full((height, width), -1, dtype=np.int32)
    cells = []
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char not in GRID_BLOCKED:
                cell_location[r, c] = len(cells)
                cells.append((r, c))
    if not cells:
        raise LayoutError(f"{where(('grid',))}: the grid has no floor cell")
    names = [cell_name(r, c) for r, c in cells]
    moves = []
    for loc, (r, c) in enumerate(cells):
        arrow = GRID_ONE_WAY.get(rows[r][c])
        for dr, dc in GRID_STEPS:
            if arrow and (dr, dc) != arrow:
                continue
            rr, cc = r + dr, c + dc
            if 0 <= rr < height and 0 <= cc < width and cell_location[rr, cc] >= 0:
                moves.append((loc, int(cell_location[rr, cc]), 1.0))
    index = {name: i for i, name in enumerate(names)}
    stations: dict[str, int] = {}
    for name, (r, c) in spec["stations"].items():
        at = ("stations", name)
        if name in index or re.fullmatch(r"r\d+c\d+", name):
            raise LayoutError(f"{where(at)}: station name '{name}' has the form of a cell name (r<row>c<column>); choose another name")
        if not (0 <= r < height and 0 <= c < width):
            raise LayoutError(f"{where(at)}: station '{name}' at [{r}, {c}] is outside the {height} x {width} grid")
        if cell_location[r, c] < 0:
            raise LayoutError(f"{where(at)}: station '{name}' at [{r}, {c}] is on a blocked cell")
        stations[name] = int(cell_location[r, c])
    grid = Grid(tuple(rows), cell_location, np.array(cells, dtype=np.int32).reshape(-1, 2))
    return names, moves, grid, stations
