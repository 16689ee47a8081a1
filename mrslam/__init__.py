"""mrslam: multi-robot hierarchical SLAM with an incremental minimum cycle basis.

Layers (each depends only on those before it):

- :mod:`mrslam.mcb` -- the incremental minimum cycle basis (pure graph algorithm).
- :mod:`mrslam.datasets`, :mod:`mrslam.localmap`, :mod:`mrslam.protocol` -- local maps from data.
- :mod:`mrslam.backend`, :mod:`mrslam.manager` -- the GTSAM back end and the central manager.
- :mod:`mrslam.viz` -- the rerun viewer bridge (imported lazily).
- :mod:`mrslam.cli` -- the ``mrslam`` command.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.1.0"

__all__ = ["__version__", "replay", "MapManager", "load_config", "default_config"]

if TYPE_CHECKING:  # the lazy names, for type checkers (at run time: __getattr__ below)
    from .config import default_config, load_config
    from .manager import MapManager
    from .runner import replay


#: Submodules reachable as attributes after a plain ``import mrslam`` (``mrslam.runner.demo_run()``),
#: imported on first use like the names above.
_SUBMODULES = frozenset({
    "argtypes", "backend", "checks", "cli", "config", "datasets", "errors", "evaluation", "keys", "localmap",
    "manager", "mcb",
    "protocol", "reports", "runner", "viz",
})


def __getattr__(name: str):
    # Lazy: importing mrslam must not pull in gtsam or rerun.
    if name in _SUBMODULES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    if name == "replay":
        from .runner import replay

        return replay
    if name == "MapManager":
        from .manager import MapManager

        return MapManager
    if name in ("load_config", "default_config"):
        from . import config

        return getattr(config, name)
    raise AttributeError(f"module 'mrslam' has no attribute {name!r}")


def __dir__() -> list[str]:
    # the lazy names too, so tab completion and dir() show the public API
    return sorted(set(globals()) | set(__all__) | _SUBMODULES)
