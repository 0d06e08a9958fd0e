"""``qroute fleet`` (collision-free routes for many robots at once, LaCAM* with PIBT guided by the
model) and ``qroute check-fleet`` (any plan, from qroute or another solver, checked against the rules)."""

from __future__ import annotations

import math
import sys
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from qroute.cli.app import app, examples, streams
from qroute.cli.options import ModelOption, model_path
from qroute.errors import ExitCode, InputError, Interrupted, OptionError, RouteError, UntrainedGoalError, shown

if TYPE_CHECKING:
    from qroute.fleet.instance import Instance
    from qroute.layouts.layout import Layout
    from qroute.model.trained import Model
    from qroute.output.terminal import Streams

MAX_TIME_LIMIT = 3600.0
MAX_PLAN_BYTES = 512 << 20  # a plan file: 1,000 robots over 10,000 steps as csv is about 200 MB


class FleetFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"
    result = "result"
    positions = "positions"  # --lifelong only


class CheckFormat(str, Enum):
    text = "text"
    json = "json"


@app.command(
    "fleet",
    epilog=examples(
        "qroute fleet robots.txt",
        "printf 'L9 L1\\nL1 L9\\nL3 L7\\n' | qroute fleet -",
        "qroute fleet --scenario random-32-32-10.scen --agents 100 --format result",
        "qroute fleet robots.csv --time-limit 30 --seed 7 --format json --output plan.json",
        "qroute fleet --lifelong random-32-32-20.json --steps 500 --output result.json",
        "qroute fleet --lifelong --robots starts.txt --tasks tasks.txt --assign greedy --format positions",
    ),
)
def fleet_command(
    robots: Optional[str] = typer.Argument(
        None,
        metavar="[ROBOTS]",
        help="START GOAL lines (csv/tsv with start, goal and an optional robot column; JSON lines); '-' for stdin.",
        show_default=False,
    ),
    scenario: Optional[Path] = typer.Option(
        None, "--scenario", help="Instead: the robots of this MovingAI .scen file (its first --agents lines).", show_default=False
    ),
    agents: Optional[int] = typer.Option(
        None, "--agents", help="With --scenario: the first N lines are the robots. [default: every line]", show_default=False
    ),
    model: Optional[Path] = ModelOption,
    fmt: FleetFormat = typer.Option(
        FleetFormat.text,
        "--format",
        help="Output: text, json, csv (robot,t,location) or result (the LaCAM/PIBT result file, grids); --lifelong: json or positions.",
    ),
    time_limit: float = typer.Option(10.0, "--time-limit", help="Seconds to plan and improve, in (0, 3600]."),
    seed: int = typer.Option(0, help="Seed of the planner's random generator; the same input and seed give the same plan."),
    output: Optional[Path] = typer.Option(
        None, "--output", "-o", help="Write the plan to this file (atomically) instead of stdout.", show_default=False
    ),
    image: Optional[Path] = typer.Option(
        None,
        "--image",
        help="Draw the plan: .gif animates it (one frame per step), .png/.svg draws every path (needs the plot extra).",
        show_default=False,
    ),
    lifelong: bool = typer.Option(
        False, "--lifelong", help="Lifelong: ROBOTS is a League of Robot Runners problem JSON (or give --robots and --tasks)."
    ),
    lifelong_robots: Optional[str] = typer.Option(
        None, "--robots", help="With --lifelong: the robots' start locations, one per line.", show_default=False
    ),
    tasks: Optional[str] = typer.Option(
        None, "--tasks", help="With --lifelong: the tasks, one per line (errands separated by commas).", show_default=False
    ),
    steps: int = typer.Option(500, "--steps", help="With --lifelong: time steps to run."),
    step_time: float = typer.Option(
        1.0, "--step-time", help="With --lifelong: seconds to plan a step; a late step makes every robot wait."
    ),
    assign: Optional[str] = typer.Option(
        None, "--assign", help="With --lifelong: greedy or roundrobin. [default: the problem's, else roundrobin]", show_default=False
    ),
    rotation: bool = typer.Option(
        False, "--rotation", help="With --lifelong: robots have headings; per step forward, turn 90 degrees, or wait."
    ),
    per_robot: bool = typer.Option(False, "--per-robot", help="With --lifelong: the summary's figures for every robot too (stderr)."),
) -> None:
    """Plan collision-free routes for a fleet of robots at once (LaCAM* with PIBT, guided by the model)."""
    if lifelong:
        from qroute.cli.lifelong import lifelong_fleet

        if scenario is not None or agents is not None:
            raise OptionError("--lifelong does not take --scenario or --agents")
        lifelong_fleet(
            streams(),
            robots,
            lifelong_robots,
            tasks,
            model_path(model),
            fmt.value,
            steps,
            step_time,
            assign,
            seed,
            output,
            rotation,
            image,
            per_robot,
        )
        return
    if lifelong_robots is not None or tasks is not None or assign is not None or rotation or per_robot:
        raise OptionError("--robots, --tasks, --assign, --rotation and --per-robot go with --lifelong")
    fleet(streams(), robots, scenario, agents, model_path(model), fmt.value, time_limit, seed, output, image)


