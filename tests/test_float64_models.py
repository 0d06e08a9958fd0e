"""Float64 models: trained where float32 cannot tell routes apart, stored as <f8 rows, read and used
by every command; float32 models as before."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from crafting import encoded, members, metadata_of, resealed, write_members
from helpers import GUITAR

from qroute.errors import ResourceError
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, check_memory, estimate_bytes, plan_training
from qroute.learning.training import train
from qroute.model.trained import open_model

# 8-connected, goal reward 100000: float32 steps at the route values exceed the octile gap
CLOSE = "grid: |\n  " + "." * 60 + "\n  " + "." * 60 + "\nmoves: 8\nrewards: {goal: 100000}\n"
GOALS = ["--goal", "r0c0", "--goal", "r1c59"]


@pytest.fixture
def float64_model(run, write_layout, model_path):
    path = write_layout(CLOSE)
    result = run(["train", path, *GOALS])
    assert result.exit_code == 0, result.stderr
    assert "; Q-values in float64, twice the memory of float32" in result.stderr
    return model_path


def test_the_file_holds_float64_rows_and_says_so(float64_model):
    arrays = members(float64_model)
    assert arrays["q"].dtype == np.dtype("<f8") and arrays["q_stay"].dtype == np.dtype("<f8")
    assert metadata_of(arrays)["precision"] == "float64"
    with open_model(float64_model) as model:
        assert model.rewards.precision == "float64" and model.q_column(0).dtype == np.float64


def test_float32_models_have_no_precision_field(run, model_path):
    assert run(["train", GUITAR]).exit_code == 0
    arrays = members(model_path)
    assert arrays["q"].dtype == np.dtype("<f4") and "precision" not in metadata_of(arrays)
    assert "; Q-values float32" in run(["info"]).stdout


def test_every_command_reads_a_float64_model(run, float64_model, tmp_path):
    route = run(["route", "r1c59", "r0c0", "--format", "json"])
    assert route.exit_code == 0, route.stderr
    assert json.loads(route.stdout)["distance"] == pytest.approx(58 + 2**0.5)
    assert run(["check"]).exit_code == 0
    info = json.loads(run(["info", "--format", "json"]).stdout)
    assert info["precision"] == "float64"
    assert "Q-values float64 (8 bytes each" in run(["info"]).stdout
    for command in (["show-values", "--goal", "r0c0"], ["show-qtable", "--goal", "r0c0"], ["show-policy", "--goal", "r0c0"]):
        result = run(command)
        assert result.exit_code == 0 and result.stdout, (command, result.stderr)
    values = run(["show-values", "--goal", "r0c0", "--format", "csv"]).stdout.splitlines()
    assert "r0c1,99999" in values  # one move: the goal reward less 1, exact
    assert run(["simulate", "r1c59", "r0c0", "--trips", "3"]).exit_code == 0
    fleet = run(["fleet", "-"], input="r1c59 r0c0\nr1c0 r1c59\n")
    assert fleet.exit_code == 0, fleet.stderr


def test_value_iteration_and_forced_float64(run, write_layout, model_path):
    path = write_layout(CLOSE)
    assert run(["train", path, *GOALS, "--method", "value-iteration"]).exit_code == 0
    assert members(model_path)["q"].dtype == np.dtype("<f8")
    assert run(["train", GUITAR, "--precision", "float64"]).exit_code == 0
    forced = run(["route", "L9", "L1"]).stdout
    assert run(["train", GUITAR]).exit_code == 0
    assert run(["route", "L9", "L1"]).stdout == forced


def test_a_reader_refuses_rows_whose_dtype_the_metadata_does_not_give(float64_model, tmp_path):
    arrays = members(float64_model)
    meta = metadata_of(arrays)
    del meta["precision"]
    unsaid = write_members(tmp_path / "unsaid.npz", resealed(arrays, meta))
    with pytest.raises(Exception) as err:
        open_model(unsaid)
    assert str(err.value) == f"{unsaid}: the model's arrays do not fit together; the file was altered or damaged"
    meta["precision"] = "float16"
    odd_arrays = resealed(arrays)
    odd_arrays["metadata"] = encoded(meta)  # read before the content hash is
    odd = write_members(tmp_path / "odd.npz", odd_arrays)
    with pytest.raises(Exception) as err:
        open_model(odd)
    assert (
        str(err.value)
        == f"{odd}: the model's metadata is damaged (precision is 'float16', not float32 or float64); the file was altered or damaged"
    )
    # float32 rows said to be float64
    meta["precision"] = "float64"
    narrow = dict(arrays, q=arrays["q"].astype("<f4"), q_stay=arrays["q_stay"].astype("<f4"))
    narrow["digests"] = np.array([np.frombuffer(hashlib.sha256(r).digest(), np.uint8) for r in narrow["q"]], np.uint8)
    with pytest.raises(Exception) as err:
        open_model(write_members(tmp_path / "narrow.npz", resealed(narrow, meta)))
    assert "the model's arrays do not fit together" in str(err.value)


def test_the_memory_check_counts_8_bytes_a_value(write_layout):
    layout = load_layout(write_layout(CLOSE))
    plan = plan_training(layout, TrainingOptions(goals=("r0c0", "r1c59")))
    assert plan.rewards.precision == "float64" and plan.bytes_needed == estimate_bytes(layout, 2, 8)
    assert (
        estimate_bytes(layout, 2, 8) - estimate_bytes(layout, 0, 8)
        == 2 * (estimate_bytes(layout, 2) - estimate_bytes(layout, 0)) - 2 * 16 * layout.size
    )
    limit = estimate_bytes(layout, 2) + 1  # float32's need fits, float64's does not
    with pytest.raises(ResourceError) as err:
        plan_training(layout, TrainingOptions(goals=("r0c0", "r1c59")), memory_limit=limit)
    assert f"{layout.move_count:,} moves) with float64 Q-values (float32 cannot hold its values) needs about" in str(err.value)
    with pytest.raises(ResourceError):
        check_memory(layout, 2, limit, "layout", "float64")
    assert check_memory(layout, 2, limit, "layout") == estimate_bytes(layout, 2)


def test_a_float64_training_learns_the_exact_octile_values(write_layout):
    layout = load_layout(write_layout(CLOSE))
    model = train(plan_training(layout, TrainingOptions(goals=("r0c0",))))
    assert model.q.dtype == np.float64
    q = model.q_column(0)
    far = layout.index("r1c59")
    best = float(q[np.asarray(layout.moves_from(far))].max())
    assert best == pytest.approx(100000 - (58 + 2**0.5), abs=1e-9)


def test_forcing_float32_where_it_cannot_hold_is_refused(run, write_layout, model_path):
    result = run(["train", write_layout(CLOSE), "--precision", "float32"])
    assert result.exit_code == 2 and "or train with --precision float64 (twice the memory)" in result.stderr
    assert not model_path.exists()
    assert run(["train", GUITAR, "--precision", "float16"]).exit_code == 2
