"""Shared fixtures for the qroute test suite.

Every test runs with ``QROUTE_MODEL`` pointing at a file in its own ``tmp_path`` and with
``XDG_DATA_HOME`` (and ``HOME``) in a temporary directory, so no test can read or write a real
model in the user's home.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest

# re-exported for test modules that still import them from here
from helpers import GUITAR, LAYOUTS, ROOT, RunResult, assert_clean_error, assert_layout_refused, assert_routes_are_shortest, invoke  # noqa: F401

# Environment variables that would change how output looks; unset for every test.
_STYLE_VARS = ("NO_COLOR", "FORCE_COLOR", "CLICOLOR_FORCE", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "COLUMNS", "LINES")


@pytest.fixture(autouse=True)
def isolated_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point the model at ``tmp_path/model.npz`` and the data home at a temporary directory."""
    model = tmp_path / "model.npz"
    data_home = tmp_path / "xdg-data"
    home = tmp_path / "home"
    data_home.mkdir()
    home.mkdir()
    monkeypatch.setenv("QROUTE_MODEL", str(model))
    monkeypatch.setenv("XDG_DATA_HOME", str(data_home))
    monkeypatch.setenv("HOME", str(home))
    for var in _STYLE_VARS:
        monkeypatch.delenv(var, raising=False)
    return model


@pytest.fixture
def model_path(isolated_env: Path) -> Path:
    """Where the CLI writes and reads its model in this test (``$QROUTE_MODEL``)."""
    return isolated_env


@pytest.fixture
def run() -> Callable[..., RunResult]:
    """``run(["route", "L9", "L1"], input=...)`` -> result with exit_code, stdout, stderr."""
    return invoke


@pytest.fixture
def write_layout(tmp_path: Path) -> Callable[..., Path]:
    """``write_layout(text, name="layout.yaml")``: write a (dedented) layout into tmp_path."""

    def write(text: str, name: str = "layout.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
        return path

    return write


@pytest.fixture
def trained_guitar(run, model_path: Path) -> Path:
    """Train the guitar layout with the CLI defaults into this test's model file."""
    result = run(["train", GUITAR])
    assert result.exit_code == 0, result.stderr
    assert model_path.is_file()
    return model_path
