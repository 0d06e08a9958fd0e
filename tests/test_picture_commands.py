"""The picture options of the commands (issue 12): --image on route, show-policy, simulate and
train --curve write the file they name, refuse a bad one before any work, and say so in one line."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import pytest
from helpers import GUITAR, LAYOUTS, assert_clean_error

pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402

SMALL = LAYOUTS / "small-warehouse.yaml"


def svg_ids(path) -> list[str]:
    return [e.get("id") for e in ET.parse(path).iter() if e.get("id")]


def test_route_image_of_the_guitar_graph(run, trained_guitar, tmp_path):
    picture = tmp_path / "route.svg"
    result = run(["route", "L9", "L1", "--image", picture])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L1\n"
    assert result.stderr == f"picture written to {picture}\n"
    ids = svg_ids(picture)
    assert len([i for i in ids if i.startswith("move-")]) == 16  # one arrow per allowed move
    assert len([i for i in ids if i.startswith("label-")]) == 9


def test_route_map_image_and_show_policy_image_on_a_grid(run, model_path, tmp_path):
    assert run(["train", SMALL, "-q"]).exit_code == 0
    route = run(["route", "Dock", "Packing", "--map", "--image", tmp_path / "route.png"])
    assert route.exit_code == 0 and route.stderr == f"picture written to {tmp_path / 'route.png'}\n"
    policy = run(["show-policy", "--goal", "Packing", "--format", "csv", "--image", tmp_path / "policy.png"])
    assert policy.exit_code == 0 and policy.stdout.startswith("location,next\n")
    for name in ("route.png", "policy.png"):
        pixels = imread(tmp_path / name)
        assert pixels.ndim == 3 and pixels.shape[0] > 0


def test_simulate_image_and_train_curve(run, model_path, tmp_path):
    result = run(["train", SMALL, "-q", "--slip", "0.1", "--episodes", "300", "--curve", tmp_path / "curve.png"])
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "curve.png").stat().st_size > 1000
    trips = run(["simulate", "Dock", "Packing", "--trips", "50", "--image", tmp_path / "trips.svg"])
    assert trips.exit_code == 0 and trips.stdout.startswith("trips 50\n")
    ET.parse(tmp_path / "trips.svg")  # a well-formed SVG


def test_bad_image_paths_are_refused_before_any_work(run, trained_guitar, tmp_path):
    before = trained_guitar.read_bytes()
    assert_clean_error(
        run(["train", GUITAR, "--curve", tmp_path / "curve.gif"]),
        2,
        f"--curve '{tmp_path / 'curve.gif'}': the picture's format is told by its extension, .png or .svg",
    )
    assert trained_guitar.read_bytes() == before
    assert_clean_error(
        run(["route", "L9", "L1", "--image", tmp_path / "none" / "r.png"]),
        2,
        f"--image '{tmp_path / 'none' / 'r.png'}': there is no directory '{tmp_path / 'none'}' to write it in",
    )
    assert_clean_error(
        run(["train", GUITAR, "--method", "value-iteration", "--curve", tmp_path / "c.png"]),
        2,
        "--curve draws a learning curve; value iteration plans in sweeps and has none",
    )
    assert_clean_error(
        run(["route", "--pairs", "-", "--image", tmp_path / "r.png"], input="L9\tL1\n"),
        2,
        "--image draws one route; use it without --pairs",
    )


def test_without_matplotlib_image_is_one_line_naming_the_extra(run, trained_guitar, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now fails
    result = run(["route", "L9", "L1", "--image", tmp_path / "r.png"])
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "pip install 'qroute[plot]'" in result.stderr


def test_show_training_prints_the_history_for_a_pipeline(run, trained_guitar):
    result = run(["show-training", "--format", "csv"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "first,last,td_error,policy_changed,optimal_share"
    history = __import__("qroute.model.trained", fromlist=["open_model"]).open_model(trained_guitar).training["history"]
    assert len(lines) == 1 + len(history)
    first = lines[1].split(",")
    assert first[:2] == [str(history[0]["first"]), str(history[0]["last"])]


def test_show_values_image_of_the_aima_world(run, model_path, tmp_path):
    aima = LAYOUTS / "aima-4x3.yaml"
    assert run(["train", aima, "--method", "value-iteration", "-q"]).exit_code == 0
    result = run(["show-values", "--format", "csv", "--image", tmp_path / "values.png"])
    assert result.exit_code == 0 and result.stdout.startswith("location,value\nr0c0,0.811")
    assert result.stderr == f"picture written to {tmp_path / 'values.png'}\n"
    assert imread(tmp_path / "values.png").shape[2] in (3, 4)


def test_history_records_the_share_of_pairs_already_shortest(run, model_path):
    from qroute.model.trained import open_model

    assert run(["train", SMALL, "-q"]).exit_code == 0
    history = open_model(model_path).training["history"]
    shares = [chunk["optimal_share"] for chunk in history]
    assert shares[-1] == 1.0 and shares[0] < 1.0  # it learns: some routes are not shortest yet after 8 episodes
    assert shares == sorted(shares)  # deterministic Q-learning here only ever gains shortest routes
    assert run(["train", SMALL, "-q", "--slip", "0.1", "--episodes", "30"]).exit_code == 0
    assert {chunk["optimal_share"] for chunk in open_model(model_path).training["history"]} == {None}  # not measured under slip
