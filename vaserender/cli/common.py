"""What every command shares: turning library errors into clean CLI failures."""

from __future__ import annotations

import functools
from typing import Any, Callable

import click

from vaserender.errors import VaserenderError


class UsageError(click.ClickException):
    """A clean failure: the message is printed as ``Error: ...`` and the exit code is 1."""


def int_list(text: str, option: str) -> tuple[int, ...]:
    """``"1,2,3"`` as integers; a clean failure naming ``option`` otherwise."""
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"{option} must be comma-separated integers, got {text!r}") from None


def name_list(text: str) -> tuple[str, ...]:
    """``"a, b,"`` as ``("a", "b")``: comma-separated names, blanks dropped."""
    return tuple(v.strip() for v in text.split(",") if v.strip())


def clean_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Report invalid input (files, genotypes, parameters) as an error message, exit 1."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except VaserenderError as err:
            raise UsageError(str(err)) from None

    return wrapper
