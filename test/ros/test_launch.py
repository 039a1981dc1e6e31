"""Real-process runs of the ROS system through scripts/run_swarm.py."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="the ROS integration tests need rclpy (ROS 2 Jazzy)")

from conftest import GUARD_S, NEAR, Launch, locked_domain, pid_alive, short_fig5  # noqa: E402

from swarm_formation.core.scenario import load_scenario  # noqa: E402
from swarm_formation.core.sim.metrics import constraint_distances, goal_errors  # noqa: E402
from swarm_formation.launcher.run import DEFAULT_PROCESSES, PROCESS_MODES, robot_processes  # noqa: E402
from swarm_formation.nodes import contract  # noqa: E402

# What a robot node may touch outside its own namespace: the contract's global topics it uses, and rclpy's own.
GLOBAL_TOPICS = {t.name for t in contract.TOPICS if not t.per_robot
                 and any(e.node in contract.ROBOT_NODES for e in t.publishers + t.subscribers)}
STANDARD_TOPICS = GLOBAL_TOPICS | set(contract.STANDARD_TOPICS)


def _trajectory(out):
    d = np.load(out / "trajectory.npz")
    return d["times"], d["poses"]


class GroundTruthListener:
    """A test node on the run's domain that records /sim/ground_truth."""

    def __init__(self, domain_id: int) -> None:
        from geometry_msgs.msg import PoseArray
        from peers import from_stamp, pose_array_to_poses

        from swarm_formation.nodes.common import lockstep_qos

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("test_listener", context=self.ctx)
        self.samples: list[tuple[float, np.ndarray]] = []
        self.node.create_subscription(
            PoseArray, "/sim/ground_truth",
            lambda m: self.samples.append((from_stamp(m.header.stamp), pose_array_to_poses(m))), lockstep_qos(5000))
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.stop = True
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def test_lockstep_reaches_goal_with_constraints_kept(tmp_path, domain_id):
    scenario = short_fig5(tmp_path)
    sc = load_scenario(scenario)
    listener = GroundTruthListener(domain_id)
    try:
        run = Launch("--config", str(scenario), "--out", str(tmp_path / "out"), "--domain-id", str(domain_id))
        code = run.wait()
    finally:
        listener.close()
    assert code == 0, run.output
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["reached_goal"] and summary["collisions"] == 0
    # The run's CPU time per process (bench_ros.py's figures): every process, and the world worked.
    cpu = json.loads((tmp_path / "out" / "launcher.json").read_text())["run_cpu_s"]
    robots = robot_processes(sc.robot_ids, sc.sensing.mode == "camera", DEFAULT_PROCESSES)
    assert cpu is not None and len(cpu) == 2 + len(robots) and min(cpu.values()) >= 0.0 and cpu["world"] > 0.0, cpu
    assert len(listener.samples) > 10, "no /sim/ground_truth received"
    times = np.array([t for t, _ in listener.samples])
    poses = np.stack([p for _, p in listener.samples])
    assert np.all(np.diff(times) > 0)
    last = goal_errors(sc, poses[-1])
    assert last["max"] <= sc.timing.goal_tolerance_m
    for key, d in constraint_distances(sc, poses).items():
        assert np.max(np.abs(d - 1.0)) < 0.1, f"constraint {key} broken: max error {np.max(np.abs(d - 1.0)):.3f} m"


@pytest.mark.parametrize("processes", PROCESS_MODES)
def test_same_seed_twice_identical_and_equal_to_in_process_simulator(tmp_path, domain_id, processes):
    # Every way of putting the robots' nodes into processes gives the in-process simulator's
    # trajectory bit for bit (one mode twice: the same seed gives the same run).
    from swarm_formation.core.sim.simulator import simulate

    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=NEAR)
    outs = []
    for n in range(2 if processes == "node" else 1):
        out = tmp_path / f"out{n}"
        run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id),
                     "--processes", processes, "--no-record")
        code = run.wait()
        assert code == 0 and "node died" not in run.output, run.output
        outs.append(_trajectory(out))
        names = json.loads((out / "launcher.json").read_text())["processes"]
        assert len(names) == 1 + {"node": 8, "robot": 4, "cores": min(4, os.cpu_count() or 1), "swarm": 1}[processes], \
            names
    ref = simulate(load_scenario(scenario))
    t_ref, p_ref, _ = ref.log.arrays()
    for t, p in outs:
        np.testing.assert_array_equal(t, t_ref)
        np.testing.assert_array_equal(p, p_ref)


