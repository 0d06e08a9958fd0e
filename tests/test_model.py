"""The model file: exact round trip, refusal of damaged or foreign files, atomic writes.

Deeper checks of the format (per-goal reads, crafted files, byte flips) are in test_store.py, the
rules for model paths, temporary files, signals and concurrent trains in test_model_path.py.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from crafting import encoded, members, rewrite
from helpers import GUITAR

import qroute.model.trained
from qroute.errors import ModelError, StorageError
from qroute.layouts.layout import load_layout, parse_layout_yaml, spec_hash
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.store import check_target
from qroute.model.trained import load_model, open_model, save_model
from qroute.routing.routes import plan_route


@pytest.fixture(scope="module")
def guitar_model():
    return train(plan_training(load_layout(GUITAR), TrainingOptions()))


@pytest.fixture
def saved(tmp_path, guitar_model) -> Path:
    path = tmp_path / "models" / "guitar.npz"
    path.parent.mkdir()
    save_model(guitar_model, path)
    return path


def metadata(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as archive:
        return json.loads(archive["metadata"].tobytes().decode("utf-8"))


# ----------------------------------------------------------------------------------------------
# Round trip


def test_round_trip_preserves_q_exactly(saved, guitar_model):
    loaded = load_model(saved)
    assert loaded.q.dtype == np.float32
    assert loaded.q.tobytes() == guitar_model.q.tobytes()
    assert loaded.q_stay.tobytes() == guitar_model.q_stay.tobytes()
    assert loaded.goals.tolist() == guitar_model.goals.tolist()
    assert loaded.rewards == guitar_model.rewards
    assert loaded.layout.names == guitar_model.layout.names
    assert loaded.layout.indptr.tolist() == guitar_model.layout.indptr.tolist()
    assert loaded.layout.targets.tolist() == guitar_model.layout.targets.tolist()
    assert loaded.layout.name == "guitar-factory"
    assert loaded.layout.content_hash == guitar_model.layout.content_hash
    assert loaded.layout.names[loaded.layout.top_priority] == "L6"
    assert loaded.options["seed"] == 0


def test_round_trip_gives_the_same_routes(saved, guitar_model):
    loaded = load_model(saved)
    layout = loaded.layout
    for start in range(layout.size):
        for goal in range(layout.size):
            assert plan_route(loaded, start, goal).stops == plan_route(guitar_model, start, goal).stops


def test_model_file_is_plain_arrays_without_pickles(saved, guitar_model):
    with np.load(saved, allow_pickle=False) as archive:
        assert set(archive.files) == {"q", "q_stay", "goals", "digests", "metadata"}
        assert all(archive[name].dtype != object for name in archive.files)
        assert archive["q"].shape == (9, guitar_model.layout.move_count)  # goal-major: one row per goal
        assert archive["q"].tobytes() == np.ascontiguousarray(guitar_model.q.T).tobytes()
    with zipfile.ZipFile(saved) as archive:
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_STORED}
        assert archive.testzip() is None  # every CRC right
    meta = metadata(saved)
    assert meta["format"] == "qroute-model"
    assert meta["format_version"] == 2
    assert meta["qroute_version"] == "0.2.0"
    assert meta["layout_hash"] == spec_hash(meta["layout"])
    assert (meta["goal_count"], meta["move_count"], meta["location_count"]) == (9, 16, 9)


def test_move_order_survives_the_file_when_the_layout_lists_neighbours_unsorted(tmp_path):
    # The Q rows follow the layout's CSR move order, which follows the order the spec lists things:
    # a file that sorted the spec's keys would pair the values with the wrong moves.
    layout = parse_layout_yaml(
        """
        locations: [S, H, G, A, B]
        adjacency: {S: [H, A], H: [G], A: [B], B: [G]}
        priorities: {G: 10}
    """.replace("        ", "")
    )
    model = train(plan_training(layout, TrainingOptions(method="value-iteration")))
    path = tmp_path / "unsorted.npz"
    save_model(model, path)
    loaded = open_model(path)
    assert loaded.layout.targets.tolist() == layout.targets.tolist()
    assert [loaded.layout.names[s] for s in plan_route(loaded, 0, layout.index("G")).stops] == ["S", "H", "G"]


def test_saving_twice_gives_identical_q(tmp_path, guitar_model):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    save_model(guitar_model, a)
    save_model(guitar_model, b)
    assert load_model(a).q.tobytes() == load_model(b).q.tobytes()


# ----------------------------------------------------------------------------------------------
# Files that are refused


def test_missing_model_file(tmp_path):
    path = tmp_path / "none.npz"
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: no model there; train one first with 'qroute train LAYOUT'"


def test_model_path_is_a_directory(tmp_path):
    with pytest.raises(ModelError) as err:
        load_model(tmp_path)
    assert str(err.value) == f"{tmp_path}: is a directory, not a model file"


def random_bytes(size: int = 5000) -> bytes:
    data = np.random.default_rng(42).integers(0, 256, size=size, dtype=np.uint8).tobytes()
    assert not data.startswith((b"PK", b"\x93NUMPY"))
    return data


def test_corrupt_file_of_random_bytes_is_refused(tmp_path):
    path = tmp_path / "random.npz"
    path.write_bytes(random_bytes())
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value).startswith(f"{path}: not a qroute model file, or a damaged one")


def test_corrupt_file_message_gives_no_unpickling_advice(tmp_path):
    path = tmp_path / "random.npz"
    path.write_bytes(random_bytes())
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert "pickle" not in str(err.value)


def test_empty_file_is_refused(tmp_path):
    path = tmp_path / "empty.npz"
    path.write_bytes(b"")
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value).startswith(f"{path}: not a qroute model file, or a damaged one")


@pytest.mark.parametrize("keep", ["first half", "all but the last 10 bytes"])
def test_truncated_model_is_refused(saved, tmp_path, keep):
    data = saved.read_bytes()
    cut = data[: len(data) // 2] if keep == "first half" else data[:-10]
    path = tmp_path / "truncated.npz"
    path.write_bytes(cut)
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value).startswith(f"{path}: not a qroute model file, or a damaged one")


def test_zip_that_is_not_a_qroute_model_is_refused(tmp_path):
    path = tmp_path / "foreign.npz"
    np.savez(path, weights=np.arange(6).reshape(2, 3), bias=np.zeros(3))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: not a qroute model file (it lacks digests, goals, metadata, q, q_stay)"


def test_npz_with_qroute_arrays_but_foreign_metadata_is_refused(saved, tmp_path):
    path = rewrite(saved, tmp_path / "other.npz", metadata=encoded({"format": "something-else"}))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: not a qroute model file"


def test_damaged_metadata_is_refused(saved, tmp_path):
    path = rewrite(saved, tmp_path / "meta.npz", metadata=np.frombuffer(b"\xff\xfe{not json", dtype=np.uint8))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the model's metadata is damaged (not JSON)"


def test_edited_layout_json_is_refused_by_its_hash(saved, tmp_path):
    meta = metadata(saved)
    meta["layout"]["adjacency"]["L1"] = {"L2": None, "L4": None}  # knock down a wall
    path = rewrite(saved, tmp_path / "edited.npz", metadata=encoded(meta))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the layout stored in the model does not match its hash; the file was altered or damaged"


def test_edited_layout_with_matching_layout_hash_is_refused_by_the_content_hash(saved, tmp_path):
    meta = metadata(saved)
    meta["layout"]["adjacency"]["L1"] = {"L2": None, "L4": None}
    meta["layout_hash"] = spec_hash(meta["layout"])
    path = rewrite(saved, tmp_path / "rehashed.npz", metadata=encoded(meta))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the model's contents do not match its content hash; the file was altered or damaged"


def test_edited_layout_with_every_hash_redone_is_refused_as_not_fitting(saved, tmp_path):
    meta = metadata(saved)
    meta["layout"]["adjacency"]["L1"] = {"L2": None, "L4": None}
    meta["layout_hash"] = spec_hash(meta["layout"])
    path = rewrite(saved, tmp_path / "resealed.npz", reseal=True, meta=meta)
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the model's Q-values do not fit its layout; the file was altered or damaged"


def test_q_of_the_wrong_shape_is_refused(saved, tmp_path):
    q = members(saved)["q"]
    path = rewrite(saved, tmp_path / "shape.npz", q=q[:, :-1].copy())
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the model's Q-values do not fit its layout; the file was altered or damaged"


def test_changed_q_is_refused_by_its_digest(saved, tmp_path):
    q = members(saved)["q"].copy()
    q[3, 2] += 1.0
    path = rewrite(saved, tmp_path / "edited.npz", q=q)
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the Q-values for goal 'L4' do not match their digest; the file was altered or damaged"


def test_non_finite_q_is_refused(saved, tmp_path):
    q = members(saved)["q"].copy()
    q[3, 2] = np.nan
    path = rewrite(saved, tmp_path / "nan.npz", reseal=True, q=q)
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: the model holds Q-values that are not finite numbers; train it again"


def test_future_format_version_is_refused(saved, tmp_path):
    meta = metadata(saved)
    meta["format_version"] = 99
    path = rewrite(saved, tmp_path / "future.npz", metadata=encoded(meta))
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert "model format version 99 is not supported" in str(err.value)
    assert str(err.value).startswith(f"{path}: ")


def test_refused_models_are_clean_cli_errors(run, saved, tmp_path):
    bad = tmp_path / "random.npz"
    bad.write_bytes(random_bytes())
    result = run(["route", "L9", "L1", "--model", bad])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr.startswith(f"error: {bad}: not a qroute model file, or a damaged one")
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr


# ----------------------------------------------------------------------------------------------
# Failed trainings leave the existing model alone; writes are atomic


@pytest.fixture
def models_dir(tmp_path) -> Path:
    d = tmp_path / "models"
    d.mkdir()
    return d


@pytest.fixture
def existing(run, models_dir) -> Path:
    path = models_dir / "model.npz"
    result = run(["train", GUITAR, "--model", path])
    assert result.exit_code == 0, result.stderr
    return path


def test_successful_train_leaves_only_the_model(existing, models_dir):
    assert sorted(os.listdir(models_dir)) == ["model.npz"]
    load_model(existing)


def test_successful_retrain_replaces_the_model(run, existing, models_dir, write_layout):
    other = write_layout("""
        locations: [A, B]
        adjacency:
          A: [B]
    """)
    result = run(["train", other, "--model", existing])
    assert result.exit_code == 0, result.stderr
    assert load_model(existing).layout.names == ("A", "B")
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


BROKEN = """
    locations: [L1, L2]
    adjacency:
      L1: [L3]
