"""The public Python API: the README's "Use from Python" example runs as written, and the API
answers what the commands answer."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS, ROOT, invoke

import qroute


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Use from Python") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_runs_as_written(tmp_path):
    shutil.copytree(LAYOUTS, tmp_path / "layouts")  # as in a clone, without writing into it
    proc = subprocess.run(
        [sys.executable, "-c", readme_example()],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        "L9 -> L8 -> L5 -> L2 -> L1",
        "['L9', 'L8', 'L5', 'L2', 'L3', 'L2', 'L1']",
        "(9, 9)",
        "1266.7",
        "1.0",
        "1.0",
        "4",
    ]


@pytest.fixture(autouse=True)
def _in_repository(monkeypatch):
    monkeypatch.chdir(ROOT)


def test_import_qroute_imports_nothing_heavy():
    code = "import sys, qroute; print(sorted(m for m in ('numpy', 'yaml', 'rich', 'scipy', 'qroute.api') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.stdout.strip() == "[]"


def test_all_names_resolve():
    for name in qroute.__all__:
        assert getattr(qroute, name) is not None
    with pytest.raises(AttributeError):
        qroute.no_such_thing  # noqa: B018


def test_api_routes_match_the_command_line(tmp_path):
    model = qroute.train(qroute.load_layout(GUITAR), save_to=tmp_path / "m.npz")
    result = invoke(["route", "L9", "L1", "--model", tmp_path / "m.npz"])
    assert str(qroute.route(model, "L9", "L1")).split(" -> ") == result.stdout.strip().split(" → ")
    assert model.training["check"] == {
        "pairs": 72,
        "optimal": 72,
        "unreachable": 0,
        "measure": "hops",
        "yardstick": "shortest",
        "never_arrive": 0,
    }


def test_values_equal_show_values(tmp_path):
    path = tmp_path / "m.npz"
    model = qroute.train(qroute.load_layout(LAYOUTS / "aima-4x3.yaml"), save_to=path)
    goal = model.goal_names[0]
    rows = invoke(["show-values", "--goal", goal, "--model", path, "--format", "csv"]).stdout.splitlines()[1:]
    shown = {name: (float(v) if v else np.nan) for name, v in (row.split(",") for row in rows)}
    values = model.values(goal)
    for name, value in shown.items():
        assert values[name] == pytest.approx(value, rel=1e-6, nan_ok=True)


def test_q_table_matrix_has_a_cell_per_move():
    model = qroute.train(qroute.load_layout(GUITAR), goals=["L1"])
    table = model.q_table("L1")
    matrix = table.matrix()
    assert np.isfinite(matrix).sum() == len(table.values) + 1  # every move, and staying at L1
    assert matrix[table.names.index("L2"), table.names.index("L1")] == table.values.max()


def test_errors_are_the_command_lines_types_without_option_names(tmp_path):
    with pytest.raises(qroute.LayoutError, match="no such layout file"):
        qroute.load_layout(tmp_path / "nope.yaml")
    model = qroute.train(qroute.load_layout(GUITAR), goals=["L1"])
    with pytest.raises(qroute.UnknownLocationError):
        qroute.route(model, "L10", "L1")
    with pytest.raises(qroute.OptionError, match="save_to"):
        qroute.train(qroute.load_layout(GUITAR), workers=2)


def test_reward_options_of_load_layout_are_the_command_line_s(tmp_path):
    layout = qroute.load_layout(LAYOUTS / "cliff-walking.yaml", living_penalty=2, goal_reward=5)
    model = qroute.train(layout, goals=["Goal"])
    assert layout.rewards["goal"] == 5.0 and model.rewards.living_penalty == 2.0  # the Goal's priority 0 stays its reward
    assert (
        invoke(
            [
                "train",
                LAYOUTS / "cliff-walking.yaml",
                "--goal",
                "Goal",
                "--living-penalty",
                "2",
                "--goal-reward",
                "5",
                "--model",
                tmp_path / "m.npz",
                "-q",
            ]
        ).exit_code
        == 0
    )
    cli = qroute.open_model(tmp_path / "m.npz")
    assert np.array_equal(cli.q_table("Goal").values, model.q_table("Goal").values)
