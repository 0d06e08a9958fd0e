"""Warehouse layouts: the locations, the moves allowed between them, priorities and rewards.

A layout comes from a YAML file (a list of locations with their connections, or a ``grid:`` of
floor and shelving), or from a MovingAI ``.map`` file. Whatever the source, it is first turned into
a *spec*: a plain, JSON-ready dict in one canonical shape,

- graph layouts: ``locations`` (names), ``adjacency`` and ``one_way`` (origin -> {target: distance
  or None}), ``priorities`` (name -> number), ``rewards``, optional ``name`` and ``slip``;
- grid layouts: ``grid`` (text rows), ``stations`` (name -> [row, column]), ``priorities`` (a
  station or cell name -> number), ``rewards``, optional ``name`` and ``slip``.

``build_layout`` validates a spec and builds the ``Layout`` the rest of qroute works with. The model
file stores the spec, so a model rebuilds exactly the layout it was trained on; this module and
what it imports at start-up never import yaml (only reading a YAML file does).

Moves are kept as CSR arrays: the moves out of location ``s`` are ``indptr[s]:indptr[s+1]``, each
with a target location and a distance. Nothing here is ever a dense locations x locations matrix.

Limits, so that no input can exhaust the machine: a layout or map file of at most
``MAX_LAYOUT_BYTES`` (64 MiB), at most ``yamlfile.MAX_VALUES`` YAML values after alias expansion,
nested at most ``yamlfile.MAX_DEPTH`` deep, and grids of at most ``grid.MAX_CELLS`` cells.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from qroute.errors import LayoutError, OptionError, UnknownLocationError, shown, shown_number
from qroute.files.reading import MIB, read_text_file
from qroute.layouts.graph import build_graph, count_graph
from qroute.layouts.grid import Grid, GridNames, build_grid, count_grid, parse_cell_name, place_stations
from qroute.layouts.moves import MoveTable
from qroute.layouts.spec import DEFAULT_REWARDS, FRACTION, GRAPH_KEYS, GRID_KEYS, REWARD_SCHEMES
from qroute.layouts.suggest import did_you_mean

__all__ = [
    "DEFAULT_REWARDS",
    "MAX_LAYOUT_BYTES",
    "REWARD_SCHEMES",
    "Grid",
    "Layout",
    "LayoutSize",
    "build_layout",
    "estimate",
    "load_layout",
    "parse_layout_yaml",
    "read_spec",
    "spec_hash",
]

MAX_LAYOUT_BYTES = 64 * MIB

Where = Callable[..., str]


@dataclass(frozen=True)
class LayoutSize:
    """How big a layout is, known before building it: for memory checks ahead of any big array.

    ``size`` and ``move_count`` are named as on ``Layout``, so functions that only look at those
    two (such as the training's memory estimate) accept either."""

    locations: int
    moves: int  # exact for grids; for graph layouts an upper bound (a pair listed twice counts twice)

    @property
    def size(self) -> int:
        return self.locations

    @property
    def move_count(self) -> int:
        return self.moves


@dataclass(frozen=True, eq=False)
class Layout:
    """A validated warehouse layout.

    Locations are numbered 0..N-1; ``names[s]`` is location ``s``'s display name, the one every
    output uses: on a grid the station's name where the cell has one, else ``r<row>c<column>``.
    ``index`` also accepts a station's cell name. Moves are CSR arrays: the moves out of location
    ``s`` are ``indptr[s]:indptr[s+1]``; ``targets[m]`` is where move ``m`` leads and
    ``distances[m]`` how long it is (1 unless the layout gives distances).
    """

    name: str
    names: Sequence[str]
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
    _index: dict[str, int] = field(repr=False, default_factory=dict)  # name -> location (on grids, those asked for)
    hazards: dict[int, float] = field(default_factory=dict)  # location -> the reward of arriving there (the trip ends)
    headings: int = 0  # compass grids: every floor cell has this many moves, one per heading (4 or 8); else 0
    slip_to: str = "others"  # where a slipping robot goes: "others" (another move) or "sides" (a perpendicular heading)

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

    def cell_name(self, location: int) -> str | None:
        """``r<row>c<column>`` of a grid location (also for a station's cell); None off grids."""
        if self.grid is None:
            return None
        r, c = self.grid.location_cell[location]
        return f"r{r}c{c}"

    def index(self, name: Any) -> int:
        """The location called ``name`` (its display name, or on a grid any floor cell's name), or
        an error that says what is wrong: unknown (with close names), blocked, outside the grid."""
        key = str(name)
        found = self._index.get(key)
        if found is not None:
            return found
        if self.grid is None:
            known: Sequence[str] = self.names
            rest = f"; known locations: {', '.join(known)}"
        else:
            found = self.stations.get(key)
            if found is not None:
                return found
            cell = parse_cell_name(key)
            if cell is not None:
                reason = self.grid.describe(*cell)
                if reason is None:
                    found = self._index[key] = int(self.grid.cell_location[cell])  # remembered: batches repeat names
                    return found
                raise UnknownLocationError(f"location {shown(key)} in layout {shown(self.name)} {reason}")
            known = list(self.stations)
            rest = "; locations are cells r<row>c<column>" + (f" and the stations {', '.join(known)}" if known else "")
        import difflib  # only when a name is wrong: start-up time matters

        close = difflib.get_close_matches(key, known, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else (rest if len(known) <= 12 else "")
        raise UnknownLocationError(f"unknown location {shown(key)} in layout {shown(self.name)}{hint}")


def spec_hash(spec: dict) -> str:
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ----------------------------------------------------------------------------------------------
# Reading files


def load_layout(
    path: str | os.PathLike,
    legend: dict[str, str] | None = None,
    check_size: Callable[[LayoutSize], object] | None = None,
    moves: int | None = None,
    slip_to: str | None = None,
    rewards: dict[str, float] | None = None,
) -> Layout:
    """Load a YAML layout or a MovingAI ``.map`` file, validated.

    ``legend`` maps map characters to ``"floor"`` or ``"blocked"``, overriding the MovingAI
    meaning of a character (for maps that use characters outside the standard set).
    ``check_size``, when given, sees the layout's size before anything proportional to it is
    built, and may refuse it by raising (a memory check). ``moves``: 4 or 8 moves per grid cell,
    ``slip_to``: "sides" or "others", over the layout's own (``--moves``, ``--slip-to``);
    ``rewards``: reward keys (``goal``, ``living_penalty``, ``move``) over the layout's own
    (``--goal-reward``, ``--living-penalty``, ``--move-reward``)."""
    spec, where = read_spec(path, legend)
    spec = with_rewards(with_moves(spec, moves, str(path), slip_to), rewards)
    return _build_checked(spec, str(path), where, check_size)


def read_spec(path: str | os.PathLike, legend: dict[str, str] | None = None) -> tuple[dict, Where]:
    """A layout file's spec (not yet built) and its ``where(at)``: ``file:line`` of a spec path."""
    path = Path(path)
    text = read_text_file(path, MAX_LAYOUT_BYTES, LayoutError)
    if path.suffix.lower() == ".map":
        from qroute.layouts.movingai import parse_movingai

        rows = parse_movingai(text, str(path), legend or {})
        return {"name": path.stem, "grid": rows}, lambda at=(): str(path)
    if legend:
        raise LayoutError(f"{path}: --passable and --blocked apply to MovingAI .map files only")
    return _yaml_spec(text, str(path))


def parse_layout_yaml(text: str, path: str = "<layout>", check_size: Callable[[LayoutSize], object] | None = None) -> Layout:
    spec, where = _yaml_spec(text, path)
    return _build_checked(spec, path, where, check_size)


def _yaml_spec(text: str, path: str) -> tuple[dict, Where]:
    from qroute.layouts.spec import spec_from_document
    from qroute.layouts.yamlfile import read_yaml

    doc = read_yaml(text, path)
    return spec_from_document(doc, Path(path).parent, _read_map), doc.where


def _read_map(map_path: Path, legend: dict[str, str], where: str, layout_path: str) -> list[str]:
    """The rows of a map file named by a YAML layout's ``map:`` key."""
    from qroute.layouts.movingai import parse_movingai

    if not map_path.exists():
        raise LayoutError(f"{where}: cannot read the map file {map_path}")
    text = read_text_file(map_path, MAX_LAYOUT_BYTES, LayoutError, what="map file")
    return parse_movingai(text, str(map_path), legend, from_layout=layout_path)


def _build_checked(spec: dict, source: str, where: Where, check_size) -> Layout:
    spec = _canonical(spec)
    if check_size is not None:
        check_size(estimate(spec, where))
    return build_layout(spec, source=source, where=where)


# ----------------------------------------------------------------------------------------------
# Building


def estimate(spec: dict, where: Where | None = None) -> LayoutSize:
    """The size of the layout a spec builds (locations, moves), cheaply: no per-location objects,
    a few bytes per grid cell. Refuses what ``build_layout`` would refuse for its size."""
    spec = _canonical(spec)
    source = "<layout>"
    where = where or (lambda at=(): source)
    _check_spec(spec, source)
    if "grid" in spec:
        floor, moves = count_grid(spec["grid"], where, spec.get("moves", 4))
        if spec.get("actions") == "compass":  # every heading in every floor cell
            moves = floor * spec.get("moves", 4)
        return LayoutSize(floor, moves)
    return LayoutSize(*count_graph(spec))


def build_layout(spec: dict, source: str = "<layout>", where: Where | None = None) -> Layout:
    """Validate a spec (see the module docstring) and build its Layout."""
    where = where or (lambda at=(): source)
    spec = _canonical(spec)
    _check_spec(spec, source)
    if "grid" in spec:
        moves = spec.get("moves", 4)
        headings = moves if spec.get("actions") == "compass" else 0
        built = build_grid(spec["grid"], where, moves, compass=bool(headings))
        grid = built.grid
        stations = place_stations(spec["stations"], grid, where)
        names: Sequence[str] = GridNames(grid.location_cell, {loc: name for name, loc in stations.items()})
        indptr, targets, distances = built.indptr, built.targets, built.distances
        index: dict[str, int] = {}
        weighted = moves == 8  # octile: diagonal moves are sqrt(2) long
    else:
        headings = 0
        graph = build_graph(spec, where)
        grid, stations, names, index = None, {}, graph.names, graph.index
        indptr, targets, distances, weighted = graph.indptr, graph.targets, graph.distances, graph.weighted

    def resolve(name: str, at: tuple, what: str = "a priority") -> int:
        if grid is None:
            if name in index:
                return index[name]
            known: Sequence[str] = names
        else:
            if name in stations:
                return stations[name]
            cell = parse_cell_name(name)
            if cell is not None:
                reason = grid.describe(*cell)
                if reason is None:
                    return int(grid.cell_location[cell])
                raise LayoutError(f"{where(at)}: {what} names {shown(name)}, a cell that {reason}")
            known = list(stations)
        raise LayoutError(f"{where(at)}: {what} names unknown location {shown(name)}{did_you_mean(name, known)}")

    priorities = _priorities(spec["priorities"], resolve, where)
    if isinstance(spec.get("slip"), str):  # a fraction as written, "2/3"
        from fractions import Fraction

        slip = float(Fraction(spec["slip"]))
    else:
        slip = float(spec.get("slip", 0.0))
    if not 0.0 <= slip < 1.0:
        raise LayoutError(f"{where(('slip',))}: slip is a probability and must be in [0, 1), got {shown(spec['slip'])}")
    slip_to = spec.get("slip_to", "sides" if headings else "others")
    if slip_to == "sides" and not headings:
        raise LayoutError(
            f"{where(('slip_to',))}: slip_to: sides needs actions: compass (a robot slipping sideways into a wall "
            "stays where it is, so every cell needs every heading)"
        )
    hazards = _hazards(spec.get("hazards", {}), resolve, priorities, where)
    if hazards:  # a trip ends there: no move leaves a hazard
        keep = ~np.isin(np.repeat(np.arange(len(indptr) - 1), np.diff(indptr)), list(hazards))
        targets, distances = targets[keep], distances[keep]
        indptr = np.concatenate(
            ([0], np.cumsum(np.bincount(np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))[keep], minlength=len(indptr) - 1)))
        ).astype(np.int64)
    if len(targets) == 0:
        if grid is not None:
            raise LayoutError(f"{where(('grid',))}: no floor cell of the grid has a floor neighbour to move to: there is nothing to learn")
        raise LayoutError(f"{source}: no location has a move to another ('adjacency' and 'one_way' list none): there is nothing to learn")
    return Layout(
        name=spec.get("name") or Path(source).stem,
        names=names,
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
        hazards=hazards,
        headings=headings,
        slip_to=slip_to,
    )


