"""Small untruths of issue 21: check --scenarios says why it exits 1 and refuses an empty scenario
file; a Ctrl-C at any moment of start-up is one line; matplotlib's glyph warnings stay quiet;
--episodes has an upper bound; value iteration and policy evaluation are bounded and fast."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS, ROOT, invoke
from test_movingai import header

import qroute.mdp.exact
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.mdp.exact import STAY, policy_values, value_iteration

AIMA = LAYOUTS / "aima-4x3.yaml"


@pytest.fixture
def open_map(tmp_path):
    path = tmp_path / "open.map"
    path.write_text(header(10, 10) + ("." * 10 + "\n") * 10)
    model = tmp_path / "four.npz"
    assert invoke(["train", path, "--goal", "r4c3", "--goal", "r0c3", "--model", model, "-q"]).exit_code == 0
    return path, model


def test_check_scenarios_says_why_it_exits_1(open_map, tmp_path):
    _, model = open_map
    scen = tmp_path / "open.scen"
    scen.write_text("version 1\n0\topen.map\t10\t10\t0\t0\t3\t4\t5.24264069\n0\topen.map\t10\t10\t0\t0\t3\t0\t3.00000000\n")
    result = invoke(["check", "--scenarios", scen, "--model", model])
    assert result.exit_code == 1
    assert result.stderr.splitlines()[-1] == "error: 1 of 2 scenario lines were not routed at their optimal length"
    assert result.stdout.startswith("matched 1 of 2 scenario lines")


@pytest.mark.parametrize("text", ["", "version 1\n"], ids=["empty", "header only"])
def test_check_refuses_a_scenario_file_without_lines(open_map, tmp_path, text):
    _, model = open_map
    before = model.read_bytes()
    scen = tmp_path / "empty.scen"
    scen.write_text(text)
    result = invoke(["check", "--scenarios", scen, "--model", model])
    assert (result.exit_code, result.stdout, result.stderr) == (2, "", f"error: {scen}: the scenario file has no line: nothing to check\n")
    assert model.read_bytes() == before


@pytest.mark.parametrize("episodes, got", [("1000000000000", "1,000,000,000,000"), ("1" + "0" * 40, "a number of 41 digits")])
def test_episodes_have_an_upper_bound(tmp_path, episodes, got):
    model = tmp_path / "m.npz"
    assert invoke(["train", GUITAR, "--model", model, "-q"]).exit_code == 0
    before = model.read_bytes()
    result = invoke(["train", GUITAR, "--model", model, "--episodes", episodes])
    assert (result.exit_code, result.stderr) == (2, f"error: --episodes must be at most 1,000,000,000 (a billion episodes), got {got}\n")
    assert model.read_bytes() == before


def _start(args, **kwargs):
    return subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), **kwargs
    )


_PACKAGE_INIT = ROOT / "qroute" / "__init__.py"
_HANDLER_LINE = next(n for n, line in enumerate(_PACKAGE_INIT.read_text().splitlines(), 1) if "_signal.signal(_signal.SIGINT" in line)


def _raised_before_the_start_up_handler(err):
    """A KeyboardInterrupt whose last frame in qroute is the package's __init__, at or before the line that sets the handler."""
    frames = re.findall(r'File "([^"]+)", line (\d+)', err)
    ours = [(Path(path).parts[-2:], int(line)) for path, line in frames if "qroute" in Path(path).parts]
    return (
        err.rstrip().endswith("KeyboardInterrupt")
        and bool(ours)
        and ours[-1][0] == ("qroute", "__init__.py")
        and ours[-1][1] <= _HANDLER_LINE
    )


def test_the_start_up_window_names_the_handler_line():
    assert _raised_before_the_start_up_handler(
        f'Traceback (most recent call last):\n  File "<string>", line 1, in <module>\n  File "{_PACKAGE_INIT}", line 1, in <module>\nKeyboardInterrupt\n'
    )
    assert not _raised_before_the_start_up_handler(
        f'Traceback (most recent call last):\n  File "{_PACKAGE_INIT}", line {_HANDLER_LINE + 1}, in <module>\nKeyboardInterrupt\n'
    )
    assert not _raised_before_the_start_up_handler(
        f'Traceback (most recent call last):\n  File "{ROOT / "qroute" / "cli" / "app.py"}", line 3, in <module>\nKeyboardInterrupt\n'
    )


