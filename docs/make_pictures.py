"""Draw the README's pictures from the shipped layouts: ``python docs/make_pictures.py``.

Run it from the repository root with matplotlib installed (``pip install '.[plot]'``); it trains
small models in memory (nothing is written but the pictures, into docs/) and draws one picture of
each kind with qroute's own drawing code:

- ``docs/policy-small-warehouse.png``: the value heat map for goal Packing with the best move of
  every cell (what ``qroute show-policy --goal Packing --image FILE`` draws);
- ``docs/heatmap-terminal.svg``: the same values as the terminal heat map of ``show-values`` /
  ``show-policy`` on a colour terminal, recorded by rich;
- ``docs/route-large-warehouse.png``: a route with a via stop (``qroute route Dock1 Packing --via
  Returns --map --image FILE``);
- ``docs/trips-cross-dock.png``: where 2,000 robots went under slip 0.2 (``qroute simulate ...
  --image FILE``);
- ``docs/learning-curve.png``: the learning curve of the large warehouse trained for Packing and
  Returns with epsilon-greedy exploration (``qroute train layouts/large-warehouse.yaml --goal
  Packing --goal Returns --epsilon 0.2 --curve FILE``);
- ``docs/guitar-route.png``: the guitar factory's graph on the tutorial's 3 x 3 floor with the
  route L9 -> L1 (``qroute route L9 L1 --image FILE``).

The same seed gives the same pictures (SVG byte for byte; PNG pixel for pixel).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qroute.checking.montecarlo import run_trips as simulate
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.trained import location_values
from qroute.output import render
from qroute.output.pictures import draw as pictures
from qroute.output.pictures.data import policy_next_hops
from qroute.output.terminal import ARROWS
from qroute.routing.routes import plan_route

DOCS = ROOT / "docs"
LAYOUTS = ROOT / "layouts"
# The guitar factory's floor as the tutorial draws it: L1 L2 L3 on top, L7 L8 L9 at the bottom.
GUITAR_POSITIONS = {f"L{i + 1}": [i % 3, 2 - i // 3] for i in range(9)}


def trained(layout_file: str, **options):
    layout = load_layout(LAYOUTS / layout_file)
    return layout, train(plan_training(layout, TrainingOptions(**options)))


def main() -> None:
    written = []

    layout, model = trained("small-warehouse.yaml", goals=("Packing",))
    goal = layout.index("Packing")
    written.append(pictures.draw_policy(DOCS / "policy-small-warehouse.png", model, goal))
    written.append(terminal_heatmap(layout, model, goal, DOCS / "heatmap-terminal.svg"))

    layout, model = trained("large-warehouse.yaml", goals=("Packing", "Returns"))
    route = plan_route(model, layout.index("Dock1"), layout.index("Packing"), via=(layout.index("Returns"),))
    written.append(pictures.draw_route(DOCS / "route-large-warehouse.png", model, route))
    layout, model = trained("large-warehouse.yaml", goals=("Packing", "Returns"), epsilon=0.2)
    written.append(pictures.draw_curve(DOCS / "learning-curve.png", model))

    layout, model = trained("cross-dock.map", goals=("r11c22",), slip=0.2)
    start, goal = layout.index("r21c2"), layout.index("r11c22")
    trips = simulate(model, start, goal, 2000, np.random.default_rng(0), 1000)
    written.append(pictures.draw_trips(DOCS / "trips-cross-dock.png", model, trips, start, goal))

    layout, model = trained("guitar.yaml")
    route = plan_route(model, layout.index("L9"), layout.index("L1"))
    written.append(pictures.draw_route(DOCS / "guitar-route.png", model, route, positions=GUITAR_POSITIONS))

    for picture in written:
        size = picture.path.stat().st_size
        pixels = f"{picture.width} x {picture.height} pixels, " if picture.width else ""
        print(f"{picture.path.relative_to(ROOT)}: {pixels}{size / 1000:.0f} KB")


def terminal_heatmap(layout, model, goal: int, path: Path) -> pictures.Picture:
    """The terminal heat maps as rich records them (an SVG of the terminal's text and colours)."""
    import io

    from rich.console import Console

    console = Console(record=True, width=60, force_terminal=True, color_system="truecolor", file=io.StringIO())
    marks = render.policy_marks(layout, policy_next_hops(model, goal), goal, ARROWS)
    console.print(render.value_heatmap(layout, location_values(model, goal), goal=goal, marks=marks, label="value for Packing"), end="")
    console.print(render.value_heatmap(layout, location_values(model, goal), goal=goal, numbers=True, label="value for Packing"), end="")
    svg = console.export_svg(title="qroute show-policy --goal Packing / show-values --numbers")
    path.write_text(svg, encoding="utf-8")
    return pictures.Picture(path, 0, 0)


if __name__ == "__main__":
    main()
