"""The ``qroute`` command line: a thin layer that reads options, calls the core, prints results.

Results go to stdout, everything else (progress, summaries, warnings, errors) to stderr. Errors are
one line, ``error: ...``, with exit code 2 for bad input or usage and 1 when the work itself fails.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import IO, Optional

import numpy as np
import typer
from rich.console import Console
from typer.core import TyperGroup

from qroute import __version__, formats, render
from qroute.errors import ExitCode, InputError, OptionError, QrouteError, RouteError
from qroute.layout import Layout, load_layout
from qroute.model import Model, default_model_path, load_model, open_model, save_model
from qroute.exact import shortest_distances
from qroute.routes import Route, plan_route, plan_routes
from qroute.store import interruption_error, interrupts_raised, model_target


class QrouteGroup(TyperGroup):
    """Turns every user mistake into one ``error:`` line and a documented exit code."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            code = super().main(args=args, prog_name=prog_name or "qroute", complete_var=complete_var, standalone_mode=False, **extra)
        except typer.TyperException as exc:  # typer's own usage errors: bad option, missing argument
            context = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError":
                print(exc.format_message(), file=sys.stderr)
            else:
                hint = f" (see '{context.command_path} --help')" if context is not None else ""
                _error(f"{exc.format_message()}{hint}")
            code = exc.exit_code
        except typer.Abort:
            _error("interrupted")
            code = ExitCode.INTERRUPTED
        except QrouteError as exc:
            _error(str(exc))
            code = exc.exit_code
        except KeyboardInterrupt:
            _error("interrupted")
            code = ExitCode.INTERRUPTED
        except BrokenPipeError:
            # The reader of our stdout went away (``qroute ... | head``): stop quietly.
            sys.stdout = None  # type: ignore[assignment]
            code = ExitCode.OK
        if code == ExitCode.INTERRUPTED and not isinstance(code, ExitCode):
            _error("interrupted")  # typer turned a Ctrl-C into a bare exit code
        if standalone_mode:
            sys.exit(int(code or 0))
        return code


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


app = typer.Typer(
    cls=QrouteGroup,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Route planner for warehouse robots that learns its routes with tabular Q-learning.",
)


@dataclass
class Streams:
    """The standard streams and what they are, looked up when a command runs."""

    out: IO[str]
    err: IO[str]
    out_is_terminal: bool
    err_is_terminal: bool
    no_color: bool

    @classmethod
    def current(cls) -> "Streams":
        def tty(stream) -> bool:
            try:
                return stream.isatty()
            except (AttributeError, ValueError):
                return False

        return cls(sys.stdout, sys.stderr, tty(sys.stdout), tty(sys.stderr), bool(os.environ.get("NO_COLOR")))

    def console(self, err: bool = False) -> Console:
        stream, terminal = (self.err, self.err_is_terminal) if err else (self.out, self.out_is_terminal)
        plain = self.no_color or not terminal  # no ANSI codes at all: no colour, no bold
        return Console(file=stream, force_terminal=terminal, no_color=plain, color_system=None if plain else "auto",
                       highlight=False, soft_wrap=not terminal, width=None if terminal else 10_000)

    def note(self, message: str) -> None:
        print(message, file=self.err)

    def _unicode(self) -> bool:
        encoding = getattr(self.out, "encoding", None) or "utf-8"
        try:
            "→↑↓←".encode(encoding)
            return True
        except (UnicodeEncodeError, LookupError):
            return False

    def arrow(self) -> str:
        """What joins the stops of a route: an arrow, or ``->`` where stdout cannot show one."""
        return " → " if self._unicode() else " -> "

    def arrows(self) -> dict:
        """The arrows for drawing moves on a map, in ASCII where stdout cannot show others."""
        return render.ARROWS if self._unicode() else render.ASCII_ARROWS


class RouteFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"
    tsv = "tsv"


class TableFormat(str, Enum):
    table = "table"
    csv = "csv"
    tsv = "tsv"
    json = "json"


class PolicyFormat(str, Enum):
    map = "map"
    csv = "csv"
    tsv = "tsv"
    json = "json"


