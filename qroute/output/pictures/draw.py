"""Pictures to keep and share: grid maps with values, routes, policies and visits; graph layouts;
learning curves. PNG or SVG, by the file's extension.

matplotlib is an optional extra (``pip install 'qroute[plot]'``) and is imported only inside the
functions here, never when qroute is imported; pictures are drawn on a bare ``Figure`` and saved
with the Agg (PNG) or SVG canvas, so no window ever opens. Without matplotlib every function
raises ``OptionError`` with one line naming the extra.

**One call per command** (what the CLI calls; each returns a ``Picture``):

- ``check_image_path(path, option)``: refuse, before any work, a file that is not ``.png``/``.svg``
  or a missing matplotlib (``option`` names the CLI option in the message).
- ``draw_route(path, model, route, positions=None)``: ``route --map --image`` (a ``routes.Route``).
- ``draw_policy(path, model, goal, positions=None)``: ``show-policy --image``: on a grid the value
  heat map with the greedy move of every cell as an arrow; on a graph the greedy moves highlighted.
- ``draw_values(path, model, goal, positions=None)``: ``show-values --image``: the heat map.
- ``draw_trips(path, model, trips, start, goal, positions=None)``: ``simulate --image``: how often
  the robots were in each cell over all trips (``montecarlo.Trips``), log scale.
- ``draw_curve(path, model)``: ``train --curve``: the model's training history.

``positions`` maps location names to (x, y) for graph layouts (see ``qroute.output.pictures.graphlayout``); grids
ignore it. When not given, the layout spec's ``positions`` is used if it has one.

**The drawing functions** take plain arrays: ``grid_image`` (``qroute.output.pictures.gridimage``: one block
of pixels per cell, placed exactly where ``Picture.map_box`` says; policy arrows up to
``ARROW_LIMIT`` x ``ARROW_LIMIT`` cells, left out above with a note), ``graph_image``
(``qroute.output.pictures.graphimage``: one arrow per allowed move, SVG groups ``move-S-T`` and ``label-S``),
``learning_curve`` (here). The colours are fixed: ``qroute.output.palette``. Writing files, the PNG/SVG
choice and the missing-matplotlib error: ``qroute.output.pictures.files``.

Every function returns a ``Picture``: the path, the size in pixels, for grids the block size and
the map's box, and ``notes`` (one line each) on what was left out, for the CLI to show.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from qroute.errors import OptionError
from qroute.output.pictures.files import IMAGE_FORMATS, PAD, Picture, check_image_path, new_figure, prepare, save
from qroute.output.pictures.graphimage import GRAPH_ARROW_LIMIT, LABEL_LIMIT, graph_image
from qroute.output.pictures.gridimage import ARROW_LIMIT, MAP_PIXELS, MAX_BLOCK, RING_BLOCK, block_size, grid_image

if TYPE_CHECKING:
    from qroute.checking.montecarlo import Trips
    from qroute.layouts.layout import Layout
    from qroute.model.trained import Model
    from qroute.routing.routes import Route

__all__ = [
    "ARROW_LIMIT",
    "GRAPH_ARROW_LIMIT",
    "IMAGE_FORMATS",
    "LABEL_LIMIT",
    "MAP_PIXELS",
    "MAX_BLOCK",
    "RING_BLOCK",
    "Picture",
    "block_size",
    "check_image_path",
    "draw_curve",
    "draw_policy",
    "draw_route",
    "draw_trips",
    "draw_values",
    "graph_image",
    "grid_image",
    "learning_curve",
]


# ----------------------------------------------------------------------------------------------
# One call per command


def draw_route(path, model: Model, route: Route, positions: Mapping[str, Sequence[float]] | None = None) -> Picture:
    layout = model.layout
    title = f"{layout.name}: route {_name(layout, route.start)} to {_name(layout, route.goal)}, {route.hops} moves"
    if layout.grid is not None:
        return grid_image(path, layout, route=route.stops, via=route.via, goal=route.goal, title=title)
    return graph_image(
        path, layout, positions=_positions(layout, positions), route=route.stops, via=route.via, goal=route.goal, title=title
    )


def draw_policy(path, model: Model, goal: int, positions: Mapping[str, Sequence[float]] | None = None) -> Picture:
    from qroute.model.trained import location_values
    from qroute.output.pictures.data import layout_hazards, policy_next_hops

    layout = model.layout
    next_hops = policy_next_hops(model, goal)
    title = f"{layout.name}: best move toward {_name(layout, goal)}"
    if layout.grid is not None:
        return grid_image(
            path,
            layout,
            values=location_values(model, goal),
            next_hops=next_hops,
            goal=goal,
            hazards=layout_hazards(layout),
            title=title,
            value_label=f"value V(s) for goal {_name(layout, goal)}",
        )
    return graph_image(path, layout, positions=_positions(layout, positions), next_hops=next_hops, goal=goal, title=title)


def draw_values(path, model: Model, goal: int, positions: Mapping[str, Sequence[float]] | None = None) -> Picture:
    from qroute.model.trained import location_values
    from qroute.output.pictures.data import layout_hazards

    layout = model.layout
    values = location_values(model, goal)
    title = f"{layout.name}: values for goal {_name(layout, goal)}"
    label = f"value V(s) for goal {_name(layout, goal)}"
    if layout.grid is not None:
        return grid_image(path, layout, values=values, goal=goal, hazards=layout_hazards(layout), title=title, value_label=label)
    return graph_image(path, layout, positions=_positions(layout, positions), values=values, goal=goal, title=title, value_label=label)


def draw_trips(path, model: Model, trips: Trips, start: int, goal: int, positions: Mapping[str, Sequence[float]] | None = None) -> Picture:
    from qroute.output.pictures.data import layout_hazards, visit_counts

    layout = model.layout
    counts = visit_counts(layout, trips, goal)
    title = f"{layout.name}: {trips.stats.trips:,} trips {_name(layout, start)} to {_name(layout, goal)}, slip {model.slip:g}"
    if layout.grid is not None:
        return grid_image(path, layout, density=counts, start=start, goal=goal, hazards=layout_hazards(layout), title=title)
    return graph_image(
        path, layout, positions=_positions(layout, positions), density=counts, route=None, start=start, goal=goal, title=title
    )


def draw_curve(path, model: Model) -> Picture:
    history = model.training.get("history") or []
    method = model.options.get("method", "")
    slip = f", slip {model.slip:g}" if model.slip > 0 else ""
    return learning_curve(
        path,
        history,
        title=f"{model.layout.name}: learning curve ({method}{slip}, {model.training.get('episodes', '?')} episodes)",
        curve=model.training.get("curve"),
    )


def _positions(layout: Layout, positions):
    if positions:
        return positions
    given = layout.spec.get("positions") if isinstance(layout.spec, dict) else None
    return given if isinstance(given, dict) and given else None


def _name(layout: Layout, location: int) -> str:
    """A location's station name if it has one (``Packing`` rather than ``r0c11``), else its name."""
    stations = [station for station, at in layout.stations.items() if at == location]
    name = stations[0] if stations else layout.names[location]
    return name if len(name) <= 30 else name[:29] + "…"


