"""qroute.train tells a Python caller what qroute train tells a terminal: its warnings, as
qroute.TrainingWarning with the same text, and nothing when the training is clean."""

from __future__ import annotations

import warnings

import pytest
from helpers import GUITAR
from test_hazard_cutoff import WALL

import qroute


def test_a_clean_training_warns_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = qroute.train(qroute.load_layout(GUITAR))
    assert str(qroute.route(model, "L9", "L1")) == "L9 -> L8 -> L5 -> L2 -> L1"


def test_too_few_episodes_warn_with_the_command_lines_text(run, model_path):
    with pytest.warns(qroute.TrainingWarning) as caught:
        qroute.train(qroute.load_layout(GUITAR), episodes=1)
    assert len(caught) == 1
    cli = run(["train", GUITAR, "--episodes", "1"])
    assert f"warning: {caught[0].message}" in cli.stderr.splitlines()
    assert str(caught[0].message).endswith(
        "after 1 episodes; train with more --episodes (or leave it out to size the training from the layout)"
    )


def test_a_hazard_wall_is_warned_about_with_save_to_as_without(write_layout, tmp_path):
    layout = qroute.load_layout(write_layout(WALL.replace("HOLE", "r1c3: -100")))
    for save_to in (None, tmp_path / "walled.qmodel"):
        with pytest.warns(qroute.TrainingWarning, match=r"the hazards \(4 cells, worth -100\) cut 4 \(start, goal\) pairs off") as caught:
            qroute.train(layout, goals=["Goal"], save_to=save_to)
        assert caught[0].filename == __file__  # points at the caller's line
