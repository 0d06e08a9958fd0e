"""Grid layouts: drawn grids and `map:` files in YAML, stations, and the mistakes a grid layout can
hold (pictures: test_grid_pictures.py; the memory refusal: test_memory_refusal.py).

Shortest routes are checked against networkx breadth-first search on a graph built here, straight
from the drawn rows, so the oracle shares no code with qroute's grid reader.
"""

from __future__ import annotations

import json

import networkx as nx
import pytest
import yaml
from helpers import LAYOUTS, assert_clean_error, assert_layout_refused, assert_routes_are_shortest

from qroute.errors import LayoutError, UnknownLocationError
from qroute.layouts.layout import load_layout

ARROW_STEP = {"^": (-1, 0), ">": (0, 1), "v": (1, 0), "<": (0, -1)}
FOUR_STEPS = ((-1, 0), (0, 1), (1, 0), (0, -1))


def moves_of(layout) -> set[tuple[str, str]]:
    """The layout's directed moves as (from, to) cell-name pairs, read from its CSR arrays (cell
    names even where a station names the cell: the oracles here know cells only)."""
    names = [f"r{r}c{c}" for r, c in layout.grid.location_cell.tolist()]
    return {(names[s], names[int(layout.targets[m])]) for s in range(layout.size) for m in layout.moves_from(s)}


def grid_graph(rows: list[str], floor: str = ".<>^v") -> nx.DiGraph:
    """The README's grid rules, written independently: 4-neighbour moves between floor cells; an
    arrow cell is left only in its arrow's direction."""
    graph = nx.DiGraph()
    height = len(rows)
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char in floor:
                graph.add_node(f"r{r}c{c}")
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char not in floor:
                continue
            for dr, dc in [ARROW_STEP[char]] if char in ARROW_STEP else FOUR_STEPS:
                rr, cc = r + dr, c + dc
                if 0 <= rr < height and 0 <= cc < len(rows[rr]) and rows[rr][cc] in floor:
                    graph.add_edge(f"r{r}c{c}", f"r{rr}c{cc}")
    return graph


def yaml_grid_rows(path) -> list[str]:
    """The rows of a `grid: |` block, read as plain text (not through qroute)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("grid:")) + 1
    rows = []
    for line in lines[start:]:
        if not line.startswith("  "):
            break
        rows.append(line.strip())
    return rows


def train_ok(run, *args):
    result = run(["train", *args])
    assert result.exit_code == 0, result.stderr
    return result


# ----------------------------------------------------------------------------------------------
# Reading a drawn grid

ARROWS_BLOCK = """
    name: arrows
    grid: |
      .>.@
      ^#v.
      .<..
"""

ARROWS_LIST = """
    name: arrows
    grid:
      - .>.@
      - ^#v.
      - .<..
