"""Every error type of vaserender (no heavy imports, so the CLI can catch them cheaply).

:class:`VaserenderError` and its subclasses are *user errors*: bad input, a bad
configuration, a machine that lacks the renderer. The command line prints them as one
line (``Error: ...``) and exits 1. Any other exception, including a ``ValueError`` or
``TypeError`` from library code, is a bug and is shown with its traceback.

Errors about a file carry the location as data (``file``, ``line``, ``field``); the
message is composed from those attributes, so callers never parse it back.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Sequence


class VaserenderError(Exception):
    """Base of the errors a user can fix: invalid input, a bad configuration, a missing renderer."""


class InputError(VaserenderError):
    """A user-supplied file or value is invalid.

    Attributes:
        problem: what is wrong, without the location (``"must be finite, got nan"``).
        file: the file at fault, or None for a value given on the command line.
        line: 1-based line (row, for a table) of ``file``, or None.
        field: the field or key at fault (``"x[2]"``, ``"breaks"``), or None.
    """

    def __init__(self, problem: str, *, file: str | os.PathLike | None = None, line: int | None = None,
                 field: str | None = None) -> None:
        super().__init__(problem)
        self.problem = problem
        self.file = None if file is None else Path(file)
        self.line = line
        self.field = field

    def location(self) -> str:
        """``"data.jsonl, line 3"``, ``"data.jsonl"``, or ``""`` when nothing is known."""
        parts = [] if self.file is None else [str(self.file)]
        if self.line is not None:
            parts.append(f"line {self.line}")
        return ", ".join(parts)

    def at(self, *, file: str | os.PathLike | None = None, line: int | None = None) -> "InputError":
        """A copy of this error (same type and field) located in ``file`` at ``line``."""
        located = copy.copy(self)
        located.__dict__ = dict(self.__dict__)  # tblib (imported with Dask) makes copy.copy share it
        if file is not None:
            located.file = Path(file)
        if line is not None:
            located.line = line
        return located

    def __str__(self) -> str:
        text = self.problem if self.field is None else f"field {self.field!r} {self.problem}"
        where = self.location()
        return f"{where}: {text}" if where else text


class GenotypeError(InputError):
    """A genotype failed validation.

    Attributes (besides :class:`InputError`'s):
        index: 0-based position of the genotype in its batch or list of records, or
            None for an error about the whole batch (such as an array shape).
    """

    def __init__(self, problem: str, *, index: int | None = None, field: str | None = None,
                 file: str | os.PathLike | None = None, line: int | None = None) -> None:
        super().__init__(problem, file=file, line=line, field=field)
        self.index = index

    def location(self) -> str:
        where = super().location()
        if where or self.index is None:
            return where
        return f"genotype {self.index}"


class InvalidRows(InputError):
    """Several rows of user files are invalid; all of them are reported at once.

    Attributes (besides :class:`InputError`'s):
        errors: one located :class:`InputError` per invalid row, in file order.
        shown: how many of them the message lists.
    """

    def __init__(self, problem: str, *, errors: Sequence[InputError] = (), shown: int = 20) -> None:
        super().__init__(problem)
        self.errors = tuple(errors)
        self.shown = shown

    def __str__(self) -> str:
        lines = [f"{len(self.errors)} {self.problem}:"] + [str(e) for e in self.errors[:self.shown]]
        if len(self.errors) > self.shown:
            lines.append(f"... and {len(self.errors) - self.shown} more")
        return "\n  ".join(lines)


class WeightsError(InputError):
    """A weights or standardisation table is invalid; the message names the table and measure."""


class StudioError(InputError):
    """A studio or quality file is missing or invalid; the message names the file and key."""


class JobError(InputError):
    """A dataset job (TOML file or command-line values) is invalid, or its folder holds another job."""


class UnsafeIdError(InputError):
    """An id or name that would become part of a file name is not a safe file stem."""


class ParameterError(VaserenderError):
    """A run's parameters (evolution, MAP-Elites, benchmark) are out of range; the message names the parameter."""


class MeshError(VaserenderError):
    """A mesh cannot be built with the requested sizes (wall, base, height) for this vase."""


class SetupError(VaserenderError):
    """This machine lacks something vaserender needs (a library, a renderer, a scheduler)."""


class RendererUnavailable(SetupError):
    """The Mitsuba backend cannot run here; the message says what to install or set."""


class Interrupted(Exception):
    """The build was stopped (Ctrl-C); running the same command resumes it.

    Not a user error: the command line reports it and exits 130, like an interrupted shell command.
    """


class PathEscapeError(UnsafeIdError):
    """A file a command would write does not resolve inside its output folder."""


class FolderBusy(VaserenderError):
    """Another process holds the lock of an output folder; the message names it (pid, host, start)."""


class FarmError(VaserenderError):
    """The render farm cannot go on: its workers cannot start, all of them were lost, the
    scheduler went away, or nothing progressed for too long. The message says how to resume."""


class WorkerStartError(VaserenderError):
    """A worker could not build its renderer; every item would fail the same way."""


class Stopped(Interrupted):
    """The build was stopped by a signal (SIGTERM, SIGHUP, SIGINT); running the same command resumes it.

    Attributes:
        signal: the signal's number; the command line exits with ``128 + signal``.
    """

    def __init__(self, message: str, *, signal: int = 2) -> None:
        super().__init__(message)
        self.signal = signal