ModelOption = typer.Option(None, "--model", help="Model file [default: $QROUTE_MODEL, else ~/.local/share/qroute/model.npz].", show_default=False)


def _model_path(model: Optional[Path]) -> Path:
    return model if model is not None else default_model_path()


def _version(value: bool) -> None:
    if value:
        print(f"qroute {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Show the version and exit.")) -> None:
    """Route planner for warehouse robots that learns its routes with tabular Q-learning."""


# ----------------------------------------------------------------------------------------------
# train


@app.command()
def train(
    layout_file: Path = typer.Argument(..., metavar="LAYOUT", help="A YAML layout or a MovingAI .map file."),
    alpha: Optional[float] = typer.Option(None, help="Learning rate, in (0, 1]. [default: 0.9; 0.1 under slip]", show_default=False),
    gamma: Optional[float] = typer.Option(None, help="Discount, in [0, 1]. [default: 0.75 for destination-bonus rewards, 1 for living-penalty]", show_default=False),
    episodes: Optional[int] = typer.Option(None, help="Training episodes. [default: sized from the layout, stopping once converged]", show_default=False),
    epsilon: Optional[float] = typer.Option(None, help="Exploration probability, in [0, 1]. [default: 1 for q-learning, 0.1 for sarsa]", show_default=False),
    seed: int = typer.Option(0, help="Seed of the random generator; the same seed gives the same model."),
    goal: Optional[list[str]] = typer.Option(None, "--goal", help="Train for this goal (repeatable). [default: every location]", show_default=False),
    model: Optional[str] = ModelOption,  # a str keeps a trailing '/', which is refused
    rewards: Optional[str] = typer.Option(None, help="Reward scheme: auto, destination-bonus or living-penalty. [default: the layout's, else auto]", show_default=False),
    method: str = typer.Option("q-learning", help="q-learning, sarsa or value-iteration."),
    explore: str = typer.Option("epsilon", help="Exploration rule: epsilon (epsilon-greedy) or softmax (Boltzmann)."),
    temperature: float = typer.Option(1.0, help="Softmax temperature."),
    decay: Optional[float] = typer.Option(None, help="Epsilon or temperature is multiplied by this after every episode, in (0, 1]. [default: 1 for q-learning; for sarsa, down to 1/10,000 of the start over the episodes]", show_default=False),
    slip: Optional[float] = typer.Option(None, help="Probability that the robot makes another move than the one chosen, in [0, 1). [default: the layout's, else 0]", show_default=False),
    passable: str = typer.Option("", help="MovingAI map characters to read as floor (for maps with non-standard characters)."),
    blocked: str = typer.Option("", help="MovingAI map characters to read as blocked."),
) -> None:
    """Learn every route of a layout with Q-learning and save the model."""
    from qroute.learning import TrainingOptions, plan_training, train as run_training
    from qroute.optimality import check_model

    streams = Streams.current()
    both = sorted(set(passable) & set(blocked))
    if both:
        raise OptionError(f"map character '{both[0]}' is given to both --passable and --blocked")
    legend = {c: "floor" for c in passable} | {c: "blocked" for c in blocked}
    layout = load_layout(layout_file, legend)
    options = TrainingOptions(
        method=method, alpha=alpha, gamma=gamma, episodes=episodes, epsilon=epsilon, explore=explore,
        temperature=temperature, decay=decay, seed=seed, rewards=rewards, slip=slip, goals=tuple(goal) if goal else None,
    )
    target = model_target(model)  # refuses devices, folders, non-models, read-only files, missing folders
    path = target.path
    plan = plan_training(layout, options, memory_limit=_available_memory())
    streams.note(
        f"training '{layout.name}': {layout.size:,} locations, {len(plan.goals):,} goals, {plan.options.method}, "
        f"{plan.rewards.scheme} rewards, alpha {plan.alpha:g}, gamma {plan.rewards.gamma:g}"
        + (f", slip {plan.slip:g}" if plan.slip else "")
        + (f", up to {plan.budget:,} episodes" if plan.auto_stop else f", {plan.budget:,} episodes")
    )
    started = time.perf_counter()
    try:
        with interrupts_raised():  # SIGTERM cleans up like Ctrl-C
            with _progress_bar(streams, plan.budget if plan.options.method != "value-iteration" else None) as update:
                trained = run_training(plan, progress=update)
            quality = check_model(trained, hops=plan.hops)
            save_model(trained, target)
    except KeyboardInterrupt as stop:
        raise interruption_error(stop, target) from None  # says whether the model was replaced
    elapsed = time.perf_counter() - started
    _training_summary(streams, trained, quality, elapsed, path)


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


