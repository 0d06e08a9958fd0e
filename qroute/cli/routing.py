"""``qroute route``: the learned route from a start to a goal, or for every pair of a file."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import (
    ImageOption,
    ModelOption,
    PairsFormat,
    RouteFormat,
    complete_location,
    drew,
    goal_or_default,
    image_path,
    model_path,
)
from qroute.errors import ExitCode, OptionError

if TYPE_CHECKING:
    from qroute.model.trained import Model
    from qroute.output.terminal import Streams


@app.command(
    epilog=examples(
        "qroute route L9 L1",
        "qroute route L9 L1 --via L3 --format json",
        "qroute route --pairs pairs.tsv --format csv",
        "qroute route Dock Packing --map",
    )
)
def route(
    start: Optional[str] = typer.Argument(None, help="Where the robot starts.", autocompletion=complete_location, show_default=False),
    goal: Optional[str] = typer.Argument(
        None, help="Where it goes. [default: the layout's top-priority location]", autocompletion=complete_location, show_default=False
    ),
    via: Optional[list[str]] = typer.Option(
        None, "--via", help="A stop on the way (repeatable, in order).", autocompletion=complete_location, show_default=False
    ),
    model: Optional[Path] = ModelOption,
    fmt: RouteFormat = typer.Option(RouteFormat.text, "--format", help="Output format."),
    pairs: Optional[str] = typer.Option(
        None,
        "--pairs",
        help="Route every pair of this file ('-' for stdin): START<TAB>GOAL lines, or what --format csv, tsv or json writes.",
        show_default=False,
    ),
    pairs_format: PairsFormat = typer.Option(
        PairsFormat.auto, "--pairs-format", help="How --pairs is written; auto tells from its first line."
    ),
    draw_map: bool = typer.Option(False, "--map", help="Draw the route over the grid (grid layouts)."),
    image: Optional[Path] = ImageOption,
) -> None:
    """Print the learned route from START to GOAL."""
    from qroute.model.trained import open_model
    from qroute.output import formats
    from qroute.routing.routes import plan_route

    out = streams()
    if draw_map and (pairs is not None or fmt is not RouteFormat.text):
        raise OptionError("--map draws one route for people; use it without --pairs and with --format text")
    if image is not None and pairs is not None:
        raise OptionError("--image draws one route; use it without --pairs")
    image = image_path(image, inputs=[("the model", model_path(model))])
    if pairs is not None:
        if start is not None or goal is not None:
            raise OptionError("give either START [GOAL] or --pairs FILE, not both")
        _route_batch(out, open_model(model_path(model)), pairs, pairs_format.value, fmt, tuple(via or ()))
        return
    if start is None:
        raise OptionError("missing START: say where the robot starts (or give --pairs FILE)")
    trained = open_model(model_path(model))  # reads only the goals the route goes to
    layout = trained.layout
    origin = layout.index(start)
    target = goal_or_default(layout, goal)
    stops = tuple(layout.index(v) for v in via or ())
    found = plan_route(trained, origin, target, stops)
    if draw_map:
        from qroute.output import render

        if layout.grid is None:
            raise OptionError("--map draws grid layouts only; this layout is a list of locations")
        marks = render.route_marks(layout, found.stops, out.arrows())
        out.console().print(render.grid_picture(layout, marks, set(found.stops)), end="")
    print_routes(out, [formats.route_record(layout.names, found)], fmt, single=True)
    if image is not None:
        from qroute.output.pictures.draw import draw_route

        drew(out, draw_route(image, trained, found))


def print_routes(out: Streams, records: list[dict[str, Any]], fmt: RouteFormat, single: bool = False) -> None:
    from qroute.output import formats
    from qroute.output.text import escape_text

    if fmt is RouteFormat.text:
        arrow = out.arrow()
        for record in records:
            out.out.write((arrow.join(map(escape_text, record["route"])) if record.get("route") else "") + "\n")
        return
    if fmt is RouteFormat.json:
        if single:
            formats.write_json(out.out, records[0])
        else:
            out.out.writelines(formats.json_line(record) for record in records)
        return
    formats.TableWriter(out.out, fmt.value, formats.ROUTE_COLUMNS).rows(formats.route_row(record) for record in records)


def _route_batch(out: Streams, trained: Model, source: str, pairs_format: str, fmt: RouteFormat, via: tuple[str, ...]) -> None:
    from qroute.files.reading import read_input
    from qroute.output import formats
    from qroute.routing.batch import route_pairs
    from qroute.routing.pairs import read_pairs

    label = "stdin" if source == "-" else source
    answers = route_pairs(trained, read_pairs(read_input(source, sys.stdin), label, pairs_format), label, via)
    names = tuple(trained.layout.names)  # every name made once, not once per stop
    records = []
    for answer in answers:
        if answer.route is not None:
            records.append(formats.route_record(names, answer.route))
        else:
            out.note(f"error: {answer.error}")
            records.append(
                formats.failed_route_record(names[answer.start], names[answer.goal], [names[s] for s in answer.stops], str(answer.error))
            )
    print_routes(out, records, fmt)
    if any(answer.route is None for answer in answers):
        raise typer.Exit(ExitCode.FAILED)
