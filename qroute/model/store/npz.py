"""Numpy ``.npz`` archives as qroute writes and reads them: a zip of uncompressed ``.npy`` members.

Every member is stored (never deflated), so an array's bytes sit at a fixed place in the file and
any slice of it can be read with one ``os.pread`` without reading the rest. Reading trusts nothing:
the zip's central directory, each member's local header and each ``.npy`` header are checked
against each other and against the file's real size before a single array byte is read, so a
crafted file cannot make a reader decompress, allocate or seek beyond what the file holds.
"""

from __future__ import annotations

import io
import math
import os
import struct
import time
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np
import numpy.lib.format as npy

_LOCAL_HEADER = struct.Struct(zipfile.structFileHeader)  # type: ignore[attr-defined]  # a zipfile constant that typeshed does not list
_LOCAL_SIGNATURE = b"PK\x03\x04"
_NPY_HEADER_LIMIT = 10_000  # numpy's own default limit on a .npy header
_READ_CHUNK = 1 << 30  # the most one pread asks for (Linux caps a read near 2 GiB)


class ArchiveError(Exception):
    """The archive is not one qroute could have written; the message says what is wrong."""


@dataclass(frozen=True)
class StoredArray:
    """Where one member's array lies in the file, from its checked headers."""

    name: str  # the member's name without ``.npy``
    shape: tuple[int, ...]
    dtype: np.dtype
    offset: int  # file offset of the array's first byte
    nbytes: int


def list_arrays(file: BinaryIO, file_size: int) -> dict[str, StoredArray]:
    """Every ``.npy`` member of the zip archive ``file``, checked (module docstring)."""
    try:
        with zipfile.ZipFile(file) as archive:
            infos = archive.infolist()
    except zipfile.BadZipFile:
        raise ArchiveError("not a zip archive") from None
    except Exception as exc:  # zipfile meets damage with many exception types; none may escape
        raise ArchiveError(f"a damaged zip directory ({type(exc).__name__})") from None
    fd = file.fileno()
    arrays: dict[str, StoredArray] = {}
    extents: list[tuple[int, int]] = []
    for info in infos:
        name = info.filename
        if not name.endswith(".npy") or name[:-4] in arrays:
            raise ArchiveError(f"an unexpected member {name!r}" if not name.endswith(".npy") else f"member {name!r} twice")
        if info.compress_type != zipfile.ZIP_STORED:
            raise ArchiveError(f"member {name!r} is compressed")
        if info.flag_bits & 0x1:
            raise ArchiveError(f"member {name!r} is encrypted")
        if info.compress_size != info.file_size:
            raise ArchiveError(f"member {name!r} has two sizes")
        start = _data_offset(fd, info, file_size)
        end = start + info.file_size
        if end > file_size:
            raise ArchiveError(f"member {name!r} runs past the end of the file")
        extents.append((info.header_offset, end))
        arrays[name[:-4]] = _array_header(fd, name, start, info.file_size)
    extents.sort()
    if any(a_end > b_start for (_, a_end), (b_start, _) in zip(extents, extents[1:])):
        raise ArchiveError("members that overlap")
    return arrays


def _data_offset(fd: int, info: zipfile.ZipInfo, file_size: int) -> int:
    """Where a member's data starts: after its local header, whose name and method must agree."""
    at = info.header_offset
    if not 0 <= at <= file_size - _LOCAL_HEADER.size:
        raise ArchiveError(f"member {info.filename!r} starts outside the file")
    try:
        fields = _LOCAL_HEADER.unpack(os.pread(fd, _LOCAL_HEADER.size, at))
    except struct.error:  # the file shrank while being read
        raise ArchiveError(f"member {info.filename!r} has a damaged local header") from None
    signature, flags, method, name_length, extra_length = fields[0], fields[3], fields[4], fields[10], fields[11]
    name = os.pread(fd, name_length, at + _LOCAL_HEADER.size)
    try:
        local_name = name.decode("utf-8" if flags & 0x800 else "cp437")
    except UnicodeDecodeError:
        local_name = None
    if signature != _LOCAL_SIGNATURE or method != zipfile.ZIP_STORED or local_name != info.orig_filename:
        raise ArchiveError(f"member {info.filename!r} has a damaged local header")
    return at + _LOCAL_HEADER.size + name_length + extra_length


