"""Controller node of one robot: ``detections`` + ``odom`` -> ``cmd_vel``.

Run it in the robot's namespace::

    python -m swarm_formation.nodes.controller --ros-args -r __ns:=/robot3 --params-file robot3.yaml

Every detections message is paired with the odometry of the same stamp (held
until that odometry arrives; on a real robot, after ``odom_timeout_s``, the
nearest one) and answered with exactly one ``cmd_vel``: the lock-step world
counts on it. With ``camera_pan: tracking`` it also reads the pan encoder
(``joint_states``, joint ``camera_pan``, same stamp) and, before each
``cmd_vel``, publishes the pan set-point on ``camera/pan_command``
(sensor_msgs/JointState, stamped with the frame).
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from swarm_formation.nodes.cdr_reader import joint_states_cdr_to_pan, odom_cdr_to_pose
from swarm_formation.nodes.cdr_template import PanTemplate, twist_to_cdr
from swarm_formation.nodes.detections_cdr import cdr_to_detections
from swarm_formation.nodes.common import (StampMatcher, convert, pub_events, publisher_qos, run_node, sub_events,
                                         subscription_qos, warn_when_held)
from swarm_formation.nodes.params import CONTROLLER_PARAMS, controller_config, declare


class ControllerNode(Node):
    """Adapter around the core RobotController."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.cfg = cfg = controller_config(declare(self, CONTROLLER_PARAMS))
        from swarm_formation.core.control.controller import RobotController

        self.ctrl = RobotController(cfg.robot_id, cfg.role, list(cfg.neighbours), cfg.goal_odom, cfg.control,
                                    cfg.kinematics, cfg.radius_m)
        self.tracking = cfg.camera_pan == "tracking"
        streams = ("odom", "pan") if self.tracking else ("odom",)
        self.matcher = StampMatcher(streams, timeout_s=cfg.odom_timeout_s)
        self.status = None
        self.pan_template = PanTemplate()  # outgoing messages as bytes (cdr_template.py)
        if self.tracking:
            self.pan_pub = self.create_publisher(JointState, "camera/pan_command", publisher_qos(cfg.lockstep),
                                                  **pub_events(cfg.lockstep))
            self.create_subscription(JointState, "joint_states", self.on_joint_states,
                                     subscription_qos(cfg.lockstep, depth=50), raw=True, **sub_events(cfg.lockstep))
        self.pub = self.create_publisher(Twist, "cmd_vel", publisher_qos(cfg.lockstep), **pub_events(cfg.lockstep))
        # raw=True: the messages' CDR bytes, read by detections_cdr / cdr_reader (rclpy's conversions are slow).
        detections = self.create_subscription(MarkerArray, "detections", self.on_detections,
                                              subscription_qos(cfg.lockstep), raw=True, **sub_events(cfg.lockstep))
        self.create_subscription(Odometry, "odom", self.on_odom, subscription_qos(cfg.lockstep, depth=50),
                                 raw=True, **sub_events(cfg.lockstep))
        if cfg.odom_timeout_s > 0:
            self.create_timer(cfg.odom_timeout_s / 2.0, self.on_timer)
        if cfg.lockstep:
            warn_when_held(self, self.matcher, "detections", detections)
        self.get_logger().info(f"robot {cfg.robot_id} {cfg.role}, neighbours {list(cfg.neighbours)}, "
                               f"{cfg.kinematics}")

    def on_odom(self, data: bytes) -> None:
        got = convert(self, "odom", odom_cdr_to_pose, data)
        if got is not None:
            self._answer(self.matcher.add_side("odom", *got))

    def on_joint_states(self, data: bytes) -> None:
        got = convert(self, "joint_states", joint_states_cdr_to_pan, data)
        if got is not None:
            self._answer(self.matcher.add_side("pan", *got))

    def on_detections(self, data: bytes) -> None:
        got = convert(self, "detections", cdr_to_detections, data)
        if got is None:
            return
        stamp_ns, dets = got
        self._answer(self.matcher.add_primary(stamp_ns, (stamp_ns / 1e9, dets)))

    def on_timer(self) -> None:
        self._answer(self.matcher.expire())

    def _answer(self, pairs) -> None:
        from swarm_formation.core.control.pan import pan_for_controller

        for (t_s, dets), side in pairs:
            pose = side["odom"]
            if pose is None:  # no odometry at all yet: stand still, still answer the frame
                cmd = [0.0, 0.0, 0.0]
            else:
                cmd = self.ctrl.update(t_s, pose, dets)
            if self.tracking:
                yaw = side["pan"]
                if pose is not None and yaw is not None:  # else (real time, no encoder yet): keep the pan
                    yaw = pan_for_controller(self.ctrl, pose, yaw, self.cfg.camera_hfov_rad)
                    self.pan_pub.publish(self.pan_template.pan(yaw, t_s))
            self.pub.publish(twist_to_cdr(cmd))
            status = getattr(self.ctrl, "status", None)
            if status != self.status:
                self.get_logger().info(f"t = {t_s:.2f} s: {status}")
                self.status = status


def main() -> None:
    """Console script ``controller``."""
    sys.exit(run_node(ControllerNode))


if __name__ == "__main__":
    main()
