"""One robot's formation controller: its own detections and odometry in, a velocity command out.

The controller works in the robot's own odometry frame (origin and axes fixed at
its start pose, see ``docs/CONTROL.md``): every detection is mapped there with
the odometry pose, so relative positions ``p_j - p_i`` have non-rotating axes and
their time derivatives are meaningful. No state is shared between robots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarm_formation.core.control import laws
from swarm_formation.core.control.search import Sweep
from swarm_formation.core.geometry import rot2d, wrap_angle
from swarm_formation.core.perception.detections import OBSTACLE, ROBOT, Detection
from swarm_formation.core.perception.visibility import search_mode
from swarm_formation.core.scenario import COMPENSATION_MODES, KINEMATICS, PAN_MODES, ROLES, ControlParams, Scenario
from swarm_formation.core.vocabulary import Compensation, Kinematics, PanMode, Role, Status

# A remembered obstacle averages at most this many sightings, so later (usually
# closer, hence more precise) sightings keep a weight of at least 1/N.
OBSTACLE_AVERAGE_CAP = 20
# A safety-layer change of the command above this counts as 'safety' in the status (m/s).
SAFETY_STATUS_THRESHOLD_MPS = 1e-6


class DerivativeFilter:
    """Finite-difference derivative of a (2,) signal over capture stamps, low-passed.

    ``d <- (1 - a) d + a (x - x_prev) / (t - t_prev)`` with ``a`` in (0, 1]. The
    first sample gives a zero derivative; a repeated or older stamp is ignored.
    """

    def __init__(self, weight: float) -> None:
        if not 0.0 < weight <= 1.0:
            raise ValueError(f"derivative_filter must be in (0, 1], got {weight}")
        self.weight = weight
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next sample starts from a zero derivative."""
        self._x: np.ndarray | None = None
        self._t = 0.0
        self.value = np.zeros(2)

    def rebase(self, stamp_s: float, x: np.ndarray) -> np.ndarray:
        """The signal jumped (a switch, not a motion): hold the estimate, take ``x`` (2,) at ``stamp_s``
        as the next difference's start; return the held estimate (2,)."""
        self._x, self._t = np.array(x, dtype=float), stamp_s
        return self.value.copy()

    def update(self, stamp_s: float, x: np.ndarray) -> np.ndarray:
        """Add the sample ``x`` (2,) taken at ``stamp_s`` (s); return the derivative estimate (2,)."""
        if self._x is None:
            self._x, self._t = np.array(x, dtype=float), stamp_s
            return self.value.copy()
        dt = stamp_s - self._t
        if dt <= 0.0:
            return self.value.copy()
        raw = (np.asarray(x, dtype=float) - self._x) / dt
        self.value = (1.0 - self.weight) * self.value + self.weight * raw
        self._x, self._t = np.array(x, dtype=float), stamp_s
        return self.value.copy()


def _side(base: np.ndarray, p: np.ndarray) -> int:
    """+1 when ``p`` (2,) lies left of the direction ``base`` (2,), -1 right, 0 on its line."""
    cross = float(base[0] * p[1] - base[1] * p[0])
    return (cross > 0) - (cross < 0)


@dataclass
class _Obstacle:
    """A remembered obstacle, odom frame."""

    center: np.ndarray  # (2,) m
    radius_m: float
    sightings: int = 1


@dataclass
class _Track:
    """The last odom-frame position of a robot and when it was seen."""

    p_odom: np.ndarray  # (2,) m
    stamp_s: float
    radius_m: float
    fresh: bool = True  # seen in the current frame


