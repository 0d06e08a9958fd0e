"""``qroute fleet --lifelong`` (robots that keep receiving tasks, planned step by step) and
``qroute check-fleet --lifelong`` (a positions plan re-scored under the stated assignment rule).
The typer options live in qroute.cli.fleet; the work in qroute.fleet.lifelong."""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from qroute.errors import ExitCode, Interrupted, OptionError, RouteError, UntrainedGoalError, shown

if TYPE_CHECKING:
    from qroute.fleet.lifelong.files import Problem
    from qroute.layouts.layout import Layout
    from qroute.output.terminal import Streams

MAX_STEPS = 1_000_000
MAX_STEP_TIME = 60.0
MAX_FILE_BYTES = 256 << 20
IMAGE_STEPS = 100  # --image animates this many first steps


def _read(source: str, what: str) -> str:
    from qroute.files.reading import read_input

    return read_input(source, sys.stdin, limit=MAX_FILE_BYTES, what=what)


def check_options(problem: str | None, robots: str | None, tasks: str | None, steps: int, step_time: float, assign: str | None) -> None:
    from qroute.fleet.lifelong.assign import RULES

    if problem is not None and (robots is not None or tasks is not None):
        raise OptionError("give a problem JSON, or --robots FILE --tasks FILE on the model's layout, not both")
    if problem is None and (robots is None or tasks is None):
        raise OptionError("--lifelong needs a problem JSON (PROBLEM), or --robots FILE (start locations) and --tasks FILE")
    if not 1 <= steps <= MAX_STEPS:
        raise OptionError(f"--steps must be in 1..{MAX_STEPS:,}, got {steps}")
    if not (math.isfinite(step_time) and 0 < step_time <= MAX_STEP_TIME):
        raise OptionError(f"--step-time must be in (0, {MAX_STEP_TIME:g}] seconds, got {step_time:g}")
    if assign is not None and assign not in RULES:
        raise OptionError(f"--assign must be {' or '.join(RULES)}, got {shown(assign)}")


def load_problem(layout: Layout, problem: str | None, robots: str | None, tasks: str | None) -> Problem:
    from qroute.fleet.lifelong.files import named_problem, read_problem

    if problem is not None:
        return read_problem(Path(problem), layout)
    assert robots is not None and tasks is not None  # check_options
    if robots == "-" and tasks == "-":
        raise OptionError("--robots and --tasks cannot both be stdin")
    return named_problem(
        _read(robots, "robots file"),
        "stdin" if robots == "-" else robots,
        _read(tasks, "tasks file"),
        "stdin" if tasks == "-" else tasks,
        layout,
    )


def rule_of(problem: Problem, assign: str | None) -> str:
    if assign is not None:
        return assign
    stated = (problem.strategy or "").lower().replace("-", "").replace("_", "")
    return stated if stated in ("greedy", "roundrobin") else "roundrobin"


def lifelong_fleet(
    out: Streams,
    problem_file: str | None,
    robots: str | None,
    tasks: str | None,
    model_path: Path,
    fmt: str,
    steps: int,
    step_time: float,
    assign: str | None,
    seed: int,
    output: Path | None,
    rotation: bool = False,
    image: Path | None = None,
    per_robot: bool = False,
) -> None:
    from qroute.fleet.lifelong.record import competition_output, positions_output
    from qroute.fleet.lifelong.simulate import simulate
    from qroute.model.trained import open_model
    from qroute.output import formats
    from qroute.output.terminal import ProgressBar

    check_options(problem_file, robots, tasks, steps, step_time, assign)
    if fmt not in ("text", "json", "positions"):
        raise OptionError(
            f"with --lifelong, --format is json (the competition's output file, also for text) or positions, got {shown(fmt)}"
        )
    target = None
    inputs: list[tuple[str, Any]] = [("the model", model_path), ("the problem file", problem_file)]
    inputs += [("the robots file", robots), ("the tasks file", tasks)]
    if output is not None:
        from qroute.output.writing import check_output

        target = check_output(output, "--output", [*inputs, ("the --image file", image)])
    if image is not None:
        from qroute.fleet.picture import check_fleet_image

        if image.suffix.lower() != ".gif":
            raise OptionError(f"with --lifelong, --image animates the first {IMAGE_STEPS} steps: give a file name ending in .gif")
        check_fleet_image(image, [*inputs, ("the --output file", output)])
    with open_model(model_path) as model:
        problem = load_problem(model.layout, problem_file, robots, tasks)
        rule = rule_of(problem, assign)
        try:
            with ProgressBar(out) as bar:
                shown_at = [0.0]

                def on_step(run) -> None:  # the bar, at most ten times a second: steps and the running throughput
                    now = time.monotonic()
                    if now - shown_at[0] >= 0.1 or run.done == steps:
                        shown_at[0] = now
                        bar.update("lifelong", run.done, steps, f"steps, {len(run.finished) / max(1, run.done):.2f} tasks/step")

                run = simulate(model, problem, rule, steps, step_time, seed, on_step=on_step if bar.enabled else None, rotation=rotation)
        except RouteError as exc:
            from qroute.model.advice import retrain_command

            what = exc.what if isinstance(exc, UntrainedGoalError) else str(exc)
            raise RouteError(
                f"a task cell is not a trained goal: {what}; train every goal: {retrain_command(model, every_goal=True)} "
                "(or just the task cells, each with --goal)"
            ) from None
    record = positions_output(run) if fmt == "positions" else competition_output(run)
    if target is not None:
        from qroute.output.writing import open_output

        with open_output(target, what="the plan") as f:
            formats.write_json(f, record)
    else:
        formats.write_json(out.out, record)
    out.note(summary(run))
    if per_robot:
        for line in robot_lines(run):
            out.note(line)
    if output is not None:
        out.note(f"plan written to {output}")
    if image is not None:
        from qroute.fleet.lifelong.record import picture_record
        from qroute.fleet.picture import draw_fleet

        path = draw_fleet(image, picture_record(run, IMAGE_STEPS))
        out.note(f"picture written to {path} (the first {min(run.done, IMAGE_STEPS):,} steps; squares: each robot's first errand)")
    if run.interrupted:
        out.out.flush()
        raise Interrupted(f"interrupted at step {run.done:,} of {steps:,}: the plan so far is written")


