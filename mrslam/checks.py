"""The number tests behind the API's argument checks (one rule everywhere).

A bool is not a number here (``True`` is no length, no count), numpy scalars
are, and an integer too large for a float is not a finite real.

Examples
--------
>>> is_finite_real(2.5), is_finite_real(np.float32(1)), is_finite_real(True), is_finite_real(10**400)
(True, True, False, False)
>>> is_integer(3), is_integer(np.int64(3)), is_integer(3.0), is_integer(False)
(True, True, False, False)
>>> sorted(robot_numbers([2, np.int64(1)], "MapManager"))
[1, 2]
"""

from __future__ import annotations

import inspect
import math
import numbers
import pickle
import re
from typing import Any, Callable, TypeGuard

import numpy as np

__all__ = ["is_finite_real", "is_positive_real", "is_integer", "robot_numbers", "shown", "symmetric", "finite_xyt",
           "holds_bool", "real_array", "apart", "NeedsPickleProtocol2", "MAX_NUMBER", "check_callback"]


def is_real(value: object) -> TypeGuard[float]:  # numpy and Fraction values too: they act as floats
    """A real number: Python or numpy ints and floats (Fractions too), not a bool, not text.

    Examples
    --------
    >>> [is_real(v) for v in (2, 2.5, np.float32(1), float("nan"), True, "3")]
    [True, True, True, True, False, False]
    """
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Real)


def is_finite_real(value: object) -> TypeGuard[float]:  # numpy and Fraction values too: they act as floats
    """A finite real number: Python or numpy ints and floats (Fractions too), not a bool, not text.

    Examples
    --------
    >>> [is_finite_real(v) for v in (2, 2.5, np.float32(1), float("nan"), 10**400, True, "3")]
    [True, True, True, False, False, False, False]
    """
    if not is_real(value):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond float range
        return False


def is_positive_real(value: object) -> TypeGuard[float]:
    """A finite real number > 0 (a length, a scale, a sigma): :func:`is_finite_real` and positive.

    Examples
    --------
    >>> [is_positive_real(v) for v in (0.1, 0, -1.0, float("inf"))]
    [True, False, False, False]
    """
    return is_finite_real(value) and value > 0


def is_integer(value: object) -> TypeGuard[int]:  # numpy integers too
    """An integer: Python or numpy, not a bool (and not a float, even ``3.0``).

    Examples
    --------
    >>> [is_integer(v) for v in (3, np.int64(3), 3.0, True)]
    [True, True, False, False]
    """
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Integral)


#: The largest robot or map index number: 18 digits (``MapKey.parse`` reads no more; it fits a 64-bit integer).
MAX_NUMBER = 10**18 - 1


def _cannot_take(hook: Callable[..., Any], count: int) -> str | None:
    """Why ``hook`` cannot be called with ``count`` positional arguments, or None (also when
    it has no signature to read, as some built-in callables have not: it is called then)."""
    try:
        signature = inspect.signature(hook)
    except (TypeError, ValueError):
        return None
    try:
        signature.bind(*range(count))
    except TypeError as e:
        return f"has the signature {signature} ({e})"
    return None


def check_callback(where: str, name: str, hook: object, signature: str) -> None:
    """Raise TypeError unless ``hook`` is None or a callable that takes the arguments of
    ``signature`` (``"(done, total)"``: two) positionally; before any work, so that a bad
    hook does not fail only when first called, after the work it was to report on.

    Examples
    --------
    >>> check_callback("load_stream", "progress", print, "(done, total)")
    >>> check_callback("load_stream", "progress", "x", "(done, total)")
    Traceback (most recent call last):
    ...
    TypeError: load_stream: progress must be None or a callable(done, total), got 'x' (str)
    """
    if hook is None:
        return
    if not callable(hook):
        raise TypeError(f"{where}: {name} must be None or a callable{signature}, got {shown(hook)}")
    count = 0 if signature == "()" else signature.count(",") + 1
    if (problem := _cannot_take(hook, count)) is not None:
        raise TypeError(f"{where}: {name} is called as {name}{signature}, but {shown(hook)} {problem}")


