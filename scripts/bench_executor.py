#!/usr/bin/env python3
"""Benchmark: CPU per received message, rclpy's SingleThreadedExecutor against LeanExecutor (prints; never fails).

    python scripts/bench_executor.py [--seconds 4] [--rate 1000] [--repeats 3] [--idle-nodes 2,16]

A publisher process sends geometry_msgs/Twist at ``--rate`` Hz on a private
domain (localhost only); this process receives them with each executor in turn
and prints the median CPU time of its main thread per message (the executor's
overhead plus the message's conversion, which is the same for both).

Then LeanExecutor's idle wake-up: ``spin_once(0)`` with nothing to serve, over
``--idle-nodes`` nodes of one process, each as a robot's node holds them (a parameter,
hence rclpy's parameter services and event handler, three subscriptions, a timer):
the CPU per wake-up, the median of ``--repeats`` batches (the wait set's own cost, paid
on every wake-up of a lock-step frame).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

PUBLISHER = """
import sys, time, rclpy
from geometry_msgs.msg import Twist
from swarm_formation.nodes.common import lockstep_qos
rclpy.init()
node = rclpy.create_node('bench_executor_pub')
pub = node.create_publisher(Twist, '/bench_executor', lockstep_qos(50))
period, end = 1.0 / float(sys.argv[1]), time.monotonic() + float(sys.argv[2])
msg = Twist()
while time.monotonic() < end:
    msg.linear.x += 1.0
    pub.publish(msg)
    time.sleep(period)
"""


def measure(kind: str, seconds: float, rate: float, env: dict) -> float:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor

    from swarm_formation.nodes.common import lockstep_qos
    from swarm_formation.nodes.executor import LeanExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("bench_executor_sub", context=ctx)
    count = [0]
    node.create_subscription(Twist, "/bench_executor", lambda m: count.__setitem__(0, count[0] + 1), lockstep_qos(50))
    if kind == "rclpy":
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def spin_once():
            ex.spin_once(timeout_sec=0.1)
    else:
        lean = LeanExecutor(node)

        def spin_once():
            lean.spin_once(0.1)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(rate), str(seconds + 3.0)], env=env, cwd=REPO)
    try:
        deadline = time.monotonic() + 20.0
        while count[0] < 50 and time.monotonic() < deadline:  # matched and flowing
            spin_once()
        c0, n0, t_end = time.thread_time(), count[0], time.monotonic() + seconds
        while time.monotonic() < t_end:
            spin_once()
        per_msg = (time.thread_time() - c0) / max(count[0] - n0, 1)
    finally:
        pub.wait(timeout=30)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return per_msg * 1e6


def idle_wakeup_us(n_nodes: int, repeats: int, domain_id: int, wakeups: int = 2000) -> float:
    """CPU us per idle ``LeanExecutor.spin_once(0)`` over ``n_nodes`` nodes (module docstring)."""
    import rclpy
    from std_msgs.msg import String

    from swarm_formation.nodes.executor import LeanExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    nodes = []
    try:
        for i in range(n_nodes):
            node = rclpy.create_node(f"idle{i}", namespace=f"/bench_idle{i}", context=ctx)
            node.declare_parameter("gain", 1.0)
            for topic in ("a", "b", "c"):
                node.create_subscription(String, topic, lambda m: None, 10)
            node.create_timer(100.0, lambda: None)
            nodes.append(node)
        ex = LeanExecutor(nodes)
        for _ in range(100):
            ex.spin_once(0.0)
        batches = []
        for _ in range(repeats):
            c0 = time.thread_time()
            for _ in range(wakeups):
                ex.spin_once(0.0)
            batches.append((time.thread_time() - c0) / wakeups * 1e6)
        return statistics.median(batches)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--idle-nodes", default="2,16", help="node counts of the idle wake-up measure ('' : none)")
    args = ap.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(150, 199)),
               PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"])
    results = {}
    for kind in ("rclpy", "lean"):
        results[kind] = [measure(kind, args.seconds, args.rate, env) for _ in range(args.repeats)]
        print(f"{kind:>5}: median {statistics.median(results[kind]):6.0f} us CPU per message "
              f"(runs: {', '.join(f'{x:.0f}' for x in results[kind])})", flush=True)
    print(f"ratio rclpy / lean: {statistics.median(results['rclpy']) / statistics.median(results['lean']):.2f}")
    for n in [int(x) for x in args.idle_nodes.split(",") if x.strip()]:
        us = idle_wakeup_us(n, max(args.repeats, 5), int(env["ROS_DOMAIN_ID"]))
        print(f"lean idle wake-up over {n} nodes: median {us:.1f} us CPU", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
