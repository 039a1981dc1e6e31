"""A lean single-threaded executor for one node, or several nodes of one context.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python on every
wake-up (filtering callback groups, entering a context manager per handle) and
runs every callback as a coroutine Task: about 400 us of CPU per received
message on this machine, whatever the message (``scripts/bench_executor.py``).
A lock-step frame moves some 40 messages through the nodes of an M = 4 swarm,
so that overhead, not the perception or the control, set the run's speed.

:class:`LeanExecutor` does what rclpy's does for what a node of this package
holds: subscriptions, timers, services, clients, guard conditions and waitables
(the QoS-event handlers that rclpy adds to publishers and subscriptions), all
callbacks run in this thread, one wait set kept while the node's entities stay
the same. Services and waitables join the wait set every ``SERVICE_PERIOD_S``
(0.1 s) rather than on every wake-up (a wait without them ends in time to take
them in): a node's parameter services and QoS-event handlers are most of its
entities, and they are what made an idle wake-up cost 60-130 us. Every ready
entity of a wake-up is served before the next wait, in rclpy's order (timers,
subscriptions, guards, clients, services, then waitables). Ctrl-C wakes the wait
(a SIGINT guard condition, as in rclpy), and a shut-down context raises
:class:`ExternalShutdownException` like rclpy's.

What it does not do, it refuses when it first sees the entity (it builds its wait
set anew whenever the node's entities change): a callback that is a coroutine
function (rclpy would run it as a Task; here it would never be awaited), and an
entity in a callback group other than the node's default (this executor runs
every callback in one thread, in wait-set order, whatever the group says). Both
raise :class:`UnsupportedEntityError`.

``drain=True`` (a recorder, which is in no loop and only needs every message
once): each ready subscription is taken until it is empty, so one wake-up serves
what queued up meanwhile; a caller that waits between spins then pays the wait
set once per batch instead of once per message.

It uses rclpy internals (``rclpy_implementation.WaitSet``, the handles' ``take_*``
calls); it is tested against the rclpy pinned in setup.py's ``ros`` extra
(``test/ros/test_executor.py`` also checks that rclpy's ``SingleThreadedExecutor``
gives the same results).
"""

from __future__ import annotations

import inspect
import time

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

from swarm_formation.nodes.errors import UnsupportedEntityError

DRAIN_MAX = 10_000  # drain=True: at most this many messages of one subscription per wake-up (never starve the rest)
# Services (every node's parameter services) and waitables (rclpy's QoS-event handlers) join the wait
# set at least this often, not on every wake-up: they are most of a robot node's entities, the wait
# set's cost grows with the entities, and a lock-step frame wakes the executor several times. A service
# request or a QoS event then waits at most this long (wall s).
SERVICE_PERIOD_S = 0.1


_KINDS = ("subscriptions", "timers", "services", "clients", "guards", "waitables")


def _entities(node, kind: str) -> list:
    """A node's entities of one kind: rclpy's own list (its property is a generator, a tenth of an idle
    wake-up over two nodes), else the property's items."""
    own = getattr(node, "_Node__waitables" if kind == "waitables" else f"_{kind}", None)
    return own if isinstance(own, list) else list(getattr(node, kind))