def robot_numbers(robots: object, where: str) -> frozenset[int]:
    """``robots`` as a set of robot numbers (integers >= 1; robots are 1-based).

    Raises
    ------
    TypeError
        ``robots`` is not an iterable (a string is not one), or holds a
        non-integer (``1.7``, ``True``, ``"2"``); the message starts with ``where``.
    ValueError
        A robot number below 1 or above :data:`MAX_NUMBER`.

    Examples
    --------
    >>> sorted(robot_numbers([2, 1, 2], "MapManager"))
    [1, 2]
    >>> robot_numbers([1.7], "MapManager")
    Traceback (most recent call last):
    ...
    TypeError: MapManager: robots must be ints >= 1, got 1.7 (float)
    """
    if isinstance(robots, (str, bytes)):
        items = None
    else:
        try:
            items = list(robots)  # type: ignore[call-overload]
        except TypeError:
            items = None
    if items is None:
        raise TypeError(f"{where}: robots must be an iterable of robot numbers (ints >= 1), got {shown(robots)}")
    for r in items:
        if not is_integer(r):
            raise TypeError(f"{where}: robots must be ints >= 1, got {shown(r)}")
        if r < 1:
            raise ValueError(f"{where}: robots must be ints >= 1 (robot numbers are 1-based), got {r!r}")
        if r > MAX_NUMBER:  # (and str() of an int beyond 4300 digits fails)
            raise ValueError(f"{where}: robot numbers have at most 18 digits (at most {MAX_NUMBER:,})")
    return frozenset(int(r) for r in items)


def apart(value: float, bound: float) -> str:
    """``value`` with 3 significant digits, or as many more as it takes not to print as ``bound``
    does: a message says "1.0000001e+10 > 1e+10", never "1e+10 > 1e+10".

    Examples
    --------
    >>> apart(0.00123456, 1e-12)
    '0.00123'
    >>> apart(9.9999e-13, 1e-12), apart(1.0000001e10, 1e10)
    ('9.9999e-13', '1.0000001e+10')
    """
    for digits in range(3, 18):
        text = f"{value:.{digits}g}"
        if text != f"{bound:.{digits}g}" and text != f"{bound:g}":
            return text
    return repr(value)


def shown(value: object) -> str:
    """A value for an error message: its repr (shortened to 60 characters) and its type.

    Examples
    --------
    >>> shown("3")
    "'3' (str)"
    >>> len(shown(list(range(100))))
    67
    >>> shown(np.eye(2))  # one line, whatever the repr's line breaks (numpy, gtsam's Pose2)
    'array([[1., 0.], [0., 1.]]) (ndarray)'
    """
    # a message is one line: a line break before a closing bracket, a comma or the end
    # goes, any other becomes one space (gtsam's Pose2 repr ends with one)
    text = re.sub(r"\s*[\r\n]\s*", " ", re.sub(r"\s*[\r\n]\s*(?=[\])},]|$)", "", repr(value)))
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def symmetric(matrices: object) -> np.ndarray:
    """One verdict per matrix of a finite stack ``(k, n, n)``: symmetric to a relative 1e-9.

    Matrix by matrix what ``np.allclose(c, c.T, rtol=1e-9, atol=1e-12 * max|c|)``
    says: the covariance checks' symmetry rule (``mrslam.backend.factors``,
    ``mrslam.datasets.Dataset``), vectorised.

    Examples
    --------
    >>> symmetric([[[1.0, 0.5], [0.5, 1.0]], [[1.0, 0.5], [-0.5, 1.0]]]).tolist()
    [True, False]
    """
    c = np.asarray(matrices, dtype=float)
    k, n = len(c), c.shape[-1]
    cT = np.swapaxes(c, -1, -2)
    scale = np.maximum(1e-300, np.abs(c).reshape(k, n * n).max(axis=1, initial=0.0))[:, None, None]
    return (np.abs(c - cT) <= 1e-12 * scale + 1e-9 * np.abs(cT)).reshape(k, n * n).all(axis=1)


def holds_bool(value: object) -> bool:
    """Whether ``value`` is a bool or holds one (in nested lists and tuples, or an array).

    numpy reads ``[True, 0, 0]`` as an int array and ``(True, 0.5)`` as floats, so a
    dtype check alone lets a bool through as 1 or 0; a bool is not a number here.

    Examples
    --------
    >>> holds_bool([[1, 0], [0, True]]), holds_bool(np.eye(2)), holds_bool(np.zeros(2, bool))
    (True, False, True)
    """
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind == "b" or (value.dtype.kind == "O" and any(map(holds_bool, value.reshape(-1))))
    if isinstance(value, (list, tuple)):
        return any(map(holds_bool, value))
    return False


