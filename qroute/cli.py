"""The ``qroute`` command line: a thin layer that reads options, calls the core, prints results.

Results go to stdout, everything else (progress, summaries, warnings, errors) to stderr. Errors are
one line, ``error: ...``, with exit code 2 for bad input or usage and 1 when the work itself fails.

Start-up time matters (``qroute route`` is called from scripts thousands of times), so this module
imports only typer and the standard library at the top; numpy, yaml, rich and the core modules are
imported inside the commands that need them.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer
from typer.core import TyperGroup

from qroute import __version__
from qroute.errors import ExitCode, InputError, OptionError, QrouteError, RouteError, shown
from qroute.paths import MODEL_ENV, default_model_path
from qroute.terminal import Progress, Streams, make_output_safe

if TYPE_CHECKING:
    from qroute.layout import Layout
    from qroute.model import Model

__all__ = ["app", "main", "Streams"]


class _PipeClosed(Exception):
    """stdout's reader went away; raised past click, which would turn EPIPE into exit 1."""


class QrouteGroup(TyperGroup):
    """Turns every user mistake into one ``error:`` line and a documented exit code."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            raise _PipeClosed() from None

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        make_output_safe()
        for command in self.commands.values():  # the default model path follows this run's environment
            for param in command.params:
                if param.name == "model":
                    param.help = _model_help()
        # numpy's floating-point RuntimeWarnings are the core's business, never a user's message
        warnings.simplefilter("ignore", RuntimeWarning)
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
        except (BrokenPipeError, _PipeClosed):
            code = _reader_went_away()
        if code == ExitCode.INTERRUPTED and not isinstance(code, ExitCode):
            _error("interrupted")  # typer turned a Ctrl-C into a bare exit code
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            code = _reader_went_away()
        except (AttributeError, ValueError):
            pass
        if standalone_mode:
            sys.exit(int(code or 0))
        return code


def _reader_went_away() -> int:
    """The reader of our stdout went away (``qroute ... | head``): stop quietly, as ``cat`` does.

    stdout is pointed at /dev/null so that Python's final flush does not complain either."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, AttributeError, ValueError):
        pass
    return ExitCode.OK


def _examples(*commands: str) -> str:
    """A help epilog of example commands, one per line (``\\b`` keeps click from rewrapping them)."""
    return "\b\nExamples:\n" + "\n".join(f"  {c}" for c in commands)


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


app = typer.Typer(
    cls=QrouteGroup,
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Route planner for warehouse robots that learns its routes with tabular Q-learning.",
    epilog="Start with: qroute train layouts/guitar.yaml, then qroute route L9 L1. Every command has --help.",
)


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


class GridMoves(str, Enum):
    four = "4"
    eight = "8"


class SlipTo(str, Enum):
    sides = "sides"
    others = "others"


class ReportFormat(str, Enum):
    text = "text"
    json = "json"


class PairsFormat(str, Enum):
    auto = "auto"
    lines = "lines"
    csv = "csv"
    tsv = "tsv"
    json = "json"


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


def _model_help() -> str:
    try:
        resolved = str(default_model_path())
    except RuntimeError:  # no home directory to resolve
        resolved = "~/.local/share/qroute/model.npz"
    return f"Model file. [default: ${MODEL_ENV}, else $XDG_DATA_HOME/qroute/model.npz; here: {resolved}]"


def _complete_location(ctx: typer.Context, incomplete: str) -> list[str]:
    """Shell completion of location names from the model the command would read."""
    try:
        from qroute.model import open_model

        path = ctx.params.get("model") or default_model_path()
        names = open_model(path).layout.names  # no Q-values read
    except Exception:  # completion must never fail loudly
        return []
    return [n for n in names if n.startswith(incomplete)][:500]


ModelOption = typer.Option(None, "--model", help=_model_help(), show_default=False)
ShownGoalOption = typer.Option(None, "--goal", help="The goal. [default: the top-priority location, else the first trained goal]",
                               autocompletion=_complete_location, show_default=False)


def _model_path(model: Optional[Path]) -> Path:
    return model if model is not None else default_model_path()


def _version(value: bool) -> None:
    if value:
        print(f"qroute {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", "-V", callback=_version, is_eager=True, help="Show the version and exit.")) -> None:
    """Route planner for warehouse robots that learns its routes with tabular Q-learning."""


ImageOption = typer.Option(None, "--image", help="Also draw it into this PNG or SVG file (needs the plot extra: pip install 'qroute[plot]').", show_default=False)


def _image_path(image: Optional[Path], option: str = "--image") -> Optional[Path]:
    """Refuse, before any work, an image that cannot be written (format, folder, matplotlib)."""
    if image is None:
        return None
    from qroute.pictures import check_image_path

    return check_image_path(image, option)


def _drew(streams: Streams, picture) -> None:
    for note in picture.notes:
        streams.warn(note)
    streams.note(f"picture written to {picture.path}")


def _plural(count: int, word: str) -> str:
    return f"{count:,} {word}" if count == 1 else f"{count:,} {word}s"


# ----------------------------------------------------------------------------------------------
# train