def _array_header(fd: int, name: str, start: int, size: int) -> StoredArray:
    head = io.BytesIO(os.pread(fd, min(size, 12 + _NPY_HEADER_LIMIT), start))
    try:
        readers = {(1, 0): npy.read_array_header_1_0, (2, 0): npy.read_array_header_2_0}
        with warnings.catch_warnings():  # a damaged header can make Python warn about its escapes
            warnings.simplefilter("ignore")
            shape, fortran_order, dtype = readers[npy.read_magic(head)](head, max_header_size=_NPY_HEADER_LIMIT)
    except Exception:  # numpy reports a bad header as ValueError, but a crafted one can raise more
        raise ArchiveError(f"member {name!r} is not a readable .npy array") from None
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None or fortran_order:
        raise ArchiveError(f"member {name!r} holds {dtype} values in a layout qroute never writes")
    if not all(isinstance(n, int) and n >= 0 for n in shape):
        raise ArchiveError(f"member {name!r} claims an impossible shape {shape}")
    header = head.tell()
    nbytes = math.prod(shape) * dtype.itemsize
    if header + nbytes != size:
        raise ArchiveError(f"member {name!r} claims shape {shape} but holds {size - header:,} bytes")
    return StoredArray(name[:-4], tuple(shape), dtype, start + header, nbytes)


def read_into(fd: int, offset: int, out: np.ndarray) -> np.ndarray:
    """Fill the C-contiguous ``out`` with the file's bytes at ``offset``; a short read is damage."""
    view = memoryview(out.reshape(-1).view(np.uint8))  # type: ignore[arg-type]  # an ndarray is a buffer; numpy's stubs say so only for Python >= 3.12
    done = 0
    while done < len(view):
        got = os.preadv(fd, [view[done : done + _READ_CHUNK]], offset + done)
        if got <= 0:
            raise ArchiveError("the file ends early (it was truncated while being read)")
        done += got
    return out


def read_array(fd: int, stored: StoredArray) -> np.ndarray:
    return read_into(fd, stored.offset, np.empty(stored.shape, dtype=stored.dtype))


# ----------------------------------------------------------------------------------------------


