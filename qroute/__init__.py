"""qroute: a route planner for warehouse robots that learns its routes with tabular Q-learning."""

import _signal
import os as _os
import sys as _sys


def _interrupted_at_start(signum, frame):  # see qroute.startup
    try:
        _os.write(2, b"error: interrupted\n")
    finally:
        _os._exit(130)


# First thing, when the qroute script or python -m qroute (argv[0] "-m" meanwhile) imports the package:
# a Ctrl-C before cli.main takes over is one line, exit 130, not a traceback from inside an import.
if _os.path.basename(_sys.argv[0] if _sys.argv else "") in ("qroute", "-m") and _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    try:
        _signal.signal(_signal.SIGINT, _interrupted_at_start)
    except ValueError:  # not the main thread
        pass

__version__ = "0.2.0"
