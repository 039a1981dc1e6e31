"""What the nodes share: QoS profiles, matching messages by stamp, and the node main()."""

from __future__ import annotations

import sys
import time
from collections import OrderedDict, deque
from typing import Any, Callable

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data


def lockstep_qos(depth: int = 10) -> QoSProfile:
    """Lock-step topics: nothing may be lost, and a sample published before the subscriber
    has matched is still delivered (transient local), so start-up races cannot eat frame 0."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


# Lock-step writers keep this many samples. The world waits for the robots, not for the
# recorder, and a reliable KEEP_LAST writer drops its oldest sample when the history is
# full, acknowledged or not: the recorder may fall this many frames behind and lose nothing.
LOCKSTEP_HISTORY = 100
# The recorder says on this topic (transient local) that it has matched every publisher
# of the run's topics; a lock-step world told to wait for it does not send frame 0 before.
RECORDER_MATCHED_TOPIC = "/sim/recorder_matched"


def publisher_qos(lockstep: bool, depth: int | None = None) -> QoSProfile:
    """Publishers: reliable (matches reliable and best-effort subscribers).

    ``depth`` defaults to :data:`LOCKSTEP_HISTORY` in lock-step and 10 in real time.
    """
    if lockstep:
        return lockstep_qos(LOCKSTEP_HISTORY if depth is None else depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10 if depth is None else depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def subscription_qos(lockstep: bool, depth: int = 10) -> QoSProfile:
    """Subscriptions: lock-step, or sensor data (best effort: matches any camera or base driver)."""
    return lockstep_qos(depth) if lockstep else qos_profile_sensor_data


def sub_events(lockstep: bool) -> dict:
    """``create_subscription`` keywords: no QoS-event handlers in lock-step.

    rclpy gives every endpoint two default event handlers (incompatible QoS, incompatible
    type: warnings only), and its executor rebuilds the wait set over all of them on every
    wake-up; that was a third of a node's CPU per frame. Lock-step is simulation only,
    where every endpoint is ours and matches by construction; in real time, where a
    robot's own drivers publish, the warnings stay.
    """
    return {"event_callbacks": SubscriptionEventCallbacks(use_default_callbacks=False)} if lockstep else {}


def pub_events(lockstep: bool) -> dict:
    """``create_publisher`` keywords: as :func:`sub_events`."""
    return {"event_callbacks": PublisherEventCallbacks(use_default_callbacks=False)} if lockstep else {}


class StampMatcher:
    """Pairs each primary message (detections, image) with the side messages (odom, pan) of its stamp.

    Side values are buffered per stream by stamp (integer ns). A primary whose side
    values have not all arrived is held, in order, until they have. With
    ``timeout_s > 0`` a primary held longer takes the side values nearest in stamp
    (real robots: odometry and camera never share stamps); ``timeout_s = 0`` waits
    forever (lock-step: the world publishes everything of a frame with one stamp).
    Ready pairs are ``(primary, {stream: value or None})``.
    """

    def __init__(self, streams: tuple[str, ...], timeout_s: float = 0.0, keep: int = 100) -> None:
        self.streams = streams
        self.timeout_s = timeout_s
        self.keep = keep
        self.side: dict[str, OrderedDict[int, Any]] = {s: OrderedDict() for s in streams}
        self.pending: deque[tuple[int, Any, float]] = deque()

    def add_side(self, stream: str, key: int, value: Any) -> list[tuple[Any, dict]]:
        """Buffer a side value; return the pairs now ready, in order."""
        buf = self.side[stream]
        buf[key] = value
        while len(buf) > self.keep:
            buf.popitem(last=False)
        return self._drain()

    def add_primary(self, key: int, value: Any) -> list[tuple[Any, dict]]:
        """Queue a primary; return the pairs now ready, in order."""
        self.pending.append((key, value, time.monotonic()))
        return self._drain()

    def expire(self) -> list[tuple[Any, dict]]:
        """Pairs for primaries held past the timeout (nearest side values, None where none yet)."""
        out = []
        now = time.monotonic()
        while self.pending and self.timeout_s > 0 and now - self.pending[0][2] >= self.timeout_s:
            key, value, _ = self.pending.popleft()
            out.append((value, {s: self._nearest(s, key) for s in self.streams}))
        return out + self._drain()

    def held(self, after_s: float) -> tuple[int, float, list[str]] | None:
        """The oldest primary held longer than ``after_s``: (stamp ns, seconds held, streams it lacks)."""
        if not self.pending:
            return None
        key, _, since = self.pending[0]
        age = time.monotonic() - since
        if age < after_s:
            return None
        return key, age, [s for s in self.streams if not self._lookup(s, key)[0]]

    def _nearest(self, stream: str, key: int) -> Any:
        buf = self.side[stream]
        if not buf:
            return None
        return buf[min(buf, key=lambda k: abs(k - key))]

    def _lookup(self, stream: str, key: int) -> tuple[bool, Any]:
        buf = self.side[stream]
        if key in buf:
            return True, buf[key]
        if self.timeout_s > 0 and buf and next(reversed(buf)) > key:
            return True, self._nearest(stream, key)  # a newer value exists: the exact one will not come
        return False, None

    def _drain(self) -> list[tuple[Any, dict]]:
        out = []
        while self.pending:
            key, value, _ = self.pending[0]
            found = {s: self._lookup(s, key) for s in self.streams}
            if not all(ok for ok, _ in found.values()):
                break
            self.pending.popleft()
            out.append((value, {s: v for s, (_, v) in found.items()}))
        return out


def warn_when_held(node, matcher: StampMatcher, primary: str, primary_sub=None, after_s: float = 5.0) -> None:
    """Lock-step: say, every ``after_s`` of wall time, why this node has not answered a frame.

    Lock-step matching waits forever, and the world waits for the answer, so a message
    that never arrives stops the run at that frame; this names the one missing: side
    values of a held primary, or (``primary_sub`` given) the primary itself when its
    subscription has matched no publisher although side messages arrive. The timer runs
    on the steady clock: the sim clock stands still while the run waits.
    """
    from rclpy.clock import Clock, ClockType

    def check() -> None:
        held = matcher.held(after_s)
        if held is not None:
            key, age, missing = held
            node.get_logger().warning(f"{primary} of t = {key / 1e9:.3f} s held for {age:.0f} s: no "
                                      f"{' or '.join(missing) or 'side message'} of that stamp has arrived")
        elif (primary_sub is not None and any(matcher.side.values()) and not matcher.pending
              and primary_sub.get_publisher_count() == 0):
            node.get_logger().warning(f"{primary}: no publisher matched, while "
                                      f"{' and '.join(s for s in matcher.streams if matcher.side[s])} arrive: "
                                      "is its node running, and does DDS discovery reach it?")

    node.create_timer(after_s, check, clock=Clock(clock_type=ClockType.STEADY_TIME))


def convert(node, topic: str, fn: Callable[[Any], Any], msg: Any) -> Any:
    """``fn(msg)``, or None after logging ``topic: reason`` when the message is bad (never raises)."""
    try:
        return fn(msg)
    except ValueError as exc:
        node.get_logger().warning(f"{topic}: {exc}; skipped", throttle_duration_sec=1.0)
        return None


def _quiet_garbage_collector() -> None:
    """Move what start-up allocated out of the collector's sight, and collect the rest less often.

    A full collection walks every tracked object (rclpy's, numpy's, the run's logs):
    tens of milliseconds in the middle of a frame. What a node holds after start-up
    lives as long as the node, so it is frozen; the per-frame garbage is mostly
    freed by reference counting and needs the cycle collector rarely.
    """
    import gc

    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 100)


def run_node(build: Callable[[], Any], spin: Callable[[Any], None] | None = None) -> int:
    """The Jazzy main(): init, build the node, spin (or ``spin(node)``), shut down cleanly.

    A configuration error (ValueError while building) is logged and exits 2.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=sys.argv)
    node = None
    code = 0
    try:
        node = build()
        _quiet_garbage_collector()
        if spin is None:
            from swarm_formation.nodes.executor import LeanExecutor

            LeanExecutor(node).spin()
        else:
            spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        if node is not None:
            raise
        print(f"configuration error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
