"""Depth-estimator node of one robot: ``camera/image_raw`` -> ``detections``.

Run it in the robot's namespace::

    python -m swarm_formation.nodes.depth_estimator --ros-args -r __ns:=/robot3 --params-file robot3.yaml

What it knows a priori (every robot's marker colour, height and radius; the
obstacles' height and colour; its camera) comes from its parameters. With
``use_camera_info`` the intrinsics come from ``camera/camera_info`` instead, with
``camera_info_file`` from a camera calibrator's YAML (``core/perception/calibration.py``; its size
must be ``width_px`` x ``height_px``, else the node exits 2); the log says which. A
frame of another size than the intrinsics' is answered with no detections and a
warning naming the topic. With
``camera_pan`` other than ``fixed`` the pan angle of each frame is read from
``joint_states`` (joint ``camera_pan``, same stamp as the image). Detections are
stamped with the image stamp; every image is answered with one message, empty
or not.

Images: ``sensor_msgs/Image`` on ``camera/image_raw`` in any colour encoding a
camera driver publishes (``bgr8``, ``rgb8``, ``bgra8``, ``rgba8``, ``yuyv`` /
``yuv422_yuy2``, ``uyvy``; any ``step``), or with ``image_transport:
compressed`` ``sensor_msgs/CompressedImage`` (JPEG, PNG) on
``camera/image_raw/compressed`` (``wire/image.py``). An image without colour
(mono, Bayer) is skipped with one warning that says what to set on the driver.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from visualization_msgs.msg import MarkerArray

from swarm_formation.core.errors import CameraError
from swarm_formation.core.vocabulary import PanMode
from swarm_formation.nodes.common import (
    StampMatcher,
    convert,
    endpoint_qos,
    pub_events,
    run_node,
    sub_events,
    warn_when_held,
)
from swarm_formation.nodes.contract import BASE_FRAME, ESTIMATOR
from swarm_formation.nodes.errors import CodecError
from swarm_formation.nodes.params import ESTIMATOR_PARAMS, EstimatorConfig, declare, estimator_config
from swarm_formation.nodes.wire.cdr import joint_states_cdr_to_pan
from swarm_formation.nodes.wire.detections import detections_to_cdr
from swarm_formation.nodes.wire.image import ColourlessImage, cdr_to_image, compressed_to_image
from swarm_formation.nodes.wire.messages import camera_info_to_intrinsics


def make_estimator(cfg: EstimatorConfig, camera=None):
    """The core DepthEstimator of this robot's a priori knowledge (``camera``: a PinholeCamera override)."""
    from swarm_formation.core.perception.camera import PinholeCamera
    from swarm_formation.core.perception.estimator import DepthEstimator, MarkerModel

    cam = camera or PinholeCamera.from_spec(cfg.camera)
    markers = [MarkerModel(r.id, r.color_bgr, r.marker_height_m, r.radius_m) for r in cfg.robots]
    est = DepthEstimator(cam, cfg.camera.mount_height_m, markers, cfg.obstacle_color_bgr, cfg.obstacle_height_m)
    est.warm_up()  # before the world's first frame, not during it (real time)
    return est


def _intrinsics_text(cam) -> str:
    return (f"{cam.width}x{cam.height}, fx {cam.fx:.1f}, fy {cam.fy:.1f}, cx {cam.cx:.1f}, cy {cam.cy:.1f}, "
            f"plumb_bob D {[round(float(x), 6) for x in cam.D]}")