def _hazards(
    given: dict[str, float], resolve: Callable[[str, tuple, str], int], priorities: dict[int, float], where: Where
) -> dict[int, float]:
    """Location -> the reward of arriving at that hazard; never a destination with a priority."""
    hazards: dict[int, float] = {}
    for name, reward in given.items():
        at = ("hazards", name)
        location = resolve(name, at, "a hazard")
        if location in priorities:
            raise LayoutError(f"{where(at)}: hazard {shown(name)} has a priority: a hazard ends a trip and is never a destination")
        hazards[location] = float(reward)
    return hazards


def _priorities(given: dict[str, float], resolve: Callable[[str, tuple], int], where: Where) -> dict[int, float]:
    """Location -> priority; each location given one priority, under whichever name."""
    priorities: dict[int, float] = {}
    named: dict[int, str] = {}
    for name, value in given.items():
        at = ("priorities", name)
        location = resolve(name, at)
        if location in named:
            raise LayoutError(
                f"{where(at)}: a priority names {shown(name)}, the same cell as {shown(named[location])}, "
                "which has a priority already; give each location one priority"
            )
        named[location] = name
        priorities[location] = float(value)
    return priorities


def _canonical(spec: dict) -> dict:
    if not isinstance(spec, dict):
        raise LayoutError("the layout spec is not a mapping")
    spec = dict(spec)
    spec.setdefault("priorities", {})
    rewards = dict(DEFAULT_REWARDS)
    if isinstance(spec.get("rewards"), dict):
        rewards.update(spec["rewards"])
    elif spec.get("rewards") is not None:
        rewards = spec["rewards"]  # refused by _check_spec
    spec["rewards"] = rewards
    if "grid" in spec:
        spec.setdefault("stations", {})
    else:
        spec.setdefault("adjacency", {})
        spec.setdefault("one_way", {})
    return spec


_SPEC_KEYS = {"grid": set(GRID_KEYS) - {"map", "passable", "blocked"}, "graph": set(GRAPH_KEYS)}


def with_moves(spec: dict, moves: int | None, source: str, slip_to: str | None = None) -> dict:
    """``spec`` with the grid's moves set to ``moves`` (4 or 8) and its slip model to ``slip_to``
    (None keeps the layout's own). The canonical spec leaves out the default, 4, so models of
    4-move grids keep their hash."""
    if moves is None and slip_to is None:
        return spec
    if "grid" not in spec:
        option = "--moves" if moves is not None else "--slip-to"
        raise OptionError(f"{option} applies to grid layouts and MovingAI maps; {source} lists its locations and their moves")
    spec = dict(spec)
    if moves is not None:
        spec.pop("moves", None)
        if moves == 8:
            spec["moves"] = 8
    if slip_to is not None:
        if slip_to == "sides" and spec.get("actions") != "compass":
            raise OptionError(
                f"--slip-to sides needs a grid with 'actions: compass' (a robot slipping sideways into a wall stays "
                f"where it is, so every cell needs every heading); {source} has none"
            )
        spec["slip_to"] = slip_to
    return spec


REWARD_OPTIONS = {"goal": "--goal-reward", "living_penalty": "--living-penalty", "move": "--move-reward"}


