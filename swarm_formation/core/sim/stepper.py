"""The frame loop of a run, once: what the in-process simulator and the ROS world node both drive.

For each frame k at ``t_k = k / fps`` (``frame_count`` frames, the last at the
duration)::

    stepper.begin(t_k)             # world.advance(t_k), log the ground truth, goal monitor: True = over
    stepper.dropped(i, k)          # robot i's frame lost on the way (timing.frame_drop_prob): skip robot i
    stepper.sensing(i, t_k)        # robot i's camera frame (camera) or its ideal detections
    ... robot i's estimator and controller (in process: here; ROS: robot i's nodes) ...
    stepper.command(i, cmd, t_k, pan)   # applied at t_k + delay
    ...
    stepper.summary(wall_s)        # core.metrics.summarize keys, plus sensing

The in-process simulator (``core.sim.simulator``) calls these in one process; the
world node (``nodes/world.py``) publishes what :meth:`FrameStepper.sensing`
returns and passes the robots' ``cmd_vel`` to :meth:`FrameStepper.command`. So
the two give the same trajectories for a scenario and seed.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_formation.core.perception.detections import Detection
from swarm_formation.core.scenario import Scenario, Timing
from swarm_formation.core.sim.metrics import GoalMonitor, TrajectoryLog, summarize
from swarm_formation.core.sim.world import World
from swarm_formation.core.vocabulary import SensingMode


def frame_count(timing: Timing) -> int:
    """Frames of a run: k = 0 .. floor(duration * fps), the last at (or just before) the duration."""
    return int(math.floor(timing.duration_s * timing.frame_rate_hz + 1e-9)) + 1


class FrameStepper:
    """One run's frames over a :class:`World`: time, log, goal, sensing, commands, summary."""

    def __init__(self, sc: Scenario, world: World, *, stop_at_goal: bool = True) -> None:
        self.sc = sc
        self.world = world
        self.stop_at_goal = stop_at_goal
        self.n_frames = frame_count(sc.timing)
        self.log = TrajectoryLog(sc.robot_ids)
        self.monitor = GoalMonitor(sc)
        self._reached = False

    @property
    def camera(self) -> bool:
        """True when the robots sense with their cameras (else ideal detections)."""
        return self.world.sensing == SensingMode.CAMERA

    def frame_time(self, k: int) -> float:
        """Capture time of frame ``k`` (s)."""
        return self.world.frame_time(k)

    def begin(self, t_k: float) -> bool:
        """Advance the world to ``t_k`` and log it; True when the run is over (the goal has held)."""
        self.world.advance(t_k)
        truth = self.world.ground_truth()
        self.log.append(t_k, truth, self.world.applied)
        if self.monitor.update(t_k, truth) and self.stop_at_goal:
            self._reached = True
        return self._reached

    def dropped(self, robot_id: int, k: int) -> bool:
        """True when robot ``robot_id``'s frame ``k`` is lost before its estimator (``timing.frame_drop_prob``):
        it is neither sensed nor answered, and the robot's last command holds."""
        return self.world.frame_dropped(robot_id, k)

    def sensing(self, robot_id: int, t_s: float) -> np.ndarray | list[Detection]:
        """What robot ``robot_id`` senses now: its camera frame (HxWx3 BGR), or its ideal detections at ``t_s``.

        A camera frame is valid until the next call: the renderer draws every frame into one kept canvas
        (its callers, the in-process simulator and the world node, estimate or serialize it at once)."""
        if self.camera:
            return self.world.render(robot_id, reuse=True)
        return self.world.ideal_detections(robot_id, t_s)

    def command(self, robot_id: int, cmd_body, t_k: float, camera_yaw_body: float | None = None) -> None:
        """Queue robot ``robot_id``'s command computed from frame ``t_k`` (applied at ``t_k`` + delay)."""
        self.world.command(robot_id, cmd_body, t_k, camera_yaw_body)

    @property
    def reached(self) -> bool:
        """Goal reached: held for the settle time (without stop_at_goal: at any time of the run)."""
        return self._reached if self.stop_at_goal else self.monitor.reached

    @property
    def t_s(self) -> float:
        """Time of the last logged frame (0 before the first)."""
        return self.log.times[-1] if self.log.times else 0.0

    def summary(self, wall_time_s: float, estimator_failures: dict[str, dict[str, int]] | None = None) -> dict:
        """The run's summary: ``core.sim.metrics.summarize`` keys, plus ``sensing``; ``estimator_failures``: frames
        each robot's estimator raised on, by exception type (in process; the ROS launcher adds the nodes')."""
        w = self.world
        out = summarize(self.sc, self.log, wall_time_s=wall_time_s, reached_goal=self.reached,
                        min_robot_distance_m=w.min_robot_distance_m,
                        min_obstacle_clearance_m=w.min_obstacle_clearance_m, collision_events=w.collisions,
                        estimator_failures=estimator_failures)
        out["sensing"] = w.sensing
        return out
