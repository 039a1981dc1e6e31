"""sensor_msgs/Image straight to and from its CDR bytes, without rclpy's message objects.

A 512x492 bgr8 frame is 755 KB. rclpy's serializer takes 0.6 ms to publish one and
0.3 ms to take one (it copies the pixels into and out of an ``array.array``); this
codec builds the CDR bytes with one join and reads the pixels as a zero-copy
numpy view, and the nodes pass the bytes to ``publish`` / take them with
``raw=True`` subscriptions. The layout is XCDR1 little-endian, as Fast DDS and
rosbag2 write it (checked against ``rclpy.serialization`` in the tests).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from swarm_formation.nodes.conversions import ENCAPSULATION_LE, NS_PER_S, stamp_parts


@dataclass(frozen=True)
class RawImage:
    """What the estimator needs of an Image: stamp, frame, encoding and the pixels."""

    stamp_ns: int
    frame_id: str
    encoding: str
    image: np.ndarray  # HxWx3 uint8 view into the message bytes

    @property
    def stamp_s(self) -> float:
        """Capture stamp (s)."""
        return self.stamp_ns / 1e9


def _string(s: str, offset: int) -> tuple[bytes, int]:
    """A CDR string (uint32 length with the NUL, bytes, NUL) starting 4-aligned at ``offset``."""
    data = s.encode("utf-8") + b"\x00"
    return struct.pack("<I", len(data)) + data, offset + 4 + len(data)


def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * ((-offset) % align)


def image_to_cdr(img: np.ndarray, stamp_s: float, frame_id: str, encoding: str = "bgr8") -> bytes:
    """The serialized sensor_msgs/Image of an HxWx3 uint8 array."""
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be an HxWx3 uint8 array, got {getattr(img, 'dtype', type(img))} "
                         f"{getattr(img, 'shape', '')}")
    sec, nsec = stamp_parts(stamp_s)
    h, w = int(img.shape[0]), int(img.shape[1])
    parts = [struct.pack("<iI", sec, nsec)]
    off = 8
    s, off = _string(frame_id, off)
    parts += [s, _pad(off, 4)]
    off += (-off) % 4
    parts.append(struct.pack("<II", h, w))
    off += 8
    s, off = _string(encoding, off)
    parts += [s, b"\x00"]  # is_bigendian
    off += 1
    parts.append(_pad(off, 4))
    off += (-off) % 4
    parts.append(struct.pack("<II", 3 * w, h * w * 3))  # step, data length
    # One copy of the pixels: join reads the array's buffer directly.
    return b"".join([ENCAPSULATION_LE, *parts, np.ascontiguousarray(img).data])


def cdr_to_image(data: bytes | memoryview) -> RawImage:
    """Parse serialized sensor_msgs/Image bytes (bgr8 or rgb8) into a :class:`RawImage`.

    Raises ValueError with the reason when the bytes are not such an image.
    """
    buf = memoryview(data)
    n = len(buf)
    try:
        if bytes(buf[:2]) != b"\x00\x01":
            raise ValueError("not little-endian CDR (unsupported encapsulation)")
        body = buf[4:]
        sec, nsec = struct.unpack_from("<iI", body, 0)
        off = 8
        frame_id, off = _read_string(body, off)
        off += (-off) % 4
        height, width = struct.unpack_from("<II", body, off)
        off += 8
        encoding, off = _read_string(body, off)
        off += 1  # is_bigendian
        off += (-off) % 4
        step, length = struct.unpack_from("<II", body, off)
        off += 8
    except struct.error:
        raise ValueError(f"truncated Image message ({n} bytes)") from None
    if encoding not in ("bgr8", "rgb8"):
        raise ValueError(f"unsupported encoding {encoding!r} (expected bgr8 or rgb8)")
    if height < 1 or width < 1 or step < 3 * width:
        raise ValueError(f"bad image geometry {width}x{height}, step {step}")
    if length != height * step or off + length > len(body):
        raise ValueError(f"image data has {min(length, len(body) - off)} bytes, expected height * step = "
                         f"{height * step}")
    pixels = np.frombuffer(body, dtype=np.uint8, count=length, offset=off)
    img = pixels.reshape(height, step)[:, : 3 * width].reshape(height, width, 3)
    if encoding == "rgb8":
        img = img[:, :, ::-1]
    return RawImage(stamp_ns=sec * NS_PER_S + nsec, frame_id=frame_id, encoding=encoding, image=img)


def _read_string(body: memoryview, off: int) -> tuple[str, int]:
    off += (-off) % 4
    (length,) = struct.unpack_from("<I", body, off)
    off += 4
    if length < 1 or off + length > len(body):
        raise ValueError("bad string length in Image message")
    text = bytes(body[off:off + length - 1]).decode("utf-8", errors="replace")
    return text, off + length
