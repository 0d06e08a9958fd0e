"""Where qroute keeps its model by default (no heavy imports: the CLI's help text uses this)."""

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