def with_rewards(spec: dict, rewards: dict[str, float] | None) -> dict:
    """``spec`` with these reward keys over its own (a ``.map`` has no rewards of its own: the
    defaults); each a finite number, the living penalty 0 or more (OptionError)."""
    if not rewards:
        return spec
    for key, value in rewards.items():
        option = REWARD_OPTIONS[key]
        if not math.isfinite(value):
            raise OptionError(f"{option} must be a finite number, got {shown_number(value)}")
        if key == "living_penalty" and value < 0:
            raise OptionError(f"{option} is a cost per unit of distance and must be 0 or more, got {shown_number(value)}")
    spec = dict(spec)
    given = spec.get("rewards")
    spec["rewards"] = {**(given if isinstance(given, dict) else {}), **{k: float(v) for k, v in rewards.items()}}
    return spec


def _check_spec(spec: dict, source: str) -> None:
    """Every part of a canonical spec has its type and range (a model file's spec may be crafted)."""

    def bad(what: str):
        raise LayoutError(f"{source}: the layout spec is malformed: {what}")

    def is_number(value: Any) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        try:
            return math.isfinite(float(value))
        except OverflowError:  # an int beyond a float's range
            return False

    def is_names(value: Any) -> bool:
        return isinstance(value, list) and all(isinstance(v, str) for v in value)

    kind = "grid" if "grid" in spec else "graph"
    unknown = set(spec) - _SPEC_KEYS[kind]
    if unknown:
        bad(f"unknown key {shown(sorted(unknown)[0])}")
    if "name" in spec and not isinstance(spec["name"], str):
        bad("'name' is not a string")
    if "slip" in spec and not is_number(spec["slip"]) and not (isinstance(spec["slip"], str) and FRACTION.fullmatch(spec["slip"])):
        bad("'slip' is not a number")
    priorities = spec["priorities"]
    if not (isinstance(priorities, dict) and all(isinstance(k, str) and is_number(v) for k, v in priorities.items())):
        bad("'priorities' is not a mapping of names to numbers")
    rewards = spec["rewards"]
    if not (
        isinstance(rewards, dict)
        and set(rewards) == set(DEFAULT_REWARDS)
        and rewards["scheme"] in REWARD_SCHEMES
        and all(is_number(rewards[k]) for k in DEFAULT_REWARDS if k != "scheme")
        and rewards["living_penalty"] >= 0
    ):
        bad("'rewards' is not a mapping of the reward keys to numbers")
    if kind == "grid":
        if not is_names(spec["grid"]):
            bad("'grid' is not a list of text rows")
        if "moves" in spec and spec["moves"] != 8:  # 4, the default, is left out
            bad("'moves' is not 8")
        if spec.get("actions", "compass") != "compass":
            bad("'actions' is not 'compass'")
        if spec.get("slip_to", "sides") not in ("sides", "others"):
            bad("'slip_to' is not 'sides' or 'others'")
        hazards = spec.get("hazards", {})
        if not (isinstance(hazards, dict) and all(isinstance(k, str) and is_number(v) for k, v in hazards.items())):
            bad("'hazards' is not a mapping of names to numbers")
        stations = spec["stations"]
        if not (
            isinstance(stations, dict)
            and all(
                isinstance(k, str)
                and isinstance(v, list)
                and len(v) == 2
                and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
                for k, v in stations.items()
            )
        ):
            bad("'stations' is not a mapping of names to [row, column]")
        return
    if not is_names(spec.get("locations")):
        bad("'locations' is not a list of names")
    positions = spec.get("positions", {})
    if not (
        isinstance(positions, dict)
        and all(
            isinstance(k, str) and k in spec["locations"] and isinstance(v, list) and len(v) == 2 and all(is_number(x) for x in v)
            for k, v in positions.items()
        )
    ):
        bad("'positions' is not a mapping of location names to [x, y]")
    for section in ("adjacency", "one_way"):
        moves = spec[section]
        if not (
            isinstance(moves, dict)
            and all(
                isinstance(k, str)
                and isinstance(v, dict)
                and all(isinstance(t, str) and (d is None or (is_number(d) and d > 0)) for t, d in v.items())
                for k, v in moves.items()
            )
        ):
            bad(f"{shown(section)} is not a mapping of locations to neighbours")
