"""Where a model may be saved, and the temporary files of saves.

Only a regular file that is a qroute model (of any version), an empty file, or nothing is ever
replaced: devices, FIFOs, sockets, folders, a path ending in '/', a file that is not a model (the
layout being trained, say) and a read-only file are refused before any work is done. A symlink is
written through: the new model replaces the link's target, and the link stays. Folders are created
only for the default location; an explicit path must name an existing folder.

A save writes ``.<name>.<pid>.<random>.tmp`` beside the file it replaces. A save that was killed
(kill -9, power loss) leaves that file behind; the next save to the same place removes it once no
process of that PID is alive (never the file of a live writer: concurrent trains keep working).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from qroute.errors import ModelError
from qroute.model.location import MODEL_ENV, default_model_path
from qroute.model.store.reading import file_kind, peek_model, place


class ModelTarget:
    """A checked place to save a model: ``path`` as the user named it, ``file`` the regular file
    that is replaced (a symlink's target), and what happened there, for truthful messages."""

    def __init__(self, path: Path, file: Path, existed: bool, create_folders: bool):
        self.path, self.file, self.existed, self.create_folders = path, file, existed, create_folders
        self.replaced = False  # set, with signals held, in the same step as the rename

    def __repr__(self) -> str:
        return f"ModelTarget({str(self.path)!r}, replaced={self.replaced})"


def model_target(option: str | os.PathLike | None = None) -> ModelTarget:
    """Where ``train`` saves: ``option`` (``--model``), else ``$QROUTE_MODEL``, else the default
    location, whose folders alone are created; checked with ``check_target``."""
    if option is not None:
        return check_target(option)
    if os.environ.get(MODEL_ENV):
        return check_target(os.environ[MODEL_ENV])
    return check_target(default_model_path(), create_folders=True)


def check_target(path: str | os.PathLike, create_folders: bool = False) -> ModelTarget:
    """Refuse, before any work, a model path that must not be written (module docstring)."""
    text = os.fspath(path)
    where = place(text)
    if not text:
        raise ModelError("the model path is empty; give a file path for the model")
    if text.endswith(("/", os.sep)):
        raise ModelError(f"{where}: ends with '/', so it names a folder; give a file path for the model")
    path = Path(text)
    file = Path(os.path.realpath(path))
    try:
        info = os.stat(file)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise ModelError(f"{where}: cannot use this model path: {exc.strerror or exc}") from None
    if info is not None:
        if stat.S_ISDIR(info.st_mode):
            raise ModelError(f"{where}: is a directory; give a file path for the model")
        if not stat.S_ISREG(info.st_mode):
            raise ModelError(f"{where}: is {file_kind(info.st_mode)}, not a regular file; qroute saves its model only to a regular file")
        if info.st_size and peek_model(file) is None:
            raise ModelError(
                f"{where}: exists and is not a qroute model; qroute replaces only its own model files, "
                "so choose another --model path or remove that file"
            )
        if not info.st_mode & 0o222 or not os.access(file, os.W_OK):
            raise ModelError(f"{where}: the model file is read-only; make it writable or choose another --model path")
    folder = file.parent
    if not folder.is_dir():
        if folder.exists() or not create_folders:
            raise ModelError(
                f"{where}: the folder {place(folder)} does not exist; create it first "
                "(qroute creates folders only for its default model location)"
            )
        while not folder.is_dir() and folder != folder.parent:
            folder = folder.parent
    if not os.access(folder, os.W_OK | os.X_OK):
        read_only = os.statvfs(folder).f_flag & os.ST_RDONLY
        raise ModelError(f"{where}: cannot write the model there: {'read-only file system' if read_only else 'permission denied'}")
    return ModelTarget(path, file, info is not None, create_folders)


_OWN_TEMP_FILES: set[str] = set()  # temporary files this process is writing now


def create_temp_file(file: Path) -> tuple[int, str]:
    """A new, empty temporary file beside ``file`` (mode 0600), registered as this process's."""
    while True:
        temp = str(file.parent / f".{file.name}.{os.getpid()}.{os.urandom(6).hex()}.tmp")
        try:
            fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600)
        except FileExistsError:
            continue
        _OWN_TEMP_FILES.add(temp)
        return fd, temp


def release_temp_file(temp: str, remove: bool) -> None:
    """Forget a temporary file of this process, removing it unless it was renamed into place."""
    if remove:
        try:
            os.unlink(temp)
        except OSError:
            pass
    _OWN_TEMP_FILES.discard(temp)


def _temp_pattern(file: Path) -> re.Pattern:
    return re.compile(rf"\.{re.escape(file.name)}\.(\d+)\.[0-9a-f]+\.tmp")


def remove_stale_temp_files(file: Path) -> list[str]:
    """Remove the temporary files of earlier writers to ``file`` whose process is gone."""
    removed: list[str]
    pattern, removed = _temp_pattern(file), []
    try:
        entries = list(os.scandir(file.parent))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if not match or not entry.is_file(follow_symlinks=False):
            continue
        pid = int(match.group(1))
        alive = entry.path in _OWN_TEMP_FILES if pid == os.getpid() else _process_alive(pid)
        if not alive:
            try:
                os.unlink(entry.path)
                removed.append(entry.name)
            except OSError:
                pass
    return removed


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    except (OverflowError, ValueError):
        return False  # a PID out of range is nobody's
    return True
