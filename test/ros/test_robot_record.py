"""An experiment on real robots, end to end: ``swarm_robot --record`` on each robot, then the merged analysis.

Two robots (2 and 3 of Fig. 5 with a fixed camera) each run ``swarm_robot --record``
against an independent driver: a plain rclpy node publishing, with sensor-data QoS
and wall-clock stamps as real drivers do, each robot's camera frames (the simulated
world's view from its start: robot 2 sees robot 1 at 1 m, robot 3 sees robots 1
and 2 at 1 m; robot 2 records its frames too) and an odometry that drives it straight ahead, and subscribing its
``cmd_vel``. Robot 3's base driver has absolute topic names (``/local_pose``,
``/cmd_vel``, remapped as docs/ROS.md says). Robot 2 is stopped with Ctrl-C; robot 3
loses its power (every process SIGKILLed). ``scripts/analyze_bag.py`` then takes
both bags: it recovers robot 3's, merges them and tells the story from what the
robots measured, with no ``/sim/*`` anywhere; ``scripts/render_video.py`` draws
the video from the same two bags, with robot 2's camera frames.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from conftest import FIG5, HANG_GUARD_S, REPO, pid_alive

from swarm_formation.recording.bagio import bag_info, deserialize, iter_messages

ROBOTS = (2, 3)
SPEED_MPS = 0.1  # the drivers' odometry: straight ahead at this speed
FRAME_S = 0.1
RECOVER_SLACK_S = 1.0  # what a power cut may lose: one flush period (0.25 s) and the delivery, with margin


def scenario(tmp_path: Path) -> Path:
    d = yaml.safe_load(FIG5.read_text())
    d["camera"].update(pan="fixed")
    d["sensing"] = {"mode": "camera"}
    path = tmp_path / "robots.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


class Drivers:
    """Camera and base drivers of both robots in one plain rclpy node; counts what comes back."""

    def __init__(self, domain_id: int, odom_topics: dict[int, str], cmd_topics: dict[int, str]) -> None:
        import rclpy
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Image
        from visualization_msgs.msg import MarkerArray

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("drivers", context=self.ctx)
        self.image = {r: self.node.create_publisher(Image, f"/robot{r}/camera/image_raw", qos_profile_sensor_data)
                      for r in ROBOTS}
        self.odom = {r: self.node.create_publisher(Odometry, odom_topics[r], qos_profile_sensor_data)
                     for r in ROBOTS}
        self.detections: dict[int, dict[int, float]] = {r: {} for r in ROBOTS}  # stamp ns -> wall time received
        self.cmds: dict[int, int] = dict.fromkeys(ROBOTS, 0)
        self.sent: dict[int, list[int]] = {r: [] for r in ROBOTS}  # stamps (ns) of the camera frames published
        for r in ROBOTS:
            self.node.create_subscription(MarkerArray, f"/robot{r}/detections",
                                          lambda m, r=r: self._on_detections(r, m), 10)
            self.node.create_subscription(Twist, cmd_topics[r], lambda _m, r=r: self._on_cmd(r), 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def _on_detections(self, r: int, msg) -> None:
        if msg.markers and any(m.ns == "robot" for m in msg.markers):
            s = msg.markers[0].header.stamp
            self.detections[r][s.sec * 1_000_000_000 + s.nanosec] = time.time()

    def _on_cmd(self, r: int) -> None:
        self.cmds[r] += 1

    def send(self, r: int, stamp_ns: int, bgr: np.ndarray, x: float) -> None:
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import Image

        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec, o.header.frame_id = sec, nsec, "odom"
        o.child_frame_id = "base_link"
        o.pose.pose.position.x, o.pose.pose.orientation.w = float(x), 1.0
        o.twist.twist.linear.x = SPEED_MPS
        self.odom[r].publish(o)
        h, w = bgr.shape[:2]
        m = Image(height=h, width=w, encoding="bgr8", is_bigendian=0, step=3 * w, data=bgr.tobytes())
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nsec, "camera"
        self.image[r].publish(m)
        self.sent[r].append(stamp_ns)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


class Robot:
    """``swarm_robot --params robot<i>.yaml --record DIR --config SCENARIO`` as a process, its output collected."""

    def __init__(self, rid: int, params: Path, sc_path: Path, bags: Path, logs: Path, domain_id: int,
                 ros_args: list[str], images: bool = False) -> None:
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "PYTHONUNBUFFERED": "1"}
        argv = [sys.executable, "-m", "swarm_formation.robot", "--params", str(params), "--record", str(bags),
                "--config", str(sc_path), "--log-dir", str(logs)] + (["--record-images"] if images else [])
        self.proc = subprocess.Popen(argv + (["--ros-args", *ros_args] if ros_args else []), env=env,
                                     cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=lambda: self.lines.extend(x.rstrip("\n") for x in self.proc.stdout),
                         daemon=True).start()

    def line(self, text: str) -> str:
        deadline = time.monotonic() + HANG_GUARD_S
        while time.monotonic() < deadline:
            found = [x for x in list(self.lines) if text in x]
            if found:
                return found[0]
            assert self.proc.poll() is None, "\n".join(self.lines)
            time.sleep(0.05)
        raise AssertionError(f"no line with {text!r}:\n" + "\n".join(self.lines))

    def children(self) -> dict[str, int]:
        """name -> pid of the robot's processes, from its 'started' line."""
        started = self.line(": started ").split(": started ", 1)[1].split("; logs in")[0]
        out = {}
        for item in started.split(", "):
            name, pid = item.split(" (")
            out[name] = int(pid.rstrip(")"))
        return out


