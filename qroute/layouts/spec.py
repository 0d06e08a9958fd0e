"""A YAML layout document turned into a layout spec, each mistake reported at its line.

The spec is the plain, JSON-ready dict that ``layout.build_layout`` builds from and that a model
stores; see ``layout``'s docstring for its shape. Names keep the text the user typed (``007``).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qroute.errors import LayoutError, shown
from qroute.layouts.suggest import close_names

if TYPE_CHECKING:  # reading a document needs no yaml; only yamlfile, which makes it, imports yaml
    from qroute.layouts.yamlfile import Document

REWARD_SCHEMES = ("auto", "destination-bonus", "living-penalty")
DEFAULT_REWARDS = {"scheme": "auto", "move": 1.0, "goal": 999.0, "living_penalty": 1.0}
GRAPH_KEYS = ("name", "locations", "adjacency", "one_way", "priorities", "rewards", "slip", "positions")
GRID_KEYS = (
    "name",
    "grid",
    "map",
    "passable",
    "blocked",
    "stations",
    "priorities",
    "rewards",
    "slip",
    "moves",
    "actions",
    "slip_to",
    "hazards",
)
ACTIONS = ("moves", "compass")
SLIP_TO = ("others", "sides")
FRACTION = re.compile(r"(0|[1-9][0-9]{0,8})/([1-9][0-9]{0,8})")


def spec_from_document(doc: Document, base: Path, read_map) -> dict:
    """The spec of a layout document. ``read_map(path, legend, from_layout)`` reads a ``map:`` file
    into grid rows; ``base`` is the folder a ``map:`` path is relative to."""
    if doc.value is None:
        raise LayoutError(f"{doc.path}: the layout is empty")
    if not isinstance(doc.value, dict):
        raise LayoutError(f"{doc.where()}: the layout must be a mapping of keys such as 'locations' and 'adjacency'")
    data: dict = doc.value
    is_grid = "grid" in data or "map" in data
    _check_keys(doc, is_grid)
    spec: dict[str, Any] = {}
    if "name" in data:
        spec["name"] = _name(doc, ("name",), "the layout's name")
    if is_grid:
        spec["grid"] = _grid_rows(doc, base, read_map)
        spec["stations"] = _stations(doc)
    else:
        spec["locations"] = _locations(doc)
        for key in ("adjacency", "one_way"):
            spec[key] = _moves(doc, key)
    if is_grid and "moves" in data:
        moves = data["moves"]
        if isinstance(moves, bool) or moves not in (4, 8):
            raise LayoutError(
                f"{doc.where(('moves',))}: 'moves' must be 4 (north, east, south, west) or 8 (with the diagonals), "
                f"got {shown(doc.text(('moves',), moves))}"
            )
        if moves == 8:  # 4 is the default and is left out of the spec
            spec["moves"] = 8
    spec["priorities"] = _priorities(doc)
    spec["rewards"] = _rewards(doc)
    if "slip" in data:
        spec["slip"] = _slip(doc)
    if "positions" in data:
        spec["positions"] = _positions(doc, spec["locations"])
    if is_grid:
        for key, choices in (("actions", ACTIONS), ("slip_to", SLIP_TO)):
            if key in data:
                value = data[key]
                if not isinstance(value, str) or value not in choices:
                    raise LayoutError(
                        f"{doc.where((key,))}: {shown(key)} must be {' or '.join(choices)}, got {_kind(value, doc.text((key,), value))}"
                    )
                if value != choices[0]:  # the default is left out of the spec
                    spec[key] = value
        if "hazards" in data:
            spec["hazards"] = _hazards(doc)
    return spec


def _positions(doc: Document, locations: list[str]) -> dict[str, list[float]]:
    """Where locations stand on the floor plan, for pictures: name -> [x, y], y upward."""
    section = doc.value["positions"]
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('positions',))}: 'positions' must map locations to [x, y]")
    known = set(locations)
    points = {}
    for name, point in section.items():
        at = ("positions", name)
        if name not in known:
            raise LayoutError(f"{doc.where(at)}: 'positions' names unknown location {shown(name)}{_did_you_mean(name, locations)}")
        if not (isinstance(point, list) and len(point) == 2):
            raise LayoutError(f"{doc.where(at)}: the position of {shown(name)} must be [x, y], two numbers")
        points[name] = [read_number(doc, at + (0,), f"the x of {shown(name)}"), read_number(doc, at + (1,), f"the y of {shown(name)}")]
    return points


def _did_you_mean(name: str, known) -> str:
    close = close_names(name, known, count=1)
    return f"; did you mean {shown(close[0])}?" if close else ""


def _check_keys(doc: Document, is_grid: bool) -> None:
    allowed = GRID_KEYS if is_grid else GRAPH_KEYS
    for key in doc.value:
        if key in allowed:
            continue
        if is_grid and key == "locations":
            why = "does not apply to a grid layout: its cells are named r<row>c<column>; name cells with 'stations'"
        elif is_grid and key in GRAPH_KEYS:
            why = "does not apply to a grid layout: its moves are the floor cells' neighbours (draw one-way cells with > < ^ v)"
        elif not is_grid and key in GRID_KEYS:
            why = "applies only to a grid layout (with 'grid:' or 'map:')"
        else:
            close = close_names(key, allowed, count=1) or close_names(key, GRAPH_KEYS + GRID_KEYS, count=1)
            why = (
                f"is not a layout key; did you mean {shown(close[0])}?"
                if close
                else f"is not a layout key (known keys: {', '.join(sorted(allowed))})"
            )
        raise LayoutError(f"{doc.where((key,))}: {shown(key)} {why}")


def read_number(doc: Document, at: tuple, what: str) -> float:
    """The number at ``at`` as a float: finite, within a float's range."""
    value = _lookup(doc.value, at)
    text = doc.text(at, value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LayoutError(f"{doc.where(at)}: {what} must be a number, got {shown(text)}")
    try:
        result = float(value)
    except OverflowError:
        result = math.inf
    if math.isnan(result) or (math.isinf(result) and "inf" in text.lower()):
        raise LayoutError(f"{doc.where(at)}: {what} must be a finite number, got {shown(text)}")
    if math.isinf(result):
        raise LayoutError(f"{doc.where(at)}: {what} is out of range: {shown(text)} is beyond the largest number (about 1.8e308)")
    return result


def _lookup(value: Any, at: tuple) -> Any:
    for key in at:
        value = value[key]
    return value


def _kind(value: Any, text: str | None = None) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return shown(text if text is not None else value)


def _name(doc: Document, at: tuple, what: str) -> str:
    value = _lookup(doc.value, at)
    if isinstance(value, (dict, list)) or value is None:
        raise LayoutError(f"{doc.where(at)}: {what} must be a plain name, got {_kind(value)}")
    return doc.text(at, value)


def _locations(doc: Document) -> list[str]:
    if "locations" not in doc.value:
        raise LayoutError(f"{doc.path}: 'locations' is missing: list the location names")
    items = doc.value["locations"]
    if not isinstance(items, list):
        raise LayoutError(f"{doc.where(('locations',))}: 'locations' must be a list of names")
    if not items:
        raise LayoutError(f"{doc.where(('locations',))}: 'locations' is empty")
    return [_name(doc, ("locations", i), "a location name") for i in range(len(items))]


def _moves(doc: Document, key: str) -> dict[str, dict[str, float | None]]:
    section = doc.value.get(key)
    if section is None:
        if key in doc.value:
            raise LayoutError(f"{doc.where((key,))}: {shown(key)} is empty; leave it out or list moves")
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where((key,))}: {shown(key)} must map each location to its neighbours")
    moves: dict[str, dict[str, float | None]] = {}
    for origin, neighbours in section.items():
        at = (key, origin)
        listed: dict[str, float | None] = {}
        if isinstance(neighbours, list):
            for i, item in enumerate(neighbours):
                if isinstance(item, (dict, list)) or item is None:
                    raise LayoutError(f"{doc.where(at + (i,))}: a neighbour of {shown(origin)} must be a name, got {_kind(item)}")
                listed[doc.text(at + (i,), item)] = None
        elif isinstance(neighbours, dict):
            for target in neighbours:
                what = f"the distance from {shown(origin)} to {shown(target)}"
                distance = read_number(doc, at + (target,), what)
                if distance <= 0:
                    raise LayoutError(f"{doc.where(at + (target,))}: {what} must be positive, got {doc.text(at + (target,), distance)}")
                listed[target] = distance
        else:
            raise LayoutError(
                f"{doc.where(at)}: the neighbours of {shown(origin)} must be a list of names "
                f"(or a mapping of name to distance), got {_kind(neighbours, doc.text(at, neighbours))}"
            )
        moves[origin] = listed
    return moves


