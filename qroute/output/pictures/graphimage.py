"""Graph pictures: the locations of a layout that is a list of locations (not a grid) where
``qroute.output.pictures.graphlayout`` places them, labelled with their names, every allowed move an arrow, the
route or the greedy policy highlighted, values or visits as the markers' colours.

SVG structure, for checking and for styling: each move is a group ``move-S-T`` (S and T location
numbers; moves both ways bend apart), each name a group ``label-S`` holding a ``<text>``, the
markers one group ``locations``. Above ``GRAPH_ARROW_LIMIT`` moves they are plain lines (groups
``move-lines``, ``policy-lines``, ``route-lines``), above ``LABEL_LIMIT`` locations unnamed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from qroute.output import palette
from qroute.output.pictures.files import DPI, PAD, Picture, colour_bar, new_figure, prepare, save, value_range

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout

GRAPH_ARROW_LIMIT = 1000  # graphs with more moves get lines instead of arrows
LABEL_LIMIT = 300  # graphs with more locations get no names


def graph_image(
    path,
    layout: Layout,
    *,
    positions: Mapping[str, Sequence[float]] | None = None,
    route: Sequence[int] | None = None,
    via: Iterable[int] = (),
    next_hops: np.ndarray | None = None,
    start: int | None = None,
    goal: int | None = None,
    values: np.ndarray | None = None,
    density: np.ndarray | None = None,
    title: str | None = None,
    value_label: str = "value",
) -> Picture:
    """Draw a graph layout: locations where ``positions`` (name -> (x, y), y upward; else
    ``qroute.output.pictures.graphlayout``'s placement) puts them, each allowed move an arrow; ``route`` (stops in
    order) in the route colour, ``next_hops`` (the greedy next location of every location, -1:
    none) in the policy colour; ``values`` or ``density`` (per location) as the markers' colours;
    ``start`` and ``goal`` mark those locations when there is no route."""
    path = prepare(path)
    from matplotlib.lines import Line2D

    from qroute.output.pictures.graphlayout import graph_positions

    n = layout.size
    points = graph_positions(layout, positions)
    stops = [int(s) for s in route] if route is not None else []
    start = stops[0] if stops else start
    goal = stops[-1] if stops and goal is None else goal
    route_moves = set(zip(stops, stops[1:]))
    policy_moves = set()
    if next_hops is not None:
        policy_moves = {(s, int(t)) for s, t in enumerate(np.asarray(next_hops).tolist()) if t >= 0}
    face, layer = _marker_faces(layout, values, density, goal, value_label)

    side = int(min(1600, max(520, 200 + 130 * math.sqrt(n))))
    title_h = 28 if title else 0
    bar_h = 56 if layer is not None else 0
    fig_w, fig_h = side, PAD + title_h + side + bar_h + 30 + PAD
    fig = new_figure(fig_w, fig_h)
    ax = fig.add_axes((PAD / fig_w, 1 - (PAD + title_h + side) / fig_h, (side - 2 * PAD) / fig_w, side / fig_h))
    ax.set_xlim(-0.08, 1.08)
    ax.set_ylim(-0.08, 1.08)
    ax.set_aspect("equal")
    ax.set_axis_off()
    if title:
        fig.text(0.5, 1 - (PAD + title_h / 2) / fig_h, title, ha="center", va="center", fontsize=11, gid="title")
    marker_pt = float(np.clip(0.25 * side / math.sqrt(max(n, 1)), 5.0, 34.0)) * 72.0 / DPI  # diameter
    notes = _draw_moves(ax, layout, points, route_moves, policy_moves, marker_pt)

    legend = [Line2D([], [], color=MOVE_COLOUR, lw=1.1, label="allowed move")]
    if route_moves:
        legend.append(Line2D([], [], color=palette.ROUTE, lw=3.0, label="route"))
    if policy_moves:
        legend.append(Line2D([], [], color=palette.POLICY, lw=2.2, label="best move"))
    for ids, colour, marker in (
        (list(via), palette.VIA, "via stop"),
        ([] if start is None else [start], palette.START, "start"),
        ([] if goal is None else [goal], palette.GOAL, "goal"),
    ):
        if ids:
            face[ids] = np.array(palette.rgb(colour)) / 255.0
            legend.append(Line2D([], [], marker="o", ls="", markerfacecolor=colour, markeredgecolor="#404040", markersize=9, label=marker))
    ax.scatter(points[:, 0], points[:, 1], s=marker_pt**2, c=face, edgecolors="#404040", linewidths=0.8, zorder=4, gid="locations")
    if n <= LABEL_LIMIT:
        size = float(np.clip(marker_pt * 0.42, 5.0, 10.0))
        for i, name in enumerate(layout.names):
            red, green, blue = face[i] * 255.0
            ax.text(
                points[i, 0],
                points[i, 1],
                name if len(name) <= 20 else name[:19] + "…",
                ha="center",
                va="center",
                fontsize=size,
                color=palette.readable_text_colour(red, green, blue),
                zorder=5,
                gid=f"label-{i}",
            )
    else:
        notes.append(f"location names are written up to {LABEL_LIMIT:,} locations; this layout has {n:,}")
    if layer is not None:
        colour_bar(fig, *layer, (3 * PAD, PAD + title_h + side + 8, fig_w - 6 * PAD, 14), (fig_w, fig_h))
    fig.legend(handles=legend, loc="lower center", ncols=len(legend), frameon=False, fontsize=9, bbox_to_anchor=(0.5, PAD / fig_h))
    save(fig, path)
    return Picture(path, fig_w, fig_h, notes=tuple(notes))


MOVE_COLOUR = "#9e9e9e"
MARKER_COLOUR = "#e8e8e8"
_STYLES = {"move": (MOVE_COLOUR, 1.1, 1), "policy": (palette.POLICY, 2.2, 2), "route": (palette.ROUTE, 3.0, 3)}


def _draw_moves(ax, layout: Layout, points: np.ndarray, route_moves: set, policy_moves: set, marker_pt: float) -> list[str]:
    """Every allowed move: an arrow each (both ways: bent apart), or plain lines above the limit."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import FancyArrowPatch

    moves = list(zip(layout.sources.tolist(), layout.targets.tolist()))
    pairs = set(moves)

    def kind(move) -> str:
        return "route" if move in route_moves else ("policy" if move in policy_moves else "move")

    if layout.move_count <= GRAPH_ARROW_LIMIT:
        for s, t in moves:
            colour, width, z = _STYLES[kind((s, t))]
            bend = 0.12 if (t, s) in pairs else 0.0
            ax.add_patch(
                FancyArrowPatch(
                    tuple(points[s]),
                    tuple(points[t]),
                    arrowstyle="-|>",
                    mutation_scale=8 + 3 * width,
                    connectionstyle=f"arc3,rad={bend}",
                    shrinkA=marker_pt / 2 + 1,
                    shrinkB=marker_pt / 2 + 2,
                    color=colour,
                    linewidth=width,
                    zorder=z,
                    gid=f"move-{s}-{t}",
                )
            )
        return []
    for name, (colour, width, z) in _STYLES.items():
        segments = [(points[s], points[t]) for s, t in moves if kind((s, t)) == name]
        if segments:
            ax.add_collection(LineCollection(segments, colors=colour, linewidths=width * 0.6, zorder=z, gid=f"{name}-lines"))
    return [f"moves are drawn as plain lines above {GRAPH_ARROW_LIMIT:,} moves; this layout has {layout.move_count:,}"]


