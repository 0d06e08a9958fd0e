"""The bodies of ``qroute fleet`` and ``qroute check-fleet``: parsed option values in, a ``Streams``
for output. The CLI's wrappers only parse options and call these."""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

from qroute.errors import ExitCode, InputError, Interrupted, OptionError, QrouteError, RouteError, StorageError, shown
from qroute.terminal import Streams

MAX_TIME_LIMIT = 3600.0
MAX_PLAN_BYTES = 512 << 20


class PlanInvalid(QrouteError):
    """check-fleet found a plan that breaks the rules."""

    exit_code = ExitCode.FAILED


class NoPlan(QrouteError):
    """No plan within the time limit (or none exists)."""

    exit_code = ExitCode.FAILED


def read_input(source: str, what: str) -> str:
    """The text of a file, or of stdin for ``-`` (one-line errors)."""
    if source == "-":
        try:
            stdin = getattr(sys.stdin, "buffer", None)
            return stdin.read().decode("utf-8") if stdin is not None else sys.stdin.read()
        except UnicodeDecodeError:
            raise InputError("stdin: the input is not UTF-8 text") from None
    from qroute.inputfile import read_text_file

    return read_text_file(Path(source), MAX_PLAN_BYTES, InputError, what=what)


def check_time_limit(seconds: float) -> float:
    if not (math.isfinite(seconds) and 0 < seconds <= MAX_TIME_LIMIT):
        raise OptionError(f"--time-limit must be in (0, {MAX_TIME_LIMIT:g}] seconds, got {seconds:g}")
    return float(seconds)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_output(output: Path | None, inputs: list[Path]) -> None:
    if output is None:
        return
    for other in inputs:
        if _same_file(output, other):
            raise OptionError(f"--output {shown(str(output))} is an input of this run ({shown(str(other))}); write the plan elsewhere")
    if output.exists() and output.is_dir():
        raise OptionError(f"--output {shown(str(output))} is a folder")
    if not output.parent.exists() if str(output.parent) else False:
        raise OptionError(f"--output {shown(str(output))}: the folder {shown(str(output.parent))} does not exist")


def write_atomically(path: Path, text: str) -> None:
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
                f.write(text)
            os.replace(temp, path)
        except BaseException:
            try:
                os.unlink(temp)
            except OSError:
                pass
            raise
    except OSError as exc:
        raise StorageError(f"{path}: cannot write the plan: {exc.strerror}") from None


def load_instance(layout, robots: str | None, scenario: Path | None, agents: int | None):
    """The validated instance of ROBOTS or ``--scenario [--agents N]``."""
    from qroute.fleet.instance import robots_from_pairs, robots_from_scenario, validate

    if scenario is not None:
        instance = robots_from_scenario(scenario, layout, agents)
    else:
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


def _untrained(exc: RouteError, scenario: Path | None, layout) -> RouteError:
    if scenario is None:
        return exc
    import shlex

    source = shlex.quote(layout.source or "MAP")
    return RouteError(f"{str(exc).split('; to keep')[0]}; train the scenario's goals: qroute train {source} --scenarios {shlex.quote(str(scenario))}")


# ----------------------------------------------------------------------------------------------
# qroute fleet


def fleet(streams: Streams, robots: str | None, scenario: Path | None, agents: int | None, model_path: Path,
          fmt: str, time_limit: float, seed: int, output: Path | None = None, image: Path | None = None) -> None:
    from qroute.fleet.planio import FORMATS, check_result_layout, write_plan
    from qroute.fleet.planner import guidance_for, plan_fleet
    from qroute.model import open_model

    if fmt not in FORMATS:
        raise OptionError(f"--format must be one of {', '.join(FORMATS)}, got {shown(fmt)}")
    check_robot_options(robots, scenario, agents)
    time_limit = check_time_limit(time_limit)
    inputs = [model_path] + ([scenario] if scenario is not None else []) + ([Path(robots)] if robots not in (None, "-") else [])
    check_output(output, inputs)
    if image is not None:
        from qroute.fleet.picture import check_fleet_image

        check_fleet_image(image)
    with open_model(model_path) as model:
        layout = model.layout
        if fmt == "result":
            check_result_layout(layout)
        instance = load_instance(layout, robots, scenario, agents)
        for warning in instance.warnings:
            streams.warn(warning)
        try:
            guidance = guidance_for(model, instance)
        except RouteError as exc:
            raise _untrained(exc, scenario, layout) from None
        planned = plan_fleet(model, instance, time_limit, seed, guidance=guidance)
    search = planned.search
    if planned.plan is None:
        best = f"in the best attempt {search.best_attempt:,} of {len(instance.robots):,} robots reached their goals"
        if search.interrupted:
            raise Interrupted(f"interrupted before a plan was found: {best}")
        if search.unsolvable:
            raise NoPlan(f"no plan exists: the search tried every configuration it could reach ({search.nodes:,}); {best}")
        if search.out_of_memory:
            raise NoPlan(f"no plan within the search's memory budget ({search.nodes:,} configurations): {best}")
        raise NoPlan(f"no plan within the time limit of {time_limit:g} s: {best}")
    record = plan_record(planned)
    if output is not None:
        import io

        buffer = io.StringIO()
        write_plan(buffer, record, fmt, " → ")  # the file is UTF-8
        write_atomically(output, buffer.getvalue())
    else:
        write_plan(streams.out, record, fmt, streams.arrow())
    streams.note(summary(planned, record))
    if output is not None:
        streams.note(f"plan written to {output}")
    if image is not None:
        from qroute.fleet.picture import draw_fleet

        path = draw_fleet(image, record)
        streams.note(f"picture written to {path}")
    if search.interrupted:
        streams.out.flush()
        raise Interrupted("interrupted: the plan above is the best found so far")


def plan_record(planned):
    from qroute.fleet.planio import PlanRecord

    instance, metrics, search = planned.instance, planned.metrics, planned.search
    first = None if search.first_seconds is None else planned.guidance_seconds + search.first_seconds
    return PlanRecord(
        layout=instance.layout, names=[r.name for r in instance.robots], starts=instance.starts, goals=instance.goals,
        plan=planned.plan, arrivals=metrics.arrivals, soc=metrics.soc, makespan=metrics.makespan, sum_of_loss=metrics.sum_of_loss,
        soc_lb=instance.soc_lb, makespan_lb=instance.makespan_lb, solved=True, optimal=search.optimal,
        seconds=planned.total_seconds, first_seconds=first, nodes=search.nodes, seed=planned.seed, interrupted=search.interrupted)


def _ratio(value: int, bound: int) -> str:
    return f"x{value / bound:.3f}" if bound else "x1" if value == 0 else "-"


def summary(planned, record) -> str:
    search = planned.search
    state = ("proven optimal (sum of loss)" if search.optimal else "interrupted" if search.interrupted
             else "improvement budget spent, not proven optimal" if search.finished
             else "time limit reached, not proven optimal")
    return (f"fleet: {len(record.names):,} robots, solved ({state}); soc {record.soc:,} (lower bound {record.soc_lb:,}, "
            f"{_ratio(record.soc, record.soc_lb)}), makespan {record.makespan:,} (lower bound {record.makespan_lb:,}, "
            f"{_ratio(record.makespan, record.makespan_lb)}), sum of loss {record.sum_of_loss:,}; first solution in "
            f"{record.first_seconds:.3f} s, total {record.seconds:.3f} s, {search.nodes:,} configurations searched, "
            f"{len(search.improvements):,} plan{'s' if len(search.improvements) != 1 else ''} found")


# ----------------------------------------------------------------------------------------------
# qroute check-fleet


def check_fleet(streams: Streams, plan_file: str, model_path: Path, scenario: Path | None, agents: int | None,
                robots: str | None, fmt: str) -> None:
    from collections import Counter

    from qroute import formats
    from qroute.fleet.planio import read_plan
    from qroute.fleet.rules import Rules, metrics, padded
    from qroute.model import open_model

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
    report = {"valid": not violations, "robots": found.robots, "steps": len(plan) - 1, "arrived": found.arrived,
              "soc": found.soc, "makespan": found.makespan, "sum_of_loss": found.sum_of_loss,
              "violations": dict(counts), "problems": rows}
    for note in notes:
        streams.warn(note)
    if fmt == "json":
        formats.write_json(streams.out, report)
    else:
        out = streams.out
        for row in rows:
            out.write(f"{row['robot']} t={row['t']}: {row['kind']}: {row['detail']}\n")
        out.write(f"{'valid' if not violations else 'invalid'} plan: {found.robots:,} robots, {len(plan) - 1:,} steps, "
                  f"{found.arrived:,} at their goals; soc {found.soc:,}, makespan {found.makespan:,}, sum of loss {found.sum_of_loss:,}\n")
    if violations:
        listed = ", ".join(f"{kind} {counts[kind]:,}" for kind in sorted(counts))
        raise PlanInvalid(f"the plan breaks the rules: {len(violations):,} violation{'s' if len(violations) != 1 else ''} ({listed})")
