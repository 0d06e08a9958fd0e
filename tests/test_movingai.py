"""MovingAI `.map` files: the shipped cross-dock map, the header and body checks, the character
legend with --passable/--blocked, and real maps nobody on the project drew (/work/shared/maps).

Shortest routes are checked against networkx breadth-first search on a graph built here from the
raw map text, so the oracle shares no code with qroute's map reader.
"""

from __future__ import annotations

import random
from pathlib import Path

import networkx as nx
import pytest
from helpers import GUITAR, LAYOUTS, assert_clean_error, assert_layout_refused, assert_routes_are_shortest

from qroute.errors import LayoutError
from qroute.layouts.layout import load_layout

CROSS_DOCK = LAYOUTS / "cross-dock.map"
SHARED_MAPS = Path(__file__).resolve().parents[2] / "shared" / "maps"  # shared/ lies beside the checkout
DEN312D = SHARED_MAPS / "den312d.map"
WAREHOUSE_BIG = SHARED_MAPS / "mapd-warehouse-big.map"
STANDARD = ".GS@OT"
STANDARD_FLOOR = ".GS"

needs_shared_maps = pytest.mark.skipif(not (DEN312D.is_file() and WAREHOUSE_BIG.is_file()), reason="/work/shared/maps not present")


def map_rows(path: Path) -> list[str]:
    """The map's rows, read as plain text: everything after the four header lines."""
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[3] == "map"
    return [line for line in lines[4:] if line.strip()]


def map_graph(rows: list[str], floor: str) -> nx.DiGraph:
    """4-neighbour moves between cells whose character is in ``floor``; cells named r<r>c<c>."""
    graph = nx.DiGraph()
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char in floor:
                graph.add_node(f"r{r}c{c}")
                for dr, dc in ((-1, 0), (0, 1), (1, 0), (0, -1)):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < len(rows) and 0 <= cc < len(rows[rr]) and rows[rr][cc] in floor:
                        graph.add_edge(f"r{r}c{c}", f"r{rr}c{cc}")
    return graph


def sample_goals(graph: nx.DiGraph, count: int, seed: int) -> list[str]:
    return random.Random(seed).sample(sorted(graph.nodes), count)


def train_goals(run, path, goals, model, *extra):
    args = ["train", path, "--model", model, *extra]
    for goal in goals:
        args += ["--goal", goal]
    result = run(args)
    assert result.exit_code == 0, result.stderr
    return result


@pytest.fixture
def write_map(tmp_path):
    def write(text: str, name: str = "test.map") -> Path:
        path = tmp_path / name
        path.write_bytes(text.encode("utf-8"))
        return path

    return write


def header(height: int, width: int) -> str:
    return f"type octile\nheight {height}\nwidth {width}\nmap\n"


# ----------------------------------------------------------------------------------------------
# The shipped map


def test_cross_dock_loads_with_its_size():
    rows = map_rows(CROSS_DOCK)
    layout = load_layout(CROSS_DOCK)
    assert layout.name == "cross-dock"
    assert layout.grid.shape == (24, 48) == (len(rows), len(rows[0]))
    floor = sum(row.count(".") + row.count("G") for row in rows)
    assert layout.size == floor == 768
    assert set(layout.names) == set(map_graph(rows, STANDARD_FLOOR).nodes)
    assert "r11c10" in layout.names  # a 'G' cell is floor
    for r, c in ((0, 0), (3, 4), (11, 2)):  # 'T', '@', 'O' are blocked
        assert rows[r][c] in "T@O" and f"r{r}c{c}" not in layout.names


def test_cross_dock_trains_to_shortest_routes_on_15_goals(run, tmp_path):
    graph = map_graph(map_rows(CROSS_DOCK), STANDARD_FLOOR)
    goals = sample_goals(graph, 15, seed=1)
    model = tmp_path / "cross-dock.npz"
    result = train_goals(run, CROSS_DOCK, goals, model)
    assert result.stderr.startswith("training 'cross-dock': 768 locations, 15 goals,")
    pairs = assert_routes_are_shortest(run, model, graph, goals)
    assert pairs == 15 * 767
    assert f"shortest routes: {pairs:,} of {pairs:,} trained pairs (100.0%) follow a shortest route (hops)" in result.stderr


# ----------------------------------------------------------------------------------------------
# Header and body checks, each with its line number

GOOD = header(2, 3) + "...\n.@.\n"

