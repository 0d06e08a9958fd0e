"""How much memory this process may still allocate, for the checks made before a large training."""

from __future__ import annotations

import os


def available_memory() -> int | None:
    """Bytes the machine has available (``MemAvailable``), or None where that cannot be told."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
