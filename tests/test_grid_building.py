"""Building grids with numpy: the CSR move order models depend on (by origin location, then north,
east, south, west), checked against a plain cell-by-cell construction written here; the model's
rebuild of its layout without importing yaml; grid character checks.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import LAYOUTS, ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from qroute.errors import LayoutError
from qroute.layouts.layout import build_layout, estimate, load_layout

STEPS = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}
ARROWS = {"^": "N", ">": "E", "v": "S", "<": "W"}


def reference_csr(rows: list[str]):
    """The README's grid rules, one cell at a time: floor cells numbered row by row; the moves of
    each in the order N, E, S, W; an arrow cell left only in its arrow's direction."""
    number = {}
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char not in "#@":
                number[(r, c)] = len(number)
    indptr, targets = [0], []
    for r, c in number:
        char = rows[r][c]
        for name, (dr, dc) in STEPS.items():
            if char in ARROWS and ARROWS[char] != name:
                continue
            if (r + dr, c + dc) in number:
                targets.append(number[(r + dr, c + dc)])
        indptr.append(len(targets))
    return list(number), indptr, targets


def grids(max_side: int = 9):
    return st.integers(1, max_side).flatmap(
        lambda width: st.lists(st.text(alphabet=".#@<>^v", min_size=width, max_size=width), min_size=1, max_size=max_side)
    )


@settings(max_examples=300, deadline=None)
@given(rows=grids())
def test_moves_are_in_the_order_models_store_them(rows):
    cells, indptr, targets = reference_csr(rows)
    try:
        layout = build_layout({"grid": rows})
    except LayoutError as exc:
        assert not targets, exc  # refused only when there is nothing to learn (or no floor at all)
        return
    assert layout.indptr.tolist() == indptr
    assert layout.targets.tolist() == targets
    assert layout.targets.dtype == np.int32 and layout.indptr.dtype == np.int64
    assert layout.distances.tolist() == [1.0] * len(targets)
    assert [tuple(cell) for cell in layout.grid.location_cell.tolist()] == cells
    assert layout.names == tuple(f"r{r}c{c}" for r, c in cells)
    for loc, (r, c) in enumerate(cells):
        assert layout.grid.cell_location[r, c] == loc
    assert (layout.grid.cell_location >= 0).sum() == len(cells)
    size = estimate({"grid": rows})
    assert (size.locations, size.moves) == (layout.size, layout.move_count)


def test_shipped_grids_match_the_cell_by_cell_construction():
    for path in (LAYOUTS / "small-warehouse.yaml", LAYOUTS / "large-warehouse.yaml", LAYOUTS / "cross-dock.map"):
        layout = load_layout(path)
        cells, indptr, targets = reference_csr(list(layout.grid.rows))
        assert layout.indptr.tolist() == indptr and layout.targets.tolist() == targets, path


@pytest.mark.parametrize("row, char, column", [("..é.", "é", 2), ("...\t", "\\t", 3), ("x...", "x", 0), ("..\u2028.", "\\u2028", 2)])
def test_unknown_grid_characters_are_named_where_they_are(row, char, column, write_layout):
    path = write_layout(f"grid:\n  - '....'\n  - \"{row}\"\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == (
        f"{path}:3: unknown grid character '{char}' at row 1, column {column} "
        "(use . for floor, # or @ for blocked, > < ^ v for one-way floor)"
    )


def test_a_model_load_rebuilds_its_layout_without_yaml():
    """Start-up time: rebuilding a layout from its stored spec never imports yaml."""
    spec = load_layout(LAYOUTS / "small-warehouse.yaml").spec
    code = (
        "import json, sys\n"
        "import qroute.model.trained, qroute.cli\n"
        "from qroute.layouts.layout import build_layout\n"
        f"layout = build_layout(json.loads({__import__('json').dumps(spec)!r}))\n"
        "assert layout.names[layout.index('r0c11')] == 'Packing'\n"
        "print('yaml' in sys.modules)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60, env=dict(os.environ, PYTHONPATH=str(ROOT))
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "False\n", "")


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"grid": "...."}, "<layout>: the layout spec is malformed: 'grid' is not a list of text rows"),
        (
            {"grid": ["..."], "stations": {"A": [0, True]}},
            "<layout>: the layout spec is malformed: 'stations' is not a mapping of names to [row, column]",
        ),
        (
            {"locations": ["A", "B"], "adjacency": {"A": {"B": -1}}},
            "<layout>: the layout spec is malformed: 'adjacency' is not a mapping of locations to neighbours",
        ),
        (
            {"locations": ["A", "B"], "adjacency": {"A": {"B": None}}, "priorities": {"A": 10**400}},
            "<layout>: the layout spec is malformed: 'priorities' is not a mapping of names to numbers",
        ),
        (
            {"locations": ["A", "B"], "adjacency": {"A": {"B": None}}, "rewards": {"goal": "x"}},
            "<layout>: the layout spec is malformed: 'rewards' is not a mapping of the reward keys to numbers",
        ),
        (
            {"locations": ["A", "B"], "adjacency": {"A": {"B": None}}, "stations": {}},
            "<layout>: the layout spec is malformed: unknown key 'stations'",
        ),
        ({"locations": "AB"}, "<layout>: the layout spec is malformed: 'locations' is not a list of names"),
        (["A"], "the layout spec is not a mapping"),
    ],
)
def test_a_malformed_spec_from_a_model_file_is_a_layout_error(spec, message):
    with pytest.raises(LayoutError) as err:
        build_layout(spec)
    assert str(err.value) == message
