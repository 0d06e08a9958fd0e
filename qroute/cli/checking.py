"""``qroute check``: how close the learned routes are to the exact optimum."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import ModelOption, ReportFormat, model_path, report_format_option
from qroute.errors import ExitCode, InputError, OptionError

if TYPE_CHECKING:
    from qroute.model.trained import Model
    from qroute.output.terminal import Streams


@app.command(
    epilog=examples(
        "qroute check",
        "qroute check --min-optimal 0.99 --format json",
        "qroute check --scenarios den312d.map.scen",
        "qroute train site.yaml && qroute check || echo 'routes not optimal'",
    )
)
def check(
    model: Optional[Path] = ModelOption,
    min_optimal: float = typer.Option(
        1.0, "--min-optimal", help="Exit 1 when the optimal fraction (the share of pairs that meet the yardstick) is below this, in [0, 1]."
    ),
    tolerance: Optional[float] = typer.Option(
        None,
        help="A gap up to this still counts as optimal. [default: 0 without slip; half a move's reward under slip]",
        show_default=False,
    ),
    worst: int = typer.Option(5, help="How many of the worst pairs to list."),
    fmt: ReportFormat = report_format_option(),
    yardstick: Optional[str] = typer.Option(
        None,
        help="What a pair is judged by: shortest (or optimal under slip: within the tolerance of the optimum) or arrival "
        "(its route arrives). [default: arrival for sarsa models, else shortest or optimal]",
        show_default=False,
    ),
    scenarios: Optional[Path] = typer.Option(
        None,
        "--scenarios",
        help="Instead: route every line of this MovingAI .scen file and compare with its optimal length.",
        show_default=False,
    ),
    bucket: Optional[list[int]] = typer.Option(
        None, "--bucket", help="With --scenarios: only this bucket's lines (repeatable).", show_default=False
    ),
) -> None:
    """Compare the learned routes of every trained pair with the exact optimum."""
    from qroute.checking.optimality import YARDSTICKS, check_model, default_tolerance
    from qroute.model.trained import load_model
    from qroute.output import formats, reports
    from qroute.output.terminal import ProgressBar
    from qroute.output.text import escape_text

    out = streams()
    if scenarios is not None:
        _check_scenarios(out, load_model(model_path(model)), scenarios, worst, fmt, bucket)
        return
    if bucket:
        raise OptionError("--bucket picks lines of a scenario file: give it with --scenarios")
    if not 0.0 <= min_optimal <= 1.0:
        raise OptionError(f"--min-optimal must be in [0, 1], got {min_optimal:g}")
    if tolerance is not None and not (tolerance >= 0.0 and math.isfinite(tolerance)):
        raise OptionError(f"--tolerance must be a finite number, 0 or more, got {tolerance:g}")
    if worst < 0:
        raise OptionError(f"--worst must be 0 or more, got {worst}")
    if yardstick is not None and yardstick not in YARDSTICKS:
        raise OptionError(f"--yardstick must be one of {', '.join(YARDSTICKS)}, got '{yardstick}'")
    trained = load_model(model_path(model))
    with ProgressBar(out) as progress:
        report = check_model(trained, worst=worst, tolerance=tolerance, progress=progress.core, yardstick=yardstick)
    used = default_tolerance(trained) if tolerance is None else tolerance
    record = reports.check_record(report, trained.layout.names, used)
    if fmt is ReportFormat.json:
        formats.write_json(out.out, record)
    else:
        out.out.writelines(escape_text(line) + "\n" for line in reports.check_lines(record, out.arrow()))  # names are untrusted
    if report.optimal_fraction < min_optimal:
        out.note(f"error: optimal fraction {report.optimal_fraction:.6g} is below --min-optimal {min_optimal:g}")
        raise typer.Exit(ExitCode.FAILED)


def _check_scenarios(out: Streams, trained: Model, path: Path, worst: int, fmt: ReportFormat, buckets: Optional[list[int]] = None) -> None:
    from qroute.checking.scenarios import check_scenario, scenario_report
    from qroute.layouts.scenarios import read_scenario
    from qroute.output import formats, reports
    from qroute.output.text import escape_text

    if worst < 0:
        raise OptionError(f"--worst must be 0 or more, got {worst}")
    scenario = read_scenario(path, trained.layout, buckets or None)
    if not scenario.problems:  # "matched 0 of 0" would pass any model
        raise InputError(f"{path}: the scenario file has no line: nothing to check")
    for warning in scenario.warnings:
        out.warn(warning)
    report = scenario_report(trained.layout, check_scenario(trained, scenario), worst)
    if fmt is ReportFormat.json:
        formats.write_json(out.out, report)
    else:
        out.out.writelines(escape_text(line) + "\n" for line in reports.scenario_lines(report, out.arrow()))
    if report["matched"] < report["lines"]:
        missed = report["lines"] - report["matched"]
        message = f"error: {missed:,} of {report['lines']:,} scenario lines were not routed at their optimal length"
        trained_goals = set(trained.goals.tolist())
        untrained = sum(problem.goal not in trained_goals for problem in scenario.problems)
        if untrained:
            from qroute.model.advice import retrain_command

            command = retrain_command(trained, scenarios=(str(path), buckets or ()))
            message += f"; {untrained:,} of them go to goals the model was not trained for; to train the goals of these lines: {command}"
        out.note(message)
        raise typer.Exit(ExitCode.FAILED)