def real_array(value: object, what: str) -> np.ndarray:
    """``value`` as a new float array of real numbers (Python or numpy ints and floats).

    Raises ``ValueError`` (``"WHAT must be an array of real numbers, got ..."``) for
    text, bools (also one among numbers), complex numbers, other objects, ragged
    nesting and ints too large for a float: ``np.asarray(value, dtype=float)`` read
    "1" and True as 1.0, dropped an imaginary part with a warning, or raised its own
    OverflowError.

    Examples
    --------
    >>> real_array([[1, 2.5]], "points").tolist()
    [[1.0, 2.5]]
    >>> real_array([["1", "0"]], "points")
    Traceback (most recent call last):
    ...
    ValueError: points must be an array of real numbers, got [['1', '0']] (list)
    """
    out = None
    try:
        a = np.asarray(value)
        if a.dtype.kind in "iuf":
            out = None if holds_bool(value) else a.astype(float)
        elif a.dtype.kind == "O" and all(map(is_real, a.reshape(-1))):  # ints beyond int64, Fractions
            out = a.astype(float)
    except (TypeError, ValueError, OverflowError):  # ragged nesting; an int beyond the float range
        out = None
    if out is None:
        raise ValueError(f"{what} must be an array of real numbers, got {shown(value)}")
    return out


def finite_xyt(value: object, what: str) -> tuple[float, float, float]:
    """``(x, y, theta)`` of a pose: a gtsam ``Pose2`` (read through its methods) or three numbers.

    Raises ``ValueError`` (``"WHAT must be three finite numbers (x, y, theta), got ..."``)
    for anything else.

    Examples
    --------
    >>> finite_xyt([1, 2, 0.5], "the pose")
    (1.0, 2.0, 0.5)
    >>> finite_xyt((1.0, float("nan"), 0.0), "the pose of r1:0")
    Traceback (most recent call last):
    ...
    ValueError: the pose of r1:0 must be three finite numbers (x, y, theta), got (1.0, nan, 0.0)
    """
    theta = getattr(value, "theta", None)
    if callable(theta):  # a gtsam Pose2 (duck-typed: this module does not import gtsam)
        value = (value.x(), value.y(), theta())  # type: ignore[attr-defined]
    try:
        raw = np.asarray(value)
        # numbers only: float() took text ("1") and bools (a bool is not a number here)
        numbers_only = not holds_bool(value) and (
            raw.dtype.kind in "iuf" or (raw.dtype.kind == "O" and all(map(is_real, raw.reshape(-1))))
        )
        a = raw.astype(float).reshape(-1) if numbers_only else None
    except (TypeError, ValueError):  # ragged nesting, a number too large for a float
        a = None
    if a is None or a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"{what} must be three finite numbers (x, y, theta), got {value!r}")
    return float(a[0]), float(a[1]), float(a[2])


class NeedsPickleProtocol2:
    """Mixin: pickle protocols 0 and 1 are refused with a clear error.

    gtsam's ``Pose2`` has no reduction for them: pickling an object that holds
    one with protocol 0 or 1 aborts the whole process (pybind11's "instance
    allocation failed"). Protocols 2 to 5 (``pickle``'s default is 4 or 5),
    ``copy`` and ``deepcopy`` are not affected.

    Examples
    --------
    >>> import pickle
    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()
    >>> pickle.dumps(manager, protocol=1)
    Traceback (most recent call last):
    ...
    _pickle.PicklingError: MapManager needs pickle protocol 2 or higher, got 1: ...
    >>> len(pickle.dumps(manager)) > 0
    True
    """

    __slots__ = ()

    def __reduce_ex__(self, protocol):  # type: ignore[no-untyped-def]
        if protocol < 2:
            raise pickle.PicklingError(
                f"{type(self).__name__} needs pickle protocol 2 or higher, got {protocol}: the gtsam Pose2 values"
                " it holds cannot be pickled with protocols 0 and 1 (gtsam would abort the process)"
            )
        return super().__reduce_ex__(protocol)
