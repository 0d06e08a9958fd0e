"""The trained model and its file.

A model holds the Q-values (one per allowed move per trained goal, moves x goals), the layout's
spec (so ``route`` needs no layout file) and its content hash, the reward scheme, the options and
seed, and the qroute version. The file is a numpy ``.npz`` archive read with
``allow_pickle=False``: plain arrays plus one JSON document. It is written to a temporary file
beside the target and renamed over it, so a failed or interrupted run never leaves half a model.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from qroute import __version__
from qroute.environment import Q_DTYPE, Environment, Rewards
from qroute.errors import LayoutError, ModelError, RouteError
from qroute.layout import Layout, build_layout, spec_hash
from qroute.paths import MODEL_ENV, default_model_path  # noqa: F401 (part of this module's API)

FORMAT = "qroute-model"
FORMAT_VERSION = 1
@dataclass(eq=False)
class Model:
    layout: Layout
    goals: np.ndarray      # (G,) location ids, one Q column each
    q: np.ndarray          # (M, G) float32: Q(s, move) for each goal
    q_stay: np.ndarray     # (G,) float32: Q(goal, stay); 0 under living-penalty rewards
    rewards: Rewards
    slip: float
    options: dict          # what the user asked for: method, alpha, episodes, epsilon, seed, ...
    training: dict = field(default_factory=dict)  # what happened: episodes run, seconds, history
    version: str = __version__

    @cached_property
    def environment(self) -> Environment:
        return Environment(self.layout, self.goals, self.rewards, self.slip)

    @cached_property
    def _columns(self) -> dict[int, int]:
        return {int(g): i for i, g in enumerate(self.goals)}

    def column(self, goal: int) -> int:
        """The Q column of ``goal``, or an error naming the goals this model knows."""
        if goal not in self._columns:
            trained = ", ".join(self.layout.names[g] for g in self.goals[:8])
            more = f" and {len(self.goals) - 8} more" if len(self.goals) > 8 else ""
            raise RouteError(
                f"the model was not trained for goal '{self.layout.names[goal]}' (trained: {trained}{more}); "
                f"train with --goal {self.layout.names[goal]}"
            )
        return self._columns[goal]

    @cached_property
    def best_moves(self) -> np.ndarray:
        """The greedy move from every location for every goal, (N, G); -1 where none."""
        best = self.layout.move_table.best_moves(self.q)
        best[self.goals, np.arange(len(self.goals))] = -1  # at the destination the route ends
        return best

    @cached_property
    def next_hops(self) -> np.ndarray:
        """Where the greedy policy goes next, (N, G); the goal maps to itself, -1 where stuck."""
        best = self.best_moves
        targets = np.append(self.layout.targets, -1)  # best == -1 (no move) reads the -1 at the end
        nxt = targets[best]
        nxt[self.goals, np.arange(len(self.goals))] = self.goals
        return nxt


# ----------------------------------------------------------------------------------------------


def save_model(model: Model, path: str | Path) -> Path:
    """Write ``model`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path}: is a directory; give a file path for the model")
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "qroute_version": model.version,
        "layout": model.layout.spec,
        "layout_hash": model.layout.content_hash,
        "layout_source": model.layout.source,
        "rewards": model.rewards.as_dict(),
        "slip": model.slip,
        "options": model.options,
        "training": model.training,
    }
    arrays = {
        "q": np.ascontiguousarray(model.q, dtype=Q_DTYPE),
        "q_stay": np.ascontiguousarray(model.q_stay, dtype=Q_DTYPE),
        "goals": model.goals.astype(np.int64),
        "indptr": model.layout.indptr.astype(np.int64),
        "targets": model.layout.targets.astype(np.int32),
        "metadata": np.frombuffer(json.dumps(meta, ensure_ascii=False).encode("utf-8"), dtype=np.uint8),
    }
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise ModelError(f"{path}: cannot write the model there: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode(path))
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise ModelError(f"{path}: cannot write the model: {exc.strerror}") from None
        raise
    return path


def _file_mode(path: Path) -> int:
    """The mode a rewritten model keeps: the old file's, else what the umask allows (not mkstemp's 0600)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def check_writable(path: str | Path) -> Path:
    """Refuse, before any work is done, a model path that cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path}: is a directory; give a file path for the model")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise ModelError(f"{path}: cannot write the model there: permission denied")
    return path


def load_model(path: str | Path) -> Model:
    """Read and check a model file; refuse a missing, corrupt, truncated or foreign one."""
    path = Path(path)
    if not path.exists():
        raise ModelError(f"{path}: no model there; train one first with 'qroute train LAYOUT'")
    if path.is_dir():
        raise ModelError(f"{path}: is a directory, not a model file")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, ValueError, EOFError, KeyError):
        raise ModelError(f"{path}: not a qroute model file, or a damaged one") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot read the model: {exc.strerror or _short(exc)}") from None
    required = {"q", "q_stay", "goals", "indptr", "targets", "metadata"}
    if not required <= set(arrays):
        raise ModelError(f"{path}: not a qroute model file (it lacks {', '.join(sorted(required - set(arrays)))})")
    try:
        meta = json.loads(arrays["metadata"].tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ModelError(f"{path}: the model's metadata is damaged") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{path}: not a qroute model file")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ModelError(f"{path}: model format version {meta.get('format_version')} is not supported by qroute {__version__} (it reads version {FORMAT_VERSION}); train the model again")
    try:
        if spec_hash(meta["layout"]) != meta["layout_hash"]:
            raise ModelError(f"{path}: the layout stored in the model does not match its hash; the file was altered or damaged")
        layout = build_layout(meta["layout"], source=meta.get("layout_source", str(path)))
        rewards = Rewards(**meta["rewards"])
        slip = float(meta["slip"])
    except (KeyError, TypeError, ValueError, LayoutError) as exc:
        raise ModelError(f"{path}: the model's metadata is damaged ({_short(exc)})") from None
    q, q_stay, goals = arrays["q"], arrays["q_stay"], arrays["goals"]
    consistent = (
        np.array_equal(arrays["indptr"], layout.indptr)
        and np.array_equal(arrays["targets"], layout.targets)
        and q.dtype == Q_DTYPE and q_stay.dtype == Q_DTYPE
        and goals.ndim == 1 and q.shape == (layout.move_count, len(goals)) and q_stay.shape == (len(goals),)
        and (len(goals) == 0 or (goals.min() >= 0 and goals.max() < layout.size))
        and len(np.unique(goals)) == len(goals)
    )
    if not consistent:
        raise ModelError(f"{path}: the model's Q-values do not fit its layout; the file was altered or damaged")
    if not (np.isfinite(q).all() and np.isfinite(q_stay).all()):
        raise ModelError(f"{path}: the model holds Q-values that are not finite numbers; train it again")
    return Model(
        layout=layout, goals=goals.astype(np.int64), q=q, q_stay=q_stay, rewards=rewards, slip=slip,
        options=meta.get("options", {}), training=meta.get("training", {}), version=meta.get("qroute_version", "?"),
    )


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