@app.command(
    "check-fleet",
    epilog=examples(
        "qroute check-fleet plan.json",
        "qroute fleet robots.txt --format csv | qroute check-fleet - --robots robots.txt",
        "qroute check-fleet other-solver.txt --scenario random-32-32-10.scen --agents 100",
    ),
)
def check_fleet_command(
    plan: str = typer.Argument(..., metavar="PLAN", help="A plan: qroute's json or csv, or a LaCAM/PIBT result file; '-' for stdin."),
    model: Optional[Path] = ModelOption,
    scenario: Optional[Path] = typer.Option(
        None, "--scenario", help="The robots' starts and goals from this MovingAI .scen file.", show_default=False
    ),
    agents: Optional[int] = typer.Option(
        None, "--agents", help="With --scenario: its first N lines. [default: as many as the plan has robots]", show_default=False
    ),
    robots: Optional[str] = typer.Option(
        None, "--robots", help="The robots' starts and goals from this START GOAL file.", show_default=False
    ),
    fmt: CheckFormat = typer.Option(CheckFormat.text, "--format", help="Report: text or json."),
    lifelong: bool = typer.Option(
        False, "--lifelong", help="PLAN is a lifelong positions plan; give --problem JSON, or --robots (starts) and --tasks."
    ),
    problem: Optional[str] = typer.Option(None, "--problem", help="With --lifelong: the problem JSON.", show_default=False),
    tasks: Optional[str] = typer.Option(None, "--tasks", help="With --lifelong: the tasks file.", show_default=False),
    assign: Optional[str] = typer.Option(
        None, "--assign", help="With --lifelong: greedy or roundrobin. [default: the problem's, else roundrobin]", show_default=False
    ),
) -> None:
    """Check a fleet plan against the rules; name every violation; exit 1 if there is one."""
    if lifelong:
        from qroute.cli.lifelong import check_lifelong

        if scenario is not None or agents is not None:
            raise OptionError("--lifelong does not take --scenario or --agents")
        check_lifelong(streams(), plan, model_path(model), problem, robots, tasks, assign, fmt.value)
        return
    if problem is not None or tasks is not None or assign is not None:
        raise OptionError("--problem, --tasks and --assign go with --lifelong")
    check_fleet(streams(), plan, model_path(model), scenario, agents, robots, fmt.value)


def read_input(source: str, what: str) -> str:
    """The text of a file, or of stdin for ``-`` (one-line errors), capped at ``MAX_PLAN_BYTES``."""
    from qroute.files.reading import read_input as read

    return read(source, sys.stdin, limit=MAX_PLAN_BYTES, what=what)


def check_time_limit(seconds: float) -> float:
    if not (math.isfinite(seconds) and 0 < seconds <= MAX_TIME_LIMIT):
        raise OptionError(f"--time-limit must be in (0, {MAX_TIME_LIMIT:g}] seconds, got {seconds:g}")
    return float(seconds)


def load_instance(layout: Layout, robots: str | None, scenario: Path | None, agents: int | None) -> Instance:
    """The validated instance of ROBOTS or ``--scenario [--agents N]``."""
    from qroute.fleet.instance import robots_from_pairs, robots_from_scenario, validate

    if scenario is not None:
        instance = robots_from_scenario(scenario, layout, agents)
    else:
        assert robots is not None  # check_robot_options refused neither
        label = "stdin" if robots == "-" else robots
        instance = robots_from_pairs(read_input(robots, "robots file"), label, layout)
    return validate(instance)


def check_robot_options(robots: str | None, scenario: Path | None, agents: int | None) -> None:
    if robots is not None and scenario is not None:
        raise OptionError("give the robots as a file (ROBOTS) or with --scenario, not both")
    if robots is None and scenario is None:
        raise OptionError("give the robots: a file of START GOAL lines (ROBOTS, '-' for stdin), or --scenario FILE.scen --agents N")
    if agents is not None and scenario is None:
        raise OptionError("--agents N takes the first N lines of a --scenario file: give it with --scenario")
    if agents is not None and agents < 1:
        raise OptionError(f"--agents must be 1 or more, got {agents}")


