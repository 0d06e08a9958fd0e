"""Reading a user's input file without trusting it: regular files only, with a size cap.

A FIFO or a device given as a layout would block forever or stream without end (``/dev/urandom``),
so the file is opened without blocking, checked to be a regular file, and read only up to the cap
(a file that grows while it is read is still cut at the cap).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from qroute.errors import InputError, QrouteError

MIB = 1 << 20
INPUT_LIMIT = 64 * MIB  # pairs files and trip logs, stdin included: the same cap as layouts


def read_text_file(path: str | Path, limit: int, error: type[QrouteError], what: str = "layout file") -> str:
    """The UTF-8 text of ``path``, or ``error`` with a one-line message naming the file.

    Refused: a missing file, a directory, anything that is not a regular file (FIFO, socket,
    device), a file larger than ``limit`` bytes, a file that is not UTF-8."""
    path = Path(path)
    try:
        kind = os.stat(path).st_mode  # before opening: opening a socket fails, a device may have effects
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(kind):
        raise error(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(kind):
        raise error(f"{path}: is not a regular file (it is {_kind(kind)}); give a {what}")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{path}: is a directory, not a {what}")
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{path}: is not a regular file (it is {_kind(info.st_mode)}); give a {what}")
        if info.st_size > limit:
            size, cap = _size(info.st_size), _size(limit)
            if size == cap:  # "64 MiB, more than the 64 MiB": say the bytes instead
                size, cap = f"{info.st_size:,} bytes", f"{limit:,} bytes"
            raise error(f"{path}: the {what} is {size}, more than the {cap} qroute reads")
        with os.fdopen(fd, "rb", closefd=True) as stream:
            fd = -1
            data = stream.read(limit + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:
        raise error(f"{path}: the {what} is more than the {_size(limit)} qroute reads")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file (it is not UTF-8)") from None


def read_input(source: str, stdin=None, limit: int | None = None, what: str = "file", error: type[QrouteError] = InputError) -> str:
    """The UTF-8 text of a line-oriented input (``route --pairs``, a trip log): the file ``source``,
    or ``stdin`` (a binary or text stream) for ``-``; line ends are kept as they are (a quoted CSV
    field may hold a ``\r`` that universal-newline reading would turn into ``\n``).

    A regular file is read as ``read_text_file`` reads layouts; a pipe (a FIFO, ``<(command)``, stdin)
    is read up to ``limit`` bytes (default ``INPUT_LIMIT``), and more is refused. Devices, sockets
    and folders are refused."""
    limit = INPUT_LIMIT if limit is None else limit
    if source == "-":
        return _read_stream(stdin, "stdin", limit, what, error)
    try:
        kind = os.stat(source).st_mode
    except (OSError, ValueError):
        kind = None
    if kind is None or not stat.S_ISFIFO(kind):
        return read_text_file(source, limit, error, what)
    try:
        fd = os.open(source, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))  # a pipe: wait for its writer
    except OSError as exc:
        raise error(f"{source}: cannot read: {exc.strerror or exc}") from None
    try:
        if not stat.S_ISFIFO(os.fstat(fd).st_mode):
            raise error(f"{source}: is not a regular file (it is {_kind(os.fstat(fd).st_mode)}); give a {what}")
        with os.fdopen(fd, "rb", closefd=True) as stream:
            fd = -1
            return _read_stream(stream, source, limit, what, error)
    finally:
        if fd >= 0:
            os.close(fd)


def _read_stream(stream, label: str, limit: int, what: str, error: type[QrouteError]) -> str:
    if stream is None:
        raise error(f"{label}: there is no input to read")
    raw = getattr(stream, "buffer", stream)
    try:
        data = raw.read(limit + 1)
    except OSError as exc:
        raise error(f"{label}: cannot read: {exc.strerror or exc}") from None
    if isinstance(data, str):  # a text stream without a buffer (tests)
        data = data.encode("utf-8", "surrogateescape")
    if len(data) > limit:
        raise error(f"{label}: the input is more than the {_size(limit)} qroute reads")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{label}: not a text file (it is not UTF-8)") from None


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a plain file"


def _size(count: int) -> str:
    if count < MIB:
        return f"{count:,} bytes"
    return f"{count / MIB:.1f}".removesuffix(".0") + " MiB"
