"""The ``qroute`` command line: a thin layer that reads options, calls the core, prints results.

Results go to stdout, everything else (progress, summaries, warnings, errors) to stderr. Errors are
one line, ``error: ...``, with exit code 2 for bad input or usage and 1 when the work itself fails.

One module per command or group of commands (``training``, ``routing``, ``show``, ``checking``,
``info``, ``trips``, ``fleet``), the click group in ``app`` and the options they share in ``options``.
Start-up time matters (``qroute route`` is called from scripts thousands of times), so these
modules import only typer and the standard library at the top; numpy, yaml, rich and the core
are imported inside the commands that need them.
"""

# each module registers its commands, in the order --help lists them
from qroute.cli import training, routing, show, checking, info, trips, fleet  # noqa: F401, I001
from qroute.cli.app import app, main
from qroute.output.terminal import Streams

__all__ = ["Streams", "app", "main"]