def _untrained(exc: RouteError, scenario: Path | None, model: Model) -> RouteError:
    """With --scenario, the advice trains the scenario's goals, with the model's other options."""
    if scenario is None or not isinstance(exc, UntrainedGoalError):
        return exc
    from qroute.model.advice import retrain_command

    return RouteError(f"{exc.what}; train the scenario's goals: {retrain_command(model, scenarios=(str(scenario), ()))}")


# ----------------------------------------------------------------------------------------------
# qroute fleet


def fleet(
    out: Streams,
    robots: str | None,
    scenario: Path | None,
    agents: int | None,
    model_path: Path,
    fmt: str,
    time_limit: float,
    seed: int,
    output: Path | None = None,
    image: Path | None = None,
) -> None:
    from qroute.fleet.planio import FORMATS, check_result_layout, write_plan
    from qroute.fleet.planner import guidance_for, plan_fleet
    from qroute.model.trained import open_model

    if fmt not in FORMATS:
        raise OptionError(f"--format must be one of {', '.join(FORMATS)}, got {shown(fmt)}")
    check_robot_options(robots, scenario, agents)
    time_limit = check_time_limit(time_limit)
    inputs: list[tuple[str, Any]] = [("the model", model_path), ("the scenario file", scenario), ("the robots file", robots)]
    target = None
    if output is not None:
        from qroute.output.writing import check_output

        target = check_output(output, "--output", [*inputs, ("the --image file", image)])
    if image is not None:
        from qroute.fleet.picture import check_fleet_image

        check_fleet_image(image, [*inputs, ("the --output file", output)])
    with open_model(model_path) as model:
        layout = model.layout
        if fmt == "result":
            check_result_layout(layout)
        instance = load_instance(layout, robots, scenario, agents)
        for warning in instance.warnings:
            out.warn(warning)
        try:
            guidance = guidance_for(model, instance)
        except RouteError as exc:
            raise _untrained(exc, scenario, model) from None
        planned = plan_fleet(model, instance, time_limit, seed, guidance=guidance)
    search = planned.search
    if planned.plan is None:
        best = f"in the best attempt {search.best_attempt:,} of {len(instance.robots):,} robots reached their goals"
        if search.interrupted:
            raise Interrupted(f"interrupted before a plan was found: {best}")
        if search.unsolvable:
            raise RouteError(f"no plan exists: the search tried every configuration it could reach ({search.nodes:,}); {best}")
        if search.out_of_memory:
            raise RouteError(f"no plan within the search's memory budget ({search.nodes:,} configurations): {best}")
        raise RouteError(f"no plan within the time limit of {time_limit:g} s: {best}")
    record = plan_record(planned)
    if target is not None:
        from qroute.output.writing import open_output

        with open_output(target, what="the plan") as f:
            write_plan(f, record, fmt, " → ")  # the file is UTF-8
    else:
        write_plan(out.out, record, fmt, out.arrow())
    out.note(summary(planned, record))
    if output is not None:
        out.note(f"plan written to {output}")
    if image is not None:
        from qroute.fleet.picture import draw_fleet

        path = draw_fleet(image, record)
        out.note(f"picture written to {path}")
    if search.interrupted:
        out.out.flush()
        raise Interrupted("interrupted: the plan above is the best found so far")


def plan_record(planned):
    from qroute.fleet.planio import PlanRecord

    instance, metrics, search = planned.instance, planned.metrics, planned.search
    first = None if search.first_seconds is None else planned.guidance_seconds + search.first_seconds
    return PlanRecord(
        layout=instance.layout,
        names=[r.name for r in instance.robots],
        starts=instance.starts,
        goals=instance.goals,
        plan=planned.plan,
        arrivals=metrics.arrivals,
        soc=metrics.soc,
        makespan=metrics.makespan,
        sum_of_loss=metrics.sum_of_loss,
        soc_lb=instance.soc_lb,
        makespan_lb=instance.makespan_lb,
        solved=True,
        optimal=search.optimal,
        seconds=planned.total_seconds,
        first_seconds=first,
        nodes=search.nodes,
        seed=planned.seed,
        interrupted=search.interrupted,
    )


def _ratio(value: int, bound: int) -> str:
    return f"x{value / bound:.3f}" if bound else "x1" if value == 0 else "-"


