"""``qroute simulate`` (Monte Carlo trips under the model's slip) and ``qroute values`` (Monte Carlo
prediction from a trip log)."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import (
    ModelOption,
    ReportFormat,
    TableFormat,
    complete_location,
    drew,
    image_path,
    model_path,
    report_format_option,
    table_format,
    table_format_option,
)
from qroute.errors import OptionError, RouteError, shown


@app.command(epilog=examples("qroute simulate L9 L1 --trips 1000", "qroute simulate L9 L1 --log - | qroute values - --first-visit"))
def simulate(
    start: str = typer.Argument(..., help="Where the trips start.", autocompletion=complete_location),
    goal: str = typer.Argument(..., help="Where they go.", autocompletion=complete_location),
    trips: int = typer.Option(1000, help="How many trips."),
    seed: int = typer.Option(0, help="Seed of the random generator."),
    max_steps: Optional[int] = typer.Option(
        None,
        "--max-steps",
        help="A trip that has not arrived after this many moves stops. [default: 20 x locations, at least 1,000]",
        show_default=False,
    ),
    model: Optional[Path] = ModelOption,
    fmt: ReportFormat = report_format_option(),
    log: Optional[str] = typer.Option(
        None,
        "--log",
        help="Write every trip as CSV rows trip,location,reward to this file ('-': stdout, and the report goes to stderr).",
        show_default=False,
    ),
    image: Optional[Path] = typer.Option(
        None,
        "--image",
        help="Draw how often the robots were in each location into this PNG or SVG file (needs the plot extra).",
        show_default=False,
    ),
) -> None:
    """Monte Carlo trips under the model's slip, following its learned policy."""
    import numpy as np

    from qroute.checking.montecarlo import LOG_COLUMNS, run_trips
    from qroute.mdp.exact import shortest_distances
    from qroute.model.trained import open_model
    from qroute.output import formats, reports

    out = streams()
    if seed < 0:
        raise OptionError(f"--seed must be 0 or more, got {seed}")
    if max_steps is not None and max_steps < 1:
        raise OptionError(f"--max-steps must be at least 1, got {max_steps}")
    from qroute.output.writing import check_output, open_output

    log_target = None if log in (None, "-") else check_output(log, "--log", [("the model", model_path(model)), ("the --image file", image)])
    image = image_path(image, inputs=[("the model", model_path(model))])
    trained = open_model(model_path(model))  # reads the one goal simulated
    layout = trained.layout
    origin, target = layout.index(start), layout.index(goal)
    trained.column(target)
    names = layout.names
    if not np.isfinite(shortest_distances(layout, np.array([target]), hops=True)[origin, 0]):
        raise RouteError(
            f"no route from {names[origin]} to {names[target]}: {names[target]} cannot be reached from {names[origin]} in this layout"
        )
    cap = max_steps or max(1000, 20 * layout.size)
    report_stream = out.err if log == "-" else out.out

    def trip_rows(writer: Any) -> Callable[..., None]:
        return lambda trip, location, reward: writer.rows(zip(trip.tolist(), (names[i] for i in location.tolist()), reward.tolist()))

    rng = np.random.default_rng(seed)
    if log is None:
        result = run_trips(trained, origin, target, trips, rng, cap)
    elif log == "-":
        result = run_trips(trained, origin, target, trips, rng, cap, trip_rows(formats.TableWriter(out.out, "csv", LOG_COLUMNS)))
    else:
        assert log_target is not None  # checked above for every --log but "-"
        with open_output(log_target, what="the trip log") as f:
            result = run_trips(trained, origin, target, trips, rng, cap, trip_rows(formats.TableWriter(f, "csv", LOG_COLUMNS)))
    stats = result.stats
    hazards = bool(trained.layout.hazards)  # hazard_rate only where there are hazards
    if fmt is ReportFormat.json:
        formats.write_json(report_stream, reports.trips_record(stats, hazards))
    else:
        print(reports.trips_text(stats, hazards), file=report_stream)
    lost = 1.0 - stats.success_rate - stats.hazard_rate
    if lost > 0:
        out.warn(f"{100 * lost:.1f}% of the trips did not arrive within {cap:,} moves")
    if image is not None:
        from qroute.output.pictures.draw import draw_trips

        drew(out, draw_trips(image, trained, result, origin, target))


@app.command(
    "values", epilog=examples("qroute values trips.csv", "qroute simulate L9 L1 --log - | qroute values - --every-visit --format json")
)
def values_command(
    trips_log: str = typer.Argument(..., metavar="TRIPS", help="A trip log, CSV trip,location,reward ('-' for stdin)."),
    first_visit: bool = typer.Option(
        True, "--first-visit/--every-visit", help="Average the return after each location's first visit per trip, or after every visit."
    ),
    gamma: float = typer.Option(1.0, help="Discount of the returns, in [0, 1]."),
    fmt: Optional[TableFormat] = table_format_option(),
) -> None:
    """Monte Carlo prediction: each location's value from logged trips."""
    from qroute.checking.montecarlo import monte_carlo_values, read_trip_log
    from qroute.files.reading import read_input
    from qroute.output import formats

    out = streams()
    if not 0.0 <= gamma <= 1.0:
        raise OptionError(f"--gamma must be in [0, 1], got {gamma:g}")
    label = "stdin" if trips_log == "-" else trips_log
    values = monte_carlo_values(read_trip_log(read_input(trips_log, sys.stdin), label), gamma, first_visit)
    overflowed = [v.location for v in values if not math.isfinite(v.value)]
    if overflowed:
        out.warn(
            f"the returns of {len(overflowed):,} locations (first: {shown(overflowed[0])}) overflow a float64; "
            "they are written as empty (null in JSON)"
        )
    fmt = table_format(out, fmt)
    if fmt is TableFormat.table:
        from qroute.output import render

        out.console().print(render.monte_carlo_table(values, first_visit, gamma))
        return
    writer = formats.TableWriter(out.out, fmt.value, ("location", "value"))
    writer.rows((v.location, float(v.value)) for v in values)
