"""Argument parsing shared by the command-line tools (walk, view, stats):
every argument error is one line on stderr and exit status 2, like every
other bad input."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

from .errors import MineO3DError

SEED_MAX = 2**63 - 1  # config.seed's range


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage stays behind --help)."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {self.prog}: {message}; see --help", file=sys.stderr)
        sys.exit(2)


def positive_int(text: str) -> int:
    """An integer >= 1 (frame counts)."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return n


def seed_int(text: str) -> int:
    """A seed: an integer in [0, 2^63 - 1]."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected an integer from 0 to 2^63-1, got {text!r}")
    return n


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
