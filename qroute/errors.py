"""The errors qroute reports to its users.

Every message is written for the person at the terminal: what is wrong, and where.
The CLI prints ``error: <message>`` on one line and exits with ``exit_code``.
"""

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0
    FAILED = 1  # the work itself failed: no route, a check below its bar, disk full
    BAD_INPUT = 2  # a broken layout, an unknown name, a bad option, a corrupt model
    INTERRUPTED = 130  # Ctrl-C (SIGINT)
    TERMINATED = 143  # SIGTERM


class QrouteError(Exception):
    exit_code = ExitCode.BAD_INPUT


class LayoutError(QrouteError):
    """A layout file (YAML, grid or MovingAI map) that cannot be used."""


class OptionError(QrouteError):
    """An option value out of range, or options that do not fit together."""


class UnknownLocationError(QrouteError):
    """A location name that the layout does not have."""


class ModelError(QrouteError):
    """A model file that is missing, corrupt, truncated or not qroute's, or a model path that must not be written."""


class InputError(QrouteError):
    """Malformed input data: a pairs file, a trip log, a scenario file."""


class RouteError(QrouteError):
    """No route could be given: unreachable goal, or an under-trained model."""

    exit_code = ExitCode.FAILED


class UntrainedGoalError(RouteError):
    """A goal the model was not trained for: ``what`` says so, ``advice`` how to train it; a
    command that knows better (a scenario's goals, every task cell) gives its own advice."""

    def __init__(self, what: str, advice: str):
        super().__init__(f"{what}; {advice}")
        self.what = what
        self.advice = advice

    def __reduce__(self):
        return type(self), (self.what, self.advice)


class StorageError(QrouteError):
    """Writing failed for a reason that is not the input's fault: disk full, an I/O error."""

    exit_code = ExitCode.FAILED


class Interrupted(QrouteError):
    """The user stopped the work (Ctrl-C, or SIGTERM with ``exit_code`` TERMINATED)."""

    exit_code = ExitCode.INTERRUPTED

    def __init__(self, message: str, exit_code: int = ExitCode.INTERRUPTED):
        super().__init__(message)
        self.exit_code = ExitCode(exit_code)


class ResourceError(QrouteError):
    """The work would need more memory (or time) than the machine has."""

    exit_code = ExitCode.FAILED


_SHOWN_LIMIT = 60


def shown(value: object, limit: int = _SHOWN_LIMIT) -> str:
    """A user's value as it may appear in a one-line message: quoted, control characters, NUL,
    BOM and line separators escaped, and cut to ``limit`` characters with the full length said."""
    text = str(value)
    cut = len(text) > limit
    if cut:
        text = text[:limit]
    out = []
    for ch in text:
        code = ord(ch)
        if ch == "'":
            out.append("\\'")
        elif ch == "\\":
            out.append("\\\\")
        elif code < 0x20 or code == 0x7F or 0x80 <= code < 0xA0 or ch in "\u2028\u2029\ufeff\u200b" or 0xD800 <= code < 0xE000:
            out.append(repr(ch)[1:-1] if ch not in "\ufeff\u200b" else f"\\u{code:04x}")
        else:
            out.append(ch)
    result = "'" + "".join(out) + "'"
    if cut:
        result += f" (cut; {len(str(value)):,} characters)"
    return result


def shown_number(x: float) -> str:
    """A number as a message shows it: as short as it can be while reading back the same
    (0.9999999, not the 1 that ``:g`` prints)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


class TrainingWarning(UserWarning):
    """``qroute.train``: the training ended with routes that may not be what the caller expects, or
    the layout makes some goal hard to learn; the text is ``qroute train``'s warning (which names
    the command line's options: ``--episodes`` is ``episodes=``)."""
