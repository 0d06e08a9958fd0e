"""Pictures of a fleet plan (the plot extra): ``.png``/``.svg`` draws every robot's path over the
floor; ``.gif`` animates the plan, one frame per time step, robots as coloured dots, goals as
squares of the same colour. Grids are drawn cell by cell; graph layouts need ``positions``.

The GIF is written by matplotlib's PillowWriter (pillow comes with matplotlib); it is written to a
temporary file beside the target and renamed over it."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from qroute.errors import OptionError, StorageError, shown
from qroute.output.pictures.files import PATH_LIMIT

MAX_FRAMES = 2_000
SIZE = 720  # pixels of the longer side


def check_fleet_image(path: Path, inputs: Iterable[tuple[str, Any]] = ()) -> Path:
    """Refuse, before any planning, an image qroute cannot write: what ``output.writing`` refuses
    (``inputs``: the run's other files), the format, the folder, matplotlib and pillow."""
    from qroute.output.pictures.files import check_image_path, need_matplotlib
    from qroute.output.writing import check_output

    path = Path(path)
    if path.suffix.lower() not in (".gif", ".png", ".svg"):
        raise OptionError(
            f"--image {shown(str(path), PATH_LIMIT)}: the picture's format is told by its extension, .gif (animated), .png or .svg"
        )
    if path.suffix.lower() != ".gif":
        return check_image_path(path, "--image", inputs)
    check_output(path, "--image", inputs, name="a file name ending in .gif, .png or .svg")
    need_matplotlib("--image needs matplotlib: pip install 'qroute[plot]'")
    try:
        import PIL  # noqa: F401
    except ImportError:
        raise OptionError("--image FILE.gif needs pillow (which matplotlib installs): pip install pillow") from None
    return path


def _coordinates(layout) -> np.ndarray:
    """(N, 2) x, y of every location for drawing (y downward on grids, as the map reads)."""
    if layout.grid is not None:
        cells = layout.grid.location_cell
        return np.stack([cells[:, 1], cells[:, 0]], axis=1).astype(np.float64)
    positions = layout.spec.get("positions")
    if not positions:
        raise OptionError(f"--image: layout {shown(layout.name)} lists its locations without 'positions' to draw them at")
    xy = np.array([positions[name] for name in layout.spec["locations"]], dtype=np.float64)
    xy[:, 1] = xy[:, 1].max() - xy[:, 1]  # y upward in the layout file
    return xy


def _floor(ax, layout, xy: np.ndarray) -> None:
    if layout.grid is not None:
        blocked = layout.grid.cell_location < 0
        ax.imshow(np.where(blocked, 0.25, 0.97), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    else:
        for s, t in zip(layout.sources.tolist(), layout.targets.tolist()):
            ax.plot(*xy[[s, t]].T, color="0.8", linewidth=1, zorder=0)
        ax.scatter(xy[:, 0], xy[:, 1], s=60, color="0.9", edgecolors="0.6", zorder=1)
        for name, (x, y) in zip(layout.names, xy):
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_aspect("equal")
    if layout.grid is None:
        pad = 0.5
        ax.set_xlim(xy[:, 0].min() - pad, xy[:, 0].max() + pad)
        ax.set_ylim(xy[:, 1].max() + pad, xy[:, 1].min() - pad)


def draw_fleet(path: Path, record) -> Path:
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    layout = record.layout
    xy = _coordinates(layout)
    plan = np.asarray(record.plan)
    robots = plan.shape[1]
    colours = colormaps["hsv"](np.linspace(0, 1, robots, endpoint=False) if robots else [])
    width, height = (
        (layout.grid.shape[1], layout.grid.shape[0]) if layout.grid is not None else (np.ptp(xy[:, 0]) + 1, np.ptp(xy[:, 1]) + 1)
    )
    scale = SIZE / max(width, height)
    fig = Figure(figsize=(max(2.0, width * scale / 100), max(2.0, height * scale / 100)), dpi=100, facecolor="white")
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.96))
    _floor(ax, layout, xy)
    goal_xy = xy[record.goals]
    dot = max(4.0, min(80.0, (scale * 0.6) ** 2))
    ax.scatter(goal_xy[:, 0], goal_xy[:, 1], s=dot, marker="s", facecolors="none", edgecolors=colours, linewidths=1.2, zorder=3)  # type: ignore[arg-type]  # matplotlib's stubs take no (R, 4) colour array
    if path.suffix.lower() != ".gif":
        from qroute.output.pictures.files import save

        jitter = np.linspace(-0.2, 0.2, robots) if robots > 1 else np.zeros(robots)
        for i in range(robots):
            steps = xy[plan[:, i]] + jitter[i] * 0.3
            ax.plot(steps[:, 0], steps[:, 1], color=colours[i], linewidth=1.2, alpha=0.8, zorder=2)
        ax.scatter(xy[record.starts][:, 0], xy[record.starts][:, 1], s=dot, color=colours, zorder=4)
        save(fig, path)
        return path
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = min(len(plan), MAX_FRAMES)
    dots = ax.scatter(xy[plan[0]][:, 0], xy[plan[0]][:, 1], s=dot, color=colours, zorder=4)
    label = ax.text(
        0.01,
        0.99,
        "t=0",
        transform=ax.transAxes,
        va="top",
        ha="left",
        fontsize=9,
        bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
    )

    def frame(t: int):
        dots.set_offsets(xy[plan[t]])
        label.set_text(f"t={t}")
        return dots, label

    animation = FuncAnimation(fig, frame, frames=frames, blit=False)
    import tempfile

    folder = path.parent if str(path.parent) else Path(".")
    fd, temp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".gif")
    os.close(fd)
    try:
        from qroute.model.location import kept_mode

        animation.save(temp, writer=PillowWriter(fps=4))
        os.chmod(temp, kept_mode(path))
        os.replace(temp, path)
    except OSError as exc:
        raise StorageError(f"cannot write the picture {shown(str(path), PATH_LIMIT)}: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(temp):
            os.unlink(temp)
    return path
