"""The live view, through a WebSocket client of the Foxglove protocol, and the bag of the same run.

One lock-step run with ``--live``: the client lists the channels, subscribes to
the ground truth, the transforms, a controller's status and a camera, and what
it receives decodes to the poses the bag holds at the same stamps; the run's
trajectory is the in-process simulator's (the live view changes nothing); the
bag's transforms agree with the frame ids the nodes stamp their messages with
and place each detection near the robot the ground truth puts there; the bag's
states are the controllers' own.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import struct
import sys
import threading
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from conftest import GUARD_S, Launch, short_fig5

pytest.importorskip("rclpy")
websockets = pytest.importorskip("websockets")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # test/: the independent reader of transforms
from tf_reader import Tree, truth  # noqa: E402

NS = 1_000_000_000
WANTED = ("/sim/ground_truth", "/tf", "/tf_static", "/robot1/camera/image_raw", "/robot2/controller/status")


class Client:
    """A Foxglove WebSocket client (subprotocol foxglove.sdk.v1) on its own thread."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.channels: dict[str, dict] = {}
        self.received: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.subprotocol = None
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._main, daemon=True)
        self.thread.start()

    def _main(self) -> None:
        try:
            asyncio.run(self._run())
        except websockets.ConnectionClosedOK:  # the live view stops with the run
            pass
        except BaseException as exc:
            self.error = exc

    async def _run(self) -> None:
        async with websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"],
                                      max_size=None) as ws:
            self.subprotocol = ws.subprotocol
            by_sub: dict[int, str] = {}
            while not self.stop.is_set():
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(msg, str):
                    doc = json.loads(msg)
                    if doc.get("op") == "advertise":
                        subs = []
                        for ch in doc["channels"]:
                            self.channels[ch["topic"]] = ch
                            if ch["topic"] in WANTED:
                                sid = len(by_sub) + 1
                                by_sub[sid] = ch["topic"]
                                subs.append({"id": sid, "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    continue
                if msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sid, log_time = struct.unpack_from("<IQ", msg, 1)
                    self.received[by_sub[sid]].append((log_time, msg[13:]))


def _stamp(h) -> int:
    return h.stamp.sec * NS + h.stamp.nanosec


def test_live_view_streams_what_the_bag_holds_and_changes_nothing(tmp_path, domain_id):
    from swarm_formation.core.scenario import load_scenario
    from swarm_formation.core.sim.simulator import simulate
    from swarm_formation.recording.bag_video import track_from_bag
    from swarm_formation.recording.bagio import BagMessage, deserialize, iter_messages

    # A goal about 0.85 m off (some 9 s of sim time): the world does not wait for the live view, whose
    # subscriptions match some time after the run starts; with the goal NEAR (2.6 s of sim, under a second of
    # wall on a quiet machine) the view had seen 5 ground-truth frames when the run ended.
    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=(0.8, 0.3))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--live",
                 "--live-port", "0", "--no-analysis")
    line = run.wait_for_line("serving")
    client = Client(int(re.search(r"ws://127\.0\.0\.1:(\d+)", line).group(1)))
    code = run.wait()
    client.stop.set()
    client.thread.join(timeout=10)
    assert client.error is None, client.error
    assert code == 0, run.output
    assert "live view exited" not in run.output, run.output

    # The channels: the run's topics as ROS 2 CDR, with their schemas.
    assert client.subprotocol == "foxglove.sdk.v1"
    sc = load_scenario(scenario)
    for topic in ("/sim/ground_truth", "/tf", "/tf_static", "/sim/scene", "/robot3/odom", "/robot3/detections",
                  "/robot3/controller/status", "/robot3/cmd_vel", "/robot1/camera/image_raw"):
        assert topic in client.channels, sorted(client.channels)
        ch = client.channels[topic]
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg" and ch["schema"], ch

    # What the subscription received decodes to the poses the bag holds at the same stamps.
    bag = {}
    for m in iter_messages(out / "bag", ["/sim/ground_truth"]):
        msg = deserialize(m)
        bag[_stamp(msg.header)] = [(p.position.x, p.position.y, p.orientation.z, p.orientation.w) for p in msg.poses]
    live = [deserialize(BagMessage("/sim/ground_truth", "geometry_msgs/msg/PoseArray", t, data))
            for t, data in client.received["/sim/ground_truth"]]
    both = [msg for msg in live if _stamp(msg.header) in bag]
    assert len(both) > 10, ({k: len(v) for k, v in client.received.items()}, len(bag))
    for msg in both:
        assert [(p.position.x, p.position.y, p.orientation.z, p.orientation.w) for p in msg.poses] == \
            bag[_stamp(msg.header)]
    assert [t for t, _ in client.received["/sim/ground_truth"]] == [_stamp(m.header) for m in live]  # sim time
    assert client.received["/tf_static"] and client.received["/tf"]
    images = [deserialize(BagMessage("/robot1/camera/image_raw", "sensor_msgs/msg/Image", t, d))
              for t, d in client.received["/robot1/camera/image_raw"]]
    assert images and (images[0].width, images[0].height, images[0].encoding) == (512, 492, "bgr8")
    status = [deserialize(BagMessage("/robot2/controller/status", "diagnostic_msgs/msg/DiagnosticArray", t, d))
              for t, d in client.received["/robot2/controller/status"]]
    assert status and status[0].status[0].name == "robot2/controller"

    # The run is the in-process simulator's, to the last bit: the live view changed nothing.
    ref = simulate(sc)
    t_ref, p_ref, _ = ref.log.arrays()
    got = np.load(out / "trajectory.npz")
    np.testing.assert_array_equal(got["times"], t_ref)
    np.testing.assert_array_equal(got["poses"], p_ref)

    # The bag: every frame id the nodes stamp is in the transform tree, and detections sit on the robots.
    frames, tree_frames = set(), {"world"}
    for m in iter_messages(out / "bag", ["/tf", "/tf_static"]):
        for t in deserialize(m).transforms:
            tree_frames |= {t.header.frame_id, t.child_frame_id}
    for m in iter_messages(out / "bag", [f"/robot{r}/{n}" for r in sc.robot_ids
                                          for n in ("odom", "detections", "camera/camera_info", "camera/image_raw")]):
        msg = deserialize(m)
        if hasattr(msg, "markers"):
            frames |= {mk.header.frame_id for mk in msg.markers}
        else:
            frames.add(msg.header.frame_id)
            if hasattr(msg, "child_frame_id"):
                frames.add(msg.child_frame_id)
    assert frames and frames <= tree_frames, frames - tree_frames
    tree, gt = Tree(out / "bag"), truth(out / "bag")
    idx = {rid: n for n, rid in enumerate(sc.robot_ids)}
    errors = []
    for m in iter_messages(out / "bag", [f"/robot{rid}/detections" for rid in sc.robot_ids]):
        for mk in deserialize(m).markers:
            stamp = _stamp(mk.header)
            if mk.action != 0 or mk.ns != "robot" or stamp not in gt:
                continue
            p = tree.to_world(mk.header.frame_id, stamp) @ [mk.pose.position.x, mk.pose.position.y,
                                                            mk.pose.position.z, 1.0]
            rng = math.hypot(mk.pose.position.x, mk.pose.position.y)
            errors.append(float(np.hypot(*(p[:2] - gt[stamp][idx[mk.id], :2]))) / rng)
    assert len(errors) > 50 and max(errors) < 0.05, (len(errors), max(errors, default=None))

    # The bag holds the controllers' own states.
    assert track_from_bag(out / "bag").status_source == "controller"


def test_live_port_in_use_exits_2_with_one_line(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        run = Launch("--config", str(short_fig5(tmp_path)), "--live", "--live-port", str(port))
        assert run.wait() == 2
    assert run.lines == [f"error: --live-port {port}: the port is in use on 127.0.0.1"]
