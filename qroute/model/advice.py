"""The command that trains a model again: every ``qroute train`` option the model was trained with
that differs from its default, with the goals or the episodes a piece of advice changes.

Every message that tells a user to train again builds its command here (``retrain_command``), so
that following the advice trains the model the user had, plus the change asked: an untrained goal
(``route``, ``fleet``, ``lifelong``, ``check --scenarios``), more episodes (``route``, ``train``).
The options come from the model's metadata (``ModelOptions``, ``ModelOptions.asked``); a model
written before qroute recorded ``asked`` gets the options whose default does not depend on the
layout (method, exploration, temperature, seed, episodes) and, for a MovingAI map, its moves.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from qroute.layouts.layout import Layout
from qroute.model.records import ModelOptions, TrainingRecord


class Model(Protocol):
    """What advice reads of a ``trained.Model`` (which imports this module: no import back)."""

    layout: Layout
    goals: np.ndarray
    options: ModelOptions
    training: TrainingRecord


ADVISED_GOALS = 8  # up to this many goals, the advice spells out every --goal

# (option, key in ModelOptions.asked): in the order the command gives them, after the layout
_READING = (
    ("--moves", "moves"),
    ("--slip-to", "slip_to"),
    ("--passable", "passable"),
    ("--blocked", "blocked"),
    ("--goal-reward", "goal_reward"),
    ("--living-penalty", "living_penalty"),
    ("--move-reward", "move_reward"),
)
_CHOSEN = (
    ("--rewards", "rewards"),
    ("--gamma", "gamma"),
    ("--alpha", "alpha"),
    ("--epsilon", "epsilon"),
    ("--decay", "decay"),
    ("--precision", "precision"),
)
# (option, key in ModelOptions, default): options whose default is one value whatever the layout
_FIXED = (("--method", "method", "q-learning"), ("--explore", "explore", "epsilon"), ("--temperature", "temperature", 1.0))


def more_episodes(model: Model) -> int:
    """The episodes to advise when a training ran too few: twice as many, and at least 100 more."""
    ran = model.training.get("episodes") or model.options.get("episodes") or 0
    return max(2 * ran, ran + 100)


def retrain_command(
    model: Model,
    *,
    add_goals: Sequence[str] = (),
    scenarios: tuple[str, Sequence[int]] | None = None,
    every_goal: bool = False,
    episodes: int | None = None,
) -> str:
    """``qroute train LAYOUT ...`` with every option ``model`` was trained with that differs from
    its default, and:

    - ``add_goals``: these goals besides the trained ones (spelled out up to ``ADVISED_GOALS``
      goals, else a phrase that says to give a --goal for each trained goal);
    - ``scenarios``: the goals of this scenario file (path, buckets; no buckets: every line) instead;
    - ``every_goal``: every location instead;
    - else the goals as trained (the scenario file and buckets it was trained with, if any);
    - ``episodes``: this many episodes instead of the ones asked for (if any)."""
    options = model.options
    asked = _asked(model)
    names = model.layout.names
    trained = [names[g] for g in model.goals.tolist()]
    words = ["qroute", "train", _quoted(model.layout.source or "LAYOUT")]
    for option, key in _READING:
        if key in asked:
            words += [option, _quoted(asked[key])]
    phrase = ""
    if scenarios is not None:
        words += _scenario_words(*scenarios)
    elif every_goal:
        pass
    elif add_goals:
        wanted = trained + [g for g in dict.fromkeys(add_goals) if g not in trained]
        if len(trained) <= ADVISED_GOALS:
            words += [w for g in wanted for w in ("--goal", _quoted(g))]
        else:
            added = " ".join(f"--goal {_quoted(g)}" for g in wanted[len(trained) :])
            phrase = f" with a --goal for each of the {len(trained):,} trained goals ('qroute info' lists them) and {added}"
    elif "scenarios" in asked:
        words += _scenario_words(asked["scenarios"], asked.get("buckets", ()))
    elif options.get("goals"):
        if len(trained) <= ADVISED_GOALS:
            words += [w for g in trained for w in ("--goal", _quoted(g))]
        else:
            phrase = f" with a --goal for each of the {len(trained):,} trained goals ('qroute info' lists them)"
    for option, key, default in _FIXED:
        value = options.get(key)
        if _valid(value) and value != default:
            words += [option, _quoted(value)]
    for option, key in _CHOSEN:
        if key in asked:
            words += [option, _quoted(asked[key])]
    if "slip" in asked:
        words += ["--slip", _quoted(asked["slip"])]
    seed = options.get("seed")
    if _valid(seed) and seed != 0:
        words += ["--seed", _quoted(seed)]
    episodes = episodes if episodes is not None else options.get("episodes")
    if _valid(episodes):
        words += ["--episodes", _quoted(episodes)]
    return " ".join(words) + phrase


def _asked(model: Model) -> dict[str, Any]:
    """``ModelOptions.asked`` with values of the types qroute writes (a model file's metadata is
    not trusted: anything else is left out); for an older model, what its layout tells."""
    asked = model.options.get("asked")
    if not isinstance(asked, dict):
        source = model.layout.source or ""
        moves = model.layout.spec.get("moves") if isinstance(model.layout.spec, dict) else None
        return {"moves": 8} if source.lower().endswith(".map") and moves == 8 else {}
    kept: dict[str, Any] = {}
    for key, value in asked.items():
        if key == "buckets":
            if isinstance(value, list) and all(isinstance(b, int) and not isinstance(b, bool) for b in value):
                kept[key] = value
        elif _valid(value):
            kept[key] = value
    return kept


def _valid(value: object) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, (int, str))


def _scenario_words(path: str, buckets: Sequence[int]) -> list[str]:
    words = ["--scenarios", _quoted(path)]
    for bucket in sorted(set(buckets)):
        words += ["--bucket", str(bucket)]
    return words


def _quoted(value: object) -> str:
    """One word of the command: a number as it reads back exactly (1.0 as 1), text quoted for a shell."""
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 2**53 else repr(value)
    return shlex.quote(str(value))