def test_a_realistic_camera_through_the_ros_system_is_the_in_process_simulator(tmp_path, domain_id):
    # The realistic imaging preset (blur, motion blur from the robot's own motion, sensor noise drawn per
    # camera, JPEG, a tilted mount) renders in the world node and is estimated in the robots' nodes: the
    # lock-step run is the in-process one bit for bit, so what the in-process Fig. 6 realistic study
    # measures is what the ROS system does.
    import yaml

    from swarm_formation.core.sim.simulator import simulate

    scenario = short_fig5(tmp_path, duration_s=2.0, shift=NEAR)
    doc = yaml.safe_load(scenario.read_text())
    doc["camera"]["imaging"] = {"preset": "realistic"}
    scenario.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--no-record")
    run.wait()  # exit 1: 2 s do not reach the goal
    assert "node died" not in run.output and (out / "trajectory.npz").exists(), run.output
    t, p = _trajectory(out)
    ref = simulate(load_scenario(scenario))
    t_ref, p_ref, _ = ref.log.arrays()
    assert len(t) > 40
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_array_equal(p, p_ref)


@pytest.mark.parametrize("processes", PROCESS_MODES)
def test_graph_isolation_then_sigint_stops_everything(tmp_path, domain_id, processes):
    scenario = short_fig5(tmp_path, duration_s=600.0, shift=(40.0, 0.0))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id),
                 "--processes", processes)
    run.wait_for_line("all nodes matched")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("test_graph", context=ctx)
    sc = load_scenario(scenario)

    def own(ns: str, endpoints) -> set[str]:
        """Topic names relative to the robot's namespace, rclpy's own left out."""
        return {t[len(ns) + 1:] if t.startswith(ns + "/") else t for t, _ in endpoints} - set(contract.STANDARD_TOPICS)

    n_nodes = len(sc.robots) * (2 if sc.sensing.mode == "camera" else 1)  # an estimator with camera sensing
    lockstep = frozenset({"lockstep"})  # the run's nodes' boolean parameters the contract's conditions name

    def discovered(robot_nodes) -> bool:
        return len(robot_nodes) == n_nodes and all(
            own(ns, subs) >= contract.node_topics(name, sc.sensing.mode, sc.camera.pan, lockstep)[0]
            and own(ns, pubs) >= contract.node_topics(name, sc.sensing.mode, sc.camera.pan, lockstep)[1]
            for (name, ns), (subs, pubs) in robot_nodes.items())

    try:
        robot_nodes = {}
        deadline = time.monotonic() + 60.0  # discovery of the others' endpoints takes a moment (a hang guard)
        while time.monotonic() < deadline:
            names = [(n, ns) for n, ns in node.get_node_names_and_namespaces() if ns.startswith("/robot")]
            robot_nodes = {(n, ns): (node.get_subscriber_names_and_types_by_node(n, ns),
                                     node.get_publisher_names_and_types_by_node(n, ns)) for n, ns in names}
            if discovered(robot_nodes):
                break
            threading.Event().wait(0.1)
        assert len(robot_nodes) == n_nodes, f"robot nodes seen: {list(robot_nodes)}"
        for (name, ns), (subs, pubs) in robot_nodes.items():
            # Exactly the contract's endpoints of this node kind under the scenario's modes.
            want_subs, want_pubs = contract.node_topics(name, sc.sensing.mode, sc.camera.pan, lockstep)
            assert own(ns, subs) == want_subs, f"{ns}/{name} subscribes {sorted(own(ns, subs))}, " \
                                               f"the contract says {sorted(want_subs)}"
            assert own(ns, pubs) == want_pubs, f"{ns}/{name} publishes {sorted(own(ns, pubs))}, " \
                                               f"the contract says {sorted(want_pubs)}"
            for topic, _ in subs:
                assert topic.startswith(ns + "/") or topic in STANDARD_TOPICS, f"{ns}/{name} subscribes {topic}"
            for topic, _ in pubs:
                assert topic.startswith(ns + "/") or topic in STANDARD_TOPICS, f"{ns}/{name} publishes {topic}"
        for topic, _ in node.get_topic_names_and_types():
            if topic in STANDARD_TOPICS:
                continue
            infos = node.get_publishers_info_by_topic(topic) + node.get_subscriptions_info_by_topic(topic)
            robots = {i.node_namespace for i in infos if i.node_namespace.startswith("/robot")}
            assert len(robots) <= 1, f"{topic} connects robots {sorted(robots)}"
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    run.proc.send_signal(signal.SIGINT)
    code = run.wait()
    assert code == 128 + signal.SIGINT, run.output
    assert "interrupted by SIGINT" in run.output
    info = json.loads((out / "launcher.json").read_text())
    pids = [p["pid"] for p in info["processes"].values()]
    camera = sc.sensing.mode == "camera"
    assert sorted(info["processes"]) == sorted(
        ["world", "recorder"] + [name for name, _ in robot_processes(sc.robot_ids, camera, processes)])
    assert not [p for p in pids if pid_alive(p)], "orphaned node processes"


