"""The model file's metadata: what it holds, its content hash, and the checks a reader applies.

The metadata is one JSON document (member ``metadata.npy``). ``content_hash`` is the SHA-256 of
the canonical metadata without it (keys in the file's order, no spaces, ASCII), then the bytes of the
``goals``, ``q_stay`` and ``digests`` members; the digests are SHA-256s of the Q rows, so the hash
covers the whole model while a reader of one goal reads only the small members and that row.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from qroute.errors import shown
from qroute.layouts.layout import Layout
from qroute.mdp.environment import Rewards

FORMAT = "qroute-model"
FORMAT_VERSION = 2
ROW_DTYPE = np.dtype("<f4")  # the Q rows and stay values of a float32 model (every model written before float64 ones)
ROW_DTYPES: dict[str, np.dtype] = {"float32": ROW_DTYPE, "float64": np.dtype("<f8")}  # by the metadata's "precision" (absent: float32)
MEMBERS: dict[str, np.dtype]
MEMBERS = {"q": ROW_DTYPE, "q_stay": ROW_DTYPE, "goals": np.dtype("<i8"), "digests": np.dtype("u1"), "metadata": np.dtype("u1")}


class MetadataError(Exception):
    """Metadata that qroute did not write; the message says which field."""


def model_metadata(layout: Layout, rewards: Rewards, slip: float, options: Mapping[str, Any], training: Mapping[str, Any]) -> dict:
    """The metadata of a model to write (the writer adds the format, counts, time and hashes).

    A float64 model says so in ``precision``; a float32 one has no such field, as every model
    written before float64 ones, so that its file stays byte for byte what it was."""
    meta = {
        "layout": layout.spec,
        "layout_hash": layout.content_hash,
        "layout_source": layout.source,
        "rewards": rewards.as_dict(),
        "slip": float(slip),
        "options": options,
        "training": training,
    }
    if rewards.precision != "float32":
        meta["precision"] = rewards.precision
    return meta


def row_dtype(meta: Mapping[str, Any]) -> np.dtype:
    """The dtype of the Q rows and stay values of the model whose metadata is ``meta`` (raises
    MetadataError for a precision qroute does not write)."""
    precision = meta.get("precision", "float32")
    if not isinstance(precision, str) or precision not in ROW_DTYPES:
        raise MetadataError(f"precision is {_described(precision)}, not {' or '.join(ROW_DTYPES)}")
    return ROW_DTYPES[precision]


def all_different(values: np.ndarray) -> bool:
    """No value twice (a sort, not np.unique, which imports numpy.ma: 8 ms of every route's start)."""
    ordered = np.sort(values)
    return bool((ordered[1:] != ordered[:-1]).all())


def canonical(meta: dict) -> bytes:
    """The metadata as the content hash reads it: in the file's key order, which is not sorted,
    since the order of a spec's keys is the layout's move order, which the Q rows follow."""
    body = {k: v for k, v in meta.items() if k != "content_hash"}
    return json.dumps(body, separators=(",", ":"), ensure_ascii=True).encode("ascii")


def content_hash(meta: dict, goals: np.ndarray, q_stay: np.ndarray, digests: np.ndarray) -> str:
    """SHA-256 over the canonical metadata (without its content_hash) and the small members."""
    h = hashlib.sha256(canonical(meta))
    for part in (
        np.ascontiguousarray(goals, MEMBERS["goals"]),
        np.ascontiguousarray(q_stay, row_dtype(meta)),
        np.ascontiguousarray(digests, np.uint8),
    ):
        # an ndarray is a buffer; numpy's stubs say so only for Python >= 3.12
        h.update(part)  # type: ignore[arg-type]
    return h.hexdigest()


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


def _names(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _chunks(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(c, dict) and _count(c.get("first")) and _count(c.get("last")) for c in v)


_REQUIRED = (
    "qroute_version",
    "written_at",
    "layout",
    "layout_hash",
    "layout_source",
    "rewards",
    "slip",
    "options",
    "training",
    "goal_count",
    "move_count",
    "location_count",
    "content_hash",
)
_TOP = {
    "qroute_version": lambda v: isinstance(v, str) and len(v) <= 64,
    "written_at": lambda v: isinstance(v, str) and len(v) <= 64,
    "layout": lambda v: isinstance(v, dict),
    "layout_hash": lambda v: isinstance(v, str),
    "layout_source": lambda v: isinstance(v, str),
    "rewards": lambda v: isinstance(v, dict),
    "slip": lambda v: _number(v) and 0.0 <= v < 1.0,
    "options": lambda v: isinstance(v, dict),
    "training": lambda v: isinstance(v, dict),
    "goal_count": lambda v: _count(v) and v > 0,
    "move_count": _count,
    "location_count": lambda v: _count(v) and v > 0,
    "content_hash": lambda v: isinstance(v, str) and re.fullmatch(r"[0-9a-f]{64}", v) is not None,
    "precision": lambda v: isinstance(v, str) and v in ROW_DTYPES,  # optional: absent in float32 models
}
_REWARDS = {
    "scheme": lambda v: v in ("destination-bonus", "living-penalty"),
    "gamma": lambda v: _number(v) and 0.0 <= v <= 1.0,
    "move": _number,
    "goal": _number,
    "living_penalty": _number,
}
_OPTIONS = {  # fields a user asked for; unknown fields are kept as they are
    "method": lambda v: isinstance(v, str),
    "explore": lambda v: isinstance(v, str),
    "rewards": _optional(lambda v: isinstance(v, str)),
    "seed": _count,
    "episodes": _optional(_count),
    "alpha": _optional(_number),
    "gamma": _optional(_number),
    "epsilon": _optional(_number),
    "decay": _optional(_number),
    "temperature": _optional(_number),
    "slip": _optional(_number),
    "alpha_decay": lambda v: isinstance(v, bool),
    "goals": _optional(_names),
}
_TRAINING = {  # what a training did
    "episodes": _optional(_count),
    "budget": _optional(_count),
    "converged": lambda v: isinstance(v, bool),
    "seconds": _optional(lambda v: _number(v) and v >= 0),
    "longest_route": _optional(_count),
    "history": _chunks,
    "polish": lambda v: isinstance(v, dict) and all(_count(v.get(k)) for k in ("episodes", "goals", "failing")),
}


def _check_fields(section: dict, checks: dict, what: str) -> None:
    for key, ok in checks.items():
        if key in section and not ok(section[key]):
            raise MetadataError(f"{what}{key} is {_described(section[key])}")


def _described(value: Any) -> str:
    """A JSON value as a message shows it: strings quoted, numbers as JSON writes them."""
    if isinstance(value, str):
        return shown(value)
    if isinstance(value, (list, dict)):
        return f"a JSON {'list' if isinstance(value, list) else 'object'}"
    return json.dumps(value)  # null, true, 1.5, NaN, Infinity


def check_metadata(meta: dict) -> None:
    """Every field of version-2 metadata present, of the right type and in range; unknown fields of
    ``options`` and ``training`` are allowed (raises MetadataError)."""
    missing = [key for key in _REQUIRED if key not in meta]
    if missing:
        raise MetadataError(f"it lacks {', '.join(missing)}")
    _check_fields(meta, _TOP, "")
    rewards = meta["rewards"]
    if set(rewards) != set(_REWARDS):
        raise MetadataError(f"rewards has the fields {', '.join(sorted(rewards))}, not {', '.join(sorted(_REWARDS))}")
    _check_fields(rewards, _REWARDS, "rewards.")
    if rewards["scheme"] == "destination-bonus" and rewards["gamma"] >= 1.0:
        raise MetadataError("rewards.gamma is 1 with destination-bonus rewards, whose values it makes infinite")
    _check_fields(meta["options"], _OPTIONS, "options.")
    _check_fields(meta["training"], _TRAINING, "training.")
