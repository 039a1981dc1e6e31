"""The in-process closed-loop simulator: a whole scenario in one process, no ROS.

It drives the frame loop the ROS world node drives (``core.sim.stepper.FrameStepper``),
with every robot's estimator and controller in this process:

    for each frame k at t_k = k / fps:
        stepper.begin(t_k)                       # apply due commands, integrate, log; stop at the goal
        for each robot i:                        # what robot i's own nodes do
            image  = stepper.sensing(i, t_k)     # camera driver
            dets   = estimator_i.estimate(image) # depth_estimator node
        for each robot i:
            cmd    = controller_i.update(t_k, world.odom(i), dets)   # controller node
            pan    = pan_for_controller(...)     # controller node, camera pan 'tracking'
            stepper.command(i, cmd, t_k, pan)    # applied at t_k + delay

(a robot whose frame k is dropped, ``timing.frame_drop_prob``, skips frame k),
so for the same scenario and seed both give the same trajectories. An estimator
that raises costs its frame, as in the node: the frame is answered with no
detections and counted by exception type (``estimator_failures`` in the summary,
part of the verdict). With
``lanes > 1`` the frames of some robots are rendered and estimated in worker
processes (the machine's other cores); that changes the speed, not the result.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from swarm_formation.core.control.pan import pan_for_controller
from swarm_formation.core.scenario import Scenario
from swarm_formation.core.sim.metrics import TrajectoryLog
from swarm_formation.core.sim.stepper import FrameStepper
from swarm_formation.core.sim.world import World
from swarm_formation.core.vocabulary import PanMode, SensingMode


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


def estimator_name(robot_id: int) -> str:
    """The name a robot's estimator is counted under: its ROS node's logger name, so both backends agree."""
    return f"robot{robot_id}.depth_estimator"


def guarded_estimate(estimator, image, yaw_body: float, t_k: float) -> tuple[list, str | None]:
    """``estimator.estimate`` of one frame, as the depth-estimator node runs it: an exception costs the frame
    (no detections) and is returned by type name for the verdict, never the run."""
    try:
        return estimator.estimate(image, yaw_body, stamp_s=t_k), None
    except Exception as exc:  # any type: a numpy shape bug is a ValueError, an index bug an IndexError
        return [], type(exc).__name__


def build_pipeline(sc: Scenario, sensing: str):
    """One depth estimator (camera sensing only) and one controller per robot."""
    from swarm_formation.core.control.controller import RobotController

    estimators = {}
    if sensing == SensingMode.CAMERA:
        from swarm_formation.core.perception.estimator import DepthEstimator

        estimators = {rid: DepthEstimator.from_scenario(sc) for rid in sc.robot_ids}
    controllers = {rid: RobotController.from_scenario(sc, rid) for rid in sc.robot_ids}
    return estimators, controllers


class PerceptionPool:
    """Renders and estimates some robots' frames in worker processes, one lane per core.

    Robot ``rid`` always goes to the same lane, which keeps that camera's noise
    stream (``world.camera_noise_rng``), so the detections are exactly those of a
    single-process run. The calling process keeps lane 0 for itself.
    """

    def __init__(self, sc: Scenario, lanes: int) -> None:
        import multiprocessing as mp

        ids = list(sc.robot_ids)
        self.lanes = [ids[n::lanes] for n in range(lanes)]
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        self.conns, self.procs = [], []
        for rids in self.lanes[1:]:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_perception_lane, args=(child, sc, rids), daemon=True)
            proc.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(proc)

    @property
    def own(self) -> list[int]:
        """The robots the calling process renders itself."""
        return self.lanes[0]

    def submit(self, t_k: float, world: World, dropped: frozenset[int] = frozenset()) -> None:
        """Send every worker the state it renders frame ``t_k`` from (the ``dropped`` robots' frames: not)."""
        for conn, rids in zip(self.conns, self.lanes[1:]):
            views = {rid: (world.camera_yaw_world(rid), world.camera_yaw_body(rid)) for rid in rids}
            conn.send((t_k, world.poses.copy(), world.applied.copy(), views, dropped))

    def collect(self) -> tuple[dict[int, list], dict[int, str]]:
        """The workers' detections of the frame submitted last, and the robots whose estimator raised
        (by exception type name)."""
        out: dict[int, list] = {}
        failed: dict[int, str] = {}
        for conn in self.conns:
            reply = conn.recv()
            if isinstance(reply, BaseException):
                raise reply
            dets, errs = reply
            out.update(dets)
            failed.update(errs)
        return out, failed

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.send(None)
                conn.close()
            except OSError:
                pass
        for proc in self.procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()


def _perception_lane(conn, sc: Scenario, rids: list[int]) -> None:
    """A worker: for each frame it is sent, the robots' camera frames and their detections."""
    from swarm_formation.core.perception.estimator import DepthEstimator
    from swarm_formation.core.sim.world import build_renderer, camera_noise_rng, render_camera

    renderer = build_renderer(sc)
    estimators = {rid: DepthEstimator.from_scenario(sc) for rid in rids}
    rngs = {rid: camera_noise_rng(sc.seed, rid) for rid in rids}
    index = {rid: n for n, rid in enumerate(sc.robot_ids)}
    while True:
        msg = conn.recv()
        if msg is None:
            return
        try:
            t_k, poses, applied, views, dropped = msg
            out, failed = {}, {}
            for rid in rids:
                if rid in dropped:
                    continue
                n = index[rid]
                yaw_world, yaw_body = views[rid]
                image = render_camera(renderer, sc, poses, applied[n], n, yaw_world, rngs[rid], reuse=True)
                out[rid], err = guarded_estimate(estimators[rid], image, yaw_body, t_k)
                if err:
                    failed[rid] = err
            conn.send((out, failed))
        except Exception as exc:
            conn.send(exc)


def default_lanes(sc: Scenario) -> int:
    """As many perception lanes as cores (at most one per robot)."""
    return max(1, min(os.cpu_count() or 1, len(sc.robots)))


def simulate(sc: Scenario, *, sensing: str | None = None, progress: ProgressFn | None = None,
             progress_every_s: float = 1.0, stop_at_goal: bool = True, lanes: int = 1) -> SimResult:
    """Run the scenario closed loop and return its logs and summary.

    ``lanes`` > 1 renders and estimates the camera frames in that many processes
    (this one and ``lanes - 1`` workers); the results do not depend on it.
    """
    world = World(sc, sensing=sensing)
    camera = world.sensing == SensingMode.CAMERA
    pool = PerceptionPool(sc, lanes) if camera and lanes > 1 else None
    try:
        return _run(sc, world, pool, progress, progress_every_s, stop_at_goal)
    finally:
        if pool is not None:
            pool.close()


def _run(sc: Scenario, world: World, pool: PerceptionPool | None, progress: ProgressFn | None,
         progress_every_s: float, stop_at_goal: bool) -> SimResult:
    stepper = FrameStepper(sc, world, stop_at_goal=stop_at_goal)
    estimators, controllers = build_pipeline(sc, world.sensing)
    own = pool.own if pool is not None else list(sc.robot_ids)
    ranges = RangeLog()
    status: dict[int, list[str]] = {rid: [] for rid in sc.robot_ids}
    tracking = sc.camera.pan == PanMode.TRACKING
    hfov = sc.camera.hfov_rad
    wall0 = time.perf_counter()
    next_progress = 0.0
    failures: dict[str, dict[str, int]] = {}

    def count(rid: int, kind: str | None) -> None:
        if kind:
            by_type = failures.setdefault(estimator_name(rid), {})
            by_type[kind] = by_type.get(kind, 0) + 1
    for k in range(stepper.n_frames):
        t_k = stepper.frame_time(k)
        if stepper.begin(t_k):
            break
        # Every robot's sensing of frame k, then every robot's control: each robot's
        # controller sees only its own detections, so the order changes nothing.
        # A dropped frame never reaches the robot's estimator: no command answers it, the last one holds.
        dropped = frozenset(rid for rid in sc.robot_ids if stepper.dropped(rid, k))
        if pool is not None:
            pool.submit(t_k, world, dropped)
        detections = {}
        for rid in own:
            if rid in dropped:
                continue
            sensed = stepper.sensing(rid, t_k)
            if stepper.camera:
                sensed, err = guarded_estimate(estimators[rid], sensed, world.camera_yaw_body(rid), t_k)
                count(rid, err)
            detections[rid] = sensed
        if pool is not None:
            dets, errs = pool.collect()
            detections.update(dets)
            for rid, err in errs.items():
                count(rid, err)
        for rid in sc.robot_ids:
            if rid in dropped:
                status[rid].append("frame_dropped")
                continue
            dets = detections[rid]
            _log_ranges(ranges, world, rid, dets, t_k)
            ctrl = controllers[rid]
            odom = world.odom(rid)
            cmd = ctrl.update(t_k, odom, dets)
            status[rid].append(ctrl.status)
            pan = pan_for_controller(ctrl, odom, world.camera_yaw_body(rid), hfov) if tracking else None
            stepper.command(rid, cmd, t_k, pan)
        if progress is not None and t_k >= next_progress:
            progress(t_k, world)
            next_progress += progress_every_s
    summary = stepper.summary(time.perf_counter() - wall0, estimator_failures=failures)
    return SimResult(sc, stepper.log, ranges, summary, status)


def _log_ranges(ranges: RangeLog, world: World, rid: int, dets, t_k: float) -> None:
    n = world.index[rid]
    for d in dets:
        if d.kind != "robot":
            continue
        m = world.index[d.robot_id]
        true = float(np.linalg.norm(world.poses[m, :2] - world.poses[n, :2]))
        ranges.add(rid, d.robot_id, t_k, d.range_m, true)
