"""The simulated world as a ROS node (simulation only; a real robot has drivers instead).

It owns one core :class:`World`, renders every robot's camera frames and
publishes, per robot ``/robot<i>/``: ``camera/image_raw``, ``camera/camera_info``,
``odom`` and (camera pan not ``fixed``) ``joint_states``; with ideal sensing it
publishes ``detections`` itself instead of images. Globally: ``/clock``,
``/sim/ground_truth`` (PoseArray, world frame, pose k = robot k+1) and
``/sim/status`` (std_msgs/String, JSON, for the launcher's progress line). It
subscribes ``/robot<i>/cmd_vel`` and, with camera pan ``tracking``,
``/robot<i>/camera/pan_command`` (JointState ``camera_pan``: the servo set-point,
applied with the command of the same frame).

Lock-step (default): frame k is exactly one iteration of ``core.simulator``::

    world.advance(t_k); log; stop if the goal has held   (GoalMonitor)
    publish /clock t_k, then per robot odom(t_k), image(t_k), all stamped t_k
    wait for one cmd_vel (and pan_command) from every robot in wait_for_robots
    world.command(i, cmd_i, t_k, pan_i)                 (applied at t_k + delay)

Real time: frames go out on the wall clock at the frame rate, robot n's camera
n/M of a frame period after robot 1's (``camera_sync: staggered``, the default:
unsynchronised cameras, as on real robots) or all at once (``synchronous``);
each cmd_vel that arrives is applied at max(capture stamp + delay, now); nothing
waits.

At the end (goal reached and settled, or duration) it writes ``summary.json``
(core ``metrics.summarize`` keys), ``trajectory.csv``/``.npz`` and
``world_stats.json`` (start-up, latency, frames) into ``out_dir`` and exits 0.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from dataclasses import replace
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray, Twist
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from swarm_formation.core.errors import ScenarioError
from swarm_formation.core.metrics import GoalMonitor, TrajectoryLog, goal_errors, summarize, worst_formation_error
from swarm_formation.core.scenario import Scenario, load_scenario
from swarm_formation.core.world import World
from swarm_formation.nodes import conversions as cv
from swarm_formation.nodes.common import (RECORDER_MATCHED_TOPIC, convert, lockstep_qos, pub_events, publisher_qos,
                                         sub_events, subscription_qos)
from swarm_formation.nodes.cdr_reader import joint_states_cdr_to_pan, twist_cdr_to_cmd
from swarm_formation.nodes.cdr_template import CdrTemplate, OdomTemplate, PanTemplate, PoseArrayTemplate
from swarm_formation.nodes.detections_cdr import detections_to_cdr
from swarm_formation.nodes.image_cdr import image_to_cdr
from swarm_formation.nodes.executor import LeanExecutor
from swarm_formation.nodes.params import declare

WORLD_PARAMS = {
    "scenario": "",
    "lockstep": True,
    "realtime_factor": 1.0,  # real-time mode: sim seconds per wall second
    "out_dir": "",
    "duration_s": 0.0,  # > 0 overrides the scenario's
    "seed": -1,  # >= 0 overrides the scenario's
    "sensing": "",  # '' = the scenario's; 'camera' | 'ideal'
    "wait_for_robots": [0],  # lock-step waits for these robots' cmd_vel; [0] = all
    "stop_at_goal": True,
    "status_period_s": 0.2,  # wall seconds between /sim/status messages
    "startup_timeout_s": 0.0,  # > 0: give up waiting for the nodes after this long (exit 1)
    "camera_sync": "staggered",  # real time: 'staggered' (robot n captures n/M of a period late) | 'synchronous'
    "frame_timeout_s": 60.0,  # lock-step, > 0: give up when a frame is not answered after this long (exit 3)
    "wait_for_recorder": False,  # frame 0 waits for the recorder's RECORDER_MATCHED_TOPIC message
}
WAIT_LOG_PERIOD_S = 5.0
EXIT_STALLED = 3  # lock-step: a frame went unanswered for frame_timeout_s (the launcher names it)


def scenario_with_overrides(sc: Scenario, *, duration_s: float | None = None, seed: int | None = None) -> Scenario:
    """The scenario with the launcher's --duration and --seed applied (None: keep)."""
    if duration_s is not None:
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ScenarioError(f"{sc.path}: --duration must be > 0 s, got {duration_s}")
        sc = sc.with_overrides(timing=replace(sc.timing, duration_s=float(duration_s)))
    if seed is not None:
        if seed < 0:
            raise ScenarioError(f"{sc.path}: --seed must be >= 0, got {seed}")
        sc = sc.with_overrides(seed=int(seed))
    return sc