# ----------------------------------------------------------------------------------------------
# Learning curves


def learning_curve(
    path, history: Sequence[Mapping[str, Any] | Any], *, title: str | None = None, curve: Mapping[str, Any] | None = None
) -> Picture:
    """Per chunk of episodes (``first``, ``last``, ``td_error``, ``policy_changed``, optional
    ``optimal_share``) and, when given, the training's ``curve`` record (``qroute.learning.curve``).

    Top: the largest TD error on a log scale with plain tick labels: with a curve, of learned
    values and relative to the reference episode (the first real update, 1 there); without, the
    chunks' own (a model trained before curves were recorded). A point with no TD error at all is
    marked at the bottom. Bottom, in %: the greedy moves that changed per chunk, the pairs good by
    check's yardstick at every point (the legend says which pairs: every trained pair, or a
    sample), and for trainings from the floor value the values still at the floor. Every label is
    inside the picture (constrained layout)."""
    from qroute.output.pictures.data import curve_series

    path = prepare(path)
    chunks = [_chunk(c) for c in history]
    if not chunks:
        raise OptionError(
            "this model's training has no history to draw (value iteration solves a layout without learning it); "
            "train with --method q-learning or sarsa"
        )
    series = curve_series({"curve": curve, "history": chunks}) if curve is not None else None
    chunk_ends = np.array([c["last"] for c in chunks], dtype=np.float64)
    changed = 100.0 * np.array([c["policy_changed"] for c in chunks], dtype=np.float64)
    fig_w, fig_h = 800, 600
    fig = new_figure(fig_w, fig_h)
    fig.set_layout_engine("constrained", h_pad=PAD / 100, w_pad=PAD / 100)
    top, bottom = fig.subplots(2, 1, sharex=True)
    if title:
        fig.suptitle(title, fontsize=11, gid="title")
    if series is not None:
        episodes, td = series["episodes"], series["td"]
        reference = series["reference"]
        td_label = "largest TD error of learned values"
        top.set_ylabel(f"TD error (relative to episode {reference})" if reference is not None else "TD error")
    else:
        episodes = chunk_ends
        td = np.array([c["td_error"] for c in chunks], dtype=np.float64)
        reference = None
        td_label = "largest TD error in the chunk"
        top.set_ylabel("largest |TD error|")
    _td_axis(top, episodes, td, td_label)
    if series is not None and reference is None:
        top.text(
            0.5,
            0.5,
            "no learned value had a TD error: each was exact at its first update\n"
            "from the floor value (no route known); below, the values still at it",
            transform=top.transAxes,
            ha="center",
            va="center",
            fontsize=9,
            color="#555555",
            gid="td-note",
        )
        top.set_yticks([])
        top.minorticks_off()
    _line(bottom, chunk_ends, changed, "o", "#c0392b", "greedy moves that changed in the chunk", "policy-changed")
    if series is not None:
        if len(series["shares"]):
            _line(bottom, series["share_episodes"], series["shares"], "s", "#2e7d32", series["share_label"], "optimal-share")
        if series["unlearned"] is not None and series["unlearned"].max(initial=0.0) > 0:
            _line(bottom, series["unlearned_episodes"], series["unlearned"], "^", "#7f7f7f", "values still at the floor value", "unlearned")
    else:
        shares = np.array([np.nan if c.get("optimal_share") is None else 100.0 * float(c["optimal_share"]) for c in chunks])  # type: ignore[arg-type]
        if not np.isnan(shares).all():
            _line(bottom, chunk_ends, shares, "s", "#2e7d32", "pairs already on an optimal route", "optimal-share")
    bottom.set_ylim(-3, 103)
    bottom.set_ylabel("share (%)")
    bottom.set_xlabel("episodes")
    bottom.grid(True, color="#e0e0e0", lw=0.6)
    bottom.legend(loc="best", fontsize=9, frameon=False)
    last = max(float(chunk_ends.max()), float(episodes.max(initial=0.0)), 1.0)
    bottom.set_xlim(0, last * 1.02)
    save(fig, path)
    return Picture(path, fig_w, fig_h)


