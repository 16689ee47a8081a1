"""Reader for gtsam's planar landmark format, and the Victoria Park data set.

The gtsam wheel ships Victoria Park as ``victoria_park.txt``: a single run of
6,969 poses with odometry, and 3,640 sightings of 151 trees with known data
association. Two line types occur::

    ODOMETRY id1 id2 dx dy dtheta  cxx cxy cxt cyy cyt ctt
    LANDMARK pose tree  x y  vxx vxy vyy

ODOMETRY is the pose of ``id2`` in the frame of ``id1`` with the upper
triangle of its covariance. LANDMARK is the tree's position in the robot
frame with the upper triangle of a 2x2 covariance. Pose and tree ids share one
counter (a tree id is never a pose id).

LANDMARK lines are converted exactly as ``gtsam.load2D`` does (gtsam
``slam/dataset.cpp``), so a graph built from this reader equals gtsam's:
bearing ``atan2(y, x)``, range ``hypot(x, y)``; if ``|vxx - vyy| < 1e-4`` the
covariance is read as the uncertainty at 10 m, giving
``bearing_sigma = sqrt(vxx / 10)`` and ``range_sigma = sqrt(vxx)``; otherwise
gtsam (and this reader) fall back to unit sigmas. For Victoria Park
(``vxx = vyy = 0.4``) that is 0.2 rad and 0.632 m.

Ids are integers in ``[0, 2**56)`` (gtsam's ``Symbol`` index, which the local
maps use for trees). An ODOMETRY covariance, which the solver uses as it is,
must be positive definite with eigenvalues in :data:`COVARIANCE_RANGE` and a
condition number of at most :data:`MAX_CONDITION` (Victoria Park's: 4e-6 to
1e-4, conditions up to 25); a LANDMARK covariance must be positive definite,
and its ``vxx``, when the sigmas are derived from it, in :data:`COVARIANCE_RANGE`.
So a file that could only fail later, in a solver, fails here with its line.
The file must be a regular file (not a directory, a device such as
``/dev/zero`` or a pipe) of at most :data:`MAX_FILE_BYTES` (1 GiB).

Nothing here imports gtsam except :func:`victoria_park_path`, which asks the
installed wheel where its copy of the file is.
"""

from __future__ import annotations

import codecs
import math
import os
import re
import stat
from pathlib import Path

import numpy as np

from ..checks import apart
from ..errors import DataError
from .dataset import MAX_ID, Dataset, make_observations

__all__ = ["read_dataset", "victoria_park", "victoria_park_path", "COVARIANCE_RANGE", "MAX_CONDITION", "MAX_FILE_BYTES"]

_ODOMETRY_FIELDS = 12
_LANDMARK_FIELDS = 8
#: What Python's str.split() takes for whitespace and C's isspace (gtsam's reader) does not.
_SEPARATORS = re.compile("[\x1c-\x1f]")
#: Accepted eigenvalues of an ODOMETRY covariance, and LANDMARK ``vxx`` when the sigmas come from it (units squared).
COVARIANCE_RANGE = (1e-12, 1e12)
#: Largest accepted ratio of a covariance's largest to smallest eigenvalue.
MAX_CONDITION = 1e10
#: Largest data file :func:`read_dataset` reads, bytes: 1 GiB (Victoria Park's is 0.7 MB). Reading
#: takes about 15 times a file's size in memory (measured), so a file this large needs about 16 GB.
MAX_FILE_BYTES = 2**30


def victoria_park_path() -> Path:
    """Path of ``victoria_park.txt`` inside the installed gtsam wheel.

    Raises
    ------
    DataError
        If the installed gtsam does not ship the file.

    Examples
    --------
    >>> victoria_park_path().name
    'victoria_park.txt'
    """
    import gtsam  # the only reason this module touches gtsam: the wheel owns the data

    try:
        path = gtsam.findExampleDataFile("victoria_park.txt")
    except (RuntimeError, ValueError) as exc:  # gtsam raises when the file is missing
        raise DataError(f"gtsam does not ship victoria_park.txt: {exc}") from None
    return Path(path)


