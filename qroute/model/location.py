"""Where qroute keeps its model by default, and the mode a rewritten file keeps (no heavy imports:
the CLI's help text uses this)."""

from __future__ import annotations

import os
from pathlib import Path

MODEL_ENV = "QROUTE_MODEL"


def default_model_path() -> Path:
    """``$QROUTE_MODEL``, else ``$XDG_DATA_HOME/qroute/model.npz`` (``~/.local/share`` by default)."""
    if os.environ.get(MODEL_ENV):
        return Path(os.environ[MODEL_ENV])
    data_home = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data_home) / "qroute" / "model.npz"


def kept_mode(path: Path) -> int:
    """The mode a rewritten file keeps: the old file's, else what the umask allows (not mkstemp's 0600)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask
