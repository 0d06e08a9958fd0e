"""``qroute train``: learn every route of a layout and save the model."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import ModelOption, drew, image_path
from qroute.errors import InputError, OptionError
from qroute.model.location import default_model_path
from qroute.output.terminal import ProgressBar

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout, LayoutSize
    from qroute.output.terminal import Streams


class Method(str, Enum):
    q_learning = "q-learning"
    sarsa = "sarsa"
    value_iteration = "value-iteration"


class RewardScheme(str, Enum):
    auto = "auto"
    destination_bonus = "destination-bonus"
    living_penalty = "living-penalty"


class Explore(str, Enum):
    epsilon = "epsilon"
    softmax = "softmax"


class GridMoves(str, Enum):
    four = "4"
    eight = "8"


class SlipTo(str, Enum):
    sides = "sides"
    others = "others"


class Precision(str, Enum):
    auto = "auto"
    float32 = "float32"
    float64 = "float64"


RewardsOption = typer.Option(None, help="Reward scheme. [default: the layout's, else auto]", show_default=False)


@app.command(
    epilog=examples(
        "qroute train layouts/guitar.yaml",
        "qroute train layouts/large-warehouse.yaml --goal Dock1 --goal Packing",
        "qroute train maze.map --slip 0.1 --episodes 5000",
        "qroute train den312d.map --moves 8 --scenarios den312d.map.scen",
    )
)
def train(
    layout_file: Path = typer.Argument(..., metavar="LAYOUT", help="A YAML layout or a MovingAI .map file."),
    alpha: Optional[float] = typer.Option(None, help="Learning rate, in (0, 1]. [default: 0.9; 0.1 under slip]", show_default=False),
    gamma: Optional[float] = typer.Option(
        None, help="Discount, in [0, 1]. [default: 0.75 for destination-bonus rewards, 1 for living-penalty]", show_default=False
    ),
    episodes: Optional[int] = typer.Option(
        None, help="Training episodes. [default: sized from the layout, stopping once converged]", show_default=False
    ),
    epsilon: Optional[float] = typer.Option(
        None, help="Exploration probability, in [0, 1]. [default: 1 for q-learning, 0.1 for sarsa]", show_default=False
    ),
    seed: int = typer.Option(0, help="Seed of the random generator; the same seed gives the same model."),
    goal: Optional[list[str]] = typer.Option(
        None, "--goal", help="Train for this goal (repeatable). [default: every location]", show_default=False
    ),
    model: Optional[str] = ModelOption,  # a str keeps a trailing '/', which is refused
    rewards: Optional[RewardScheme] = RewardsOption,
    goal_reward: Optional[float] = typer.Option(
        None, "--goal-reward", help="Reward of arriving at a goal (rewards.goal). [default: the layout's, else 999]", show_default=False
    ),
    living_penalty: Optional[float] = typer.Option(
        None,
        "--living-penalty",
        help="Cost of a move per unit of its length, living-penalty rewards (rewards.living_penalty). [default: the layout's, else 1]",
        show_default=False,
    ),
    move_reward: Optional[float] = typer.Option(
        None,
        "--move-reward",
        help="Reward of a move, destination-bonus rewards (rewards.move). [default: the layout's, else 1]",
        show_default=False,
    ),
    precision: Precision = typer.Option(
        Precision.auto,
        help="Q-values: float32, or float64 (twice the memory); auto: float32 unless it cannot tell the layout's routes apart.",
    ),
    method: Method = typer.Option(Method.q_learning, help="Learning (or planning) method."),
    explore: Explore = typer.Option(Explore.epsilon, help="Exploration rule: epsilon-greedy or softmax (Boltzmann)."),
    temperature: float = typer.Option(1.0, help="Softmax temperature."),
    decay: Optional[float] = typer.Option(
        None,
        help="Epsilon or temperature is multiplied by this after every episode, in (0, 1]. "
        "[default: 1 for q-learning; for sarsa, down to 1/10,000 of the start over the episodes]",
        show_default=False,
    ),
    slip: Optional[float] = typer.Option(
        None,
        help="Probability that the robot makes another move than the one chosen, in [0, 1). [default: the layout's, else 0]",
        show_default=False,
    ),
    passable: str = typer.Option(
        "", help="MovingAI map characters to read as floor (for maps with non-standard characters).", show_default=False
    ),
    blocked: str = typer.Option("", help="MovingAI map characters to read as blocked.", show_default=False),
    moves: Optional[GridMoves] = typer.Option(
        None,
        help="Grids: 4 moves per cell, or 8 with the diagonals (sqrt(2) long, no corner cutting). [default: the layout's, else 4]",
        show_default=False,
    ),
    slip_to: Optional[SlipTo] = typer.Option(
        None,
        "--slip-to",
        help="Where a slipping robot goes: sides (a perpendicular heading, compass grids) or others (another move). "
        "[default: the layout's]",
        show_default=False,
    ),
    scenarios: Optional[Path] = typer.Option(
        None, "--scenarios", help="Train the goals that this MovingAI .scen file's lines name.", show_default=False
    ),
    bucket: Optional[list[int]] = typer.Option(
        None, "--bucket", help="With --scenarios: only this bucket's lines (repeatable).", show_default=False
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No summary (errors and warnings are still shown)."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="The full convergence table in the summary."),
    curve: Optional[Path] = typer.Option(
        None,
        "--curve",
        help="Draw the learning curve (TD error of learned values, greedy moves changed, pairs check passes) into this PNG or SVG file.",
        show_default=False,
    ),
    workers: Optional[int] = typer.Option(
        None, help="Train goal shards on a local Dask cluster of this many worker processes (needs qroute[dask]).", show_default=False
    ),
    scheduler: Optional[str] = typer.Option(
        None,
        envvar="QROUTE_SCHEDULER",
        help="Train goal shards on the running Dask cluster at this address. [env: QROUTE_SCHEDULER]",
        show_default=False,
        show_envvar=False,
    ),
    shard_goals: Optional[int] = typer.Option(
        None,
        help="Goals per shard on a Dask cluster. [default: 2 shards per worker, each within half a worker's memory]",
        show_default=False,
    ),
) -> None:
    """Learn every route of a layout with Q-learning and save the model."""
    from qroute.layouts.layout import load_layout
    from qroute.learning.memory import available_memory
    from qroute.learning.pipeline import train_and_save
    from qroute.learning.plan import TrainingOptions, check_memory
    from qroute.model.store import model_target
    from qroute.output import reports

    out = streams()
    if quiet and verbose:
        raise OptionError("--quiet and --verbose do not go together")
    legend = _map_legend(passable, blocked)
    if curve is not None and method is Method.value_iteration:
        raise OptionError("--curve draws a learning curve; value iteration plans in sweeps and has none")
    curve = image_path(
        curve, "--curve", [("the layout", layout_file), ("the model", model or default_model_path()), ("the scenario file", scenarios)]
    )
    cluster = _cluster_spec(workers, scheduler, shard_goals)
    target = model_target(model)  # refuses devices, folders, non-models, read-only files, missing folders
    with ProgressBar(out) as progress:
        progress.update("reading the layout")
        memory = available_memory()

        def early_check(size: LayoutSize) -> int:
            # before anything proportional to the layout is built: would its training fit in memory?
            # With --scenarios the goals are the scenario's (or its --bucket lines'), known once the
            # file is read against the layout: here the layout with one goal, the plan checks them all.
            goals = 1 if scenarios is not None else len(set(goal)) if goal else size.size
            return check_memory(size, goals, memory, Path(layout_file).stem)

        reward_values = _reward_overrides(goal_reward, living_penalty, move_reward)
        layout = load_layout(
            layout_file,
            legend,
            check_size=None if cluster else early_check,
            moves=int(moves.value) if moves else None,
            slip_to=slip_to.value if slip_to else None,
            rewards=reward_values,
        )
        if scenarios is not None:
            goal = _scenario_goals(out, layout, scenarios, bucket, goal)
        elif bucket:
            raise OptionError("--bucket picks lines of a scenario file: give it with --scenarios")
        options = TrainingOptions(
            method=method.value,
            alpha=alpha,
            gamma=gamma,
            episodes=episodes,
            epsilon=epsilon,
            explore=explore.value,
            temperature=temperature,
            decay=decay,
            seed=seed,
            rewards=rewards.value if rewards else None,
            slip=slip,
            goals=tuple(goal) if goal else None,
            read_with=_read_with(moves, slip_to, passable, blocked, reward_values, scenarios, bucket),
            precision=precision.value,
        )
        run = train_and_save(
            layout,
            options,
            target,
            memory=memory,
            cluster=cluster,
            progress=progress.core,
            announce=lambda plan: _announce(progress, layout, plan, quiet),
        )
    warning = reports.replaced_warning(run.replaced, run.model, target.path)
    if warning:
        out.warn(warning)
    if not quiet:
        if run.cluster is not None:
            out.note(reports.shards_line(run.model, run.cluster))
        for line in reports.training_summary(run.model, run.check, run.seconds, target.path, verbose):
            out.note(line)
    if curve is not None:
        from qroute.output.pictures.draw import draw_curve

        drew(out, draw_curve(curve, run.model))
    warning = (
        reports.undertrained_warning(run.check, episodes)
        if episodes is not None
        else reports.default_training_warning(run.check, run.model, out.arrow())
    )
    if warning:
        out.warn(warning)


def _reward_overrides(goal: Optional[float], living_penalty: Optional[float], move: Optional[float]) -> dict[str, float]:
    """The reward options given, keyed as a layout's ``rewards``."""
    given = {"goal": goal, "living_penalty": living_penalty, "move": move}
    return {key: value for key, value in given.items() if value is not None}


