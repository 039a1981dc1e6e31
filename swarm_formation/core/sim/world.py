"""The simulated world: ground truth kinematics, camera frames, command delay, collisions.

One :class:`World` is shared by the in-process simulator (``core.sim.simulator``) and
the ROS ``world`` node, so the two produce the same trajectories for the same
scenario and seed. The world never runs a controller: it renders what each
robot's camera sees, reports each robot's own odometry, and applies the body-frame
commands it is given after the scenario's delay.

Time model: frame k is captured at ``t_k = k / frame_rate_hz``; a command computed
from frame k is applied from ``t_k + delay_s`` on (zero-order hold) until the next
command of that robot takes over. Kinematics are integrated exactly for constant
commands, so the physics step only sets how often collisions and clearances are
checked.

Random faults of the sampled loop (``timing``): with ``frame_drop_prob`` a robot's
frame k is lost on the way (:meth:`World.frame_dropped`: it never reaches the
estimator, so no command answers it and the last one holds); with
``delay_jitter_s`` each command acts a further uniform ``[0, delay_jitter_s]`` late,
never before the robot's previous command (one link keeps the order). Both come
from per-robot generators of the scenario seed, so the simulator and the world node
draw the same faults.

What a robot reads of itself can be imperfect too (both off by default, and then
bit for bit the ideal): its wheel odometry (``robots[i].odometry``: drift and noise
that grow with the wheels' travel, :meth:`World.odom`), and its pan servo
(``camera.pan_rate_dps``, ``camera.pan_delay_s``: a set-point reaches the servo late
and the camera slews to it at a limited rate; the encoder, what the estimator is
told, reads where it actually is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_formation.core.compiled import compiled
from swarm_formation.core.geometry import compose, relative_pose, world_to_frame, wrap_angle
from swarm_formation.core.perception.detections import OBSTACLE, ROBOT, Detection, from_range_bearing
from swarm_formation.core.scenario import Scenario
from swarm_formation.core.vocabulary import Kinematics, PanMode


@dataclass
class CollisionEvent:
    """The start of a contact between a robot and another robot or an obstacle."""

    t_s: float
    kind: str  # 'robot' | 'obstacle'
    robot_id: int
    other: int  # robot id, or obstacle index


@dataclass
class _Pending:
    due_s: float
    cmd: np.ndarray = field(repr=False)
    camera_yaw_body: float | None = None  # pan servo set-point (pan 'tracking' only)


def integrate_poses(poses: np.ndarray, cmds_body: np.ndarray, dt: float, kinematics: str) -> np.ndarray:
    """:func:`integrate_pose` for many robots at once: poses (N, 3), commands (N, 3)."""
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(th), np.sin(th)
    if kinematics == Kinematics.SINGLE_INTEGRATOR:
        vx, vy = cmds_body[:, 0], cmds_body[:, 1]
        return np.stack([x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, th], axis=1)
    v, w = cmds_body[:, 0], cmds_body[:, 2]
    straight = np.abs(w) < 1e-9
    w_safe = np.where(straight, 1.0, w)
    th2 = th + w * dt
    x2 = np.where(straight, x + v * c * dt, x + v / w_safe * (np.sin(th2) - s))
    y2 = np.where(straight, y + v * s * dt, y - v / w_safe * (np.cos(th2) - c))
    return np.stack([x2, y2, wrap_angle(th2) if len(th2) else th2], axis=1)


def _integrate_loop(poses, cmds_body, dt, unicycle):  # pragma: no cover - compiled
    """:func:`integrate_poses` in place for the robots whose command is not zero: the same float64
    arithmetic in numpy's order (sin and cos the C library's, as numpy's are but on CPUs with AVX-512)."""
    for n in range(poses.shape[0]):
        vx, vy, w = cmds_body[n, 0], cmds_body[n, 1], cmds_body[n, 2]
        if vx == 0.0 and vy == 0.0 and w == 0.0:
            continue
        x, y, th = poses[n, 0], poses[n, 1], poses[n, 2]
        c, s = math.cos(th), math.sin(th)
        if not unicycle:
            poses[n, 0] = x + (c * vx - s * vy) * dt
            poses[n, 1] = y + (s * vx + c * vy) * dt
            continue
        th2 = th + w * dt
        if abs(w) < 1e-9:
            poses[n, 0] = x + vx * c * dt
            poses[n, 1] = y + vx * s * dt
        else:
            poses[n, 0] = x + vx / w * (math.sin(th2) - s)
            poses[n, 1] = y - vx / w * (math.cos(th2) - c)
        wrapped = (th2 + math.pi) % (2.0 * math.pi) - math.pi  # wrap_angle: a float's % rounds as np.mod does
        poses[n, 2] = wrapped + 2.0 * math.pi if wrapped <= -math.pi else wrapped