def victoria_park(path: str | os.PathLike | None = None) -> Dataset:
    """The Victoria Park data set as a :class:`Dataset`.

    Parameters
    ----------
    path : path-like, optional
        A file in the same format; defaults to gtsam's bundled copy.

    Returns
    -------
    Dataset
        6,969 poses, 6,968 odometry steps (about 4,027 m), 3,640 observations
        of 151 trees, for the bundled file.

    Raises
    ------
    DataError
        As :func:`read_dataset`: if the file is not a regular file, is larger
        than :data:`MAX_FILE_BYTES`, cannot be read or is malformed.

    Examples
    --------
    >>> vp = victoria_park()
    >>> vp.num_poses, len(vp.tree_ids), len(vp.observations)
    (6969, 151, 3640)
    """
    p = victoria_park_path() if path is None else Path(path)
    return read_dataset(p, name="victoria_park")


def _plain(tokens) -> bool:
    """No ``_``: Python's int() and float() also read "1_0"; the format does not (a line with
    a non-ASCII character, such as a non-ASCII digit, is refused before its tokens are read)."""
    return all("_" not in t for t in tokens)


def _floats(tokens, where: str, what: str) -> list[float]:
    try:
        if not _plain(tokens):
            raise ValueError
        values = [float(t) for t in tokens]
    except ValueError:
        raise DataError(f"{where}: {what} must be numbers, got {' '.join(tokens)!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise DataError(f"{where}: {what} must be finite, got {' '.join(tokens)!r}")
    return values


def _ints(tokens, where: str, what: str) -> list[int]:
    try:
        if not _plain(tokens):  # int() takes "9_999"; the format does not
            raise ValueError
        values = [int(t) for t in tokens]
    except ValueError:
        raise DataError(f"{where}: {what} must be integers, got {' '.join(tokens)!r}") from None
    if not all(0 <= v <= MAX_ID for v in values):
        raise DataError(f"{where}: {what} must be in [0, 2**56), got {' '.join(tokens)!r}")
    return values


def _covariance_problem(eigenvalues: np.ndarray) -> str | None:
    """Why a covariance with these eigenvalues (ascending) is refused, or None."""
    lo, hi = COVARIANCE_RANGE
    if not np.all(np.isfinite(eigenvalues)):
        return f"has entries too large to factor (beyond {hi:g})"
    if eigenvalues[0] <= 0.0:
        return "is not positive definite"
    if eigenvalues[0] < lo or eigenvalues[-1] > hi:
        low = apart(eigenvalues[0], lo) if eigenvalues[0] < lo else f"{eigenvalues[0]:.3g}"
        high = apart(eigenvalues[-1], hi) if eigenvalues[-1] > hi else f"{eigenvalues[-1]:.3g}"
        return f"has eigenvalues {low}..{high}, outside [{lo:g}, {hi:g}]"
    if eigenvalues[-1] > MAX_CONDITION * eigenvalues[0]:
        return (
            f"is too ill-conditioned to solve with (condition number "
            f"{apart(eigenvalues[-1] / eigenvalues[0], MAX_CONDITION)} > {MAX_CONDITION:g})"
        )
    return None


_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a pipe"),
    (stat.S_ISSOCK, "a socket"),
)


