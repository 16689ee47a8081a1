"""Option types, the one-line error rule and the JSON reports of mrslam's command line and of ``scripts/``.

Examples
--------
>>> int_at_least(1)("3")
3
>>> positive_float("0.5")
0.5
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from pathlib import Path
from typing import Callable

from .staging import names_a_directory

__all__ = [
    "int_at_least", "positive_float", "non_negative_float", "output_problem", "check_output", "script_parser", "run_script",
    "machine", "write_json",
]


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


def _finite_float(text: str, ok: Callable[[float], bool], requirement: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"must be {requirement}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0.

    Examples
    --------
    >>> positive_float("nan")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a finite positive number, got 'nan'
    """
    return _finite_float(text, lambda v: v > 0, "a finite positive number")


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0.

    Examples
    --------
    >>> non_negative_float("0")
    0.0
    """
    return _finite_float(text, lambda v: v >= 0, "a finite number >= 0")


def output_problem(path: str | os.PathLike, opt: str) -> str | None:
    """Why output file ``path`` (option ``opt``) cannot be written, or None.

    Asked before a long run: a missing folder, a folder, a symlink loop, no
    permission. The file is opened for appending (nothing in an existing file
    changes); one created only to ask is removed again.

    Examples
    --------
    >>> output_problem("no/such/folder/out.json", "--json")
    'cannot write --json no/such/folder/out.json: no such directory ...'
    """
    if names_a_directory(path):  # resolve() drops the slash: "--g2o keep.txt/" replaced keep.txt
        return f"cannot write {opt} {path}: a file name cannot end with {os.sep} (that names a directory)"
    target = Path(path)
    try:
        real = target.resolve()  # through symlinks: a dangling one names the file it would create
    except (OSError, RuntimeError) as exc:  # a symlink loop (RuntimeError before Python 3.13)
        return f"cannot write {opt} {path}: {exc}"
    parent = real.parent
    if not parent.is_dir():
        return f"cannot write {opt} {path}: no such directory {parent}"
    if real.is_dir():
        return f"cannot write {opt} {path}: it is a directory"
    existed = real.exists()
    try:  # O_NONBLOCK: a FIFO without a reader fails instead of hanging
        os.close(os.open(real, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NONBLOCK", 0), 0o666))
    except OSError as exc:
        return f"cannot write {opt} {path}: {exc.strerror or exc}"
    if not existed:
        real.unlink(missing_ok=True)  # the file made only to ask (a symlink to it stays)
    return None


def check_output(
    parser: argparse.ArgumentParser, path: str | os.PathLike, opt: str = "--json",
    dash: str = "the table goes to standard output",
) -> None:
    """Refuse, before a long run, an output file that cannot be written (:func:`output_problem`).

    ``-`` is refused too: a script prints its table on standard output, so ``-`` there
    would mix the two (``./-`` is a file of that name); ``dash`` says why, in the message.

    Examples
    --------
    >>> import argparse
    >>> check_output(argparse.ArgumentParser(), "out.json")  # a file in this folder: fine
    """
    if os.fspath(path) == "-":
        parser.error(f"{opt} -: {dash}; give a file name (./- for a file named -)")
    problem = output_problem(path, opt)
    if problem:
        parser.error(problem)


def machine() -> dict:
    """What a benchmark's JSON says about the machine it ran on: Python, platform, CPUs.

    Examples
    --------
    >>> sorted(machine())
    ['cpus', 'platform', 'python']
    """
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()}


def write_json(path: str | os.PathLike, report: object) -> None:
    """Write ``report`` as JSON to ``path``, replacing the file whole: written beside it
    (``PATH.partial``), then moved, so an interrupted write never leaves half a file.

    Examples
    --------
    >>> import json, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     write_json(f"{tmp}/r.json", {"rows": [1, 2]})
    ...     print(json.load(open(f"{tmp}/r.json")))
    {'rows': [1, 2]}
    """
    tmp = f"{os.fspath(path)}.partial"
    with open(tmp, "w") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def script_parser(doc: str | None) -> argparse.ArgumentParser:
    """The argument parser of a script whose module docstring is ``doc``: ``--help``
    shows the whole docstring (what the script measures, its columns, units), less its
    ``usage:`` paragraph (argparse prints its own).

    Examples
    --------
    >>> ap = script_parser("Time things.\\n\\nColumns: n, ms.\\n\\nusage: python t.py [--n 5]\\n")
    >>> print(ap.description)
    Time things.
    <BLANKLINE>
    Columns: n, ms.
    """
    paragraphs = (doc or "").strip().split("\n\n")
    kept = [p for p in paragraphs if not p.lstrip().lower().startswith("usage:")]
    return argparse.ArgumentParser(description="\n\n".join(kept), formatter_class=argparse.RawDescriptionHelpFormatter)


def run_script(main: Callable[[], object]) -> None:
    """Run a script's ``main``: an input error from mrslam (a bad config, data that
    cannot be solved) becomes one line on stderr and exit code 2; Ctrl-C one line
    (``SCRIPT: interrupted``) and exit code 130, as from the ``mrslam`` command.

    Examples
    --------
    >>> import contextlib, io
    >>> from mrslam.config import load_config
    >>> stderr = io.StringIO()
    >>> with contextlib.redirect_stderr(stderr):
    ...     try:
    ...         run_script(lambda: load_config("missing.toml"))
    ...     except SystemExit as exc:
    ...         print("exit code", exc.code)
    exit code 2
    >>> print(stderr.getvalue().partition(": error: ")[2], end="")  # after "SCRIPT: error: "
    missing.toml: configuration file not found; built-in configurations: victoria_park, synthetic, synthetic_large
    """
    from .errors import MrslamError, one_line

    name = Path(sys.argv[0]).name
    try:
        main()
    except MrslamError as exc:
        print(f"{name}: error: {one_line(exc)}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)