MAP_ERRORS = {
    "missing-type": ("height 2\nwidth 3\nmap\n...\n.@.\n", "{path}:1: expected the MovingAI header line 'type <value>', got 'height 2'"),
    "misspelt-type": (
        GOOD.replace("type octile", "typ octile"),
        "{path}:1: expected the MovingAI header line 'type <value>', got 'typ octile'",
    ),
    "type-without-value": (GOOD.replace("type octile", "type"), "{path}:1: expected the MovingAI header line 'type <value>', got 'type'"),
    "misspelt-height": (
        GOOD.replace("height 2", "hieght 2"),
        "{path}:2: expected the MovingAI header line 'height <value>', got 'hieght 2'",
    ),
    "missing-height": (
        "type octile\nwidth 3\nmap\n...\n.@.\n",
        "{path}:2: expected the MovingAI header line 'height <value>', got 'width 3'",
    ),
    "height-two-values": (
        GOOD.replace("height 2", "height 2 3"),
        "{path}:2: expected the MovingAI header line 'height <value>', got 'height 2 3'",
    ),
    "misspelt-width": (GOOD.replace("width 3", "widht 3"), "{path}:3: expected the MovingAI header line 'width <value>', got 'widht 3'"),
    "missing-width": ("type octile\nheight 2\nmap\n...\n.@.\n", "{path}:3: expected the MovingAI header line 'width <value>', got 'map'"),
    "misspelt-map": (GOOD.replace("map\n", "mapp\n"), "{path}:4: expected the MovingAI header line 'map', got 'mapp'"),
    "map-with-value": (GOOD.replace("map\n", "map 2\n"), "{path}:4: expected the MovingAI header line 'map', got 'map 2'"),
    "missing-map": ("type octile\nheight 2\nwidth 3\n...\n.@.\n", "{path}:4: expected the MovingAI header line 'map', got '...'"),
    "height-not-a-number": (GOOD.replace("height 2", "height two"), "{path}:2: height must be a whole number, got 'two'"),
    "width-not-whole": (GOOD.replace("width 3", "width 3.5"), "{path}:3: width must be a whole number, got '3.5'"),
    "height-zero": (GOOD.replace("height 2", "height 0"), "{path}:2: height must be positive, got 0"),
    "width-negative": (GOOD.replace("width 3", "width -3"), "{path}:3: width must be positive, got -3"),
    "type-not-octile": (GOOD.replace("octile", "grid"), "{path}:1: map type 'grid' is not supported (only 'octile')"),
    "row-too-short": (header(2, 3) + "...\n.@\n", "{path}:6: map row 1 has 2 cells, the header says width 3"),
    "row-too-long": (header(2, 3) + "....\n.@.\n", "{path}:5: map row 0 has 4 cells, the header says width 3"),
    "ends-after-type": ("type octile\n", "{path}:2: the MovingAI header ends early: expected a 'height' line"),
    "ends-after-height": ("type octile\nheight 2\n", "{path}:3: the MovingAI header ends early: expected a 'width' line"),
    "ends-before-map": ("type octile\nheight 2\nwidth 3\n", "{path}:4: the MovingAI header ends early: expected a 'map' line"),
    "empty-file": ("", "{path}:1: the MovingAI header ends early: expected a 'type' line"),
    "water": (
        header(2, 3) + "...\n.W.\n",
        "{path}:6: map character 'W' at row 1, column 1 is water, passable only from water, has no meaning here; "
        "say what it means with --passable W or --blocked W",
    ),
    "unknown-character": (
        header(3, 4) + "....\n....\n..@x\n",
        "{path}:7: map character 'x' at row 2, column 3 is not a standard MovingAI character and has no meaning here; "
        "say what it means with --passable x or --blocked x",
    ),
    "hash-is-not-movingai": (
        header(1, 3) + ".#.\n",
        "{path}:5: map character '#' at row 0, column 1 is not a standard MovingAI character and has no meaning here; "
        "say what it means with --passable # or --blocked #",
    ),
}


@pytest.mark.parametrize("name", list(MAP_ERRORS))
def test_map_error_names_its_line(name, run, write_map, model_path):
    text, message = MAP_ERRORS[name]
    path = write_map(text)
    assert_layout_refused(run, path, message.format(path=path), model_path)


@pytest.mark.parametrize("rows, found", [("...\n.@.\n...\n", "3 rows"), ("...\n", "1 row")], ids=["more-rows", "fewer-rows"])
def test_row_count_disagreeing_with_height_is_refused(rows, found, write_map, run):
    path = write_map(header(2, 3) + rows)
    result = run(["train", path])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert f"the header says height 2, but the map has {found}" in result.stderr


