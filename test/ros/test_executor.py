"""LeanExecutor serves what rclpy's executor serves: messages in order, timers, services, QoS events."""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")


@pytest.fixture
def ctx(domain_id):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    rclpy.try_shutdown(context=context)


def spin_until(executor, cond, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(0.05)
    return cond()


def test_messages_in_order_timers_and_timeouts(ctx) -> None:
    from std_msgs.msg import Int32

    from swarm_formation.nodes.common import lockstep_qos, sub_events
    from swarm_formation.nodes.executor import LeanExecutor

    node = rclpy.create_node("lean_a", context=ctx)
    got, raw, ticks = [], [], []
    node.create_subscription(Int32, "/lean_test", lambda m: got.append(m.data), lockstep_qos(100))
    node.create_subscription(Int32, "/lean_test", raw.append, lockstep_qos(100), raw=True, **sub_events(True))
    node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
    pub = node.create_publisher(Int32, "/lean_test", lockstep_qos(100))
    ex = LeanExecutor(node)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 2)
    for i in range(50):
        pub.publish(Int32(data=i))
    assert spin_until(ex, lambda: len(got) == 50 and len(raw) == 50)
    assert got == list(range(50))
    assert all(isinstance(b, bytes) for b in raw)
    assert spin_until(ex, lambda: len(ticks) >= 3)
    node.destroy_timer(next(node.timers))  # entities change: the wait set is rebuilt
    fired = len(ticks)
    assert ex.spin_once(0.2) == 0 and len(ticks) == fired  # nothing ready (the timer is gone): no callback
    pub.publish(Int32(data=50))  # and the rebuilt wait set still serves the subscriptions
    assert spin_until(ex, lambda: len(got) == 51 and len(raw) == 51) and got[-1] == 50 and len(ticks) == fired
    node.destroy_node()


def test_parameter_services_answer(ctx) -> None:
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor

    from swarm_formation.nodes.executor import LeanExecutor

    server = rclpy.create_node("lean_server", context=ctx)
    server.declare_parameter("answer", 42)
    lean = LeanExecutor(server)
    client_node = rclpy.create_node("lean_client", context=ctx)
    other = SingleThreadedExecutor(context=ctx)
    other.add_node(client_node)
    client = client_node.create_client(GetParameters, "/lean_server/get_parameters")
    deadline = time.monotonic() + 10
    while not client.service_is_ready() and time.monotonic() < deadline:
        lean.spin_once(0.02)
        other.spin_once(timeout_sec=0.02)
    future = client.call_async(GetParameters.Request(names=["answer"]))
    deadline = time.monotonic() + 10
    while not future.done() and time.monotonic() < deadline:
        lean.spin_once(0.02)
        other.spin_once(timeout_sec=0.02)
    assert future.done() and future.result().values[0].integer_value == 42
    client_node.destroy_node()
    server.destroy_node()


def test_a_service_request_wakes_an_executor_waiting_without_timeout(ctx) -> None:
    # Services join the wait set only every SERVICE_PERIOD_S (executor.py): a wait that leaves them out
    # returns in time to take them in again, so spin_once(None) still answers a request that comes alone.
    import threading

    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Int32

    from swarm_formation.nodes.executor import LeanExecutor

    server = rclpy.create_node("lean_waiting_server", context=ctx)
    server.declare_parameter("answer", 7)
    server.create_subscription(Int32, "/lean_waiting_wake", lambda m: None, 10)  # to wake it at the end
    lean = LeanExecutor(server)
    lean.spin_once(0.0)  # services in: the next waits leave them out for a while
    client_node = rclpy.create_node("lean_waiting_client", context=ctx)
    other = SingleThreadedExecutor(context=ctx)
    other.add_node(client_node)
    client = client_node.create_client(GetParameters, "/lean_waiting_server/get_parameters")
    wake = client_node.create_publisher(Int32, "/lean_waiting_wake", 10)
    served = []
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            served.append(lean.spin_once(None))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while not client.service_is_ready() and time.monotonic() < deadline:
            other.spin_once(timeout_sec=0.02)
        future = client.call_async(GetParameters.Request(names=["answer"]))
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            other.spin_once(timeout_sec=0.02)
        assert future.done() and future.result().values[0].integer_value == 7
    finally:
        stop.set()
        deadline = time.monotonic() + 10
        while thread.is_alive() and time.monotonic() < deadline:  # a message wakes its wait: it sees stop
            wake.publish(Int32(data=0))
            thread.join(timeout=0.1)
        client_node.destroy_node()
        server.destroy_node()
    assert sum(served) >= 1


def test_shut_down_context_raises_external_shutdown(ctx) -> None:
    from rclpy.executors import ExternalShutdownException

    from swarm_formation.nodes.executor import LeanExecutor

    node = rclpy.create_node("lean_b", context=ctx)
    ex = LeanExecutor(node)
    ex.spin_once(0.01)
    rclpy.shutdown(context=ctx)
    with pytest.raises(ExternalShutdownException):
        ex.spin_once(0.01)