def _line(axes, x, y, marker: str, colour: str, label: str, gid: str) -> None:
    axes.plot(x, y, marker=marker, markersize=3.5, color=colour, lw=1.4, label=label, gid=gid)


def _td_axis(axes, episodes: np.ndarray, td: np.ndarray, label: str) -> None:
    """TD errors on a log axis spanning whole decades, ticks labelled as plain numbers (1, 0.01,
    1e-05), no offset text; points with no error at all as markers along the bottom."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    positive = td > 0
    axes.set_yscale("log")
    if positive.any():
        _line(axes, episodes[positive], td[positive], "o", "#1f4e9c", label, "td-error")
        low = 10.0 ** np.floor(np.log10(float(td[positive].min())))
        high = 10.0 ** np.ceil(np.log10(float(td[positive].max())))
        if high <= low * 10:  # at least two decades, so that major ticks are drawn
            high = low * 100
        floor = low / 3
        axes.set_ylim(floor / 2, high * 1.5)
    else:
        floor = 1e-6
        axes.set_ylim(floor / 3, 1.0)
    if (~positive).any():
        axes.plot(
            episodes[~positive],
            np.full(int((~positive).sum()), floor),
            ls="",
            marker="v",
            color="#1f4e9c",
            markersize=6,
            label="TD error exactly 0",
            gid="td-error-zero",
        )
    axes.yaxis.set_major_locator(LogLocator(base=10, numticks=8))
    axes.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axes.yaxis.set_minor_formatter(NullFormatter())
    axes.grid(True, which="major", color="#e0e0e0", lw=0.6)
    if positive.any() or (~positive).any():
        axes.legend(loc="upper right", fontsize=9, frameon=False)
    axes.tick_params(labelbottom=False)


def _chunk(chunk: Mapping[str, Any] | Any) -> dict[str, float | None]:
    if not isinstance(chunk, Mapping):
        chunk = vars(chunk)
    try:
        result: dict[str, float | None] = {key: float(chunk[key]) for key in ("first", "last", "td_error", "policy_changed")}
    except (KeyError, TypeError, ValueError):
        raise OptionError(
            "the model's training history is damaged (a chunk lacks first, last, td_error or policy_changed); train it again"
        ) from None
    share = chunk.get("optimal_share")
    result["optimal_share"] = None if share is None else float(share)
    return result
