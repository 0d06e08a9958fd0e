"""Goal shards: a goal learns the same Q-values whichever goals are trained with it, and a
training on a Dask cluster writes the same model as one process (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR
from test_optimality import random_layout_yaml

import qroute.learning.training
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train

OPTION_SETS = {
    "q-learning": TrainingOptions(),
    "destination-bonus": TrainingOptions(rewards="destination-bonus"),
    "slip": TrainingOptions(slip=0.2, episodes=120),
    "epsilon 0.3, auto stop": TrainingOptions(epsilon=0.3),
    "softmax": TrainingOptions(explore="softmax", temperature=2.0, decay=0.99, episodes=150),
    "sarsa": TrainingOptions(method="sarsa", episodes=200),
    "sarsa softmax slip": TrainingOptions(method="sarsa", explore="softmax", slip=0.1, episodes=150),
}


def shard_q(plan, shards):
    """Each goal's Q column and stay value, trained in the given shards (lists of goal positions)."""
    q = np.full((plan.layout.move_count, len(plan.goals)), np.nan, dtype=np.float32)
    stay = np.full(len(plan.goals), np.nan, dtype=np.float32)
    for columns in shards:
        model = train(plan, columns=np.array(columns))
        assert model.goals.tolist() == plan.goals[columns].tolist()
        q[:, columns] = model.q
        stay[columns] = model.q_stay
    return q, stay


@pytest.mark.parametrize("name", OPTION_SETS)
def test_any_goal_subset_learns_exactly_what_all_goals_learn(name, write_layout):
    text, n = random_layout_yaml(7, sizes=(25, 30))
    layout = load_layout(write_layout(text))
    plan = plan_training(layout, OPTION_SETS[name])
    whole = train(plan)
    order = np.random.default_rng(1).permutation(n)
    for shards in ([order[:3].tolist(), order[3:].tolist()], [[int(g)] for g in order[::-1]]):
        q, stay = shard_q(plan, shards)
        np.testing.assert_array_equal(q, whole.q)  # bit for bit
        np.testing.assert_array_equal(stay, whole.q_stay)


