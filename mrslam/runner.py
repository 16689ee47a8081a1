"""``mrslam.replay``: run an experiment's protocol through the central manager.

Loads the local maps a configuration asks for (:func:`mrslam.protocol.load_stream`),
submits them in protocol order to a :class:`mrslam.manager.MapManager`, calls
``on_step`` after each submission (the viewer's hook) and, with
``verify=True``, checks after every submission that the incremental basis has
the weight of a batch minimum cycle basis (:func:`mrslam.mcb.depina`) of the
same graph, as the paper did (section V).
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .checks import check_callback, is_integer, shown
from .reports import ReplayResult, StepReport

if TYPE_CHECKING:  # the manager (and gtsam) are imported when first used
    from .manager import MapManager

__all__ = ["demo_run", "replay", "verify_basis"]


def verify_basis(manager: Any, rel_tol: float = 1e-11) -> tuple[bool, bool]:
    """Compare the manager's incremental basis with de Pina's batch MCB of the same graph.

    Returns ``(same_weight, same_cycles)``: minimality is the weight check
    (with tied weights several minimum bases exist, so the cycle sets may
    legitimately differ); ``same_cycles`` says whether they are identical too.
    The weights must agree to ``rel_tol`` (default 1e-11: ten times the
    engine's tie tolerance ``REL_TOL``, so tied bases pass and a basis heavier
    than the minimum by more does not).
    ``same_weight`` also requires the basis's own invariants to hold
    (``CycleBasis.check``: independent simple cycles of the graph with their
    stored weights, N = m - n + c, witnesses orthogonal) and its
    ``weight()`` to be the sum of its cycles' weights; if any of that fails
    both are False. Cost: one de Pina run plus one ``check``, both
    O(N·m) bit operations on small graphs (a few ms for Victoria Park).

    Examples
    --------
    >>> from mrslam import MapManager, default_config
    >>> from mrslam.protocol import load_stream
    >>> config = default_config("synthetic")
    >>> manager = MapManager(config)
    >>> for _, m in load_stream(config).order[:12]:
    ...     _ = manager.submit(m)
    >>> verify_basis(manager)[0]
    True
    """
    from .mcb import depina

    basis = manager.basis
    try:
        basis.check()
    except Exception:  # an AssertionError, or whatever a corrupted basis throws on the way
        return False, False
    graph = basis.graph()
    batch = depina(graph)
    inc = basis.cycles()
    w_batch = sum(c.weight for c in batch)
    w_inc = sum(c.weight for c in inc)
    close = lambda a, b: math.isclose(a, b, rel_tol=rel_tol, abs_tol=1e-12)  # noqa: E731
    same_weight = len(batch) == len(inc) and close(w_batch, w_inc) and close(float(basis.weight()), w_inc)
    as_set = lambda cs: {frozenset(frozenset(e) for e in c.edges) for c in cs}  # noqa: E731
    return same_weight, same_weight and as_set(batch) == as_set(inc)


def demo_run() -> tuple[MapManager, list[StepReport]]:
    """A tiny real two-robot run, for examples and a first look at the reports.

    Two robots walk 95 m each in a 60 x 50 m synthetic park with 60 trees
    (``synthetic_park(robots=2, size=(60, 50), trees=60, distance=95)``); their
    runs are cut into 30 m local maps (three each) and submitted to a new
    :class:`~mrslam.manager.MapManager` with the ``synthetic`` configuration,
    robot 1's maps first, then robot 2's. That order makes robot 2's first map
    a cross-graph candidate that waits, then a graph fusion, map fusions and
    loop closures: one of each kind of report. About 0.1 s.

    Returns
    -------
    manager : MapManager
    steps : list of StepReport
        One report per submission: r1:0, r1:1, r1:2, r2:0, r2:1, r2:2.

    Examples
    --------
    >>> manager, steps = demo_run()
    >>> [str(s.key) for s in steps]
    ['r1:0', 'r1:1', 'r1:2', 'r2:0', 'r2:1', 'r2:2']
    >>> len(steps[3].graph_fusions), len(manager.basis.graphs()), len(manager.basis.cycles())
    (1, 1, 3)
    """
    from .config import default_config
    from .datasets import synthetic_park
    from .localmap import build_local_maps
    from .manager import MapManager

    park = synthetic_park(robots=2, size=(60.0, 50.0), trees=60, distance=95.0)
    manager = MapManager(default_config("synthetic"))
    steps = [
        manager.submit(m)
        for r, run in enumerate(park.runs, 1)
        for m in build_local_maps(run, 30.0, robot=r, keep_remainder=False)
    ]
    return manager, steps


def _check_config(config: Any, need_sections: bool, where: str = "replay") -> None:
    """Raise TypeError unless ``config`` is a configuration (a name or a path is not)."""
    from .config import DEFAULT_CONFIG_NAMES

    how = "mrslam.default_config(name) for a built-in one, mrslam.load_config(path) for a file"
    if isinstance(config, (str, bytes, os.PathLike)):
        hint = (
            f"mrslam.default_config({config!r})" if isinstance(config, str) and config in DEFAULT_CONFIG_NAMES
            else f"mrslam.load_config({os.fsdecode(config)!r})"
        )
        raise TypeError(f"{where}: config must be a Config, not the {type(config).__name__} {config!r}; use {hint}")
    missing = [s for s in ("data", "local_maps", "protocol") if not hasattr(config, s)] if need_sections else []
    if (config is None and need_sections) or missing:  # with a stream, None means the manager's defaults
        lacks = f" (it has no {', '.join(missing)})" if config is not None and missing else ""
        raise TypeError(f"{where}: config must be a Config, got {type(config).__name__}{lacks}; use {how}")


#: What :func:`replay` reads of a stream it is given.
_STREAM_FIELDS = ("maps_by_robot", "order", "source")


def _check_arguments(verify: Any, on_step: Any, progress: Any, stream: Any, on_start: Any = None) -> None:
    """Raise TypeError unless replay's ``verify``, ``on_step``, ``progress``, ``stream`` and
    ``on_start`` are usable.

    Run before any work: a bad hook used to fail only when first called, after
    maps were built and submitted, and a non-bool ``verify`` was taken as true.
    """
    from .protocol import Stream

    if not isinstance(verify, (bool, np.bool_)):
        raise TypeError(f"replay: verify must be True or False, got {shown(verify)}")
    for name, hook, signature in (("on_step", on_step, "(StepReport, MapManager)"), ("progress", progress, "(done, total)"),
                                  ("on_start", on_start, "(Stream)")):
        check_callback("replay", name, hook, signature)
    if stream is not None and not isinstance(stream, Stream):
        missing = [f for f in _STREAM_FIELDS if not hasattr(stream, f)]
        if missing:
            raise TypeError(
                f"replay: stream must be None or a mrslam.protocol.Stream (from mrslam.protocol.load_stream), "
                f"got {shown(stream)} (it has no {', '.join(missing)})"
            )


def replay(
    config: Any,
    verify: bool = False,
    on_step: Callable[[StepReport, Any], None] | None = None,
    *,
    max_steps: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    stream: Any = None,
    on_start: Callable[[Any], None] | None = None,
) -> ReplayResult:
    """Replay a protocol: every local map submitted, in order, to a new :class:`MapManager`.

    Parameters
    ----------
    config : mrslam.config.Config
        From :func:`mrslam.default_config` (a built-in name) or
        :func:`mrslam.load_config` (a file); a name or a path itself is refused.
    verify : bool
        After each submission compare the incremental basis with :func:`mrslam.mcb.depina`.
    on_step : callable(StepReport, MapManager), optional
        Called after each submission (e.g. the rerun viewer). Its exceptions
        propagate, with a note naming the map just submitted.
    max_steps : int, optional
        Stop after this many protocol steps (every robot's first ``max_steps``
        maps); ``summary["steps"]`` is then the number of steps run. Without
        ``stream``, only those maps are kept (:func:`~mrslam.protocol.load_stream`'s
        ``max_steps``), so a synthetic park builds no others.
    progress : callable(done, total), optional
        Passed to :func:`mrslam.protocol.load_stream` while local maps are built.
    stream : mrslam.protocol.Stream, optional
        Use these maps instead of building them (tests reuse one stream).
    on_start : callable(Stream), optional
        Called once with the stream of local maps, before the first submission
        (:meth:`mrslam.viz.Viewer.on_start` takes a synthetic park's ground truth,
        ``stream.truth``, from it). Its exceptions propagate (with a note).

    Returns
    -------
    ReplayResult
        ``summary`` has

        - ``source``: ``"victoria_park"`` (with the file in brackets when
          ``[data] path`` names one) or ``"synthetic"``;
        - ``maps`` (submissions), ``robots``, ``steps`` (protocol steps run);
        - ``fusions_accepted``: node fusions applied (strong overlaps, and the
          pairs that joined or followed a graph fusion), the sum of
          ``len(report.fusions)``; ``loop_closures``: partial overlaps accepted
          as loop-closure factors between distinct nodes, of which ``chords``
          became new basis chords; ``fusions_rejected``: candidates the χ²
          test (or the alignment) refused; ``fusions_redundant``: candidates
          (and pairs of a graph fusion) whose maps were already one node; ``pairs_pending``: cross-graph
          pairs still waiting for partners at the end (``len(manager.pending)``;
          ``manager.counters["pairs_queued"]`` counts every pair that ever waited);
        - ``graph_fusions``, ``graphs`` (left), ``graphs_qr`` (of those, the ones
          whose iSAM2 factors with QR: ``[solver] factorization = "qr"``, or
          ``"auto"`` after Cholesky failed on them), ``nodes``, ``cycles``,
          ``basis_weight``;
        - ``verify_checks``, ``verify_mismatches`` (basis weight differs from
          de Pina's, or ``CycleBasis.check`` fails: :func:`verify_basis`),
          ``verify_identical`` (same cycle sets too);
        - seconds: ``seconds_local_maps`` (building the local maps in this
          call; 0 when ``stream`` is given, whose own ``seconds`` says how
          long its build took),
          ``seconds_match`` (overlaps, alignments, χ² tests),
          ``seconds_basis`` (``CycleBasis`` updates), ``seconds_solve``
          (iSAM2 updates), ``seconds_submit`` (all of ``submit``),
          ``seconds_verify``, ``seconds`` (the whole call);
        - with ground truth (the synthetic park; ``stream.truth``): ``map_error_rmse``
          and ``map_error_max`` (metres) and ``map_heading_rmse`` (radians), the
          errors of the maps' reference poses after aligning each graph to the
          truth rigidly (:func:`mrslam.evaluation.map_accuracy`; graphs of one map
          are left out, and the keys too while every graph has one map).

    Raises
    ------
    TypeError
        ``config`` is not a configuration (e.g. the string ``"victoria_park"``,
        or ``None`` without a ``stream``); the message says which function makes one.
        Or ``verify`` is not a bool (``"no"`` would be true), ``on_step``,
        ``progress`` or ``on_start`` is neither None nor a callable that takes
        its arguments (two, two and one, positionally), or ``stream`` is neither
        None nor a :class:`~mrslam.protocol.Stream` (an object with its
        ``maps_by_robot``, ``order`` and ``source`` will do); the message names
        the argument and shows the value.
    ValueError
        ``max_steps`` is not a positive integer.

    Every argument is checked before any work starts: on a bad one no local
    map is built, no manager made and ``on_step`` never called.

    Examples
    --------
    >>> import mrslam
    >>> res = mrslam.replay(mrslam.default_config("victoria_park"))  # doctest: +SKIP
    >>> res.summary["graphs"]  # doctest: +SKIP
    1
    """
    from .manager import MapManager
    from .protocol import load_stream

    _check_config(config, need_sections=stream is None)
    _check_arguments(verify, on_step, progress, stream, on_start)
    if max_steps is not None and (not is_integer(max_steps) or max_steps < 1):
        raise ValueError(f"replay: max_steps must be a positive integer, got {max_steps!r}")
    t0 = time.perf_counter()
    built_here = stream is None
    if stream is None:
        stream = load_stream(config, progress=progress, max_steps=max_steps)  # builds only what is replayed
    manager = MapManager(config, robots=stream.maps_by_robot.keys())
    if on_start is not None:
        try:
            on_start(stream)
        except Exception as e:
            e.add_note("raised by replay's on_start hook, before the first submission")
            raise
    steps = []
    checks = mismatches = identical = 0
    t_submit = t_verify = 0.0
    phases = {"match": 0.0, "basis": 0.0, "solve": 0.0}
    steps_run = 0
    for step, local_map in stream.order:
        if max_steps is not None and step >= max_steps:
            break
        steps_run = max(steps_run, step + 1)
        ts = time.perf_counter()
        report = manager.submit(local_map, step=step)
        t_submit += time.perf_counter() - ts
        steps.append(report)
        for phase in phases:
            phases[phase] += float(report.timings.get(phase, 0.0))
        if verify:
            tv = time.perf_counter()
            same_weight, same_cycles = verify_basis(manager)
            t_verify += time.perf_counter() - tv
            checks += 1
            mismatches += not same_weight
            identical += same_cycles
        if on_step is not None:
            try:
                on_step(report, manager)
            except Exception as e:
                e.add_note(
                    f"raised by replay's on_step hook after submitting {local_map.key}"
                    f" (step {step}, {len(steps)} maps submitted)"
                )
                raise
    c = manager.counters
    summary = {
        "source": _source(stream, config),
        "maps": len(steps),
        "robots": len(stream.maps_by_robot),
        "steps": steps_run,
        "fusions_accepted": int(c["fusions_accepted"]),
        "loop_closures": int(c["loop_closures"]),
        "chords": int(c["chords"]),
        "fusions_rejected": int(c["fusions_rejected"]),
        "fusions_redundant": int(c["fusions_redundant"]),
        "pairs_pending": len(manager.pending),
        "graph_fusions": int(c["graph_fusions"]),
        "graphs": len(manager.graphs()),
        "graphs_qr": sum(f == "qr" for f in manager.factorizations().values()),
        "nodes": len(manager.basis),
        "cycles": len(manager.basis.cycles()),
        "basis_weight": float(manager.basis.weight()),
        "verify_checks": checks,
        "verify_mismatches": mismatches,
        "verify_identical": identical,
        "seconds_local_maps": float(stream.seconds) if built_here else 0.0,  # a part of "seconds"
        "seconds_match": phases["match"],
        "seconds_basis": phases["basis"],
        "seconds_solve": phases["solve"],
        "seconds_submit": t_submit,
        "seconds_verify": t_verify,
        "seconds": time.perf_counter() - t0,
    }
    truth = getattr(stream, "truth", None)
    if truth:  # the synthetic park: how good the map is (not timed: it is no part of the back end's work)
        summary.update(_accuracy(manager, truth))
    return ReplayResult(summary=summary, steps=tuple(steps), manager=manager)


def _accuracy(manager: Any, truth: Any) -> dict[str, float]:
    """Summary keys for the map's error against ground truth (:func:`mrslam.evaluation.map_accuracy`)."""
    from .evaluation import map_accuracy

    keys = [k for k in manager.maps if k in truth]
    graph_of = {k: manager.root_of(k) for k in keys}
    if len(graph_of) == len(set(graph_of.values())):
        return {}  # no graph of two maps yet: nothing to measure
    acc = map_accuracy({k: manager.estimate(k) for k in keys}, truth, graph_of)
    return {"map_error_rmse": acc.rmse, "map_error_max": acc.max, "map_heading_rmse": acc.heading_rmse}


def _source(stream: Any, config: Any) -> str:
    """The stream's source; a Victoria Park-format file of the user's own is named, not passed off as the park.

    Only Victoria Park reads ``[data] path``: the synthetic park is generated, so
    naming a file there would claim a read that never happened.
    """
    path = getattr(getattr(config, "data", None), "path", "")
    return f"{stream.source} ({path})" if path and stream.source == "victoria_park" else stream.source