class DepthEstimatorNode(Node):
    """Adapter around the core DepthEstimator."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("depth_estimator", **node_kwargs)
        self.cfg = cfg = estimator_config(declare(self, ESTIMATOR_PARAMS))
        self.estimator = None if cfg.use_camera_info else make_estimator(cfg)
        self.heights = {r.id: r.marker_height_m for r in cfg.robots}
        # Frames the estimator raised on, by exception type (the launcher reads them from this node's
        # log lines into the run's summary and verdict: launcher/results.py).
        self.failures: dict[str, int] = {}
        ns = self.get_namespace().strip("/")
        self.frame_id = f"{ns}/{BASE_FRAME}" if ns else BASE_FRAME
        self.pan_from_joint = cfg.camera.pan != PanMode.FIXED
        self.matcher = StampMatcher(("pan",), timeout_s=0.0 if cfg.lockstep else 0.2)
        lockstep = cfg.lockstep

        def sub_qos(name: str):
            return endpoint_qos(name, ESTIMATOR, lockstep, publisher=False)

        self.pub = self.create_publisher(MarkerArray, "detections",
                                         endpoint_qos("detections", ESTIMATOR, lockstep, publisher=True),
                                         **pub_events(lockstep))
        self.colourless_warned: set[str] = set()
        if cfg.image_transport == "compressed":
            self.image_topic = "camera/image_raw/compressed"
            image = self.create_subscription(CompressedImage, self.image_topic, self.on_compressed,
                                             sub_qos(self.image_topic), **sub_events(lockstep))
        else:
            # raw=True: the frame's CDR bytes, read as a zero-copy numpy view (the image codec) instead of
            # rclpy's 0.3 ms copy into a message object.
            self.image_topic = "camera/image_raw"
            image = self.create_subscription(Image, self.image_topic, self.on_image, sub_qos(self.image_topic),
                                             raw=True, **sub_events(lockstep))
        if cfg.use_camera_info:
            self.create_subscription(CameraInfo, "camera/camera_info", self.on_camera_info,
                                     sub_qos("camera/camera_info"), **sub_events(lockstep))
        if self.pan_from_joint:
            self.create_subscription(JointState, "joint_states", self.on_joint_states, sub_qos("joint_states"),
                                     raw=True, **sub_events(lockstep))
            if not cfg.lockstep:
                self.create_timer(0.1, lambda: self._answer(self.matcher.expire()))
            else:
                warn_when_held(self, self.matcher, self.image_topic, image)
        self.image_topic_name = self.resolve_topic_name(self.image_topic)  # once: messages name it (1.8 % of a frame)
        self.get_logger().info(f"robot {cfg.robot_id}: camera {cfg.camera.width_px}x{cfg.camera.height_px}, "
                               f"pan {cfg.camera.pan}, {len(cfg.robots)} known markers, images on "
                               f"{self.image_topic_name}")
        self.camera_source = cfg.camera_source
        if self.estimator is not None:
            self.get_logger().info(f"intrinsics from {self.camera_source}: {_intrinsics_text(self.estimator.camera)}")
        else:
            self.get_logger().info("intrinsics from camera/camera_info: waiting for the first message")

    def on_camera_info(self, msg: CameraInfo) -> None:
        if self.estimator is not None:
            return
        try:
            from swarm_formation.core.perception.camera import PinholeCamera

            w, h, K, D = camera_info_to_intrinsics(msg)
            self.estimator = make_estimator(self.cfg, PinholeCamera(w, h, K, D))
        except (ValueError, CameraError) as exc:
            self.get_logger().warning(f"camera/camera_info: {exc}; skipped")
            return
        self.get_logger().info(f"intrinsics from camera/camera_info: {_intrinsics_text(self.estimator.camera)}")

    def on_joint_states(self, data: bytes) -> None:
        got = convert(self, "joint_states", joint_states_cdr_to_pan, data)
        if got is not None:
            self._answer(self.matcher.add_side("pan", *got))

    def on_image(self, data: bytes) -> None:
        self._take(cdr_to_image, data)

    def on_compressed(self, msg: CompressedImage) -> None:
        self._take(compressed_to_image, msg)

    def _take(self, read, data) -> None:
        topic = self.image_topic_name
        try:
            msg = read(data)
        except ColourlessImage as exc:
            if topic not in self.colourless_warned:  # once: it will not change until the driver is set up again
                self.colourless_warned.add(topic)
                self.get_logger().warning(f"{topic}: {exc}; every such image is skipped")
            return
        except (CodecError, ValueError) as exc:
            self.get_logger().warning(f"{topic}: {exc}; skipped", throttle_duration_sec=1.0)
            return
        if self.pan_from_joint:
            self._answer(self.matcher.add_primary(msg.stamp_ns, msg))
        else:
            self._answer([(msg, {"pan": self.cfg.camera_yaw_rad})])

    def _answer(self, pairs) -> None:
        for msg, side in pairs:
            yaw = side["pan"]
            stamp_s = msg.stamp_s
            dets = []
            if self.estimator is None:
                self.get_logger().warning("camera/image_raw: no camera_info yet; answered with no detections",
                                          throttle_duration_sec=2.0)
            elif yaw is None:
                self.get_logger().warning("camera/image_raw: no pan angle yet; answered with no detections",
                                          throttle_duration_sec=2.0)
            elif (wrong := self._wrong_size(msg.image)) is not None:
                # A driver set to another resolution than the calibration's: every frame is refused, loudly.
                self.get_logger().warning(f"{self.image_topic_name}: {wrong}; answered with "
                                          "no detections", throttle_duration_sec=2.0)
            else:
                try:
                    dets = self.estimator.estimate(msg.image, float(yaw), stamp_s=stamp_s)
                except Exception as exc:  # every type counts (a numpy shape bug is a ValueError too)
                    # Still answer: the controller (and the lock-step world) expects one message per frame.
                    kind = type(exc).__name__
                    self.failures[kind] = self.failures.get(kind, 0) + 1
                    self.get_logger().error(f"camera/image_raw: estimator failed ({kind}: {exc}); "
                                            f"answered with no detections ({failure_counts(self.failures)} so far)",
                                            throttle_duration_sec=2.0)
            # CDR bytes built directly: rclpy's MarkerArray conversion was a third of this node's CPU.
            self.pub.publish(detections_to_cdr(dets, stamp_s, self.frame_id, self.heights,
                                               self.cfg.obstacle_height_m))

    def _wrong_size(self, image) -> str | None:
        """Why a frame does not fit the camera the intrinsics describe (None: it fits)."""
        cam = self.estimator.camera
        h, w = image.shape[:2]
        if (w, h) == (cam.width, cam.height):
            return None
        return (f"a {w}x{h} px frame, but the intrinsics ({self.camera_source}) are of a "
                f"{cam.width}x{cam.height} px image")

    def destroy_node(self) -> None:
        if self.failures:
            self.get_logger().error(f"estimator failed on {sum(self.failures.values())} frames in this run "
                                    f"({failure_counts(self.failures)})")
        super().destroy_node()


def failure_counts(by_type: dict[str, int]) -> str:
    """``"IndexError 3, ValueError 1"``: the counts as the node logs them (read by ``launcher/results.py``)."""
    return ", ".join(f"{kind} {n}" for kind, n in sorted(by_type.items()))


def main() -> None:
    """Console script ``depth_estimator``."""
    sys.exit(run_node(DepthEstimatorNode))


if __name__ == "__main__":
    main()