def _clearances_loop(p, first, second, pair_radii, obstacle_c, obstacle_r, radii):  # pragma: no cover - compiled
    """World._check_clearances' minima: the least distance between two robots' centres, the least gap
    between a robot and an obstacle, and whether any pair touches (a gap below zero)."""
    robot_min, obstacle_min, touching = math.inf, math.inf, False
    for k in range(len(first)):
        dist = math.hypot(p[first[k], 0] - p[second[k], 0], p[first[k], 1] - p[second[k], 1])
        robot_min = min(robot_min, dist)
        touching = touching or dist - pair_radii[k] < 0
    for a in range(p.shape[0]):
        for o in range(len(obstacle_r)):
            clear = math.hypot(p[a, 0] - obstacle_c[o, 0], p[a, 1] - obstacle_c[o, 1]) - obstacle_r[o] - radii[a]
            obstacle_min = min(obstacle_min, clear)
            touching = touching or clear < 0
    return robot_min, obstacle_min, touching


_integrate_compiled = compiled(_integrate_loop)
_clearances_compiled = compiled(_clearances_loop)


def integrate_pose(pose: np.ndarray, cmd_body: np.ndarray, dt: float, kinematics: str) -> np.ndarray:
    """Exact integration of a constant body-frame command over ``dt`` seconds.

    Parameters
    ----------
    pose : (3,) [x, y, theta] world frame.
    cmd_body : (3,) [vx, vy, wz] body frame (m/s, m/s, rad/s). The single integrator
        ignores wz and moves without turning; the unicycle ignores vy.
    """
    x, y, th = pose
    if kinematics == Kinematics.SINGLE_INTEGRATOR:
        c, s = math.cos(th), math.sin(th)
        return np.array([x + (c * cmd_body[0] - s * cmd_body[1]) * dt,
                         y + (s * cmd_body[0] + c * cmd_body[1]) * dt, th])
    v, w = cmd_body[0], cmd_body[2]
    if abs(w) < 1e-9:
        return np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th])
    th2 = th + w * dt
    return np.array([x + v / w * (math.sin(th2) - math.sin(th)),
                     y - v / w * (math.cos(th2) - math.cos(th)), float(wrap_angle(th2))])