def test_two_robots_record_their_own_bags_and_the_merged_story_is_told_without_sim(tmp_path, domain_id) -> None:
    from swarm_formation.core.scenario import load_scenario
    from swarm_formation.core.sim.world import World

    sc_path = scenario(tmp_path)
    sc = load_scenario(sc_path)
    world = World(sc, sensing="camera")
    views = {r: world.render(r) for r in ROBOTS}
    params = tmp_path / "params"
    exported = subprocess.run([sys.executable, "-m", "swarm_formation.robot", "--export-params", str(params),
                               "--config", str(sc_path), "--robots", "2,3"], capture_output=True, text=True,
                              timeout=HANG_GUARD_S, cwd=str(REPO))
    assert exported.returncode == 0, exported.stderr
    remap3 = ["-r", "odom:=/local_pose", "-r", "cmd_vel:=/cmd_vel"]
    robots = {r: Robot(r, params / f"robot{r}.yaml", sc_path, tmp_path / f"bags{r}", tmp_path / f"logs{r}",
                       domain_id, remap3 if r == 3 else [], images=r == 2) for r in ROBOTS}
    drivers = Drivers(domain_id, {2: "/robot2/odom", 3: "/local_pose"}, {2: "/robot2/cmd_vel", 3: "/cmd_vel"})
    cut_at = None
    try:
        for r in ROBOTS:
            robots[r].line("recording into")
        t_start = time.time()
        deadline = time.monotonic() + HANG_GUARD_S
        # Until each robot has answered 30 frames and sent commands; robot 3 then loses its power.
        while time.monotonic() < deadline:
            stamp = time.time_ns()
            for r in ROBOTS:
                drivers.send(r, stamp, views[r], SPEED_MPS * (stamp / 1e9 - t_start))
            drivers.spin(FRAME_S)
            if all(len(drivers.detections[r]) >= 30 and drivers.cmds[r] > 0 for r in ROBOTS):
                break
            for r in ROBOTS:
                assert robots[r].proc.poll() is None, "\n".join(robots[r].lines)
        assert all(len(drivers.detections[r]) >= 30 for r in ROBOTS), drivers.detections
        power = robots[3].children()
        assert set(power) == {"recorder", "depth_estimator", "controller"}, power
        cut_at = time.time()
        for pid in [power["recorder"], power["depth_estimator"], power["controller"], robots[3].proc.pid]:
            os.kill(pid, signal.SIGKILL)
        for _ in range(10):  # robot 2 goes on a little longer
            stamp = time.time_ns()
            drivers.send(2, stamp, views[2], SPEED_MPS * (stamp / 1e9 - t_start))
            drivers.spin(FRAME_S)
    finally:
        drivers.close()
        for r in ROBOTS:
            if robots[r].proc.poll() is None:
                os.killpg(robots[r].proc.pid, signal.SIGINT)
        codes = {}
        for r in ROBOTS:
            try:
                codes[r] = robots[r].proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(robots[r].proc.pid, signal.SIGKILL)
                codes[r] = None
    assert codes[2] == 0, "\n".join(robots[2].lines)
    assert "recorder exit 0, depth_estimator exit 0, controller exit 0" in robots[2].lines[-1], robots[2].lines
    assert not any(pid_alive(p) for p in power.values())
    bags = {r: sorted((tmp_path / f"bags{r}").iterdir()) for r in ROBOTS}
    assert all(len(b) == 1 and b[0].name.startswith(f"robot{r}_") for r, b in bags.items()), bags
    bag2, bag3 = bags[2][0], bags[3][0]
    assert not (bag3 / "metadata.yaml").exists()  # the power cut left it open

    analysed = subprocess.run([sys.executable, str(REPO / "scripts" / "analyze_bag.py"), str(bag2), str(bag3),
                               "--out", str(tmp_path / "story")], capture_output=True, text=True,
                              timeout=HANG_GUARD_S, cwd=str(REPO))
    assert analysed.returncode == 0, analysed.stderr + analysed.stdout
    assert f"{bag3} was not closed: recovered" in analysed.stderr

    # Each bag holds its own robot's topics only, the remapped ones under the robot's names.
    for r, bag in ((2, bag2), (3, bag3)):
        topics = bag_info(bag).topics
        assert all(t.startswith(f"/robot{r}/") for t in topics), topics
        for name in ("scenario", "odom", "detections", "cmd_vel", "controller/status"):
            assert f"/robot{r}/{name}" in topics, (r, sorted(topics))
        text = [deserialize(m).data for m in iter_messages(bag, [f"/robot{r}/scenario"])]
        assert len(text) == 1 and yaml.safe_load(text[0])["name"] == sc.name
    info2 = bag_info(bag2)
    assert info2.custom_data["swarm_formation.robot_id"] == "2" and info2.custom_data["swarm_formation.log_time"] == \
        "wall"

    # What the power cut kept: every frame robot 3 answered up to a flush period before it.
    recorded3 = {m.log_time_ns for m in iter_messages(bag3, ["/robot3/detections"])}
    stamps3 = set()
    for m in iter_messages(bag3, ["/robot3/detections"]):
        msg = deserialize(m)
        if msg.markers:
            s = msg.markers[0].header.stamp
            stamps3.add(s.sec * 1_000_000_000 + s.nanosec)
    assert recorded3
    # (from the first one recorded: the recorder may match the estimator's publisher after the driver did)
    early = {s for s, got in drivers.detections[3].items() if min(stamps3) <= s and got < cut_at - RECOVER_SLACK_S}
    assert early and early <= stamps3, sorted(early - stamps3)[:5]

    s = json.loads((tmp_path / "story" / "summary.json").read_text())
    assert s["ground_truth"] is None
    assert set(s["clock"]) == {"reference", "robot2", "robot3"}
    assert s["clock"]["robot2"]["how"].startswith("0: the reference")
    assert s["clock"]["robot3"]["how"].startswith("assumed 0")
    by = {(c["follower"], c["target"]): c for c in s["constraints"]}
    for key in ((2, 1), (3, 1), (3, 2)):
        c = by[key]
        assert c["estimates"] >= 20, c
        assert abs(c["final_error_m"]) < 0.02, c  # both stand 1 m from what they see, as desired
    assert by[(4, 3)]["estimates"] == 0  # robot 4 recorded nothing here
    for r in ROBOTS:
        rob = s["robots"][f"robot{r}"]
        assert rob["commands"]["messages"] > 0 and rob["statuses"], rob
        assert abs(rob["odometry"]["mean_speed_mps"] - SPEED_MPS) < 0.02, rob["odometry"]
        assert s["sources"]["paths"][f"robot{r}"] == "odometry placed at the scenario's start pose"
        assert {e["event"] for e in rob["neighbours"]} >= {"found"}, rob["neighbours"]
    for name in ("story.txt", "constraints.png", "paths.png", "speeds.png"):
        assert (tmp_path / "story" / name).stat().st_size > 0
    assert "constraint robot3 -> robot2 (desired 1.0 m)" in analysed.stdout

    # The video of both robots' bags, with robot 2's camera frames (recorded with --record-images).
    # The drivers' frames are best effort (sensor data QoS) from a process on Fast DDS's default profile, as a
    # camera driver started without this package's: its 512 KB shared-memory segment cannot hold a 755 KB
    # frame, so frames go as UDP fragments and many are lost (measured, of the frames sent from the first one
    # recorded on: 37 of 74, 42 of 66, 49 of 73, 43 of 65 on an idle machine, 45 of 114 under the whole suite;
    # with the driver on config/fastdds_profile.xml, 43 of 43). docs/ROS.md ("On a real robot") says to start
    # a camera driver so. What the video below needs: frames recorded, their stamps those sent.
    images = []
    for m in iter_messages(bag2, ["/robot2/camera/image_raw"]):
        st = deserialize(m).header.stamp
        images.append(st.sec * 1_000_000_000 + st.nanosec)
    assert len(images) >= 20, (len(images), len(drivers.sent[2]))
    assert set(images) <= set(drivers.sent[2])  # the frames recorded are frames sent, stamps intact
    assert "/robot3/camera/image_raw" not in bag_info(bag3).topics
    video = subprocess.run([sys.executable, str(REPO / "scripts" / "render_video.py"), str(bag2), str(bag3),
                            "--out", str(tmp_path / "run.mp4"), "--quiet", "--width", "320", "--fps", "5"],
                           capture_output=True, text=True, timeout=HANG_GUARD_S, cwd=str(REPO))
    assert video.returncode == 0, video.stderr
    assert (tmp_path / "run.mp4").stat().st_size > 0 and "[video]" in video.stdout


def test_record_with_a_scenario_that_lacks_the_robot_exits_2_with_one_line(tmp_path) -> None:
    params = tmp_path / "params"
    subprocess.run([sys.executable, "-m", "swarm_formation.robot", "--export-params", str(params), "--robots", "3"],
                   check=True, capture_output=True, timeout=HANG_GUARD_S, cwd=str(REPO))
    doc = yaml.safe_load((params / "robot3.yaml").read_text())
    robot9 = tmp_path / "robot9.yaml"
    robot9.write_text(yaml.safe_dump({k.replace("/robot3/", "/robot9/"): v for k, v in doc.items()}))
    run = subprocess.run([sys.executable, "-m", "swarm_formation.robot", "--params", str(robot9), "--record",
                          str(tmp_path / "bags"), "--config", str(FIG5)], capture_output=True, text=True,
                         timeout=HANG_GUARD_S, cwd=str(REPO))
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [
        f"error: {FIG5}: robots: no robot robot9 (robots [1, 2, 3, 4]), the params file's namespace"], run.stderr
    assert not (tmp_path / "bags").exists()