def _exchange(ctx, executor_factory, name: str) -> tuple[list, list, int]:
    """50 messages through a plain and a raw subscription, and a timer, served by one executor."""
    from std_msgs.msg import Int32

    from swarm_formation.nodes.common import lockstep_qos, sub_events

    node = rclpy.create_node(name, context=ctx)
    got, raw, ticks = [], [], []
    node.create_subscription(Int32, f"/{name}", lambda m: got.append(m.data), lockstep_qos(100))
    node.create_subscription(Int32, f"/{name}", raw.append, lockstep_qos(100), raw=True, **sub_events(True))
    timer = node.create_timer(0.02, lambda: ticks.append(1))
    pub = node.create_publisher(Int32, f"/{name}", lockstep_qos(100))
    ex = executor_factory(node)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 2)
        for i in range(50):
            pub.publish(Int32(data=i))
        assert spin_until(ex, lambda: len(got) == 50 and len(raw) == 50 and len(ticks) >= 3)
        node.destroy_timer(timer)
        return got, raw, len(ticks) >= 3
    finally:
        node.destroy_node()


def test_stock_single_threaded_executor_gives_the_same_results(ctx) -> None:
    from rclpy.executors import SingleThreadedExecutor

    from swarm_formation.nodes.executor import LeanExecutor

    def stock(node):
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        class Spin:
            def spin_once(self, timeout_s):
                ex.spin_once(timeout_sec=timeout_s)

        return Spin()

    lean = _exchange(ctx, LeanExecutor, "same_lean")
    theirs = _exchange(ctx, stock, "same_stock")
    assert lean == theirs
    assert lean[0] == list(range(50)) and all(isinstance(b, bytes) for b in lean[1])


def test_async_callbacks_and_callback_groups_are_refused_at_registration(ctx) -> None:
    from rclpy.callback_groups import ReentrantCallbackGroup
    from std_msgs.msg import Int32

    from swarm_formation.nodes.errors import UnsupportedEntityError
    from swarm_formation.nodes.executor import LeanExecutor

    node = rclpy.create_node("lean_refuse", context=ctx)
    ex = LeanExecutor(node)
    ex.spin_once(0.01)  # the node's own entities are fine

    async def on_message(msg) -> None:
        pass

    sub = node.create_subscription(Int32, "/lean_refuse", on_message, 10)
    with pytest.raises(UnsupportedEntityError, match="async callback"):
        ex.spin_once(0.01)
    node.destroy_subscription(sub)
    ex.spin_once(0.01)
    node.create_timer(1.0, lambda: None, callback_group=ReentrantCallbackGroup())
    with pytest.raises(UnsupportedEntityError, match="callback group ReentrantCallbackGroup"):
        ex.spin_once(0.01)
    node.destroy_node()


def test_drain_takes_every_queued_message_in_one_wake_up(ctx) -> None:
    """drain=True (the recorder's): one spin empties each ready subscription, in order, with message info."""
    from std_msgs.msg import Int32

    from swarm_formation.nodes.common import lockstep_qos, sub_events
    from swarm_formation.nodes.executor import LeanExecutor

    node = rclpy.create_node("lean_drain", context=ctx)
    got = []
    node.create_subscription(Int32, "/lean_drain", lambda data, info: got.append((data, info["received_timestamp"])),
                             lockstep_qos(100), raw=True, **sub_events(True))
    pub = node.create_publisher(Int32, "/lean_drain", lockstep_qos(100))
    lean, drain = LeanExecutor(node), LeanExecutor(node, drain=True)
    assert spin_until(lean, lambda: pub.get_subscription_count() == 1)
    for i in range(30):
        pub.publish(Int32(data=i))
    time.sleep(0.5)  # all 30 queued before the spin
    assert drain.spin_once(1.0) == 30
    assert [int.from_bytes(d[4:8], "little") for d, _ in got] == list(range(30))
    stamps = [t for _, t in got]
    assert all(t > 0 for t in stamps) and stamps == sorted(stamps)
    got.clear()
    for i in range(3):
        pub.publish(Int32(data=i))
    time.sleep(0.5)
    assert lean.spin_once(1.0) == 1  # without drain: one message per ready subscription and wake-up
    node.destroy_node()


def test_a_subscription_destroyed_by_a_timer_of_the_same_wake_up_is_not_taken(ctx) -> None:
    # The recorder's discovery timer re-subscribes a topic with its publishers' QoS: the old subscription,
    # ready in the same wake-up, must be left alone (taking from a destroyed one raises RCLError).
    from std_msgs.msg import Int32

    from swarm_formation.nodes.common import lockstep_qos
    from swarm_formation.nodes.executor import LeanExecutor

    node = rclpy.create_node("lean_resubscribe", context=ctx)
    got: list[int] = []
    subs = [node.create_subscription(Int32, "/lean_resubscribe", lambda m: got.append(m.data), lockstep_qos(100))]
    pub = node.create_publisher(Int32, "/lean_resubscribe", lockstep_qos(100))
    fired = []

    def resubscribe() -> None:
        if not fired:
            node.destroy_subscription(subs[0])
            subs.append(node.create_subscription(Int32, "/lean_resubscribe", lambda m: got.append(m.data),
                                                 lockstep_qos(100)))
        fired.append(1)

    ex = LeanExecutor(node)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1)
        for i in range(20):
            pub.publish(Int32(data=i))
        assert spin_until(ex, lambda: len(got) >= 1)  # the first subscription has messages queued
        node.create_timer(0.01, resubscribe)
        time.sleep(0.05)  # the timer is due and the subscription still ready: one wake-up serves both
        assert spin_until(ex, lambda: bool(fired))
        for i in range(20, 25):
            pub.publish(Int32(data=i))
        assert spin_until(ex, lambda: 24 in got)  # the new subscription takes what comes next
    finally:
        node.destroy_node()