"""

# Worked out by hand from the README: 4-neighbour moves between floor cells, '#' and '@' blocked,
# an arrow cell left only in the arrow's direction (entering it is unrestricted).
ARROWS_MOVES = {
    ("r0c0", "r0c1"),
    ("r0c0", "r1c0"),
    ("r0c1", "r0c2"),  # '>' leaves east only
    ("r0c2", "r0c1"),
    ("r0c2", "r1c2"),  # r0c3 is '@'
    ("r1c0", "r0c0"),  # '^' leaves north only
    ("r1c2", "r2c2"),  # 'v' leaves south only
    ("r1c3", "r1c2"),
    ("r1c3", "r2c3"),
    ("r2c0", "r1c0"),
    ("r2c0", "r2c1"),
    ("r2c1", "r2c0"),  # '<' leaves west only
    ("r2c2", "r1c2"),
    ("r2c2", "r2c1"),
    ("r2c2", "r2c3"),
    ("r2c3", "r1c3"),
    ("r2c3", "r2c2"),
}


@pytest.mark.parametrize("text", [ARROWS_BLOCK, ARROWS_LIST], ids=["block-scalar", "list-of-strings"])
def test_grid_cells_and_exact_moves(text, write_layout):
    layout = load_layout(write_layout(text))
    assert layout.name == "arrows"
    assert layout.names == ("r0c0", "r0c1", "r0c2", "r1c0", "r1c2", "r1c3", "r2c0", "r2c1", "r2c2", "r2c3")
    assert moves_of(layout) == ARROWS_MOVES
    assert layout.move_count == len(ARROWS_MOVES)


def test_block_scalar_and_list_of_strings_give_the_same_layout(write_layout):
    block = load_layout(write_layout(ARROWS_BLOCK, name="block.yaml"))
    listed = load_layout(write_layout(ARROWS_LIST, name="list.yaml"))
    assert block.names == listed.names
    assert moves_of(block) == moves_of(listed)
    assert block.grid.rows == listed.grid.rows == (".>.@", "^#v.", ".<..")


def test_cell_names_count_rows_and_columns_from_the_top_left(write_layout):
    rows = ["." * 13, ".#" * 6 + ".", "@" * 12 + ".", "." * 13]
    layout = load_layout(write_layout("grid:\n" + "".join(f"  - '{row}'\n" for row in rows)))
    assert layout.size == sum(row.count(".") for row in rows) == 13 + 7 + 1 + 13
    assert layout.names[0] == "r0c0" and layout.names[-1] == "r3c12"
    for r, c in ((3, 12), (1, 2), (2, 12), (0, 7)):
        loc = layout.index(f"r{r}c{c}")
        assert tuple(int(v) for v in layout.grid.location_cell[loc]) == (r, c)
        assert int(layout.grid.cell_location[r, c]) == loc
    with pytest.raises(UnknownLocationError):
        layout.index("r1c1")  # '#': a blocked cell is not a location
    with pytest.raises(UnknownLocationError):
        layout.index("r2c0")  # '@'


def test_moves_join_only_neighbouring_floor_cells(write_layout):
    path = write_layout("""
        grid: |
          ..#..
          .@.#.
          .....
    """)
    layout = load_layout(path)
    for s in range(layout.size):
        r, c = layout.grid.location_cell[s]
        for m in layout.moves_from(s):
            rr, cc = layout.grid.location_cell[int(layout.targets[m])]
            assert abs(int(rr) - int(r)) + abs(int(cc) - int(c)) == 1
    assert moves_of(layout) == {(a, b) for a, b in grid_graph(["..#..", ".@.#.", "....."]).edges}


def test_one_way_cell_facing_a_wall_cannot_be_left(run, write_layout, model_path):
    path = write_layout("""
        grid: |
          ..>
          ...
    """)
    layout = load_layout(path)
    assert {b for a, b in moves_of(layout) if a == "r0c2"} == set()
    assert ("r0c1", "r0c2") in moves_of(layout) and ("r1c2", "r0c2") in moves_of(layout)
    train_ok(run, path)
    into = run(["route", "r1c2", "r0c2"])
    assert (into.exit_code, into.stdout) == (0, "r1c2 → r0c2\n")
    out = run(["route", "r0c2", "r0c0"])
    assert_clean_error(out, 1, "no route from r0c2 to r0c0: r0c0 cannot be reached from r0c2 in this layout")


def test_one_way_aisle_routes_are_shortest_against_networkx(run, model_path):
    """The shipped small warehouse: every pair, its one-way aisle included."""
    path = LAYOUTS / "small-warehouse.yaml"
    graph = grid_graph(yaml_grid_rows(path))
    assert graph.number_of_nodes() == 48
    # Routes print a station's name for its cell (the stations as the file gives them, read here with PyYAML).
    stations = yaml.safe_load(path.read_text(encoding="utf-8"))["stations"]
    graph = nx.relabel_nodes(graph, {f"r{r}c{c}": name for name, (r, c) in stations.items()})
    assert {"Dock", "Packing", "Charger"} <= set(graph.nodes)
    result = train_ok(run, path)
    goals = sorted(graph.nodes)
    pairs = sum(len(nx.single_source_shortest_path_length(graph.reverse(), g)) - 1 for g in goals)
    assert f"shortest routes: {pairs:,} of {pairs:,} trained pairs (100.0%) follow a shortest route (hops)" in result.stderr
    assert assert_routes_are_shortest(run, model_path, graph, goals) == pairs
    # The aisle r3c0..r3c10 is '>': no route ever steps west out of it.
    westward = run(["route", "r3c10", "r3c0", "--format", "json"])
    assert westward.exit_code == 0
    stops = json.loads(westward.stdout)["route"]
    assert ("r3c10", "r3c9") not in set(zip(stops, stops[1:]))
    assert stops[1] != "r3c9"


# ----------------------------------------------------------------------------------------------
# Stations

CORRIDOR = """
    name: corridor
    grid: |
      .....
      ####.
      .....
    stations:
      Dock: [0, 0]
      Charger: [1, 4]
      Pack: [2, 0]
    priorities:
      Pack: 10
