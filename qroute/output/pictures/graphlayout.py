"""Where to draw the locations of a graph layout (a list of locations, not a grid): numpy only.

``graph_positions(layout, positions)`` gives every location a point, (N, 2), x to the right and
y upward, scaled into the unit square:

- from ``positions`` (location or station name -> (x, y), e.g. the YAML's ``positions:``), when
  given; every location needs one. Coordinates are a plan's: x to the right, y upward.
- else computed, per connected part of the layout (moves taken both ways): a force-directed
  placement (Fruchterman-Reingold, started from the graph's spectral embedding) for parts of up to
  ``SPRING_LIMIT`` locations, a layered placement above (breadth-first layers from the part's
  first location, top to bottom, each layer ordered by its neighbours in the layer above).
  Parts are placed side by side, largest first.

Nothing is random: the same layout gives the same positions.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from qroute.errors import LayoutError, shown

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout

SPRING_LIMIT = 400
SPRING_ITERATIONS = 300


def graph_positions(layout: Layout, positions: Mapping[str, Sequence[float]] | None = None) -> np.ndarray:
    """(N, 2) float64 positions of the layout's locations in the unit square (see the module docstring)."""
    if positions:
        points = given_positions(layout, positions)
    else:
        points = computed_positions(layout.size, layout.sources, layout.targets)
    return fit_unit_square(points)