class _progress_bar:
    """A rich progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, streams: Streams, total: int | None):
        self.enabled = streams.err_is_terminal and total is not None
        self.streams, self.total = streams, total

    def __enter__(self):
        if not self.enabled:
            return None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(), TextColumn("episodes"),
                                 TimeElapsedColumn(), console=self.streams.console(err=True), transient=True)
        self.progress.start()
        self.task = self.progress.add_task("train", total=self.total)
        return self.update

    def update(self, step) -> None:
        self.progress.update(self.task, completed=step.episode)

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.progress.stop()


def _training_summary(streams: Streams, model: Model, quality, elapsed: float, path: Path) -> None:
    t = model.training
    if model.options.get("method") == "value-iteration":
        ran = f"value iteration converged in {t['episodes']:,} sweeps"
    else:
        stop = "converged" if t["converged"] else "budget used"
        ran = f"{t['episodes']:,} episodes ({stop})"
    streams.note(f"trained {ran} in {elapsed:.2f} s: {model.layout.size:,} locations, {len(model.goals):,} goals")
    history = t.get("history") or []
    if history:
        shown = history if len(history) <= 6 else history[:3] + history[-3:]
        streams.note("convergence (per chunk of episodes: largest TD error, share of greedy moves that changed):")
        for i, chunk in enumerate(shown):
            if len(history) > 6 and i == 3:
                streams.note("  ...")
            streams.note(f"  episodes {chunk['first']:>6,}-{chunk['last']:<6,} TD error {chunk['td_error']:<12.4g} changed {100 * chunk['policy_changed']:.1f}%")
    what = "an optimal policy (exact Bellman values under slip)" if quality.measure == "value" else f"a shortest route ({quality.measure})"
    share = math.floor(1000 * quality.optimal_fraction) / 10  # 2255 of 2256 is 99.9%, not 100.0%
    streams.note(
        f"{'optimal' if quality.measure == 'value' else 'shortest'} routes: {quality.optimal:,} of {quality.pairs:,} "
        f"trained pairs ({share:.1f}%) follow {what}"
        + (f"; {quality.unreachable:,} pairs have no route at all" if quality.unreachable else "")
    )
    streams.note(f"model saved to {path}")


# ----------------------------------------------------------------------------------------------
# route


@app.command()
def route(
    start: Optional[str] = typer.Argument(None, help="Where the robot starts."),
    goal: Optional[str] = typer.Argument(None, help="Where it goes. [default: the layout's top-priority location]", show_default=False),
    via: Optional[list[str]] = typer.Option(None, "--via", help="A stop on the way (repeatable, in order).", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: RouteFormat = typer.Option(RouteFormat.text, "--format", help="text, json, csv or tsv."),
    pairs: Optional[str] = typer.Option(None, "--pairs", help="Route every 'START<TAB>GOAL' line of this file ('-' for stdin).", show_default=False),
    draw_map: bool = typer.Option(False, "--map", help="Draw the route over the grid (grid layouts)."),
) -> None:
    """Print the learned route from START to GOAL."""
    streams = Streams.current()
    if draw_map and (pairs is not None or fmt is not RouteFormat.text):
        raise OptionError("--map draws one route for people; use it without --pairs and with --format text")
    if pairs is not None:
        if start is not None or goal is not None:
            raise OptionError("give either START [GOAL] or --pairs FILE, not both")
        _route_batch(streams, open_model(_model_path(model)), pairs, fmt, tuple(via or ()))
        return
    if start is None:
        raise OptionError("missing START: say where the robot starts (or give --pairs FILE)")
    trained = open_model(_model_path(model))  # reads only the goals the route goes to
    layout = trained.layout
    origin = layout.index(start)
    target = _goal_or_default(layout, goal)
    stops = tuple(layout.index(v) for v in via or ())
    found = plan_route(trained, origin, target, stops)
    if draw_map:
        if layout.grid is None:
            raise OptionError("--map draws grid layouts only; this layout is a list of locations")
        marks = render.route_marks(layout, found.stops, streams.arrows())
        streams.console().print(render.grid_picture(layout, marks, set(found.stops)), end="")
    _print_routes(streams, layout, [formats.route_record(layout, found)], fmt, single=True)


def _goal_or_default(layout: Layout, goal: Optional[str]) -> int:
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is None:
        raise OptionError(f"missing GOAL: layout '{layout.name}' sets no priorities, so there is no default destination")
    return top


def _print_routes(streams: Streams, layout: Layout, records: list[dict], fmt: RouteFormat, single: bool = False) -> None:
    out = streams.out
    if fmt is RouteFormat.text:
        arrow = streams.arrow()
        for record in records:
            out.write((render.route_line(record["route"], arrow) if record.get("route") else "") + "\n")
        return
    if fmt is RouteFormat.json:
        if single:
            formats.write_json(out, records[0])
        else:
            out.writelines(formats.json_line(record) for record in records)
        return
    formats.TableWriter(out, fmt.value, formats.ROUTE_COLUMNS).rows(formats.route_row(record) for record in records)


def _route_batch(streams: Streams, trained: Model, source: str, fmt: RouteFormat, via: tuple[str, ...]) -> None:
    layout = trained.layout
    label = "stdin" if source == "-" else source
    lines = _read_lines(source)
    pairs: list[tuple[int, int]] = []
    names: list[tuple[str, str]] = []
    for number, line in enumerate(lines, start=1):
        text = line.rstrip("\r\n")
        if not text.strip() or text.lstrip().startswith("#"):
            continue
        fields = text.split("\t") if "\t" in text else text.split()
        fields = [f.strip() for f in fields]
        if len(fields) != 2 or not all(fields):
            raise InputError(f"{label}:{number}: expected 'START<TAB>GOAL', got '{text}'")
        try:
            pairs.append((layout.index(fields[0]), layout.index(fields[1])))
        except QrouteError as exc:
            raise InputError(f"{label}:{number}: {exc}") from None
        names.append((fields[0], fields[1]))
    stops = tuple(layout.index(v) for v in via)
    if stops:
        results = []
        for a, b in pairs:
            try:
                results.append(plan_route(trained, a, b, stops))
            except RouteError as exc:
                results.append(exc)
    else:
        results = plan_routes(trained, pairs)
    records, failures = [], 0
    for (start, goal), result in zip(names, results):
        if isinstance(result, Route):
            records.append(formats.route_record(layout, result))
        else:
            failures += 1
            streams.note(f"error: {result}")
            records.append(formats.failed_route_record(start, goal, via, str(result)))
    _print_routes(streams, layout, records, fmt)
    if failures:
        raise typer.Exit(ExitCode.FAILED)


def _read_lines(source: str) -> list[str]:
    if source == "-":
        try:
            return sys.stdin.read().splitlines()
        except UnicodeDecodeError:
            raise InputError("stdin: the pairs are not UTF-8 text") from None
    try:
        return Path(source).read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError(f"{source}: no such file") from None
    except UnicodeDecodeError:
        raise InputError(f"{source}: not UTF-8 text") from None
    except OSError as exc:
        raise InputError(f"{source}: cannot read: {exc.strerror}") from None


# ----------------------------------------------------------------------------------------------
# show-qtable, show-rewards, show-policy


def _table_format(streams: Streams, fmt: Optional[TableFormat]) -> TableFormat:
    if fmt is not None:
        return fmt
    return TableFormat.table if streams.out_is_terminal else TableFormat.csv


def _shown_goal(trained: Model, goal: Optional[str]) -> int:
    layout = trained.layout
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is not None and top in set(trained.goals.tolist()):
        return top
    return int(trained.goals[0])


@app.command("show-qtable")
def show_qtable(
    goal: Optional[str] = typer.Option(None, help="The goal to show. [default: all goals in csv/tsv/json; the top-priority one in a table]", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="table, csv, tsv or json. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Print the learned Q-values."""
    streams = Streams.current()
    trained = open_model(_model_path(model))  # reads the goals shown, one at a time
    layout = trained.layout
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        streams.console().print(render.qtable(trained, _shown_goal(trained, goal)))
        return
    goals = [trained.column(layout.index(goal))] if goal is not None else range(len(trained.goals))
    if goal is None:
        trained.verify()  # every goal is shown: refuse a damaged one before printing any
    writer = formats.TableWriter(streams.out, fmt.value, ("goal", "from", "to", "q"))
    for column in goals:
        writer.rows(_long_rows(layout, int(trained.goals[column]), trained.q_column(column),
                               None if trained.rewards.terminal else float(trained.q_stay[column])))


