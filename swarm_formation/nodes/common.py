"""What the nodes share: the contract's QoS as rclpy profiles, matching messages by stamp, and the node main()."""

from __future__ import annotations

import sys
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from swarm_formation.nodes import contract
from swarm_formation.nodes.wire.cdr import message_class  # noqa: F401  (the nodes' and the launcher's)


def to_qos(spec: contract.Qos, frames: int = 0) -> QoSProfile:
    """The rclpy profile of a contract QoS descriptor (``frames``: the run's, for a whole-run depth)."""
    depth = spec.depth if spec.depth != contract.WHOLE_RUN else max(1, min(frames, contract.WHOLE_RUN_MAX))
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                      else DurabilityPolicy.VOLATILE)


def lockstep_qos(depth: int = 10) -> QoSProfile:
    """Lock-step QoS (:func:`contract.lockstep_qos`) as an rclpy profile."""
    return to_qos(contract.lockstep_qos(depth))


def endpoint_qos(name: str, node: str, lockstep: bool, *, publisher: bool, frames: int = 0) -> QoSProfile:
    """The contract's QoS of ``node``'s publisher (or subscription) of topic ``name`` in this mode."""
    t = contract.topic(name)
    ends = [e for e in (t.publishers if publisher else t.subscribers) if e.node == node]
    if not ends:
        raise KeyError(f"the topic contract has no {'publisher' if publisher else 'subscription'} of {name} "
                       f"by {node}")
    return to_qos(ends[0].qos(lockstep), frames)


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


class HeldCheck:
    """Why a lock-step node has not answered a frame, checked every so often (:func:`warn_when_held`).

    Names what is missing: the side values of a held primary, or, when side messages still arrive
    (a newer one since the last check) while the primary's subscription has matched no publisher
    since the last check too, the primary itself. Side messages that stopped with the primary's
    publisher are a world that has ended, not a fault: no warning, also when the world ended between
    two checks (the side messages that came before its end are not counted against it).
    """

    def __init__(self, matcher: StampMatcher, primary: str, after_s: float = 5.0) -> None:
        self.matcher, self.primary, self.after_s = matcher, primary, after_s
        self._newest: dict[str, int | None] = dict.fromkeys(matcher.streams)
        self._unmatched = False  # the primary's subscription had no publisher at the last check

    def __call__(self, publisher_count: int | None) -> str | None:
        """The warning to log now (None: nothing wrong). ``publisher_count``: the primary
        subscription's matched publishers (None: not watched)."""
        m = self.matcher
        newest = {s: next(reversed(buf)) if buf else None for s, buf in m.side.items()}
        arriving = [s for s in m.streams if newest[s] is not None and newest[s] != self._newest[s]]
        self._newest = newest
        held = m.held(self.after_s)
        if held is not None:
            key, age, missing = held
            return (f"{self.primary} of t = {key / 1e9:.3f} s held for {age:.0f} s: no "
                    f"{' or '.join(missing) or 'side message'} of that stamp has arrived")
        unmatched_since, self._unmatched = self._unmatched, publisher_count == 0
        if publisher_count == 0 and unmatched_since and arriving and not m.pending:
            return (f"{self.primary}: no publisher matched, while {' and '.join(arriving)} arrive: "
                    "is its node running, and does DDS discovery reach it?")
        return None


def warn_when_held(node, matcher: StampMatcher, primary: str, primary_sub=None, after_s: float = 5.0) -> None:
    """Lock-step: say, every ``after_s`` of wall time, why this node has not answered a frame
    (:class:`HeldCheck`).

    Lock-step matching waits forever, and the world waits for the answer, so a message
    that never arrives stops the run at that frame. The timer runs on the steady clock:
    the sim clock stands still while the run waits.
    """
    from rclpy.clock import Clock, ClockType

    held = HeldCheck(matcher, primary, after_s)

    def check() -> None:
        text = held(primary_sub.get_publisher_count() if primary_sub is not None else None)
        if text is not None:
            node.get_logger().warning(text)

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


def run_node(build: Callable[[], Any], spin: Callable[[Any], None] | None = None, *,
             handle_signals: bool = True) -> int:
    """The Jazzy main(): init, build the node (or a list of nodes: one executor), spin (or ``spin(node)``),
    shut down cleanly.

    A configuration error (ValueError, ParameterError among them, while building) is logged and
    exits 2. ``handle_signals=False``: rclpy installs no SIGINT/SIGTERM handler (the node handles
    them itself, and its context stays up to publish what it has).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.ALL if handle_signals
               else SignalHandlerOptions.NO)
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
        for n in (node if isinstance(node, list) else [] if node is None else [node]):
            n.destroy_node()
        rclpy.try_shutdown()
    return code
