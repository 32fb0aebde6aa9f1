"""Argument parsing shared by the command-line tools (walk, view, stats):
every argument error is one line on stderr and exit status 2, like every
other bad input."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from ..core.errors import MineO3DError

SEED_MAX = 2**63 - 1  # config.seed's range


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage stays behind --help)."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {self.prog}: {message}; see --help", file=sys.stderr)
        sys.exit(2)


def checked(convert: Callable, ok: Callable, expected: str) -> Callable[[str], Any]:
    """An argparse type: ``convert(text)`` where ``ok`` accepts it, else an error that says ``expected``."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


positive_int = checked(int, lambda n: n >= 1, "an integer >= 1")  # frame counts
seed_int = checked(int, lambda n: 0 <= n <= SEED_MAX, "an integer from 0 to 2^63-1")  # config.seed's range
fraction = checked(float, lambda v: 0 < v < 1, "a number between 0 and 1")
positive_float = checked(float, lambda v: 0 < v < float("inf"), "a positive number")  # NaN fails both


def workers_arg(text: str) -> int | str:
    """--workers: an integer >= 1, or 'auto'."""
    if text == "auto":
        return text
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1 or 'auto', got {text!r}") from None


def one_line_errors(body: Callable[[], int]) -> int:
    """Run a tool's body: bad input (a MineO3DError, or an OSError on a path the user gave) becomes one
    line on stderr and exit status 2."""
    try:
        return body()
    except MineO3DError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
