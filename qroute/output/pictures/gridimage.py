"""Grid pictures: one square block of pixels per cell, walls dark, a value heat map or the visits
of simulated trips, policy arrows, the route with its start, goal and via stops.

The map is a raster put on the figure pixel for pixel (``figimage``), so cell (r, c) covers
exactly ``block`` x ``block`` pixels at the place ``Picture.map_box`` gives, whatever the map's
size: ``block_size`` fits the longer side into ``MAP_PIXELS`` (1 to ``MAX_BLOCK`` pixels a cell;
a 512 x 512 map gets 2). Colours: ``qroute.output.palette``. Vector parts (arrows, rings, the colour bar,
the legend) are drawn over it on axes aligned with the raster.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from qroute.errors import OptionError, shown
from qroute.output import palette
from qroute.output.pictures.files import DPI, PAD, Picture, colour_bar, colour_bytes, new_figure, prepare, save, value_range

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout

ARROW_LIMIT = 64  # policy arrows on grids of at most this many rows and columns
MAP_PIXELS = 1024  # the longer side of a grid map is drawn at most this many pixels ...
MAX_BLOCK = 32  # ... with at most this many pixels per cell
RING_BLOCK = 8  # maps drawn with smaller blocks get rings around start, goal and via stops
MIN_WIDTH = 560  # pixels: room for the legend under a small map


def block_size(height: int, width: int) -> int:
    """Pixels per cell: the largest block that keeps the longer side within MAP_PIXELS (1 to MAX_BLOCK)."""
    return max(1, min(MAX_BLOCK, MAP_PIXELS // max(height, width, 1)))


def grid_image(
    path,
    layout: Layout,
    *,
    values: np.ndarray | None = None,
    density: np.ndarray | None = None,
    route: Sequence[int] | None = None,
    via: Iterable[int] = (),
    next_hops: np.ndarray | None = None,
    start: int | None = None,
    goal: int | None = None,
    hazards: Iterable[int] | Mapping[int, float] = (),
    title: str | None = None,
    value_label: str = "value",
    block: int | None = None,
) -> Picture:
    """Draw a grid layout. Arrays are per location, (N,):

    ``values`` floats (NaN: no value, drawn in the no-value colour; the goal and hazards do not
    stretch the colour range); ``density`` visit counts (log scale; 0: never visited);
    ``next_hops`` the next location of every location's move (-1: none), drawn as arrows up to
    ``ARROW_LIMIT`` x ``ARROW_LIMIT`` cells; ``route`` the stops in order (its first is the
    start, its last the goal); ``start`` and ``goal`` mark those cells when there is no route.
    At most one of ``values`` and ``density``.

    With a colour layer (values or visits), route cells are a square in the middle half of
    their block, so the layer shows around them; otherwise the whole block. Start, goal, via
    stops and hazards fill their block; with blocks under ``RING_BLOCK`` pixels a ring in the
    marker's colour around the start, goal and via stops (outside their cells) makes them easy
    to find."""
    path = prepare(path)
    if layout.grid is None:
        raise OptionError(f"layout {shown(layout.name)} is a list of locations, not a grid; draw it with graph_image")
    if values is not None and density is not None:
        raise ValueError("grid_image draws values or density, not both")
    height, width = layout.grid.shape
    block = block or block_size(height, width)
    route_ids = np.array(list(route) if route is not None else [], dtype=np.int64)
    goal = int(route_ids[-1]) if goal is None and len(route_ids) else goal
    start = int(route_ids[0]) if len(route_ids) else start
    marked = (
        (np.array(sorted(int(h) for h in hazards), dtype=np.int64), palette.HAZARD, "hazard"),
        (np.array(list(via), dtype=np.int64), palette.VIA, "via stop"),
        (_ids(start), palette.START, "start"),
        (_ids(goal), palette.GOAL, "goal"),
    )
    colours, legend, layer = _layer_colours(layout, values, density, marked, value_label)
    if (layout.grid.cell_location < 0).any():
        legend.insert(0, ("wall", palette.WALL))
    inner = route_ids[1:-1]
    route_squares = np.zeros(layout.size, dtype=bool)
    if len(inner):
        if layer is not None and block >= 4:
            route_squares[inner] = True
        else:
            colours[inner] = palette.rgb(palette.ROUTE)
        legend.append(("route", palette.ROUTE))
    for ids, colour, marker in marked:  # in this order: the goal shows even where a via stop is
        if len(ids):
            colours[ids] = palette.rgb(colour)
            route_squares[ids] = False
            legend.append((marker, colour))
    raster = _raster(layout, colours, route_squares, block)

    notes = []
    arrows = next_hops is not None and max(height, width) <= ARROW_LIMIT
    if next_hops is not None and not arrows:
        notes.append(
            f"policy arrows are drawn on maps up to {ARROW_LIMIT} x {ARROW_LIMIT} cells; "
            f"this map is {height} x {width}, so they are left out"
        )
    rings = [(ids, colour) for ids, colour, _ in marked[1:] if len(ids)] if block < RING_BLOCK else []

    map_w, map_h = width * block, height * block
    fig_w = max(map_w, MIN_WIDTH) + 2 * PAD
    title_h = 28 if title else 0
    bar_h = 56 if layer is not None else 0
    columns = max(1, min(len(legend), (fig_w - 2 * PAD) // 105))
    legend_h = 22 * math.ceil(len(legend) / columns) + 8 if legend else 0
    fig_h = PAD + title_h + map_h + PAD + bar_h + legend_h + PAD
    left, top = (fig_w - map_w) // 2, PAD + title_h
    fig = new_figure(fig_w, fig_h)
    fig.figimage(raster, xo=left, yo=fig_h - top - map_h, origin="upper")
    if title:
        fig.text(0.5, 1 - (PAD + title_h / 2) / fig_h, title, ha="center", va="center", fontsize=11, gid="title")
    if arrows or rings:
        ax = fig.add_axes((left / fig_w, (fig_h - top - map_h) / fig_h, map_w / fig_w, map_h / fig_h))
        ax.set_xlim(-0.5, width - 0.5)
        ax.set_ylim(height - 0.5, -0.5)  # rows downward: axes coordinates are (column, row)
        ax.set_axis_off()
        ax.set_zorder(1)  # above the raster
        if arrows:
            _policy_arrows(ax, layout, np.asarray(next_hops), block)
        for ids, colour in rings:
            where = layout.grid.location_cell[ids]
            diameter = (block + 14) * 72.0 / DPI  # points: the ring's inner edge stays clear of the cell
            ax.scatter(where[:, 1], where[:, 0], s=diameter**2, facecolors="none", edgecolors=colour, linewidths=2.0, gid="marker-rings")
    if layer is not None:
        bar_w = min(max(map_w, 360), fig_w - 6 * PAD)
        colour_bar(fig, *layer, ((fig_w - bar_w) // 2, top + map_h + PAD, bar_w, 14), (fig_w, fig_h))
    if legend:
        from matplotlib.patches import Patch

        handles = [Patch(facecolor=colour, edgecolor="#606060", label=label) for label, colour in legend]
        fig.legend(
            handles=handles,
            loc="lower center",
            ncols=columns,
            frameon=False,
            fontsize=9,
            bbox_to_anchor=(0.5, PAD / fig_h),
            handlelength=1.2,
            handleheight=1.0,
            columnspacing=1.4,
        )
    save(fig, path)
    return Picture(path, fig_w, fig_h, block, (left, top, map_w, map_h), tuple(notes))


def _ids(location: int | None) -> np.ndarray:
    return np.array([] if location is None else [location], dtype=np.int64)


def _layer_colours(
    layout: Layout, values, density, marked, value_label: str
) -> tuple[np.ndarray, list[tuple[str, str]], tuple[Any, Any, str] | None]:
    """Every location's colour (N, 3) uint8 from the values or visits (floor colour without
    either), the legend entries this adds, and (norm, colormap, label) for the colour bar."""
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    n = layout.size
    colours = np.tile(np.array(palette.rgb(palette.FLOOR), dtype=np.uint8), (n, 1))
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        shaded = np.isfinite(values)
        excluded = np.zeros(n, dtype=bool)  # marked cells do not stretch the colour range
        for ids, _, marker in marked:
            if marker in ("hazard", "goal"):
                excluded[ids] = True
        norm = Normalize(*value_range(values[shaded & ~excluded]))
        cmap = colormaps[palette.VALUE_COLORMAP]
        colours[shaded] = colour_bytes(cmap(norm(values[shaded])))
        colours[~shaded] = palette.rgb(palette.NO_VALUE)
        legend = [("cannot reach the goal", palette.NO_VALUE)] if (~shaded & ~excluded).any() else []
        return colours, legend, (norm, cmap, value_label)
    if density is not None:
        density = np.asarray(density, dtype=np.float64)
        visited = density > 0
        cmap = colormaps[palette.VISITS_COLORMAP]
        norm = LogNorm(1.0, max(float(density.max(initial=1.0)), 1.0 + 1e-9))
        colours[visited] = colour_bytes(cmap(norm(density[visited])))
        return colours, [("never visited", palette.FLOOR)], (norm, cmap, "visits over all trips (log scale)")
    return colours, [], None


def _raster(layout: Layout, colours: np.ndarray, route_squares: np.ndarray, block: int) -> np.ndarray:
    """The map as (height x block, width x block, 3) uint8 pixels: each cell a block of its
    location's colour (walls dark), ``route_squares`` cells with a route square in the middle."""
    assert layout.grid is not None  # grid_image refused a layout without a grid
    cells = layout.grid.cell_location
    floor = cells >= 0
    picture = np.where(floor[:, :, None], colours[np.maximum(cells, 0)], np.array(palette.rgb(palette.WALL), dtype=np.uint8))
    raster = np.repeat(np.repeat(picture, block, axis=0), block, axis=1)
    if route_squares.any():
        middle = np.zeros((block, block), dtype=bool)
        quarter = block // 4
        middle[quarter : block - quarter, quarter : block - quarter] = True
        squares = floor & route_squares[np.maximum(cells, 0)]
        raster[np.kron(squares, middle).astype(bool)] = palette.rgb(palette.ROUTE)
    return raster


def _policy_arrows(ax, layout: Layout, next_hops: np.ndarray, block: int) -> None:
    """One white, black-edged arrow per cell with a move, centred in the cell, 0.6 cells long."""
    assert layout.grid is not None  # grid_image refused a layout without a grid
    cells = layout.grid.location_cell
    moving = np.flatnonzero(next_hops >= 0)
    here, there = cells[moving], cells[next_hops[moving]]
    step = (there - here).astype(np.float64)
    ax.quiver(
        here[:, 1],
        here[:, 0],
        step[:, 1],
        step[:, 0],
        angles="xy",
        scale_units="xy",
        scale=1 / 0.6,
        pivot="middle",
        color="white",
        edgecolor="black",
        linewidth=0.4 if block >= 10 else 0.2,
        width=0.12 / layout.grid.shape[1],
        headwidth=3.5,
        headlength=3.5,
        headaxislength=3.0,
        gid="policy-arrows",
    )