def test_band_by_band_sweeps_are_decided_by_the_plan_not_the_shard(monkeypatch):
    layout = load_layout(GUITAR)
    plan = plan_training(layout, TrainingOptions(slip=0.1, episodes=60))
    # enough values for bands with all 9 goals, too few with one
    monkeypatch.setattr(qroute.learning.training, "BAND_VALUES", layout.move_count * 9 * (plan.longest_route + 2) // 8)
    assert len(qroute.learning.training.sweep_orders(layout, 9, plan.longest_route)) == 2
    assert len(qroute.learning.training.sweep_orders(layout, 1, plan.longest_route)) == 1
    whole = train(plan)
    q, stay = shard_q(plan, [[g] for g in range(9)])
    np.testing.assert_array_equal(q, whole.q)


def test_a_goal_that_converges_stops_learning_on_its_own(write_layout):
    # along a corridor, a goal near the middle has short routes and its values are final long
    # before those of a goal at an end
    text, n = random_layout_yaml(3, sizes=(30, 30), corridor=True)
    layout = load_layout(write_layout(text))
    plan = plan_training(layout, TrainingOptions(rewards="living-penalty"))
    whole = train(plan)
    assert whole.training["converged"]
    alone = [train(plan, columns=np.array([g])) for g in range(n)]
    assert all(m.training["converged"] for m in alone)
    assert max(m.training["episodes"] for m in alone) == whole.training["episodes"]
    assert min(m.training["episodes"] for m in alone) < whole.training["episodes"]


# ----------------------------------------------------------------------------------------------
# On a local Dask cluster of 2 workers (the CLI in a subprocess, as a user runs it)

import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from helpers import ROOT, assert_clean_error  # noqa: E402

from qroute.model.trained import load_model  # noqa: E402

distributed = pytest.importorskip("distributed", reason="the Dask tests need qroute[dask]")


def qroute_process(args, **kwargs):
    return subprocess.run(
        [sys.executable, "-m", "qroute", *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=180, **kwargs
    )


def corridor_layout(write_layout, n=40):
    text, _ = random_layout_yaml(11, sizes=(n, n), corridor=True)
    return write_layout(text, name="corridor.yaml")


@pytest.mark.parametrize(
    "extra",
    [[], ["--slip", "0.15", "--episodes", "150"], ["--method", "sarsa", "--episodes", "100"]],
    ids=["deterministic", "slip", "sarsa"],
)
def test_two_workers_write_the_same_q_values_as_one_process(extra, write_layout, tmp_path):
    layout = corridor_layout(write_layout)
    alone, shards = tmp_path / "alone.npz", tmp_path / "shards.npz"
    first = qroute_process(["train", layout, "--model", alone, "--seed", "5", *extra])
    assert first.returncode == 0, first.stderr
    second = qroute_process(["train", layout, "--model", shards, "--seed", "5", "--workers", "2", "--shard-goals", "7", *extra])
    assert second.returncode == 0, second.stderr
    assert "6 shards on 2 workers" in second.stderr + second.stdout
    a, b = load_model(alone), load_model(shards)
    assert b.goals.tolist() == a.goals.tolist()
    np.testing.assert_array_equal(b.q, a.q)  # bit for bit
    np.testing.assert_array_equal(b.q_stay, a.q_stay)
    assert b.training["check"] == a.training["check"]  # the shards checked every goal
    assert [s["goals"] for s in b.training["shards"]] == [7, 7, 7, 7, 7, 5]
    assert sorted(p.name for p in tmp_path.glob("*.npz*")) == ["alone.npz", "shards.npz"]  # no temporary files
    checked = [qroute_process(["check", "--model", m, "--min-optimal", "0", "--format", "json"]) for m in (alone, shards)]
    assert checked[0].returncode == checked[1].returncode == 0, checked[1].stderr
    assert checked[1].stdout == checked[0].stdout.replace(str(alone), str(shards))


def test_on_an_8_connected_grid_the_cluster_plans_from_the_longest_distance_as_one_process_does(write_layout, tmp_path):
    # diagonal moves are sqrt(2) long: the plan's float32 rule needs the longest route's distance,
    # which the shards find and the client takes the largest of
    layout = write_layout(
        "name: octile\nmoves: 8\ngrid: |\n  ........\n  .##.##..\n  ........\n  .#..#.#.\n  ........\n", name="octile.yaml"
    )
    alone, shards = tmp_path / "alone.npz", tmp_path / "shards.npz"
    first = qroute_process(["train", layout, "--model", alone, "-q"])
    assert first.returncode == 0, first.stderr
    second = qroute_process(["train", layout, "--model", shards, "-q", "--workers", "2", "--shard-goals", "9"])
    assert second.returncode == 0, second.stderr
    a, b = load_model(alone), load_model(shards)
    assert b.rewards == a.rewards and b.training["longest_route"] == a.training["longest_route"]
    np.testing.assert_array_equal(b.q, a.q)
    assert [s["goals"] for s in b.training["shards"]] == [9, 9, 9, 6]
    assert b.training["check"] == a.training["check"] and b.training["check"]["optimal"] == b.training["check"]["pairs"]


def test_without_dask_the_cluster_options_are_one_line_errors(run, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    assert_clean_error(run(["train", GUITAR, "--workers", "2"]), 2, "--workers needs Dask: pip install 'qroute[dask]'")
    assert_clean_error(
        run(["train", GUITAR, "--scheduler", "tcp://127.0.0.1:8786"]), 2, "--scheduler needs Dask: pip install 'qroute[dask]'"
    )


def test_without_the_cluster_options_dask_is_not_imported(tmp_path):
    probe = (
        "import sys, runpy; sys.argv = ['qroute', 'train', sys.argv[1], '--model', sys.argv[2], '-q']\n"
        "try:\n    runpy.run_module('qroute', run_name='__main__')\n"
        "except SystemExit:\n    pass\n"
        "print('dask' in sys.modules, 'distributed' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", probe, GUITAR, tmp_path / "m.npz"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.stdout.strip().splitlines()[-1] == "False False", result.stderr


def test_shard_size_follows_the_workers_and_the_clients_memory():
    from types import SimpleNamespace

    from qroute.errors import OptionError, ResourceError
    from qroute.learning.cluster import shard_size

    site = SimpleNamespace(name="site", size=10_000, move_count=25_000)  # 0.58 MB a goal to train, 0.1 MB of Q-values
    assert shard_size(site, 1_000, 2, None) == 250  # 2 shards per worker
    assert shard_size(site, 10_000, 2, None) == 671  # at most 64 MiB of Q-values a shard
    assert shard_size(site, 10_000, 2, 8e9) == 671
    assert shard_size(site, 10_000, 2, 5e8) == 312  # within half a worker: (250 MB - 68.7 MB fixed) / 0.58 MB
    assert shard_size(site, 10_000, 2, None, client_memory=2e8) == 333  # 3 copies of the rows in half the client's memory
    assert shard_size(site, 10_000, 2, None, asked=10) == 10
    with pytest.raises(
        OptionError,
        match=r"^--shard-goals 2,000: the client would hold about 600 MB of a shard's rows, "
        r"more than this machine's 500 MB of free memory; give at most 833$",
    ):
        shard_size(site, 10_000, 2, None, client_memory=5e8, asked=2_000)
    with pytest.raises(ResourceError, match=r"^one goal of 'site' needs about 69 MB, more than 50% of a worker's 100 MB$"):
        shard_size(site, 10_000, 2, 1e8)
    # float64 Q-values: 8 bytes a value everywhere, the client's copies and the 64 MiB cap too
    assert shard_size(site, 10_000, 2, None, itemsize=8) == 335
    assert shard_size(site, 10_000, 2, None, client_memory=2e8, itemsize=8) == 166


def test_cluster_option_mistakes(run):
    assert_clean_error(run(["train", GUITAR, "--shard-goals", "3"]), 2, "--shard-goals needs --workers N or --scheduler ADDRESS")
    assert_clean_error(run(["train", GUITAR, "--workers", "0"]), 2, "--workers must be at least 1, got 0")
    assert_clean_error(run(["train", GUITAR, "--workers", "2", "--shard-goals", "0"]), 2, "--shard-goals must be at least 1, got 0")
    assert_clean_error(
        run(["train", GUITAR, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]),
        2,
        "--workers starts a local cluster and --scheduler uses a running one: give one of them",
    )
    # the options and goals are checked before a cluster is started or reached
    assert_clean_error(run(["train", GUITAR, "--workers", "2", "--goal", "L10"]), 2, startswith="unknown location 'L10'")
    assert_clean_error(run(["train", GUITAR, "--scheduler", "tcp://127.0.0.1:9", "--alpha", "5"]), 2, startswith="--alpha must be")


def test_an_existing_scheduler_is_used_by_address(write_layout, tmp_path, monkeypatch):
    layout = corridor_layout(write_layout, 20)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        monkeypatch.setenv("QROUTE_SCHEDULER", cluster.scheduler_address)
        result = qroute_process(["train", layout, "--model", tmp_path / "env.npz", "--shard-goals", "5"])
        assert result.returncode == 0, result.stderr
        assert "4 shards on 2 workers" in result.stderr
        monkeypatch.delenv("QROUTE_SCHEDULER")
        result = qroute_process(["train", layout, "--model", tmp_path / "option.npz", "--scheduler", cluster.scheduler_address])
        assert result.returncode == 0, result.stderr
        assert len(cluster.scheduler.workers) == 2  # the run started no workers of its own, nor stopped these
    alone = qroute_process(["train", layout, "--model", tmp_path / "alone.npz"])
    assert alone.returncode == 0
    for name in ("env.npz", "option.npz"):
        np.testing.assert_array_equal(load_model(tmp_path / name).q, load_model(tmp_path / "alone.npz").q)


def test_a_shard_larger_than_a_worker_is_refused_before_any_work(tmp_path, trained_guitar):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from warehouses import write_layout as write_warehouse

    layout = tmp_path / "warehouse.yaml"
    write_warehouse(layout, 3000)
    before = trained_guitar.read_bytes()
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None, memory_limit="200MB"
    ) as cluster:
        result = qroute_process(
            ["train", layout, "--model", trained_guitar, "--scheduler", cluster.scheduler_address, "--shard-goals", "2000"]
        )
    assert result.returncode == 2
    assert result.stderr == (
        "error: --shard-goals 2,000: a shard would need about 416 MB, more than a worker's 200 MB memory limit; "
        "give at most 185 (half a worker)\n"
    )
    assert trained_guitar.read_bytes() == before
    assert sorted(p.name for p in tmp_path.glob("*.npz*")) == ["model.npz"]


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    result = qroute_process(["train", GUITAR, "--model", tmp_path / "m.npz", "--scheduler", "tcp://127.0.0.1:9", "-q"])
    assert result.returncode == 2
    assert result.stderr.startswith("error: cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'") and result.stderr.count("\n") == 1
    assert not (tmp_path / "m.npz").exists()
    # (in a process of its own: the half-made Dask client left behind would stall the next cluster a test starts)
    result = qroute_process(["train", GUITAR, "--model", tmp_path / "m.npz", "--scheduler", "foo"])
    assert (result.returncode, result.stderr) == (
        2,
        "error: cannot reach the Dask scheduler at 'foo': missing port number in address 'foo'\n",
    )


def busy_worker_processes(parent_pid: int, timeout: float = 60.0):
    """The Dask worker processes under the CLI process, once they are training."""
    import psutil

    parent = psutil.Process(parent_pid)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        workers = [
            p
            for p in parent.children(recursive=True)
            if "spawn_main" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())
        ]
        # past start-up (imports alone take about a CPU second) and the search of routes: training
        if len(workers) >= 2 and all(p.cpu_times().user > 3.0 for p in workers):
            return workers
        time.sleep(0.2)
    raise AssertionError("the Dask workers did not start training")


def slow_layout(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from warehouses import write_layout as write_warehouse

    path = tmp_path / "warehouse.yaml"
    write_warehouse(path, 800)
    return path, ["--episodes", "1500", "--rewards", "destination-bonus", "--gamma", "0.99", "--shard-goals", "200"]


@pytest.mark.parametrize("retries", [True, False], ids=["dask retries the shard", "no retries: the run fails"])
def test_a_killed_worker_never_leaves_a_model_with_missing_goals(retries, tmp_path, trained_guitar):
    import signal

    layout, options = slow_layout(tmp_path)
    before = trained_guitar.read_bytes()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    if not retries:
        env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "0"
    child = subprocess.Popen(
        [sys.executable, "-m", "qroute", "train", layout, "--model", trained_guitar, "--workers", "2", *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    try:
        victim = busy_worker_processes(child.pid)[0]
        os.kill(victim.pid, signal.SIGKILL)
        out, err = child.communicate(timeout=300)
    finally:
        if child.poll() is None:
            child.kill()
    assert sorted(p.name for p in tmp_path.glob("*.npz*")) == ["model.npz"]  # no temporary files
    if retries:
        assert child.returncode == 0, err
        trained = load_model(trained_guitar)
        assert len(trained.goals) == 786
        alone = qroute_process(["train", layout, "--model", tmp_path / "alone.npz", *options[:-2]])
        assert alone.returncode == 0, alone.stderr
        np.testing.assert_array_equal(trained.q, load_model(tmp_path / "alone.npz").q)
    else:
        assert child.returncode == 1, err
        lines = err.splitlines()
        assert lines[-1].startswith("error: a Dask worker died while training the shard of goals "), err
        assert lines[-1].endswith(", more often than the cluster retries a shard; the model there was left as it was")
        assert "Traceback" not in err
        assert trained_guitar.read_bytes() == before


@pytest.mark.parametrize(
    "stop, code, said", [("SIGTERM", 143, "interrupted by SIGTERM"), ("SIGINT", 130, "interrupted")], ids=["SIGTERM", "Ctrl-C"]
)
def test_a_stop_during_cluster_training_keeps_the_old_model_and_stops_the_cluster(stop, code, said, tmp_path, trained_guitar):
    import signal

    import psutil

    layout, options = slow_layout(tmp_path)
    before = trained_guitar.read_bytes()
    # A shell's background job ignores SIGINT; the user's qroute at a terminal does not. Ctrl-C at
    # a terminal signals the whole process group: the workers too.
    child = subprocess.Popen(
        [sys.executable, "-m", "qroute", "train", layout, "--model", trained_guitar, "--workers", "2", *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        start_new_session=True,
    )
    try:
        workers = busy_worker_processes(child.pid)
        if stop == "SIGINT":
            os.killpg(child.pid, signal.SIGINT)
        else:
            child.send_signal(signal.SIGTERM)
        out, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == code, err
    assert err.splitlines()[-1] == f"error: {said}; the model at {trained_guitar} was left as it was"
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert trained_guitar.read_bytes() == before
    assert sorted(p.name for p in tmp_path.glob("*.npz*")) == ["model.npz"]
    assert not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers)  # the local cluster was closed