def test_killing_a_node_is_reported(tmp_path, domain_id):
    scenario = short_fig5(tmp_path, duration_s=600.0, shift=(40.0, 0.0))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--processes", "node")
    line = run.wait_for_line("[launcher] started")
    run.wait_for_line("all nodes matched")
    pid = int(line.split("robot2/controller (")[1].split(")")[0])
    os.kill(pid, signal.SIGKILL)
    code = run.wait()
    assert code == 1, run.output
    assert "node died: robot2/controller" in run.output
    info = json.loads((out / "launcher.json").read_text())
    assert not [p["pid"] for p in info["processes"].values() if pid_alive(p["pid"])]


def test_a_node_that_stops_answering_fails_the_run_instead_of_hanging(tmp_path, domain_id):
    scenario = short_fig5(tmp_path, duration_s=600.0, shift=(40.0, 0.0))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--frame-timeout", "3",
                 "--processes", "node")
    line = run.wait_for_line("[launcher] started")
    run.wait_for_line("all nodes matched")
    pid = int(line.split("robot3/controller (")[1].split(")")[0])
    os.kill(pid, signal.SIGSTOP)  # alive and matched, but silent
    try:
        code = run.wait()
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass  # the launcher has killed it already
    assert code == 1, run.output
    assert "world gave up" in run.output and "no cmd_vel from robot3" in run.output
    info = json.loads((out / "launcher.json").read_text())
    assert not [p["pid"] for p in info["processes"].values() if pid_alive(p["pid"])]


def test_realtime_completes(tmp_path, domain_id):
    # The goal, not a fixed window, ends the run: on a loaded machine a real-time run converges later
    # (the world skips the frames it is behind on), so the duration is a generous guard.
    scenario = short_fig5(tmp_path, duration_s=GUARD_S)
    sc = load_scenario(scenario)
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--realtime")
    code = run.wait()
    assert "node died" not in run.output, run.output
    summary = json.loads((out / "summary.json").read_text())
    stats = json.loads((out / "world_stats.json").read_text())
    assert code == summary["verdict"]["exit_code"] == 0, summary["verdict"]
    assert summary["reached_goal"] and summary["collisions"] == 0 and summary["sim_time_s"] < GUARD_S
    assert stats["mode"] == "realtime" and not stats["interrupted"]
    # The robots moved: the leader from its start to within the goal tolerance of its goal.
    t, poses = _trajectory(out)
    leader = sc.robot_ids.index(sc.formation.leader)
    start, end = poses[0, leader, :2], poses[-1, leader, :2]
    assert np.linalg.norm(end - start) > 0.3 and np.linalg.norm(end - sc.goal_leader) <= sc.timing.goal_tolerance_m
    # Each command answers at most one frame, and most frames got their commands back.
    assert stats["bad_cmds"] == 0 and stats["cmds_received"] >= stats["latency_ms"]["n"] > 0
    robots = len(sc.robots)
    assert 0 <= stats["frames_unanswered"] <= 0.25 * stats["frames_sent"] * robots, stats
    assert 0 < stats["latency_ms"]["median"] <= stats["latency_ms"]["p99"] <= stats["latency_ms"]["max"]


def test_realtime_world_behind_skips_frames_and_still_takes_commands(tmp_path, domain_id):
    # 10 x real time asks for 250 frames (1,000 camera images) per wall second: the world is behind at every
    # frame. It skips frames and still serves its subscriptions (it used to serve none while behind: deaf).
    scenario = short_fig5(tmp_path, duration_s=30.0, shift=(40.0, 0.0))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--realtime",
                 "--realtime-factor", "10", "--no-record")
    code = run.wait()
    assert code == 1 and "node died" not in run.output, run.output
    stats = json.loads((out / "world_stats.json").read_text())
    assert stats["frames_skipped"] > 0, stats
    assert stats["cmds_received"] > 0 and stats["latency_ms"]["n"] > 0, stats