class WorldNode(Node):
    """Simulation: ground truth, cameras, odometry, clock; applies cmd_vel."""

    def __init__(self) -> None:
        super().__init__("world")
        self.t_created = time.monotonic()
        v = declare(self, WORLD_PARAMS)
        if not v["scenario"]:
            raise ValueError("parameter 'scenario' (path of the scenario YAML) is required")
        try:
            sc = scenario_with_overrides(load_scenario(v["scenario"]),
                                         duration_s=v["duration_s"] if v["duration_s"] > 0 else None,
                                         seed=v["seed"] if v["seed"] >= 0 else None)
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        if v["sensing"] not in ("", "camera", "ideal"):
            raise ValueError(f"parameter 'sensing' must be camera or ideal, got {v['sensing']!r}")
        if not (v["realtime_factor"] > 0):
            raise ValueError(f"parameter 'realtime_factor' must be > 0, got {v['realtime_factor']}")
        self.sc = sc
        self.lockstep = bool(v["lockstep"])
        self.rate = float(v["realtime_factor"])
        self.out_dir = Path(v["out_dir"]) if v["out_dir"] else None
        self.stop_at_goal = bool(v["stop_at_goal"])
        self.status_period_s = float(v["status_period_s"])
        self.startup_timeout_s = float(v["startup_timeout_s"])
        self.frame_timeout_s = float(v["frame_timeout_s"])
        if v["camera_sync"] not in ("staggered", "synchronous"):
            raise ValueError(f"parameter 'camera_sync' must be staggered or synchronous, got {v['camera_sync']!r}")
        self.stagger = v["camera_sync"] == "staggered"
        self.stalled = False
        self.world = World(sc, sensing=v["sensing"] or None)
        self.camera = self.world.sensing == "camera"
        self.pan_joint = sc.camera.pan != "fixed"
        self.tracking = sc.camera.pan == "tracking"
        ids = sc.robot_ids
        wait = [int(i) for i in v["wait_for_robots"] if int(i) != 0] or list(ids)
        unknown = sorted(set(wait) - set(ids))
        if unknown:
            raise ValueError(f"parameter 'wait_for_robots': unknown robot ids {unknown} (robots: {list(ids)})")
        self.wait_ids = tuple(i for i in ids if i in wait)

        pq = publisher_qos(self.lockstep)
        pe, se = pub_events(self.lockstep), sub_events(self.lockstep)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10, **pe)
        # Transient local with the whole run as history: an analysis node that joins late still gets every sample.
        self.truth_pub = self.create_publisher(PoseArray, "/sim/ground_truth",
                                               lockstep_qos(min(self.n_frames(), 5000)), **pe)
        self.status_pub = self.create_publisher(String, "/sim/status", 10, **pe)
        self.pubs: dict[int, dict] = {}
        self.inbox: dict[int, deque] = {}
        self.pan_inbox: dict[int, deque] = {}
        for rid in ids:
            ns = f"/robot{rid}"
            p = {"odom": self.create_publisher(Odometry, f"{ns}/odom", pq, **pe),
                 "info": self.create_publisher(CameraInfo, f"{ns}/camera/camera_info", pq, **pe)}
            if self.camera:  # 755 KB a frame: two kept (a recorder of images may lose frames if it lags more)
                p["image"] = self.create_publisher(Image, f"{ns}/camera/image_raw", publisher_qos(self.lockstep, 2),
                                                   **pe)
            else:
                p["dets"] = self.create_publisher(MarkerArray, f"{ns}/detections", pq, **pe)
            if self.pan_joint:
                p["pan"] = self.create_publisher(JointState, f"{ns}/joint_states", pq, **pe)
            self.pubs[rid] = p
            self.inbox[rid] = deque()
            self.pan_inbox[rid] = deque()
            # raw=True: commands are read from their CDR bytes (cdr_reader.py).
            self.create_subscription(Twist, f"{ns}/cmd_vel", lambda data, rid=rid: self.on_cmd(rid, data),
                                     subscription_qos(self.lockstep, depth=50), raw=True, **se)
            if self.tracking:
                self.create_subscription(JointState, f"{ns}/camera/pan_command",
                                         lambda data, rid=rid: self.on_pan(rid, data),
                                         subscription_qos(self.lockstep, depth=50), raw=True, **se)

        # The recorder matches the world's writers (and the robots') in its own time. A late
        # match recovers LOCKSTEP_HISTORY frames in lock-step and nothing in real time (volatile),
        # so with a recorder the run starts once it has matched them all.
        self.recorder_matched = not bool(v["wait_for_recorder"])
        if not self.recorder_matched:
            self.create_subscription(String, RECORDER_MATCHED_TOPIC, self.on_recorder_matched, lockstep_qos(1), **se)

        self.executor_ = LeanExecutor(self)
        self.marker_heights = {r.id: r.marker_height_m for r in sc.robots}  # ideal detections' markers
        self.templates = {"clock": CdrTemplate(Clock()), "truth": PoseArrayTemplate(len(ids))}
        for rid in ids:
            self.templates[rid, "odom"] = OdomTemplate(f"robot{rid}/odom", f"robot{rid}/base_link")
            self.templates[rid, "pan"] = PanTemplate()
            self.templates[rid, "info"] = CdrTemplate(cv.camera_info_msg(sc.camera, 0.0, f"robot{rid}/camera"))
        self.log = TrajectoryLog(ids)
        self.monitor = GoalMonitor(sc)
        self.reached = False
        self.k = 0
        self.t_run0 = None
        self.last_status = -math.inf
        self.startup_s = None
        # real-time bookkeeping: per robot the frames awaiting their command (stamp, wall sent)
        self.awaiting: dict[int, deque] = {rid: deque() for rid in ids}
        self.latencies_s: list[float] = []
        self.latency_stamps_s: list[float] = []  # capture stamp of each latency sample
        self.frames_sent = 0
        self.cmds_received = 0
        self.frames_skipped = 0
        self.bad_cmds = 0
        self.answered = 0
        mode = "lock-step" if self.lockstep else f"real time x{self.rate:g}"
        self.get_logger().info(f"scenario {sc.name!r}: {len(ids)} robots, {self.world.sensing} sensing, {mode}, "
                               f"duration {sc.timing.duration_s:g} s, seed {sc.seed}")

    # ------------------------------------------------------------------ callbacks

    def on_pan(self, rid: int, data: bytes) -> None:
        got = convert(self, f"/robot{rid}/camera/pan_command", joint_states_cdr_to_pan, data)
        if got is not None:
            self.pan_inbox[rid].append((got[1], got[0] / 1e9))  # (set-point, frame stamp s, as from_stamp)
        elif self.lockstep:  # a bad set-point still answers its frame (pan kept)
            self.pan_inbox[rid].append((None, None))

    def pop_pan(self, rid: int) -> tuple[float | None, float | None]:
        """(set-point, frame stamp) of the robot's next (lock-step) or newest (real time) pan command."""
        q = self.pan_inbox[rid]
        if not q:
            return None, None
        if self.lockstep:
            return q.popleft()
        item = q[-1]
        q.clear()
        return item

    def on_recorder_matched(self, msg: String) -> None:
        if not self.recorder_matched:
            self.get_logger().info(f"recorder matched: {msg.data}")
        self.recorder_matched = True

    def on_cmd(self, rid: int, data: bytes) -> None:
        cmd = convert(self, f"/robot{rid}/cmd_vel", twist_cdr_to_cmd, data)
        self.bad_cmds += cmd is None
        self.cmds_received += 1
        if self.lockstep:
            # A bad command still answers its frame (as zero): the frame must not wait forever.
            self.inbox[rid].append(np.zeros(3) if cmd is None else cmd)
            return
        # The frame this command answers: the stamp of the pan command sent just before it
        # (tracking), else the oldest frame of this robot not yet answered.
        yaw, stamp = self.pop_pan(rid) if self.tracking else (None, None)
        sent = self.awaiting[rid]
        if stamp is not None:
            while sent and sent[0][0] < stamp - 1e-9:
                sent.popleft()
        if sent:
            stamp, wall = sent.popleft()
            self.latencies_s.append(time.monotonic() - wall)
            self.latency_stamps_s.append(stamp)
            self.answered += 1
        if cmd is None:
            return
        self.world.advance(max(self.sim_now(), self.world.t_s))
        self.world.command(rid, cmd, stamp if stamp is not None else self.world.t_s, yaw)

    # ------------------------------------------------------------------ helpers

    def sim_now(self) -> float:
        return (time.monotonic() - self.t_run0) * self.rate

    def spin_for(self, timeout_s: float) -> None:
        self.executor_.spin_once(max(timeout_s, 0.0))

    def missing_endpoints(self) -> list[str]:
        """What the run still waits for before frame 0 (nodes not yet matched).

        A writer is ready when the robot's own node subscribes its topic and the writer has
        matched every reader the graph shows: counting matched readers alone let the
        recorder's subscription stand in for a controller that had not matched yet.
        """
        out = []
        for rid in self.wait_ids:
            p, ns = self.pubs[rid], f"/robot{rid}"
            if self.count_publishers(f"{ns}/cmd_vel") < 1:
                out.append(f"robot{rid}/controller (cmd_vel)")
            if not self._writer_ready(p["odom"], f"{ns}/odom", ns, 1):
                out.append(f"robot{rid}/controller (odom)")
            if self.camera and not self._writer_ready(p["image"], f"{ns}/camera/image_raw", ns, 1):
                out.append(f"robot{rid}/depth_estimator (camera/image_raw)")
            if not self.camera and not self._writer_ready(p["dets"], f"{ns}/detections", ns, 1):
                out.append(f"robot{rid}/controller (detections)")
            readers = int(self.camera) + int(self.tracking)  # estimator reads the pan; a tracking controller too
            if self.pan_joint and not self._writer_ready(p["pan"], f"{ns}/joint_states", ns, readers):
                out.append(f"robot{rid} (joint_states)")
            if self.tracking and self.count_publishers(f"{ns}/camera/pan_command") < 1:
                out.append(f"robot{rid}/controller (camera/pan_command)")
            if not self._writer_ready(p["info"], f"{ns}/camera/camera_info", ns, 0):
                out.append(f"{ns}/camera/camera_info (a reader not matched yet)")
        # The world's global writers: /clock is volatile (a late match loses what was sent), and
        # the world is gone when the run ends, so every reader must have matched before frame 0.
        for pub, topic in ((self.clock_pub, "/clock"), (self.truth_pub, "/sim/ground_truth")):
            if not self._writer_ready(pub, topic, "", 0):
                out.append(f"{topic} (a reader not matched yet)")
        if not self.recorder_matched:
            out.append(f"recorder ({RECORDER_MATCHED_TOPIC})")
        return out

    def _writer_ready(self, pub, topic: str, ns: str, own_readers: int) -> bool:
        """The robot's ``own_readers`` subscriptions exist and ``pub`` has matched every reader of ``topic``."""
        infos = self.get_subscriptions_info_by_topic(topic)
        own = sum(1 for i in infos if i.node_namespace == ns)
        return own >= own_readers and pub.get_subscription_count() >= max(len(infos), own_readers)

    def wait_for_nodes(self) -> bool:
        last_log = time.monotonic()
        while rclpy.ok(context=self.context):
            missing = self.missing_endpoints()
            if not missing:
                self.startup_s = time.monotonic() - self.t_created
                self.get_logger().info(f"all nodes matched after {self.startup_s:.2f} s")
                self.publish_status(force=True)
                return True
            now = time.monotonic()
            if self.startup_timeout_s > 0 and now - self.t_created > self.startup_timeout_s:
                self.get_logger().error(f"start-up timed out; missing: {', '.join(missing)}")
                return False
            if now - last_log > WAIT_LOG_PERIOD_S:
                self.get_logger().info(f"waiting for: {', '.join(missing)}")
                last_log = now
            self.publish_status(waiting=missing)
            self.spin_for(0.05)
        return False

    def publish_status(self, *, force: bool = False, done: bool = False, waiting: list[str] | None = None) -> None:
        now = time.monotonic()
        if not force and not done and now - self.last_status < self.status_period_s:
            return
        self.last_status = now
        t = self.log.times[-1] if self.log.times else 0.0
        wall = now - self.t_run0 if self.t_run0 is not None else 0.0
        row = self.world.ground_truth()
        status = {
            "t": t, "wall": wall, "rtf": t / wall if wall > 0 else 0.0,
            "duration": self.sc.timing.duration_s,
            "matched": waiting is None, "waiting": waiting or [],
            "reached": self.reached, "collisions": len(self.world.collisions),
            "formation_error_m": worst_formation_error(self.sc, row),
            "goal_distance_m": goal_errors(self.sc, row)["max"],
            "done": done,
        }
        self.status_pub.publish(String(data=json.dumps(status)))

    def publish_frame(self, t_k: float) -> None:
        """Clock, ground truth and every robot's sensors at t_k (rendered in robot order: one noise stream)."""
        self.publish_clock_truth(t_k)
        for n in range(len(self.sc.robot_ids)):
            self.publish_sensors(n, t_k)
        self.frames_sent += 1

    def publish_clock_truth(self, t_k: float) -> None:
        # Per-frame messages go out as bytes refilled in serialized templates (cdr_template.py).
        self.clock_pub.publish(self.templates["clock"].fill(t_k))
        self.truth_pub.publish(self.templates["truth"].poses(self.world.ground_truth(), t_k))

    def publish_sensors(self, n: int, t_s: float) -> None:
        """Robot n's odometry, pan angle and camera frame (or ideal detections), captured now, stamped t_s."""
        tpl, w = self.templates, self.world
        rid = self.sc.robot_ids[n]
        wall = time.monotonic()  # capture time of this robot's frame
        p = self.pubs[rid]
        base = f"robot{rid}/base_link"
        p["odom"].publish(tpl[rid, "odom"].odom(w.odom(rid), w.applied[n], t_s))
        yaw = w.camera_yaw_body(rid)
        if self.pan_joint:
            p["pan"].publish(tpl[rid, "pan"].pan(yaw, t_s))
        if self.camera:
            p["info"].publish(tpl[rid, "info"].fill(t_s))
            # CDR bytes built directly: rclpy's serializer costs 0.6 ms per 755 KB frame.
            p["image"].publish(image_to_cdr(w.render(rid), t_s, f"robot{rid}/camera"))
        else:
            p["dets"].publish(detections_to_cdr(w.ideal_detections(rid, t_s), t_s, base, self.marker_heights,
                                                self.sc.obstacle_height_m))
        if not self.lockstep:
            self.awaiting[rid].append((t_s, wall))
            while len(self.awaiting[rid]) > 50:  # never answered: dropped on the way
                self.awaiting[rid].popleft()

    def step_truth(self, t_k: float) -> bool:
        """Advance to t_k and log; True when the run is over (goal reached and settled)."""
        self.world.advance(t_k)
        truth = self.world.ground_truth()
        self.log.append(t_k, truth, self.world.applied)
        if self.stop_at_goal and self.monitor.update(t_k, truth):
            self.reached = True
        return self.reached

    # ------------------------------------------------------------------ the loops

    def n_frames(self) -> int:
        t = self.sc.timing
        return int(np.floor(t.duration_s * t.frame_rate_hz + 1e-9)) + 1

    def run(self) -> None:
        """Wait for the nodes, run to the end, write the outputs."""
        interrupted = False
        ok = False
        try:
            ok = self.wait_for_nodes()
            if ok:
                self.t_run0 = time.monotonic()
                self.run_lockstep() if self.lockstep else self.run_realtime()
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True
        if not self.stop_at_goal:
            self.reached = self.monitor.reached
        if self.t_run0 is not None:
            self.write_outputs(interrupted)
        if rclpy.ok(context=self.context):
            self.publish_status(done=True)
            self.spin_for(0.1)
        if self.stalled and not interrupted:
            raise SystemExit(EXIT_STALLED)
        if not ok and not interrupted:
            raise SystemExit(1)

    def run_lockstep(self) -> None:
        for k in range(self.n_frames()):
            self.k = k
            t_k = self.world.frame_time(k)
            if self.step_truth(t_k):
                break
            self.publish_frame(t_k)
            waited_since = frame_sent = time.monotonic()
            while True:
                missing = [rid for rid in self.wait_ids
                           if not self.inbox[rid] or (self.tracking and not self.pan_inbox[rid])]
                if not missing:
                    break
                if not rclpy.ok(context=self.context):
                    raise ExternalShutdownException()
                if self.frame_timeout_s > 0 and time.monotonic() - frame_sent > self.frame_timeout_s:
                    # Matched but silent (a node hung, or its endpoints half-discovered): fail, do not hang.
                    self.get_logger().error(f"frame {k} (t = {t_k:.2f} s): no cmd_vel from "
                                            f"{', '.join(f'robot{r}' for r in missing)} after "
                                            f"{self.frame_timeout_s:g} s; giving up")
                    self.stalled = True
                    return
                if time.monotonic() - waited_since > WAIT_LOG_PERIOD_S:
                    self.get_logger().warning(f"frame {k} (t = {t_k:.2f} s): still waiting for cmd_vel of "
                                              f"{', '.join(f'robot{r}' for r in missing)}")
                    waited_since = time.monotonic()
                self.spin_for(0.5)
            for rid in self.sc.robot_ids:
                q = self.inbox[rid]
                if len(q) > 1 and rid in self.wait_ids:
                    self.get_logger().warning(f"robot{rid} sent {len(q)} cmd_vel for frame {k}; expected one")
                while q:  # robots not waited for: whatever arrived, in order
                    self.world.command(rid, q.popleft(), t_k, self.pop_pan(rid)[0])
            self.publish_status()

    def run_realtime(self) -> None:
        period = self.sc.timing.frame_period_s
        M = len(self.sc.robot_ids)
        # Robot n's camera captures at t_k + phase[n]: unsynchronised cameras, as on real robots
        # (staggered, default), or all at t_k (synchronous: every period then opens with a burst of
        # all robots' rendering, estimation and control that each robot's answer waits in).
        phase = [n * period / M if self.stagger else 0.0 for n in range(M)]
        n_frames = self.n_frames()
        k = 0
        while k < n_frames:
            t_k = self.world.frame_time(k)
            self.wait_until(t_k)
            behind = int((self.sim_now() - t_k) / period)
            if behind > 0:  # too slow to keep the frame rate: skip, do not queue up
                self.frames_skipped += behind
                k = min(k + behind, n_frames - 1)
                t_k = self.world.frame_time(k)
            self.k = k
            if self.step_truth(t_k):
                break
            self.publish_clock_truth(t_k)
            for n in range(M):
                t_n = t_k + phase[n]
                if phase[n] > 0:
                    self.wait_until(t_n)
                    self.world.advance(max(t_n, self.world.t_s))
                self.publish_sensors(n, t_n)
            self.frames_sent += 1
            self.publish_status()
            k += 1

    def wait_until(self, t_s: float) -> None:
        """Serve callbacks until sim time t_s (real time)."""
        while True:
            if not rclpy.ok(context=self.context):
                raise ExternalShutdownException()
            ahead = (t_s - self.sim_now()) / self.rate
            if ahead <= 0:
                return
            self.spin_for(min(ahead, 0.05))

    def write_outputs(self, interrupted: bool) -> None:
        wall = time.monotonic() - self.t_run0
        w = self.world
        summary = summarize(self.sc, self.log, wall_time_s=wall, reached_goal=self.reached,
                            min_robot_distance_m=w.min_robot_distance_m,
                            min_obstacle_clearance_m=w.min_obstacle_clearance_m, collision_events=w.collisions)
        summary["sensing"] = w.sensing
        lat = np.array(self.latencies_s) * 1000.0
        # Also without the first second: the first frames meet caches, allocators and
        # subscriptions that are still matching (reported separately, never instead).
        steady = lat[np.array(self.latency_stamps_s) >= 1.0] if lat.size else lat

        def spread(ms: np.ndarray) -> dict | None:
            return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
                    "n": int(ms.size)} if ms.size else None

        stats = {
            "mode": "lockstep" if self.lockstep else "realtime",
            "interrupted": interrupted,
            "startup_s": self.startup_s,
            "frames": len(self.log.times),
            "frames_sent": self.frames_sent,
            "cmds_received": self.cmds_received,
            "bad_cmds": self.bad_cmds,
            "frames_skipped": self.frames_skipped,
            "latency_ms": spread(lat),
            "latency_after_1s_ms": spread(steady),
        }
        if not self.lockstep:
            # Frames with no command back (not counting the last frames still in flight at the end).
            stats["frames_unanswered"] = max(0, self.frames_sent * len(self.wait_ids) - self.answered
                                             - len(self.wait_ids))
        self.get_logger().info(f"done at t = {summary['sim_time_s']:.2f} s ({summary['real_time_factor']:.1f} x "
                               f"real time): reached_goal {summary['reached_goal']}, "
                               f"collisions {summary['collisions']}")
        if self.out_dir is None:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (self.out_dir / "world_stats.json").write_text(json.dumps(stats, indent=2) + "\n")
        self.log.save_csv(str(self.out_dir / "trajectory.csv"))
        t, p, c = self.log.arrays()
        np.savez(self.out_dir / "trajectory.npz", times=t, poses=p, commands=c)


def main() -> None:
    """Console script ``world``."""
    from swarm_formation.nodes.common import run_node

    sys.exit(run_node(WorldNode, spin=lambda node: node.run()))


if __name__ == "__main__":
    main()
