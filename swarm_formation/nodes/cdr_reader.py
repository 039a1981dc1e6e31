"""CDR read and written directly: the primitives (:class:`CdrReader`, :class:`CdrWriter`), and
readers of the sensor messages a robot's nodes take every frame.

rclpy turns every received message into Python objects field by field; for the
messages a controller and an estimator take every frame (odometry, joint states,
detections) that conversion cost more than the work done with them. These
readers take the CDR bytes of a ``raw=True`` subscription (any publisher's: a
real robot's drivers included; every field is walked, only what is needed is
kept) and raise ValueError with the reason when the bytes are not such a
message. The tests check them against ``rclpy.serialization``.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from swarm_formation.nodes.conversions import CAMERA_PAN_JOINT, ENCAPSULATION_LE, NS_PER_S, quaternion_to_yaw


class CdrReader:
    """Reads XCDR1 little-endian primitives in order, aligned from the end of the encapsulation header."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.buf = memoryview(data)
        if len(self.buf) < 4 or bytes(self.buf[:2]) != b"\x00\x01":
            raise ValueError("not little-endian CDR (bad encapsulation header)")
        self.off = 4

    def take(self, fmt: str, align: int) -> tuple:
        self.off += (-(self.off - 4)) % align
        values = struct.unpack_from("<" + fmt, self.buf, self.off)
        self.off += struct.calcsize("<" + fmt)
        return values

    def string(self, errors: str = "strict") -> str:
        (n,) = self.take("I", 4)
        if n == 0 or self.off + n > len(self.buf):
            raise ValueError(f"string of length {n} runs past the message")
        s = bytes(self.buf[self.off:self.off + n - 1]).decode("utf-8", errors=errors)
        self.off += n
        return s

    def skip_sequence(self, fmt: str, align: int) -> None:
        (n,) = self.take("I", 4)
        if n:
            self.off += (-(self.off - 4)) % align
            self.off += n * struct.calcsize("<" + fmt)
            if self.off > len(self.buf):
                raise ValueError("sequence runs past the message")

    def stamp_ns(self) -> int:
        """A header's stamp (and its frame_id, skipped)."""
        sec, nsec = self.take("iI", 4)
        self.string()
        return sec * NS_PER_S + nsec


class CdrWriter:
    """Appends XCDR1 little-endian primitives, aligned from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.parts: list = [ENCAPSULATION_LE]
        self.off = 0

    def align(self, n: int) -> None:
        pad = (-self.off) % n
        if pad:
            self.parts.append(b"\x00" * pad)
            self.off += pad

    def pack(self, fmt: str, align: int, *values) -> None:
        self.align(align)
        data = struct.pack("<" + fmt, *values)
        self.parts.append(data)
        self.off += len(data)

    def string(self, s: str) -> None:
        data = s.encode("utf-8") + b"\x00"
        self.pack("I", 4, len(data))
        self.parts.append(data)
        self.off += len(data)

    def raw(self, data) -> None:
        """Any buffer (a numpy array's ``.data``: its bytes are copied once, by :meth:`bytes`)."""
        self.parts.append(data)
        self.off += memoryview(data).nbytes

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def odom_cdr_to_pose(data: bytes | memoryview) -> tuple[int, np.ndarray]:
    """(stamp in ns, planar pose (3,) [x, y, theta]) of serialized nav_msgs/Odometry."""
    r = CdrReader(data)
    try:
        stamp = r.stamp_ns()
        r.string()  # child_frame_id
        x, y, _z, qx, qy, qz, qw = r.take("7d", 8)
    except struct.error as exc:
        raise ValueError(f"truncated Odometry ({exc})") from None
    pose = np.array([x, y, quaternion_to_yaw(qx, qy, qz, qw)])
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"odometry pose must be finite, got {pose}")
    return stamp, pose


def twist_cdr_to_cmd(data: bytes | memoryview) -> np.ndarray:
    """The body-frame command (3,) [vx, vy, wz] of serialized geometry_msgs/Twist."""
    r = CdrReader(data)
    try:
        vx, vy, _vz, _wx, _wy, wz = r.take("6d", 8)
    except struct.error as exc:
        raise ValueError(f"truncated Twist ({exc})") from None
    cmd = np.array([vx, vy, wz])
    if not np.all(np.isfinite(cmd)):
        raise ValueError(f"cmd_vel must be finite, got {cmd}")
    return cmd


def joint_states_cdr_to_pan(data: bytes | memoryview) -> tuple[int, float]:
    """(stamp in ns, ``camera_pan`` position in rad) of serialized sensor_msgs/JointState."""
    r = CdrReader(data)
    try:
        stamp = r.stamp_ns()
        (n_names,) = r.take("I", 4)
        if n_names > len(r.buf):
            raise ValueError(f"{n_names} joint names cannot fit in {len(r.buf)} bytes")
        names = [r.string() for _ in range(n_names)]
        (n_pos,) = r.take("I", 4)
        positions = r.take(f"{n_pos}d", 8) if n_pos <= len(r.buf) else ()
    except struct.error as exc:
        raise ValueError(f"truncated JointState ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"JointState name is not UTF-8 ({exc})") from None
    try:
        yaw = float(positions[names.index(CAMERA_PAN_JOINT)])
    except (ValueError, IndexError):
        raise ValueError(f"joint_states has no {CAMERA_PAN_JOINT!r} position") from None
    if not math.isfinite(yaw):
        raise ValueError(f"{CAMERA_PAN_JOINT} position must be finite, got {yaw}")
    return stamp, yaw
