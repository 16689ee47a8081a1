"""The rerun viewer bridge: the only part of mrslam that imports rerun.

Import it only when a viewer, a served recording or an ``.rrd`` file is wanted
(the CLI does so lazily); the rest of mrslam never needs it.

- :mod:`mrslam.viz.layout` -- timelines, entity paths, colours, :func:`blueprint`.
- :mod:`mrslam.viz.scene` -- the manager's state as plain arrays (no rerun).
- :mod:`mrslam.viz.log` -- ``log_*`` functions writing scenes to a recording.
- :mod:`mrslam.viz.bridge` -- :func:`open_recording` (sinks) and :class:`Viewer`,
  the ``on_step(report, manager)`` hook for :func:`mrslam.replay`.

Examples
--------
>>> import rerun as rr
>>> from mrslam.viz import Viewer, blueprint
>>> viewer = Viewer(rr.RecordingStream("mrslam_example"), robots=range(1, 7))
>>> # mrslam.replay(config, on_step=viewer.on_step)
"""

from __future__ import annotations

from .bridge import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, Sinks, Viewer, can_spawn, open_recording
from .layout import STEP_TIMELINE, SUBMISSION_TIMELINE, blueprint, robot_color
from .log import log_regional_map, log_scene, log_static
from .scene import build_region_scene, build_scene

__all__ = [
    "Viewer",
    "Sinks",
    "open_recording",
    "can_spawn",
    "blueprint",
    "robot_color",
    "STEP_TIMELINE",
    "SUBMISSION_TIMELINE",
    "DEFAULT_GRPC_PORT",
    "DEFAULT_WEB_PORT",
    "log_static",
    "log_scene",
    "log_regional_map",
    "build_scene",
    "build_region_scene",
]