class World:
    """Ground truth of one run."""

    def __init__(self, scenario: Scenario, *, sensing: str | None = None) -> None:
        self.scenario = scenario
        self.sensing = sensing or scenario.sensing.mode
        self.ids = scenario.robot_ids
        self.index = {rid: n for n, rid in enumerate(self.ids)}
        self.starts = np.array([r.start for r in scenario.robots], dtype=float)
        self.poses = self.starts.copy()
        self.radii = np.array([r.radius_m for r in scenario.robots])
        self.applied = np.zeros((len(self.ids), 3))
        # Camera yaw relative to the body: the mount yaw, moved by the pan servo in 'tracking' mode.
        self.pan = np.array([r.camera_yaw_rad for r in scenario.robots], dtype=float)
        self._init_self_sensing()
        self.pending: list[list[_Pending]] = [[] for _ in self.ids]
        self.t_s = 0.0
        # One noise stream per robot's camera: frames of different robots may then be
        # rendered in any order or in parallel and still be the same for a seed.
        self.rngs = {rid: camera_noise_rng(scenario.seed, rid) for rid in self.ids}
        self._init_timing_faults()
        self.collisions: list[CollisionEvent] = []
        self._in_contact: set[tuple[str, int, int]] = set()
        self.min_robot_distance_m = math.inf
        self.min_obstacle_clearance_m = math.inf
        self._obst_c = np.array([o.center for o in scenario.obstacles]).reshape(-1, 2)
        self._obst_r = np.array([o.radius_m for o in scenario.obstacles])
        self._renderer = None
        self._pairs = np.triu_indices(len(self.ids), 1)
        self._pair_radii = self.radii[self._pairs[0]] + self.radii[self._pairs[1]]
        self._check_clearances()

    # ------------------------------------------------------------------ time

    def frame_time(self, k: int) -> float:
        """Capture time of frame ``k`` (s)."""
        return k / self.scenario.timing.frame_rate_hz

    def command_due_time(self, stamp_s: float) -> float:
        """When a command computed from a frame captured at ``stamp_s`` takes effect."""
        return stamp_s + self.scenario.timing.delay_s

    def command(self, robot_id: int, cmd_body: np.ndarray, stamp_s: float,
                camera_yaw_body: float | None = None) -> None:
        """Queue a body-frame command [vx, vy, wz] computed from the frame captured at ``stamp_s``.

        With camera pan 'tracking', ``camera_yaw_body`` is the pan servo's new set-point
        (rad, relative to the body); it takes effect with the command.
        """
        cmd = np.asarray(cmd_body, dtype=float).reshape(3)
        if not np.all(np.isfinite(cmd)):
            raise ValueError(f"robot {robot_id}: command must be finite, got {cmd}")
        if camera_yaw_body is not None and not math.isfinite(camera_yaw_body):
            raise ValueError(f"robot {robot_id}: camera yaw must be finite, got {camera_yaw_body}")
        due = max(self.command_due_time(stamp_s) + self._delay_jitter(robot_id), self.t_s)
        if self._jitter_s > 0.0:  # a jittered command never overtakes the robot's previous one
            due = self._last_due[robot_id] = max(due, self._last_due[robot_id])
        queue = self.pending[self.index[robot_id]]
        queue.append(_Pending(due, cmd, camera_yaw_body))
        queue.sort(key=lambda p: p.due_s)

    # ------------------------------------------------------------------ timing faults

    def _init_timing_faults(self) -> None:
        timing = self.scenario.timing
        seed = self.scenario.seed
        self._drop_rngs = {rid: np.random.default_rng([seed, rid, DROP_STREAM]) for rid in self.ids}
        self._drops: dict[int, list[bool]] = {rid: [] for rid in self.ids}
        self._jitter_rngs = {rid: np.random.default_rng([seed, rid, JITTER_STREAM]) for rid in self.ids}
        self._last_due = dict.fromkeys(self.ids, -math.inf)
        self._drop_p, self._jitter_s = timing.frame_drop_prob, timing.delay_jitter_s

    def _init_self_sensing(self) -> None:
        sc = self.scenario
        # Wheel odometry with errors: the pose each such robot believes, in its start frame, integrated
        # step by step from its true motion; exact odometry is the true pose (no state).
        self._odom = {n: np.zeros(3) for n, r in enumerate(sc.robots) if not r.odometry.exact}
        self._odom_rngs = {n: np.random.default_rng([sc.seed, sc.robots[n].id, ODOMETRY_STREAM]) for n in self._odom}
        # The pan servo: its set-point (rad, body), set-points still on their way (due s, yaw), slew rate.
        self.pan_target = self.pan.copy()
        self._pan_queue: list[list[tuple[float, float]]] = [[] for _ in self.ids]
        self._pan_rate = math.radians(sc.camera.pan_rate_dps)
        self._pan_delay = sc.camera.pan_delay_s

    def frame_dropped(self, robot_id: int, k: int) -> bool:
        """True when robot ``robot_id``'s frame ``k`` is lost (``timing.frame_drop_prob``).

        A pure function of seed, robot and frame: frames may be asked for in any order, repeatedly.
        """
        if self._drop_p <= 0.0 or k < 0:
            return False
        drops, rng = self._drops[robot_id], self._drop_rngs[robot_id]
        while len(drops) <= k:
            drops.append(bool(rng.random() < self._drop_p))
        return drops[k]

    def _delay_jitter(self, robot_id: int) -> float:
        """The extra delay (s) of this robot's next command: uniform in [0, delay_jitter_s]."""
        if self._jitter_s <= 0.0:
            return 0.0
        return float(self._jitter_rngs[robot_id].uniform(0.0, self._jitter_s))

    def advance(self, t_target_s: float) -> None:
        """Integrate up to ``t_target_s``, applying queued commands exactly at their due times."""
        dt_max = self.scenario.timing.physics_dt_s
        kin = self.scenario.kinematics
        while self.t_s < t_target_s - 1e-12:
            self._apply_due()
            t_next = min(t_target_s, self.t_s + dt_max)
            due = [q[0].due_s for q in self.pending if q] + [q[0][0] for q in self._pan_queue if q]
            if due:
                t_next = min(t_next, max(min(due), self.t_s))
            if t_next <= self.t_s:  # a command is due now; loop to apply it
                continue
            dt = t_next - self.t_s
            if _integrate_compiled is not None and not self._odom:  # the same poses, in place, by a compiled loop
                _integrate_compiled(self.poses, self.applied, dt, kin == Kinematics.UNICYCLE)
            else:
                moving = np.any(self.applied != 0.0, axis=1)
                if moving.any():
                    before = self.poses.copy() if self._odom else None
                    self.poses[moving] = integrate_poses(self.poses[moving], self.applied[moving], dt, kin)
                    if before is not None:
                        self._integrate_odometry(before, moving)
            if self._pan_rate > 0.0:
                self._slew_pans(dt)
            self.t_s = t_next
            self._check_clearances()
        self.t_s = max(self.t_s, t_target_s)
        self._apply_due()

    def _apply_due(self) -> None:
        for n, queue in enumerate(self.pending):
            while queue and queue[0].due_s <= self.t_s + 1e-12:
                item = queue.pop(0)
                self.applied[n] = item.cmd
                if item.camera_yaw_body is not None and self.scenario.camera.pan == PanMode.TRACKING:
                    yaw = float(wrap_angle(item.camera_yaw_body))
                    if self._pan_delay > 0.0:
                        self._pan_queue[n].append((item.due_s + self._pan_delay, yaw))
                    else:
                        self._set_pan(n, yaw)
        for n, pan_queue in enumerate(self._pan_queue):
            while pan_queue and pan_queue[0][0] <= self.t_s + 1e-12:
                self._set_pan(n, pan_queue.pop(0)[1])

    def _set_pan(self, n: int, yaw: float) -> None:
        """The pan servo of robot row ``n`` gets the set-point ``yaw`` (rad, body); without a rate limit it is there."""
        self.pan_target[n] = yaw
        if self._pan_rate <= 0.0:
            self.pan[n] = yaw

    def _slew_pans(self, dt: float) -> None:
        """Turn every pan toward its set-point by at most ``pan_rate_dps`` for ``dt`` seconds (the short way)."""
        step = self._pan_rate * dt
        for n in range(len(self.ids)):
            err = float(wrap_angle(self.pan_target[n] - self.pan[n]))
            if err != 0.0:
                self.pan[n] = self.pan_target[n] if abs(err) <= step else float(
                    wrap_angle(self.pan[n] + math.copysign(step, err)))

    def _integrate_odometry(self, before: np.ndarray, moving: np.ndarray) -> None:
        """Add each erring odometry's reading of the step from ``before`` (M, 3) to the poses now."""
        for n, odom in self._odom.items():
            if not moving[n]:
                continue
            spec = self.scenario.robots[n].odometry
            dx, dy, dth = relative_pose(before[n], self.poses[n])  # the true step, in the body frame at its start
            ds = math.hypot(dx, dy)
            wheel = ds + self.radii[n] * abs(dth)  # the wheels' travel (r for half the wheel base)
            rng = self._odom_rngs[n]
            dx, dy = (1.0 + spec.scale) * dx, (1.0 + spec.scale) * dy
            dth = (1.0 + spec.turn_scale) * dth + math.radians(spec.heading_deg_per_m) * ds
            if spec.position_m_per_sqrt_m > 0.0:
                ex, ey = rng.normal(0.0, spec.position_m_per_sqrt_m * math.sqrt(wheel), 2)
                dx, dy = dx + ex, dy + ey
            if spec.heading_deg_per_sqrt_m > 0.0:
                dth += rng.normal(0.0, math.radians(spec.heading_deg_per_sqrt_m) * math.sqrt(wheel))
            self._odom[n] = compose(odom, np.array([dx, dy, dth]))

    # ------------------------------------------------------------------ safety metrics

    def _check_clearances(self) -> None:
        p = self.poses[:, :2]
        if _clearances_compiled is not None and not self._in_contact:  # the same minima by a compiled loop
            robot_min, obstacle_min, touching = _clearances_compiled(
                p, self._pairs[0], self._pairs[1], self._pair_radii, self._obst_c, self._obst_r, self.radii)
            self.min_robot_distance_m = min(self.min_robot_distance_m, robot_min)
            self.min_obstacle_clearance_m = min(self.min_obstacle_clearance_m, obstacle_min)
            if not touching:  # contacts are rare: only then walk the pairs (below)
                return
        M = len(self.ids)
        if M > 1:
            iu = self._pairs
            d = p[iu[0]] - p[iu[1]]
            dist = np.hypot(d[:, 0], d[:, 1])
            self.min_robot_distance_m = min(self.min_robot_distance_m, float(dist.min()))
            gaps = dist - self._pair_radii
            touching = gaps < 0
            if touching.any() or self._in_contact:  # contacts are rare: only then walk the pairs
                for n in range(len(gaps)):
                    self._contact("robot", int(iu[0][n]), int(iu[1][n]), bool(touching[n]))
        if len(self._obst_r):
            d = p[:, None, :] - self._obst_c[None, :, :]
            clear = np.hypot(d[..., 0], d[..., 1]) - self._obst_r[None, :] - self.radii[:, None]
            self.min_obstacle_clearance_m = min(self.min_obstacle_clearance_m, float(clear.min()))
            touching = clear < 0
            if touching.any() or self._in_contact:
                for a in range(M):
                    for o in range(len(self._obst_r)):
                        self._contact("obstacle", a, o, bool(touching[a, o]))

    def _contact(self, kind: str, a: int, b: int, touching: bool) -> None:
        key = (kind, a, b)
        if touching and key not in self._in_contact:
            self._in_contact.add(key)
            other = self.ids[b] if kind == "robot" else b
            self.collisions.append(CollisionEvent(self.t_s, kind, self.ids[a], other))
        elif not touching:
            self._in_contact.discard(key)

    # ------------------------------------------------------------------ what a robot can know

    def odom(self, robot_id: int) -> np.ndarray:
        """The robot's own odometry pose [x, y, theta]: its pose in its start frame as its wheels tell it
        (``robots[i].odometry``; exact by default: the true pose in the start frame)."""
        n = self.index[robot_id]
        if n in self._odom:
            return self._odom[n].copy()
        return relative_pose(self.starts[n], self.poses[n])

    def odom_error(self, robot_id: int) -> float:
        """How far (m) the robot's odometry position is from its true pose in its start frame."""
        n = self.index[robot_id]
        true = relative_pose(self.starts[n], self.poses[n])
        return float(np.hypot(*(self.odom(robot_id)[:2] - true[:2])))

    def camera_yaw_body(self, robot_id: int) -> float:
        """The camera's yaw relative to the body (what the pan encoder reads).

        'fixed': the mount yaw; 'stabilized': the mount yaw held in the odom frame;
        'tracking': wherever the robot's own controller last pointed the pan servo.
        """
        n = self.index[robot_id]
        if self.scenario.camera.pan == PanMode.STABILIZED:
            return float(wrap_angle(self.pan[n] - self.odom(robot_id)[2]))
        return float(self.pan[n])

    def camera_yaw_world(self, robot_id: int) -> float:
        """The camera's yaw in the world frame."""
        n = self.index[robot_id]
        return float(wrap_angle(self.poses[n, 2] + self.camera_yaw_body(robot_id)))

    @property
    def renderer(self):
        """The frame renderer (built on first use: ideal sensing needs none)."""
        if self._renderer is None:
            self._renderer = build_renderer(self.scenario)
        return self._renderer

    def render(self, robot_id: int, reuse: bool = False) -> np.ndarray:
        """The robot's camera frame now (HxWx3 uint8 BGR). Draws pixel noise from that camera's generator.
        ``reuse``: a frame valid only until the next one is rendered, for a caller done with it by then
        (no new image written each frame: ``Renderer.render``)."""
        n = self.index[robot_id]
        return render_camera(self.renderer, self.scenario, self.poses, self.applied[n], n,
                             self.camera_yaw_world(robot_id), self.rngs[robot_id], reuse)

    def ideal_detections(self, robot_id: int, stamp_s: float) -> list[Detection]:
        """Geometric detections of what is inside the camera's field of view (no occlusion).

        With ``sensing.quantize`` the range is rounded as a camera would: the marker's
        image height and the centre column to whole pixels.
        """
        sc = self.scenario
        n = self.index[robot_id]
        pose = self.poses[n]
        yaw_body = self.camera_yaw_body(robot_id)
        half_fov = sc.camera.hfov_rad / 2.0
        out: list[Detection] = []
        objects = [(ROBOT, rid, self.poses[m, :2], self.radii[m], sc.robot(rid).marker_height_m)
                   for m, rid in enumerate(self.ids) if m != n]
        objects += [(OBSTACLE, 0, o.center, o.radius_m, sc.obstacle_height_m) for o in sc.obstacles]
        for kind, rid, centre, radius, height in objects:
            p = world_to_frame(pose, centre)
            rng_m = float(np.hypot(*p))
            bearing = math.atan2(p[1], p[0])
            psi = float(wrap_angle(bearing - yaw_body))  # bearing in the camera frame
            if rng_m <= radius or abs(psi) > half_fov:
                continue
            if sc.sensing.quantize:
                rng_m, psi = _quantize(rng_m, psi, radius, height, sc.camera.fx_px, sc.camera.fy_px)
                bearing = psi + yaw_body
            out.append(from_range_bearing(kind, rid, rng_m, bearing, radius, stamp_s))
        return out

    def ground_truth(self) -> np.ndarray:
        """World poses (M, 3), robots in scenario order."""
        return self.poses.copy()


