"""The paper's multi-robot protocol: dealing local maps to robots and submitting them.

Section V of the paper adapts the single-vehicle Victoria Park run to six
vehicles: its first 99 local maps are dealt consecutively as 21/14/13/13/17/21
maps; no vehicle knows its starting pose (each robot's first map is at
``[0, 0, 0]`` in its own frame); and in step ``k`` every vehicle in turn
passes its ``k``-th map to the central manager (21 steps). The synthetic park
gives each robot its own run, so there the counts are simply how many maps
each run gives (unless the configuration fixes them).

:func:`deal` and :func:`schedule` are pure; :func:`load_stream` is the one
entry point that goes from a :class:`~mrslam.config.Config` to the stream of
maps the manager consumes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .checks import MAX_NUMBER, check_callback, is_integer, shown
from .errors import ConfigError, DataError
from .keys import MapKey
from .localmap import LocalMap

if TYPE_CHECKING:  # pragma: no cover
    from .config import Config

__all__ = ["PAPER_COUNTS", "Stream", "deal", "rekey", "schedule", "load_stream"]

#: Maps per vehicle in the paper's Victoria Park experiment (section V).
PAPER_COUNTS = (21, 14, 13, 13, 17, 21)


def rekey(local_map: LocalMap, robot: int, index: int) -> LocalMap:
    """The same map under a new robot and index (a new object; the map is frozen).

    Parameters
    ----------
    local_map : LocalMap
    robot : int
        The new robot number: an integer >= 1 (robots are 1-based; numpy
        integers too; not a bool, a float or text), as
        :func:`mrslam.checks.robot_numbers` takes them.
    index : int
        The new index: an integer >= 0 (likewise).

    Raises
    ------
    TypeError
        ``robot`` or ``index`` is not an integer (``2.7`` is not robot 2,
        ``True`` not robot 1, ``"3"`` not robot 3).
    ValueError
        ``robot`` below 1 or ``index`` below 0, or either above
        :data:`mrslam.checks.MAX_NUMBER` (18 digits: what ``submit`` takes).

    Examples
    --------
    >>> from mrslam.datasets import synthetic_park
    >>> from mrslam.localmap import build_local_maps
    >>> m = build_local_maps(synthetic_park(robots=1, distance=45.0).runs[0], keep_remainder=False)[0]
    >>> str(rekey(m, 3, 5).key)
    'r3:5'
    >>> rekey(m, 2.7, 0)
    Traceback (most recent call last):
    ...
    TypeError: rekey: robot must be an int >= 1, got 2.7 (float)
    """
    for name, value, least in (("robot", robot, 1), ("index", index, 0)):
        if not is_integer(value):
            raise TypeError(f"rekey: {name} must be an int >= {least}, got {shown(value)}")
        if value < least:
            raise ValueError(f"rekey: {name} must be an int >= {least}, got {value!r}")
        if value > MAX_NUMBER:  # what submit takes (and str() of an int beyond 4300 digits fails)
            raise ValueError(f"rekey: {name} numbers have at most 18 digits (at most {MAX_NUMBER:,})")
    return dataclasses.replace(local_map, robot=int(robot), index=int(index), key=MapKey(int(robot), int(index)))


def deal(
    maps: Sequence[LocalMap],
    counts: Sequence[int] = PAPER_COUNTS,
    remainder: str = "drop",
) -> dict[int, list[LocalMap]]:
    """Deal one run's consecutive maps to robots ``1..len(counts)``.

    Robot ``r`` gets the next ``counts[r - 1]`` maps, re-keyed so that its
    maps are ``MapKey(r, 0), MapKey(r, 1), ...``. Each map stays in its own
    frame, so robot ``r``'s first map is at ``[0, 0, 0]`` of robot ``r``'s frame:
    where the robots start is unknown to them.

    Parameters
    ----------
    maps : sequence of LocalMap
        Consecutive local maps of one run.
    counts : sequence of int
        Maps per robot; the paper's 21/14/13/13/17/21 by default.
    remainder : {"drop", "last_robot", "extra_robot"}
        What happens to maps beyond ``sum(counts)``: dropped (the paper uses
        99 maps), appended to the last robot, or dealt to one more robot.

    Returns
    -------
    dict[int, list[LocalMap]]
        Robot number (1-based) to its maps, in order.

    Raises
    ------
    ConfigError
        If the counts are not positive, need more maps than given, or the
        remainder policy is unknown.

    Examples
    --------
    >>> from mrslam.datasets import synthetic_park
    >>> from mrslam.localmap import build_local_maps
    >>> maps = build_local_maps(synthetic_park(robots=1, distance=200.0).runs[0], 30.0)
    >>> dealt = deal(maps, counts=(3, 2), remainder="extra_robot")
    >>> {r: [m.index for m in ms] for r, ms in dealt.items()}
    {1: [0, 1, 2], 2: [0, 1], 3: [0, 1]}
    """
    given = list(counts)
    if not given or any(not is_integer(c) or c < 1 for c in given):  # int() turned 2.5 into 2
        raise ConfigError(f"[protocol] maps_per_robot: must be positive integer counts, got {given}")
    counts = [int(c) for c in given]
    if remainder not in ("drop", "last_robot", "extra_robot"):
        raise ConfigError(
            f"[protocol] remainder: unknown policy {remainder!r}; valid: drop, last_robot, extra_robot"
        )
    need = sum(counts)
    if need > len(maps):
        raise ConfigError(f"[protocol] maps_per_robot: {counts} need {need} maps, the data give {len(maps)}")
    dealt: dict[int, list[LocalMap]] = {}
    start = 0
    for r, c in enumerate(counts, start=1):
        dealt[r] = [rekey(m, r, i) for i, m in enumerate(maps[start : start + c])]
        start += c
    extra = list(maps[start:])
    if extra and remainder == "last_robot":
        r, base = len(counts), len(dealt[len(counts)])
        dealt[r].extend([rekey(m, r, base + i) for i, m in enumerate(extra)])
    elif extra and remainder == "extra_robot":
        r = len(counts) + 1
        dealt[r] = [rekey(m, r, i) for i, m in enumerate(extra)]
    return dealt


def schedule(maps_by_robot: Mapping[int, Sequence[LocalMap]]) -> list[tuple[int, LocalMap]]:
    """Submission order: in step ``k`` each robot, in ascending order, submits its ``k``-th map.

    Steps are 0-based, so a map's step equals its index; a robot that has
    run out of maps is skipped. With the paper's counts that is 21 steps and
    99 submissions (section V).

    Parameters
    ----------
    maps_by_robot : mapping of int to sequence of LocalMap

    Returns
    -------
    list[tuple[int, LocalMap]]
        ``(step, map)`` pairs in submission order.

    Examples
    --------
    >>> from types import SimpleNamespace as M
    >>> order = schedule({1: [M(key="r1:0"), M(key="r1:1")], 2: [M(key="r2:0")]})
    >>> [(step, m.key) for step, m in order]
    [(0, 'r1:0'), (0, 'r2:0'), (1, 'r1:1')]
    """
    robots = sorted(maps_by_robot)
    steps = max((len(maps_by_robot[r]) for r in robots), default=0)
    return [(k, maps_by_robot[r][k]) for k in range(steps) for r in robots if k < len(maps_by_robot[r])]


@dataclass(frozen=True, eq=False)
class Stream:
    """The maps of one experiment, ready to be submitted to the manager.

    Attributes
    ----------
    maps_by_robot : dict[int, list[LocalMap]]
        Robot (1-based) to its maps, ``index`` 0, 1, ...
    order : list[tuple[int, LocalMap]]
        :func:`schedule` of ``maps_by_robot``: ``(step, map)`` in submission order.
    source : str
        ``"victoria_park"`` or ``"synthetic"``.
    seconds : float
        Wall time spent building the local maps.
    truth : dict[MapKey, numpy.ndarray] or None
        Synthetic park only: each map's true reference pose ``(x, y, theta)``
        in the world frame.
    true_trees : dict[int, numpy.ndarray] or None
        Synthetic park only: each tree's true ``(x, y)`` in the world frame.

    Examples
    --------
    >>> from mrslam.config import config_from_dict
    >>> from mrslam.keys import MapKey
    >>> config = config_from_dict({"data": {"source": "synthetic", "synthetic": {"robots": 2, "distance": 65.0}},
    ...                            "local_maps": {"segment_length": 30.0, "odometry_sigma_scale": 1.0},
    ...                            "protocol": {"maps_per_robot": []}})
    >>> stream = load_stream(config)
    >>> stream.num_maps, stream.steps, [str(m.key) for _, m in stream.order]
    (4, 2, ['r1:0', 'r2:0', 'r1:1', 'r2:1'])
    >>> stream.truth[MapKey(2, 0)].round(1).tolist(), len(stream.true_trees)  # r2:0's true pose; trees
    ([124.0, 22.5, 0.7], 200)
    """

    maps_by_robot: dict[int, list[LocalMap]]
    order: list[tuple[int, LocalMap]]
    source: str
    seconds: float
    truth: dict[MapKey, np.ndarray] | None = None
    true_trees: dict[int, np.ndarray] | None = None

    @property
    def num_maps(self) -> int:
        """Number of maps in the stream."""
        return len(self.order)

    @property
    def steps(self) -> int:
        """Number of protocol steps."""
        return 1 + max((step for step, _ in self.order), default=-1)


def _pose_index(pose_ids: np.ndarray, pose_id: int) -> int:
    i = int(np.searchsorted(pose_ids, pose_id))
    if i >= len(pose_ids) or pose_ids[i] != pose_id:  # pose ids of our data sets are increasing
        i = int(np.flatnonzero(pose_ids == pose_id)[0])
    return i


def _no_local_map(segment_length: float, keep_remainder: bool, runs: str) -> ConfigError:
    """The error for data that give no local map at all; ``runs`` says how long they are."""
    dropped = "" if keep_remainder else " (keep_remainder = false drops a shorter last piece)"
    return ConfigError(f"[local_maps] segment_length: {segment_length:g} m gives no local map: {runs}{dropped}")


def load_stream(
    config: "Config", progress: Callable[[int, int], None] | None = None, max_steps: int | None = None
) -> Stream:
    """Build the local maps a configuration asks for and deal them to robots.

    Victoria Park: the run is cut into ``[local_maps] segment_length`` maps
    and dealt with ``[protocol] maps_per_robot`` (empty: all to robot 1) and
    ``remainder``. Synthetic park: robot ``r``'s maps come from its own run;
    ``maps_per_robot``, if not empty, keeps only the first so many of each
    robot's maps.

    Only maps that are kept are built: a synthetic robot's first
    ``maps_per_robot`` maps, and with ``remainder = "drop"`` Victoria Park's
    first ``sum(maps_per_robot)``. Each local map is solved on its own, so
    they are the maps a full build would give, bit for bit.

    Parameters
    ----------
    config : mrslam.config.Config
    progress : callable(done, total), optional
        Called after each local map is built; ``total`` is the number of maps
        built over all runs: the number the stream keeps, except with
        ``max_steps`` on Victoria Park (below), where more are built.
    max_steps : int, optional
        Keep only the first ``max_steps`` protocol steps: every robot's first
        ``max_steps`` maps. A synthetic robot's later maps are not built;
        Victoria Park's are (they are cut from one run, and the whole build
        takes under a second), then left out. The configuration is checked
        as a whole either way.

    Returns
    -------
    Stream

    Raises
    ------
    TypeError
        ``config`` is not a configuration (a name, a path, None), or
        ``progress`` is neither None nor a callable of two arguments; before
        any map is built.
    ConfigError
        If the protocol asks for more maps than the data give, or the data
        give no local map at all (``segment_length`` longer than every run),
        or (a config built in Python) ``maps_per_robot`` or ``remainder`` is
        not one the loader takes; the last two before any map is built.
    DataError
        If the data file cannot be read or is malformed (the message names
        the file, and ``[data] path`` when the config gave it).

    Examples
    --------
    >>> from mrslam.config import default_config
    >>> s = load_stream(default_config("victoria_park"))
    >>> {r: len(ms) for r, ms in s.maps_by_robot.items()}, s.steps
    ({1: 21, 2: 14, 3: 13, 4: 13, 5: 17, 6: 21}, 21)
    """
    from .config import REMAINDER_POLICIES
    from .datasets import se2, synthetic_park, victoria_park
    from .localmap import build_local_maps, segment_run
    from .runner import _check_config

    # before any map is built (they failed after the first: 'str' object is not callable)
    _check_config(config, need_sections=True, where="load_stream")
    check_callback("load_stream", "progress", progress, "(done, total)")
    seg_len = config.local_maps.segment_length
    keep = config.local_maps.keep_remainder
    odo = getattr(config.local_maps, "odometry_sigma_scale", 1.0)
    counts = tuple(config.protocol.maps_per_robot)
    # load_config checks the counts; a config built in Python may not have been
    if any(not is_integer(c) or c < 1 for c in counts):
        raise ConfigError(f"[protocol] maps_per_robot: counts must be positive integers, got {list(counts)}")
    counts = tuple(int(c) for c in counts)
    if getattr(config.protocol, "remainder", "drop") not in REMAINDER_POLICIES:  # (deal said so after the build)
        raise ConfigError(
            f"[protocol] remainder: must be one of {', '.join(REMAINDER_POLICIES)}, got {config.protocol.remainder!r}"
        )
    if max_steps is not None and (not is_integer(max_steps) or max_steps < 1):
        raise ValueError(f"load_stream: max_steps must be a positive integer, got {max_steps!r}")
    if config.data.source == "victoria_park":
        try:
            data = victoria_park(config.data.path or None)
        except DataError as exc:  # say which setting named that file
            if not config.data.path:
                raise
            raise DataError(f"[data] path: {exc}") from exc
        # the maps deal would drop are not built (if the data give fewer, deal says so)
        limit = sum(counts) if counts and config.protocol.remainder == "drop" else None
        t0 = time.perf_counter()
        maps = build_local_maps(
            data, seg_len, robot=1, progress=progress, keep_remainder=keep, odometry_sigma_scale=odo, max_maps=limit
        )
        seconds = time.perf_counter() - t0
        if not maps:
            raise _no_local_map(seg_len, keep, f"the run is {data.distance:.1f} m")
        dealt = deal(maps, counts, config.protocol.remainder) if counts else {1: maps}
        if max_steps is not None:
            dealt = {r: ms[:max_steps] for r, ms in dealt.items()}
        return Stream(dealt, schedule(dealt), "victoria_park", seconds)

    if config.data.source != "synthetic":  # Config validates this; a hand-built one may not
        raise ConfigError(f"[data] source: unknown data source {config.data.source!r}; valid: victoria_park, synthetic")
    park = synthetic_park(**config.data.synthetic.park_arguments())
    if counts and len(counts) != park.robots:
        raise ConfigError(
            f"[protocol] maps_per_robot: {len(counts)} counts for {park.robots} synthetic robots "
            "(give one count per robot, or [] for as many as each run gives)"
        )
    totals = [sum(1 for s in segment_run(run, seg_len) if keep or s.full) for run in park.runs]
    if not any(totals):
        raise _no_local_map(seg_len, keep, f"the longest synthetic run is {max(r.distance for r in park.runs):.1f} m")
    if counts:
        for r, (c, have) in enumerate(zip(counts, totals), start=1):
            if c > have:
                raise ConfigError(f"[protocol] maps_per_robot: robot {r} needs {c} maps, its run gives {have}")
    keep_counts = list(counts) if counts else totals
    if max_steps is not None:
        keep_counts = [min(c, max_steps) for c in keep_counts]
    grand_total = sum(keep_counts)
    done = 0

    def _progress(k: int, _total: int) -> None:
        if progress is not None:
            progress(done + k, grand_total)

    by_robot: dict[int, list[LocalMap]] = {}
    truth: dict[MapKey, np.ndarray] = {}
    seconds = 0.0
    for r, run in enumerate(park.runs, start=1):
        t0 = time.perf_counter()
        maps = build_local_maps(
            run, seg_len, robot=r, progress=_progress, keep_remainder=keep, odometry_sigma_scale=odo,
            max_maps=keep_counts[r - 1],
        )
        seconds += time.perf_counter() - t0
        by_robot[r] = maps
        done += len(maps)
        true = park.true_poses[r - 1]
        for m in maps:
            pose = np.array(true[_pose_index(run.pose_ids, m.pose_ids[0])], dtype=float)
            pose[2] = float(se2.wrap_angle(pose[2]))
            pose.setflags(write=False)
            truth[m.key] = pose
    return Stream(by_robot, schedule(by_robot), "synthetic", seconds, truth, park.tree_positions())
