"""The ``qroute`` click group: every user mistake becomes one ``error:`` line and a documented exit code.

Commands get their standard streams from ``streams()``: the ``Streams`` object passed in as the
root context's ``obj`` (tests set one: ``CliRunner().invoke(app, args, obj=Streams(...))``), else
the process's own.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

import typer
from typer._click.globals import get_current_context
from typer.core import TyperGroup

from qroute.errors import ExitCode, QrouteError
from qroute.output.terminal import Streams, make_output_safe
from qroute.version import __version__


class _PipeClosed(Exception):
    """stdout's reader went away; raised past click, which would turn EPIPE into exit 1."""


class QrouteGroup(TyperGroup):
    """Turns every user mistake into one ``error:`` line and a documented exit code."""

    def invoke(self, ctx: typer.Context) -> Any:  # type: ignore[override]
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            raise _PipeClosed() from None

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        from qroute.cli.options import refresh_model_help

        make_output_safe()
        refresh_model_help(self.commands.values())  # the default model path follows this run's environment
        # numpy's floating-point RuntimeWarnings are the core's business, never a user's message
        warnings.simplefilter("ignore", RuntimeWarning)
        # matplotlib's multi-line "Glyph 8594 (...) missing from font(s)": a box in the picture, not the user's business
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from", category=UserWarning)
        try:
            code = super().main(
                args=args,
                prog_name=prog_name or "qroute",
                complete_var=complete_var,
                standalone_mode=False,
                windows_expand_args=windows_expand_args,
                **extra,
            )
        except typer.TyperException as exc:  # typer's own usage errors: bad option, missing argument
            code = _usage_error(exc)
        except typer.Abort:
            error("interrupted")
            code = ExitCode.INTERRUPTED
        except QrouteError as exc:
            error(str(exc))
            code = exc.exit_code
        except KeyboardInterrupt:
            error("interrupted")
            code = ExitCode.INTERRUPTED
        except MemoryError as exc:  # an allocation the memory checks did not foresee: one line, exit 1
            from qroute.learning.memory import allocation_failure

            failure = allocation_failure(exc)
            error(str(failure))
            code = failure.exit_code
        except (BrokenPipeError, _PipeClosed):
            code = _reader_went_away()
        if code == ExitCode.INTERRUPTED and not isinstance(code, ExitCode):
            error("interrupted")  # typer turned a Ctrl-C into a bare exit code
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            code = _reader_went_away()
        except (AttributeError, ValueError):
            pass
        if standalone_mode:
            sys.exit(int(code or 0))
        return code


def _usage_error(exc: typer.TyperException) -> int:
    context = getattr(exc, "ctx", None)
    if type(exc).__name__ == "NoArgsIsHelpError":
        print(exc.format_message(), file=sys.stderr)
    else:
        hint = f" (see '{context.command_path} --help')" if context is not None else ""
        name = getattr(exc, "option_name", "")
        if type(exc).__name__ == "NoSuchOption" and name.startswith("-") and not name.startswith("--") and context is not None:
            # "-0" or "-dock" may be a location's name: operands that start with "-" go after "--"
            hint += f"; a name that starts with '-' goes after '--', as in '{context.command_path} -- {name}'"
        error(f"{exc.format_message()}{hint}")
    return exc.exit_code


def _reader_went_away() -> int:
    """The reader of our stdout went away (``qroute ... | head``): stop quietly, as ``cat`` does.

    stdout is pointed at /dev/null so that Python's final flush does not complain either."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, AttributeError, ValueError):
        pass
    return ExitCode.OK


def error(message: str) -> None:
    from qroute.output.text import escape_lines

    print(f"error: {escape_lines(message)}", file=sys.stderr)  # a name in a message sends no control sequence


def streams() -> Streams:
    """The standard streams this command writes to: the ones passed in, else the process's."""
    context = get_current_context(silent=True)
    given = context.find_root().obj if context is not None else None
    return given if isinstance(given, Streams) else Streams.current()


def examples(*commands: str) -> str:
    """A help epilog of example commands, one per line (``\\b`` keeps click from rewrapping them)."""
    return "\b\nExamples:\n" + "\n".join(f"  {c}" for c in commands)


app = typer.Typer(
    cls=QrouteGroup,
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Route planner for warehouse robots that learns its routes with tabular Q-learning.",
    epilog="Start with: qroute train layouts/guitar.yaml, then qroute route L9 L1. Every command has --help.",
)


def _version(value: bool) -> None:
    if value:
        print(f"qroute {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", "-V", callback=_version, is_eager=True, help="Show the version and exit."),
) -> None:
    """Route planner for warehouse robots that learns its routes with tabular Q-learning."""


def main() -> None:
    from qroute.cli.startup import ignore_interrupts, interrupts_as_exceptions

    try:
        interrupts_as_exceptions()  # a Ctrl-C during start-up was one line (cli.startup); from here KeyboardInterrupt
        app()
    except KeyboardInterrupt:  # a Ctrl-C before or after the command's own handling
        error("interrupted")
        sys.exit(ExitCode.INTERRUPTED)
    finally:
        # the command has said all it will: a Ctrl-C while the interpreter shuts down has nothing
        # left to stop, and would only print a traceback from its exit handlers
        ignore_interrupts()