def summary(planned, record) -> str:
    search = planned.search
    state = (
        "proven optimal (sum of loss)"
        if search.optimal
        else "interrupted"
        if search.interrupted
        else "improvement budget spent, not proven optimal"
        if search.finished
        else "time limit reached, not proven optimal"
    )
    return (
        f"fleet: {len(record.names):,} robots, solved ({state}); soc {record.soc:,} (lower bound {record.soc_lb:,}, "
        f"{_ratio(record.soc, record.soc_lb)}), makespan {record.makespan:,} (lower bound {record.makespan_lb:,}, "
        f"{_ratio(record.makespan, record.makespan_lb)}), sum of loss {record.sum_of_loss:,}; first solution in "
        f"{record.first_seconds:.3f} s, total {record.seconds:.3f} s, {search.nodes:,} configurations searched, "
        f"{len(search.improvements):,} plan{'s' if len(search.improvements) != 1 else ''} found"
    )


# ----------------------------------------------------------------------------------------------
# qroute check-fleet


def check_fleet(
    out: Streams, plan_file: str, model_path: Path, scenario: Path | None, agents: int | None, robots: str | None, fmt: str
) -> None:
    from collections import Counter

    from qroute.fleet.planio import read_plan
    from qroute.fleet.rules import Rules, metrics, padded
    from qroute.model.trained import open_model
    from qroute.output import formats

    if fmt not in ("text", "json"):
        raise OptionError(f"--format must be text or json, got {shown(fmt)}")
    if robots is not None and scenario is not None:
        raise OptionError("give the robots with --robots or with --scenario, not both")
    if agents is not None and scenario is None:
        raise OptionError("--agents N takes the first N lines of a --scenario file: give it with --scenario")
    if agents is not None and agents < 1:
        raise OptionError(f"--agents must be 1 or more, got {agents}")
    with open_model(model_path) as model:
        layout = model.layout
    label = "stdin" if plan_file == "-" else plan_file
    read = read_plan(read_input(plan_file, "plan file"), label, layout)
    starts, goals, notes = read.starts, read.goals, []
    if scenario is not None or robots is not None:
        instance = load_instance(layout, robots, scenario, agents if agents is not None else (len(read.names) if scenario else None))
        if len(instance.robots) != len(read.names):
            raise InputError(f"{label}: the plan has {len(read.names):,} robots, the robots given {len(instance.robots):,}")
        starts, goals = instance.starts, instance.goals
    if starts is None:
        notes.append("the plan names no starts: where robots start is not checked")
    if goals is None:
        notes.append("the plan names no goals: each robot's last location is taken as its goal")
    plan = padded(read.paths)
    violations = Rules(layout).check(plan, starts, goals)
    found = metrics(plan, goals)
    names = read.names
    counts = Counter(v.kind for v in violations)
    rows = []
    for v in violations:
        detail = v.detail
        if v.kind == "blocked" and (v.t, v.robot) in read.unknown:
            detail = f"names {shown(read.unknown[(v.t, v.robot)])}, which is no floor location (blocked, outside the map or unknown)"
        if v.other is not None:
            detail = detail.replace("another robot", f"robot {names[v.other]}")
        rows.append({"robot": names[v.robot], "t": v.t, "kind": v.kind, "detail": detail})
    report = {
        "valid": not violations,
        "robots": found.robots,
        "steps": len(plan) - 1,
        "arrived": found.arrived,
        "soc": found.soc,
        "makespan": found.makespan,
        "sum_of_loss": found.sum_of_loss,
        "violations": dict(counts),
        "problems": rows,
    }
    for note in notes:
        out.warn(note)
    if fmt == "json":
        formats.write_json(out.out, report)
    else:
        stream = out.out
        for row in rows:
            stream.write(f"{row['robot']} t={row['t']}: {row['kind']}: {row['detail']}\n")
        stream.write(
            f"{'valid' if not violations else 'invalid'} plan: {found.robots:,} robots, {len(plan) - 1:,} steps, "
            f"{found.arrived:,} at their goals; soc {found.soc:,}, makespan {found.makespan:,}, sum of loss {found.sum_of_loss:,}\n"
        )
    if violations:
        listed = ", ".join(f"{kind} {counts[kind]:,}" for kind in sorted(counts))
        out.note(f"error: the plan breaks the rules: {len(violations):,} violation{'s' if len(violations) != 1 else ''} ({listed})")
        raise typer.Exit(ExitCode.FAILED)