@app.command(epilog=_examples('qroute train layouts/guitar.yaml', 'qroute train layouts/large-warehouse.yaml --goal Dock1 --goal Packing', 'qroute train maze.map --slip 0.1 --episodes 5000', 'qroute train den312d.map --moves 8 --scenarios den312d.map.scen'))
def train(
    layout_file: Path = typer.Argument(..., metavar="LAYOUT", help="A YAML layout or a MovingAI .map file."),
    alpha: Optional[float] = typer.Option(None, help="Learning rate, in (0, 1]. [default: 0.9; 0.1 under slip]", show_default=False),
    gamma: Optional[float] = typer.Option(None, help="Discount, in [0, 1]. [default: 0.75 for destination-bonus rewards, 1 for living-penalty]", show_default=False),
    episodes: Optional[int] = typer.Option(None, help="Training episodes. [default: sized from the layout, stopping once converged]", show_default=False),
    epsilon: Optional[float] = typer.Option(None, help="Exploration probability, in [0, 1]. [default: 1 for q-learning, 0.1 for sarsa]", show_default=False),
    seed: int = typer.Option(0, help="Seed of the random generator; the same seed gives the same model."),
    goal: Optional[list[str]] = typer.Option(None, "--goal", help="Train for this goal (repeatable). [default: every location]", show_default=False),
    model: Optional[str] = ModelOption,  # a str keeps a trailing '/', which is refused
    rewards: Optional[RewardScheme] = typer.Option(None, help="Reward scheme. [default: the layout's, else auto]", show_default=False),
    method: Method = typer.Option(Method.q_learning, help="Learning (or planning) method."),
    explore: Explore = typer.Option(Explore.epsilon, help="Exploration rule: epsilon-greedy or softmax (Boltzmann)."),
    temperature: float = typer.Option(1.0, help="Softmax temperature."),
    decay: Optional[float] = typer.Option(None, help="Epsilon or temperature is multiplied by this after every episode, in (0, 1]. [default: 1 for q-learning; for sarsa, down to 1/10,000 of the start over the episodes]", show_default=False),
    slip: Optional[float] = typer.Option(None, help="Probability that the robot makes another move than the one chosen, in [0, 1). [default: the layout's, else 0]", show_default=False),
    passable: str = typer.Option("", help="MovingAI map characters to read as floor (for maps with non-standard characters).", show_default=False),
    blocked: str = typer.Option("", help="MovingAI map characters to read as blocked.", show_default=False),
    moves: Optional[GridMoves] = typer.Option(None, help="Grids: 4 moves per cell, or 8 with the diagonals (sqrt(2) long, no corner cutting). [default: the layout's, else 4]", show_default=False),
    slip_to: Optional[SlipTo] = typer.Option(None, "--slip-to", help="Where a slipping robot goes: sides (a perpendicular heading, compass grids) or others (another move). [default: the layout's]", show_default=False),
    scenarios: Optional[Path] = typer.Option(None, "--scenarios", help="Train the goals that this MovingAI .scen file's lines name.", show_default=False),
    bucket: Optional[list[int]] = typer.Option(None, "--bucket", help="With --scenarios: only this bucket's lines (repeatable).", show_default=False),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No summary (errors and warnings are still shown)."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="The full convergence table in the summary."),
    curve: Optional[Path] = typer.Option(None, "--curve", help="Draw the learning curve (TD error, greedy moves changed, pairs already optimal) into this PNG or SVG file.", show_default=False),
    workers: Optional[int] = typer.Option(None, help="Train goal shards on a local Dask cluster of this many worker processes (needs qroute[dask]).", show_default=False),
    scheduler: Optional[str] = typer.Option(None, envvar="QROUTE_SCHEDULER", help="Train goal shards on the running Dask cluster at this address. [env: QROUTE_SCHEDULER]", show_default=False, show_envvar=False),
    shard_goals: Optional[int] = typer.Option(None, help="Goals per shard on a Dask cluster. [default: 2 shards per worker, each within half a worker's memory]", show_default=False),
) -> None:
    """Learn every route of a layout with Q-learning and save the model."""
    from qroute.layout import load_layout
    from qroute.learning import TrainingOptions, check_memory, plan_training, train as run_training
    from qroute.model import save_model
    from qroute.optimality import check_model
    from qroute.store import interruption_error, interrupts_raised, model_target, peek_model

    streams = Streams.current()
    if quiet and verbose:
        raise OptionError("--quiet and --verbose do not go together")
    both = sorted(set(passable) & set(blocked))
    if both:
        raise OptionError(f"map character '{both[0]}' is given to both --passable and --blocked")
    legend = {c: "floor" for c in passable} | {c: "blocked" for c in blocked}
    if curve is not None and method is Method.value_iteration:
        raise OptionError("--curve draws a learning curve; value iteration plans in sweeps and has none")
    curve = _image_path(curve, "--curve")
    on_cluster = workers is not None or bool(scheduler)
    if on_cluster:
        from qroute.shards import check_cluster_options

        check_cluster_options(workers, scheduler, shard_goals)  # before any work: Dask there, options that fit
    elif shard_goals is not None:
        raise OptionError("--shard-goals needs --workers N or --scheduler ADDRESS")
    target = model_target(model)  # refuses devices, folders, non-models, read-only files, missing folders
    path = target.path
    with Progress(streams) as progress:
        progress.update("reading the layout")
        memory = _available_memory()
        # Before anything proportional to the layout is built: would its training fit in memory?
        # (On a cluster, each shard must fit its worker instead: checked once the workers are known.)
        early_check = lambda size: check_memory(size, len(set(goal)) if goal else size.size, memory, Path(layout_file).stem)  # noqa: E731
        layout = load_layout(layout_file, legend, check_size=None if on_cluster else early_check, moves=int(moves.value) if moves else None,
                             slip_to=slip_to.value if slip_to else None)
        if scenarios is not None:
            goal = _scenario_goals(streams, layout, scenarios, bucket, goal)
        elif bucket:
            raise OptionError("--bucket picks lines of a scenario file: give it with --scenarios")
        options = TrainingOptions(
            method=method.value, alpha=alpha, gamma=gamma, episodes=episodes, epsilon=epsilon, explore=explore.value,
            temperature=temperature, decay=decay, seed=seed, rewards=rewards.value if rewards else None, slip=slip,
            goals=tuple(goal) if goal else None,
        )
        run = None
        try:
            if on_cluster:
                with interrupts_raised():  # SIGTERM cleans up like Ctrl-C, and closes a local cluster
                    trained, quality, replaced, run, elapsed = _train_on_cluster(
                        progress, layout, options, target, workers, scheduler, shard_goals, memory, quiet)
            else:
                plan = plan_training(layout, options, memory_limit=memory, progress=progress.core)
                if not quiet:
                    _announce(progress, layout, plan)
                started = _now()
                with interrupts_raised():  # SIGTERM cleans up like Ctrl-C
                    trained, quality, replaced = _train_here(plan, target, progress, run_training, check_model, save_model, peek_model)
                elapsed = _now() - started
        except KeyboardInterrupt as stop:
            raise interruption_error(stop, target) from None  # says whether the model was replaced
    _warn_replaced(streams, replaced, trained, path)
    if not quiet:
        if run is not None:
            _shards_summary(streams, trained, run)
        _training_summary(streams, trained, quality, elapsed, path, verbose)
    if curve is not None:
        from qroute.pictures import draw_curve

        _drew(streams, draw_curve(curve, trained))
    if episodes is not None and quality.optimal < quality.pairs:
        share = math.floor(1000 * quality.optimal_fraction) / 10
        what = "optimal" if quality.measure == "value" else "shortest"
        streams.warn(f"only {share:.1f}% of the trained pairs follow {'an optimal policy' if what == 'optimal' else 'a shortest route'} "
                     f"after {episodes:,} episodes; train with more --episodes (or leave it out to size the training from the layout)")