def build_renderer(sc: Scenario):
    """The scenario's renderer: every robot and obstacle, the scenario's camera."""
    from swarm_formation.core.perception.camera import PinholeCamera
    from swarm_formation.core.perception.renderer import Renderer

    return Renderer(PinholeCamera.from_spec(sc.camera), sc.camera.mount_height_m, list(sc.robots),
                    [(o.center, o.radius_m) for o in sc.obstacles], sc.obstacle_height_m, sc.obstacle_color_bgr,
                    imaging=sc.camera.imaging, seed=sc.seed)


def render_camera(renderer, sc: Scenario, poses: np.ndarray, cmd_body: np.ndarray, n: int,
                  cam_yaw_world: float, rng: np.random.Generator, reuse: bool = False) -> np.ndarray:
    """Robot row ``n``'s camera frame: all robots at ``poses`` (M, 3), robot n moving with its applied
    command ``cmd_body`` over the exposure (motion blur), noise from the camera's generator ``rng``.
    ``reuse``: the renderer's kept canvas, valid until its next frame (``Renderer.render``)."""
    return renderer.render(poses[n, :2], cam_yaw_world, poses[:, :2], exclude_index=n, rng=rng,
                           noise_std=sc.camera.noise_std, ego_velocity=camera_velocity(sc, poses[n], cmd_body),
                           reuse=reuse)