@pytest.mark.parametrize("rows", ["...\n.@.\n...\n", "...\n"], ids=["more-rows", "fewer-rows"])
def test_row_count_disagreeing_with_height_names_a_line(rows, write_map):
    path = write_map(header(2, 3) + rows)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    prefix, _, rest = str(err.value).partition(": ")
    assert prefix.startswith(f"{path}:") and prefix[len(f"{path}:") :].isdigit(), str(err.value)


def test_windows_line_ends_and_trailing_blank_lines_are_fine(write_map):
    plain = load_layout(write_map(GOOD, "plain.map"))
    crlf = load_layout(write_map(GOOD.replace("\n", "\r\n") + "\r\n\r\n", "crlf.map"))
    assert plain.names == crlf.names == ("r0c0", "r0c1", "r0c2", "r1c0", "r1c2")
    assert plain.grid.rows == crlf.grid.rows == ("...", ".#.")


# ----------------------------------------------------------------------------------------------
# What the characters mean, and --passable / --blocked


def test_standard_characters(write_map):
    layout = load_layout(write_map(header(2, 6) + ".GS@OT\nTO@SG.\n"))
    assert layout.names == ("r0c0", "r0c1", "r0c2", "r1c3", "r1c4", "r1c5")
    assert layout.grid.rows == ("...###", "###...")


def test_swamp_is_floor_by_default(run, write_map, model_path):
    path = write_map(header(3, 3) + ".@.\nS@.\nSSS\n")
    assert run(["train", path]).exit_code == 0
    result = run(["route", "r0c0", "r0c2"])
    assert (result.exit_code, result.stdout) == (0, "r0c0 → r1c0 → r2c0 → r2c1 → r2c2 → r1c2 → r0c2\n")


WATER_MAP = header(3, 3) + ".W.\n.@.\n...\n"


def test_water_can_be_declared_passable(run, write_map, model_path):
    path = write_map(WATER_MAP)
    result = run(["train", path, "--passable", "W"])
    assert result.exit_code == 0, result.stderr
    assert result.stderr.startswith("training 'test': 8 locations, 8 goals,")
    assert run(["route", "r0c0", "r0c2"]).stdout == "r0c0 → r0c1 → r0c2\n"


def test_water_can_be_declared_blocked(run, write_map, model_path):
    path = write_map(WATER_MAP)
    result = run(["train", path, "--blocked", "W"])
    assert result.exit_code == 0, result.stderr
    assert result.stderr.startswith("training 'test': 7 locations, 7 goals,")
    assert run(["route", "r0c0", "r0c2"]).stdout == "r0c0 → r1c0 → r2c0 → r2c1 → r2c2 → r1c2 → r0c2\n"


def test_unknown_character_can_be_declared(run, write_map, model_path):
    path = write_map(header(1, 3) + ".x.\n")
    assert run(["train", path]).exit_code == 2
    assert run(["train", path, "--passable", "x"]).exit_code == 0
    assert run(["route", "r0c0", "r0c2"]).stdout == "r0c0 → r0c1 → r0c2\n"


def test_passable_and_blocked_override_standard_characters(run, write_map, model_path):
    path = write_map(header(3, 3) + "GT.\n.@.\n...\n")
    opened = run(["train", path, "--passable", "T"])
    assert opened.exit_code == 0, opened.stderr
    assert opened.stderr.startswith("training 'test': 8 locations,")
    assert run(["route", "r0c0", "r0c2"]).stdout == "r0c0 → r0c1 → r0c2\n"
    closed = run(["train", path, "--blocked", "G"])
    assert closed.exit_code == 0, closed.stderr
    assert closed.stderr.startswith("training 'test': 6 locations,")
    gone = run(["route", "r0c0", "r0c2"])  # the G cell is no longer a location
    assert (gone.exit_code, gone.stdout) == (2, "")
    assert_clean_error(gone, 2, "location 'r0c0' in layout 'test' is blocked (shelving)")


def test_several_characters_in_one_option(run, write_map, model_path):
    path = write_map(header(2, 4) + "NS.W\n....\n")
    assert run(["train", path, "--passable", "NSW"]).stderr.startswith("training 'test': 8 locations,")
    assert run(["train", path, "--blocked", "NSW"]).stderr.startswith("training 'test': 5 locations,")


def test_character_both_passable_and_blocked_is_refused(run, write_map, model_path):
    path = write_map(WATER_MAP)
    result = run(["train", path, "--passable", "W", "--blocked", "W"])
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and "W" in result.stderr
    assert not model_path.exists()


