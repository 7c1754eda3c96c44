"""What every command shares: the error boundary of the CLI and small option parsers.

Exit codes: 0 success; 1 a user error (bad input or configuration, a missing
renderer, an unreadable or unwritable path), printed as one ``Error: ...`` line;
2 a click usage error (unknown option, bad option value); 3 ``dataset build``
finished with failed items; 70 a bug (``EX_SOFTWARE``): the traceback and how to
report it; 128 + the signal's number for a ``dataset build`` stopped by a signal: 130
Ctrl-C (SIGINT), 143 SIGTERM, 129 SIGHUP (run it again to resume).
"""

from __future__ import annotations

import contextlib
import errno
import math
import traceback
from typing import Iterator

import click

from vaserender import __version__
from vaserender.errors import Interrupted, Stopped, VaserenderError

#: Exit code of a bug, an exception that is not a user error (``EX_SOFTWARE`` of sysexits.h).
BUG_EXIT = 70
#: Exit code of an interrupted build, as a shell reports a command stopped by Ctrl-C (128 + SIGINT).
INTERRUPTED_EXIT = 130


class UsageError(click.ClickException):
    """A clean failure: the message is printed as ``Error: ...`` and the exit code is 1."""


@contextlib.contextmanager
def error_boundary(command: str) -> Iterator[None]:
    """Turn whatever escapes a command into one of the CLI's exits (see the module docstring).

    ``command`` is the command line, quoted in the bug report. click's own exceptions
    (usage errors, ``Abort``, ``Exit``) and ``KeyboardInterrupt`` pass through to click.
    """
    try:
        yield
    except (click.ClickException, click.exceptions.Exit, click.Abort):
        raise
    except Interrupted as err:
        click.echo(f"vaserender: {err}", err=True)
        code = 128 + err.signal if isinstance(err, Stopped) else INTERRUPTED_EXIT
        raise click.exceptions.Exit(code) from None
    except VaserenderError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        if err.errno == errno.EPIPE:
            raise  # a closed pipe (``| head``): click exits quietly
        raise UsageError(os_error_message(err)) from None
    except Exception:
        click.echo(traceback.format_exc(), err=True, nl=False)
        click.echo(bug_report(command), err=True)
        raise click.exceptions.Exit(BUG_EXIT) from None


def os_error_message(err: OSError) -> str:
    """``"out/x.jsonl: Permission denied"``: the path (or paths) and the cause of an ``OSError``."""
    cause = err.strerror or str(err)
    if err.filename is None:
        return cause
    paths = f"{err.filename} -> {err.filename2}" if err.filename2 is not None else str(err.filename)
    return f"{paths}: {cause}"


def bug_report(command: str) -> str:
    """The line printed under the traceback of a bug."""
    return (f"This is a bug in vaserender {__version__}, not a problem with your input. Please report it "
            f"with the version, the command (`{command}`) and the traceback above.")


def int_list(text: str, option: str) -> tuple[int, ...]:
    """``"1,2,3"`` as integers; a clean failure naming ``option`` otherwise."""
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"{option} must be comma-separated integers, got {text!r}") from None


def name_list(text: str) -> tuple[str, ...]:
    """``"a, b,"`` as ``("a", "b")``: comma-separated names, blanks dropped."""
    return tuple(v.strip() for v in text.split(",") if v.strip())



def finite(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """A click callback: refuse NaN and infinite values of a float option (``click.FloatRange`` lets NaN through)."""
    if value is not None and not math.isfinite(value):
        raise click.BadParameter(f"must be a finite number, got {value}")
    return value