def test_realtime_commands_that_stop_arriving_are_reported(tmp_path, domain_id):
    # A controller stopped (SIGSTOP: alive, matched, silent) while the world goes on in real time:
    # the world says so in a log line, the summary and the verdict, and again when they come back.
    # Each step waits for the event before it; the goal (2 m away: about 22 s of the run) ends the run
    # long after robot 3 is back, and the duration is only a guard.
    scenario = short_fig5(tmp_path, duration_s=120.0, shift=(2.0, 0.75))
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--realtime",
                 "--no-record", "--processes", "node")
    line = run.wait_for_line("[launcher] started")
    run.wait_for_line("all nodes matched")
    pid = int(line.split("robot3/controller (")[1].split(")")[0])
    os.kill(pid, signal.SIGSTOP)
    try:
        warned = run.wait_for_line("robot3: commands stopped arriving")
    finally:
        os.kill(pid, signal.SIGCONT)
    run.wait_for_line("robot3: cmd_vel arriving again")
    code = run.wait()
    assert code == 1, run.output
    assert warned.startswith("[world]") and "no cmd_vel for" in warned
    gaps = [g for g in json.loads((out / "summary.json").read_text())["commands_stopped"] if g["robot"] == 3]
    assert gaps and gaps[0]["to_t_s"] is not None and gaps[0]["to_t_s"] > gaps[0]["from_t_s"], gaps
    verdict = run.wait_for_line("[launcher] FAILED")
    assert "commands stopped arriving" in verdict and "robot3 from t = " in verdict, verdict


def test_two_runs_at_once_do_not_disturb_each_other(tmp_path, domain_id):
    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=NEAR)
    with locked_domain() as other:  # a second domain, locked as the test's own
        runs = [Launch("--config", str(scenario), "--out", str(tmp_path / f"out{d}"), "--domain-id", str(d))
                for d in (domain_id, other)]
        codes = [r.wait() for r in runs]
    for r, c in zip(runs, codes):
        assert c == 0 and "node died" not in r.output, r.output
    (t0, p0), (t1, p1) = (_trajectory(tmp_path / f"out{d}") for d in (domain_id, other))
    np.testing.assert_array_equal(p0, p1)  # lock-step: neither saw the other's traffic


def test_bad_scenario_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: 3\n")
    run = Launch("--config", str(bad))
    assert run.wait() == 2
    assert run.output.startswith("error: ") and str(bad) in run.output and len(run.lines) == 1


def test_frame_drops_delay_jitter_and_compensation_match_the_in_process_simulator(tmp_path, domain_id):
    # Every new piece of the sampled loop at once through the ROS system: the world node drops
    # frames (no image, not waited for) and jitters the delay as the core World does, and the
    # controller nodes get compensation, frame period and delay as parameters. The world's
    # imperfect self-sensing too: wheel odometry with drift and noise (the world node's odom),
    # a pan servo with a rate limit and a delay, and the first follower's FOV condition.
    import yaml

    from swarm_formation.core.sim.simulator import simulate

    scenario = short_fig5(tmp_path, name="faults", duration_s=GUARD_S, shift=NEAR)
    d = yaml.safe_load(scenario.read_text())
    d["timing"].update(frame_drop_prob=0.2, delay_jitter_s=0.015)
    d["control"]["compensation"] = "predictive"
    d["control"]["fov_condition"] = True
    d["camera"].update(pan_rate_dps=90.0, pan_delay_s=0.04)
    for r in d["robots"]:
        r["odometry"] = {"drift": {"scale": 0.02, "heading_deg_per_m": 2.0},
                         "noise": {"position_m_per_sqrt_m": 0.01, "heading_deg_per_sqrt_m": 1.0}}
    scenario.write_text(yaml.safe_dump(d))
    ref = simulate(load_scenario(scenario))
    dropped = sum(s.count("frame_dropped") for s in ref.status.values())
    assert dropped > 0.1 * sum(len(s) for s in ref.status.values())
    assert ref.summary["verdict"]["ok"], ref.summary["verdict"]
    run = Launch("--config", str(scenario), "--out", str(tmp_path / "out"), "--domain-id", str(domain_id))
    code = run.wait()
    assert code == 0 and "node died" not in run.output, run.output
    t, p = _trajectory(tmp_path / "out")
    t_ref, p_ref, _ = ref.log.arrays()
    np.testing.assert_allclose(t, t_ref, atol=1e-12)
    np.testing.assert_allclose(p, p_ref, atol=1e-9)


