"""Names as the user typed them (issue 8, section 1): on a grid a location has one display name, the
station's where it has one, else r<row>c<column>; every output uses it, cell names stay accepted
as input for any floor cell, and a blocked or outside cell says so instead of "unknown".
"""

from __future__ import annotations

import csv
import io
import json

import pytest
from helpers import LAYOUTS, assert_clean_error

from qroute.errors import UnknownLocationError
from qroute.layouts.grid import GridNames
from qroute.layouts.layout import load_layout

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
DOCK_TO_PACK = ["Dock", "r0c1", "r0c2", "r0c3", "r0c4", "Charger", "r2c4", "r2c3", "r2c2", "r2c1", "Pack"]


@pytest.fixture
def corridor(write_layout):
    return write_layout(CORRIDOR, name="corridor.yaml")


@pytest.fixture
def trained(run, corridor):
    result = run(["train", corridor, "--goal", "Pack", "--goal", "Dock"])
    assert result.exit_code == 0, result.stderr
    return corridor


def test_display_names_are_station_names_and_cells_stay_accepted(corridor):
    layout = load_layout(corridor)
    assert layout.names == ("Dock", "r0c1", "r0c2", "r0c3", "r0c4", "Charger", "Pack", "r2c1", "r2c2", "r2c3", "r2c4")
    for station, cell in (("Dock", "r0c0"), ("Charger", "r1c4"), ("Pack", "r2c0")):
        assert layout.index(station) == layout.index(cell) == layout.stations[station]
        assert layout.cell_name(layout.index(station)) == cell
    assert layout.names[layout.top_priority] == "Pack"
    assert layout.spec["stations"] == {"Dock": [0, 0], "Charger": [1, 4], "Pack": [2, 0]}  # the model keeps what was typed


def test_the_small_warehouse_stations(run, model_path):
    assert run(["train", LAYOUTS / "small-warehouse.yaml", "--goal", "Packing"]).exit_code == 0
    route = run(["route", "Dock", "--format", "json"])
    assert route.exit_code == 0
    record = json.loads(route.stdout)
    assert (record["start"], record["goal"], record["route"][0], record["route"][-1]) == ("Dock", "Packing", "Dock", "Packing")
    assert record["hops"] == 16 and "r5c0" not in record["route"] and "r0c11" not in record["route"]
    assert run(["route", "r5c0", "r0c11", "--format", "json"]).stdout == route.stdout  # cell names as input, same output


@pytest.mark.parametrize(
    "fmt, expected",
    [
        ("text", " → ".join(DOCK_TO_PACK) + "\n"),
        ("csv", "start,goal,via,hops,distance,route,error\nDock,Pack,,10,10," + ">".join(DOCK_TO_PACK) + ",\n"),
        ("tsv", "start\tgoal\tvia\thops\tdistance\troute\terror\nDock\tPack\t\t10\t10\t" + ">".join(DOCK_TO_PACK) + "\t\n"),
    ],
)
def test_route_formats_print_station_names(fmt, expected, run, trained):
    assert run(["route", "r0c0", "r2c0", "--format", fmt]).stdout == expected


def test_route_json_and_via_print_station_names(run, trained):
    record = json.loads(run(["route", "r0c2", "--via", "r0c0", "--format", "json"]).stdout)
    assert record == {
        "start": "r0c2",
        "goal": "Pack",
        "via": ["Dock"],
        "route": ["r0c2", "r0c1"] + DOCK_TO_PACK,
        "hops": 12,
        "distance": 12,
    }


def test_pairs_rows_print_station_names(run, trained):
    result = run(["route", "--pairs", "-", "--format", "csv"], input="r0c0\tr2c0\nr2c2\tr1c4\n")
    assert result.exit_code == 1
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert (rows[0]["start"], rows[0]["goal"], rows[0]["route"]) == ("Dock", "Pack", ">".join(DOCK_TO_PACK))
    assert rows[1]["error"].startswith("the model was not trained for goal 'Charger'")


def test_pairs_error_rows_print_station_names(run, trained):
    result = run(["route", "--pairs", "-", "--format", "csv"], input="r2c2\tr1c4\n")
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert (rows[0]["start"], rows[0]["goal"]) == ("r2c2", "Charger")


def test_show_commands_print_station_names(run, trained, corridor):
    qtable = run(["show-qtable", "--goal", "r2c0", "--format", "csv"]).stdout.splitlines()
    assert qtable[:3] == ["goal,from,to,q", qtable[1], qtable[2]]
    assert {line.split(",")[0] for line in qtable[1:]} == {"Pack"}
    assert ("Charger", "r2c4") in {tuple(line.split(",")[1:3]) for line in qtable[1:]}
    policy = run(["show-policy", "--goal", "Dock", "--format", "csv"]).stdout.splitlines()
    assert policy[:2] == ["location,next", "Dock,"] and "Charger,r0c4" in policy and "Pack,r2c1" in policy
    rewards = run(["show-rewards", "--layout", corridor, "--goal", "r1c4", "--format", "csv"]).stdout.splitlines()
    assert {line.split(",")[0] for line in rewards[1:]} == {"Charger"}


