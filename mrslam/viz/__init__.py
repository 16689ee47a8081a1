"""The rerun viewer bridge: the only part of mrslam that imports rerun.

Importing this package is cheap; rerun is loaded on first use of an attribute
that needs it, so ``mrslam replay --viewer none`` never loads it.

- :mod:`mrslam.viz.layout` -- timelines, entity paths, colours, :func:`blueprint`.
- :mod:`mrslam.viz.scene` -- the manager's state as plain arrays (no rerun).
- :mod:`mrslam.viz.log` -- ``log_*`` functions writing scenes to a recording.
- :mod:`mrslam.viz.bridge` -- :func:`open_recording` (sinks) and :class:`Viewer`,
  the ``on_step(report, manager)`` hook for :func:`mrslam.replay`.
- :mod:`mrslam.viz.spawn` -- :func:`can_spawn`, :func:`viewer_listening` (no rerun needed to ask).

Examples
--------
>>> import rerun as rr
>>> from mrslam.viz import Viewer
>>> viewer = Viewer(rr.RecordingStream("mrslam_example"), robots=range(1, 7))
>>> # mrslam.replay(config, on_step=viewer.on_step)
"""

from __future__ import annotations

import importlib

__all__ = [
    "Viewer",
    "Sinks",
    "open_recording",
    "can_spawn",
    "viewer_listening",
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

_WHERE = {
    "Viewer": "bridge",
    "Sinks": "bridge",
    "open_recording": "bridge",
    "DEFAULT_GRPC_PORT": "bridge",
    "DEFAULT_WEB_PORT": "bridge",
    "can_spawn": "spawn",
    "viewer_listening": "spawn",
    "blueprint": "layout",
    "robot_color": "layout",
    "STEP_TIMELINE": "layout",
    "SUBMISSION_TIMELINE": "layout",
    "log_static": "log",
    "log_scene": "log",
    "log_regional_map": "log",
    "build_scene": "scene",
    "build_region_scene": "scene",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