def _long_rows(layout: Layout, goal: int, per_move, stay: float | None):
    names = layout.names
    g = names[goal]
    values = per_move.tolist()
    targets = layout.targets.tolist()
    for s in range(layout.size):
        here = names[s]
        for m in layout.moves_from(s):
            yield g, here, names[targets[m]], float(values[m])
        if stay is not None and s == goal:
            yield g, here, here, stay


@app.command("show-rewards")
def show_rewards(
    goal: Optional[str] = typer.Option(None, help="The goal whose rewards to show. [default: as show-qtable]", show_default=False),
    model: Optional[Path] = ModelOption,
    layout_file: Optional[Path] = typer.Option(None, "--layout", help="Show the rewards of this layout file instead of the model's.", show_default=False),
    rewards: Optional[str] = typer.Option(None, help="With --layout: the reward scheme (auto, destination-bonus, living-penalty).", show_default=False),
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="table, csv, tsv or json. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Print the reward table the layout builds for a goal."""
    from qroute.environment import Environment
    from qroute.learning import TrainingOptions, plan_training

    streams = Streams.current()
    if layout_file is not None:
        layout = load_layout(layout_file)
        goals = [layout.index(goal)] if goal is not None else list(range(layout.size))
        plan = plan_training(layout, TrainingOptions(rewards=rewards, goals=tuple(layout.names[g] for g in goals)))
        env = Environment(layout, plan.goals, plan.rewards, plan.slip)
        shown = layout.index(goal) if goal is not None else (layout.top_priority if layout.top_priority is not None else 0)
    else:
        if rewards is not None:
            raise OptionError("--rewards goes with --layout; a model keeps the scheme it was trained with")
        trained = open_model(_model_path(model))  # no Q-values needed
        layout, env = trained.layout, trained.environment
        goals = [layout.index(goal)] if goal is not None else trained.goals.tolist()
        if goal is not None:
            trained.column(goals[0])
        shown = _shown_goal(trained, goal)
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        per_move, stay = env.reward_table(shown)
        streams.console().print(render.rewards_table(layout, per_move, stay, shown, env.rewards.scheme))
        return
    writer = formats.TableWriter(streams.out, fmt.value, ("goal", "from", "to", "reward"))
    for g in goals:
        per_move, stay = env.reward_table(int(g))
        writer.rows(_long_rows(layout, int(g), per_move, stay))


@app.command("show-policy")
def show_policy(
    goal: Optional[str] = typer.Option(None, help="The goal. [default: the top-priority location, else the first trained goal]", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: Optional[PolicyFormat] = typer.Option(None, "--format", help="map, csv, tsv or json. [default: map for a grid on a terminal, else csv]", show_default=False),
) -> None:
    """Show the best move from every location toward a goal."""
    streams = Streams.current()
    trained = open_model(_model_path(model))
    layout = trained.layout
    target = _shown_goal(trained, goal)
    column = trained.column(target)
    next_hops = trained.next_hops_for(column)  # reads this goal only
    if fmt is None:
        fmt = PolicyFormat.map if streams.out_is_terminal and layout.grid is not None else PolicyFormat.csv
    # A location that cannot reach the goal at all has no next step worth showing.
    arrives = np.isfinite(shortest_distances(layout, np.array([target]), hops=True)[:, 0])
    next_hops = np.where(arrives, next_hops, -1)
    if fmt is PolicyFormat.map:
        if layout.grid is None:
            raise OptionError("--format map draws grid layouts only; use csv, tsv or json")
        streams.console().print(render.grid_picture(layout, render.policy_marks(layout, next_hops, target, streams.arrows())), end="")
        return
    writer = formats.TableWriter(streams.out, fmt.value, ("location", "next"))
    names = layout.names
    for s in range(layout.size):
        n = int(next_hops[s])
        writer.row((names[s], names[n] if n >= 0 and s != target else None))


# ----------------------------------------------------------------------------------------------
# check, simulate, values


class ReportFormat(str, Enum):
    text = "text"
    json = "json"


@app.command()
def check(
    model: Optional[Path] = ModelOption,
    min_optimal: float = typer.Option(1.0, "--min-optimal", help="Exit 1 when the optimal fraction is below this, in [0, 1]."),
    tolerance: Optional[float] = typer.Option(None, help="A gap up to this still counts as optimal. [default: 0 without slip; half a move's reward under slip]", show_default=False),
    worst: int = typer.Option(5, help="How many of the worst pairs to list."),
    fmt: ReportFormat = typer.Option(ReportFormat.text, "--format", help="text or json."),
) -> None:
    """Compare the learned routes of every trained pair with the exact optimum."""
    from qroute.optimality import check_model, default_tolerance

    streams = Streams.current()
    if not 0.0 <= min_optimal <= 1.0:
        raise OptionError(f"--min-optimal must be in [0, 1], got {min_optimal:g}")
    if tolerance is not None and not tolerance >= 0.0:
        raise OptionError(f"--tolerance must be 0 or more, got {tolerance:g}")
    if worst < 0:
        raise OptionError(f"--worst must be 0 or more, got {worst}")
    trained = load_model(_model_path(model))
    report = check_model(trained, worst=worst, tolerance=tolerance)
    names = trained.layout.names
    used = default_tolerance(trained) if tolerance is None else tolerance
    worst_pairs = [{"start": names[s], "goal": names[g], "gap": None if gap is None else formats.number(gap)} for s, g, gap in report.worst_pairs]
    if fmt is ReportFormat.json:
        formats.write_json(streams.out, {
            "optimal_fraction": report.optimal_fraction, "pairs": report.pairs, "optimal": report.optimal,
            "worst_gap": None if report.worst_gap is None else formats.number(report.worst_gap),
            "worst_pairs": worst_pairs, "measure": report.measure, "tolerance": formats.number(used),
        })
    else:
        against = "the exact Bellman values under slip" if report.measure == "value" else f"shortest routes ({report.measure})"
        gap = "never arrives" if report.worst_gap is None else f"{report.worst_gap:.6g}"
        out = streams.out
        out.write(f"optimal_fraction {report.optimal_fraction:.6g} ({report.optimal:,} of {report.pairs:,} pairs optimal against {against}, tolerance {used:g})\n")
        out.write(f"worst_gap {gap}\n")
        for pair in worst_pairs:
            out.write(f"  {pair['start']} -> {pair['goal']}: gap {'never arrives' if pair['gap'] is None else pair['gap']}\n")
    if report.optimal_fraction < min_optimal:
        streams.note(f"error: optimal fraction {report.optimal_fraction:.6g} is below --min-optimal {min_optimal:g}")
        raise typer.Exit(ExitCode.FAILED)


@app.command()
def simulate(
    start: str = typer.Argument(..., help="Where the trips start."),
    goal: str = typer.Argument(..., help="Where they go."),
    trips: int = typer.Option(1000, help="How many trips."),
    seed: int = typer.Option(0, help="Seed of the random generator."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", help="A trip that has not arrived after this many moves stops. [default: 20 x locations, at least 1,000]", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: ReportFormat = typer.Option(ReportFormat.text, "--format", help="text or json."),
    log: Optional[str] = typer.Option(None, "--log", help="Write every trip as CSV rows trip,location,reward to this file ('-': stdout, and the report goes to stderr).", show_default=False),
) -> None:
    """Monte Carlo trips under the model's slip, following its learned policy."""
    import numpy as np

    from qroute.montecarlo import LOG_COLUMNS, simulate as run_trips

    streams = Streams.current()
    if trips < 1:
        raise OptionError(f"--trips must be at least 1, got {trips}")
    if seed < 0:
        raise OptionError(f"--seed must be 0 or more, got {seed}")
    if max_steps is not None and max_steps < 1:
        raise OptionError(f"--max-steps must be at least 1, got {max_steps}")
    trained = open_model(_model_path(model))  # reads the one goal simulated
    layout = trained.layout
    origin, target = layout.index(start), layout.index(goal)
    cap = max_steps or max(1000, 20 * layout.size)
    result = run_trips(trained, origin, target, trips, np.random.default_rng(seed), cap)
    report_stream = streams.err if log == "-" else streams.out
    if log is not None:
        names = layout.names
        rows = zip(result.trip.tolist(), (names[i] for i in result.location.tolist()), result.reward.tolist())
        if log == "-":
            writer = formats.TableWriter(streams.out, "csv", LOG_COLUMNS)
            writer.rows(rows)
        else:
            try:
                with open(log, "w", encoding="utf-8", newline="") as f:
                    formats.TableWriter(f, "csv", LOG_COLUMNS).rows(rows)
            except OSError as exc:
                raise InputError(f"{log}: cannot write the trip log: {exc.strerror}") from None
    stats = result.stats
    if fmt is ReportFormat.json:
        formats.write_json(report_stream, {
            "trips": stats.trips, "success_rate": stats.success_rate, "mean_steps": stats.mean_steps,
            "p95_steps": stats.p95_steps, "mean_return": formats.number(stats.mean_return),
        })
    else:
        print(f"trips {stats.trips}\nsuccess_rate {stats.success_rate:.6g}\nmean_steps {stats.mean_steps:.6g}\n"
              f"p95_steps {stats.p95_steps:.6g}\nmean_return {stats.mean_return:.6g}", file=report_stream)
    if stats.success_rate < 1.0:
        streams.note(f"warning: {100 * (1 - stats.success_rate):.1f}% of the trips did not arrive within {cap:,} moves")


@app.command("values")
def values_command(
    trips_log: str = typer.Argument(..., metavar="TRIPS", help="A trip log, CSV trip,location,reward ('-' for stdin)."),
    first_visit: bool = typer.Option(True, "--first-visit/--every-visit", help="Average the return after each location's first visit per trip, or after every visit."),
    gamma: float = typer.Option(1.0, help="Discount of the returns, in [0, 1]."),
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="table, csv, tsv or json. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Monte Carlo prediction: each location's value from logged trips."""
    from rich.table import Table

    from qroute.montecarlo import monte_carlo_values, read_trip_log

    streams = Streams.current()
    if not 0.0 <= gamma <= 1.0:
        raise OptionError(f"--gamma must be in [0, 1], got {gamma:g}")
    label = "stdin" if trips_log == "-" else trips_log
    values = monte_carlo_values(read_trip_log(_read_lines(trips_log), label), gamma, first_visit)
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        table = Table(title=f"Monte Carlo values ({'first' if first_visit else 'every'}-visit, gamma {gamma:g})")
        table.add_column("location", style="bold")
        table.add_column("value", justify="right")
        table.add_column("visits", justify="right")
        for v in values:
            table.add_row(v.location, f"{v.value:.6g}", str(v.visits))
        streams.console().print(table)
        return
    writer = formats.TableWriter(streams.out, fmt.value, ("location", "value"))
    writer.rows((v.location, float(v.value)) for v in values)


def main() -> None:
    app()
