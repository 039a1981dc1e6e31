"""Every ROS message <-> numpy conversion of the nodes, in one place.

Conversions never log and never know the topic: a message that cannot be
converted raises :class:`ValueError` with the reason, and the node that received
it logs ``topic: reason`` and skips it.

Detections travel as a ``visualization_msgs/MarkerArray``: the first marker is a
``DELETEALL`` that carries the image stamp and the robot's ``base_link`` frame
(an image with nothing in it still yields one message, so the controller answers
every frame), then one ``CYLINDER`` per detection with ``ns`` = kind
(``robot`` | ``obstacle``), ``id`` = robot id (obstacles numbered from 0), pose
position = the centre in the body frame (z = half the known height), scale =
diameter, diameter, height.
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image, JointState
from visualization_msgs.msg import Marker, MarkerArray

from swarm_formation.core.detections import OBSTACLE, ROBOT, Detection
from swarm_formation.core.scenario import CameraSpec

NS_PER_S = 1_000_000_000
CAMERA_PAN_JOINT = "camera_pan"


# --------------------------------------------------------------------------- time


ENCAPSULATION_LE = b"\x00\x01\x00\x00"  # XCDR1 little-endian: the header of every serialized message here


def stamp_parts(t_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a ROS time from seconds (>= 0); ValueError otherwise."""
    if not math.isfinite(t_s) or t_s < 0:
        raise ValueError(f"stamp must be finite and >= 0 s, got {t_s}")
    total = round(t_s * NS_PER_S)
    return total // NS_PER_S, total % NS_PER_S


def to_stamp(t_s: float) -> Time:
    """A ROS time from seconds (>= 0)."""
    sec, nsec = stamp_parts(t_s)
    return Time(sec=sec, nanosec=nsec)


def from_stamp(stamp: Time) -> float:
    """Seconds of a ROS time; k/fps survives the round trip bit for bit for decimal frame times."""
    return (stamp.sec * NS_PER_S + stamp.nanosec) / 1e9


def stamp_key(stamp: Time) -> int:
    """An exact key (integer nanoseconds) to match messages by stamp."""
    return stamp.sec * NS_PER_S + stamp.nanosec


# --------------------------------------------------------------------------- image


def image_to_msg(img: np.ndarray, stamp_s: float, frame_id: str) -> Image:
    """An HxWx3 uint8 BGR array as a ``bgr8`` Image."""
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be HxWx3 uint8, got {img.dtype} {img.shape}")
    msg = Image()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = "bgr8"
    msg.is_bigendian = 0
    msg.step = msg.width * 3
    msg.data = np.ascontiguousarray(img).tobytes()  # tobytes: 0.1 ms; an ndarray here costs 40 ms
    return msg