def test_cmd_vel_stamped_runs_lockstep_as_twist_does(tmp_path, domain_id):
    """Controllers that publish TwistStamped: the world takes them, the run is the in-process simulator's, and
    the bag holds TwistStamped stamped with the frames answered, in each robot's base_link."""
    from swarm_formation.core.sim.simulator import simulate
    from swarm_formation.recording.bagio import deserialize, iter_messages

    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=NEAR)
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--cmd-vel-stamped")
    code = run.wait()
    assert code == 0 and "node died" not in run.output, run.output
    assert "/robot1/cmd_vel: geometry_msgs/msg/TwistStamped" in run.output
    t, p = _trajectory(out)
    t_ref, p_ref, _ = simulate(load_scenario(scenario)).log.arrays()
    np.testing.assert_allclose(t, t_ref, atol=1e-12)
    np.testing.assert_allclose(p, p_ref, atol=1e-9)
    bag = next(out.glob("bag*"))
    cmds = [m for m in iter_messages(bag) if m.topic.endswith("/cmd_vel")]
    assert cmds and {m.msgtype for m in cmds} == {"geometry_msgs/msg/TwistStamped"}
    frames = set(np.round(t, 6))
    for m in cmds:
        msg = deserialize(m)
        rid = m.topic.split("/")[1]
        assert msg.header.frame_id == f"{rid}/base_link"
        assert round(msg.header.stamp.sec + msg.header.stamp.nanosec / 1e9, 6) in frames


def test_realtime_with_cmd_vel_stamped_answers_frames(tmp_path, domain_id):
    """In real time the world takes TwistStamped too, and matches each command to the frame its stamp names."""
    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=NEAR)
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--realtime",
                 "--cmd-vel-stamped", "--no-record")
    code = run.wait()
    assert "node died" not in run.output and "/robot3/cmd_vel: geometry_msgs/msg/TwistStamped" in run.output, \
        run.output
    summary = json.loads((out / "summary.json").read_text())
    stats = json.loads((out / "world_stats.json").read_text())
    assert code == summary["verdict"]["exit_code"] == 0 and summary["reached_goal"], run.output
    assert stats["bad_cmds"] == 0 and stats["cmds_received"] >= stats["latency_ms"]["n"] > 0


@pytest.mark.parametrize("sync", ["staggered", "synchronous"])
def test_realtime_camera_sync(tmp_path, domain_id, sync):
    """--camera-sync: robot n's odometry and frame are stamped n/M of a frame period after robot 1's (staggered),
    or all at the frame instant (synchronous); read back from the bag by rosbags."""
    from swarm_formation.recording.bagio import deserialize, iter_messages

    scenario = short_fig5(tmp_path, duration_s=GUARD_S, shift=NEAR)
    out = tmp_path / "out"
    run = Launch("--config", str(scenario), "--out", str(out), "--domain-id", str(domain_id), "--realtime",
                 "--camera-sync", sync)
    code = run.wait()
    assert code == 0 and "node died" not in run.output, run.output
    period, robots = 0.04, 4  # Fig. 5: 25 fps, four robots
    stamps: dict[int, list[float]] = {}
    for m in iter_messages(next(out.glob("bag*")), [f"/robot{i}/odom" for i in range(1, robots + 1)]):
        h = deserialize(m).header
        stamps.setdefault(int(m.topic.split("/")[1][5:]), []).append(h.stamp.sec + h.stamp.nanosec / 1e9)
    assert sorted(stamps) == [1, 2, 3, 4] and all(len(s) > 10 for s in stamps.values()), stamps.keys()
    # Each stamp's phase within its frame period (frames skipped on a loaded machine keep the phase).
    for n, rid in enumerate(sorted(stamps)):
        phase = np.mod(np.array(stamps[rid]) + 1e-6, period) - 1e-6
        want = n * period / robots if sync == "staggered" else 0.0
        np.testing.assert_allclose(phase, want, atol=1e-6, err_msg=f"robot{rid}, {sync}")
