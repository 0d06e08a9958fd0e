"""Pictures: every image written is opened again (PNG with matplotlib, SVG as XML) and checked for
what a user would look at: the map's size in cells x pixel block, the markers' colours in the right
cells, the route, the heat map rising toward the goal, the guitar graph's locations and moves."""

from __future__ import annotations

import base64
import io
import re
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from helpers import GUITAR, LAYOUTS, ROOT  # noqa: E402
from matplotlib import colormaps  # noqa: E402
from matplotlib.image import imread  # noqa: E402

from qroute.checking.montecarlo import run_trips as simulate  # noqa: E402
from qroute.errors import LayoutError, OptionError  # noqa: E402
from qroute.layouts.layout import build_layout, load_layout, parse_layout_yaml  # noqa: E402
from qroute.learning.plan import TrainingOptions, plan_training  # noqa: E402
from qroute.learning.training import train  # noqa: E402
from qroute.model.trained import location_values  # noqa: E402
from qroute.output import palette  # noqa: E402
from qroute.output.pictures import draw as pictures  # noqa: E402
from qroute.output.pictures.data import policy_next_hops  # noqa: E402
from qroute.output.pictures.graphlayout import SPRING_LIMIT, graph_positions  # noqa: E402
from qroute.routing.routes import plan_route  # noqa: E402

SVG = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}"

# A tree-shaped maze: one shortest route from S (r0c0) to G (r4c5), and side branches.
MAZE = """\
name: maze
grid: |
  .....#
  ####.#
  ...#.#
  .#....
  .####.
"""
MAZE_ROUTE = ["r0c0", "r0c1", "r0c2", "r0c3", "r0c4", "r1c4", "r2c4", "r3c4", "r3c5", "r4c5"]

# The guitar factory's floor, as the tutorial draws it: L1 L2 L3 / L4 L5 L6 / L7 L8 L9 (y upward).
GUITAR_POSITIONS = {f"L{i + 1}": (i % 3, 2 - i // 3) for i in range(9)}


def rgb(colour: str) -> np.ndarray:
    return np.array(palette.rgb(colour), dtype=np.int64)


def read_png(path: Path) -> np.ndarray:
    """The PNG's pixels as (height, width, 3) integers 0..255."""
    image = imread(path)
    assert image.dtype == np.float32 and image.shape[2] == 4
    return np.round(image[:, :, :3] * 255).astype(np.int64)


def svg_raster(path: Path) -> np.ndarray:
    """The map raster embedded in a grid SVG, as (height, width, 3) integers."""
    images = list(ET.parse(path).getroot().iter(f"{SVG}image"))
    assert len(images) == 1
    data = images[0].get(f"{XLINK}href")
    assert data.startswith("data:image/png;base64,")
    pixels = read_png(io.BytesIO(base64.b64decode(data.split(",", 1)[1])))
    assert images[0].get("transform", "").startswith("scale(1 -1)")  # stored bottom row first
    return pixels[::-1]


def block_of(pixels: np.ndarray, picture: pictures.Picture, row: int, col: int, in_map: bool = False) -> np.ndarray:
    """All pixels of cell (row, col): the block the Picture's map box gives it."""
    left, top, _, _ = (0, 0, 0, 0) if in_map else picture.map_box
    b = picture.block
    return pixels[top + row * b : top + (row + 1) * b, left + col * b : left + (col + 1) * b]


def centre(pixels, picture, row, col, in_map=False) -> np.ndarray:
    block = block_of(pixels, picture, row, col, in_map)
    return block[picture.block // 2, picture.block // 2]


def assert_block(pixels, picture, row, col, colour: str, in_map=False):
    block = block_of(pixels, picture, row, col, in_map)
    assert block.shape[:2] == (picture.block, picture.block)
    assert (block == rgb(colour)).all(), f"cell r{row}c{col}: {np.unique(block.reshape(-1, 3), axis=0)[:4]} is not {colour}"


def cell_of(layout, name):
    r, c = layout.grid.location_cell[layout.index(name)]
    return int(r), int(c)


def viridis_level(colour: np.ndarray) -> int:
    """Which of viridis's 256 colours a pixel is (the nearest; exact for what grid_image draws)."""
    lut = np.round(colormaps["viridis"](np.linspace(0, 1, 256))[:, :3] * 255)
    distance = np.abs(lut - colour).sum(axis=1)
    assert distance.min() <= 3, f"{colour} is not a viridis colour"
    return int(np.argmin(distance))


@pytest.fixture
def out(tmp_path) -> Path:
    """An empty directory for the pictures of one test (tmp_path also holds the test's home)."""
    path = tmp_path / "pictures"
    path.mkdir()
    return path


@pytest.fixture(scope="module")
def maze():
    layout = parse_layout_yaml(MAZE, "maze.yaml")
    model = train(plan_training(layout, TrainingOptions(goals=("r4c5", "r2c0"))))
    return layout, model


@pytest.fixture(scope="module")
def guitar():
    layout = load_layout(GUITAR)
    return layout, train(plan_training(layout, TrainingOptions()))


def maze_graph() -> nx.Graph:
    rows = textwrap.dedent(MAZE).split("|\n", 1)[1].split()
    graph = nx.Graph()
    for r, row in enumerate(rows):
        for c, char in enumerate(row):
            if char == ".":
                graph.add_node(f"r{r}c{c}")
                for rr, cc in ((r + 1, c), (r, c + 1)):
                    if rr < len(rows) and cc < len(row) and rows[rr][cc] == ".":
                        graph.add_edge(f"r{r}c{c}", f"r{rr}c{cc}")
    return graph


def test_the_maze_has_one_shortest_route_which_the_model_learned(maze):
    layout, model = maze
    assert list(nx.all_shortest_paths(maze_graph(), "r0c0", "r4c5")) == [MAZE_ROUTE]
    route = plan_route(model, layout.index("r0c0"), layout.index("r4c5"))
    assert [layout.names[s] for s in route.stops] == MAZE_ROUTE


# ----------------------------------------------------------------------------------------------
# Files, formats and the optional dependency


def test_importing_qroute_does_not_import_matplotlib():
    code = (
        "import sys; import qroute, qroute.cli, qroute.output.render, qroute.output.pictures.draw, qroute.output.pictures.gridimage, qroute.output.pictures.graphimage, qroute.output.pictures.files, qroute.output.pictures.graphlayout, qroute.output.pictures.data, qroute.output.palette; "
        "print('matplotlib' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert result.stdout == "False\n"


def test_without_matplotlib_an_image_is_a_one_line_error_naming_the_extra(maze, out, monkeypatch):
    layout, _ = maze
    for module in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, module)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    with pytest.raises(OptionError) as err:
        pictures.check_image_path(out / "map.png", option="--image")
    assert str(err.value) == "--image needs matplotlib: pip install 'qroute[plot]'"
    with pytest.raises(OptionError) as err:
        pictures.check_image_path(out / "curve.svg", option="--curve")
    assert str(err.value) == "--curve needs matplotlib: pip install 'qroute[plot]'"
    with pytest.raises(OptionError) as err:
        pictures.grid_image(out / "map.png", layout)
    assert str(err.value) == "drawing images needs matplotlib: pip install 'qroute[plot]'"
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("name", ["map.jpg", "map", "map.png.txt", "map.pdf"])
def test_only_png_and_svg_are_written(maze, out, name):
    layout, _ = maze
    with pytest.raises(OptionError) as err:
        pictures.check_image_path(out / name)
    assert str(err.value) == f"--image '{out / name}': the picture's format is told by its extension, .png or .svg"
    with pytest.raises(OptionError):
        pictures.grid_image(out / name, layout)
    assert list(out.iterdir()) == []


def test_extensions_are_read_case_blind_and_directories_refused(maze, out):
    layout, _ = maze
    assert pictures.check_image_path(out / "MAP.PNG") == out / "MAP.PNG"
    pictures.grid_image(out / "MAP.PNG", layout)
    assert (out / "MAP.PNG").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (out / "dir.png").mkdir()
    with pytest.raises(OptionError) as err:
        pictures.check_image_path(out / "dir.png")
    assert str(err.value) == f"--image '{out / 'dir.png'}': is a directory; give a file name ending in .png or .svg"


def test_a_missing_directory_is_refused_before_any_work(out):
    target = out / "missing" / "map.png"
    with pytest.raises(OptionError) as err:
        pictures.check_image_path(target, option="--curve")
    assert str(err.value) == f"--curve '{target}': there is no directory '{out / 'missing'}' to write it in"


def test_an_unwritable_place_is_a_one_line_error_and_leaves_nothing(maze, out):
    layout, _ = maze
    target = out / "missing" / "map.png"
    with pytest.raises(OptionError) as err:
        pictures.grid_image(target, layout)
    assert str(err.value) == f"cannot write the picture '{target}': No such file or directory"
    assert "\n" not in str(err.value)


def test_a_picture_replaces_an_old_one_whole_and_leaves_no_temporary_file(maze, out):
    layout, model = maze
    path = out / "map.png"
    path.write_bytes(b"old")
    pictures.draw_values(path, model, layout.index("r4c5"))
    assert path.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in out.iterdir()) == ["map.png"]


def test_the_terminal_ramp_is_viridis():
    sampled = np.round(colormaps["viridis"](np.linspace(0, 1, len(palette.VALUE_RAMP)))[:, :3] * 255)
    assert np.abs(sampled - np.array([palette.rgb(c) for c in palette.VALUE_RAMP])).max() <= 1


# ----------------------------------------------------------------------------------------------
# Grid pictures


def test_route_png_one_block_per_cell_markers_and_route_in_their_colours(maze, out):
    layout, model = maze
    route = plan_route(model, layout.index("r0c0"), layout.index("r4c5"), via=(layout.index("r2c0"),))
    names = [layout.names[s] for s in route.stops]
    assert names[:13] == ["r0c0", "r0c1", "r0c2", "r0c3", "r0c4", "r1c4", "r2c4", "r3c4", "r3c3", "r3c2", "r2c2", "r2c1", "r2c0"]
    picture = pictures.draw_route(out / "route.png", model, route)
    pixels = read_png(picture.path)
    assert pixels.shape[:2] == (picture.height, picture.width)
    assert picture.block == 32  # a 5 x 6 map: the largest block, 32 pixels
    assert picture.map_box[2:] == (6 * 32, 5 * 32)
    assert_block(pixels, picture, 0, 0, palette.START)
    assert_block(pixels, picture, 4, 5, palette.GOAL)
    assert_block(pixels, picture, 2, 0, palette.VIA)
    inner = {cell_of(layout, n) for n in names[1:-1]} - {(2, 0)}
    for row, col in inner:
        assert_block(pixels, picture, row, col, palette.ROUTE)
    for row, col in [(1, 0), (1, 1), (2, 3), (4, 1), (3, 1)]:
        assert_block(pixels, picture, row, col, palette.WALL)
    for row, col in [(3, 0), (4, 0)]:  # floor off the route
        assert_block(pixels, picture, row, col, palette.FLOOR)
    # Nothing of the map spills outside its box: the pixels just outside it are the white page.
    left, top, width, height = picture.map_box
    assert (pixels[top - 1, left : left + width] == 255).all() and (pixels[top + height, left : left + width] == 255).all()
    assert (pixels[top : top + height, left - 1] == 255).all() and (pixels[top : top + height, left + width] == 255).all()


def test_route_svg_holds_the_same_map_raster(maze, out):
    layout, model = maze
    route = plan_route(model, layout.index("r0c0"), layout.index("r4c5"))
    picture = pictures.draw_route(out / "route.svg", model, route)
    root = ET.parse(picture.path).getroot()
    assert root.get("width") == f"{picture.width * 0.72:g}pt" and root.get("height") == f"{picture.height * 0.72:g}pt"
    raster = svg_raster(picture.path)
    assert raster.shape[:2] == (5 * 32, 6 * 32)
    assert_block(raster, picture, 0, 0, palette.START, in_map=True)
    assert_block(raster, picture, 4, 5, palette.GOAL, in_map=True)
    for name in MAZE_ROUTE[1:-1]:
        assert_block(raster, picture, *cell_of(layout, name), palette.ROUTE, in_map=True)
    titles = [t.text for t in root.iter(f"{SVG}text")]
    assert "maze: route r0c0 to r4c5, 9 moves" in titles
    assert {"wall", "route", "start", "goal"} <= set(titles)


def test_heat_map_rises_along_the_shortest_route_toward_the_goal(maze, out):
    layout, model = maze
    goal = layout.index("r4c5")
    values = location_values(model, goal)
    picture = pictures.draw_values(out / "values.png", model, goal)
    pixels = read_png(picture.path)
    levels = [viridis_level(centre(pixels, picture, *cell_of(layout, n))) for n in MAZE_ROUTE[:-1]]
    assert all(a < b for a, b in zip(levels, levels[1:])), levels
    assert levels[-1] == 255  # next to the goal: the top of the scale
    # Each cell's colour is its value on the colour scale, whose range leaves the goal out.
    shown = [v for s, v in enumerate(values) if s != goal]
    low, high = min(shown), max(shown)
    for name in ("r2c0", "r4c0", "r3c2", "r0c2"):
        level = viridis_level(centre(pixels, picture, *cell_of(layout, name)))
        assert abs(level - 255 * (values[layout.index(name)] - low) / (high - low)) <= 1
    assert_block(pixels, picture, 4, 5, palette.GOAL)
    assert_block(pixels, picture, 1, 0, palette.WALL)


def test_cells_that_cannot_reach_the_goal_and_hazards_have_their_colours(out):
    layout = parse_layout_yaml("grid: |\n  ...#.\n  ...#.\n", "island.yaml")
    goal = layout.index("r0c0")
    # Locations r0c0 r0c1 r0c2 r0c4 r1c0 r1c1 r1c2 r1c4; r0c4 and r1c4 are an island.
    values = np.array([5.0, 4.0, 3.0, np.nan, 2.0, 3.5, 9.0, np.nan])
    picture = pictures.grid_image(out / "island.png", layout, values=values, goal=goal, hazards=[layout.index("r1c2")])
    pixels = read_png(picture.path)
    assert_block(pixels, picture, 0, 4, palette.NO_VALUE)
    assert_block(pixels, picture, 1, 4, palette.NO_VALUE)
    assert_block(pixels, picture, 1, 2, palette.HAZARD)
    assert_block(pixels, picture, 0, 0, palette.GOAL)
    # The range is 2 to 4: the goal's 5 and the hazard's 9 do not stretch it.
    assert viridis_level(centre(pixels, picture, 0, 1)) == 255  # 4.0
    assert viridis_level(centre(pixels, picture, 0, 2)) == 128  # 3.0, halfway
    assert viridis_level(centre(pixels, picture, 1, 0)) == 0  # 2.0


@pytest.mark.parametrize("goal_name", ["r4c5", "r2c0"])
def test_policy_png_arrows_point_along_the_greedy_moves(maze, out, goal_name):
    layout, model = maze
    goal = layout.index(goal_name)
    next_hops = policy_next_hops(model, goal)
    picture = pictures.draw_policy(out / "policy.png", model, goal)
    assert picture.notes == ()
    pixels = read_png(picture.path)
    cells = layout.grid.location_cell
    checked = set()
    for s in range(layout.size):
        if next_hops[s] < 0:
            continue
        step = tuple(int(x) for x in cells[next_hops[s]] - cells[s])
        block = block_of(pixels, picture, *cells[s])
        white = np.argwhere((block >= 250).all(axis=2))  # the arrow is white (outlined in black)
        assert len(white) > 20
        # The arrow lies along its longer white extent; its head, wider than the shaft, makes
        # the half of that extent it points to the heavier one.
        spread = white.max(axis=0) - white.min(axis=0)
        axis = int(np.argmax(spread))
        middle = (white[:, axis].max() + white[:, axis].min()) / 2
        ahead, behind = (white[:, axis] > middle).sum(), (white[:, axis] < middle).sum()
        assert max(ahead, behind) > 1.3 * min(ahead, behind)
        found = [0, 0]
        found[axis] = 1 if ahead > behind else -1
        assert tuple(found) == step, (layout.names[s], step)
        checked.add(step)
    expected = {(0, 1), (1, 0), (-1, 0)} | ({(0, -1)} if goal_name == "r2c0" else set())
    assert checked == expected
    assert not ((block_of(pixels, picture, *cells[goal]) >= 250).all(axis=2)).any()  # no arrow at the goal
    assert_block(pixels, picture, *cells[goal], palette.GOAL)


def test_policy_arrows_are_left_out_above_64_cells_with_a_note(out):
    rows = ["." * 65] * 3
    layout = build_layout({"name": "wide", "grid": rows})
    next_hops = np.append(np.arange(1, layout.size), -1)
    next_hops[np.arange(64, layout.size, 65)] = -1
    picture = pictures.grid_image(out / "wide.svg", layout, values=np.arange(layout.size, dtype=float), next_hops=next_hops)
    assert picture.notes == ("policy arrows are drawn on maps up to 64 x 64 cells; this map is 3 x 65, so they are left out",)
    ids = {g.get("id") for g in ET.parse(picture.path).getroot().iter(f"{SVG}g")}
    assert "policy-arrows" not in ids and "colour-bar" in ids
    narrower = build_layout({"name": "narrow", "grid": ["." * 64] * 3})
    picture = pictures.grid_image(out / "narrow.svg", narrower, next_hops=np.append(np.arange(1, narrower.size), -1))
    assert picture.notes == ()
    assert "policy-arrows" in {g.get("id") for g in ET.parse(picture.path).getroot().iter(f"{SVG}g")}


def test_a_512_by_512_map_is_drawn_two_pixels_a_cell(out):
    rows = ["".join("#" if r % 8 == 3 and 0 < c % 16 < 12 else "." for c in range(512)) for r in range(512)]
    layout = build_layout({"name": "big", "grid": rows})
    cells = layout.grid.location_cell
    values = -np.abs(cells - 500).sum(axis=1).astype(np.float64)
    start, goal = layout.index("r0c0"), layout.index("r500c500")
    route = [start, layout.index("r0c1"), layout.index("r1c1"), goal]
    picture = pictures.grid_image(out / "big.png", layout, values=values, route=route, goal=goal, next_hops=np.full(layout.size, -1))
    assert picture.block == 2 and picture.map_box[2:] == (1024, 1024)
    assert picture.notes == ("policy arrows are drawn on maps up to 64 x 64 cells; this map is 512 x 512, so they are left out",)
    pixels = read_png(picture.path)
    assert pixels.shape[:2] == (picture.height, picture.width)
    assert_block(pixels, picture, 0, 0, palette.START)
    assert_block(pixels, picture, 500, 500, palette.GOAL)
    assert_block(pixels, picture, 0, 1, palette.ROUTE)
    assert_block(pixels, picture, 3, 5, palette.WALL)
    assert viridis_level(centre(pixels, picture, 500, 499)) == 255  # next to the goal
    assert viridis_level(centre(pixels, picture, 0, 511)) < viridis_level(centre(pixels, picture, 200, 300))
    assert picture.path.stat().st_size < 500_000


def test_trips_png_density_covers_exactly_the_cells_the_robots_visited(maze, out):
    layout, model = maze
    start, goal = layout.index("r0c0"), layout.index("r4c5")
    trips = simulate(model, start, goal, 200, np.random.default_rng(0), 100)
    assert trips.stats.success_rate == 1.0
    picture = pictures.draw_trips(out / "trips.png", model, trips, start, goal)
    pixels = read_png(picture.path)
    top = np.round(np.array(colormaps["cividis"](1.0)[:3]) * 255)  # without slip, every trip visits each route cell once
    for name in MAZE_ROUTE[1:-1]:
        assert (block_of(pixels, picture, *cell_of(layout, name)) == top).all()
    for name in ("r2c0", "r3c0", "r4c0", "r3c2", "r2c1"):
        assert_block(pixels, picture, *cell_of(layout, name), palette.FLOOR)
    assert_block(pixels, picture, 0, 0, palette.START)
    assert_block(pixels, picture, 4, 5, palette.GOAL)


def test_trips_under_slip_shade_the_start_corridor_by_how_often_it_was_visited(out):
    layout = parse_layout_yaml("grid: |\n  ........\n  .######.\n  ........\n", "loop.yaml")
    start, goal = layout.index("r0c0"), layout.index("r0c3")
    model = train(plan_training(layout, TrainingOptions(goals=("r0c3",), slip=0.3, episodes=400)))
    left = []  # counted from the trip log, independently of the visits the picture draws
    trips = simulate(model, start, goal, 2000, np.random.default_rng(1), 400, log=lambda trip, location, reward: left.append(location))
    counts = np.bincount(np.concatenate(left), minlength=layout.size)
    picture = pictures.draw_trips(out / "slip.png", model, trips, start, goal)
    pixels = read_png(picture.path)
    lut = np.round(colormaps["cividis"](np.linspace(0, 1, 256))[:, :3] * 255)
    level = {}
    for name in ("r0c1", "r0c2", "r0c4", "r2c4", "r2c7"):
        colour = centre(pixels, picture, *cell_of(layout, name))
        level[name] = int(np.argmin(np.abs(lut - colour).sum(axis=1)))
    by_count = sorted(level, key=lambda n: counts[layout.index(n)])
    assert [level[n] for n in by_count] == sorted(level.values())


def test_small_blocks_get_rings_around_the_markers_that_leave_the_cells_alone(out):
    layout = build_layout({"name": "mid", "grid": ["." * 200] * 100})
    route = [layout.index(f"r50c{c}") for c in range(50, 61)]
    picture = pictures.grid_image(out / "mid.png", layout, route=route)
    assert picture.block == 5
    pixels = read_png(picture.path)
    assert_block(pixels, picture, 50, 50, palette.START)
    assert_block(pixels, picture, 50, 60, palette.GOAL)
    assert_block(pixels, picture, 50, 51, palette.ROUTE)  # a ring passes outside the cells next to it
    around = block_of(pixels, picture, 48, 50)  # two cells above the start: under its ring
    assert (np.abs(around - rgb(palette.START)).sum(axis=2) < 60).any()


# ----------------------------------------------------------------------------------------------
# Graph pictures


def svg_groups(path: Path) -> dict[str, ET.Element]:
    return {g.get("id"): g for g in ET.parse(path).getroot().iter(f"{SVG}g") if g.get("id")}


def stroke(group: ET.Element) -> str:
    return re.search(r"stroke: (#[0-9a-f]{6})", group.find(f"{SVG}path").get("style")).group(1)


def test_guitar_svg_has_nine_labelled_locations_and_one_arrow_per_allowed_move(guitar, out):
    layout, model = guitar
    route = plan_route(model, layout.index("L9"), layout.index("L1"))
    picture = pictures.draw_route(out / "guitar.svg", model, route, positions=GUITAR_POSITIONS)
    groups = svg_groups(picture.path)
    moves = {key for key in groups if key.startswith("move-")}
    allowed = {f"move-{s}-{t}" for s, t in zip(layout.sources.tolist(), layout.targets.tolist())}
    assert len(allowed) == 16 and moves == allowed
    labels = {key: groups[key].find(f"{SVG}text") for key in groups if key.startswith("label-")}
    assert sorted(t.text for t in labels.values()) == [f"L{i}" for i in range(1, 10)]
    assert len(groups["locations"].findall(f"{SVG}g/{SVG}use")) == 9
    # The route L9 -> L8 -> L5 -> L2 -> L1 is drawn in the route colour, every other move in grey.
    on_route = {f"move-{a}-{b}" for a, b in zip(route.stops, route.stops[1:])}
    assert [layout.names[s] for s in route.stops] == ["L9", "L8", "L5", "L2", "L1"]
    for key in moves:
        assert stroke(groups[key]) == (palette.ROUTE if key in on_route else "#9e9e9e"), key
    # The labels stand where the floor plan puts them: L1 L2 L3 on top, L7 L8 L9 at the bottom.
    where = {t.text: (float(t.get("x")), float(t.get("y"))) for t in labels.values()}
    for row in (["L1", "L2", "L3"], ["L4", "L5", "L6"], ["L7", "L8", "L9"]):
        xs = [where[n][0] for n in row]
        assert xs[0] < xs[1] < xs[2] and max(where[n][1] for n in row) - min(where[n][1] for n in row) < 1e-6
    for column in (["L1", "L4", "L7"], ["L2", "L5", "L8"], ["L3", "L6", "L9"]):
        ys = [where[n][1] for n in column]  # SVG y grows downward
        assert ys[0] < ys[1] < ys[2]


def test_guitar_png_marks_start_and_goal_in_their_colours(guitar, out):
    layout, model = guitar
    route = plan_route(model, layout.index("L9"), layout.index("L1"))
    picture = pictures.draw_route(out / "guitar.png", model, route, positions=GUITAR_POSITIONS)
    pixels = read_png(picture.path)
    assert pixels.shape[:2] == (picture.height, picture.width)
    svg = pictures.draw_route(out / "guitar.svg", model, route, positions=GUITAR_POSITIONS)
    where = {g.find(f"{SVG}text").text: g.find(f"{SVG}text") for key, g in svg_groups(svg.path).items() if key.startswith("label-")}

    def colour_near(name):  # beside the label, inside the location's marker
        x, y = float(where[name].get("x")) / 0.72, float(where[name].get("y")) / 0.72
        return pixels[int(round(y)) + 9, int(round(x))]

    assert (colour_near("L9") == rgb(palette.START)).all()
    assert (colour_near("L1") == rgb(palette.GOAL)).all()
    assert (colour_near("L5") == rgb("#e8e8e8")).all()


def test_graph_policy_highlights_the_greedy_move_of_every_location(guitar, out):
    layout, model = guitar
    goal = layout.index("L6")
    picture = pictures.draw_policy(out / "policy.svg", model, goal)  # no positions: computed
    groups = svg_groups(picture.path)
    next_hops = policy_next_hops(model, goal)
    best = {f"move-{s}-{t}" for s, t in enumerate(next_hops.tolist()) if t >= 0}
    assert len(best) == 8
    for key in (k for k in groups if k.startswith("move-")):
        assert stroke(groups[key]) == (palette.POLICY if key in best else "#9e9e9e"), key


def test_graph_values_colour_the_locations(guitar, out):
    layout, model = guitar
    goal = layout.index("L6")
    picture = pictures.draw_values(out / "values.svg", model, goal, positions=GUITAR_POSITIONS)
    assert "colour-bar" in svg_groups(picture.path)


def test_computed_positions_are_deterministic_distinct_and_keep_neighbours_close(guitar):
    layout, _ = guitar
    first, second = graph_positions(layout), graph_positions(layout)
    assert np.array_equal(first, second)
    assert first.min() >= 0 and first.max() <= 1
    distance = np.linalg.norm(first[:, None] - first[None, :], axis=2)
    assert distance[np.triu_indices(9, 1)].min() > 0.05
    joined = distance[layout.sources, layout.targets].mean()
    assert joined < distance[np.triu_indices(9, 1)].mean()


def test_large_graphs_are_placed_in_layers(out):
    n = SPRING_LIMIT + 100
    names = [f"P{i}" for i in range(n)]
    spec = {"locations": names, "adjacency": {names[i]: {names[i + 1]: None} for i in range(n - 1)}}
    spec["adjacency"][names[0]][names[n // 2]] = None
    layout = build_layout(spec)
    points = graph_positions(layout)
    assert points.shape == (n, 2) and np.isfinite(points).all()
    assert len(np.unique(np.round(points, 9), axis=0)) == n
    picture = pictures.graph_image(out / "chain.png", layout)
    assert picture.notes == ("location names are written up to 300 locations; this layout has 500",)


def test_positions_must_cover_every_location(guitar):
    layout, _ = guitar
    partial = dict(GUITAR_POSITIONS)
    del partial["L5"]
    with pytest.raises(LayoutError) as err:
        graph_positions(layout, partial)
    assert str(err.value) == "positions: location 'L5' has no position; give every location one, or none"
    with pytest.raises(LayoutError) as err:
        graph_positions(layout, {**GUITAR_POSITIONS, "L2": ("a", 1)})
    assert str(err.value) == "the position of 'L2' must be two numbers [x, y], got '(\\'a\\', 1)'"


# ----------------------------------------------------------------------------------------------
# Learning curves


def curve_points(group: ET.Element) -> np.ndarray:
    d = group.find(f"{SVG}path").get("d")
    return np.array([(float(x), float(y)) for x, y in re.findall(r"[ML] (-?[\d.]+) (-?[\d.]+)", d)])


def test_learning_curve_draws_td_error_on_a_log_scale_and_the_shares(out):
    history = [
        {"first": 1, "last": 10, "td_error": 999.0, "policy_changed": 0.5, "optimal_share": 0.1},
        {"first": 11, "last": 20, "td_error": 10.0, "policy_changed": 0.2, "optimal_share": 0.6},
        {"first": 21, "last": 30, "td_error": 0.1, "policy_changed": 0.05, "optimal_share": 0.95},
        {"first": 31, "last": 40, "td_error": 0.001, "policy_changed": 0.0, "optimal_share": 1.0},
        {"first": 41, "last": 42, "td_error": 0.0, "policy_changed": 0.0, "optimal_share": 1.0},
    ]
    picture = pictures.learning_curve(out / "curve.svg", history, title="maze")
    groups = svg_groups(picture.path)
    td = curve_points(groups["td-error"])
    assert len(td) == 4  # the chunk whose TD error is exactly 0 is marked apart
    assert "td-error-zero" in groups
    logs = np.log10([999.0, 10.0, 0.1, 0.001])
    slope, offset = np.polyfit(logs, td[:, 1], 1)
    assert np.abs(slope * logs + offset - td[:, 1]).max() < 0.01  # on a log scale: y is linear in log10
    assert slope < 0  # larger errors higher up (SVG y grows downward)
    episodes_x = td[:, 0]
    assert np.all(np.diff(episodes_x) > 0)
    changed, optimal = curve_points(groups["policy-changed"]), curve_points(groups["optimal-share"])
    assert len(changed) == len(optimal) == 5
    # Both shares in % on one axis: 100 % optimal is higher than 50 % changed, 0 % changed lowest.
    assert optimal[-1, 1] < changed[0, 1] < changed[-1, 1]
    assert abs(changed[0, 1] - (changed[-1, 1] + optimal[-1, 1]) / 2) < 0.5  # 50 % halfway between 0 and 100


def test_learning_curve_of_a_trained_model_without_optimal_shares(maze, out):
    import copy

    layout, trained = maze
    assert all(chunk["optimal_share"] is not None for chunk in trained.training["history"])  # small: measured
    model = copy.copy(trained)  # as a training under slip records it: no shares
    model.training = {**trained.training, "history": [{**c, "optimal_share": None} for c in trained.training["history"]]}
    with_shares = svg_groups(pictures.draw_curve(out / "with.svg", trained).path)
    assert len(curve_points(with_shares["optimal-share"])) == len(trained.training["history"])
    picture = pictures.draw_curve(out / "curve.png", model)
    assert read_png(picture.path).shape[:2] == (600, 800)
    svg = pictures.draw_curve(out / "curve.svg", model)
    groups = svg_groups(svg.path)
    assert "optimal-share" not in groups
    points = len(curve_points(groups["policy-changed"]))
    assert points == len(model.training["history"]) > 1


def test_a_model_without_history_cannot_draw_a_curve(maze, out):
    layout, _ = maze
    solved = train(plan_training(layout, TrainingOptions(method="value-iteration", goals=("r4c5",))))
    with pytest.raises(OptionError) as err:
        pictures.draw_curve(out / "curve.png", solved)
    assert str(err.value).startswith("this model's training has no history to draw")
    assert not (out / "curve.png").exists()


def test_shipped_layouts_draw(out):
    layout = load_layout(LAYOUTS / "cross-dock.map")
    picture = pictures.grid_image(out / "cross-dock.png", layout)
    assert picture.map_box[2:] == (48 * picture.block, 24 * picture.block)
