"""Reading a model file: everything checked before use, the Q rows one goal at a time.

Opening reads the archive's structure, the metadata, goals, q_stay and digests, checks them against
the content hash and the metadata's rules, and rebuilds the layout from its spec; a Q row is read
only when asked for, by offset, and checked against its digest. Whatever is wrong with a file, the
reader says so in one line (a ``ModelError``); it never blocks on a FIFO or device.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from qroute.errors import LayoutError, ModelError, shown
from qroute.layouts.layout import build_layout, spec_hash
from qroute.mdp.environment import Rewards
from qroute.model.store.meta import FORMAT, FORMAT_VERSION, MEMBERS, MetadataError, all_different, check_metadata, content_hash, row_dtype
from qroute.model.store.npz import ArchiveError, StoredArray, list_arrays, read_array, read_into
from qroute.version import __version__

_CHUNK_BYTES = 64 << 20  # ``verify`` reads rows in pieces of about this size
_PIECE_BYTES = 8 << 20  # ... and ``read_rows`` in pieces of about this size, on
_THREADS = min(4, os.cpu_count() or 1)  # this many threads


def place(path: str | os.PathLike) -> str:
    """A path as messages show it: as typed, unless it holds characters that would break the line."""
    text = str(path)
    return text if text.isprintable() else shown(text)


def file_kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a directory"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def open_regular(path: Path) -> int:
    """A read-only descriptor of the regular file at ``path``; never blocks on a FIFO or device."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ModelError(f"{place(path)}: no model there; train one first with 'qroute train LAYOUT'") from None
    except OSError as exc:
        raise ModelError(f"{place(path)}: cannot read the model: {exc.strerror or exc}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise ModelError(
            f"{place(path)}: is a directory, not a model file"
            if stat.S_ISDIR(mode)
            else f"{place(path)}: is {file_kind(mode)}, not a model file"
        )
    return fd


