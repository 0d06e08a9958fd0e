"""Building altered and hostile model files for the tests, the way someone editing one would.

Also two fixtures, ``guitar_model`` and ``saved``, for the test modules that import them.

``members`` reads a model file's arrays with numpy; ``write_members`` writes arrays back as a
plain ``np.savez`` archive (stored members, as qroute writes them). ``resealed`` recomputes the
row digests and the content hash, as a forger who knows the format would, so that a test reaches
the checks behind the hashes.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import GUITAR

from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.store import content_hash
from qroute.model.trained import save_model


@pytest.fixture(scope="module")
def guitar_model():
    """The guitar layout trained with the defaults, in memory (import it into a test module)."""
    return train(plan_training(load_layout(GUITAR), TrainingOptions()))


@pytest.fixture
def saved(tmp_path, guitar_model) -> Path:
    """``guitar_model`` saved to a file of this test's own."""
    path = tmp_path / "guitar.npz"
    save_model(guitar_model, path)
    return path


def members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


def metadata_of(arrays: dict[str, np.ndarray]) -> dict:
    return json.loads(arrays["metadata"].tobytes().decode("utf-8"))


def encoded(meta: dict) -> np.ndarray:
    return np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)


def write_members(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    np.savez(path, **arrays)
    return path


def resealed(arrays: dict[str, np.ndarray], meta: dict | None = None) -> dict[str, np.ndarray]:
    """The arrays with fresh row digests and (the given or their own) metadata's content hash."""
    arrays = dict(arrays)
    meta = dict(metadata_of(arrays) if meta is None else meta)
    q = np.ascontiguousarray(arrays["q"])
    if q.ndim == 2 and q.dtype == np.float32:
        arrays["digests"] = np.array([np.frombuffer(hashlib.sha256(row).digest(), np.uint8) for row in q], dtype=np.uint8).reshape(-1, 32)
    meta.pop("content_hash", None)
    meta["content_hash"] = content_hash(meta, arrays["goals"], arrays["q_stay"], arrays["digests"])
    arrays["metadata"] = encoded(meta)
    return arrays


def rewrite(source: Path, target: Path, reseal: bool = False, meta: dict | None = None, **changes) -> Path:
    """Copy a model file with some arrays replaced (value None: removed), optionally resealed."""
    arrays = members(source)
    for name, value in changes.items():
        if value is None:
            arrays.pop(name)
        else:
            arrays[name] = value
    if meta is not None and not reseal:
        arrays["metadata"] = encoded(meta)
    if reseal:
        arrays = resealed(arrays, meta)
    return write_members(target, arrays)


def write_zip(path: Path, entries: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> Path:
    """A zip of raw members (``name.npy`` -> bytes), for damage numpy's writer would not make."""
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return path


def npy_bytes(array: np.ndarray) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()