def test_check_worst_pairs_and_simulate_logs_print_station_names(run, corridor):
    assert run(["train", corridor, "--goal", "Pack", "--episodes", "2"]).exit_code == 0
    report = json.loads(run(["check", "--format", "json", "--min-optimal", "0"]).stdout)
    assert report["worst_pairs"] and all(p["goal"] == "Pack" for p in report["worst_pairs"])
    assert run(["train", corridor, "--goal", "Pack"]).exit_code == 0
    log = run(["simulate", "Dock", "Pack", "--trips", "2", "--log", "-"]).stdout.splitlines()
    assert log[0] == "trip,location,reward"
    assert [line.split(",")[1] for line in log[1:11]] == DOCK_TO_PACK[:10]


# ----------------------------------------------------------------------------------------------
# Cells that are not locations


@pytest.mark.parametrize(
    "name, message",
    [
        ("r1c1", "location 'r1c1' in layout 'corridor' is blocked (shelving)"),
        ("r9c40", "location 'r9c40' in layout 'corridor' is outside the 3 x 5 grid"),
        ("r3c0", "location 'r3c0' in layout 'corridor' is outside the 3 x 5 grid"),
        (
            "r99999999999999999999999c0",
            "unknown location 'r99999999999999999999999c0' in layout 'corridor'; "
            "locations are cells r<row>c<column> and the stations Dock, Charger, Pack",
        ),
        ("Chargr", "unknown location 'Chargr' in layout 'corridor'; did you mean Charger?"),
        (
            "r01c2",
            "unknown location 'r01c2' in layout 'corridor'; locations are cells r<row>c<column> and the stations Dock, Charger, Pack",
        ),
    ],
)
def test_cells_that_are_not_locations_say_why(name, message, run, trained):
    assert_clean_error(run(["route", name, "Pack"]), 2, message)
    assert_clean_error(run(["route", "Dock", "Pack", "--via", name]), 2, message)
    with pytest.raises(UnknownLocationError) as err:
        load_layout(trained).index(name)
    assert str(err.value) == message


def test_blocked_cell_in_pairs_names_its_line(run, trained):
    result = run(["route", "--pairs", "-"], input="Dock\tPack\nr1c1\tPack\n")
    assert_clean_error(result, 2, "stdin:2: location 'r1c1' in layout 'corridor' is blocked (shelving)")


def test_blocked_cell_as_a_train_goal(run, corridor, model_path):
    assert_clean_error(run(["train", corridor, "--goal", "r1c0"]), 2, "location 'r1c0' in layout 'corridor' is blocked (shelving)")
    assert not model_path.exists()


def test_a_grid_without_stations_suggests_the_cell_form(write_layout):
    layout = load_layout(write_layout("name: plain\ngrid: |\n  ..\n"))
    with pytest.raises(UnknownLocationError) as err:
        layout.index("Dock")
    assert str(err.value) == "unknown location 'Dock' in layout 'plain'; locations are cells r<row>c<column>"


# ----------------------------------------------------------------------------------------------
# GridNames, the lazy sequence behind Layout.names on grids


def test_grid_names_behave_as_a_tuple_of_names():
    cells = __import__("numpy").array([[0, 0], [0, 1], [2, 3]], dtype="int32")
    names = GridNames(cells, {1: "Dock"})
    assert len(names) == 3 and list(names) == ["r0c0", "Dock", "r2c3"]
    assert names == ("r0c0", "Dock", "r2c3") == names and names == ["r0c0", "Dock", "r2c3"]
    assert names != ("r0c0", "Dock") and names != ("r0c0", "Dock", "r2c4")
    assert names[-1] == "r2c3" and names[1:] == ("Dock", "r2c3") and names[::-1] == ("r2c3", "Dock", "r0c0")
    assert "Dock" in names and "r0c1" not in names and names.index("r2c3") == 2
    with pytest.raises(IndexError):
        names[3]
    for _ in range(200):  # past the first few, all names are made at once: the answers stay the same
        assert names[1] == "Dock" and names[2] == "r2c3"
    assert names == ("r0c0", "Dock", "r2c3") and list(names) == ["r0c0", "Dock", "r2c3"]
    with pytest.raises(IndexError):
        names[3]
    with pytest.raises(TypeError):
        hash(names)