def given_positions(layout: Layout, positions: Mapping[str, Sequence[float]]) -> np.ndarray:
    points = np.full((layout.size, 2), np.nan)
    for name, point in positions.items():
        location = layout.index(name)
        try:
            x, y = (float(v) for v in point)
        except (TypeError, ValueError):
            raise LayoutError(f"the position of {shown(name)} must be two numbers [x, y], got {shown(point)}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise LayoutError(f"the position of {shown(name)} must be two finite numbers, got {shown(point)}")
        points[location] = (x, y)
    missing = np.flatnonzero(np.isnan(points[:, 0]))
    if len(missing):
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise LayoutError(f"positions: location {shown(layout.names[missing[0]])}{more} has no position; give every location one, or none")
    return points


def fit_unit_square(points: np.ndarray) -> np.ndarray:
    """Scale and centre ``points`` into [0, 1] x [0, 1], keeping their aspect."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return points.reshape(0, 2)
    low, high = points.min(axis=0), points.max(axis=0)
    span = float((high - low).max())
    if span <= 0:
        return np.full_like(points, 0.5)
    fitted = (points - low) / span
    return fitted + (1.0 - fitted.max(axis=0)) / 2.0


def undirected_edges(n: int, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(E, 2) the pairs of locations joined by a move in either direction, each pair once."""
    pairs = np.stack([np.minimum(sources, targets), np.maximum(sources, targets)], axis=1).astype(np.int64)
    if len(pairs) == 0:
        return pairs.reshape(0, 2)
    return np.unique(pairs, axis=0)


def components(n: int, edges: np.ndarray) -> list[np.ndarray]:
    """The connected parts, each a sorted array of locations, largest first (ties: lowest location first)."""
    neighbours = _neighbour_lists(n, edges)
    label = np.full(n, -1, dtype=np.int64)
    parts: list[np.ndarray] = []
    for root in range(n):
        if label[root] >= 0:
            continue
        label[root] = len(parts)
        members, queue = [root], deque([root])
        while queue:
            for t in neighbours[queue.popleft()]:
                if label[t] < 0:
                    label[t] = len(parts)
                    members.append(t)
                    queue.append(t)
        parts.append(np.array(sorted(members), dtype=np.int64))
    return sorted(parts, key=lambda p: (-len(p), int(p[0])))


def _neighbour_lists(n: int, edges: np.ndarray) -> list[list[int]]:
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    return neighbours


def computed_positions(n: int, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    edges = undirected_edges(n, np.asarray(sources), np.asarray(targets))
    points = np.zeros((n, 2))
    largest = None
    x = 0.0
    for part in components(n, edges):
        index = np.full(n, -1, dtype=np.int64)
        index[part] = np.arange(len(part))
        inside = np.isin(edges[:, 0], part)
        local = index[edges[inside]]
        if len(part) <= SPRING_LIMIT:
            placed = spring_positions(len(part), local)
        else:
            placed = layered_positions(len(part), local)
        largest = largest or len(part)
        size = math.sqrt(len(part) / largest)  # a part's box grows with the square root of its size
        placed = fit_unit_square(placed) * size
        placed[:, 0] += x
        placed[:, 1] += (1.0 - size) / 2.0
        points[part] = placed
        x += size + 0.25 / math.sqrt(largest)
    return points


def spectral_positions(n: int, edges: np.ndarray) -> np.ndarray:
    """The second and third eigenvectors of the graph Laplacian (a classic starting embedding)."""
    if n == 1:
        return np.zeros((1, 2))
    if n == 2:
        return np.array([[0.0, 0.0], [1.0, 0.0]])
    laplacian = np.zeros((n, n))
    laplacian[edges[:, 0], edges[:, 1]] = -1.0
    laplacian[edges[:, 1], edges[:, 0]] = -1.0
    laplacian[np.arange(n), np.arange(n)] = -laplacian.sum(axis=1)
    _, vectors = np.linalg.eigh(laplacian)
    points = vectors[:, 1:3].copy()
    for column in range(2):  # an eigenvector's sign is arbitrary: fix it
        if points[np.argmax(np.abs(points[:, column])), column] < 0:
            points[:, column] *= -1
    return points


def spring_positions(n: int, edges: np.ndarray, iterations: int = SPRING_ITERATIONS) -> np.ndarray:
    """Fruchterman-Reingold placement in the unit square: joined locations attract, all repel."""
    points = fit_unit_square(spectral_positions(n, edges))
    if n <= 2:
        return points
    # Break exact coincidences (symmetric graphs) deterministically before the forces act.
    points = points + 1e-3 * np.stack([np.cos(np.arange(n) * 2.4), np.sin(np.arange(n) * 2.4)], axis=1)
    k = 1.0 / math.sqrt(n)
    temperature = 0.1
    cooling = temperature / (iterations + 1)
    a, b = edges[:, 0], edges[:, 1]
    for _ in range(iterations):
        delta = points[:, None, :] - points[None, :, :]
        distance = np.sqrt((delta**2).sum(axis=-1))
        np.fill_diagonal(distance, 1.0)
        distance = np.maximum(distance, 1e-4)
        push = k * k / distance**2
        np.fill_diagonal(push, 0.0)
        shift = (delta * push[:, :, None]).sum(axis=1)
        along = points[a] - points[b]
        length = np.maximum(np.sqrt((along**2).sum(axis=1)), 1e-4)
        pull = along * (length / k)[:, None]
        np.add.at(shift, a, -pull)
        np.add.at(shift, b, pull)
        size = np.maximum(np.sqrt((shift**2).sum(axis=1)), 1e-9)
        points = points + shift * (np.minimum(size, temperature) / size)[:, None]
        temperature -= cooling
    return points


def layered_positions(n: int, edges: np.ndarray) -> np.ndarray:
    """Breadth-first layers from location 0, top to bottom; each layer ordered by its parents."""
    neighbours = _neighbour_lists(n, edges)
    layer = np.full(n, -1, dtype=np.int64)
    layer[0] = 0
    order = [0]
    queue = deque([0])
    while queue:
        s = queue.popleft()
        for t in neighbours[s]:
            if layer[t] < 0:
                layer[t] = layer[s] + 1
                order.append(t)
                queue.append(t)
    layer[layer < 0] = 0  # not reached (the caller passes one connected part): top layer
    x = np.zeros(n)
    rank = np.zeros(n)
    for depth in range(int(layer.max()) + 1):
        members = np.flatnonzero(layer == depth)
        if depth == 0:
            keys = members.astype(np.float64)
        else:
            keys = np.array([np.mean([rank[p] for p in neighbours[m] if layer[p] == depth - 1] or [0.0]) for m in members])
        ranked = members[np.lexsort((members, keys))]
        rank[ranked] = np.arange(len(ranked)) / max(len(ranked) - 1, 1)
        x[ranked] = rank[ranked]
    widest = max(np.bincount(layer).max(), 1)
    return np.stack([x * widest, -layer.astype(np.float64) * max(1.0, widest / max(layer.max(), 1))], axis=1)
