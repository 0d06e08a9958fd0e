"""Writing qroute's pictures: PNG or SVG by the file's extension, matplotlib only when drawing.

matplotlib (the optional extra ``pip install 'qroute[plot]'``) is imported inside the functions
here, never when qroute is imported. Figures are bare ``matplotlib.figure.Figure`` objects saved
by the Agg (PNG) or SVG canvas, so no window ever opens. A picture is written to a temporary file
beside the target and renamed over it, so a failed run leaves an old picture whole.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qroute.errors import OptionError, shown

IMAGE_FORMATS = {".png": "png", ".svg": "svg"}
DPI = 100
PAD = 10  # pixels around the figure's parts
PATH_LIMIT = 200  # characters of a file path shown in a message
MISSING = "drawing images needs matplotlib: pip install 'qroute[plot]'"


@dataclass(frozen=True)
class Picture:
    """What was written. Sizes are pixels of the PNG; an SVG has the same layout at 0.72 pt a pixel.

    ``map_box``: (left, top, width, height) of a grid map in pixels from the image's top-left;
    ``block``: pixels per cell; ``notes``: what was left out and why, one line each."""

    path: Path
    width: int
    height: int
    block: int | None = None
    map_box: tuple[int, int, int, int] | None = None
    notes: tuple[str, ...] = ()


def check_image_path(path: str | os.PathLike, option: str = "--image", inputs=()) -> Path:
    """The image path, if qroute can write a picture there; else a one-line OptionError. For the
    CLI to call before any work: what ``qroute.output.writing.check_output`` refuses (``inputs``: the
    run's other files), the extension, the directory, and matplotlib are checked."""
    from qroute.output.writing import check_output

    path = Path(path)
    if path.suffix.lower() not in IMAGE_FORMATS:
        raise OptionError(f"{option} {shown(str(path), PATH_LIMIT)}: the picture's format is told by its extension, .png or .svg")
    check_output(path, option, inputs, name="a file name ending in .png or .svg")
    if path.is_dir():
        raise OptionError(f"{option} {shown(str(path), PATH_LIMIT)}: is a directory; give a file name ending in .png or .svg")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OptionError(f"{option} {shown(str(path), PATH_LIMIT)}: there is no directory {shown(str(folder), PATH_LIMIT)} to write it in")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OptionError(f"{option} {shown(str(path), PATH_LIMIT)}: cannot write in {shown(str(folder), PATH_LIMIT)}: permission denied")
    need_matplotlib(f"{option} needs matplotlib: pip install 'qroute[plot]'")
    return path


def need_matplotlib(message: str = MISSING):
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401 (imported here so a broken install fails here)
    except ImportError:
        raise OptionError(message) from None
    return matplotlib


def new_figure(width: int, height: int):
    from matplotlib.figure import Figure

    return Figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="white")


def save(fig, path: Path) -> None:
    """Write the figure as the path's format, through a temporary file renamed over the target
    (``qroute.output.writing.open_output``: fsynced, the old file's mode kept)."""
    import matplotlib

    from qroute.output.writing import OutputTarget, open_output

    fmt = IMAGE_FORMATS[path.suffix.lower()]
    metadata = {"Date": None} if fmt == "svg" else {"Software": None}
    file = Path(os.path.realpath(path))
    # svg.fonttype none: names stay <text> (searchable, small); a fixed salt: same file each run
    with (
        open_output(OutputTarget("--image", path, file, file.exists()), text=False, what="the picture") as f,
        matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "qroute"}),
    ):
        fig.savefig(f, format=fmt, dpi=DPI, metadata=metadata)


def prepare(path: str | os.PathLike) -> Path:
    path = Path(path)
    if path.suffix.lower() not in IMAGE_FORMATS:
        raise OptionError(f"{shown(str(path), PATH_LIMIT)}: the picture's format is told by its extension, .png or .svg")
    need_matplotlib()
    return path


def value_range(values: np.ndarray) -> tuple[float, float]:
    if not len(values):
        return 0.0, 1.0
    low, high = float(values.min()), float(values.max())
    if low == high:
        return low - 0.5, high + 0.5
    return low, high


def colour_bytes(rgba: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(rgba)[..., :3] * 255.0).astype(np.uint8)


def colour_bar(fig, norm, cmap, label: str, box: tuple[int, int, int, int], size: tuple[int, int]) -> None:
    """A horizontal colour bar with its label, at ``box`` (left, top, width, height in pixels from
    the figure's top-left) of a figure of ``size`` pixels."""
    from matplotlib.cm import ScalarMappable

    left, top, width, height = box
    cax = fig.add_axes((left / size[0], 1 - (top + height) / size[1], width / size[0], height / size[1]))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax, orientation="horizontal")
    bar.set_label(label, fontsize=9)
    cax.tick_params(labelsize=8)
    cax.set_gid("colour-bar")