def robot_lines(run) -> list[str]:
    """Per robot: tasks finished, tasks per step, moves, waits (planning time is the fleet's, not a robot's)."""
    plan = run.plan_array()
    moved = (plan[1:] != plan[:-1]).sum(axis=0) if len(plan) > 1 else plan[0] * 0
    counts = [0] * plan.shape[1]
    for k, _, _ in run.finished:
        counts[k] += 1
    done = max(1, run.done)
    return [
        f"robot {k}: {counts[k]:,} tasks finished, {counts[k] / done:.3f} per step, {int(moved[k]):,} moves, "
        f"{run.done - int(moved[k]):,} waits"
        for k in range(plan.shape[1])
    ]


def summary(run) -> str:
    times = run.times or [0.0]
    model = ", rotation" if run.headings is not None else ""
    done = max(1, run.done)
    return (
        f"lifelong: {len(run.problem.starts):,} robots, {run.done:,} steps ({run.rule}{model}), {len(run.finished):,} tasks finished, "
        f"{len(run.finished) / done:.3f} per step; planning per step median {statistics.median(times) * 1000:.2f} ms, "
        f"max {max(times) * 1000:.2f} ms; {run.late:,} late step{'s' if run.late != 1 else ''} (over {run.step_time:g} s); "
        f"setup {run.setup_seconds:.2f} s"
    )


def check_lifelong(
    out: Streams,
    plan_file: str,
    model_path: Path,
    problem_file: str | None,
    robots: str | None,
    tasks: str | None,
    assign: str | None,
    fmt: str,
) -> None:
    from collections import Counter

    from qroute.fleet.lifelong.check import check_positions
    from qroute.model.trained import open_model
    from qroute.output import formats

    check_options(problem_file, robots, tasks, 1, 1.0, assign)
    if fmt not in ("text", "json"):
        raise OptionError(f"--format must be text or json, got {shown(fmt)}")
    with open_model(model_path) as model:
        layout = model.layout
    problem = load_problem(layout, problem_file, robots, tasks)
    rule = rule_of(problem, assign)
    label = "stdin" if plan_file == "-" else plan_file
    checked, unknown = check_positions(_read(plan_file, "plan file"), label, problem, rule)
    counts = Counter(v.kind for v in checked.violations)
    rows = []
    for v in checked.violations:
        detail = v.detail
        if v.kind == "blocked" and (v.t, v.robot) in unknown:
            detail = f"names {shown(unknown[(v.t, v.robot)])}, which is no floor location (blocked, outside the map or unknown)"
        if v.other is not None:
            detail = detail.replace("another robot", f"robot {v.other}")
        rows.append({"robot": v.robot, "t": v.t, "kind": v.kind, "detail": detail})
    report = {
        "valid": not checked.violations,
        "robots": len(problem.starts),
        "steps": checked.steps,
        "assignment": rule,
        "finished": len(checked.finished),
        "claimed": checked.claimed,
        "violations": dict(counts),
        "problems": rows,
    }
    if checked.claimed is not None and checked.claimed != len(checked.finished):
        out.warn(f"the plan claims {checked.claimed:,} finished tasks; replayed under {rule}, it finishes {len(checked.finished):,}")
    if fmt == "json":
        formats.write_json(out.out, report)
    else:
        for row in rows:
            out.out.write(f"robot {row['robot']} t={row['t']}: {row['kind']}: {row['detail']}\n")
        out.out.write(
            f"{'valid' if not checked.violations else 'invalid'} lifelong plan: {len(problem.starts):,} robots, {checked.steps:,} steps, "
            f"{len(checked.finished):,} tasks finished ({rule})\n"
        )
    if checked.violations:
        listed = ", ".join(f"{kind} {counts[kind]:,}" for kind in sorted(counts))
        out.note(f"error: the plan breaks the rules: {len(checked.violations):,} violations ({listed})")
        raise typer.Exit(ExitCode.FAILED)