def _priorities(doc: Document) -> dict[str, float]:
    section = doc.value.get("priorities")
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('priorities',))}: 'priorities' must map locations to numbers")
    return {name: read_number(doc, ("priorities", name), f"the priority of {shown(name)}") for name in section}


def _slip(doc: Document) -> float | str:
    """A probability, or a fraction written as text ("2/3"), kept as text so that it stays exact."""
    value = doc.value["slip"]
    if isinstance(value, str) and FRACTION.fullmatch(value.replace(" ", "")):
        return value.replace(" ", "")
    if isinstance(value, str):
        raise LayoutError(f"{doc.where(('slip',))}: slip must be a number or a fraction such as 2/3, got {shown(value)}")
    return read_number(doc, ("slip",), "slip")


def _hazards(doc: Document) -> dict[str, float]:
    section = doc.value["hazards"]
    if not isinstance(section, dict) or not section:
        raise LayoutError(
            f"{doc.where(('hazards',))}: 'hazards' must map cells or stations to the reward of arriving there, e.g. {{r1c3: -1}}"
        )
    return {str(key): read_number(doc, ("hazards", key), "a hazard's reward") for key in section}


def _rewards(doc: Document) -> dict[str, Any]:
    rewards: dict[str, Any] = dict(DEFAULT_REWARDS)
    section = doc.value.get("rewards")
    if section is None:
        return rewards
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('rewards',))}: 'rewards' must be a mapping with keys such as 'move' and 'goal'")
    for key, value in section.items():
        at = ("rewards", key)
        if key == "scheme":
            if value not in REWARD_SCHEMES:
                close = close_names(str(doc.text(at, value)), REWARD_SCHEMES, count=1)
                hint = f"; did you mean {shown(close[0])}?" if close else ""
                raise LayoutError(
                    f"{doc.where(at)}: reward scheme must be one of {', '.join(REWARD_SCHEMES)}, "
                    f"got {_kind(value, doc.text(at, value))}{hint}"
                )
            rewards[key] = value
        elif key in DEFAULT_REWARDS:
            rewards[key] = read_number(doc, at, f"the {shown(key)} reward")
        else:
            close = close_names(key, DEFAULT_REWARDS, count=1)
            hint = f"; did you mean {shown(close[0])}?" if close else f" (known: {', '.join(DEFAULT_REWARDS)})"
            raise LayoutError(f"{doc.where(at)}: {shown(key)} is not a reward key{hint}")
    if rewards["living_penalty"] < 0:
        raise LayoutError(
            f"{doc.where(('rewards', 'living_penalty'))}: the living penalty is a cost per unit of distance and must be 0 or more"
        )
    return rewards