def read_metadata(fd: int, arrays: dict[str, StoredArray]) -> Any:
    stored = arrays["metadata"]
    if stored.dtype != MEMBERS["metadata"] or len(stored.shape) != 1:
        raise MetadataError("not a JSON byte string")
    try:
        return json.loads(read_array(fd, stored).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise MetadataError("not JSON") from None
    except RecursionError:
        raise MetadataError("nested too deeply") from None


def peek_model(path: str | os.PathLike) -> dict | None:
    """The metadata of the qroute model at ``path`` (any format version), unverified; else None."""
    try:
        fd = open_regular(Path(path))
    except ModelError:
        return None
    try:
        with os.fdopen(os.dup(fd), "rb") as file:
            meta = read_metadata(fd, list_arrays(file, os.fstat(fd).st_size))
        return meta if isinstance(meta, dict) and meta.get("format") == FORMAT else None
    except (ArchiveError, MetadataError, KeyError, OSError):
        return None
    finally:
        os.close(fd)


def _version_text(version: Any) -> str:
    text = str(version)
    return text if re.fullmatch(r"[0-9A-Za-z.+-]{1,32}", text) else shown(text)


class ModelFile:
    """An open, checked model file whose Q rows are read on demand (module docstring).

    Opening reads and checks everything but the rows: the archive's structure, the metadata, goals,
    q_stay and digests against the content hash, and the layout rebuilt from its spec. Each row read
    is checked against its digest. The descriptor stays open, so a model replaced on disk meanwhile
    does not change what this reader sees.
    """

    def __init__(self, path: str | os.PathLike, label: str | os.PathLike | None = None):
        self.path = Path(path)
        self.label = place(label if label is not None else path)
        self._fd = open_regular(self.path)
        try:
            self._open()
        except ModelError:
            self.close()
            raise
        except ArchiveError as exc:
            self.close()
            raise self._refuse(f"not a qroute model file, or a damaged one ({exc})") from None
        except Exception as exc:  # a last net: no file, however crafted, may end in a traceback
            self.close()
            raise self._refuse(f"not a qroute model file, or a damaged one ({type(exc).__name__})") from None
        except BaseException:
            self.close()
            raise

    def _refuse(self, problem: str) -> ModelError:
        return ModelError(f"{self.label}: {problem}")

    def _open(self) -> None:
        fd = self._fd
        size = os.fstat(fd).st_size
        if os.pread(fd, 6, 0) == b"\x93NUMPY":
            raise self._refuse("not a qroute model file (it is a single numpy .npy array, not a model archive)")
        try:
            with os.fdopen(os.dup(fd), "rb") as file:
                arrays = list_arrays(file, size)
        except (ArchiveError, OSError) as exc:
            raise self._refuse(f"not a qroute model file, or a damaged one ({exc})") from None
        if "metadata" not in arrays:
            raise self._refuse(f"not a qroute model file (it lacks {', '.join(sorted(set(MEMBERS) - set(arrays)))})")
        try:
            meta = read_metadata(fd, arrays)
        except MetadataError as exc:
            raise self._refuse(f"the model's metadata is damaged ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise self._refuse("not a qroute model file")
        version = meta.get("format_version")
        if version == 1:
            raise self._refuse(
                f"this model was written by qroute {_version_text(meta.get('qroute_version'))} in model format 1, "
                f"which qroute {__version__} does not read; train it again with 'qroute train LAYOUT'"
            )
        if version != FORMAT_VERSION:
            raise self._refuse(
                f"model format version {_version_text(version)} is not supported by qroute {__version__} "
                f"(it reads version {FORMAT_VERSION}); train the model again"
            )
        if set(arrays) != set(MEMBERS):
            missing, extra = set(MEMBERS) - set(arrays), set(arrays) - set(MEMBERS)
            raise self._refuse(
                f"not a qroute model file (it lacks {', '.join(sorted(missing))})"
                if missing
                else f"the model file holds members qroute never writes ({', '.join(sorted(extra))}); it was altered or damaged"
            )
        try:
            self.dtype = row_dtype(meta)  # float32 rows, or float64 where the metadata says so
        except MetadataError as exc:
            raise self._refuse(f"the model's metadata is damaged ({exc}); the file was altered or damaged") from None
        self._read_small_members(arrays)
        try:
            layout_matches = spec_hash(meta["layout"]) == meta["layout_hash"]
        except Exception:  # absent, or not hashable as a spec
            layout_matches = False
        if not layout_matches:
            raise self._refuse("the layout stored in the model does not match its hash; the file was altered or damaged")
        try:
            matches = content_hash(meta, self.goals, self.q_stay, self._digests) == meta.get("content_hash")
        except (ValueError, TypeError, RecursionError):
            matches = False
        if not matches:
            raise self._refuse("the model's contents do not match its content hash; the file was altered or damaged")
        try:
            check_metadata(meta)
        except MetadataError as exc:
            raise self._refuse(f"the model's metadata is damaged ({exc}); the file was altered or damaged") from None
        self._build(meta)

    def _read_small_members(self, arrays: dict[str, StoredArray]) -> None:
        goals_stored = arrays["goals"]
        g = goals_stored.shape[0] if len(goals_stored.shape) == 1 else -1
        expected = {"goals": (g,), "q_stay": (g,), "digests": (g, 32)}
        q = arrays["q"]
        dtypes = MEMBERS | {"q": self.dtype, "q_stay": self.dtype}  # the rows and stays of the model's precision, both
        fits = g >= 0 and all(arrays[name].dtype == dtypes[name] for name in MEMBERS) and len(q.shape) == 2 and q.shape[0] == g
        if not fits or any(arrays[name].shape != shape for name, shape in expected.items()):
            raise self._refuse("the model's arrays do not fit together; the file was altered or damaged")
        self._q = q
        self.goals = read_array(self._fd, goals_stored)
        self.q_stay = read_array(self._fd, arrays["q_stay"])
        self._digests = read_array(self._fd, arrays["digests"])

    def _build(self, meta: dict) -> None:
        try:
            layout = build_layout(meta["layout"], source=meta["layout_source"])
        except LayoutError as exc:
            raise self._refuse(f"the model's layout is damaged ({exc})") from None
        except Exception as exc:  # a crafted spec can break the builder in ways a YAML file cannot
            raise self._refuse(f"the model's layout is damaged ({type(exc).__name__})") from None
        goals = self.goals
        g, m = self._q.shape
        consistent = (
            m == layout.move_count
            and meta["move_count"] == m
            and meta["goal_count"] == g
            and meta["location_count"] == layout.size
            and goals.min() >= 0
            and goals.max() < layout.size
            and all_different(goals)
        )
        if not consistent:
            raise self._refuse("the model's Q-values do not fit its layout; the file was altered or damaged")
        if not np.isfinite(self.q_stay).all():
            raise self._refuse("the model holds Q-values that are not finite numbers; train it again")
        self.meta = meta
        self.layout = layout
        self.goals = goals.astype(np.int64)
        self.rewards = Rewards(**meta["rewards"], precision="float64" if self.dtype.itemsize == 8 else "float32")
        self.slip = float(meta["slip"])
        self.options = meta["options"]
        self.training = meta["training"]
        self.version = meta["qroute_version"]

    @property
    def move_count(self) -> int:
        return self._q.shape[1]

    def read_rows(self, columns) -> np.ndarray:
        """The Q rows of these goal columns, (k, M) float32 (float64 in a float64 model), each checked
        against its digest.

        Rows are read in runs of consecutive columns, one pread per piece; many pieces are read
        and hashed by a few threads at once (both release the GIL)."""
        columns = np.asarray(columns, dtype=np.int64).reshape(-1)
        unique, inverse = np.unique(columns, return_inverse=True)
        block = np.empty((len(unique), self.move_count), dtype=self.dtype)
        row_bytes = self.move_count * self.dtype.itemsize
        per_piece = max(1, _PIECE_BYTES // max(1, row_bytes))
        run_starts = np.flatnonzero(np.diff(unique, prepend=-2) != 1)
        pieces = [
            (first, min(first + per_piece, stop))
            for start, stop in zip(run_starts.tolist(), np.append(run_starts[1:], len(unique)).tolist())
            for first in range(start, stop, per_piece)
        ]

        def read_piece(piece: tuple[int, int]) -> int | None:
            first, stop = piece
            read_into(self._fd, self._q.offset + int(unique[first]) * row_bytes, block[first:stop])
            for i in range(first, stop):
                if hashlib.sha256(block[i]).digest() != self._digests[unique[i]].tobytes():
                    return int(unique[i])
            return None

        try:
            if len(pieces) > 1 and _THREADS > 1:
                from concurrent.futures import ThreadPoolExecutor  # only here: its import costs a route 6 ms

                with ThreadPoolExecutor(min(_THREADS, len(pieces))) as pool:
                    damaged = [c for c in pool.map(read_piece, pieces) if c is not None]
            else:
                damaged = [c for c in map(read_piece, pieces) if c is not None]
        except (ArchiveError, OSError) as exc:
            raise self._refuse(f"cannot read the model's Q-values ({exc})") from None
        if damaged:
            name = shown(self.layout.names[int(self.goals[damaged[0]])])
            raise self._refuse(f"the Q-values for goal {name} do not match their digest; the file was altered or damaged")
        if block.size and not (np.isfinite(block.min()) and np.isfinite(block.max())):  # min/max carry any NaN
            raise self._refuse("the model holds Q-values that are not finite numbers; train it again")
        if len(unique) == len(columns) and np.array_equal(unique, columns):
            return block
        return block[inverse.reshape(-1)]

    def read_all(self) -> np.ndarray:
        """Every row, (G, M), each checked."""
        return self.read_rows(np.arange(len(self.goals)))

    def verify(self) -> None:
        """Check every row against its digest, a piece at a time (nothing is kept)."""
        step = max(1, _CHUNK_BYTES // max(1, self.move_count * self.dtype.itemsize))
        for first in range(0, len(self.goals), step):
            self.read_rows(np.arange(first, min(first + step, len(self.goals))))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __del__(self) -> None:
        fd = getattr(self, "_fd", -1)
        if fd >= 0:
            os.close(fd)

    def __enter__(self) -> ModelFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