@pytest.mark.parametrize("option", ["--passable", "--blocked"])
@pytest.mark.parametrize("layout", ["guitar", "grid"])
def test_passable_and_blocked_refused_for_yaml_layouts(option, layout, run, write_layout, model_path):
    path = GUITAR if layout == "guitar" else write_layout("grid: |\n  ..\n")
    assert_clean_error(run(["train", path, option, "W"]), 2, f"{path}: --passable and --blocked apply to MovingAI .map files only")
    assert not model_path.exists()


# ----------------------------------------------------------------------------------------------
# Real maps nobody on the project drew


@needs_shared_maps
def test_den312d_loads():
    rows = map_rows(DEN312D)
    assert set("".join(rows)) == {".", "@"}
    layout = load_layout(DEN312D)
    assert layout.name == "den312d"
    assert layout.grid.shape == (81, 65) == (len(rows), len(rows[0]))
    assert layout.size == sum(row.count(".") for row in rows)
    assert set(layout.names) == set(map_graph(rows, ".").nodes)


@needs_shared_maps
def test_den312d_trained_routes_are_shortest(run, tmp_path):
    rows = map_rows(DEN312D)
    graph = map_graph(rows, ".")
    goals = sample_goals(graph, 10, seed=312)
    model = tmp_path / "den312d.npz"
    floor = sum(row.count(".") for row in rows)
    result = train_goals(run, DEN312D, goals, model)
    assert result.stderr.startswith(f"training 'den312d': {floor:,} locations, 10 goals,")
    pairs = assert_routes_are_shortest(run, model, graph, goals)
    assert pairs > 0
    assert f"shortest routes: {pairs:,} of {pairs:,} trained pairs (100.0%)" in result.stderr


def first_nonstandard(path: Path) -> tuple[int, int, int, str]:
    """(line number, row, column, character) of the first character outside the standard set."""
    lines = path.read_text(encoding="utf-8").splitlines()
    for r, row in enumerate(lines[4:]):
        for c, char in enumerate(row):
            if char not in STANDARD:
                return r + 5, r, c, char
    raise AssertionError("no non-standard character")


@needs_shared_maps
def test_warehouse_big_refused_naming_its_first_unknown_character(run, model_path):
    line, row, column, char = first_nonstandard(WAREHOUSE_BIG)
    assert char == "N"
    assert_clean_error(
        run(["train", WAREHOUSE_BIG]),
        2,
        f"{WAREHOUSE_BIG}:{line}: map character 'N' at row {row}, column {column} is not a standard MovingAI character "
        "and has no meaning here; say what it means with --passable N or --blocked N",
    )
    assert not model_path.exists()


@needs_shared_maps
@pytest.mark.parametrize("option, floor", [("--blocked", "."), ("--passable", ".NS")])
def test_warehouse_big_with_shelf_characters_declared(option, floor, run, tmp_path):
    rows = map_rows(WAREHOUSE_BIG)
    graph = map_graph(rows, floor)
    layout = load_layout(WAREHOUSE_BIG, {c: "floor" if option == "--passable" else "blocked" for c in "NS"})
    assert layout.grid.shape == (28, 137)
    assert layout.size == sum(row.count(ch) for row in rows for ch in floor) == graph.number_of_nodes()
    goals = sample_goals(graph, 3, seed=28)
    model = tmp_path / "warehouse.npz"
    result = train_goals(run, WAREHOUSE_BIG, goals, model, option, "NS")
    assert result.stderr.startswith(f"training 'mapd-warehouse-big': {layout.size:,} locations, 3 goals,")
    pairs = assert_routes_are_shortest(run, model, graph, goals)
    assert f"shortest routes: {pairs:,} of {pairs:,} trained pairs (100.0%)" in result.stderr


# ----------------------------------------------------------------------------------------------
# Only '\n' ends a map line: other line breaks are characters, reported where they are


@pytest.mark.parametrize("char, shown_char", [("\x85", "\\x85"), ("\f", "\\x0c"), ("\u2028", "\\u2028")])
def test_a_line_break_character_inside_a_row_is_a_character(char, shown_char, write_map):
    path = write_map(header(2, 3) + f".{char}.\n...\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == (
        f"{path}:5: map character '{shown_char}' at row 0, column 1 is not a standard MovingAI "
        "character and has no meaning here; remove it from the map"
    )


def test_a_map_of_more_cells_than_qroute_reads_is_refused_from_its_header(write_map):
    path = write_map(header(5000, 4000) + "...\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}:2: the map has 5,000 x 4,000 = 20,000,000 cells, more than the 16,777,216 qroute reads"