"""
DOCK_TO_PACK = "Dock → r0c1 → r0c2 → r0c3 → r0c4 → Charger → r2c4 → r2c3 → r2c2 → r2c1 → Pack"  # stations by name


def test_stations_as_train_goals_and_route_ends(run, write_layout):
    path = write_layout(CORRIDOR)
    result = train_ok(run, path, "--goal", "Pack", "--goal", "Dock", "--goal", "Charger")
    assert result.stderr.startswith("training 'corridor': 11 locations, 3 goals,")
    assert run(["route", "Dock", "Pack"]).stdout == DOCK_TO_PACK + "\n"
    assert run(["route", "Pack", "Dock"]).stdout == " → ".join(reversed(DOCK_TO_PACK.split(" → "))) + "\n"
    assert run(["route", "r0c2", "Charger"]).stdout == "r0c2 → r0c3 → r0c4 → Charger\n"
    assert run(["route", "r0c0", "r1c4"]).stdout == "Dock → r0c1 → r0c2 → r0c3 → r0c4 → Charger\n"  # cell names as input
    record = json.loads(run(["route", "Dock", "Charger", "--format", "json"]).stdout)
    assert record == {
        "start": "Dock",
        "goal": "Charger",
        "via": [],
        "route": ["Dock", "r0c1", "r0c2", "r0c3", "r0c4", "Charger"],
        "hops": 5,
        "distance": 5,
    }


def test_station_is_the_default_goal_when_it_has_the_top_priority(run, write_layout):
    path = write_layout(CORRIDOR)
    train_ok(run, path, "--goal", "Pack")
    result = run(["route", "Dock"])
    assert (result.exit_code, result.stdout) == (0, DOCK_TO_PACK + "\n")
    assert load_layout(path).names[load_layout(path).top_priority] == "Pack"


def test_stations_in_via_and_pairs(run, write_layout):
    path = write_layout(CORRIDOR)
    train_ok(run, path)
    via = run(["route", "r2c2", "Dock", "--via", "Charger"])
    assert via.stdout == "r2c2 → r2c3 → r2c4 → Charger → r0c4 → r0c3 → r0c2 → r0c1 → Dock\n"
    batch = run(["route", "--pairs", "-", "--format", "csv"], input="Dock\tCharger\nCharger Pack\n")
    assert batch.exit_code == 0
    assert batch.stdout == (
        "start,goal,via,hops,distance,route,error\n"
        "Dock,Charger,,5,5,Dock>r0c1>r0c2>r0c3>r0c4>Charger,\n"
        "Charger,Pack,,5,5,Charger>r2c4>r2c3>r2c2>r2c1>Pack,\n"
    )


def test_station_names_in_show_commands(run, write_layout):
    path = write_layout(CORRIDOR)
    train_ok(run, path, "--goal", "Pack")
    by_station = run(["show-policy", "--goal", "Pack", "--format", "csv"])
    by_cell = run(["show-policy", "--goal", "r2c0", "--format", "csv"])
    assert by_station.exit_code == 0 and by_station.stdout == by_cell.stdout
    assert by_station.stdout.splitlines()[:3] == ["location,next", "Dock,r0c1", "r0c1,r0c2"]
    qtable = run(["show-qtable", "--goal", "Pack", "--format", "csv"])
    assert qtable.exit_code == 0
    assert {line.split(",")[0] for line in qtable.stdout.splitlines()[1:]} == {"Pack"}
    rewards = run(["show-rewards", "--layout", path, "--goal", "Charger", "--format", "csv"])
    assert rewards.exit_code == 0
    assert {line.split(",")[0] for line in rewards.stdout.splitlines()[1:]} == {"Charger"}


def test_misspelt_station_suggests_the_station(run, write_layout, model_path):
    path = write_layout(CORRIDOR)
    assert_clean_error(run(["train", path, "--goal", "Pak"]), 2, "unknown location 'Pak' in layout 'corridor'; did you mean Pack?")
    assert not model_path.exists()


def test_priority_naming_a_cell_is_the_default_goal(run, write_layout):
    path = write_layout("""
        name: corridor
        grid: |
          .....
          ####.
          .....
        stations:
          Dock: [0, 0]
        priorities:
          Dock: 3
          r2c0: 7
    """)
    layout = load_layout(path)
    assert layout.priorities == {layout.index("r0c0"): 3.0, layout.index("r2c0"): 7.0}
    train_ok(run, path)
    assert run(["route", "r0c3"]).stdout == "r0c3 → r0c4 → r1c4 → r2c4 → r2c3 → r2c2 → r2c1 → r2c0\n"


# ----------------------------------------------------------------------------------------------
# Mistakes in a grid layout: file:line and what is wrong

GRID_ERRORS = {
    "ragged-block-row": (
        "name: g\ngrid: |\n  ....\n  ....\n  ...\n",
        "{path}:5: grid row 2 has 3 cells, row 0 has 4: every row must be as wide",
    ),
    "ragged-list-row": (
        "grid:\n  - '...'\n  - '..'\n",
        "{path}:3: grid row 1 has 2 cells, row 0 has 3: every row must be as wide",
    ),
    "unknown-character-block": (
        "grid: |\n  ....\n  ....\n  ...x\n",
        "{path}:4: unknown grid character 'x' at row 2, column 3 (use . for floor, # or @ for blocked, > < ^ v for one-way floor)",
    ),
    "unknown-character-list": (
        "name: g\ngrid:\n  - '....'\n  - '.O..'\n",
        "{path}:4: unknown grid character 'O' at row 1, column 1 (use . for floor, # or @ for blocked, > < ^ v for one-way floor)",
    ),
    "station-outside": (
        "grid: |\n  ...\n  ...\nstations:\n  Dock: [0, 0]\n  Pack: [2, 1]\n",
        "{path}:6: station 'Pack' at [2, 1] is outside the 2 x 3 grid",
    ),
    "station-negative": (
        "grid: |\n  ...\nstations:\n  Dock: [0, -1]\n",
        "{path}:4: station 'Dock' at [0, -1] is outside the 1 x 3 grid",
    ),
    "station-on-hash": (
        "grid: |\n  .#.\nstations:\n  Dock: [0, 1]\n",
        "{path}:4: station 'Dock' at [0, 1] is on a blocked cell",
    ),
    "station-on-at": (
        "grid: |\n  ..\n  @.\nstations:\n  Dock: [1, 0]\n",
        "{path}:5: station 'Dock' at [1, 0] is on a blocked cell",
    ),
    "station-named-like-a-cell": (
        "grid: |\n  ...\nstations:\n  r0c2: [0, 0]\n",
        "{path}:4: station name 'r0c2' has the form of a cell name (r<row>c<column>); choose another name",
    ),
    "station-named-like-a-blocked-cell": (
        "grid: |\n  .#.\nstations:\n  r0c1: [0, 0]\n",
        "{path}:4: station name 'r0c1' has the form of a cell name (r<row>c<column>); choose another name",
    ),
    "station-not-a-pair": (
        "grid: |\n  ...\nstations:\n  Dock: [0]\n",
        "{path}:4: station 'Dock' must be [row, column] as two whole numbers",
    ),
    "adjacency": (
        "grid: |\n  ..\nadjacency:\n  r0c0: [r0c1]\n",
        "{path}:3: 'adjacency' does not apply to a grid layout: its moves are the floor cells' neighbours (draw one-way cells with > < ^ v)",
    ),
    "one_way": (
        "grid: |\n  ..\none_way:\n  r0c0: [r0c1]\n",
        "{path}:3: 'one_way' does not apply to a grid layout: its moves are the floor cells' neighbours (draw one-way cells with > < ^ v)",
    ),
    "no-floor": (
        "name: g\ngrid: |\n  ##\n  @#\n",
        "{path}:3: the grid has no floor cell",
    ),
    "grid-and-map": (
        "grid: |\n  ..\nmap: other.map\n",
        "{path}:3: give either 'grid' or 'map', not both",
    ),
    "priority-on-blocked-cell": (
        "grid: |\n  .#\npriorities:\n  r0c1: 5\n",
        "{path}:4: a priority names 'r0c1', a cell that is blocked (shelving)",
    ),
    "passable-with-drawn-grid": (
        "grid: |\n  ..\npassable: X\n",
        "{path}:3: 'passable' applies to a 'map:' file, not to a drawn 'grid'",
    ),
    "grid-not-rows": (
        "grid: 5\n",
        "{path}:1: 'grid' must be text rows (a block of lines, or a list of strings)",
    ),
    "empty-grid": (
        "grid: ''\n",
        "{path}:1: 'grid' is empty",
    ),
}


@pytest.mark.parametrize("name", list(GRID_ERRORS))
def test_grid_layout_error_names_file_and_line(name, run, write_layout, model_path):
    text, message = GRID_ERRORS[name]
    path = write_layout(text)
    assert_layout_refused(run, path, message.format(path=path), model_path)


def test_locations_in_a_grid_layout_is_refused_with_its_line(write_layout):
    path = write_layout("name: g\ngrid: |\n  ..\nlocations: [A, B]\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value).startswith(f"{path}:4: 'locations' does not apply to a grid layout")


def test_locations_in_a_grid_layout_hint_is_about_naming_cells(write_layout):
    path = write_layout("name: g\ngrid: |\n  ..\nlocations: [A, B]\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert "one-way" not in str(err.value)
    assert "stations" in str(err.value) or "r<r>c<c>" in str(err.value) or "r0c0" in str(err.value)


# ----------------------------------------------------------------------------------------------
# `map: FILE.map` in a YAML layout

CORRIDOR_MAP = "type octile\nheight 3\nwidth 4\nmap\n.NW.\n.S@.\n.W..\n"
CORRIDOR_MAP_YAML = """
    name: mapped
    map: corridor.map
    passable: W
    blocked: NS
    stations:
      Dock: [0, 0]
      Pack: [0, 2]
    priorities:
      Pack: 5
