"""qroute: a route planner for warehouse robots that learns its routes with tabular Q-learning.

The supported Python API is what ``__all__`` names (``qroute.api``); it is imported on first use,
so ``import qroute`` stays cheap::

    import qroute

    layout = qroute.load_layout("layouts/guitar.yaml")
    model = qroute.train(layout, alpha=0.9, gamma=0.75)
    print(qroute.route(model, "L9", "L1"))          # L9 -> L8 -> L5 -> L2 -> L1
    table = model.q_table("L1")                      # numpy arrays with location names
    model.save("guitar.npz")
"""

import _signal  # type: ignore[import-not-found]  # the C module: the handler is in place before any other import
import sys as _sys

# No ``from __future__`` line here: it would be one more import before the handler below.


def _interrupted_at_start(signum, frame):  # see qroute.cli.startup
    import os

    try:
        os.write(2, b"error: interrupted\n")
    finally:
        os._exit(130)


# First thing, when the qroute script or python -m qroute (argv[0] "-m" meanwhile) imports the package:
# a Ctrl-C before cli.main takes over is one line, exit 130, not a traceback from inside an import.
# A Ctrl-C that Python sees before the handler is in (at most these few lines) is the interpreter's.
_program = _sys.argv[0].rpartition("/")[2] if _sys.argv else ""
if _program in ("qroute", "-m") and _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    try:
        _signal.signal(_signal.SIGINT, _interrupted_at_start)  # (the test of start-up Ctrl-C names this line)
    except ValueError:  # not the main thread
        pass

from typing import TYPE_CHECKING, Any

from qroute.version import __version__

__all__ = [
    "CheckReport",
    "InputError",
    "Interrupted",
    "Layout",
    "LayoutError",
    "LocationValues",
    "Model",
    "ModelError",
    "OptionError",
    "QTable",
    "QrouteError",
    "ResourceError",
    "Route",
    "RouteError",
    "StorageError",
    "TrainingWarning",
    "TripStats",
    "UnknownLocationError",
    "__version__",
    "check",
    "load_layout",
    "open_model",
    "route",
    "simulate",
    "train",
]

_HOMES = {
    "check": "qroute.api",
    "load_layout": "qroute.api",
    "open_model": "qroute.api",
    "route": "qroute.api",
    "simulate": "qroute.api",
    "train": "qroute.api",
    "Route": "qroute.api",
    "CheckReport": "qroute.checking.optimality",
    "TripStats": "qroute.checking.montecarlo",
    "Layout": "qroute.layouts.layout",
    "Model": "qroute.model.trained",
    "LocationValues": "qroute.model.values",
    "QTable": "qroute.model.values",
    "QrouteError": "qroute.errors",
    "LayoutError": "qroute.errors",
    "OptionError": "qroute.errors",
    "UnknownLocationError": "qroute.errors",
    "ModelError": "qroute.errors",
    "InputError": "qroute.errors",
    "RouteError": "qroute.errors",
    "StorageError": "qroute.errors",
    "ResourceError": "qroute.errors",
    "Interrupted": "qroute.errors",
    "TrainingWarning": "qroute.errors",
}

if TYPE_CHECKING:
    from qroute.api import Route, check, load_layout, open_model, route, simulate, train
    from qroute.checking.montecarlo import TripStats
    from qroute.checking.optimality import CheckReport
    from qroute.errors import (
        InputError,
        Interrupted,
        LayoutError,
        ModelError,
        OptionError,
        QrouteError,
        ResourceError,
        RouteError,
        StorageError,
        TrainingWarning,
        UnknownLocationError,
    )
    from qroute.layouts.layout import Layout
    from qroute.model.trained import Model
    from qroute.model.values import LocationValues, QTable


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'qroute' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
