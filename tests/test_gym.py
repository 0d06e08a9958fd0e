"""qroute.gym: every layout a Gymnasium environment, judged with qroute's own exact answers (issue 19).

Mapping to Gymnasium's toy-text worlds, as these tests check it:

- States: qroute numbers the floor cells of a grid row by row from the top left; FrozenLake 4x4 and
  CliffWalking 4x12 have no blocked cell, so qroute's location s is Gymnasium's state s.
- Actions: qroute's compass headings are N E S W (0 1 2 3). CliffWalking's UP RIGHT DOWN LEFT are
  the same order; FrozenLake's LEFT DOWN RIGHT UP (0 1 2 3) are qroute's 3 2 1 0.
- FrozenLake-v1 (4x4, is_slippery): P equal, terminal states included (holes and goal: a self-loop
  paying 0, terminated). The probabilities are 1/3 in Gymnasium, 1 - 2/3 and (2/3) / 2 in qroute:
  equal to 1e-16.
- CliffWalking-v1: equal except where qroute's rules differ: stepping off the edge ends the trip in
  qroute (the cliff cell is a hazard: terminated, paying its -100 plus the move's cost, -101) where
  Gymnasium sends the robot back to the start (-100, not terminated); and the goal and the cliff
  cells are terminal self-loops in qroute, where Gymnasium lists moves out of them.
"""

from __future__ import annotations

import csv
import io
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env
from helpers import GUITAR, LAYOUTS, ROOT, assert_clean_error

import qroute.gym as qgym
from qroute.errors import LayoutError, OptionError, RouteError, UnknownLocationError
from qroute.mdp.environment import Environment
from qroute.mdp.exact import expected_move_values
from qroute.model.trained import open_model

AIMA = LAYOUTS / "aima-4x3.yaml"
FROZEN = LAYOUTS / "frozen-lake-4x4.yaml"
CLIFF = LAYOUTS / "cliff-walking.yaml"
SMALL = LAYOUTS / "small-warehouse.yaml"
SHIPPED = sorted(LAYOUTS.glob("*.yaml")) + [LAYOUTS / "cross-dock.map"]
# what each shipped layout needs to be an environment: a goal where it has no priorities, and
# FrozenLake's discount (with no living penalty, gamma 1 cannot tell routes apart: refused)
SHIPPED_KWARGS = {"cross-dock.map": {"goal": "r1c1"}, "frozen-lake-4x4.yaml": {"gamma": 0.9}}
FROZEN_ACTION = {0: 3, 1: 2, 2: 1, 3: 0}  # Gymnasium's LEFT DOWN RIGHT UP -> qroute's W S E N


def make(layout, **kwargs):
    return gymnasium.make("qroute/Route-v0", layout=str(layout), **kwargs)


def trained(run, tmp_path, layout, *extra, name="m.npz"):
    model = tmp_path / name
    result = run(["train", layout, "--model", model, *extra])
    assert result.exit_code == 0, result.stderr
    return model


def values_csv(run, model, goal) -> dict[str, str]:
    result = run(["show-values", "--model", model, "--goal", goal, "--format", "csv"])
    assert result.exit_code == 0, result.stderr
    return {row["location"]: row["value"] for row in csv.DictReader(io.StringIO(result.stdout))}


# ----------------------------------------------------------------------------------------------
# Registration and the Gymnasium contract


def test_make_works_by_id_and_spaces_follow_the_layout():
    env = gymnasium.make("qroute/Route-v0", layout="layouts/guitar.yaml" if (ROOT / "layouts").is_dir() else str(GUITAR), goal="L1")
    base = env.unwrapped
    assert isinstance(base, qgym.QrouteEnv)
    assert env.observation_space == gymnasium.spaces.Discrete(9) and list(base.names) == [f"L{i}" for i in range(1, 10)]
    # guitar: L2 and L8 have 3 moves; destination-bonus rewards add the goal's stay (L1 has 1 move: stay is action 1)
    assert env.action_space == gymnasium.spaces.Discrete(3) and base.stay_action == 1
    obs, info = env.reset(seed=0)
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].tolist() == base.action_masks[obs].tolist()
    assert base.action_masks[0].tolist() == [1, 1, 0]  # L1: to L2, stay
    assert base.P[0][1] == [(1.0, 0, 999.0, False)] and base.P[0][0] == [(1.0, 1, 1.0, False)]


