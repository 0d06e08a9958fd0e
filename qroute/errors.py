"""The errors qroute reports to its users.

Every message is written for the person at the terminal: what is wrong, and where.
The CLI prints ``error: <message>`` on one line and exits with ``exit_code``.
"""

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0
    FAILED = 1        # the work itself failed: no route, a check below its bar
    BAD_INPUT = 2     # a broken layout, an unknown name, a bad option, a corrupt model
    INTERRUPTED = 130


class QrouteError(Exception):
    exit_code = ExitCode.BAD_INPUT


class LayoutError(QrouteError):
    """A layout file (YAML, grid or MovingAI map) that cannot be used."""


class OptionError(QrouteError):
    """An option value out of range, or options that do not fit together."""


class UnknownLocationError(QrouteError):
    """A location name that the layout does not have."""


class ModelError(QrouteError):
    """A model file that is missing, corrupt, truncated or not qroute's."""


class InputError(QrouteError):
    """Malformed input data: a pairs file, a trip log."""


class RouteError(QrouteError):
    """No route could be given: unreachable goal, or an under-trained model."""

    exit_code = ExitCode.FAILED


class Interrupted(QrouteError):
    """The user stopped the work (Ctrl-C)."""

    exit_code = ExitCode.INTERRUPTED


class ResourceError(QrouteError):
    """The work would need more memory than the machine has."""

    exit_code = ExitCode.FAILED