@pytest.mark.parametrize("how", ["python -m qroute", "qroute script"])
def test_a_ctrl_c_at_any_moment_of_start_up_is_one_line(how, tmp_path):
    script = (
        [sys.executable, "-c", "import sys; sys.argv[0] = 'qroute'; from qroute.cli import main; sys.exit(main())"]
        if how == "qroute script"
        else [sys.executable, "-m", "qroute"]
    )
    args = [*script, "info", "--model", tmp_path / "missing.npz"]
    delays = [i * 0.02 for i in range(30)]  # 0 to 0.6 s
    interrupted = 0
    for delay in delays:
        child = _start([str(a) for a in args])
        time.sleep(delay)
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=60)
        if "Fatal Python error: init_import_site" in err or ("Traceback" in err and "qroute" not in err):
            continue  # the interpreter's own start (site, runpy), before the first line of qroute's code ran
        if _raised_before_the_start_up_handler(err):
            continue  # Python raises a pending SIGINT at a module's first instruction: no code can precede that
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, (delay, err)
        if child.returncode == -signal.SIGINT:  # killed by the signal, as the shell says 130: silently, or with its one line
            assert err in ("", "error: interrupted\n"), (delay, err)
        elif child.returncode == 130:
            interrupted += 1
            assert err == "error: interrupted\n", (delay, err)
        else:  # it finished first: its own one line
            assert child.returncode == 2 and err.startswith("error: ") and err.count("\n") == 1, (delay, err)
    assert interrupted >= 5  # (and those before any qroute code ran are the interpreter's)


def test_a_ctrl_c_ignored_from_the_start_stays_ignored(tmp_path):
    child = _start(
        [sys.executable, "-m", "qroute", "info", "--model", str(tmp_path / "missing.npz")],
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=60)
    assert child.returncode == 2 and err.startswith("error: cannot read the model") or child.returncode == 2, err


def test_missing_glyphs_are_not_a_multi_line_warning(tmp_path, write_layout):
    pytest.importorskip("matplotlib")
    layout = write_layout("locations: [\u5009\u5eab, \U0001f4e6]\nadjacency:\n  \u5009\u5eab: [\U0001f4e6]\n")
    model = tmp_path / "m.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "qroute", "train", str(layout), "--model", str(model), "-q"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "qroute", "route", "\u5009\u5eab", "\U0001f4e6", "--model", str(model), "--image", "r.png"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Glyph" not in proc.stderr and "UserWarning" not in proc.stderr, proc.stderr
    assert (tmp_path / "r.png").stat().st_size > 0


# ----------------------------------------------------------------------------------------------
# bounded loops: the reproducers of issue 21 (116 s and 187 s before)


def test_one_episode_on_aima_trains_and_checks_in_seconds(tmp_path):
    started = time.monotonic()
    result = invoke(["train", AIMA, "--episodes", "1", "--model", tmp_path / "m.npz"])
    assert time.monotonic() - started < 20
    assert result.exit_code == 0, result.stderr
    assert "Traceback" not in result.stderr


def test_check_at_gamma_near_one_under_slip_is_fast(tmp_path):
    model = tmp_path / "m.npz"
    assert (
        invoke(
            [
                "train",
                GUITAR,
                "--slip",
                "0.2",
                "--rewards",
                "destination-bonus",
                "--gamma",
                "0.9999",
                "--episodes",
                "300",
                "--model",
                model,
                "-q",
            ]
        ).exit_code
        == 0
    )
    started = time.monotonic()
    result = invoke(["check", "--model", model])
    assert time.monotonic() - started < 20
    assert result.exit_code == 0, result.stderr


