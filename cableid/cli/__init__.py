"""The ``cableid`` command line: thin typer functions over the library.

Each command parses its arguments, calls one library function and reports. Any
:class:`~cableid.errors.CableidError` (and any usage error) ends the program with a non-zero
exit status and a single line on stderr, never a traceback. Set ``CABLEID_DEBUG=1`` to see
tracebacks of unexpected errors.
"""

from __future__ import annotations

import os
import signal
import sys

import click
import typer
from typer.exceptions import TyperException

from cableid._version import __version__
from cableid.errors import CableidError

app = typer.Typer(
    name="cableid",
    help="Calibrate cable-driven parallel robots from logged runs and validate in simulation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

EXIT_ERROR = 2
"""Exit status for bad input (CableidError)."""
EXIT_INTERNAL = 3
"""Exit status for an unexpected internal error."""
EXIT_GATE = 1
"""Exit status of ``cableid batch`` when a gate fails."""


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"cableid {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Show the version."
    ),
) -> None:
    """cableid: identify anchors, length offsets and friction; simulate closed loops."""


def fail(message: str, code: int = EXIT_ERROR) -> None:
    """Print one ``cableid: error: ...`` line on stderr and exit with ``code``."""
    one_line = " ".join(str(message).split())
    sys.stderr.write(f"cableid: error: {one_line}\n")
    sys.stderr.flush()
    raise SystemExit(code)


# Register the command modules (each owns its commands).
from cableid.cli import (  # noqa: E402
    batch_cmd,
    identify_cmd,
    log_cmds,
    plan_cmd,
    robot_cmds,
    simulate_cmd,
)

for _module in (robot_cmds, log_cmds, identify_cmd, plan_cmd, simulate_cmd, batch_cmd):
    _module.register(app)


def main(argv: list[str] | None = None) -> None:
    """Console entry point."""
    if hasattr(signal, "SIGXFSZ"):  # a file-size limit: an OSError (one clean line), not a kill
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        rv = app(args=argv, prog_name="cableid", standalone_mode=False)
    except CableidError as err:
        fail(str(err))
    except (click.exceptions.Abort, typer.Abort):
        fail("aborted", code=130)
    except (click.exceptions.ClickException, TyperException) as err:
        # usage errors (missing option, bad choice ...): typer vendors its own click
        if type(err).__name__ == "NoArgsIsHelpError":  # bare group: show its help
            sys.stdout.write(err.format_message() + "\n")
            raise SystemExit(0) from None
        fmt = getattr(err, "format_message", None)
        fail(fmt() if callable(fmt) else str(err))
    except (KeyboardInterrupt, BrokenPipeError):
        raise SystemExit(130) from None
    except SystemExit:
        raise
    except Exception as err:  # noqa: BLE001 - last line of defence: one clean line
        if os.environ.get("CABLEID_DEBUG"):
            raise
        fail(f"internal error: {type(err).__name__}: {err}", code=EXIT_INTERNAL)
    else:
        if isinstance(rv, int) and rv != 0:
            raise SystemExit(rv)


__all__ = ["app", "fail", "main"]