class ArchiveWriter:
    """Writes stored ``.npy`` members one after another, a big one in as many pieces as needed.

    Every entry carries ZIP64 sizes and offsets, so members and files beyond 4 GiB need no other
    path; each local header is written with its final sizes, and its CRC is filled in when the
    member is complete. Nothing is written after an error: the caller drops the file."""

    def __init__(self, file: BinaryIO):
        self._file = file
        self._entries: list[tuple[bytes, int, int, int]] = []  # name, header offset, size, crc
        self._dos_time, self._dos_date = _dos_timestamp()

    def add(self, name: str, array: np.ndarray) -> None:
        array = np.ascontiguousarray(array)
        with self.begin(name, array.dtype, array.shape) as member:
            member.write(array)

    def begin(self, name: str, dtype: np.dtype, shape: tuple[int, ...]) -> _MemberWriter:
        """Start member ``name``: its headers are written; the caller writes the array's bytes."""
        dtype = np.dtype(dtype)
        header = io.BytesIO()
        npy.write_array_header_1_0(header, {"descr": npy.dtype_to_descr(dtype), "fortran_order": False, "shape": tuple(shape)})
        npy_header = header.getvalue()
        size = len(npy_header) + math.prod(shape) * dtype.itemsize
        filename = f"{name}.npy".encode("ascii")
        offset = self._file.tell()
        extra = struct.pack("<HHQQ", 1, 16, size, size)
        self._file.write(
            _LOCAL_HEADER.pack(
                _LOCAL_SIGNATURE,
                _ZIP64_VERSION,
                0,
                0,
                zipfile.ZIP_STORED,
                self._dos_time,
                self._dos_date,
                0,
                0xFFFFFFFF,
                0xFFFFFFFF,
                len(filename),
                len(extra),
            )
        )
        self._file.write(filename + extra + npy_header)
        return _MemberWriter(self, filename, offset, size, size - len(npy_header), zlib.crc32(npy_header))

    def _finished(self, filename: bytes, offset: int, size: int, crc: int) -> None:
        end = self._file.tell()
        self._file.seek(offset + _CRC_AT)
        self._file.write(struct.pack("<L", crc))
        self._file.seek(end)
        self._entries.append((filename, offset, size, crc))

    def close(self) -> None:
        """Write the central directory (only once every member is complete)."""
        start = self._file.tell()
        for filename, offset, size, crc in self._entries:
            extra = struct.pack("<HHQQQ", 1, 24, size, size, offset)
            self._file.write(
                _CENTRAL_HEADER.pack(
                    b"PK\x01\x02",
                    _ZIP64_VERSION,
                    3,
                    _ZIP64_VERSION,
                    0,
                    0,
                    zipfile.ZIP_STORED,
                    self._dos_time,
                    self._dos_date,
                    crc,
                    0xFFFFFFFF,
                    0xFFFFFFFF,
                    len(filename),
                    len(extra),
                    0,
                    0,
                    0,
                    0o100644 << 16,
                    0xFFFFFFFF,
                )
            )
            self._file.write(filename + extra)
        end = self._file.tell()
        count = len(self._entries)
        self._file.write(
            struct.pack(
                zipfile.structEndArchive64,  # type: ignore[attr-defined]  # a zipfile constant that typeshed does not list
                b"PK\x06\x06",
                44,
                _ZIP64_VERSION,
                _ZIP64_VERSION,
                0,
                0,
                count,
                count,
                end - start,
                start,
            )
        )
        self._file.write(struct.pack(zipfile.structEndArchive64Locator, b"PK\x06\x07", 0, end, 1))  # type: ignore[attr-defined]  # a zipfile constant that typeshed does not list
        self._file.write(struct.pack(zipfile.structEndArchive, b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0))  # type: ignore[attr-defined]  # a zipfile constant that typeshed does not list


_ZIP64_VERSION = 45
_CRC_AT = 14  # where the CRC-32 sits in a local header
_CENTRAL_HEADER = struct.Struct(zipfile.structCentralDir)  # type: ignore[attr-defined]  # a zipfile constant that typeshed does not list


def _dos_timestamp() -> tuple[int, int]:
    t = time.localtime()
    return (t.tm_hour << 11) | (t.tm_min << 5) | (t.tm_sec // 2), ((max(t.tm_year, 1980) - 1980) << 9) | (t.tm_mon << 5) | t.tm_mday


class _MemberWriter:
    def __init__(self, archive: ArchiveWriter, filename: bytes, offset: int, size: int, nbytes: int, crc: int):
        self._archive, self._filename, self._offset, self._size = archive, filename, offset, size
        self._left, self._crc = nbytes, crc

    def write(self, data: np.ndarray) -> None:
        data = np.ascontiguousarray(data)
        if data.nbytes > self._left:
            raise ValueError("more bytes than the member's shape holds")
        if data.nbytes:
            self._archive._file.write(data)  # type: ignore[call-overload]  # an ndarray is a buffer; numpy's stubs say so only for Python >= 3.12
            self._crc = zlib.crc32(data, self._crc)  # type: ignore[arg-type]  # as above
        self._left -= data.nbytes

    def close(self) -> None:
        if self._left:
            raise ValueError(f"the member lacks {self._left:,} bytes of its shape")
        self._archive._finished(self._filename, self._offset, self._size, self._crc)

    def __enter__(self) -> _MemberWriter:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