def _marker_faces(layout: Layout, values, density, goal: int | None, value_label: str) -> tuple[np.ndarray, tuple[Any, Any, str] | None]:
    """Every location's marker colour (N, 3) floats 0..1, and (norm, colormap, label) for the colour bar."""
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    face = np.tile(np.array(palette.rgb(MARKER_COLOUR), dtype=np.float64) / 255.0, (layout.size, 1))
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        shaded = np.isfinite(values)
        ranged = shaded.copy()
        if goal is not None:
            ranged[goal] = False  # the goal is marked: it does not stretch the range
        norm, cmap = Normalize(*value_range(values[ranged])), colormaps[palette.VALUE_COLORMAP]
        face[shaded] = cmap(norm(values[shaded]))[:, :3]
        face[~shaded] = np.array(palette.rgb(palette.NO_VALUE)) / 255.0
        return face, (norm, cmap, value_label)
    if density is not None:
        density = np.asarray(density, dtype=np.float64)
        visited = density > 0
        norm, cmap = LogNorm(1.0, max(float(density.max(initial=1.0)), 1.0 + 1e-9)), colormaps[palette.VISITS_COLORMAP]
        face[visited] = cmap(norm(density[visited]))[:, :3]
        return face, (norm, cmap, "visits over all trips (log scale)")
    return face, None
