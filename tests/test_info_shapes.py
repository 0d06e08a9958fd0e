"""``qroute info`` on every shape of training metadata the validator accepts (issue 21): output,
never a traceback. Fields the text form cannot word are shown as '?'; a training check that is not
what ``train`` writes is left out of the text form and shown as it is in JSON."""

from __future__ import annotations

import json

import pytest
from crafting import guitar_model, members, metadata_of, rewrite, saved  # noqa: F401
from helpers import invoke


def _with_training(saved, tmp_path, training: dict):
    meta = metadata_of(members(saved))
    meta["training"] = training
    return rewrite(saved, tmp_path / "crafted.npz", reseal=True, meta=meta)


SHAPES = [
    {},
    {"episodes": None},
    {"episodes": None, "converged": True, "seconds": None},
    {"episodes": 5, "check": 1},
    {"episodes": 5, "check": "all fine"},
    {"episodes": 5, "check": {}},
    {"episodes": 5, "check": {"pairs": None, "optimal": 1, "measure": "hops"}},
    {"episodes": 5, "check": {"pairs": 3, "optimal": 7, "measure": "hops"}},
    {"episodes": 5, "check": {"pairs": 3, "optimal": 2, "measure": 4}},
    {"episodes": 5, "check": [1, 2]},
    {"history": []},
]


@pytest.mark.parametrize("training", SHAPES, ids=[json.dumps(s) for s in SHAPES])
def test_info_words_every_training_shape_the_validator_accepts(saved, tmp_path, training):
    crafted = _with_training(saved, tmp_path, training)
    before = crafted.read_bytes()
    text = invoke(["info", "--model", crafted])
    assert text.exit_code == 0, text.stderr
    assert "Traceback" not in text.stderr and text.stderr == ""
    trained = next(line for line in text.stdout.splitlines() if line.startswith("trained"))
    if training.get("episodes") is None:
        assert "? episodes" in trained
    assert not any(line.startswith("routes") for line in text.stdout.splitlines())
    shown = invoke(["info", "--model", crafted, "--format", "json"])
    assert shown.exit_code == 0 and "Traceback" not in shown.stderr
    assert json.loads(shown.stdout)["check"] == training.get("check")
    assert crafted.read_bytes() == before


def test_info_still_words_the_check_train_writes(saved, tmp_path):
    crafted = _with_training(saved, tmp_path, {"episodes": 5, "converged": False, "check": {"pairs": 4, "optimal": 3, "measure": "hops"}})
    text = invoke(["info", "--model", crafted])
    assert text.exit_code == 0
    assert "routes     75.0% shortest (hops): 3 of 4 trained pairs, when trained" in text.stdout
    assert "q-learning, 5 episodes (budget used)" in text.stdout