def camera_velocity(sc: Scenario, pose: np.ndarray, cmd_body: np.ndarray) -> tuple[float, float, float]:
    """(vx, vy, wz) of a robot's camera in the world frame (m/s, rad/s) under its body command.

    The single integrator does not turn; a unicycle's camera turns with it, unless the pan servo
    holds it still in the odometry frame (pan 'stabilized').
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    if sc.kinematics == Kinematics.SINGLE_INTEGRATOR:
        return (c * cmd_body[0] - s * cmd_body[1], s * cmd_body[0] + c * cmd_body[1], 0.0)
    wz = 0.0 if sc.camera.pan == PanMode.STABILIZED else float(cmd_body[2])
    return (c * cmd_body[0], s * cmd_body[0], wz)


DROP_STREAM, JITTER_STREAM, ODOMETRY_STREAM = 1, 2, 3  # tags of the fault generators (the pixel noise has none)


def camera_noise_rng(seed: int, robot_id: int) -> np.random.Generator:
    """The pixel-noise generator of one robot's camera for a scenario seed."""
    return np.random.default_rng([seed, robot_id])


def _quantize(range_m: float, psi: float, radius: float, height: float, fx: float, fy: float) -> tuple[float, float]:
    z_near = (range_m - radius) * math.cos(psi)
    h_px = max(1.0, round(fy * height / z_near))
    u_px = round(fx * math.tan(psi))
    psi_q = math.atan2(u_px, fx)
    return fy * height / h_px / math.cos(psi_q) + radius, psi_q