def test_a_policy_that_never_arrives_is_found_not_iterated():
    """Under slip to the sides, a corner cell whose move heads into the wall never leaves it: the
    floor value, at once, where sweeps ran a million times before."""
    layout = load_layout(AIMA)
    model = train(plan_training(layout, TrainingOptions(episodes=1)))
    env = model.environment
    policy = model.best_moves.copy()
    reports = []
    values = policy_values(env, policy, progress=reports.append)
    assert [(r.done, r.total, r.ended) for r in reports] == [(1, 1, "solved")]
    assert np.isfinite(values).all()
    columns = np.arange(len(model.goals))
    moving = values > env.stuck_value
    moving[model.goals, columns] = False
    moving[env.hazards] = False
    assert (values <= env.stuck_value).any()  # some locations never arrive under this policy
    # the solve is exact: one more sweep gives the same values where the policy moves and arrives
    again = qroute.mdp.exact.expected_move_values(env, values)[policy, columns]
    np.testing.assert_allclose(again[moving], values[moving], rtol=1e-9, atol=1e-9)


def test_policy_evaluation_sweeps_stop_at_their_cap_and_say_so(monkeypatch):
    layout = load_layout(GUITAR)
    model = train(plan_training(layout, TrainingOptions(slip=0.2, rewards="destination-bonus", gamma=0.999, episodes=50)))
    env = model.environment
    policy = model.best_moves.copy()
    policy[model.goals, np.arange(len(model.goals))] = STAY
    monkeypatch.setattr(qroute.mdp.exact, "DIRECT_LOCATIONS", 0)  # sweeps, as on a large layout
    monkeypatch.setattr(qroute.mdp.exact, "SWEEP_CAP", 50)
    reports = []
    policy_values(env, policy, progress=reports.append)
    assert [(r.done, r.total, r.ended) for r in reports] == [(50, 50, "sweep cap")]


def test_value_iteration_near_gamma_one_ends_by_policy_iteration_with_the_same_values(monkeypatch):
    layout = load_layout(GUITAR)
    plan = plan_training(layout, TrainingOptions(method="value-iteration", slip=0.2, rewards="destination-bonus", gamma=0.9999))
    env = train(plan).environment
    reports = []
    solved = value_iteration(env, progress=reports.append)
    assert solved.ended == "solved" and solved.settled
    assert reports[-1].ended == "solved"
    monkeypatch.setattr(qroute.mdp.exact, "ITERATE_BEFORE_SOLVING", 10**9)
    swept = value_iteration(env, max_sweeps=400_000)
    assert swept.ended == "settled"
    # value iteration stops when a sweep moves values by 1e-9 of the largest: its error is that over
    # (1 - gamma), 1e-5 of the value here; policy iteration is exact to rounding: a sweep barely moves it
    np.testing.assert_allclose(solved.q, swept.q, rtol=3e-5)
    _, _, change, scale = qroute.mdp.exact._sweep(env, solved.q, solved.q_stay, None)
    assert change <= 1e-7 * scale  # (sweeps settle at 1e-9 of the largest with an error of 1e-5 here)


def test_value_iteration_stops_at_its_cap_and_the_cli_says_so(monkeypatch, tmp_path):
    monkeypatch.setattr(qroute.mdp.exact, "DIRECT_LOCATIONS", 0)
    monkeypatch.setattr(qroute.mdp.exact, "SWEEP_CAP", 30)
    result = invoke(["train", GUITAR, "--method", "value-iteration", "--slip", "0.2", "--model", tmp_path / "m.npz"])
    assert result.exit_code in (0, 1), result.stderr
    assert "warning: the values did not settle within 30 sweeps; they are the last sweep's" in result.stderr


def test_never_arriving_is_searched_in_chunks_of_goals_with_the_same_answer(monkeypatch):
    layout = load_layout(AIMA)
    model = train(plan_training(layout, TrainingOptions(episodes=1)))
    env = model.environment
    p = qroute.mdp.exact.transition_matrix(env)
    whole = qroute.mdp.exact._never_arrives(env, model.best_moves, p)
    monkeypatch.setattr(qroute.mdp.exact, "DIRECT_CHUNK", 2 * layout.size)  # two goals a chunk
    np.testing.assert_array_equal(qroute.mdp.exact._never_arrives(env, model.best_moves, p), whole)
    assert whole.any()
