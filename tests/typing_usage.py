"""How users call the public API, checked by mypy (tests/test_package.py), never run.

Each line is something a user of a typed codebase writes; a signature that
refuses it (e.g. ``Mapping[Hashable, float]``, which a ``dict[int, float]`` is not:
mappings are invariant in their keys) is a bug of the public API.
"""

from __future__ import annotations

import gtsam
import networkx as nx
import numpy as np

import mrslam
from mrslam.backend.factors import PoseFactor
from mrslam.backend.solver import IncrementalSolver, SolverSettings, batch_solve, pose2
from mrslam.config import Config
from mrslam.keys import MapKey
from mrslam.manager import MapManager
from mrslam.mcb import Cycle, CycleBasis, depina
from mrslam.reports import GlobalMap, RegionalMap, ReplayResult, StepReport


def engine() -> float:
    basis = CycleBasis()
    basis.add_node(0)
    basis.add_node(1, parent=0, weight=1.0)
    basis.add_node(2, parent=1, weight=np.float64(1.5))
    basis.add_edge(0, 2, 2.0)
    new_weights: dict[int, float] = {0: 1.0}
    survivor = basis.fuse(1, 2, weights=new_weights)
    # any real number is a weight at run time; so it is in the hints (numpy, Fraction)
    from fractions import Fraction

    basis.add_node(3, parent=0, weight=np.int64(2))
    basis.add_node(4, parent=3, weight=Fraction(1, 3))
    basis.add_edge(4, 0, np.float32(1.5))
    numpy_weights: dict[int, np.float64] = {0: np.float64(0.5)}
    basis.fuse(3, 4, weights=numpy_weights)
    basis.check(minimum=True)
    cycles: list[Cycle] = basis.cycles()
    graph: nx.Graph = basis.graph()
    batch: list[Cycle] = depina(graph)
    return basis.weight() + len(cycles) + len(batch) + hash(survivor)


def back_end(config: Config) -> None:
    result: ReplayResult = mrslam.replay(config, max_steps=3)
    manager: MapManager = result.manager
    last: StepReport = result.steps[-1]
    world: GlobalMap = manager.global_map()
    pose: gtsam.Pose2 = world.poses[last.key]
    region: RegionalMap = manager.regional_map(manager.node_of(MapKey(1, 0)), hops=2)
    by_key: dict[MapKey, np.ndarray] = {k: c for k, c in region.covariances.items()}
    also: RegionalMap = manager.regional_map("r1:0", radius=30.0, cache=False)
    print(pose.x(), len(by_key), also.seconds, result.summary["cycles"])
    # every read takes the "r2:3" text README and the docstrings use
    cov: np.ndarray = manager.covariance("r2:3")
    at: gtsam.Pose2 = manager.estimate("r2:3")
    node: MapKey = manager.node_of("r1:5")
    root: MapKey = manager.root_of("r1:0")
    print(cov.shape, at.theta(), node, root, manager.members(node), manager.node_overlap("r1:0", "r1:1"))
    print(manager.factors_of_edge("r1:0", "r1:1"), manager.propose_fusion("r1:0", "r1:2", at, cov).decision)


def demo() -> None:
    from mrslam.runner import demo_run

    manager, steps = demo_run()
    print(manager.covariance("r1:0").shape, manager.global_map().poses, steps[0].key)


def solver() -> None:
    s = IncrementalSolver()
    root = MapKey(1, 0)
    prior = PoseFactor("prior", root, None, np.zeros(3), np.eye(3) * 1e-6)
    initial: dict[MapKey, gtsam.Pose2] = {root: pose2(np.zeros(3))}
    s.update({0: prior}, initial)
    estimates, seconds = batch_solve([prior], initial)
    settings: SolverSettings = s.settings
    skip: int = settings.relinearize_skip
    print(len(estimates), seconds, s.keys(), skip, settings.factorization == s.factorization)


def configs() -> None:
    cfg: Config = mrslam.default_config("synthetic")
    back_end(mrslam.load_config("configs/synthetic.toml"))
    back_end(cfg)


def evaluation_and_export(manager: MapManager, truth: dict[MapKey, np.ndarray]) -> None:
    from mrslam.evaluation import MapAccuracy, map_accuracy

    poses: dict[MapKey, gtsam.Pose2] = {k: manager.estimate(k) for k in manager.maps}
    graph_of: dict[MapKey, MapKey] = {k: manager.root_of(k) for k in poses}
    spread: np.ndarray = manager.covariance(MapKey(1, 0))
    accuracy: MapAccuracy = map_accuracy(poses, truth, graph_of)
    vertices, edges = manager.export_g2o("map.g2o")
    overridden: Config = mrslam.default_config("synthetic", {"fusion.confidence": 0.99})
    print(accuracy.rmse + vertices + edges, overridden.name, spread.shape)


def viewer(manager: MapManager, report: StepReport, region: RegionalMap) -> None:
    import rerun as rr

    from mrslam.viz import Viewer, build_region_scene, build_scene

    v = Viewer(rr.RecordingStream("typing"), robots=[1, 2], regional_hops=2)
    v.on_step(report, manager)
    v.log_regional_map(region)
    v.log_regional_map(build_region_scene(region))
    graph = manager.basis.graph()
    scene = build_scene(manager.global_map(), manager.basis, {n: manager.members(n) for n in graph}, graph)
    print(scene.node_labels, v.errors)
