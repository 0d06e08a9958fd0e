"""``qroute show-qtable``, ``show-rewards``, ``show-policy``, ``show-values`` and ``show-training``:
what a model learned, as tables on a terminal and csv/tsv/json in pipelines."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import (
    ImageOption,
    ModelOption,
    PolicyFormat,
    ShownGoalOption,
    TableFormat,
    complete_location,
    drew,
    image_path,
    model_path,
    shown_goal,
    table_format,
    table_format_option,
)
from qroute.cli.training import RewardScheme
from qroute.errors import OptionError

if TYPE_CHECKING:
    from qroute.model.trained import Model
    from qroute.output.terminal import Streams


@app.command("show-qtable", epilog=examples("qroute show-qtable --goal L1", "qroute show-qtable --format csv > q.csv"))
def show_qtable(
    goal: Optional[str] = typer.Option(
        None,
        help="The goal to show. [default: all goals in csv/tsv/json; the top-priority one in a table]",
        autocompletion=complete_location,
        show_default=False,
    ),
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = table_format_option(),
) -> None:
    """Print the learned Q-values."""
    from qroute.model.trained import open_model
    from qroute.output import formats, render

    out = streams()
    trained = open_model(model_path(model))  # reads the goals shown, one at a time
    layout = trained.layout
    fmt = table_format(out, fmt)
    if fmt is TableFormat.table:
        out.console().print(render.qtable(trained, shown_goal(trained, goal)))
        return
    columns = [trained.column(layout.index(goal))] if goal is not None else range(len(trained.goals))
    if goal is None:
        trained.verify()  # every goal is shown: refuse a damaged one before printing any
    writer = formats.TableWriter(out.out, fmt.value, formats.long_columns(layout, "q"))
    for column in columns:
        writer.rows(
            formats.long_rows(
                layout,
                int(trained.goals[column]),
                trained.q_column(column),
                None if trained.rewards.terminal else float(trained.q_stay[column]),
            )
        )


@app.command(
    "show-rewards",
    epilog=examples(
        "qroute show-rewards --goal L6", "qroute show-rewards --layout layouts/guitar.yaml --rewards living-penalty --format csv"
    ),
)
def show_rewards(
    goal: Optional[str] = typer.Option(
        None, help="The goal whose rewards to show. [default: as show-qtable]", autocompletion=complete_location, show_default=False
    ),
    model: Optional[Path] = ModelOption,
    layout_file: Optional[Path] = typer.Option(
        None, "--layout", help="Show the rewards of this layout file instead of the model's.", show_default=False
    ),
    rewards: Optional[RewardScheme] = typer.Option(
        None, help="With --layout: the reward scheme. [default: the layout's, else auto]", show_default=False
    ),
    fmt: Optional[TableFormat] = table_format_option(),
) -> None:
    """Print the reward table the layout builds for a goal."""
    from qroute.output import formats, render

    out = streams()
    if layout_file is not None:
        from qroute.layouts.layout import load_layout
        from qroute.learning.plan import TrainingOptions, plan_training
        from qroute.mdp.environment import Environment

        layout = load_layout(layout_file)
        goals = [layout.index(goal)] if goal is not None else list(range(layout.size))
        plan = plan_training(
            layout, TrainingOptions(rewards=rewards.value if rewards else None, goals=tuple(layout.names[g] for g in goals))
        )
        env = Environment(layout, plan.goals, plan.rewards, plan.slip)
        shown = layout.index(goal) if goal is not None else (layout.top_priority if layout.top_priority is not None else 0)
    else:
        from qroute.model.trained import open_model

        if rewards is not None:
            raise OptionError("--rewards goes with --layout; a model keeps the scheme it was trained with")
        trained = open_model(model_path(model))  # no Q-values needed
        layout, env = trained.layout, trained.environment
        goals = [layout.index(goal)] if goal is not None else trained.goals.tolist()
        if goal is not None:
            trained.column(goals[0])
        shown = shown_goal(trained, goal)
    fmt = table_format(out, fmt)
    if fmt is TableFormat.table:
        per_move, stay = env.reward_table(shown)
        out.console().print(render.rewards_table(layout, per_move, stay, shown, env.rewards.scheme))
        return
    writer = formats.TableWriter(out.out, fmt.value, formats.long_columns(layout, "reward"))
    for g in goals:
        per_move, stay = env.reward_table(int(g))
        writer.rows(formats.long_rows(layout, int(g), per_move, stay))


@app.command("show-policy", epilog=examples("qroute show-policy --goal Packing", "qroute show-policy --goal L1 --format json"))
def show_policy(
    goal: Optional[str] = ShownGoalOption,
    model: Optional[Path] = ModelOption,
    fmt: Optional[PolicyFormat] = typer.Option(
        None, "--format", help="Output format. [default: map for a grid on a terminal, else csv]", show_default=False
    ),
    image: Optional[Path] = ImageOption,
) -> None:
    """Show the best move from every location toward a goal (on a terminal in colour: over a heat map of the values)."""
    from qroute.output import formats
    from qroute.routing.routes import arriving_next_hops

    out = streams()
    image, trained, target = _goal_view(model, goal, image)
    layout = trained.layout
    next_hops = arriving_next_hops(trained, target)  # reads this goal only
    if fmt is None:
        fmt = PolicyFormat.map if out.out_is_terminal and layout.grid is not None else PolicyFormat.csv
    if fmt is PolicyFormat.map:
        from qroute.output import render

        if layout.grid is None:
            raise OptionError("--format map draws grid layouts only; use csv, tsv or json")
        marks = render.policy_marks(layout, next_hops, target, out.arrows())
        if render.shows_colour(out):
            from qroute.model.trained import location_values
            from qroute.output.pictures.data import layout_hazards

            out.console().print(
                render.value_heatmap(layout, location_values(trained, target), goal=target, hazards=layout_hazards(layout), marks=marks)
            )
        else:
            out.console().print(render.grid_picture(layout, marks), end="")
    else:
        writer = formats.TableWriter(out.out, fmt.value, ("location", "next"))
        names = layout.names
        for s in range(layout.size):
            n = int(next_hops[s])
            writer.row((names[s], names[n] if n >= 0 and s != target else None))
    _draw_policy(out, image, trained, target)


def _goal_view(model: Optional[Path], goal: Optional[str], image: Optional[Path]) -> tuple[Optional[Path], Model, int]:
    """What show-policy and show-values start from: the checked ``--image``, the model, the goal shown."""
    from qroute.model.trained import open_model

    image = image_path(image, inputs=[("the model", model_path(model))])
    trained = open_model(model_path(model))
    return image, trained, shown_goal(trained, goal)


def _draw_policy(out: Streams, image: Optional[Path], trained: Model, target: int) -> None:
    if image is not None:
        from qroute.output.pictures.draw import draw_policy

        drew(out, draw_policy(image, trained, target))


@app.command("show-values", epilog=examples("qroute show-values --goal r0c3", "qroute show-values --format csv > values.csv"))
def show_values(
    goal: Optional[str] = ShownGoalOption,
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = table_format_option("table on a terminal (a map of the values for a grid), else csv"),
    numbers: bool = typer.Option(False, "--numbers", help="On a colour terminal: write the values in the heat map's cells."),
    image: Optional[Path] = ImageOption,
) -> None:
    """Print V(s) = max_a Q(s, a) of every location for a goal (empty where the goal cannot be reached)."""
    from qroute.model.trained import goal_values
    from qroute.output import formats
    from qroute.output.pictures.data import layout_hazards

    out = streams()
    image, trained, target = _goal_view(model, goal, image)
    layout = trained.layout
    values = goal_values(trained, target)  # reads this goal only
    fmt = table_format(out, fmt)
    if fmt is TableFormat.table:
        from qroute.output import render

        if layout.grid is not None:
            colour = render.shows_colour(out)
            heat = render.value_heatmap(layout, values, goal=target, hazards=layout_hazards(layout), numbers=numbers or not colour)
            out.console().print(heat, end="")
        else:
            out.console().print(render.values_table(layout, values, target))
    else:
        writer = formats.TableWriter(out.out, fmt.value, ("location", "value"))
        writer.rows((layout.names[s], float(v)) for s, v in enumerate(values.tolist()))
    if image is not None:
        from qroute.output.pictures.draw import draw_values

        drew(out, draw_values(image, trained, target))


@app.command("show-training", epilog=examples("qroute show-training", "qroute show-training --format csv > curve.csv"))
def show_training(
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = table_format_option(),
) -> None:
    """Print the training history: per chunk of episodes, the largest TD error, the share of greedy
    moves that changed and the share of pairs check would pass (empty where only a sample of the
    goals was measured: ``train --curve`` draws that)."""
    from qroute.model.trained import open_model
    from qroute.output import formats

    out = streams()
    with open_model(model_path(model)) as trained:
        history = trained.training.get("history") or []
    columns = ("first", "last", "td_error", "policy_changed", "optimal_share")
    rows = [tuple(chunk.get(c) for c in columns) for chunk in history]
    fmt = table_format(out, fmt)
    if fmt is TableFormat.table:
        from qroute.output import render

        out.console().print(render.history_table(columns, rows))
        return
    formats.TableWriter(out.out, fmt.value, columns).rows(rows)