class RobotController:
    """The controller of one robot: leader (2), first follower (3)-(4) or ordinary follower (5).

    Parameters
    ----------
    robot_id : this robot's id (its own detections of itself, if any, are ignored).
    role : 'leader', 'first_follower' or 'ordinary_follower'.
    neighbours : ``[(id, d_m)]``, the robots followed and the distances to keep:
        none for the leader, the leader for the first follower, two for an ordinary follower.
    goal_odom : (2,) the final position in this robot's odometry frame (leader and
        first follower), m; None for an ordinary follower.
    params : the control parameters.
    kinematics : 'single_integrator' (commands [vx, vy, 0]) or 'unicycle' ([v, 0, w]).
    radius_m : this robot's radius, m (obstacle inflation and the safety layer).
    frame_period_s, delay_s : the robot's own camera frame period and command delay (s),
        needed by ``params.compensation == 'predictive'`` (``docs/CONTROL.md``), unused otherwise.
    camera_pan : the camera's pan mode ('fixed', 'stabilized', 'tracking'): how the robot
        can search for a neighbour it does not see (``core.perception.visibility.search_mode``).
    camera_hfov_rad : the camera's horizontal field of view (the search's swing width).
    """

    def __init__(self, robot_id: int, role: str, neighbours: Sequence[tuple[int, float]],
                 goal_odom: np.ndarray | Sequence[float] | None, params: ControlParams, kinematics: str,
                 radius_m: float, frame_period_s: float | None = None,
                 delay_s: float = 0.0, *, camera_pan: str = PanMode.FIXED, camera_hfov_rad: float = 0.0) -> None:
        if role not in ROLES:
            raise ValueError(f"robot {robot_id}: role must be one of {', '.join(ROLES)}, got {role!r}")
        if kinematics not in KINEMATICS:
            raise ValueError(f"robot {robot_id}: kinematics must be one of {', '.join(KINEMATICS)}, "
                             f"got {kinematics!r}")
        expected = {Role.LEADER: 0, Role.FIRST_FOLLOWER: 1, Role.ORDINARY_FOLLOWER: 2}[role]
        neighbours = [(int(j), float(d)) for j, d in neighbours]
        if len(neighbours) != expected:
            raise ValueError(f"robot {robot_id}: a {role} follows {expected} robot(s), got {len(neighbours)}")
        for j, d in neighbours:
            if j == robot_id or not d > 0:
                raise ValueError(f"robot {robot_id}: bad neighbour ({j}, {d}): must be another robot, d > 0")
        if role == Role.ORDINARY_FOLLOWER:
            if goal_odom is not None:
                raise ValueError(f"robot {robot_id}: an ordinary follower has no goal, got {goal_odom}")
            self.goal_odom = None
        else:
            goal = None if goal_odom is None else np.asarray(goal_odom, dtype=float)
            if goal is None or goal.shape != (2,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"robot {robot_id}: a {role} needs a finite (2,) goal_odom, got {goal_odom}")
            self.goal_odom = goal
        if not radius_m > 0:
            raise ValueError(f"robot {robot_id}: radius_m must be > 0, got {radius_m}")
        if camera_pan not in PAN_MODES:
            raise ValueError(f"robot {robot_id}: camera_pan must be one of {', '.join(PAN_MODES)}, got {camera_pan!r}")
        if not params.neighbour_timeout_s >= 0:
            raise ValueError(f"neighbour_timeout_s must be >= 0, got {params.neighbour_timeout_s}")
        self.robot_id = robot_id
        self.role = role
        self.neighbours = neighbours
        self.params = params
        self.kinematics = kinematics
        self.radius_m = float(radius_m)
        # First follower: the paper's |phi| > FOV branch of eq. (4) (control.fov_condition, off by default:
        # it stalls the follower short of a goal on the leader's circle on the -d_perp side, docs/CONTROL.md).
        self.ff_fov_branch = bool(params.fov_condition)
        self._init_compensation(frame_period_s, delay_s)
        self.search_mode = search_mode(camera_pan, kinematics) if role != Role.LEADER else None
        self.camera_hfov_rad = float(camera_hfov_rad)
        self._sweep = Sweep()
        self._derivative = DerivativeFilter(params.derivative_filter)
        self.reset()

    @classmethod
    def from_scenario(cls, scenario: Scenario, robot_id: int) -> RobotController:
        """The controller of ``robot_id`` as the scenario describes it (goal in its start frame)."""
        f = scenario.formation
        return cls(robot_id=robot_id, role=f.role(robot_id), neighbours=f.neighbours(robot_id),
                   goal_odom=scenario.goal_in_start_frame(robot_id), params=scenario.control,
                   kinematics=scenario.kinematics, radius_m=scenario.robot(robot_id).radius_m,
                   frame_period_s=scenario.timing.frame_period_s, delay_s=scenario.timing.delay_s,
                   camera_pan=scenario.camera.pan, camera_hfov_rad=scenario.camera.hfov_rad)

    def reset(self) -> None:
        """Forget everything seen: tracks, obstacle memory, derivative filter, last command."""
        self._tracks: dict[int, _Track] = {}
        self._obstacles: list[_Obstacle] = []
        self._derivative.reset()
        self._pid_side = 0  # ordinary follower: the side of p_j -> p_k its desired point was on (+1, -1, 0)
        self._avoid_side: float | None = None  # +1 / -1 while the line of sight is blocked
        self._sweep.reset()
        self._search_stamp_s = 0.0
        self.last_desired_velocity_odom = np.zeros(2)
        self.last_target_odom: np.ndarray | None = None  # the (virtual) target or p_id, odom frame
        self._sent: list[tuple[float, np.ndarray]] = []  # predictive: (frame stamp, own odom velocity) sent
        self.status = Status.IDLE

    # ------------------------------------------------------------------ observability

    @property
    def estimates(self) -> dict[int, np.ndarray]:
        """Robot id -> last odom-frame position (2,) of every robot seen."""
        return {j: t.p_odom.copy() for j, t in self._tracks.items()}

    @property
    def obstacles_odom(self) -> list[tuple[np.ndarray, float]]:
        """The remembered obstacles: ``(centre (2,) odom frame, radius m)``."""
        return [(o.center.copy(), o.radius_m) for o in self._obstacles]

    # ------------------------------------------------------------------ the step

    def update(self, stamp_s: float, odom_pose: np.ndarray | Sequence[float],
               detections: Sequence[Detection]) -> np.ndarray:
        """One camera frame: the command (3,) ``[vx_body m/s, vy_body m/s, wz rad/s]``.

        ``stamp_s`` is the frame's capture time (s); ``odom_pose`` (3,) ``[x, y, theta]``
        the robot's pose in its own odometry frame at that time; ``detections`` what
        its camera saw in that frame (body frame).
        """
        pose = np.asarray(odom_pose, dtype=float)
        if pose.shape != (3,) or not (math.isfinite(pose[0]) and math.isfinite(pose[1]) and math.isfinite(pose[2])):
            raise ValueError(f"robot {self.robot_id}: odom_pose must be a finite (3,) [x, y, theta], got {odom_pose}")
        if not math.isfinite(stamp_s):
            raise ValueError(f"robot {self.robot_id}: stamp_s must be finite, got {stamp_s}")
        own, theta = pose[:2], float(pose[2])
        self._ingest(stamp_s, own, rot2d(theta), detections)

        neighbour_rel = self._neighbour_positions(stamp_s, own)
        if neighbour_rel is None:
            return self._search(stamp_s, own, theta)
        self._sweep.reset()

        if self.role == Role.ORDINARY_FOLLOWER:
            v = self._ordinary_follower(stamp_s, own, neighbour_rel)
        else:
            v = self._goal_seeker(stamp_s, own, neighbour_rel)

        objects = self._safety_objects(own)
        safe = laws.collision_safety(v, objects, self.params.safety_distance_m)
        if laws.norm2(safe - v) > SAFETY_STATUS_THRESHOLD_MPS:
            self.status = Status.SAFETY
        v = laws.saturate(safe, self.params.vbar_mps)
        self.last_desired_velocity_odom = v
        cmd = self._command(v, theta, objects)
        sent = v if self.kinematics != Kinematics.UNICYCLE else rot2d(theta) @ np.array([cmd[0], 0.0])
        self._remember_sent(stamp_s, sent)
        return cmd

    # ------------------------------------------------------------------ perception bookkeeping

    def _ingest(self, stamp_s: float, own: np.ndarray, R: np.ndarray, detections: Sequence[Detection]) -> None:
        for track in self._tracks.values():
            track.fresh = False
        for det in detections:
            p_odom = own + R @ np.asarray(det.p_body, dtype=float)
            if det.kind == ROBOT:
                if det.robot_id != self.robot_id:
                    self._tracks[det.robot_id] = _Track(p_odom, stamp_s, float(det.radius_m))
            elif det.kind == OBSTACLE:
                self._remember_obstacle(p_odom, float(det.radius_m))

    def _remember_obstacle(self, center: np.ndarray, radius_m: float) -> None:
        # The same obstacle seen again: one centre lies inside the other disk. Distinct
        # obstacles that merely overlap stay apart.
        for o in self._obstacles:
            if laws.norm2(o.center - center) < max(o.radius_m, radius_m):
                n = min(o.sightings, OBSTACLE_AVERAGE_CAP - 1)
                o.center = (n * o.center + center) / (n + 1)
                o.radius_m = (n * o.radius_m + radius_m) / (n + 1)
                o.sightings += 1
                return
        self._obstacles.append(_Obstacle(center.copy(), radius_m))

    def _neighbour_positions(self, stamp_s: float, own: np.ndarray) -> list[tuple[np.ndarray, bool]] | None:
        """``[(p_j - p_i (2,), seen this frame)]`` for the neighbours, or None if one is lost."""
        out = []
        for j, _ in self.neighbours:
            track = self._tracks.get(j)
            if track is None or stamp_s - track.stamp_s > self.params.neighbour_timeout_s:
                return None
            out.append((track.p_odom - own, track.fresh))
        return out

    def _avoidance_disks(self, own: np.ndarray, target_rel: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """Remembered obstacles relative to the robot, inflated by margin + own radius.

        A disk that contains the target is left out: its line of sight would stay
        blocked forever; the safety layer still keeps the robot off the real obstacle.
        """
        grow = self.params.obstacle_margin_m + self.radius_m
        disks = []
        for o in self._obstacles:
            c = o.center - own
            if laws.norm2(target_rel - c) > o.radius_m + grow:
                disks.append((c, o.radius_m + grow))
        return disks

    def _safety_objects(self, own: np.ndarray) -> list[tuple[np.ndarray, float]]:
        # Robots move: only this frame's sightings. Obstacles are static: the whole memory,
        # so one beside or behind the camera still counts.
        objects = [(t.p_odom - own, t.radius_m + self.radius_m) for t in self._tracks.values() if t.fresh]
        objects += [(o.center - own, o.radius_m + self.radius_m) for o in self._obstacles]
        return objects

    # ------------------------------------------------------------------ the search

    def _search(self, stamp_s: float, own: np.ndarray, theta: float) -> np.ndarray:
        """A neighbour not seen within ``neighbour_timeout_s``: hold position and look for it.

        Without a neighbour the laws have nothing to keep, so the robot stays where it is
        and the derivative restarts from the next sightings rather than span the gap.
        A pan camera sweeps (:meth:`search_pan_yaw`); a unicycle with a fixed camera
        turns in place; a robot that cannot search ('neighbour_lost') just holds still.
        """
        self._derivative.reset()
        self._pid_side = 0
        self.last_desired_velocity_odom = np.zeros(2)
        self.last_target_odom = None
        self._remember_sent(stamp_s, np.zeros(2))  # no linear motion while searching
        self._search_stamp_s = stamp_s
        if self.search_mode is None:
            self.status = Status.NEIGHBOUR_LOST
            return np.zeros(3)
        self.status = Status.SEARCHING
        if self.search_mode == "pan":
            return np.zeros(3)
        # The fixed camera's mount yaw is not known here: the body's heading stands in for
        # its axis when the sweep's first side is chosen.
        rate = self.params.max_angular_speed_rps
        self._sweep.look(stamp_s, theta, self._missing_bearings(stamp_s, own), self.camera_hfov_rad / 2.0, rate)
        return np.array([0.0, 0.0, self._sweep.side * rate])

    def search_pan_yaw(self, odom_pose: np.ndarray | Sequence[float], current_yaw_body: float,
                       hfov_rad: float) -> float:
        """Pan 'tracking' while searching: the camera yaw (relative to the body) of the sweep's next step."""
        pose = np.asarray(odom_pose, dtype=float)
        theta = float(pose[2])
        look = self._sweep.look(self._search_stamp_s, theta + current_yaw_body,
                                self._missing_bearings(self._search_stamp_s, pose[:2]), hfov_rad / 2.0,
                                self.params.max_angular_speed_rps)
        return float(wrap_angle(look - theta))

    def _missing_bearings(self, stamp_s: float, own: np.ndarray) -> list[float]:
        """Odom-frame bearings of the last known positions of the neighbours not seen within the timeout."""
        out = []
        for j, _ in self.neighbours:
            track = self._tracks.get(j)
            if track is not None and stamp_s - track.stamp_s > self.params.neighbour_timeout_s:
                d = track.p_odom - own
                out.append(math.atan2(float(d[1]), float(d[0])))
        return out

    # ------------------------------------------------------------------ the laws

    def _goal_seeker(self, stamp_s: float, own: np.ndarray, neighbour_rel: list[tuple[np.ndarray, bool]]
                     ) -> np.ndarray:
        """Leader (2) or first follower (3)-(4), with line-of-sight avoidance (6)."""
        p = self.params
        ahead = self._own_travel_ahead(stamp_s)  # None without compensation
        here = own if ahead is None else own + ahead
        goal_rel = self.goal_odom - own
        goal_eff = goal_rel if ahead is None else goal_rel - ahead
        target, blocked = laws.los_virtual_target(goal_eff, self._avoidance_disks(here, goal_eff), self._avoid_side)
        # Keep the side chosen when the sight line got blocked until it is clear again:
        # eq. (6) alone re-decides every frame and can chatter in place between two
        # blocking sets that pull to opposite sides (inflated obstacles that overlap).
        if not blocked:
            self._avoid_side = None
        elif self._avoid_side is None:
            self._avoid_side = 1.0 if float(target @ laws.perp(laws.unit(goal_eff))) >= 0 else -1.0
        self.last_target_odom = here + target
        if self.role == Role.LEADER:
            v = laws.leader_velocity(target, p, step_s=self._step_s)
            if self._step_s is not None:
                # The followers see a change of the leader's velocity a frame and the delay late.
                v = laws.rate_limited(v, self.last_desired_velocity_odom, laws.norm2(goal_eff),
                                      self._leader_dv_max, self._step_s)
            done = laws.norm2(goal_rel) < 2.0 * p.eps_f
        else:
            (p1, fresh), = neighbour_rel
            # v_1^(2): the derivative of the leader's odom position, from fresh sightings
            # only; a held (dead-reckoned) leader is still, so nothing is fed forward.
            ff = self._derivative.update(stamp_s, own + p1) if fresh else np.zeros(2)
            d21 = self.neighbours[0][1]
            p1_eff = p1 if ahead is None else self._predicted(p1, ff, ahead)
            v = laws.first_follower_velocity(p1_eff, target, ff, d21, p, fov_branch=self.ff_fov_branch,
                                             step_s=self._step_s)
            done = (laws.norm2(goal_rel) < 2.0 * p.eps_f
                    and abs(float(p1 @ p1) - d21**2) < 2.0 * p.eps_k)
        self.status = Status.AVOIDING if blocked else (Status.AT_GOAL if done else Status.MOVING)
        return v

    def _ordinary_follower(self, stamp_s: float, own: np.ndarray, neighbour_rel: list[tuple[np.ndarray, bool]]
                           ) -> np.ndarray:
        """Ordinary follower (5): toward the nearer intersection of its two circles."""
        (pj, fresh_j), (pk, fresh_k) = neighbour_rel
        (_, d_ij), (_, d_ik) = self.neighbours
        p_id, exact = laws.circle_intersection_target(pj, pk, d_ij, d_ik)
        # p_id' is the derivative of the desired point's odom position p_i + p_id; updated
        # only when both neighbours are seen now, so a held neighbour does not make a jump.
        if fresh_j and fresh_k:
            # Which intersection p_id is: the side of the line p_j -> p_k it lies on (0 off the
            # exact case, whose fallback points lie on that line and join the exact ones
            # continuously). A change of side is a jump to the other intersection, not a motion:
            # its finite difference (1.73 m in a 40 ms frame: 21.6 m/s after the low-pass) would
            # saturate the feed-forward for frames, so the derivative is held across it.
            side = _side(pk - pj, p_id - pj) if exact else 0
            if side * self._pid_side < 0:
                p_id_dot = self._derivative.rebase(stamp_s, own + p_id)
            else:
                p_id_dot = self._derivative.update(stamp_s, own + p_id)
            self._pid_side = side
        else:
            p_id_dot = np.zeros(2)
        self.last_target_odom = own + p_id
        ahead = self._own_travel_ahead(stamp_s)  # None without compensation
        p_id_eff = p_id if ahead is None else self._predicted(p_id, p_id_dot, ahead)
        v = laws.ordinary_follower_velocity(p_id_eff, p_id_dot, self.params, step_s=self._step_s)
        if not exact:
            self.status = Status.NO_INTERSECTION
        elif laws.norm2(p_id) < 2.0 * self.params.eps_k:
            self.status = Status.IN_FORMATION
        else:
            self.status = Status.MOVING
        return v

    # ------------------------------------------------------------------ sampled-data compensation

    def _init_compensation(self, frame_period_s: float | None, delay_s: float) -> None:
        """Check the frame period and delay that ``compensation: predictive`` needs, and keep them."""
        self.compensation = self.params.compensation
        if self.compensation not in COMPENSATION_MODES:
            raise ValueError(f"robot {self.robot_id}: compensation must be one of {', '.join(COMPENSATION_MODES)}, "
                             f"got {self.compensation!r}")
        predictive = self.compensation == Compensation.PREDICTIVE
        if predictive and not (frame_period_s is not None and math.isfinite(frame_period_s) and frame_period_s > 0):
            raise ValueError(f"robot {self.robot_id}: compensation 'predictive' needs frame_period_s > 0, "
                             f"got {frame_period_s}")
        if predictive and not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"robot {self.robot_id}: compensation 'predictive' needs delay_s >= 0, got {delay_s}")
        self.frame_period_s = float(frame_period_s) if frame_period_s is not None else None
        self.delay_s = float(delay_s)
        # The laws cap each correction at what closes its error within one frame period.
        self._step_s = self.frame_period_s if predictive else None
        # ... and the leader's velocity changes by at most this a frame (m/s).
        self._leader_dv_max = (laws.leader_change_limit(self.params.eps_k, self.frame_period_s, self.delay_s)
                               if predictive and self.role == Role.LEADER else None)

    def _own_travel_ahead(self, stamp_s: float) -> np.ndarray | None:
        """Predictive: how far the robot's own earlier commands move it from the frame until this command acts.

        A command computed from the frame of ``stamp_s`` acts from ``stamp_s + delay_s``;
        until then the commands already sent keep acting. None without compensation.
        """
        if self._step_s is None:
            return None
        return laws.travel_in_window(self._sent, self.delay_s, stamp_s, stamp_s + self.delay_s, stamp_s)

    def _predicted(self, p_rel: np.ndarray, v_odom: np.ndarray, ahead: np.ndarray) -> np.ndarray:
        """A relative position (2,) moved to the instant the command acts: the other point moves at
        its estimated odom velocity ``v_odom`` for ``delay_s``, the robot by its own travel ``ahead``."""
        return p_rel + self.delay_s * v_odom - ahead

    def _remember_sent(self, stamp_s: float, v_odom: np.ndarray) -> None:
        """Predictive: keep the command just sent (odom-frame velocity) while it can still act ahead."""
        if self._step_s is None:
            return
        self._sent.append((stamp_s, np.array(v_odom, dtype=float)))
        # Command j acts until stamp_{j+1} + delay: drop those that ended before this frame.
        while len(self._sent) > 1 and self._sent[1][0] + self.delay_s <= stamp_s:
            self._sent.pop(0)

    def _command(self, v_odom: np.ndarray, theta: float, objects: list[tuple[np.ndarray, float]]) -> np.ndarray:
        """Odom-frame velocity (2,) -> body command (3,) for this robot's kinematics."""
        if self.kinematics == Kinematics.UNICYCLE:
            lin, ang = laws.unicycle_tracking(v_odom, theta, self.params.alpha, self.params.max_angular_speed_rps,
                                              self.params.unicycle_min_speed_mps)
            # The unicycle moves along its heading, not along v_odom: check that motion too.
            factor = laws.collision_speed_factor(theta, objects, self.params.safety_distance_m)
            if lin > 0 and factor < 1.0:
                self.status = Status.SAFETY
            return np.array([lin * factor, 0.0, ang])
        v_body = rot2d(-theta) @ v_odom
        return np.array([v_body[0], v_body[1], 0.0])