"""


@pytest.mark.parametrize(
    "args",
    [
        ["BROKEN"],
        ["MISSING"],
        [GUITAR, "--alpha", "0"],
        [GUITAR, "--gamma", "1.1"],
        [GUITAR, "--episodes", "0"],
        [GUITAR, "--epsilon", "1.5"],
        [GUITAR, "--goal", "L99"],
        [GUITAR, "--gamma", "1", "--rewards", "destination-bonus"],
        [GUITAR, "--rewards", "bogus"],
    ],
    ids=["broken-layout", "missing-layout", "alpha", "gamma", "episodes", "epsilon", "unknown-goal", "gamma-1-bonus", "bad-scheme"],
)
def test_failed_train_leaves_existing_model_unchanged(run, existing, models_dir, write_layout, tmp_path, args):
    before = existing.read_bytes()
    stat_before = existing.stat()
    if args[0] == "BROKEN":
        args = [write_layout(BROKEN, name="broken.yaml")] + args[1:]
    elif args[0] == "MISSING":
        args = [tmp_path / "missing.yaml"] + args[1:]
    result = run(["train", *args, "--model", existing])
    assert result.exit_code != 0
    assert existing.read_bytes() == before
    assert existing.stat().st_mtime_ns == stat_before.st_mtime_ns
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


def test_failed_train_exit_code_and_message(run, existing, write_layout):
    path = write_layout(BROKEN, name="broken.yaml")
    result = run(["train", path, "--model", existing])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr == f"error: {path}:3: 'adjacency' of 'L1' names unknown location 'L3'\n"


def test_write_failure_leaves_existing_model_and_no_temp_file(existing, models_dir, guitar_model, monkeypatch):
    before = existing.read_bytes()

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(qroute.model.trained.os, "fsync", disk_full)
    with pytest.raises(StorageError) as err:
        save_model(guitar_model, existing)
    assert str(err.value) == f"{existing}: cannot write the model: No space left on device; the model there was left as it was"
    assert existing.read_bytes() == before
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


def test_write_failure_through_the_cli(run, existing, models_dir, monkeypatch):
    before = existing.read_bytes()

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(qroute.model.trained.os, "fsync", disk_full)
    result = run(["train", GUITAR, "--model", existing, "--seed", "3"])
    assert result.exit_code == 1  # the work failed; the input was fine
    assert result.stdout == ""
    assert result.stderr.endswith(
        f"error: {existing}: cannot write the model: No space left on device; the model there was left as it was\n"
    )
    assert "Traceback" not in result.stderr
    assert existing.read_bytes() == before
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


def interrupt(*args, **kwargs):
    raise KeyboardInterrupt


def test_interrupted_write_leaves_existing_model_and_no_temp_file(run, existing, models_dir, monkeypatch):
    before = existing.read_bytes()
    monkeypatch.setattr(qroute.model.trained.os, "fsync", interrupt)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code == 130
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert existing.read_bytes() == before
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


def test_interrupted_write_says_so(run, existing, monkeypatch):
    monkeypatch.setattr(qroute.model.trained.os, "fsync", interrupt)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code == 130
    assert "error: interrupted" in result.stderr


def test_interrupted_training_leaves_existing_model(run, existing, models_dir, monkeypatch):
    import qroute.learning.training

    before = existing.read_bytes()
    monkeypatch.setattr(qroute.learning.training, "train", interrupt)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code != 0
    assert result.stdout == ""
    assert result.stderr.endswith(f"error: interrupted; the model at {existing} was left as it was\n")
    assert "Traceback" not in result.stderr
    assert existing.read_bytes() == before
    assert sorted(os.listdir(models_dir)) == ["model.npz"]


def test_interrupted_training_exits_130(run, existing, monkeypatch):
    import qroute.learning.training

    monkeypatch.setattr(qroute.learning.training, "train", interrupt)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code == 130


def test_first_write_failure_leaves_no_file_at_all(models_dir, guitar_model, monkeypatch):
    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(qroute.model.trained.os, "replace", disk_full)
    with pytest.raises(StorageError) as err:
        save_model(guitar_model, models_dir / "new.npz")
    assert str(err.value) == f"{models_dir / 'new.npz'}: cannot write the model: No space left on device; no model was saved"
    assert os.listdir(models_dir) == []


def test_model_path_that_is_a_directory_is_refused_on_save(guitar_model, models_dir):
    with pytest.raises(ModelError) as err:
        save_model(guitar_model, models_dir)
    assert str(err.value) == f"{models_dir}: is a directory; give a file path for the model"
    assert os.listdir(models_dir) == []


def test_save_to_a_missing_folder_is_refused(guitar_model, tmp_path):
    path = tmp_path / "deep" / "er" / "model.npz"
    with pytest.raises(ModelError) as err:
        save_model(guitar_model, path)
    assert str(err.value) == (
        f"{path}: the folder {path.parent} does not exist; create it first (qroute creates folders only for its default model location)"
    )
    assert not (tmp_path / "deep").exists()


def test_save_creates_missing_folders_where_allowed(guitar_model, tmp_path):
    path = tmp_path / "deep" / "er" / "model.npz"
    save_model(guitar_model, check_target(path, create_folders=True))
    assert os.listdir(path.parent) == ["model.npz"]
    assert load_model(path).q.tobytes() == guitar_model.q.tobytes()


def test_default_model_path_is_under_xdg_data_home(run, monkeypatch, tmp_path):
    monkeypatch.delenv("QROUTE_MODEL")
    result = run(["train", GUITAR])
    assert result.exit_code == 0, result.stderr
    expected = tmp_path / "xdg-data" / "qroute" / "model.npz"
    assert expected.is_file()
    assert f"model saved to {expected}" in result.stderr
    route = run(["route", "L9", "L1"])
    assert route.stdout == "L9 → L8 → L5 → L2 → L1\n"


def test_qroute_model_env_sets_the_model_path(run, model_path):
    assert run(["train", GUITAR]).exit_code == 0
    assert model_path.is_file()
    assert load_model(model_path).layout.name == "guitar-factory"