def msg_to_image(msg: Image) -> np.ndarray:
    """A ``bgr8`` or ``rgb8`` Image as an HxWx3 uint8 BGR array (a view when possible)."""
    if msg.encoding not in ("bgr8", "rgb8"):
        raise ValueError(f"unsupported encoding {msg.encoding!r} (expected bgr8 or rgb8)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h < 1 or w < 1 or step < 3 * w:
        raise ValueError(f"bad image geometry {w}x{h}, step {step}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size != h * step:
        raise ValueError(f"image data has {buf.size} bytes, expected height * step = {h * step}")
    img = buf.reshape(h, step)[:, : 3 * w].reshape(h, w, 3)
    return img[:, :, ::-1] if msg.encoding == "rgb8" else img


def camera_info_msg(cam: CameraSpec, stamp_s: float, frame_id: str) -> CameraInfo:
    """The CameraInfo of a core camera spec: K, plumb_bob D, P = [K | 0], size."""
    msg = CameraInfo()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.width, msg.height = cam.width_px, cam.height_px
    msg.distortion_model = "plumb_bob"
    msg.d = [float(x) for x in cam.distortion]
    msg.k = [float(x) for x in cam.K.ravel()]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [cam.fx_px, 0.0, cam.cx_px, 0.0, 0.0, cam.fy_px, cam.cy_px, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def camera_info_to_intrinsics(msg: CameraInfo) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(width, height, K (3, 3), D (5,)) of a plumb_bob CameraInfo."""
    if msg.distortion_model not in ("plumb_bob", "") and len(msg.d):
        raise ValueError(f"unsupported distortion model {msg.distortion_model!r} (expected plumb_bob)")
    K = np.array(msg.k, dtype=float).reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or msg.width < 2 or msg.height < 2:
        raise ValueError("camera_info has no calibration (K or size is zero)")
    D = np.zeros(5)
    d = np.array(msg.d, dtype=float)
    if d.size not in (0, 4, 5):
        raise ValueError(f"plumb_bob needs 4 or 5 coefficients, got {d.size}")
    D[: d.size] = d
    return int(msg.width), int(msg.height), K, D


def pan_msg(yaw_body_rad: float, stamp_s: float) -> JointState:
    """The camera pan angle relative to the body as a JointState (joint ``camera_pan``)."""
    msg = JointState()
    msg.header.stamp = to_stamp(stamp_s)
    msg.name = [CAMERA_PAN_JOINT]
    msg.position = [float(yaw_body_rad)]
    return msg


def msg_to_pan(msg: JointState) -> float:
    """The ``camera_pan`` position (rad) of a JointState."""
    try:
        yaw = float(msg.position[list(msg.name).index(CAMERA_PAN_JOINT)])
    except (ValueError, IndexError):
        raise ValueError(f"joint_states has no {CAMERA_PAN_JOINT!r} position") from None
    if not math.isfinite(yaw):
        raise ValueError(f"{CAMERA_PAN_JOINT} position must be finite, got {yaw}")
    return yaw


# --------------------------------------------------------------------------- pose, odometry, twist


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad) of a quaternion (the rotation about z; roll and pitch are ignored)."""
    n = x * x + y * y + z * z + w * w
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("orientation quaternion is zero or not finite")
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)  # any scale of q


def _set_pose(pose: Pose, xyt: np.ndarray) -> None:
    pose.position.x, pose.position.y, pose.position.z = float(xyt[0]), float(xyt[1]), 0.0
    q = yaw_to_quaternion(float(xyt[2]))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q


def odom_msg(pose_odom: np.ndarray, twist_body: np.ndarray, stamp_s: float, odom_frame: str,
             base_frame: str) -> Odometry:
    """Odometry: pose (3,) [x, y, theta] in the odom frame, twist (3,) [vx, vy, wz] in the body frame."""
    msg = Odometry()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = odom_frame
    msg.child_frame_id = base_frame
    _set_pose(msg.pose.pose, pose_odom)
    msg.twist.twist = cmd_to_twist(twist_body)
    return msg


def odom_to_pose(msg: Odometry) -> np.ndarray:
    """The planar pose (3,) [x m, y m, theta rad] of an Odometry message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    pose = np.array([p.x, p.y, quaternion_to_yaw(q.x, q.y, q.z, q.w)])
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"odometry pose must be finite, got {pose}")
    return pose


def cmd_to_twist(cmd: np.ndarray) -> Twist:
    """A body-frame command (3,) [vx, vy, wz] as a Twist."""
    c = np.asarray(cmd, dtype=float).reshape(3)
    t = Twist()
    t.linear.x, t.linear.y, t.angular.z = float(c[0]), float(c[1]), float(c[2])
    return t


def twist_to_cmd(msg: Twist) -> np.ndarray:
    """The body-frame command (3,) [vx, vy, wz] of a Twist."""
    cmd = np.array([msg.linear.x, msg.linear.y, msg.angular.z])
    if not np.all(np.isfinite(cmd)):
        raise ValueError(f"cmd_vel must be finite, got {cmd}")
    return cmd


def poses_to_pose_array(poses: np.ndarray, stamp_s: float, frame_id: str = "world") -> PoseArray:
    """Ground truth (M, 3) world poses as a PoseArray (pose k = robot k+1 in scenario order)."""
    msg = PoseArray()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    for row in np.asarray(poses, dtype=float):
        p = Pose()
        _set_pose(p, row)
        msg.poses.append(p)
    return msg


def pose_array_to_poses(msg: PoseArray) -> np.ndarray:
    """(M, 3) [x, y, theta] of a PoseArray."""
    return np.array([[p.position.x, p.position.y,
                      quaternion_to_yaw(p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)]
                     for p in msg.poses]).reshape(-1, 3)


# --------------------------------------------------------------------------- detections


def detections_to_msg(dets: Iterable[Detection], stamp_s: float, frame_id: str,
                      robot_heights_m: dict[int, float], obstacle_height_m: float) -> MarkerArray:
    """Detections of one image as a MarkerArray (see the module docstring)."""
    stamp = to_stamp(stamp_s)
    head = Marker(action=Marker.DELETEALL)
    head.header.stamp, head.header.frame_id = stamp, frame_id
    out = MarkerArray(markers=[head])
    n_obst = 0
    for d in dets:
        m = Marker(type=Marker.CYLINDER, action=Marker.ADD, ns=d.kind)
        m.header.stamp, m.header.frame_id = stamp, frame_id
        if d.kind == ROBOT:
            m.id, height = int(d.robot_id), robot_heights_m.get(int(d.robot_id), obstacle_height_m)
            m.color.r, m.color.g, m.color.b = 0.2, 0.8, 0.2
        else:
            m.id, height = n_obst, obstacle_height_m
            n_obst += 1
            m.color.r = m.color.g = m.color.b = 0.3
        m.color.a = 0.8
        m.pose.position.x, m.pose.position.y = float(d.p_body[0]), float(d.p_body[1])
        m.pose.position.z = height / 2.0
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = 2.0 * float(d.radius_m)
        m.scale.z = float(height)
        out.markers.append(m)
    return out


class MarkerRow(NamedTuple):
    """What a detection needs of one marker: stamp (ns), ns, id, action, position x, y, scale x."""

    stamp_ns: int
    ns: str
    id: int
    action: int
    x: float
    y: float
    scale_x: float


def msg_to_detections(msg: MarkerArray) -> tuple[int, list[Detection]]:
    """(image stamp in ns, detections) of a MarkerArray written by :func:`detections_to_msg`."""
    return markers_to_detections([
        MarkerRow(stamp_key(m.header.stamp), m.ns, m.id, m.action, m.pose.position.x, m.pose.position.y, m.scale.x)
        for m in msg.markers])


def markers_to_detections(rows: Sequence[MarkerRow]) -> tuple[int, list[Detection]]:
    """(image stamp in ns, detections) of the markers of one detections message (message or CDR bytes)."""
    if not rows:
        raise ValueError("empty MarkerArray: no stamp of the image it came from")
    stamp_ns = rows[0].stamp_ns
    t_s = stamp_ns / 1e9  # as from_stamp
    dets = []
    for m in rows:
        if m.action == Marker.DELETEALL:
            continue
        if m.action != Marker.ADD:
            raise ValueError(f"marker action {m.action} is not ADD or DELETEALL")
        if m.ns not in (ROBOT, OBSTACLE):
            raise ValueError(f"marker ns {m.ns!r} is not {ROBOT!r} or {OBSTACLE!r}")
        if m.stamp_ns != stamp_ns:
            raise ValueError("markers of one MarkerArray carry different stamps")
        p = np.array([m.x, m.y])
        r = m.scale_x / 2.0
        if not (np.all(np.isfinite(p)) and math.isfinite(r) and r >= 0):
            raise ValueError(f"marker {m.ns}/{m.id} has a non-finite position or size")
        dets.append(Detection(kind=m.ns, robot_id=int(m.id) if m.ns == ROBOT else 0, p_body=p,
                              radius_m=float(r), stamp_s=t_s))
    return stamp_ns, dets


def float_list(values: Sequence[float]) -> list[float]:
    """Plain floats (ROS double arrays reject numpy scalars)."""
    return [float(v) for v in values]
