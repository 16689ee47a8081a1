"""Where things live in the recording: timelines, entity paths, colours, the blueprint.

Everything the viewer logs goes under one of the paths below, so the layout
(:func:`blueprint`), the logging functions (:mod:`mrslam.viz.log`) and the
tests agree on one hierarchy::

    world/                      2D map view (metres, frame of each graph's root; y up:
                                a static Transform3D flips the view's y, see WORLD_Y_UP)
      landmark/trees            tree positions, coloured by graph
      robot/robot_<i>/trajectory     map references of robot i, in order
      robot/robot_<i>/references     the same, as points (hover for the key)
      graph/branches            spanning-tree edges  (thin, grey)
      graph/chords              chords               (thick, orange)
      graph/fused               fused nodes          (large white points)
      basis/cycle               every basis cycle as a closed line strip
      truth/references          ground truth of the map references (synthetic parks), fitted per graph
      truth/errors              a segment from each map's estimate to its true place
      regional/                 the latest regional map (poses, trees, cycle)
    graph/                      graph view of the map graph
      branches                  nodes + directed tree edges (root -> leaves)
      chords                    the same nodes + undirected chords
    series/basis/               time series, one view each: size, weight, update time
    events                      one text line per fusion / graph fusion
"""

from __future__ import annotations

__all__ = [
    "STEP_TIMELINE",
    "SUBMISSION_TIMELINE",
    "WORLD",
    "WORLD_Y_UP",
    "LANDMARKS",
    "ROBOTS",
    "WORLD_BRANCHES",
    "WORLD_CHORDS",
    "WORLD_FUSED",
    "CYCLES",
    "REGIONAL",
    "TRUTH",
    "TRUTH_ERRORS",
    "GRAPH",
    "GRAPH_BRANCHES",
    "GRAPH_CHORDS",
    "SERIES",
    "SERIES_SIZE",
    "SERIES_WEIGHT",
    "SERIES_UPDATE",
    "EVENTS",
    "robot_path",
    "robot_color",
    "CHORD_COLOR",
    "FUSED_COLOR",
    "REGIONAL_COLOR",
    "TRUTH_COLOR",
    "ERROR_COLOR",
    "blueprint",
    "MAX_ROBOT",
    "class_id",
]

#: The largest robot number drawn in its own colour: robots are rerun class ids, which are
#: 16-bit (0 is "unknown"). A robot above it is drawn as "unknown" (:func:`class_id`): robot
#: 70,000 made every step's logging fail with an OverflowError, and nothing was drawn.
MAX_ROBOT = 65535


def class_id(robot: int) -> int:
    """The rerun class id of a robot number: the robot itself, 0 ("unknown", grey) above
    :data:`MAX_ROBOT`.

    Examples
    --------
    >>> class_id(3), class_id(70000)
    (3, 0)
    """
    return int(robot) if int(robot) <= MAX_ROBOT else 0


#: The protocol step (0-based): six robots each submit one map per step.
STEP_TIMELINE = "step"
#: Submissions so far (0-based): one per ``MapManager.submit``.
SUBMISSION_TIMELINE = "submission"

WORLD = "world"
#: The scale :func:`~mrslam.viz.log.log_static` puts on :data:`WORLD` (a static Transform3D).
#: rerun's 2D views draw y downwards, as for images, and their view coordinates cannot be
#: set (rerun issues #1387, #1111); the map view's origin is therefore the root, and this
#: flip on ``world`` shows the map y up. What is logged under ``world`` stays in the
#: manager's coordinates (hovering a point shows them).
WORLD_Y_UP = (1.0, -1.0, 1.0)
LANDMARKS = "world/landmark/trees"
ROBOTS = "world/robot"
WORLD_BRANCHES = "world/graph/branches"
WORLD_CHORDS = "world/graph/chords"
WORLD_FUSED = "world/graph/fused"
CYCLES = "world/basis/cycle"
REGIONAL = "world/regional"
TRUTH = "world/truth/references"
TRUTH_ERRORS = "world/truth/errors"
GRAPH = "graph"
GRAPH_BRANCHES = "graph/branches"
GRAPH_CHORDS = "graph/chords"
SERIES = "series/basis"
SERIES_SIZE = "series/basis/cycles"
SERIES_WEIGHT = "series/basis/weight"
SERIES_UPDATE = "series/basis/update_ms"
EVENTS = "events"

# Tableau-10: distinct on both dark and light backgrounds.
_PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
CHORD_COLOR = (255, 170, 0)
FUSED_COLOR = (255, 255, 255)
REGIONAL_COLOR = (0, 255, 200)
TRUTH_COLOR = (235, 235, 235)
ERROR_COLOR = (230, 50, 50)


def robot_path(robot: int) -> str:
    """Entity path of one robot: ``world/robot/robot_<robot>``.

    Examples
    --------
    >>> robot_path(3)
    'world/robot/robot_3'
    >>> f"{robot_path(3)}/trajectory"  # where log_robots draws robot 3's map references
    'world/robot/robot_3/trajectory'
    """
    return f"{ROBOTS}/robot_{int(robot)}"


def robot_color(robot: int) -> tuple[int, int, int]:
    """The colour of robot ``robot`` (1-based), the same in every view.

    Examples
    --------
    >>> robot_color(1), robot_color(2)  # Tableau-10 blue and orange
    ((31, 119, 180), (255, 127, 14))
    >>> robot_color(11) == robot_color(1)  # ten colours, then they repeat
    True
    """
    return _PALETTE[(int(robot) - 1) % len(_PALETTE)]


def blueprint():
    """The viewer layout: the 2D map on the left, the graph and the three time series on the right.

    The map view's origin is the root and it shows ``world/**``, so that the flip
    :data:`WORLD_Y_UP` on ``world`` applies (a view ignores its own origin's transform).

    Returns
    -------
    rerun.blueprint.Blueprint

    Examples
    --------
    >>> left, right = blueprint().root_container.contents
    >>> [(type(view).__name__, str(view.origin)) for view in left.contents]
    [('Spatial2DView', '/'), ('TextLogView', 'events')]
    >>> graph, series = right.contents
    >>> str(graph.origin), [str(view.origin) for view in series.contents]
    ('graph', ['series/basis/cycles', 'series/basis/weight', 'series/basis/update_ms'])
    """
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/", contents=f"/{WORLD}/**", name="Global map"),
                rrb.TextLogView(origin=EVENTS, name="Fusions"),
                row_shares=[5, 1],
            ),
            rrb.Vertical(
                rrb.GraphView(origin=GRAPH, name="Map graph (branches ->, chords -)"),
                # one view per series: their scales differ by orders of magnitude (hundreds of
                # cycles, kilometres of weight, milliseconds), so in one view two lie flat
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin=SERIES_SIZE, name="Basis cycles"),
                    rrb.TimeSeriesView(origin=SERIES_WEIGHT, name="Basis weight (m)"),
                    rrb.TimeSeriesView(origin=SERIES_UPDATE, name="Basis update (ms)"),
                ),
                row_shares=[3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="expanded", timeline=STEP_TIMELINE),
        collapse_panels=False,
    )