"""


@pytest.fixture
def mapped_layout(tmp_path, write_layout):
    """A YAML layout in a subdirectory reading `corridor.map` beside it (not in the working directory)."""
    sub = tmp_path / "site"
    sub.mkdir()
    (sub / "corridor.map").write_text(CORRIDOR_MAP, encoding="utf-8")
    return write_layout(CORRIDOR_MAP_YAML, name="site/mapped.yaml")


def test_yaml_map_reads_the_map_with_its_legend(mapped_layout):
    layout = load_layout(mapped_layout)
    assert layout.name == "mapped"
    assert layout.grid.rows == (".#..", ".##.", "....")  # W passable, N and S blocked
    assert layout.names == ("Dock", "Pack", "r0c3", "r1c0", "r1c3", "r2c0", "r2c1", "r2c2", "r2c3")
    assert moves_of(layout) == {(a, b) for a, b in grid_graph([".#..", ".##.", "...."]).edges}
    assert layout.stations == {"Dock": layout.index("r0c0"), "Pack": layout.index("r0c2")} == {"Dock": 0, "Pack": 1}
    assert layout.names[layout.top_priority] == "Pack"


def test_yaml_map_trains_and_routes_to_its_top_priority_station(run, mapped_layout, model_path):
    result = train_ok(run, mapped_layout)
    assert result.stderr.startswith("training 'mapped': 9 locations, 9 goals,")
    assert "72 of 72 trained pairs (100.0%)" in result.stderr
    (mapped_layout.parent / "corridor.map").unlink()  # the model keeps the layout itself
    route = run(["route", "Dock"])
    assert (route.exit_code, route.stdout) == (0, "Dock → r1c0 → r2c0 → r2c1 → r2c2 → r2c3 → r1c3 → r0c3 → Pack\n")
    drawn = run(["route", "Dock", "Pack", "--map"])
    assert drawn.exit_code == 0
    assert drawn.stdout == "S#G←\n↓##↑\n→→→↑\nDock → r1c0 → r2c0 → r2c1 → r2c2 → r2c3 → r1c3 → r0c3 → Pack\n"


def test_yaml_map_station_on_a_blocked_map_cell(tmp_path, write_layout, run):
    (tmp_path / "corridor.map").write_text(CORRIDOR_MAP, encoding="utf-8")
    path = write_layout("map: corridor.map\npassable: W\nblocked: NS\nstations:\n  Shelf: [0, 1]\n")
    assert_clean_error(run(["train", path]), 2, f"{path}:5: station 'Shelf' at [0, 1] is on a blocked cell")


def test_yaml_map_error_in_the_map_names_the_map_file_and_line(tmp_path, write_layout, run):
    (tmp_path / "corridor.map").write_text(CORRIDOR_MAP, encoding="utf-8")
    path = write_layout("map: corridor.map\npassable: W\n")
    result = run(["train", path])
    assert result.exit_code == 2
    assert result.stderr.startswith(
        f"error: {tmp_path / 'corridor.map'}:5: map character 'N' at row 0, column 1 is not a standard MovingAI character"
    )
    assert result.stderr.count("\n") == 1


def test_yaml_map_unknown_character_advice_can_be_followed(tmp_path, write_layout, run):
    (tmp_path / "corridor.map").write_text(CORRIDOR_MAP, encoding="utf-8")
    path = write_layout("map: corridor.map\nblocked: NS\n")
    refused = run(["train", path])
    assert refused.exit_code == 2
    if "--passable W" in refused.stderr:  # if the advice is the command-line option, it must work
        followed = run(["train", path, "--passable", "W"])
        assert followed.exit_code == 0, followed.stderr
    else:
        assert "passable" in refused.stderr


def test_yaml_map_file_that_cannot_be_read(tmp_path, write_layout, run):
    path = write_layout("name: x\nmap: missing.map\n")
    assert_clean_error(run(["train", path]), 2, f"{path}:2: cannot read the map file {tmp_path / 'missing.map'}")


def test_yaml_map_passable_must_be_a_string(tmp_path, write_layout, run):
    (tmp_path / "corridor.map").write_text(CORRIDOR_MAP, encoding="utf-8")
    path = write_layout("map: corridor.map\npassable: 5\n")
    assert_clean_error(run(["train", path]), 2, f"{path}:2: 'passable' must be a string of map characters")
