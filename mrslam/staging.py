"""Files written whole or not at all: a hidden file beside the target, moved over it.

What the CLI's ``--save``, ``--json`` and ``--g2o`` and :meth:`MapManager.export_g2o
<mrslam.manager.MapManager.export_g2o>` write through, so that a write that fails part-way
(a full disk, an interrupt) leaves an existing file exactly as it was and no new file behind.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["StagedFile", "write_replacing", "names_a_directory"]


def names_a_directory(path: str | os.PathLike | bytes) -> bool:
    """Whether ``path`` ends with a path separator: it names a directory, never a file
    to write (``open("keep.txt/", "w")`` refuses it; ``Path.resolve()`` drops the slash).

    Examples
    --------
    >>> names_a_directory("out/"), names_a_directory("out.json")
    (True, False)
    """
    text = os.fsdecode(os.fspath(path))
    return text.endswith(os.sep) or bool(os.altsep and text.endswith(os.altsep))


class StagedFile:
    """An output goes to a hidden file beside ``final``, moved over it by :meth:`commit`.

    A write that fails before committing leaves an existing file exactly as it
    was and no new file behind (the hidden file is removed on exit). The target
    is resolved first, so a symlink is written through; a target that is not a
    regular file (a device, a FIFO), or a folder where no hidden file can be
    made, is written directly. A new file gets the mode a direct write would
    give it (``0o666 & ~umask``), a replaced one keeps its mode.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "out.txt")
    >>> with StagedFile(path) as staged:
    ...     with open(staged.path, "w") as f:
    ...         _ = f.write("whole")
    ...     os.path.exists(path)  # not yet: the text is in the hidden file
    ...     staged.commit()
    False
    >>> open(path).read()
    'whole'
    """

    def __init__(self, final: str | os.PathLike | bytes | None, suffix: str = "") -> None:
        self.final = None if final is None else os.fsdecode(os.fspath(final))
        self.suffix = suffix
        self.target: Path | None = None
        self.tmp: str | None = None

    @property
    def path(self) -> str | None:
        """Where the output is written until ``commit()``."""
        return self.tmp if self.tmp is not None else self.final

    def __enter__(self) -> Any:
        if not self.final:
            return self
        if names_a_directory(self.final):  # resolve() drops the slash: "keep.txt/" replaced keep.txt
            raise IsADirectoryError(errno.EISDIR, "a file name cannot end with a path separator", self.final)
        target = Path(self.final).resolve()
        if target.exists() and not target.is_file():
            return self  # not a regular file: nothing to keep, nothing to replace
        try:
            fd, tmp = tempfile.mkstemp(prefix=".mrslam-", suffix=f"{self.suffix}.partial", dir=target.parent)
        except OSError:
            return self  # e.g. a folder we may not create files in, but the file itself is writable
        os.close(fd)
        try:
            if target.exists():
                mode = stat.S_IMODE(target.stat().st_mode)
            else:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask
            os.chmod(tmp, mode)
        except OSError:
            pass
        self.target, self.tmp = target, tmp
        return self

    def commit(self) -> None:
        """Move the hidden file over the target (an OSError removes it first)."""
        if self.tmp is not None and self.target is not None:
            tmp, self.tmp = self.tmp, None
            try:
                os.replace(tmp, self.target)
            except OSError:
                Path(tmp).unlink(missing_ok=True)
                raise

    def __exit__(self, *exc: object) -> None:
        if self.tmp is not None:
            Path(self.tmp).unlink(missing_ok=True)
            self.tmp = None


def write_replacing(path: str | os.PathLike | bytes, text: str, encoding: str = "utf-8", suffix: str = "") -> None:
    """Write ``text`` to ``path`` whole or not at all (through a :class:`StagedFile`).

    An OSError names ``path`` (not the hidden file) and keeps its type
    (``FileNotFoundError`` for a missing folder, and so on).

    Examples
    --------
    >>> import os, tempfile
    >>> write_replacing(os.path.join(tempfile.mkdtemp(), "no", "such", "folder.txt"), "x")
    Traceback (most recent call last):
    ...
    FileNotFoundError: [Errno 2] No such file or directory: '...folder.txt'
    """
    final = os.fsdecode(os.fspath(path))
    try:
        with StagedFile(final, suffix) as staged:
            with open(staged.path, "w", encoding=encoding) as f:
                f.write(text)
            staged.commit()
    except OSError as e:
        if e.errno is None:
            raise
        raise OSError(e.errno, e.strerror, final) from None
