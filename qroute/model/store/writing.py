"""Writing a model file: streamed goal by goal into a temporary file, checked, then renamed.

The writer never holds more than the rows it is given, so a training that produces its goals in
shards (issue 11: one Dask worker per shard) can stream them in as they come. Before the rename the
finished file is read back as a reader would read it, every row against its digest: a model that
would not load never replaces one that does.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
from typing import BinaryIO

import numpy as np

from qroute.errors import LayoutError, ModelError, StorageError, shown
from qroute.layouts.layout import Layout, build_layout
from qroute.model.location import kept_mode
from qroute.model.store.meta import FORMAT, FORMAT_VERSION, MEMBERS, MetadataError, all_different, check_metadata, content_hash, row_dtype
from qroute.model.store.npz import ArchiveWriter
from qroute.model.store.reading import ModelFile, place
from qroute.model.store.signals import signals_held
from qroute.model.store.targets import ModelTarget, check_target, create_temp_file, release_temp_file, remove_stale_temp_files
from qroute.version import __version__


class ModelWriter:
    """Streams a model into ``target`` (a path, or a ``ModelTarget`` from ``check_target``).

        with ModelWriter(path, model_metadata(...), goals, layout.move_count) as writer:
            writer.write(rows, stays)      # (k, M) rows and (k,) stay values, in goal order

    Leaving the block without an exception finishes the file, checks that it loads, and renames it
    over the target; an exception (or signal) before the rename removes the temporary file and
    leaves the old model. ``layout``, when given, saves rebuilding it from the metadata's spec.
    Rows are stored as float32, or float64 where the metadata's ``precision`` says so.
    """

    def __init__(self, target: ModelTarget | str | os.PathLike, metadata: dict, goals, move_count: int, layout: Layout | None = None):
        self.target = target if isinstance(target, ModelTarget) else check_target(target)
        self.where = place(self.target.path)
        self.goals = np.ascontiguousarray(goals, dtype=MEMBERS["goals"])
        self.move_count = int(move_count)
        self.metadata = dict(metadata)
        self.layout = layout if layout is not None else self._layout(metadata)
        g = len(self.goals)
        if not (
            g
            and self.move_count == self.layout.move_count
            and self.goals.min() >= 0
            and self.goals.max() < self.layout.size
            and all_different(self.goals)
        ):
            raise ModelError(f"{self.where}: not saved: the goals or moves do not fit the layout")
        try:  # fail now, not after every row was streamed, if the metadata would not load
            check_metadata(self._final_metadata(content_hash="0" * 64))
        except MetadataError as exc:
            raise ModelError(f"{self.where}: not saved: its metadata would not load ({exc})") from None
        self.dtype = row_dtype(self.metadata)  # checked with the metadata above
        self.q_stay = np.zeros(g, dtype=self.dtype)
        self.digests = np.zeros((g, 32), dtype=np.uint8)
        self.rows_written = 0
        self._temp: str | None = None
        self._file: BinaryIO | None = None

    def _layout(self, metadata: dict) -> Layout:
        try:
            return build_layout(metadata["layout"], source=metadata.get("layout_source", "<layout>"))
        except (KeyError, LayoutError) as exc:
            raise ModelError(f"{self.where}: not saved: the layout does not build ({exc})") from None

    def __enter__(self) -> ModelWriter:
        self._recheck()
        folder = self.target.file.parent
        try:
            if self.target.create_folders:
                folder.mkdir(parents=True, exist_ok=True)
            remove_stale_temp_files(self.target.file)
            fd, self._temp = create_temp_file(self.target.file)
            self._file = os.fdopen(fd, "wb")
            self._archive = ArchiveWriter(self._file)
            self._rows = self._archive.begin("q", self.dtype, (len(self.goals), self.move_count))
        except BaseException as exc:
            self._abort()
            if isinstance(exc, OSError):
                raise self._storage_error(exc) from None
            raise
        return self

    def write(self, rows, q_stay) -> None:
        """The next goals' rows, (k, M), and stay values, (k,)."""
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        q_stay = np.asarray(q_stay, dtype=self.dtype).reshape(-1)
        first, k = self.rows_written, len(rows)
        if rows.ndim != 2 or rows.shape[1] != self.move_count or len(q_stay) != k or first + k > len(self.goals):
            raise ValueError(f"rows {first}..{first + k} do not fit a model of {len(self.goals)} goals")
        finite = np.isfinite(rows).all(axis=1) & np.isfinite(q_stay)
        if not finite.all():
            goal = self.layout.names[int(self.goals[first + int(np.flatnonzero(~finite)[0])])]
            raise ModelError(
                f"{self.where}: not saved: the training gave Q-values that are not finite numbers for goal {shown(goal)} "
                f"(rewards or distances beyond {self._range()}); the model there was left as it was"
            )
        for i, row in enumerate(rows):
            self.digests[first + i] = np.frombuffer(hashlib.sha256(row).digest(), dtype=np.uint8)
        self.q_stay[first : first + k] = q_stay
        try:
            self._rows.write(rows)
        except OSError as exc:
            raise self._storage_error(exc) from None
        self.rows_written += k

    def _range(self) -> str:
        return "float64's range, about 1.8e308" if self.dtype.itemsize == 8 else "float32's range, about 3.4e38"

    def __exit__(self, kind, value, tb) -> None:
        if kind is not None:
            self._abort()
            return
        if self.rows_written != len(self.goals):
            self._abort()
            raise ValueError(f"the writer got {self.rows_written} of {len(self.goals)} goals' rows; nothing was saved")
        try:
            assert self._temp is not None  # __enter__ created it, or the with block did not run
            self._finish()
            self._check_written()
            self._recheck()
            with signals_held():
                os.replace(self._temp, self.target.file)
                self.target.replaced = True
            release_temp_file(self._temp, remove=False)
            self._sync_folder()
        except BaseException as exc:
            self._abort()
            if isinstance(exc, OSError):
                raise self._storage_error(exc) from None
            raise

    def _finish(self) -> None:
        assert self._file is not None and self._temp is not None  # __enter__ created both
        self._rows.close()
        meta = self._final_metadata()
        meta["content_hash"] = content_hash(meta, self.goals, self.q_stay, self.digests)
        for name, array in (("q_stay", self.q_stay), ("goals", self.goals), ("digests", self.digests)):
            self._archive.add(name, array)
        text = json.dumps(meta, separators=(",", ":"), ensure_ascii=True)  # key order kept: it is the move order
        self._archive.add("metadata", np.frombuffer(text.encode("ascii"), dtype=np.uint8))
        self._archive.close()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.chmod(self._temp, kept_mode(self.target.file))

    def _final_metadata(self, **extra) -> dict:
        meta = {k: v for k, v in self.metadata.items() if k != "content_hash"}
        meta.update(
            format=FORMAT,
            format_version=FORMAT_VERSION,
            qroute_version=__version__,
            written_at=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            goal_count=len(self.goals),
            move_count=self.move_count,
            location_count=self.layout.size,
            **extra,
        )
        return meta

    def _check_written(self) -> None:
        """The last line of defence: the file must load, every row, before it replaces anything."""
        assert self._temp is not None  # __enter__ created it
        try:
            with ModelFile(self._temp, label=self.target.path) as written:
                written.verify()
        except ModelError as exc:
            raise ModelError(
                f"{self.where}: not saved, as the written model would not load ({exc}); the model there was left as it was"
            ) from None

    def _recheck(self) -> None:
        """Check the target again (it may have changed during a long training); a symlink may point
        elsewhere now. The caller's ModelTarget stays the one that records what happened."""
        self.target.file = check_target(self.target.path, self.target.create_folders).file

    def _sync_folder(self) -> None:
        try:
            fd = os.open(self.target.file.parent, os.O_RDONLY | os.O_DIRECTORY)
        except OSError:
            return
        try:
            os.fsync(fd)
        except OSError:
            pass  # some file systems cannot sync a folder; the rename is still atomic
        finally:
            os.close(fd)

    def _abort(self) -> None:
        if self._file is not None and not self._file.closed:
            try:
                self._file.close()
            except OSError:
                pass
        if self._temp is not None:
            release_temp_file(self._temp, remove=not self.target.replaced)

    def _storage_error(self, exc: OSError) -> StorageError:
        left = "the model there was left as it was" if self.target.existed else "no model was saved"
        return StorageError(f"{self.where}: cannot write the model: {exc.strerror or exc}; {left}")