def _announce(progress, layout: Layout, plan, quiet: bool) -> None:
    """Before training: the plan's line (unless quiet) and its warnings (always)."""
    from qroute.output import reports

    if not quiet:
        progress.note(reports.announcement(layout, plan))
    for warning in plan.warnings:
        progress.note(f"warning: {warning}")


_ASKED_REWARD = {"goal": "goal_reward", "living_penalty": "living_penalty", "move": "move_reward"}  # rewards key -> AskedOptions key


def _read_with(
    moves: Optional[GridMoves],
    slip_to: Optional[SlipTo],
    passable: str,
    blocked: str,
    rewards: dict[str, float],
    scenarios: Optional[Path],
    buckets: Optional[list[int]],
) -> tuple[tuple[str, object], ...]:
    """The options that read the layout and chose the goals, as given: the model records them
    (``ModelOptions.asked``) so that advice to train again repeats them."""
    given: list[tuple[str, object]] = []
    if moves is not None:
        given.append(("moves", int(moves.value)))
    if slip_to is not None:
        given.append(("slip_to", slip_to.value))
    given += [(name, chars) for name, chars in (("passable", passable), ("blocked", blocked)) if chars]
    given += [(_ASKED_REWARD[key], value) for key, value in rewards.items()]
    if scenarios is not None:
        given.append(("scenarios", str(scenarios)))
        if buckets:
            given.append(("buckets", sorted(set(buckets))))
    return tuple(given)


