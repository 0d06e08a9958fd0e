"""Options that several commands share, defined once, and the small helpers that read them."""

from __future__ import annotations

from collections.abc import Iterable
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from qroute.errors import OptionError
from qroute.model.location import MODEL_ENV, default_model_path

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout
    from qroute.model.trained import Model
    from qroute.output.pictures.files import Picture
    from qroute.output.terminal import Streams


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


class ReportFormat(str, Enum):
    text = "text"
    json = "json"


class PairsFormat(str, Enum):
    auto = "auto"
    lines = "lines"
    csv = "csv"
    tsv = "tsv"
    json = "json"


def model_help() -> str:
    try:
        resolved = str(default_model_path())
    except RuntimeError:  # no home directory to resolve
        resolved = "~/.local/share/qroute/model.npz"
    return f"Model file. [default: ${MODEL_ENV}, else $XDG_DATA_HOME/qroute/model.npz; here: {resolved}]"


def refresh_model_help(commands: Iterable[Any]) -> None:
    """Every ``--model`` help shows the default path of this run's environment."""
    for command in commands:
        for param in command.params:
            if param.name == "model":
                param.help = model_help()


def complete_location(ctx: typer.Context, incomplete: str) -> list[str]:
    """Shell completion of location names from the model the command would read."""
    try:
        from qroute.model.trained import open_model

        path = ctx.params.get("model") or default_model_path()
        names = open_model(path).layout.names  # no Q-values read
    except Exception:  # completion must never fail loudly
        return []
    return [n for n in names if n.startswith(incomplete)][:500]


ModelOption: Any = typer.Option(None, "--model", help=model_help(), show_default=False)
ShownGoalOption: Any = typer.Option(
    None,
    "--goal",
    help="The goal. [default: the top-priority location, else the first trained goal]",
    autocompletion=complete_location,
    show_default=False,
)
ImageOption: Any = typer.Option(
    None, "--image", help="Also draw it into this PNG or SVG file (needs the plot extra: pip install 'qroute[plot]').", show_default=False
)


def table_format_option(what: str = "table on a terminal, else csv") -> Any:
    return typer.Option(None, "--format", help=f"Output format. [default: {what}]", show_default=False)


def report_format_option() -> Any:
    return typer.Option(ReportFormat.text, "--format", help="Output format.")


def model_path(model: Optional[Path]) -> Path:
    return model if model is not None else default_model_path()


def image_path(image: Optional[Path], option: str = "--image", inputs: Iterable[tuple[str, Any]] = ()) -> Optional[Path]:
    """Refuse, before any work, an image that cannot be written (``output.writing``'s refusals,
    ``inputs`` being the run's other files as (what, path); format, folder, matplotlib)."""
    if image is None:
        return None
    from qroute.output.pictures.files import check_image_path

    return check_image_path(image, option, inputs)


def drew(streams: Streams, picture: Picture) -> None:
    for note in picture.notes:
        streams.warn(note)
    streams.note(f"picture written to {picture.path}")


def table_format(streams: Streams, fmt: Optional[TableFormat]) -> TableFormat:
    if fmt is not None:
        return fmt
    return TableFormat.table if streams.out_is_terminal else TableFormat.csv


def shown_goal(trained: Model, goal: Optional[str]) -> int:
    """The goal a show-* command shows: the one named, else the top-priority trained one, else the first."""
    layout = trained.layout
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is not None and top in set(trained.goals.tolist()):
        return top
    return int(trained.goals[0])


def goal_or_default(layout: Layout, goal: Optional[str]) -> int:
    if goal is not None:
        return layout.index(goal)
    top = layout.top_priority
    if top is None:
        raise OptionError(f"missing GOAL: layout '{layout.name}' sets no priorities, so there is no default destination")
    return top
