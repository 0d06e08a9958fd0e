"""MovingAI benchmark grid maps (``.map``), read into qroute grid rows.

The format: four header lines ``type octile``, ``height H``, ``width W``, ``map``, then H rows of
W characters. ``.`` and ``G`` are passable ground, ``@``, ``O`` and ``T`` are out of bounds or
trees (blocked), ``S`` is swamp (passable). ``W`` is water, which is passable only from other
water; qroute has no such cells, so it refuses ``W`` unless the user says what it means. The same
goes for characters outside the standard set. The rows come back in qroute's grid characters:
``.`` for floor, ``#`` for blocked.
"""

from __future__ import annotations

import numpy as np

from qroute.errors import LayoutError, shown
from qroute.layouts.grid import MAX_CELLS

STANDARD_LEGEND = {".": "floor", "G": "floor", "S": "floor", "@": "blocked", "O": "blocked", "T": "blocked"}
_HEADER = ("type", "height", "width", "map")


def parse_movingai(text: str, path: str, legend: dict[str, str], from_layout: str | None = None) -> list[str]:
    """The map's rows as ``.``/``#`` strings; ``legend`` overrides or extends the standard meanings.

    ``from_layout``: the YAML layout that names this map, whose ``passable:``/``blocked:`` keys are
    then the way to say what a character means (rather than the command-line options)."""
    meaning = {**STANDARD_LEGEND, **legend}
    lines = [line.removesuffix("\r") for line in text.split("\n")]  # \f or \x85 in a row is a character, not a line end
    if lines[-1] == "":
        lines.pop()  # the newline that ends the last line
    fields: dict[str, str] = {}
    for number, key in enumerate(_HEADER, start=1):
        if number > len(lines):
            raise LayoutError(f"{path}:{number}: the MovingAI header ends early: expected a '{key}' line")
        parts = lines[number - 1].split()
        if not parts or parts[0] != key or (key == "map") != (len(parts) == 1) or len(parts) > 2:
            expected = "map" if key == "map" else f"{key} <value>"
            raise LayoutError(f"{path}:{number}: expected the MovingAI header line '{expected}', got {shown(lines[number - 1].strip())}")
        if key != "map":
            fields[key] = parts[1]
    if fields["type"] != "octile":
        raise LayoutError(f"{path}:1: map type {shown(fields['type'])} is not supported (only 'octile')")
    size = {}
    for number, key in ((2, "height"), (3, "width")):
        try:
            size[key] = int(fields[key])
        except ValueError:
            raise LayoutError(f"{path}:{number}: {key} must be a whole number, got {shown(fields[key])}") from None
        if size[key] <= 0:
            raise LayoutError(f"{path}:{number}: {key} must be positive, got {size[key]}")
    height, width = size["height"], size["width"]
    if height * width > MAX_CELLS:
        raise LayoutError(
            f"{path}:2: the map has {height:,} x {width:,} = {height * width:,} cells, more than the {MAX_CELLS:,} qroute reads"
        )
    body = lines[4:]
    while body and not body[-1].strip():
        body.pop()
    if len(body) != height:
        rows = "1 row" if len(body) == 1 else f"{len(body)} rows"
        where = 4 + min(len(body), height + 1)  # the first row too many, or the last row there is
        raise LayoutError(f"{path}:{where}: the header says height {height}, but the map has {rows}")
    for r, row in enumerate(body):
        if len(row.rstrip("\r")) != width:
            raise LayoutError(f"{path}:{r + 5}: map row {r} has {len(row.rstrip(chr(13)))} cells, the header says width {width}")
    return _translate([row.rstrip("\r") for row in body], meaning, path, from_layout)


def _translate(body: list[str], meaning: dict[str, str], path: str, from_layout: str | None) -> list[str]:
    """The rows in qroute's characters, through a lookup table over all cells at once."""
    height, width = len(body), len(body[0])
    text = "".join(body)
    codes = np.frombuffer(text.encode("utf-32-le"), dtype=np.uint32).reshape(height, width)
    kinds = np.zeros(max(int(codes.max()), max(map(ord, meaning), default=0)) + 1, dtype=np.uint8)
    for char, kind in meaning.items():
        kinds[ord(char)] = 1 if kind == "floor" else 2
    cell_kinds = kinds[codes]
    if not cell_kinds.all():
        r, c = (int(v) for v in np.unravel_index(int(np.argmin(cell_kinds)), cell_kinds.shape))
        char = body[r][c]
        what = "water, passable only from water," if char == "W" else "not a standard MovingAI character and"
        raise LayoutError(
            f"{path}:{r + 5}: map character {shown(char)} at row {r}, column {c} is {what} has no meaning here; "
            + (
                "remove it from the map"
                if not char.isprintable() or char.isspace()
                else f"say what it means with 'passable: {char}' or 'blocked: {char}' in {from_layout}"
                if from_layout
                else f"say what it means with --passable {char} or --blocked {char}"
            )
        )
    drawn = np.frombuffer(b".#", dtype=np.uint8)[cell_kinds - 1]
    return [row.tobytes().decode("ascii") for row in drawn]
