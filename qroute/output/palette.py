"""The fixed colours of qroute's pictures and terminal heat maps.

The same colours mean the same things everywhere (PNG, SVG and the terminal), and none of the
marker colours occurs in the value colour ramp (viridis: dark purple through blue and green to
yellow), so a marked cell can never be mistaken for a value:

============  =========  ============================================
what          colour     drawn as
============  =========  ============================================
wall          #202020    blocked cells (shelving, walls)
floor         #f2f2f2    floor cells without a value or visit count
no value      #b4b4b4    floor cells that cannot reach the goal
start         #00e5ff    cyan: the route's first stop
goal          #ff1744    red: the destination
via           #ff9100    orange: each ``--via`` stop
route         #d500f9    magenta: the cells (or moves) of the route
hazard        #795548    brown: cells that end a trip with their own reward
policy        #1565c0    blue: the greedy moves of a graph's policy
============  =========  ============================================

Values are shaded with viridis (low: dark purple, high: yellow), visit counts of simulated trips
with cividis on a logarithmic scale. Neither module that uses this one needs matplotlib for it:
``VALUE_RAMP`` holds viridis sampled at 17 evenly spaced points, for the terminal.
"""

from __future__ import annotations

import numpy as np

WALL = "#202020"
FLOOR = "#f2f2f2"
NO_VALUE = "#b4b4b4"
START = "#00e5ff"
GOAL = "#ff1744"
VIA = "#ff9100"
ROUTE = "#d500f9"
HAZARD = "#795548"
POLICY = "#1565c0"

VALUE_COLORMAP = "viridis"
VISITS_COLORMAP = "cividis"

VALUE_RAMP = (
    "#440154",
    "#48186a",
    "#472d7b",
    "#424086",
    "#3b528b",
    "#33638d",
    "#2c728e",
    "#26828e",
    "#21918c",
    "#1fa088",
    "#28ae80",
    "#3fbc73",
    "#5ec962",
    "#84d44b",
    "#addc30",
    "#d8e219",
    "#fde725",
)


def rgb(colour: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` as three integers 0..255."""
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


def hex_colour(red: float, green: float, blue: float) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(round(min(255.0, max(0.0, x)))) for x in (red, green, blue)))


_RAMP_RGB = np.array([rgb(c) for c in VALUE_RAMP], dtype=np.float64)


def ramp_colours(shares: np.ndarray) -> np.ndarray:
    """Colours of the value ramp at ``shares`` in [0, 1] (0: lowest value), (len, 3) floats 0..255,
    interpolated linearly between the ramp's points."""
    shares = np.clip(np.asarray(shares, dtype=np.float64), 0.0, 1.0)
    at = shares * (len(_RAMP_RGB) - 1)
    low = np.minimum(at.astype(np.int64), len(_RAMP_RGB) - 2)
    part = (at - low)[:, None]
    return _RAMP_RGB[low] * (1.0 - part) + _RAMP_RGB[low + 1] * part


def readable_text_colour(red: float, green: float, blue: float) -> str:
    """Black or white, whichever reads better on that background (by relative luminance)."""
    luminance = 0.2126 * red + 0.7152 * green + 0.0722 * blue
    return "#000000" if luminance > 140 else "#ffffff"