def test_make_with_the_module_in_the_id_imports_nothing_first():
    code = (
        "import gymnasium, sys; assert 'qroute.gym' not in sys.modules; "
        "env = gymnasium.make('qroute.gym:qroute/Route-v0', layout=sys.argv[1], goal='L1'); print(env.unwrapped.goal_name)"
    )
    out = subprocess.run([sys.executable, "-c", code, str(GUITAR)], check=False, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "L1\n"


def test_qroute_itself_never_imports_gymnasium():
    code = "import sys, qroute, qroute.cli, qroute.learning.training, qroute.mdp.exact; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "False\n"


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
@pytest.mark.parametrize("layout", SHIPPED, ids=lambda p: p.name)
def test_check_env_passes_on_every_shipped_layout(layout, render_mode):
    env = make(layout, render_mode=render_mode, **SHIPPED_KWARGS.get(layout.name, {}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    if render_mode is not None:
        env.reset(seed=0)
        picture = env.render()
        if render_mode == "ansi":
            assert isinstance(picture, str) and "robot at " in picture
        else:
            assert picture.dtype == np.uint8 and picture.ndim == 3 and picture.shape[2] == 3


def test_ansi_and_rgb_array_draw_the_robot():
    env = make(FROZEN, gamma=0.9, start="Start", render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == "R...\n.X.X\n...X\nX..G\nrobot at Start, goal Goal\nactions: 0 N Start, 1 E r0c1, 2 S r1c0, 3 W Start\n"
    env = make(FROZEN, gamma=0.9, start="r2c1", render_mode="rgb_array")
    env.reset(seed=0)
    picture = env.render()
    block = picture.shape[0] // 4
    assert picture.shape == (4 * block, 4 * block, 3)
    centre = (2 * block + block // 2, 1 * block + block // 2)
    assert tuple(picture[centre]) == (0, 229, 255)  # the robot, cyan
    assert tuple(picture[3 * block + block // 2, 3 * block + block // 2]) == (255, 23, 68)  # the goal, red
    assert tuple(picture[1 * block + block // 2, 1 * block + block // 2]) == (121, 85, 72)  # a hole (hazard), brown


# ----------------------------------------------------------------------------------------------
# P equals Gymnasium's own worlds


def _sorted(outcomes):
    return sorted((int(s2), float(r), bool(t), float(p)) for p, s2, r, t in outcomes)


def test_frozen_lake_P_equals_gymnasiums():
    ours = make(FROZEN, gamma=0.9).unwrapped
    theirs = gymnasium.make("FrozenLake-v1", map_name="4x4", is_slippery=True).unwrapped
    assert ours.layout.grid.cell_location.ravel().tolist() == list(range(16))  # state numbering: the same
    assert ours.action_space.n == theirs.action_space.n == 4
    compared = 0
    for s in range(16):
        for g_action, outcomes in theirs.P[s].items():
            mine = ours.P[s][FROZEN_ACTION[g_action]]
            assert len(mine) == len(outcomes)
            for (s2, r, t, p), (s2_, r_, t_, p_) in zip(_sorted(mine), _sorted(outcomes)):
                assert (s2, r, t) == (s2_, r_, t_)
                assert p == pytest.approx(p_, abs=1e-15)
            compared += 1
    assert compared == 64
    # terminal states (holes, goal) are identical lists: a self-loop paying 0
    for s in (5, 7, 11, 12, 15):
        assert ours.P[s] == theirs.P[s]


def test_cliff_walking_P_equals_gymnasiums_but_the_cliff_ends_the_trip():
    ours = make(CLIFF).unwrapped
    theirs = gymnasium.make("CliffWalking-v1").unwrapped
    assert ours.layout.grid.cell_location.ravel().tolist() == list(range(48))
    start, goal, cliff = 36, 47, set(range(37, 47))
    assert ours.goal == goal and ours.layout.index("Start") == start and set(ours.layout.hazards) == cliff
    same = falls = 0
    for s in range(48):
        for a in range(4):  # N E S W == UP RIGHT DOWN LEFT
            mine, (their,) = ours.P[s][a], theirs.P[s][a]
            if s == goal or s in cliff:  # terminal in qroute; Gymnasium lists moves out of them
                assert mine == [(1.0, s, 0.0, True)]
                continue
            if their[2] == -100:  # off the edge: Gymnasium back to the start, qroute's trip ends on the cliff
                r, c = divmod(s, 12)
                r, c = {0: (r - 1, c), 1: (r, c + 1), 2: (r + 1, c), 3: (r, c - 1)}[a]
                assert their == (1.0, start, -100, False)
                assert mine == [(1.0, r * 12 + c, -101.0, True)] and r * 12 + c in cliff
                falls += 1
            else:
                assert mine == [their]
                same += 1
    assert (same, falls) == (37 * 4 - 11, 11)  # off the edge: Start heading E, r2c1..r2c10 heading S


def test_P_is_the_model_qroute_trains_and_checks():
    """Every P[s][a], for slip to the sides and to the other moves, with both reward schemes, gives
    the expected return of qroute.mdp.exact.expected_move_values, and steps sample it."""
    rng = np.random.default_rng(5)
    for layout, kwargs in [
        (AIMA, {}),
        (FROZEN, {"gamma": 0.9}),
        (GUITAR, {"slip": 0.3, "goal": "L1"}),
        (SMALL, {"slip": 0.2}),
        (CLIFF, {"slip": 0.1}),
    ]:
        base = make(layout, **kwargs).unwrapped
        env = Environment(base.layout, np.array([base.goal]), base.rewards, base.slip)
        v = rng.normal(size=base.layout.size) * 10
        v[base.terminal] = 0.0
        expected = expected_move_values(env, v[:, None])[:, 0]
        for s in range(base.layout.size):
            for a in np.flatnonzero(base.action_masks[s]).tolist():
                if a == base.stay_action and s == base.goal:
                    continue
                # qroute's exact tools discount with the model's float32 gamma (0.9 is 0.8999999761581421)
                got = sum(p * (r + float(env.gamma) * v[s2]) for p, s2, r, _ in base.P[s][a])
                assert got == pytest.approx(expected[base.layout.indptr[s] + a], abs=1e-9), (layout.name, s, a)
                assert sum(p for p, *_ in base.P[s][a]) == pytest.approx(1.0, abs=1e-15)
    # sampled steps follow P: AIMA's r2c1 heading N goes N 0.8, E 0.1, W 0.1
    env = make(AIMA, start="r2c1")
    env.reset(seed=11)
    base = env.unwrapped
    counts: dict[int, int] = {}
    for _ in range(5_000):
        base.state = base.layout.index("r2c1")
        s2, *_ = base.step(0)
        counts[s2] = counts.get(s2, 0) + 1
    expected = {}
    for p, s2, _, _ in base.P[base.layout.index("r2c1")][0]:
        expected[s2] = expected.get(s2, 0.0) + p
    assert set(counts) == set(expected)
    for s2, p in expected.items():
        assert counts[s2] / 5_000 == pytest.approx(p, abs=0.02)


# ----------------------------------------------------------------------------------------------
# Episodes


def test_random_starts_are_seeded_and_cover_the_non_terminal_floor():
    def starts(seed):
        env = make(AIMA)
        first, _ = env.reset(seed=seed)
        return [first] + [env.reset()[0] for _ in range(999)]

    a, b = starts(3), starts(3)
    assert a == b and a != starts(4)
    base = make(AIMA).unwrapped
    assert set(a) == set(base.starts.tolist()) == set(range(11)) - {base.goal, base.layout.index("r1c3")}


def test_start_and_trajectories_are_reproducible():
    def trajectory(seed):
        env = make(AIMA, start="r2c0")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in [0, 0, 1, 1, 1, 0, 1, 1] * 3:
            obs, r, term, trunc, _ = env.step(a)
            out.append((obs, r, term, trunc))
            if term or trunc:
                break
        return out

    assert trajectory(1) == trajectory(1) and trajectory(1)[0] == make(AIMA).unwrapped.layout.index("r2c0")
    env = make(GUITAR, goal="L1")
    assert env.reset(seed=0, options={"start": "L9"})[0] == 8
    assert env.reset(seed=0, options={"start": 4})[1]["location"] == "L5"  # a location number, as observed
    with pytest.raises(OptionError, match=r"^start 9 is not a location number 0..8$"):
        env.reset(options={"start": 9})


def test_truncation_after_max_episode_steps_and_a_masked_action_stays():
    base = qgym.QrouteEnv(GUITAR, "L1", start="L9", max_episode_steps=3)
    base.reset(seed=0)
    # L9 has one move (to L8): action 2 is masked. It stays and pays nothing (destination-bonus).
    obs, r, term, trunc, info = base.step(2)
    assert (obs, r, term, trunc) == (8, 0.0, False, False) and info["location"] == "L9"
    obs, r, term, trunc, info = base.step(2)
    assert (obs, r, term, trunc) == (8, 0.0, False, False)
    obs, r, term, trunc, info = base.step(0)
    assert (obs, r, term, trunc) == (7, 1.0, False, True)  # to L8; the third step truncates
    assert base.P[8][2] == [(1.0, 8, 0.0, False)]
    # under the living penalty a masked action costs a bump: one unit of distance
    small = qgym.QrouteEnv(SMALL, "Packing", rewards="living-penalty", start="Dock")
    assert small.masked_reward == -1.0
    masked = int(np.flatnonzero(small.action_masks[small.start] == 0)[0])
    assert small.P[small.start][masked] == [(1.0, small.start, -1.0, False)]
    # the terminal goal under the living penalty ends the episode
    cliff = qgym.QrouteEnv(CLIFF, start="r2c11")
    cliff.reset(seed=0)
    assert cliff.step(2)[:4] == (47, -1.0, True, False)


# ----------------------------------------------------------------------------------------------
# Both ways: qroute's policy for Gymnasium, and any policy judged by qroute


def test_qroutes_own_policy_steps_its_own_routes(run, tmp_path):
    model = open_model(trained(run, tmp_path, GUITAR))
    act = qgym.policy(model, "L1")
    env = make(GUITAR, goal="L1")
    obs, _ = env.reset(seed=0, options={"start": "L9"})
    stops = [env.unwrapped.names[obs]]
    for _ in range(10):
        obs, *_ = env.step(act(obs))
        stops.append(env.unwrapped.names[obs])
        if obs == env.unwrapped.goal:
            break
    route = run(["route", "L9", "L1", "--model", tmp_path / "m.npz"]).stdout.strip().split(" → ")
    assert stops == route == ["L9", "L8", "L5", "L2", "L1"]
    assert act(0) == env.unwrapped.stay_action  # at the goal it stays
    with pytest.raises(OptionError, match=r"^this policy heads for 'L1', the environment for 'L6'$"):
        qgym.evaluate(make(GUITAR, goal="L6"), act)
    with pytest.raises(
        OptionError, match=r"^this policy was learned on layout 'guitar-factory', not on this environment's layout 'aima-4x3'$"
    ):
        qgym.evaluate(make(AIMA), act)


def test_evaluate_values_equal_show_values_for_qroutes_own_policy(run, tmp_path):
    """The policy's own values (``estimates``) are what show-values prints, to the digit; the exact
    values of its greedy policy equal them to float32's precision once training has converged."""
    cases = [  # layout, goal, train options, converged to float32's precision
        (GUITAR, "L1", [], False),
        (GUITAR, "L1", ["--episodes", "400"], True),
        (SMALL, "Packing", ["--episodes", "400"], True),
        (CLIFF, "Goal", ["--goal", "Goal"], False),
        (AIMA, "r0c3", [], False),
        (AIMA, "r0c3", ["--method", "value-iteration"], True),
        (FROZEN, "Goal", ["--method", "value-iteration", "--gamma", "0.9"], True),
    ]
    for i, (layout, goal, options, converged) in enumerate(cases):
        path = trained(run, tmp_path, layout, *options, name=f"m{i}.npz")
        shown = values_csv(run, path, goal)
        model = open_model(path)
        env = qgym.QrouteEnv.for_model(model, goal)
        result = qgym.evaluate(env, qgym.policy(model, goal))
        assert result.optimal_share == 1.0, (layout.name, options, result.not_optimal())
        for s, name in enumerate(env.names):
            if shown[name] == "":
                assert np.isnan(result.values[s]) and np.isnan(result.estimates[s])
                continue
            assert np.float32(result.estimates[s]) == np.float32(shown[name]), (layout.name, name)  # the CLI's float32 number
            if converged:
                assert result.values[s] == pytest.approx(float(shown[name]), rel=3e-7, abs=1e-7), (layout.name, options, name)


def q_learning(env, episodes, alpha=0.5, epsilon=0.2, seed=0):
    """A learner's first tabular Q-learning loop, written against Gymnasium's API only."""
    gamma = env.unwrapped.gamma
    q = np.zeros((env.observation_space.n, env.action_space.n))
    rng = np.random.default_rng(seed)
    s, info = env.reset(seed=seed)
    for _ in range(episodes):
        done = False
        while not done:
            allowed = np.flatnonzero(info["action_mask"])
            a = rng.choice(allowed) if rng.random() < epsilon else allowed[np.argmax(q[s, allowed])]
            s2, r, terminated, truncated, info = env.step(a)
            future = 0.0 if terminated else q[s2, info["action_mask"] == 1].max()
            q[s, a] += alpha * (r + gamma * future - q[s, a])
            s, done = s2, terminated or truncated
        s, info = env.reset()
    return q


def test_hand_written_q_learning_on_the_guitar_layout_is_judged_optimal():
    env = make(GUITAR, goal="L1", max_episode_steps=30)
    q = q_learning(env, 200)
    result = qgym.evaluate(env, q)
    assert result.optimal_share == 1.0 and result.not_optimal() == []
    assert result.all_shortest is True and result.shortest_share == 1.0
    assert result.summary() == "optimal actions: 9 of 9 states (100.0%); shortest routes: 8 of 8"
    assert np.allclose(result.values, result.optimal_values)
    # its table, its actions and a callable are judged alike
    actions = result.actions
    assert np.array_equal(qgym.evaluate(env, actions).values, result.values)
    assert np.array_equal(qgym.evaluate(env, lambda s: int(actions[s])).optimal, result.optimal)


def test_a_wrong_policy_is_reported_as_wrong():
    env = make(GUITAR, goal="L1")
    base = env.unwrapped
    good = qgym.evaluate(env, lambda s: 0).optimal_values  # any policy: the optimum is the same
    # from the optimum's greedy actions, send L5 to L8 (away from L1) and leave the goal instead of staying
    q_star = np.full((9, 3), -np.inf)
    for s in range(9):
        for a in np.flatnonzero(base.action_masks[s]).tolist():
            q_star[s, a] = sum(p * (r + base.gamma * good[s2]) for p, s2, r, _ in base.P[s][a])
    wrong = np.argmax(q_star, axis=1)
    assert qgym.evaluate(env, wrong).optimal_share == 1.0
    wrong[4] = 1  # L5: to L8
    wrong[0] = 0  # L1: leave the goal for L2
    result = qgym.evaluate(env, wrong)
    assert result.not_optimal() == ["L1", "L5"]
    assert result.optimal_share == pytest.approx(7 / 9)
    assert result.all_shortest is False and not result.shortest[4]
    assert np.all(result.values <= result.optimal_values + 1e-9) and result.values[4] < result.optimal_values[4]
    # a masked action stays: from L9 (one move) the robot never leaves, and is worth nothing
    stuck = wrong.copy()
    stuck[8] = 2
    result = qgym.evaluate(env, stuck)
    assert result.values[8] == 0.0 and "L9" in result.not_optimal() and result.route_lengths[8] == np.inf
    # a masked action at the goal stays too, and pays nothing (staying pays the goal reward): worth 0
    right = np.argmax(q_star, axis=1)
    right[0] = 2
    result = qgym.evaluate(env, right)
    assert result.values[0] == 0.0 and result.not_optimal() == ["L1"]
    assert result.values[1] == pytest.approx(1.0, abs=1e-9)  # L2: one move (1) onto a goal worth nothing now
    base.reset(seed=0, options={"start": 0})
    assert base.step(2)[:4] == (0, 0.0, False, False) and base.P[0][2] == [(1.0, 0, 0.0, False)]


def test_evaluate_under_slip_judges_by_values_only():
    env = make(AIMA)
    result = qgym.evaluate(env, np.zeros(11, dtype=int))  # always north
    assert result.shortest is None and result.all_shortest is None
    assert 0 < result.optimal_share < 1
    assert result.values[env.unwrapped.goal] == 0.0 and result.values[env.unwrapped.layout.index("r1c3")] == 0.0


def test_evaluate_refuses_what_is_not_a_policy():
    env = make(GUITAR, goal="L1")
    with pytest.raises(OptionError, match=r"^a Q-table for this environment has 9 states x 3 actions, got 9 x 4$"):
        qgym.evaluate(env, np.zeros((9, 4)))
    with pytest.raises(OptionError, match=r"^a table of actions for this environment has one action for each of its 9 states, got 8$"):
        qgym.evaluate(env, np.zeros(8, dtype=int))
    with pytest.raises(OptionError, match=r"^the policy's action at state 0 is 3, not an action number 0..2$"):
        qgym.evaluate(env, lambda s: 3)


# ----------------------------------------------------------------------------------------------
# Bad input: qroute's errors, the CLI's messages


def _message(result) -> str:
    assert_clean_error(result, 2)
    return result.stderr.removeprefix("error: ").rstrip("\n")


def test_an_unknown_layout_path_is_refused_as_train_refuses_it(run, tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(LayoutError) as err:
        make(missing, goal="L1")
    assert str(err.value) == _message(run(["train", missing])) == f"{missing}: no such layout file"


def test_an_unknown_goal_is_refused_as_train_refuses_it(run):
    with pytest.raises(UnknownLocationError) as err:
        make(GUITAR, goal="L10")
    assert str(err.value) == _message(run(["train", GUITAR, "--goal", "L10"]))
    assert str(err.value).startswith("unknown location 'L10' in layout 'guitar-factory'")


def test_a_hazard_as_goal_is_refused_as_train_refuses_it(run):
    with pytest.raises(OptionError) as err:
        make(AIMA, goal="r1c3")
    assert str(err.value) == _message(run(["train", AIMA, "--goal", "r1c3"]))
    assert str(err.value) == "goal 'r1c3' is a hazard: a trip that arrives there ends, so it is never a destination"


@pytest.mark.parametrize("steps", [0, -5])
def test_max_episode_steps_below_one_is_refused_as_simulate_refuses_max_steps(steps, run, trained_guitar):
    with pytest.raises(OptionError) as err:
        qgym.QrouteEnv(GUITAR, "L1", max_episode_steps=steps)
    cli = _message(run(["simulate", "L9", "L1", "--max-steps", str(steps)]))
    assert cli == f"--max-steps must be at least 1, got {steps}"
    assert str(err.value) == cli.replace("--max-steps", "max_episode_steps")
    # given to gymnasium.make, the keyword is Gymnasium's own (its TimeLimit), refused by Gymnasium
    with pytest.raises(ValueError, match="max_episode_steps"):
        make(GUITAR, goal="L1", max_episode_steps=steps)
    assert make(GUITAR, goal="L1", max_episode_steps=5).spec.max_episode_steps == 5


def test_other_bad_options_are_refused_with_the_clis_messages(run, trained_guitar, model_path):
    with pytest.raises(UnknownLocationError) as err:
        make(GUITAR, goal="L1", start="Nowhere")
    assert str(err.value) == _message(run(["route", "Nowhere", "L1"]))
    with pytest.raises(OptionError) as err:
        make(GUITAR, goal="L1", gamma=2.0)
    assert str(err.value) == _message(run(["train", GUITAR, "--gamma", "2"]))
    with pytest.raises(LayoutError) as err:
        make(FROZEN)
    assert str(err.value) == _message(run(["train", FROZEN]))
    with pytest.raises(OptionError, match="^start 'r1c3' is a hazard"):
        make(AIMA, start="r1c3")
    with pytest.raises(OptionError, match="^render_mode must be one of ansi, rgb_array, got 'human'$"):
        qgym.QrouteEnv(GUITAR, "L1", render_mode="human")


def test_a_goal_the_model_was_not_trained_for_is_refused_as_route_refuses_it(run, tmp_path):
    path = trained(run, tmp_path, GUITAR, "--goal", "L6")
    model = open_model(path)
    for call in (lambda: qgym.QrouteEnv.for_model(model, "L1"), lambda: qgym.policy(model, "L1")):
        with pytest.raises(RouteError) as err:
            call()
        result = run(["route", "L9", "L1", "--model", path])
        assert_clean_error(result, 1)
        assert str(err.value) == result.stderr.removeprefix("error: ").rstrip("\n")


# ----------------------------------------------------------------------------------------------
# The worked example in docs/gymnasium.md runs as written and prints what the page says


def test_the_docs_example_runs_and_prints_its_numbers():
    page = (ROOT / "docs" / "gymnasium.md").read_text(encoding="utf-8")
    code = "\n".join(re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL))
    printed = re.findall(r"```text\n(.*?)```", page, flags=re.DOTALL)
    assert code and printed
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout == printed[-1]


def test_distances_eight_headings_and_dead_ends(write_layout):
    """A graph with distances and a dead end, and an 8-heading compass grid with slip: check_env,
    P against qroute's exact expectation, routes judged by distance."""
    graph = write_layout(
        """
        locations: [A, B, C, D, E]
        adjacency: {A: {B: 1, C: 4}, B: {C: 1}, C: {E: 2}}
        one_way: {B: [D]}
        priorities: {E: 10}
        """,
        name="weighted.yaml",
    )
    env = make(graph, goal="E")
    base = env.unwrapped
    check_env(base)
    assert base.rewards.scheme == "living-penalty" and base.layout.weighted
    d = base.layout.index("D")
    assert base.action_masks[d].tolist() == [0, 0, 0] and d in base.starts.tolist()  # a dead end: every action stays
    assert base.P[d][0] == [(1.0, d, -1.0, False)]

    def action(here: str, there: str) -> int:
        s, names = base.layout.index(here), base.names
        return [names[int(t)] for t in base.layout.targets[base.layout.indptr[s] : base.layout.indptr[s + 1]]].index(there)

    a = base.layout.index("A")
    direct = np.zeros(base.layout.size, dtype=int)
    direct[[a, base.layout.index("B"), base.layout.index("C")]] = [action("A", "C"), action("B", "C"), action("C", "E")]
    # A -> C is 4 long, A -> B -> C 2
    result = qgym.evaluate(env, direct)
    assert result.route_lengths[a] == 6.0 and result.shortest_lengths[a] == 4.0 and not result.shortest[a]
    assert "A" in result.not_optimal() and np.isnan(result.values[d])  # D cannot reach E
    # 8 headings, sideways slip: the headings at -90 and +90 degrees
    grid = write_layout(
        "grid: |\n  ...\n  .#.\n  ...\nactions: compass\nmoves: 8\nslip: 0.2\nhazards: {r2c0: -5}\n"
        "priorities: {r0c2: 10}\nrewards: {scheme: living-penalty}\n",
        name="eight.yaml",
    )
    env = make(grid)
    base = env.unwrapped
    check_env(base)
    assert base.action_space.n == 8
    model = Environment(base.layout, np.array([base.goal]), base.rewards, base.slip)
    v = np.linspace(-3, 3, base.layout.size)
    v[base.terminal] = 0.0
    expected = expected_move_values(model, v[:, None])[:, 0]
    for s in np.flatnonzero(~base.terminal).tolist():
        for h in range(8):
            got = sum(p * (r + float(model.gamma) * v[s2]) for p, s2, r, _ in base.P[s][h])
            assert got == pytest.approx(expected[base.layout.indptr[s] + h], abs=1e-9)
            assert len(base.P[s][h]) == 3
    result = qgym.evaluate(env, np.zeros(base.layout.size, dtype=int))  # always north
    assert result.shortest is None and 0 < result.optimal_share < 1


def test_the_docs_training_is_the_clis(run, tmp_path):
    """docs/gymnasium.md trains in Python and says it is `qroute train ... --goal Packing`: the same Q-values."""
    from qroute.layouts.layout import load_layout
    from qroute.learning.plan import TrainingOptions, plan_training
    from qroute.learning.training import train

    cli = open_model(trained(run, tmp_path, SMALL, "--goal", "Packing"))
    python = train(plan_training(load_layout(SMALL), TrainingOptions(goals=("Packing",))))
    assert np.array_equal(cli.q_column(0), python.q_column(0)) and cli.training["episodes"] == python.training["episodes"] == 36
