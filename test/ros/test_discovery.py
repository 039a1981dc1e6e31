"""DDS discovery reaches every participant of a large run.

On localhost, discovery is unicast: a participant announces itself to the
discovery ports of participant ids 0..N-1 of its domain, so two participants
whose ids are both N or more never find each other. rmw_fastrtps's LOCALHOST
setting uses N = 32; an M = 16 run has 35 participants, and when both nodes of
the last robot drew ids 32-34 they stayed deaf to each other and the lock-step
run waited at frame 0. ``config/fastdds_profile.xml`` raises N.

Participant ids are taken in order of creation on the host (per domain), so a
process that creates ``n`` contexts holds ids 0..n-1: its last two contexts are
the pair to test.
"""

from __future__ import annotations

import subprocess
import sys

from swarm_formation.launcher.processes import ros_env

PROBE = r"""
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

n, wait_s = int(sys.argv[1]), float(sys.argv[2])
nodes = []
for i in range(n):
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes.append(rclpy.create_node(f"p{i}", context=ctx, start_parameter_services=False, enable_rosout=False))
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
nodes[-2].create_publisher(String, "/probe", qos).publish(String(data="hello"))
got = []
nodes[-1].create_subscription(String, "/probe", lambda m: got.append(m.data), qos)
ex = SingleThreadedExecutor(context=nodes[-1].context)
ex.add_node(nodes[-1])
deadline = time.monotonic() + wait_s
while not got and time.monotonic() < deadline:
    ex.spin_once(timeout_sec=0.1)
print("received" if got else "not received")
"""


def probe(n: int, domain_id: int, *, profile: bool, wait_s: float = 20.0) -> str:
    env = ros_env(domain_id)
    if not profile:
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    out = subprocess.run([sys.executable, "-c", PROBE, str(n), str(wait_s)], env=env, capture_output=True,
                         text=True, timeout=wait_s + 60)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip().splitlines()[-1]


def test_participants_above_id_32_find_each_other(domain_id) -> None:
    # 40 participants: the publisher and subscriber hold ids 38 and 39 (an M = 18 run has 39).
    assert probe(40, domain_id, profile=True) == "received"


def test_without_the_profile_they_do_not(domain_id) -> None:
    """The failure the profile removes (ids 32 and 33): the test above can fail for the right reason.

    Should a later rmw_fastrtps lift its limit, this one fails and says so.
    """
    assert probe(34, domain_id, profile=False, wait_s=8.0) == "not received"