def _map_legend(passable: str, blocked: str) -> dict[str, str]:
    both = sorted(set(passable) & set(blocked))
    if both:
        raise OptionError(f"map character '{both[0]}' is given to both --passable and --blocked")
    return {c: "floor" for c in passable} | {c: "blocked" for c in blocked}


def _cluster_spec(workers: Optional[int], scheduler: Optional[str], shard_goals: Optional[int]):  # -> ClusterSpec | None
    from qroute.learning.pipeline import ClusterSpec

    if workers is not None or scheduler is not None:  # --scheduler '' is refused, not trained locally
        from qroute.learning.cluster import check_cluster_options

        check_cluster_options(workers, scheduler, shard_goals)  # before any work: Dask there, options that fit
        return ClusterSpec(workers, scheduler, shard_goals)
    if shard_goals is not None:
        raise OptionError("--shard-goals needs --workers N or --scheduler ADDRESS")
    return None


def _scenario_goals(out: Streams, layout: Layout, path: Path, buckets: Optional[list[int]], goals: Optional[list[str]]) -> list[str]:
    from qroute.layouts.scenarios import read_scenario

    if goals:
        raise OptionError("--goal and --scenarios do not go together: the scenario file names the goals")
    scenario = read_scenario(path, layout, buckets or None)
    for warning in scenario.warnings:
        out.warn(warning)
    if not scenario.problems:
        which = f" in bucket {', '.join(map(str, sorted(set(buckets))))}" if buckets else ""
        raise InputError(f"{path}: the scenario file has no line{which}: nothing to train")
    return [layout.names[g] for g in scenario.goals]