def _scenario_goals(streams: Streams, layout: "Layout", path: Path, buckets: Optional[list[int]], goals: Optional[list[str]]) -> list[str]:
    from qroute.scenarios import read_scenario

    if goals:
        raise OptionError("--goal and --scenarios do not go together: the scenario file names the goals")
    scenario = read_scenario(path, layout, buckets or None)
    for warning in scenario.warnings:
        streams.warn(warning)
    if not scenario.problems:
        which = f" in bucket {', '.join(map(str, sorted(set(buckets))))}" if buckets else ""
        raise InputError(f"{path}: the scenario file has no line{which}: nothing to train")
    return [layout.names[g] for g in scenario.goals]


def _warn_replaced(streams: Streams, replaced: dict | None, trained: "Model", path: Path) -> None:
    if replaced is not None and replaced.get("layout_hash") != trained.layout.content_hash:
        old = replaced.get("layout") if isinstance(replaced.get("layout"), dict) else {}
        streams.warn(f"the model replaced at {path} was trained on another layout, {shown(old.get('name') or replaced.get('layout_source') or '?')} "
                     f"({shown(replaced.get('layout_source') or '?')}); its routes are gone")


def _announce(progress: Progress, layout: "Layout", plan) -> None:
    progress.note(
        f"training '{layout.name}': {_plural(layout.size, 'location')}, {_plural(len(plan.goals), 'goal')}, {plan.options.method}, "
        f"{plan.rewards.scheme} rewards, alpha {plan.alpha:g}, gamma {plan.rewards.gamma:.10g}"
        + (f", slip {plan.slip:g}" if plan.slip else "")
        + (f", up to {plan.budget:,} episodes" if plan.auto_stop else f", {plan.budget:,} episodes")
    )


def _train_on_cluster(progress, layout, options, target, workers, scheduler, shard_goals, memory, quiet):
    """Plan and train in goal shards on a Dask cluster, which saves the model: the model's record,
    its check, the replaced model's metadata, the cluster's run and the training's seconds."""
    from qroute.learning import goal_ids, plan_training
    from qroute.model import open_model
    from qroute.shards import open_cluster
    from qroute.store import peek_model

    options.check()  # mistakes in the options and goals before a cluster is started
    goal_ids(layout, options.goals)
    replaced = peek_model(target.path) if target.existed else None
    progress.update("starting the Dask cluster" if workers is not None else "connecting to the Dask cluster")
    with open_cluster(target, workers, scheduler, shard_goals, client_memory=memory) as cluster:
        searched = lambda done, total: progress.update("planning", done, total, "shards")  # noqa: E731
        # the client holds no training-sized memory: each shard must fit its worker instead
        plan = plan_training(layout, options, search=lambda goals: cluster.search(layout, goals, searched))
        if not quiet:
            _announce(progress, layout, plan)
        started = _now()
        run = cluster.train(plan, progress=lambda done, total: progress.update("training", done, total, "shards"),
                            saving=lambda: progress.update("saving the model"))
        elapsed = _now() - started
    with open_model(target.path) as trained:  # the saved model's record; no Q-values are read
        pass
    return trained, run.check, replaced, run, elapsed


def _train_here(plan, target, progress, run_training, check_model, save_model, peek_model):
    """Train in this process, check and save: the model, its check and the replaced model's metadata."""
    if plan.options.method != "value-iteration":
        progress.update("training", 0, plan.budget)
    trained = run_training(plan, progress=progress.core)
    if plan.options.method != "value-iteration":
        ran = trained.training["episodes"]
        progress.update("training", ran, ran)  # an early stop ends the bar where it stopped
    quality = check_model(trained, hops=plan.hops, progress=progress.core)
    trained.training["check"] = {"pairs": quality.pairs, "optimal": quality.optimal, "unreachable": quality.unreachable,
                                 "measure": quality.measure}
    replaced = peek_model(target.path) if target.existed else None
    progress.update("saving the model")
    save_model(trained, target)
    return trained, quality, replaced


def _shards_summary(streams: Streams, trained: "Model", run) -> None:
    shards = trained.training["shards"]
    seconds = [s["seconds"] for s in shards]
    slowest = shards[trained.training["slowest_shard"]]
    streams.note(f"{_plural(run.shards, 'shard')} on {_plural(run.workers, 'worker')}: {min(seconds):.2f}-{max(seconds):.2f} s each; "
                 f"slowest shard: {_plural(slowest['goals'], 'goal')}, {_plural(slowest['episodes'], 'episode')} "
                 f"({'converged' if slowest['converged'] else 'budget used'})")


def _now() -> float:
    import time

    return time.perf_counter()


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


