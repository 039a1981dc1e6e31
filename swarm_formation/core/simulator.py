"""The in-process closed-loop simulator: a whole scenario in one process, no ROS.

It runs exactly the lock-step loop the ROS system runs (``nodes/world.py``):

    for each frame k at t_k = k / fps:
        world.advance(t_k)                       # apply due commands, integrate
        for each robot i:                        # what robot i's own nodes do
            image  = world.render(i)             # camera driver
            dets   = estimator_i.estimate(image) # depth_estimator node
            cmd    = controller_i.update(t_k, world.odom(i), dets)   # controller node
            pan    = pan_for_controller(...)     # controller node, camera pan 'tracking'
            world.command(i, cmd, t_k, pan)      # applied at t_k + delay

so for the same scenario and seed both give the same trajectories.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from swarm_formation.core.control.pan import pan_for_controller
from swarm_formation.core.metrics import GoalMonitor, TrajectoryLog, summarize
from swarm_formation.core.scenario import Scenario
from swarm_formation.core.world import World


@dataclass
class RangeLog:
    """Per observer and target: (t, estimated range, true range) samples, for analysis plots."""

    samples: dict[tuple[int, int], list[tuple[float, float, float]]] = field(default_factory=dict)

    def add(self, observer: int, target: int, t_s: float, est_m: float, true_m: float) -> None:
        self.samples.setdefault((observer, target), []).append((t_s, est_m, true_m))


@dataclass
class SimResult:
    """Everything a run produced."""

    scenario: Scenario
    log: TrajectoryLog
    ranges: RangeLog
    summary: dict
    status: dict[int, list[str]]  # controller status per robot per frame


ProgressFn = Callable[[float, World], None]


def build_pipeline(sc: Scenario, sensing: str):
    """One depth estimator (camera sensing only) and one controller per robot."""
    from swarm_formation.core.control.controller import RobotController

    estimators = {}
    if sensing == "camera":
        from swarm_formation.core.estimator import DepthEstimator

        estimators = {rid: DepthEstimator.from_scenario(sc) for rid in sc.robot_ids}
    controllers = {rid: RobotController.from_scenario(sc, rid) for rid in sc.robot_ids}
    return estimators, controllers


def simulate(sc: Scenario, *, sensing: str | None = None, progress: ProgressFn | None = None,
             progress_every_s: float = 1.0, stop_at_goal: bool = True) -> SimResult:
    """Run the scenario closed loop and return its logs and summary."""
    world = World(sc, sensing=sensing)
    estimators, controllers = build_pipeline(sc, world.sensing)
    log = TrajectoryLog(sc.robot_ids)
    ranges = RangeLog()
    status: dict[int, list[str]] = {rid: [] for rid in sc.robot_ids}
    monitor = GoalMonitor(sc)
    tracking = sc.camera.pan == "tracking"
    hfov = sc.camera.hfov_rad
    n_frames = int(np.floor(sc.timing.duration_s * sc.timing.frame_rate_hz + 1e-9)) + 1
    wall0 = time.perf_counter()
    next_progress = 0.0
    reached = False
    for k in range(n_frames):
        t_k = world.frame_time(k)
        world.advance(t_k)
        truth = world.ground_truth()
        log.append(t_k, truth, world.applied)
        if stop_at_goal and monitor.update(t_k, truth):
            reached = True
            break
        for rid in sc.robot_ids:
            if world.sensing == "camera":
                image = world.render(rid)
                dets = estimators[rid].estimate(image, world.camera_yaw_body(rid), stamp_s=t_k)
            else:
                dets = world.ideal_detections(rid, t_k)
            _log_ranges(ranges, world, rid, dets, t_k)
            ctrl = controllers[rid]
            odom = world.odom(rid)
            cmd = ctrl.update(t_k, odom, dets)
            status[rid].append(ctrl.status)
            pan = pan_for_controller(ctrl, odom, world.camera_yaw_body(rid), hfov) if tracking else None
            world.command(rid, cmd, t_k, pan)
        if progress is not None and t_k >= next_progress:
            progress(t_k, world)
            next_progress += progress_every_s
    if not stop_at_goal:
        reached = monitor.reached
    wall = time.perf_counter() - wall0
    summary = summarize(sc, log, wall_time_s=wall, reached_goal=reached,
                        min_robot_distance_m=world.min_robot_distance_m,
                        min_obstacle_clearance_m=world.min_obstacle_clearance_m,
                        collision_events=world.collisions)
    summary["sensing"] = world.sensing
    return SimResult(sc, log, ranges, summary, status)


def _log_ranges(ranges: RangeLog, world: World, rid: int, dets, t_k: float) -> None:
    n = world.index[rid]
    for d in dets:
        if d.kind != "robot":
            continue
        m = world.index[d.robot_id]
        true = float(np.linalg.norm(world.poses[m, :2] - world.poses[n, :2]))
        ranges.add(rid, d.robot_id, t_k, d.range_m, true)
