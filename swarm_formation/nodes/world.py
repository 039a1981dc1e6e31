"""The simulated world as a ROS node (simulation only; a real robot has drivers instead).

An adapter around the core's frame loop (``core.sim.stepper.FrameStepper`` over one
``core.sim.world.World``): it publishes what the stepper senses and passes the
robots' commands back to it. Its topics are the world's of the topic contract
(``nodes/contract.py``): per robot ``/robot<i>/`` ``camera/image_raw``,
``camera/camera_info`` (camera sensing), ``odom``, ``joint_states`` (camera pan
not ``fixed``), ``detections`` (ideal sensing); globally ``/clock``,
``/sim/ground_truth``, ``/sim/status``; it takes ``cmd_vel`` and
``camera/pan_command`` (pan ``tracking``). ``cmd_vel`` may be geometry_msgs/Twist or
TwistStamped (a controller with ``cmd_vel_stamped``): the world subscribes to each
robot's with the type its publisher announces, once it shows in the graph.

The node holds the endpoints, the start-up handshake, the publishing and the end
of a run; a driver runs the frames: ``nodes/world_lockstep.py`` (default: frame k
is one iteration of the stepper, and it waits for every robot's answer) or
``nodes/world_realtime.py`` (frames on the wall clock, commands applied as they
arrive, nothing waits).

At the end (goal reached and settled, the duration, or SIGINT/SIGTERM) it
publishes the run's summary on ``/sim/summary``, its counters and raw latencies on
``/sim/world_stats`` and its log on ``/sim/trajectory`` (transient local), waits
until its readers have them, and exits: the launcher writes the files.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from swarm_formation.core.errors import ScenarioError
from swarm_formation.core.scenario import load_scenario, scenario_with_overrides
from swarm_formation.core.sim.metrics import goal_errors, worst_formation_error
from swarm_formation.core.sim.stepper import FrameStepper
from swarm_formation.core.sim.world import World
from swarm_formation.core.vocabulary import PanMode, SensingMode
from swarm_formation.nodes import contract
from swarm_formation.nodes.common import convert, message_class, pub_events, sub_events, to_qos
from swarm_formation.nodes.contract import BASE_FRAME, CAMERA_FRAME, EXIT_STALLED, ODOM_FRAME, WORLD, robot_frame
from swarm_formation.nodes.errors import ParameterError
from swarm_formation.nodes.executor import LeanExecutor
from swarm_formation.nodes.params import CAMERA_SYNC_MODES, declare
from swarm_formation.nodes.wire.cdr import joint_states_cdr_to_pan, twist_cdr_to_cmd, twist_stamped_cdr_to_cmd
from swarm_formation.nodes.wire.detections import detections_to_cdr
from swarm_formation.nodes.wire.image import image_to_cdr
from swarm_formation.nodes.wire.messages import camera_info_msg, trajectory_msg
from swarm_formation.nodes.wire.templates import CdrTemplate, OdomTemplate, PanTemplate, PoseArrayTemplate
from swarm_formation.nodes.world_lockstep import LockstepDriver
from swarm_formation.nodes.world_realtime import RealtimeDriver

WORLD_PARAMS = {
    "scenario": "",
    "lockstep": True,
    "realtime_factor": 1.0,  # real-time mode: sim seconds per wall second
    "duration_s": 0.0,  # > 0 overrides the scenario's
    "seed": -1,  # >= 0 overrides the scenario's
    "sensing": "",  # '' = the scenario's; 'camera' | 'ideal'
    "wait_for_robots": [0],  # lock-step waits for these robots' cmd_vel; [0] = all
    "stop_at_goal": True,
    "status_period_s": 0.2,  # wall seconds between /sim/status messages
    "startup_timeout_s": 0.0,  # > 0: give up waiting for the nodes after this long (exit 1)
    "camera_sync": CAMERA_SYNC_MODES[0],  # real time: staggered (robot n captures n/M of a period late) | synchronous
    "frame_timeout_s": 60.0,  # lock-step, > 0: give up when a frame is not answered after this long (exit 3)
    "wait_for_recorder": False,  # frame 0 waits for the recorder's /sim/recorder_matched message
    "command_timeout_s": 1.0,  # real time: no cmd_vel from a robot for this long (sim s) = its commands stopped
    "wait_for_launcher": False,  # frame 0 waits until the launcher's readers of the results have matched
    "record_images": False,  # a recorder takes the camera frames: lock-step keeps RECORDED_IMAGE_HISTORY of them
}
WAIT_LOG_PERIOD_S = 5.0
# cmd_vel types the world takes: type -> reader of (frame stamp in ns or None, command)
CMD_VEL_TYPES = {
    "geometry_msgs/msg/Twist": lambda data: (None, twist_cdr_to_cmd(data)),
    "geometry_msgs/msg/TwistStamped": twist_stamped_cdr_to_cmd,
}
# At the end: how long the results wait for their readers' acknowledgements. A datagram dropped
# under load is sent again only after the writer's next heartbeat (3 s apart): 5 s had lost a summary.
RESULT_ACK_TIMEOUT_S = 15.0
# ... and, at a normal end of a recorded run, every frame writer: a sample the recorder has not
# acknowledged (a datagram dropped under load is sent again only after the writer's next heartbeat,
# every few seconds) would go with this process.
FRAMES_ACK_TIMEOUT_S = 30.0


class Stopped(Exception):
    """The run was stopped from outside (SIGINT, SIGTERM, or the context shut down)."""


class WorldNode(Node):
    """Simulation: ground truth, cameras, odometry, clock; applies cmd_vel (its driver runs the frames)."""

    def __init__(self) -> None:
        super().__init__("world")
        self.t_created = time.monotonic()
        v = declare(self, WORLD_PARAMS)
        sc = self.sc = self._scenario(v)
        self.lockstep = bool(v["lockstep"])
        self.status_period_s = float(v["status_period_s"])
        self.startup_timeout_s = float(v["startup_timeout_s"])
        self.world = World(sc, sensing=v["sensing"] or None)
        self.stepper = FrameStepper(sc, self.world, stop_at_goal=bool(v["stop_at_goal"]))
        self.sensing, self.pan = self.world.sensing, sc.camera.pan
        self.tracking = self.pan == PanMode.TRACKING
        ids = sc.robot_ids
        wait = [int(i) for i in v["wait_for_robots"] if int(i) != 0] or list(ids)
        unknown = sorted(set(wait) - set(ids))
        if unknown:
            raise ParameterError(f"parameter 'wait_for_robots': unknown robot ids {unknown} (robots: {list(ids)})")
        self.wait_ids = tuple(i for i in ids if i in wait)
        command_timeout_s = float(v["command_timeout_s"])
        if not command_timeout_s > 0:
            raise ParameterError(f"parameter 'command_timeout_s' must be > 0, got {command_timeout_s}")
        self.driver = LockstepDriver(self, float(v["frame_timeout_s"])) if self.lockstep else RealtimeDriver(
            self, float(v["realtime_factor"]), v["camera_sync"] == "staggered", command_timeout_s)
        self.stop_signal: int | None = None
        self.counts = {"frames_sent": 0, "cmds_received": 0, "frames_skipped": 0, "bad_cmds": 0, "answered": 0}

        self.pubs: dict[str | tuple[int, str], object] = {}  # (robot id, name) or global name -> publisher
        self.recording = bool(v["wait_for_recorder"])
        self.recorder_matched = not self.recording
        self.record_images = bool(v["record_images"])
        self.wait_for_launcher = bool(v["wait_for_launcher"])
        self.cmd_subs: dict[int, tuple[str, object]] = {}  # robot id -> (cmd_vel type, subscription)
        self._endpoints()
        self.executor_ = LeanExecutor(self)
        self.marker_heights = {r.id: r.marker_height_m for r in sc.robots}  # ideal detections' markers
        self.templates = {"clock": CdrTemplate(message_class("rosgraph_msgs/msg/Clock")()),
                          "truth": PoseArrayTemplate(len(ids))}
        for rid in ids:
            self.templates[rid, "odom"] = OdomTemplate(robot_frame(rid, ODOM_FRAME), robot_frame(rid, BASE_FRAME))
            self.templates[rid, "pan"] = PanTemplate()
            camera = robot_frame(rid, CAMERA_FRAME)
            self.templates[rid, "info"] = CdrTemplate(camera_info_msg(sc.camera, 0.0, camera))
        self.t_run0: float | None = None
        self.last_status = -math.inf
        self.startup_s: float | None = None
        mode = "lock-step" if self.lockstep else f"real time x{self.driver.rate:g}"
        self.get_logger().info(f"scenario {sc.name!r}: {len(ids)} robots, {self.sensing} sensing, {mode}, "
                               f"duration {sc.timing.duration_s:g} s, seed {sc.seed}")
        if self.stepper.camera:  # while the robots start: not on the first frame (the loops' first call)
            self.world.renderer.warm_up()

    @staticmethod
    def _scenario(v: dict):
        if not v["scenario"]:
            raise ParameterError("parameter 'scenario' (path of the scenario YAML) is required")
        if v["sensing"] not in ("", *SensingMode.values()):
            raise ParameterError(f"parameter 'sensing' must be camera or ideal, got {v['sensing']!r}")
        if not (v["realtime_factor"] > 0):
            raise ParameterError(f"parameter 'realtime_factor' must be > 0, got {v['realtime_factor']}")
        if v["camera_sync"] not in CAMERA_SYNC_MODES:
            raise ParameterError(f"parameter 'camera_sync' must be {' or '.join(CAMERA_SYNC_MODES)}, got "
                                 f"{v['camera_sync']!r}")
        try:
            return scenario_with_overrides(load_scenario(v["scenario"]),
                                           duration_s=v["duration_s"] if v["duration_s"] > 0 else None,
                                           seed=v["seed"] if v["seed"] >= 0 else None)
        except ScenarioError as exc:
            raise ParameterError(str(exc)) from None

    def _endpoints(self) -> None:
        """The world's publishers and subscriptions of the topic contract, for this run's conditions."""
        pe, se = pub_events(self.lockstep), sub_events(self.lockstep)
        handlers = {"camera/pan_command": self.on_pan}
        for t in contract.TOPICS:
            if not t.on_wire or not t.exists(self.sensing, self.pan):
                continue
            cls = message_class(t.msgtype)
            p = t.publisher(self.sensing, self.pan)
            if p.node == WORLD:
                qos = to_qos(p.qos(self.lockstep), self.stepper.n_frames)
                if t.recorded == "images" and self.lockstep and self.record_images:
                    qos.depth = max(qos.depth, contract.RECORDED_IMAGE_HISTORY)
                for rid in (self.sc.robot_ids if t.per_robot else (None,)):
                    self.pubs[(rid, t.name) if t.per_robot else t.name] = self.create_publisher(
                        cls, t.path(rid), qos, **pe)
            for s in t.readers(self.sensing, self.pan):
                if s.node != WORLD:
                    continue
                qos = to_qos(s.qos(self.lockstep))
                if t.name == contract.RECORDER_MATCHED:
                    if not self.recorder_matched:
                        self.create_subscription(cls, t.name, self.on_recorder_matched, qos, **se)
                    continue
                if t.name == "cmd_vel":  # its type comes from the robot's publisher (subscribe_commands)
                    self.cmd_qos = qos
                    continue
                for rid in self.sc.robot_ids:
                    # raw=True: read from the CDR bytes (wire/cdr.py).
                    self.create_subscription(cls, t.path(rid), lambda data, rid=rid, h=handlers[t.name]: h(rid, data),
                                             qos, raw=True, **se)
        self.subscribe_commands()
        if len(self.cmd_subs) < len(self.sc.robot_ids):  # robots not waited for may come later
            from rclpy.clock import Clock, ClockType

            self.cmd_timer = self.create_timer(0.5, self.subscribe_commands,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def subscribe_commands(self) -> None:
        """Subscribe to each robot's cmd_vel with the type its publisher announces (Twist or TwistStamped)."""
        for rid in self.sc.robot_ids:
            if rid in self.cmd_subs:
                continue
            path = f"/robot{rid}/cmd_vel"
            types = {i.topic_type for i in self.get_publishers_info_by_topic(path)}
            usable = sorted(types & set(CMD_VEL_TYPES))
            if not usable:
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{path}: publishers of {sorted(types)}; taking {usable[0]}")
            msgtype = usable[0]
            sub = self.create_subscription(message_class(msgtype), path,
                                           lambda data, rid=rid, m=msgtype: self.on_cmd(rid, data, m),
                                           self.cmd_qos, raw=True, **sub_events(self.lockstep))
            self.cmd_subs[rid] = (msgtype, sub)
            self.get_logger().info(f"{path}: {msgtype}")
        timer = getattr(self, "cmd_timer", None)
        if timer is not None and len(self.cmd_subs) == len(self.sc.robot_ids):
            self.destroy_timer(timer)
            self.cmd_timer = None

    # ------------------------------------------------------------------ callbacks

    def on_pan(self, rid: int, data: bytes) -> None:
        got = convert(self, f"/robot{rid}/camera/pan_command", joint_states_cdr_to_pan, data)
        if got is not None:
            self.driver.on_pan(rid, got[1], got[0] / 1e9)  # (set-point, frame stamp s)
        else:
            self.driver.on_pan(rid, None, None)

    def on_recorder_matched(self, msg: String) -> None:
        if not self.recorder_matched:
            self.get_logger().info(f"recorder matched: {msg.data}")
        self.recorder_matched = True

    def on_cmd(self, rid: int, data: bytes, msgtype: str = "geometry_msgs/msg/Twist") -> None:
        got = convert(self, f"/robot{rid}/cmd_vel", CMD_VEL_TYPES[msgtype], data)
        cmd = None if got is None else got[1]
        self.counts["bad_cmds"] += cmd is None
        self.counts["cmds_received"] += 1
        self.driver.on_cmd(rid, None if got is None else got[0], cmd)

    # ------------------------------------------------------------------ helpers

    def spin_for(self, timeout_s: float) -> int:
        """Serve callbacks for up to ``timeout_s`` (how many ran); :class:`Stopped` once the run is stopped from
        outside."""
        if self.stop_signal is not None or not rclpy.ok(context=self.context):
            raise Stopped()
        return self.executor_.spin_once(max(timeout_s, 0.0))

    def missing_endpoints(self) -> list[str]:
        """What the run still waits for before frame 0 (the contract's endpoints not yet matched).

        A writer is ready when each of the robot's own subscriptions of its topic exists and the
        writer has matched every reader the graph shows: counting matched readers alone let the
        recorder's subscription stand in for a controller that had not matched yet. The world's
        global writers (/clock is volatile; the world is gone when the run ends) must have matched
        every reader before frame 0 too.
        """
        out = []
        for t in contract.TOPICS:
            if not t.exists(self.sensing, self.pan):
                continue
            p = t.publisher(self.sensing, self.pan)
            if not t.per_robot:
                # The launcher's readers count even before the graph shows them: a world that ended
                # before discovering the launcher took its results with it.
                launcher = int(self.wait_for_launcher and any(s.node == contract.LAUNCHER for s in t.subscribers))
                if p.node == WORLD and not self._writer_ready(self.pubs[t.name], t.name, "", 0, launcher):
                    out.append(f"{t.name} (a reader not matched yet)")
                continue
            own = [s.node for s in t.readers(self.sensing, self.pan) if s.node != WORLD]
            for rid in self.wait_ids:
                path, ns = t.path(rid), f"/robot{rid}"
                if p.node == WORLD:
                    if not self._writer_ready(self.pubs[rid, t.name], path, ns, len(own)):
                        out.append(f"robot{rid}/{'+'.join(own)} ({t.name})" if own
                                   else f"{path} (a reader not matched yet)")
                elif self.count_publishers(path) < 1 or (t.name == "cmd_vel" and rid not in self.cmd_subs):
                    out.append(f"robot{rid}/{p.node} ({t.name})")
        if not self.recorder_matched:
            out.append(f"recorder ({contract.RECORDER_MATCHED})")
        return out

    def _writer_ready(self, pub, topic: str, ns: str, own_readers: int, at_least: int = 0) -> bool:
        """The robot's ``own_readers`` subscriptions exist and ``pub`` has matched every reader of ``topic``
        (and ``at_least`` readers)."""
        infos = self.get_subscriptions_info_by_topic(topic)
        own = sum(1 for i in infos if i.node_namespace == ns)
        return own >= own_readers and pub.get_subscription_count() >= max(len(infos), own_readers, at_least)

    def wait_for_nodes(self) -> bool:
        last_log = time.monotonic()
        while True:
            self.subscribe_commands()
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

    def publish_status(self, *, force: bool = False, done: bool = False, waiting: list[str] | None = None) -> None:
        now = time.monotonic()
        if not force and not done and now - self.last_status < self.status_period_s:
            return
        self.last_status = now
        t = self.stepper.t_s
        wall = now - self.t_run0 if self.t_run0 is not None else 0.0
        row = self.world.ground_truth()
        status = {
            "t": t, "wall": wall, "rtf": t / wall if wall > 0 else 0.0,
            "duration": self.sc.timing.duration_s,
            "matched": waiting is None, "waiting": waiting or [],
            "reached": self.stepper.reached, "collisions": len(self.world.collisions),
            "formation_error_m": worst_formation_error(self.sc, row),
            "goal_distance_m": goal_errors(self.sc, row)["max"],
            "done": done,
        }
        self.pubs[contract.STATUS].publish(String(data=json.dumps(status)))

    def publish_clock_truth(self, t_k: float) -> None:
        # Per-frame messages go out as bytes refilled in serialized templates (wire/templates.py).
        self.pubs[contract.CLOCK].publish(self.templates["clock"].fill(t_k))
        self.pubs[contract.GROUND_TRUTH].publish(self.templates["truth"].poses(self.world.ground_truth(), t_k))

    def publish_sensors(self, n: int, t_s: float, k: int) -> None:
        """Robot n's odometry, pan angle and frame k's camera frame (or ideal detections), captured now, stamped
        t_s; a dropped frame (``timing.frame_drop_prob``) only its odometry and pan angle."""
        tpl, w = self.templates, self.world
        rid = self.sc.robot_ids[n]
        wall = time.monotonic()  # capture time of this robot's frame
        self.pubs[rid, "odom"].publish(tpl[rid, "odom"].odom(w.odom(rid), w.applied[n], t_s))
        if self.pan != PanMode.FIXED:
            self.pubs[rid, "joint_states"].publish(tpl[rid, "pan"].pan(w.camera_yaw_body(rid), t_s))
        if self.stepper.dropped(rid, k):  # lost before the estimator: not sensed, not answered
            return
        sensed = self.stepper.sensing(rid, t_s)
        if self.stepper.camera:
            self.pubs[rid, "camera/camera_info"].publish(tpl[rid, "info"].fill(t_s))
            # CDR bytes built directly: rclpy's serializer costs 0.6 ms per 755 KB frame.
            self.pubs[rid, "camera/image_raw"].publish(image_to_cdr(sensed, t_s, robot_frame(rid, CAMERA_FRAME)))
        else:
            self.pubs[rid, "detections"].publish(detections_to_cdr(sensed, t_s, robot_frame(rid, BASE_FRAME),
                                                                   self.marker_heights, self.sc.obstacle_height_m))
        self.driver.sent(rid, t_s, wall)

    # ------------------------------------------------------------------ the loops

    def run(self) -> None:
        """Wait for the nodes, run to the end, publish the results."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)
        interrupted = False
        ok = False
        try:
            ok = self.wait_for_nodes()
            if ok:
                self.t_run0 = time.monotonic()
                self.driver.run()
        except Stopped:
            interrupted = True
        self.driver.finish()
        if self.t_run0 is not None and rclpy.ok(context=self.context):
            self.publish_results(interrupted)
        if rclpy.ok(context=self.context):
            self.publish_status(done=True)
            self.executor_.spin_once(0.1)
        if self.driver.stalled and not interrupted:
            raise SystemExit(EXIT_STALLED)
        if not ok and not interrupted:
            raise SystemExit(1)

    def _on_signal(self, signum, _frame) -> None:
        if self.stop_signal is not None:  # a second signal: stop at once
            raise KeyboardInterrupt
        self.stop_signal = signum

    # ------------------------------------------------------------------ the end

    def publish_results(self, interrupted: bool) -> None:
        """The summary, the raw statistics and the log, to the launcher (and the recorder): transient local."""
        summary = self.stepper.summary(time.monotonic() - self.t_run0)
        summary.update(self.driver.summary_extra())
        stats = {
            "mode": self.driver.mode,
            "interrupted": interrupted,
            "startup_s": self.startup_s,
            "frames": len(self.stepper.log.times),
            **self.counts,
            "robots_waited_for": len(self.wait_ids),
            **self.driver.stats_extra(),
        }
        self.get_logger().info(f"done at t = {summary['sim_time_s']:.2f} s ({summary['real_time_factor']:.1f} x "
                               f"real time): reached_goal {summary['reached_goal']}, "
                               f"collisions {summary['collisions']}")
        pubs = [self.pubs[contract.SUMMARY], self.pubs[contract.WORLD_STATS], self.pubs[contract.TRAJECTORY]]
        pubs[0].publish(String(data=json.dumps(summary)))
        pubs[1].publish(String(data=json.dumps(stats)))
        pubs[2].publish(trajectory_msg(self.stepper.log))
        deadline = time.monotonic() + RESULT_ACK_TIMEOUT_S
        for p in pubs:
            p.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
        if self.recording and not interrupted:
            deadline = time.monotonic() + FRAMES_ACK_TIMEOUT_S
            for p in self.pubs.values():
                if not p.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0))):
                    self.get_logger().warning(f"{p.topic_name}: not every frame acknowledged by its readers after "
                                              f"{FRAMES_ACK_TIMEOUT_S:.0f} s; the recording may lack some")
                    break


def main() -> None:
    """Console script ``world``."""
    from swarm_formation.nodes.common import run_node

    sys.exit(run_node(WorldNode, spin=lambda node: node.run(), handle_signals=False))


if __name__ == "__main__":
    main()