def _training_summary(streams: Streams, model: "Model", quality, elapsed: float, path: Path, verbose: bool) -> None:
    t = model.training
    if model.options.get("method") == "value-iteration":
        ran = f"value iteration converged in {_plural(t['episodes'], 'sweep')}"
    else:
        stop = "converged" if t["converged"] else "budget used"
        ran = f"{_plural(t['episodes'], 'episode')} ({stop})"
    streams.note(f"trained {ran} in {elapsed:.2f} s: {_plural(model.layout.size, 'location')}, {_plural(len(model.goals), 'goal')}")
    history = t.get("history") or []
    if history:
        shown_chunks = history if verbose or len(history) <= 6 else history[:3] + history[-3:]
        streams.note("convergence (per chunk of episodes: largest TD error, share of greedy moves that changed):")
        for i, chunk in enumerate(shown_chunks):
            if len(shown_chunks) < len(history) and i == 3:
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


@app.command(epilog=_examples('qroute route L9 L1', 'qroute route L9 L1 --via L3 --format json', 'qroute route --pairs pairs.tsv --format csv', 'qroute route Dock Packing --map'))
def route(
    start: Optional[str] = typer.Argument(None, help="Where the robot starts.", autocompletion=_complete_location, show_default=False),
    goal: Optional[str] = typer.Argument(None, help="Where it goes. [default: the layout's top-priority location]", autocompletion=_complete_location, show_default=False),
    via: Optional[list[str]] = typer.Option(None, "--via", help="A stop on the way (repeatable, in order).", autocompletion=_complete_location, show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: RouteFormat = typer.Option(RouteFormat.text, "--format", help="Output format."),
    pairs: Optional[str] = typer.Option(None, "--pairs", help="Route every pair of this file ('-' for stdin): START<TAB>GOAL lines, or what --format csv, tsv or json writes.", show_default=False),
    pairs_format: PairsFormat = typer.Option(PairsFormat.auto, "--pairs-format", help="How --pairs is written; auto tells from its first line."),
    draw_map: bool = typer.Option(False, "--map", help="Draw the route over the grid (grid layouts)."),
    image: Optional[Path] = ImageOption,
) -> None:
    """Print the learned route from START to GOAL."""
    from qroute import formats
    from qroute.model import open_model
    from qroute.routes import plan_route

    streams = Streams.current()
    if draw_map and (pairs is not None or fmt is not RouteFormat.text):
        raise OptionError("--map draws one route for people; use it without --pairs and with --format text")
    if image is not None and pairs is not None:
        raise OptionError("--image draws one route; use it without --pairs")
    image = _image_path(image)
    if pairs is not None:
        if start is not None or goal is not None:
            raise OptionError("give either START [GOAL] or --pairs FILE, not both")
        _route_batch(streams, open_model(_model_path(model)), pairs, pairs_format.value, fmt, tuple(via or ()))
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
        from qroute import render

        if layout.grid is None:
            raise OptionError("--map draws grid layouts only; this layout is a list of locations")
        marks = render.route_marks(layout, found.stops, streams.arrows())
        streams.console().print(render.grid_picture(layout, marks, set(found.stops)), end="")
    _print_routes(streams, [formats.route_record(layout.names, found)], fmt, single=True)
    if image is not None:
        from qroute.pictures import draw_route

        _drew(streams, draw_route(image, trained, found))


def _goal_or_default(layout: "Layout", goal: Optional[str]) -> int:
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is None:
        raise OptionError(f"missing GOAL: layout '{layout.name}' sets no priorities, so there is no default destination")
    return top


def _print_routes(streams: Streams, records: list[dict], fmt: RouteFormat, single: bool = False) -> None:
    from qroute import formats

    out = streams.out
    if fmt is RouteFormat.text:
        arrow = streams.arrow()
        for record in records:
            out.write((arrow.join(record["route"]) if record.get("route") else "") + "\n")
        return
    if fmt is RouteFormat.json:
        if single:
            formats.write_json(out, records[0])
        else:
            out.writelines(formats.json_line(record) for record in records)
        return
    formats.TableWriter(out, fmt.value, formats.ROUTE_COLUMNS).rows(formats.route_row(record) for record in records)


def _route_batch(streams: Streams, trained: "Model", source: str, pairs_format: str, fmt: RouteFormat, via: tuple[str, ...]) -> None:
    from qroute import formats
    from qroute.readers import read_pairs
    from qroute.routes import Route, plan_route, plan_routes

    layout = trained.layout
    label = "stdin" if source == "-" else source
    given = read_pairs(_read_text(source), label, pairs_format)
    default_stops = tuple(layout.index(v) for v in via)
    resolved: list[tuple[int, int, tuple[int, ...]]] = []
    for pair in given:
        try:
            stops = tuple(layout.index(v) for v in pair.via) if pair.via else default_stops
            resolved.append((layout.index(pair.start), layout.index(pair.goal), stops))
        except QrouteError as exc:
            raise InputError(f"{label}:{pair.line}: {exc}") from None
    results: list = [None] * len(resolved)
    direct = [i for i, (_, _, stops) in enumerate(resolved) if not stops]
    for i, result in zip(direct, plan_routes(trained, [resolved[i][:2] for i in direct])):
        results[i] = result
    for i, (a, b, stops) in enumerate(resolved):
        if stops:
            try:
                results[i] = plan_route(trained, a, b, stops)
            except RouteError as exc:
                results[i] = exc
    records, failures = [], 0
    names = tuple(layout.names)  # every name made once, not once per stop
    for (a, b, stops), result in zip(resolved, results):
        if isinstance(result, Route):
            records.append(formats.route_record(names, result))
        else:
            failures += 1
            streams.note(f"error: {result}")
            records.append(formats.failed_route_record(names[a], names[b], [names[s] for s in stops], str(result)))
    _print_routes(streams, records, fmt)
    if failures:
        raise typer.Exit(ExitCode.FAILED)


def _read_text(source: str) -> str:
    """The whole text of a file, or of stdin for ``-``, line ends as they are (a quoted CSV field may
    hold a ``\\r`` that universal-newline reading would turn into ``\\n``)."""
    if source == "-":
        try:
            stdin = getattr(sys.stdin, "buffer", None)
            return stdin.read().decode("utf-8") if stdin is not None else sys.stdin.read()
        except UnicodeDecodeError:
            raise InputError("stdin: the input is not UTF-8 text") from None
    path = Path(source)
    try:
        if path.exists() and not (path.is_file() or path.is_fifo()):
            raise InputError(f"{source}: not a regular file")
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{source}: is a directory") from None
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


def _shown_goal(trained: "Model", goal: Optional[str]) -> int:
    layout = trained.layout
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is not None and top in set(trained.goals.tolist()):
        return top
    return int(trained.goals[0])


@app.command("show-qtable", epilog=_examples('qroute show-qtable --goal L1', 'qroute show-qtable --format csv > q.csv'))
def show_qtable(
    goal: Optional[str] = typer.Option(None, help="The goal to show. [default: all goals in csv/tsv/json; the top-priority one in a table]", autocompletion=_complete_location, show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="Output format. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Print the learned Q-values."""
    from qroute import formats
    from qroute.model import open_model

    streams = Streams.current()
    trained = open_model(_model_path(model))  # reads the goals shown, one at a time
    layout = trained.layout
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        from qroute import render

        streams.console().print(render.qtable(trained, _shown_goal(trained, goal)))
        return
    goals = [trained.column(layout.index(goal))] if goal is not None else range(len(trained.goals))
    if goal is None:
        trained.verify()  # every goal is shown: refuse a damaged one before printing any
    writer = formats.TableWriter(streams.out, fmt.value, _long_columns(layout, "q"))
    for column in goals:
        writer.rows(_long_rows(layout, int(trained.goals[column]), trained.q_column(column),
                               None if trained.rewards.terminal else float(trained.q_stay[column])))


def _long_columns(layout: "Layout", value: str) -> tuple[str, ...]:
    """The columns of a long per-move table; compass grids name each move's heading too."""
    return ("goal", "from", "heading", "to", value) if layout.headings else ("goal", "from", "to", value)


def _long_rows(layout: "Layout", goal: int, per_move, stay: float | None):
    from qroute.render import heading_names

    names = layout.names
    g = names[goal]
    values = per_move.tolist()
    targets = layout.targets.tolist()
    indptr = layout.indptr.tolist()
    headings = heading_names(layout)
    for s in range(layout.size):
        here = names[s]
        for m in range(indptr[s], indptr[s + 1]):
            if headings:
                yield g, here, headings[m - indptr[s]], names[targets[m]], float(values[m])
            else:
                yield g, here, names[targets[m]], float(values[m])
        if stay is not None and s == goal:
            yield g, here, here, stay


@app.command("show-rewards", epilog=_examples('qroute show-rewards --goal L6', 'qroute show-rewards --layout layouts/guitar.yaml --rewards living-penalty --format csv'))
def show_rewards(
    goal: Optional[str] = typer.Option(None, help="The goal whose rewards to show. [default: as show-qtable]", autocompletion=_complete_location, show_default=False),
    model: Optional[Path] = ModelOption,
    layout_file: Optional[Path] = typer.Option(None, "--layout", help="Show the rewards of this layout file instead of the model's.", show_default=False),
    rewards: Optional[RewardScheme] = typer.Option(None, help="With --layout: the reward scheme. [default: the layout's, else auto]", show_default=False),
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="Output format. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Print the reward table the layout builds for a goal."""
    from qroute import formats

    streams = Streams.current()
    if layout_file is not None:
        from qroute.environment import Environment
        from qroute.layout import load_layout
        from qroute.learning import TrainingOptions, plan_training

        layout = load_layout(layout_file)
        goals = [layout.index(goal)] if goal is not None else list(range(layout.size))
        plan = plan_training(layout, TrainingOptions(rewards=rewards.value if rewards else None, goals=tuple(layout.names[g] for g in goals)))
        env = Environment(layout, plan.goals, plan.rewards, plan.slip)
        shown_goal = layout.index(goal) if goal is not None else (layout.top_priority if layout.top_priority is not None else 0)
    else:
        from qroute.model import open_model

        if rewards is not None:
            raise OptionError("--rewards goes with --layout; a model keeps the scheme it was trained with")
        trained = open_model(_model_path(model))  # no Q-values needed
        layout, env = trained.layout, trained.environment
        goals = [layout.index(goal)] if goal is not None else trained.goals.tolist()
        if goal is not None:
            trained.column(goals[0])
        shown_goal = _shown_goal(trained, goal)
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        from qroute import render

        per_move, stay = env.reward_table(shown_goal)
        streams.console().print(render.rewards_table(layout, per_move, stay, shown_goal, env.rewards.scheme))
        return
    writer = formats.TableWriter(streams.out, fmt.value, _long_columns(layout, "reward"))
    for g in goals:
        per_move, stay = env.reward_table(int(g))
        writer.rows(_long_rows(layout, int(g), per_move, stay))


@app.command("show-policy", epilog=_examples('qroute show-policy --goal Packing', 'qroute show-policy --goal L1 --format json'))
def show_policy(
    goal: Optional[str] = ShownGoalOption,
    model: Optional[Path] = ModelOption,
    fmt: Optional[PolicyFormat] = typer.Option(None, "--format", help="Output format. [default: map for a grid on a terminal, else csv]", show_default=False),
    image: Optional[Path] = ImageOption,
) -> None:
    """Show the best move from every location toward a goal (on a terminal in colour: over a heat map of the values)."""
    import numpy as np

    from qroute import formats
    from qroute.exact import shortest_distances
    from qroute.model import open_model

    streams = Streams.current()
    image = _image_path(image)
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
        from qroute import render

        if layout.grid is None:
            raise OptionError("--format map draws grid layouts only; use csv, tsv or json")
        marks = render.policy_marks(layout, next_hops, target, streams.arrows())
        if render.shows_colour(streams):
            from qroute.picturedata import layout_hazards, location_values

            streams.console().print(render.value_heatmap(layout, location_values(trained, target), goal=target,
                                                         hazards=layout_hazards(layout), marks=marks))
        else:
            streams.console().print(render.grid_picture(layout, marks), end="")
        _draw_policy(streams, image, trained, target)
        return
    writer = formats.TableWriter(streams.out, fmt.value, ("location", "next"))
    names = layout.names
    for s in range(layout.size):
        n = int(next_hops[s])
        writer.row((names[s], names[n] if n >= 0 and s != target else None))
    _draw_policy(streams, image, trained, target)


def _draw_policy(streams: Streams, image: Optional[Path], trained: "Model", target: int) -> None:
    if image is not None:
        from qroute.pictures import draw_policy

        _drew(streams, draw_policy(image, trained, target))


@app.command("show-values", epilog=_examples('qroute show-values --goal r0c3', 'qroute show-values --format csv > values.csv'))
def show_values(
    goal: Optional[str] = ShownGoalOption,
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="Output format. [default: table on a terminal (a map of the values for a grid), else csv]", show_default=False),
    numbers: bool = typer.Option(False, "--numbers", help="On a colour terminal: write the values in the heat map's cells."),
    image: Optional[Path] = ImageOption,
) -> None:
    """Print V(s) = max_a Q(s, a) of every location for a goal (empty where the goal cannot be reached)."""
    from qroute import formats
    from qroute.model import open_model
    from qroute.picturedata import layout_hazards, location_values

    streams = Streams.current()
    image = _image_path(image)
    trained = open_model(_model_path(model))
    layout = trained.layout
    target = _shown_goal(trained, goal)
    values = location_values(trained, target)  # reads this goal only
    values[list(layout.hazards)] = 0.0  # terminal, like the goal: worth nothing after arriving
    fmt = _table_format(streams, fmt)
    names = layout.names
    if fmt is TableFormat.table:
        from qroute import render

        if layout.grid is not None:
            colour = render.shows_colour(streams)
            heat = render.value_heatmap(layout, values, goal=target, hazards=layout_hazards(layout), numbers=numbers or not colour)
            streams.console().print(heat, end="")
        else:
            streams.console().print(render.values_table(layout, values, target))
    else:
        writer = formats.TableWriter(streams.out, fmt.value, ("location", "value"))
        writer.rows((names[s], float(v)) for s, v in enumerate(values.tolist()))
    if image is not None:
        from qroute.pictures import draw_values

        _drew(streams, draw_values(image, trained, target))


# ----------------------------------------------------------------------------------------------
# check, simulate, values


@app.command(epilog=_examples('qroute check', 'qroute check --min-optimal 0.99 --format json', 'qroute check --scenarios den312d.map.scen', "qroute train site.yaml && qroute check || echo 'routes not optimal'"))
def check(
    model: Optional[Path] = ModelOption,
    min_optimal: float = typer.Option(1.0, "--min-optimal", help="Exit 1 when the optimal fraction is below this, in [0, 1]."),
    tolerance: Optional[float] = typer.Option(None, help="A gap up to this still counts as optimal. [default: 0 without slip; half a move's reward under slip]", show_default=False),
    worst: int = typer.Option(5, help="How many of the worst pairs to list."),
    fmt: ReportFormat = typer.Option(ReportFormat.text, "--format", help="Output format."),
    scenarios: Optional[Path] = typer.Option(None, "--scenarios", help="Instead: route every line of this MovingAI .scen file and compare with its optimal length.", show_default=False),
) -> None:
    """Compare the learned routes of every trained pair with the exact optimum."""
    from qroute import formats
    from qroute.model import load_model
    from qroute.optimality import check_model, default_tolerance

    streams = Streams.current()
    if scenarios is not None:
        _check_scenarios(streams, load_model(_model_path(model)), scenarios, worst, fmt)
        return
    if not 0.0 <= min_optimal <= 1.0:
        raise OptionError(f"--min-optimal must be in [0, 1], got {min_optimal:g}")
    if tolerance is not None and not (tolerance >= 0.0 and math.isfinite(tolerance)):
        raise OptionError(f"--tolerance must be a finite number, 0 or more, got {tolerance:g}")
    if worst < 0:
        raise OptionError(f"--worst must be 0 or more, got {worst}")
    trained = load_model(_model_path(model))
    with Progress(streams) as progress:
        report = check_model(trained, worst=worst, tolerance=tolerance, progress=progress.core)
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
        arrow = streams.arrow()
        out.write(f"optimal_fraction {report.optimal_fraction:.6g} ({report.optimal:,} of {report.pairs:,} pairs optimal against {against}, tolerance {used:g})\n")
        out.write(f"worst_gap {gap}\n")
        for pair in worst_pairs:
            out.write(f"  {pair['start']}{arrow}{pair['goal']}: gap {'never arrives' if pair['gap'] is None else pair['gap']}\n")
    if report.optimal_fraction < min_optimal:
        streams.note(f"error: optimal fraction {report.optimal_fraction:.6g} is below --min-optimal {min_optimal:g}")
        raise typer.Exit(ExitCode.FAILED)


def _check_scenarios(streams: Streams, trained: "Model", path: Path, worst: int, fmt: ReportFormat) -> None:
    from qroute import formats
    from qroute.scenarios import check_scenario, read_scenario, scenario_report

    if worst < 0:
        raise OptionError(f"--worst must be 0 or more, got {worst}")
    scenario = read_scenario(path, trained.layout)
    for warning in scenario.warnings:
        streams.warn(warning)
    report = scenario_report(trained.layout, check_scenario(trained, scenario), worst)
    if fmt is ReportFormat.json:
        formats.write_json(streams.out, report)
    else:
        out, arrow = streams.out, streams.arrow()
        gap = "none routed" if report["worst_gap"] is None else f"{report['worst_gap']:.6g}"
        out.write(f"matched {report['matched']:,} of {report['lines']:,} scenario lines (optimal length within 1e-6 relative)\n")
        out.write(f"worst_gap {gap}\n")
        for line in report["worst_lines"]:
            out.write(f"  line {line['line']}: {line['start']}{arrow}{line['goal']}: length {line['length']:.8g}, optimal {line['optimal']:.8g}\n")
        if report["unroutable"]:
            first = report["unroutable"][0]
            out.write(f"unroutable {len(report['unroutable']):,} lines (line {first['line']}: {first['error']})\n")
    if report["matched"] < report["lines"]:
        raise typer.Exit(ExitCode.FAILED)


@app.command("show-training", epilog=_examples("qroute show-training", "qroute show-training --format csv > curve.csv"))
def show_training(
    model: Optional[Path] = ModelOption,
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="Output format. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Print the training history: per chunk of episodes, the largest TD error, the share of greedy
    moves that changed and (small layouts) the share of pairs already optimal."""
    from qroute import formats
    from qroute.model import open_model

    streams = Streams.current()
    with open_model(_model_path(model)) as trained:
        history = trained.training.get("history") or []
    columns = ("first", "last", "td_error", "policy_changed", "optimal_share")
    rows = [tuple(chunk.get(c) for c in columns) for chunk in history]
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        from rich.table import Table

        table = Table(title="training history (per chunk of episodes)")
        for c in columns:
            table.add_column(c, justify="right")
        for row in rows:
            table.add_row(*("" if v is None else f"{v:.6g}" if isinstance(v, float) else str(v) for v in row))
        streams.console().print(table)
        return
    formats.TableWriter(streams.out, fmt.value, columns).rows(rows)


@app.command(epilog=_examples("qroute info", "qroute info --model site.npz --format json | jq .goals"))
def info(
    model: Optional[Path] = ModelOption,
    fmt: ReportFormat = typer.Option(ReportFormat.text, "--format", help="Output format."),
) -> None:
    """Say which model this is: its layout, goals, options and how well it learned."""
    from qroute.model import open_model
    from qroute.modelinfo import describe, info_lines

    streams = Streams.current()
    path = _model_path(model)
    with open_model(path) as trained:  # checks the metadata and hashes, reads no Q-values
        described = describe(trained, path)
    if fmt is ReportFormat.json:
        from qroute import formats

        formats.write_json(streams.out, described)
    else:
        streams.out.writelines(line + "\n" for line in info_lines(described))


@app.command(epilog=_examples('qroute simulate L9 L1 --trips 1000', 'qroute simulate L9 L1 --log - | qroute values - --first-visit'))
def simulate(
    start: str = typer.Argument(..., help="Where the trips start.", autocompletion=_complete_location),
    goal: str = typer.Argument(..., help="Where they go.", autocompletion=_complete_location),
    trips: int = typer.Option(1000, help="How many trips."),
    seed: int = typer.Option(0, help="Seed of the random generator."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", help="A trip that has not arrived after this many moves stops. [default: 20 x locations, at least 1,000]", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: ReportFormat = typer.Option(ReportFormat.text, "--format", help="Output format."),
    log: Optional[str] = typer.Option(None, "--log", help="Write every trip as CSV rows trip,location,reward to this file ('-': stdout, and the report goes to stderr).", show_default=False),
    image: Optional[Path] = typer.Option(None, "--image", help="Draw how often the robots were in each location into this PNG or SVG file (needs the plot extra).", show_default=False),
) -> None:
    """Monte Carlo trips under the model's slip, following its learned policy."""
    import numpy as np

    from qroute import formats
    from qroute.exact import shortest_distances
    from qroute.model import open_model
    from qroute.montecarlo import LOG_COLUMNS, simulate as run_trips

    streams = Streams.current()
    if seed < 0:
        raise OptionError(f"--seed must be 0 or more, got {seed}")
    if max_steps is not None and max_steps < 1:
        raise OptionError(f"--max-steps must be at least 1, got {max_steps}")
    image = _image_path(image)
    trained = open_model(_model_path(model))  # reads the one goal simulated
    layout = trained.layout
    origin, target = layout.index(start), layout.index(goal)
    trained.column(target)
    if not np.isfinite(shortest_distances(layout, np.array([target]), hops=True)[origin, 0]):
        names = layout.names
        raise RouteError(f"no route from {names[origin]} to {names[target]}: {names[target]} cannot be reached from {names[origin]} in this layout")
    cap = max_steps or max(1000, 20 * layout.size)
    report_stream = streams.err if log == "-" else streams.out
    names = layout.names

    def trip_rows(writer):
        return lambda trip, location, reward: writer.rows(zip(trip.tolist(), (names[i] for i in location.tolist()), reward.tolist()))

    if log is None:
        result = run_trips(trained, origin, target, trips, np.random.default_rng(seed), cap)
    elif log == "-":
        result = run_trips(trained, origin, target, trips, np.random.default_rng(seed), cap,
                          trip_rows(formats.TableWriter(streams.out, "csv", LOG_COLUMNS)))
    else:
        try:
            with open(log, "w", encoding="utf-8", newline="") as f:
                result = run_trips(trained, origin, target, trips, np.random.default_rng(seed), cap,
                                  trip_rows(formats.TableWriter(f, "csv", LOG_COLUMNS)))
        except OSError as exc:
            raise InputError(f"{log}: cannot write the trip log: {exc.strerror}") from None
    stats = result.stats
    hazards = bool(trained.layout.hazards)  # hazard_rate only where there are hazards
    if fmt is ReportFormat.json:
        formats.write_json(report_stream, {
            "trips": stats.trips, "success_rate": stats.success_rate, **({"hazard_rate": stats.hazard_rate} if hazards else {}),
            "mean_steps": stats.mean_steps, "p95_steps": stats.p95_steps, "mean_return": formats.number(stats.mean_return),
        })
    else:
        print(f"trips {stats.trips}\nsuccess_rate {stats.success_rate:.6g}\n" + (f"hazard_rate {stats.hazard_rate:.6g}\n" if hazards else "")
              + f"mean_steps {stats.mean_steps:.6g}\np95_steps {stats.p95_steps:.6g}\nmean_return {stats.mean_return:.6g}", file=report_stream)
    lost = 1.0 - stats.success_rate - stats.hazard_rate
    if lost > 0:
        streams.warn(f"{100 * lost:.1f}% of the trips did not arrive within {cap:,} moves")
    if image is not None:
        from qroute.pictures import draw_trips

        _drew(streams, draw_trips(image, trained, result, origin, target))


@app.command("values", epilog=_examples('qroute values trips.csv', 'qroute simulate L9 L1 --log - | qroute values - --every-visit --format json'))
def values_command(
    trips_log: str = typer.Argument(..., metavar="TRIPS", help="A trip log, CSV trip,location,reward ('-' for stdin)."),
    first_visit: bool = typer.Option(True, "--first-visit/--every-visit", help="Average the return after each location's first visit per trip, or after every visit."),
    gamma: float = typer.Option(1.0, help="Discount of the returns, in [0, 1]."),
    fmt: Optional[TableFormat] = typer.Option(None, "--format", help="Output format. [default: table on a terminal, else csv]", show_default=False),
) -> None:
    """Monte Carlo prediction: each location's value from logged trips."""
    from qroute import formats
    from qroute.montecarlo import monte_carlo_values, read_trip_log

    streams = Streams.current()
    if not 0.0 <= gamma <= 1.0:
        raise OptionError(f"--gamma must be in [0, 1], got {gamma:g}")
    label = "stdin" if trips_log == "-" else trips_log
    values = monte_carlo_values(read_trip_log(_read_text(trips_log), label), gamma, first_visit)
    overflowed = [v.location for v in values if not math.isfinite(v.value)]
    if overflowed:
        streams.warn(f"the returns of {len(overflowed):,} locations (first: {shown(overflowed[0])}) overflow a float64; they are written as empty (null in JSON)")
    fmt = _table_format(streams, fmt)
    if fmt is TableFormat.table:
        from rich.table import Table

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


# ----------------------------------------------------------------------------------------------
# fleet, check-fleet (issue 17): the bodies are in qroute.fleet.command


class FleetFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"
    result = "result"


class CheckFormat(str, Enum):
    text = "text"
    json = "json"


@app.command("fleet", epilog=_examples('qroute fleet robots.txt', "printf 'L9 L1\\nL1 L9\\nL3 L7\\n' | qroute fleet -",
                                       'qroute fleet --scenario random-32-32-10.scen --agents 100 --format result',
                                       'qroute fleet robots.csv --time-limit 30 --seed 7 --format json --output plan.json'))
def fleet_command(
    robots: Optional[str] = typer.Argument(None, metavar="[ROBOTS]", help="START GOAL lines (csv/tsv with start, goal and an optional robot column; JSON lines); '-' for stdin.", show_default=False),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Instead: the robots of this MovingAI .scen file (its first --agents lines).", show_default=False),
    agents: Optional[int] = typer.Option(None, "--agents", help="With --scenario: the first N lines are the robots. [default: every line]", show_default=False),
    model: Optional[Path] = ModelOption,
    fmt: FleetFormat = typer.Option(FleetFormat.text, "--format", help="Output: text, json, csv (robot,t,location) or result (the LaCAM/PIBT result file, grids)."),
    time_limit: float = typer.Option(10.0, "--time-limit", help="Seconds to plan and improve, in (0, 3600]."),
    seed: int = typer.Option(0, help="Seed of the planner's random generator; the same input and seed give the same plan."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write the plan to this file (atomically) instead of stdout.", show_default=False),
    image: Optional[Path] = typer.Option(None, "--image", help="Draw the plan: .gif animates it (one frame per step), .png/.svg draws every path (needs the plot extra).", show_default=False),
) -> None:
    """Plan collision-free routes for a fleet of robots at once (LaCAM* with PIBT, guided by the model)."""
    from qroute.fleet.command import fleet

    fleet(Streams.current(), robots, scenario, agents, _model_path(model), fmt.value, time_limit, seed, output, image)


@app.command("check-fleet", epilog=_examples('qroute check-fleet plan.json', 'qroute fleet robots.txt --format csv | qroute check-fleet - --robots robots.txt',
                                             'qroute check-fleet other-solver.txt --scenario random-32-32-10.scen --agents 100'))
def check_fleet_command(
    plan: str = typer.Argument(..., metavar="PLAN", help="A plan: qroute's json or csv, or a LaCAM/PIBT result file; '-' for stdin."),
    model: Optional[Path] = ModelOption,
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="The robots' starts and goals from this MovingAI .scen file.", show_default=False),
    agents: Optional[int] = typer.Option(None, "--agents", help="With --scenario: its first N lines. [default: as many as the plan has robots]", show_default=False),
    robots: Optional[str] = typer.Option(None, "--robots", help="The robots' starts and goals from this START GOAL file.", show_default=False),
    fmt: CheckFormat = typer.Option(CheckFormat.text, "--format", help="Report: text or json."),
) -> None:
    """Check a fleet plan against the rules; name every violation; exit 1 if there is one."""
    from qroute.fleet.command import check_fleet

    check_fleet(Streams.current(), plan, _model_path(model), scenario, agents, robots, fmt.value)


def main() -> None:
    app()