def _read_text(path: Path) -> str:
    """The text of data file ``path``: a regular file of at most :data:`MAX_FILE_BYTES`, UTF-8 (a BOM skipped).

    Opened without blocking (a pipe would wait for a writer), then checked on
    the open file, and read in chunks up to the limit (a file that grows while
    it is read, or a ``/proc`` file that says it is empty, is not read past it).
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise DataError(f"{path}: cannot read data file: {exc.strerror or exc}") from None
    except ValueError:  # "embedded null byte": no file has such a name
        raise DataError(f"{str(path)!r}: not a data file path: it contains a NUL character") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):  # on the descriptor: open() would refuse a directory with its own OSError
            kind = next((what for test, what in _FILE_KINDS if test(info.st_mode)), "not a regular file")
            raise DataError(f"{path}: cannot read data file: it is {kind}, not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise DataError(
                f"{path}: data file is {info.st_size:,} bytes, larger than the {MAX_FILE_BYTES:,} "
                "read_dataset reads (MAX_FILE_BYTES)"
            )
        chunks, size = [], 0
        with open(fd, "rb", buffering=0, closefd=False) as f:
            while chunk := f.read(min(1 << 24, MAX_FILE_BYTES + 1 - size)):
                chunks.append(chunk)
                size += len(chunk)
                if size > MAX_FILE_BYTES:
                    raise DataError(
                        f"{path}: data file is larger than the {MAX_FILE_BYTES:,} bytes read_dataset reads "
                        "(MAX_FILE_BYTES)"
                    )
    except OSError as exc:
        raise DataError(f"{path}: cannot read data file: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    bom = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        return data.decode("utf-8-sig")  # not the locale's: the format is ASCII (a BOM is skipped)
    except UnicodeDecodeError as exc:
        raise DataError(
            f"{path}: not a text data file (not UTF-8): byte 0x{exc.object[exc.start]:02x} at offset {bom + exc.start}"
        ) from None


def read_dataset(path: str | os.PathLike, name: str | None = None) -> Dataset:
    """Read a planar ODOMETRY/LANDMARK file (gtsam's ``load2D`` format) into a :class:`Dataset`.

    The ODOMETRY lines must form one chain (each line starts at the pose the
    previous one ended at); a LANDMARK line must refer to a pose already
    introduced. Blank lines and lines starting with ``#`` are skipped.

    Parameters
    ----------
    path : path-like
        The file.
    name : str, optional
        Name of the data set; defaults to the file's stem.

    Returns
    -------
    Dataset

    Raises
    ------
    DataError
        If the file cannot be read, is not a regular file (a directory, a
        device such as ``/dev/zero``, a pipe), is larger than
        :data:`MAX_FILE_BYTES` or is not UTF-8 text (the message starts with
        ``FILE:``), if the path is not one (it contains a NUL character), or
        on any malformed line (``FILE:LINE:``).

    Examples
    --------
    >>> from pathlib import Path
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "tiny.txt"
    ...     _ = path.write_text("ODOMETRY 0 1 1 0 0 1e-4 0 0 1e-4 0 1e-4\\n"
    ...                         "LANDMARK 1 2 3 4 0.4 0 0.4\\n")
    ...     d = read_dataset(path)
    >>> d.pose_ids.tolist(), float(d.observations["range"][0])
    ([0, 1], 5.0)
    """
    path = Path(path)
    text = _read_text(path)

    pose_ids: list[int] = []
    index_of: dict[int, int] = {}
    tree_set: set[int] = set()
    odometry: list[list[float]] = []
    covariances: list[list[list[float]]] = []
    odometry_lines: list[int] = []
    obs_cols: tuple[list, ...] = ([], [], [], [], [], [])

    # lines end at "\n" only, as gtsam.load2D reads them: str.splitlines() also broke them at \f, \v,
    # \x1c-\x1e, \x85 and \u2028-9 (an error then named the wrong line, and \x85 between two records
    # made two lines of one, which gtsam reads otherwise)
    for lineno, line in enumerate(text.split("\n"), start=1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        where = f"{path}:{lineno}"
        if not line.isascii():  # str.split() also splits at a no-break space; gtsam.load2D does not
            at = next(i for i, ch in enumerate(line) if not ch.isascii())
            raise DataError(f"{where}: a non-ASCII character {line[at]!r} at column {at + 1} (the format is ASCII)")
        odd = _SEPARATORS.search(line)  # str.split() splits at these, C's isspace (gtsam) does not
        if odd:
            raise DataError(f"{where}: a control character {odd.group()!r} at column {odd.start() + 1}")
        tag = tokens[0]
        if tag == "ODOMETRY":
            if len(tokens) != _ODOMETRY_FIELDS:
                raise DataError(
                    f"{where}: ODOMETRY needs {_ODOMETRY_FIELDS - 1} fields "
                    f"(id1 id2 dx dy dtheta and 6 covariance entries), got {len(tokens) - 1}"
                )
            id1, id2 = _ints(tokens[1:3], where, "ODOMETRY ids")
            dx, dy, dt, cxx, cxy, cxt, cyy, cyt, ctt = _floats(tokens[3:], where, "ODOMETRY values")
            if not pose_ids:
                pose_ids.append(id1)
                index_of[id1] = 0
            elif id1 != pose_ids[-1]:
                raise DataError(
                    f"{where}: ODOMETRY starts at pose {id1} but the chain ends at pose {pose_ids[-1]} "
                    "(odometry must form one chain)"
                )
            if id2 in index_of or id2 in tree_set or id2 == id1:
                raise DataError(f"{where}: ODOMETRY ends at id {id2}, which is already used")
            index_of[id2] = len(pose_ids)
            pose_ids.append(id2)
            odometry.append([dx, dy, dt])
            covariances.append([[cxx, cxy, cxt], [cxy, cyy, cyt], [cxt, cyt, ctt]])
            odometry_lines.append(lineno)
        elif tag == "LANDMARK":
            if len(tokens) != _LANDMARK_FIELDS:
                raise DataError(
                    f"{where}: LANDMARK needs {_LANDMARK_FIELDS - 1} fields "
                    f"(pose tree x y and 3 covariance entries), got {len(tokens) - 1}"
                )
            pose, tree = _ints(tokens[1:3], where, "LANDMARK ids")
            x, y, vxx, vxy, vyy = _floats(tokens[3:], where, "LANDMARK values")
            if pose not in index_of:
                raise DataError(f"{where}: LANDMARK refers to pose {pose}, which no ODOMETRY line has introduced")
            if tree in index_of:
                raise DataError(f"{where}: LANDMARK tree id {tree} is also a pose id (they share one counter)")
            # positive definite (eigenvalues in closed form: no product to overflow or underflow);
            # only vxx is used (as gtsam.load2D does, below), so only it must be a usable variance
            mid, half = vxx / 2.0 + vyy / 2.0, math.hypot(vxx / 2.0 - vyy / 2.0, vxy)
            if not mid - half > 0.0:
                raise DataError(f"{where}: LANDMARK covariance is not positive definite")
            lo, hi = COVARIANCE_RANGE
            if abs(vxx - vyy) < 1e-4 and not lo <= vxx <= hi:
                raise DataError(
                    f"{where}: LANDMARK variance vxx = {apart(vxx, lo if vxx < lo else hi)} (the sightings' sigmas come from it) "
                    f"is outside [{lo:g}, {hi:g}]"
                )
            rng = math.hypot(x, y)
            if rng == 0.0:
                raise DataError(f"{where}: LANDMARK at the robot's own position (range 0)")
            # Same conversion as gtsam.load2D (see the module docstring).
            if abs(vxx - vyy) < 1e-4:
                bearing_sigma, range_sigma = math.sqrt(vxx / 10.0), math.sqrt(vxx)
            else:
                bearing_sigma, range_sigma = 1.0, 1.0
            tree_set.add(tree)
            for col, v in zip(obs_cols, (index_of[pose], tree, math.atan2(y, x), rng, bearing_sigma, range_sigma)):
                col.append(v)
        else:
            raise DataError(f"{where}: unknown line type {tag!r} (expected ODOMETRY or LANDMARK)")

    if len(pose_ids) < 2:
        raise DataError(f"{path}: no ODOMETRY lines: a run needs at least 2 poses")
    cov = np.array(covariances, dtype=float)
    lo, hi = COVARIANCE_RANGE
    with np.errstate(all="ignore"):  # entries near float's range: refused below, without a warning
        eig = np.linalg.eigvalsh(cov)  # in bulk: fast; then the first refused line
        bad = np.flatnonzero(
            ~np.isfinite(eig).all(axis=1) | (eig[:, 0] < lo) | (eig[:, -1] > hi) | (eig[:, -1] > MAX_CONDITION * eig[:, 0])
        )
    if len(bad):
        problem = _covariance_problem(eig[bad[0]])
        raise DataError(f"{path}:{odometry_lines[bad[0]]}: ODOMETRY covariance {problem}")
    return Dataset(
        name=name or path.stem,
        source=str(path),
        pose_ids=np.array(pose_ids, dtype=np.int64),
        odometry=np.array(odometry, dtype=float),
        odometry_covariances=cov,
        observations=make_observations(*obs_cols),
    )
