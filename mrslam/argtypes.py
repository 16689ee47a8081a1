"""Option types and the one-line error rule of mrslam's command line and of ``scripts/``.

Examples
--------
>>> int_at_least(1)("3")
3
>>> positive_float("0.5")
0.5
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Callable

__all__ = ["int_at_least", "positive_float", "non_negative_float", "check_output", "run_script"]


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``.

    Examples
    --------
    >>> int_at_least(1)("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be at least 1, got 0
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0.

    Examples
    --------
    >>> positive_float("nan")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a finite positive number, got 'nan'
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite positive number, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0.

    Examples
    --------
    >>> non_negative_float("0")
    0.0
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def check_output(parser: argparse.ArgumentParser, path: str | Path, opt: str = "--json") -> None:
    """Refuse, before a long run, an output file whose folder is missing or that is a folder.

    Examples
    --------
    >>> check_output(argparse.ArgumentParser(), "out.json")  # a file in this folder: fine
    """
    target = Path(path)
    if target.is_dir():
        parser.error(f"{opt} {path}: is a directory")
    parent = target.resolve().parent
    if not parent.is_dir():
        parser.error(f"{opt} {path}: no such directory {parent}")


def run_script(main: Callable[[], object]) -> None:
    """Run a script's ``main``: an input error from mrslam (a bad config, data that
    cannot be solved) becomes one line on stderr and exit code 2."""
    from .errors import MrslamError

    try:
        main()
    except MrslamError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        sys.exit(2)