class LeanExecutor:
    """Spins one node (or a list of nodes of one context: one wait set over all) in the calling thread (see the
    module docstring)."""

    def __init__(self, node, *, drain: bool = False) -> None:
        self.drain = drain
        self.nodes = list(node) if isinstance(node, (list, tuple)) else [node]
        if not self.nodes:
            raise ValueError("LeanExecutor: no node to spin")
        self.node = self.nodes[0]
        self.context = self.node.context
        if any(n.context is not self.context for n in self.nodes):
            raise ValueError("LeanExecutor: the nodes of one executor share one context")
        self._sigint_gc = SignalHandlerGuardCondition(self.context)
        self._key: tuple | None = None
        self._wait_set = None
        self._services_at = -float("inf")  # when services were last in the wait set (time.monotonic)

    # ------------------------------------------------------------------ public

    def spin(self) -> None:
        """Serve callbacks until the context shuts down."""
        while self.context.ok():
            self.spin_once(None)

    def spin_once(self, timeout_sec: float | None = None) -> int:
        """Wait for work up to ``timeout_sec`` (None: forever), serve everything ready; return how many
        callbacks ran (messages taken, timers fired, ...)."""
        now = time.monotonic()
        with_services = now - self._services_at >= SERVICE_PERIOD_S  # and the waitables
        if with_services:
            self._services_at = now
        else:  # wake up in time to take the services in again
            left = SERVICE_PERIOD_S - (now - self._services_at)
            timeout_sec = left if timeout_sec is None else min(timeout_sec, left)
        ws = self._prepare(with_services)
        ws.wait(-1 if timeout_sec is None else int(max(timeout_sec, 0.0) * 1e9))
        if not self.context.ok():
            raise ExternalShutdownException()
        return self._serve(ws, with_services)

    def shutdown(self) -> None:
        """Release the SIGINT guard condition."""
        try:
            self._sigint_gc.destroy()
        except (InvalidHandle, ValueError):
            pass

    # ------------------------------------------------------------------ internals

    def _prepare(self, with_services: bool = True):
        key = tuple([e for n in self.nodes for e in _entities(n, kind)] for kind in _KINDS)
        subs, timers, services, clients, guards, waitables = key
        if key != self._key:  # an entity was created or destroyed: size a new wait set
            self._rebuild(key)
        ws = self._wait_set
        ws.clear_entities()
        # Handles and bound methods looked up once per wait set: per wake-up this loop is the cost
        # that grows with the entities (a robot node's six parameter services among them).
        for kind, add, handles in self._adds:
            if kind == "service" and not with_services:
                continue
            for h in handles:
                add(h)
        if with_services:
            for w in waitables:
                w.add_to_wait_set(ws)
        return ws

    def _rebuild(self, key: tuple) -> None:
        """A wait set sized for these entities, and what each wake-up needs of them, looked up once."""
        subs, timers, services, clients, guards, waitables = key
        self._check_supported(key)
        num_events = 0
        extra = [0, 0, 0, 0, 0]
        for w in waitables:
            c = w.get_num_entities()
            extra[0] += c.num_subscriptions
            extra[1] += c.num_guard_conditions
            extra[2] += c.num_timers
            extra[3] += c.num_clients
            extra[4] += c.num_services
            num_events += c.num_events
        ws = self._wait_set = _rclpy.WaitSet(len(subs) + extra[0], len(guards) + 1 + extra[1],
                                             len(timers) + extra[2], len(clients) + extra[3],
                                             len(services) + extra[4], num_events, self.context.handle)
        self._key = key
        self._adds = [("subscription", ws.add_subscription, [e.handle for e in subs]),
                      ("timer", ws.add_timer, [e.handle for e in timers]),
                      ("client", ws.add_client, [e.handle for e in clients]),
                      ("service", ws.add_service, [e.handle for e in services]),
                      ("guard_condition", ws.add_guard_condition,
                       [e.handle for e in guards] + [self._sigint_gc.handle])]
        # Per kind, in wait-set order: (pointer, entity, handle) for finding the ready ones.
        self._order = {kind: [(e.handle.pointer, e, e.handle) for e in entities]
                       for kind, entities in (("timer", timers), ("subscription", subs), ("guard_condition", guards),
                                              ("client", clients), ("service", services))}
        self._plain_callback = {id(s): s._callback_type is Subscription.CallbackType.MessageOnly for s in subs}

    def _ready(self, ws, kind: str) -> list[tuple]:
        """The (pointer, entity, handle) of this kind that the last wait found ready, in wait-set order."""
        entities = self._order[kind]
        if not entities:
            return []
        ready = ws.get_ready_entities(kind)
        if not ready:
            return []
        ready = set(ready)
        # A callback of this wake-up may have destroyed an entity (the recorder re-subscribes with another
        # QoS from its discovery timer): its handle's pointer is then 0, and taking from it would raise.
        return [x for x in entities if x[0] in ready and x[2].pointer == x[0]]

    def _check_supported(self, key: tuple) -> None:
        """Refuse what this executor cannot run as rclpy would (module docstring)."""
        defaults = {id(n.default_callback_group) for n in self.nodes}
        kinds = ("subscription", "timer", "service", "client", "guard condition", "waitable")
        for kind, entities in zip(kinds, key):
            for e in entities:
                name = getattr(e, "topic_name", None) or getattr(e, "srv_name", None) or type(e).__name__
                group = getattr(e, "callback_group", None)
                if group is not None and id(group) not in defaults:
                    raise UnsupportedEntityError(
                        f"LeanExecutor: {kind} {name} is in callback group {type(group).__name__} "
                        f"other than the node's default; use rclpy's executors for callback groups")
                callback = getattr(e, "callback", None)
                if callback is not None and inspect.iscoroutinefunction(callback):
                    raise UnsupportedEntityError(
                        f"LeanExecutor: {kind} {name} has an async callback ({callback.__qualname__}); "
                        f"use rclpy's executors for coroutines")

    def _serve(self, ws, with_waitables: bool = True) -> int:
        served = 0
        for _, t, h in self._ready(ws, "timer"):
            if h.is_timer_ready():
                h.call_timer()
                t.callback()
                served += 1
        for _, s, h in self._ready(ws, "subscription"):
            plain = self._plain_callback[id(s)]
            for _ in range(DRAIN_MAX if self.drain else 1):
                taken = h.take_message(s.msg_type, s.raw)
                if taken is None:
                    break
                served += 1
                if plain:
                    s.callback(taken[0])
                else:
                    s.callback(*taken)
        for _, g, _h in self._ready(ws, "guard_condition"):
            if g.callback is not None:
                g.callback()
                served += 1
        for _, c, h in self._ready(ws, "client"):
            header, response = h.take_response(c.srv_type.Response)
            if header is not None:
                try:
                    future = c.get_pending_request(header.request_id.sequence_number)
                except KeyError:
                    continue  # the request was cancelled
                future.set_result(response)
                served += 1
        for _, s, h in self._ready(ws, "service"):
            request, header = h.service_take_request(s.srv_type.Request)
            if header is not None:
                s.send_response(s.callback(request, s.srv_type.Response()), header)
                served += 1
        for w in self._key[5] if with_waitables else ():
            if w.is_ready(ws):
                _run_coroutine(w.execute(w.take_data()))
                served += 1
        return served


def _run_coroutine(coro) -> None:
    """Run a coroutine that does not await anything pending (rclpy's waitable handlers)."""
    if not inspect.iscoroutine(coro):
        return
    try:
        coro.send(None)
    except StopIteration:
        return
    coro.close()  # it awaited something this executor cannot serve: drop it rather than hang