def _grid_rows(doc: Document, base: Path, read_map) -> list[str]:
    data = doc.value
    if "grid" in data and "map" in data:
        raise LayoutError(f"{doc.where(('map',))}: give either 'grid' or 'map', not both")
    if "map" in data:
        legend = {}
        for key, meaning in (("passable", "floor"), ("blocked", "blocked")):
            if key in data:
                chars = data[key]
                if not isinstance(chars, str):
                    raise LayoutError(f"{doc.where((key,))}: {shown(key)} must be a string of map characters")
                legend.update({c: meaning for c in chars})
        map_path = base / _name(doc, ("map",), "'map'")
        return read_map(map_path, legend, doc.where(("map",)), doc.path)
    for key in ("passable", "blocked"):
        if key in data:
            raise LayoutError(f"{doc.where((key,))}: {shown(key)} applies to a 'map:' file, not to a drawn 'grid'")
    grid = data["grid"]
    mark = doc.marks.get(("grid",))
    if isinstance(grid, str):
        if mark is not None and _folded(mark, grid):
            raise LayoutError(
                f"{doc.where(('grid',))}: without '|' after 'grid:', YAML folds the rows into one line; "
                "write 'grid: |' so that each row stays a line of its own"
            )
        rows = grid.split("\n")  # only newlines end a row: other line breaks are characters to refuse
        assert mark is not None  # read_yaml gives every value in the document a mark
        for i, row in enumerate(rows):
            doc.marks[("grid", i)] = mark._replace(line=mark.line + i, text=row)
    elif isinstance(grid, list) and all(isinstance(r, str) for r in grid):
        rows = list(grid)
    else:
        raise LayoutError(f"{doc.where(('grid',))}: 'grid' must be text rows (a block of lines, or a list of strings)")
    rows = [r.rstrip("\r") for r in rows]
    while rows and not rows[-1].strip():
        rows.pop()
    if not rows:
        raise LayoutError(f"{doc.where(('grid',))}: 'grid' is empty")
    return rows


def _folded(mark, grid: str) -> bool:
    """Did YAML fold the grid's rows? A plain value below its key, or any multi-line value that
    is not a literal block (``|``), joins lines with spaces."""
    if mark.style == "|":
        return False
    if mark.style is None and mark.key_line and mark.line > mark.key_line:
        return True
    return mark.last_line > mark.line and " " in grid.strip()


def _stations(doc: Document) -> dict[str, list[int]]:
    section = doc.value.get("stations")
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise LayoutError(f"{doc.where(('stations',))}: 'stations' must map names to [row, column]")
    stations = {}
    for name, cell in section.items():
        at = ("stations", name)
        if not (isinstance(cell, list) and len(cell) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in cell)):
            raise LayoutError(f"{doc.where(at)}: station {shown(name)} must be [row, column] as two whole numbers")
        stations[name] = list(cell)
    return stations
