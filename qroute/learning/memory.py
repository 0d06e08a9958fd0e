"""How much memory this process may still use, for the checks made before large work.

``available_memory`` is the smallest of what the machine has free (MemAvailable), what the
process's address-space limit (``RLIMIT_AS``, as ``ulimit -v`` or ``prlimit --as`` set it) leaves
above the address space already in use, and what its control group's memory limit leaves (cgroup
v2 ``memory.max`` less ``memory.current``, or v1 ``memory.limit_in_bytes`` less
``memory.usage_in_bytes``). ``allocation_failure`` words a ``MemoryError`` that still happens as
the one-line resource error. Standard library only: the CLI calls this before numpy is imported.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from qroute.errors import ResourceError

_CGROUP_ROOT = Path("/sys/fs/cgroup")
_NO_LIMIT = 1 << 60  # cgroup v1 writes its "no limit" as a huge page-rounded number


@dataclass(frozen=True)
class MemoryBound:
    bytes: int
    what: str  # "the machine's free memory", "the process's address-space limit", "the control group's memory limit"


def memory_bounds() -> list[MemoryBound]:
    """Every bound that could be read, in no particular order (an unreadable one is left out)."""
    found = []
    for probe in (_machine_free, _address_space_left, _cgroup_left):
        try:
            bound = probe()
        except (OSError, ValueError, AttributeError):
            bound = None
        if bound is not None:
            found.append(bound)
    return found


def tightest_bound() -> MemoryBound | None:
    bounds = memory_bounds()
    return min(bounds, key=lambda b: b.bytes) if bounds else None


def available_memory() -> int | None:
    """Bytes this process may still allocate, the smallest bound; None when none can be read."""
    bound = tightest_bound()
    return None if bound is None else bound.bytes


def _machine_free() -> MemoryBound | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return MemoryBound(int(line.split()[1]) * 1024, "the machine's free memory")
    except OSError:
        pass
    return MemoryBound(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "the machine's free memory")


def _address_space_left() -> MemoryBound | None:
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    return MemoryBound(max(0, soft - _address_space_used()), "the process's address-space limit")


def _address_space_used() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def _own_cgroups() -> list[tuple[str, str]]:
    """(controllers, path) of each line of /proc/self/cgroup."""
    lines = []
    with open("/proc/self/cgroup") as f:
        for line in f:
            parts = line.rstrip("\n").split(":", 2)
            if len(parts) == 3:
                lines.append((parts[1], parts[2]))
    return lines


def _read_number(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    if not text or text == "max":
        return None
    return int(text)


def _cgroup_left() -> MemoryBound | None:
    lefts = []
    for controllers, path in _own_cgroups():
        relative = path.lstrip("/")
        if controllers == "":  # v2: the unified hierarchy, limits on this group and every parent
            base = _CGROUP_ROOT / "unified" if (_CGROUP_ROOT / "unified").is_dir() else _CGROUP_ROOT
            here = base / relative
            while True:
                limit, used = _read_number(here / "memory.max"), _read_number(here / "memory.current")
                if limit is not None and limit < _NO_LIMIT:
                    lefts.append(max(0, limit - (used or 0)))
                if here == base or base not in here.parents:
                    break
                here = here.parent
        elif "memory" in controllers.split(","):  # v1
            for here in (_CGROUP_ROOT / "memory" / relative, _CGROUP_ROOT / "memory"):
                limit = _read_number(here / "memory.limit_in_bytes")
                if limit is not None and limit < _NO_LIMIT:
                    used = _read_number(here / "memory.usage_in_bytes") or 0
                    lefts.append(max(0, limit - used))
                    break
    return MemoryBound(min(lefts), "the control group's memory limit") if lefts else None


def allocation_failure(exc: MemoryError) -> ResourceError:
    """A ``MemoryError`` (numpy's ``_ArrayMemoryError`` included) as the one-line resource error."""
    size = getattr(exc, "_total_size", None)
    asked = f"could not allocate {_size(size)}" if isinstance(size, int) and size > 0 else "an allocation failed"
    bound = tightest_bound()
    have = f"; about {_size(bound.bytes)} is left ({bound.what})" if bound is not None else ""
    return ResourceError(f"out of memory: {asked}{have}; the model file is unchanged")


def _size(n: int) -> str:
    if n >= 1 << 60:
        return f"{n / (1 << 60):.2f} EiB"
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"
