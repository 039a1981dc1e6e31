"""The launcher: one scenario as a ROS 2 system: the world, each robot's nodes, the recorder, as processes.

``python scripts/run_swarm.py [--config FILE] [--realtime] [--duration S] [--seed N]
[--out DIR] [--domain-id D] [--robots 1,3] [--export-params DIR]``

Exit status: 0 goal reached without collision, formation kept; 1 the run failed (a
node died, a collision, goal not reached, formation broken: ``core.sim.metrics.run_verdict``);
2 bad scenario or arguments; 130 / 143 interrupted
by SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from swarm_formation.core.errors import ScenarioError
from swarm_formation.core.resources import DEFAULT_SCENARIO, ResourceError, config_path, fastdds_profile
from swarm_formation.core.scenario import Scenario, load_scenario, scenario_with_overrides, vision_report
from swarm_formation.core.sim.metrics import run_verdict
from swarm_formation.core.vocabulary import SensingMode
from swarm_formation.launcher.errors import LaunchArgumentError
from swarm_formation.launcher.processes import (
    STOP_GRACE_S,
    Child,
    clean_stale_shm,
    cpu_seconds,
    free_domain_id,
    host_argv,
    node_argv,
    ros_env,
    stop_all,
)
from swarm_formation.launcher.results import WorldResults, estimator_failures, write_results
from swarm_formation.nodes import contract
from swarm_formation.nodes.params import CAMERA_SYNC_MODES, export_params, robot_params
from swarm_formation.recording import launch as recording
from swarm_formation.recording.recorder import COMPLETE_MAX_S

RESULTS_WAIT_S = 10.0  # wall s the launcher waits for the world's results once it has ended
RESULTS_AFTER_EXIT_S = 3.0  # ... and at most this long after its process is gone (a loaded host is slow)

PROCESS_MODES = ("node", "robot", "cores", "swarm")
# One process per core, the robots spread over them: each process pays the imports and the compiled loops
# once, and the robots' work still spreads over the cores (docs/ROS.md, "Processes", has the measurement).
DEFAULT_PROCESSES = "cores"


def robot_processes(robots: tuple[int, ...], camera: bool, mode: str) -> list[tuple[str, list[tuple[str, int]]]]:
    """The robot-side processes of a run: (process name, [(node kind, robot id), ...]) for ``--processes``."""
    nodes = {rid: [("depth_estimator", rid)] * camera + [("controller", rid)] for rid in robots}
    if mode == "node":
        return [(f"robot{rid}/{kind}", [(kind, rid)]) for rid in robots for kind, _ in nodes[rid]]
    if mode == "robot":
        return [(f"robot{rid}", nodes[rid]) for rid in robots]
    if mode == "cores":  # robot k in process k mod n: the first frames of a lock-step frame go to different cores
        n = min(len(robots), os.cpu_count() or 1)
        groups = [robots[j::n] for j in range(n)]
        return [("robots" + "+".join(map(str, g)), [x for rid in g for x in nodes[rid]]) for g in groups]
    return [("robots", [n for rid in robots for n in nodes[rid]])] if robots else []


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="run_swarm.py", description="Run a swarm scenario as a ROS 2 system.")
    p.add_argument("--config", help=f"scenario YAML (default: the package's config/{DEFAULT_SCENARIO})")
    p.add_argument("--realtime", action="store_true", help="wall-clock time instead of lock-step sim time")
    p.add_argument("--realtime-factor", type=float, default=1.0, metavar="F",
                   help="with --realtime: sim seconds per wall second (default: %(default)s)")
    p.add_argument("--camera-sync", choices=CAMERA_SYNC_MODES, default=CAMERA_SYNC_MODES[0],
                   help="with --realtime: robot n's camera captures n/M of a frame period after robot 1's "
                        "(staggered, as unsynchronised cameras do) or all at the frame instants (default: "
                        "%(default)s)")
    p.add_argument("--duration", type=float, help="override timing.duration_s (s)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--out", help="output directory (default: runs/<scenario>-<time>)")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: a free random one)")
    p.add_argument("--frame-timeout", type=float, default=60.0, metavar="S",
                   help="lock-step: fail when a frame is not answered within S wall seconds (0: wait forever; "
                        "default: %(default)s)")
    p.add_argument("--robots", help="comma-separated robot ids whose nodes to start here, or 'none' (the world "
                                    "only; default: all)")
    p.add_argument("--no-world", action="store_true",
                   help="start no world (nor recorder): the robots' nodes only, for a world on another host; ends "
                        "when that world's summary arrives")
    p.add_argument("--peers", metavar="IP,IP",
                   help="run across hosts: discovery on the subnet and these hosts (ROS_STATIC_PEERS), UDP only "
                        "(config/fastdds_udp_profile.xml: no shared memory); default: localhost only")
    p.add_argument("--processes", choices=PROCESS_MODES, default=DEFAULT_PROCESSES,
                   help="robot nodes per process: node (one process per node), robot (a robot's nodes in one), "
                        "cores (the robots spread over one process per core), swarm (every robot's nodes in one); "
                        "the world is always its own (default: %(default)s)")
    p.add_argument("--cmd-vel-stamped", action="store_true",
                   help="controllers publish geometry_msgs/TwistStamped on cmd_vel (as ros2_control bases take)")
    p.add_argument("--export-params", metavar="DIR",
                   help="write robot<i>.yaml params files for real robots into DIR and exit")
    recording.add_arguments(p)
    return p


def parse_robots(text: str | None, ids: tuple[int, ...]) -> tuple[int, ...]:
    if text is None:
        return ids
    if text.strip() == "none":
        return ()
    try:
        wanted = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise LaunchArgumentError(f"--robots: expected comma-separated robot ids, got {text!r}") from None
    unknown = sorted(set(wanted) - set(ids))
    if unknown:
        raise LaunchArgumentError(f"--robots: unknown robot ids {unknown} (robots: {list(ids)})")
    return tuple(i for i in ids if i in wanted)


def parse_peers(text: str | None) -> tuple[str, ...] | None:
    """``--peers``: IPv4 addresses (None: localhost only)."""
    if text is None:
        return None
    import ipaddress

    peers = tuple(x.strip() for x in text.split(",") if x.strip())
    try:
        for x in peers:
            ipaddress.IPv4Address(x)
    except ValueError:
        raise LaunchArgumentError(f"--peers: expected comma-separated IPv4 addresses, got {text!r}") from None
    if not peers:
        raise LaunchArgumentError("--peers: no address given")
    return peers


class Console:
    """Prefixed log lines and one progress line that stays at the bottom."""

    def __init__(self, stream=sys.stdout) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.lock = threading.Lock()
        self.progress = ""
        self.last_plain = 0.0

    def line(self, text: str) -> None:
        with self.lock:
            if self.tty and self.progress:
                self.stream.write("\r\033[K")
            self.stream.write(text + "\n")
            if self.tty and self.progress:
                self.stream.write(self.progress)
            self.stream.flush()

    def set_progress(self, text: str) -> None:
        with self.lock:
            self.progress = text
            if self.tty:
                self.stream.write("\r\033[K" + text)
                self.stream.flush()
            elif time.monotonic() - self.last_plain > 5.0:
                self.stream.write(text + "\n")
                self.stream.flush()
                self.last_plain = time.monotonic()

    def end_progress(self) -> None:
        with self.lock:
            if self.tty and self.progress:
                self.stream.write("\n")
                self.stream.flush()
            self.progress = ""


def progress_text(st: dict) -> str:
    if not st.get("matched", True):
        waiting = st.get("waiting", [])
        more = " ..." if len(waiting) > 3 else ""
        return f"starting: waiting for {len(waiting)} endpoints ({', '.join(waiting[:3])}{more})"
    return (f"t = {st['t']:6.2f} / {st['duration']:g} s   {st['rtf']:5.1f} x real time   "
            f"goal distance {st['goal_distance_m']:.3f} m   worst formation error {st['formation_error_m']:.3f} m"
            + (f"   collisions {st['collisions']}" if st.get("collisions") else ""))


def write_params(sc, out: Path, robot_ids, *, lockstep: bool, cmd_vel_stamped: bool = False) -> dict[str, Path]:
    """Params files of this run: robot<i>.yaml (sim time on in real time; lock-step nodes read no clock, the
    stamps carry t_k)."""
    pdir = out / "params"
    pdir.mkdir(parents=True, exist_ok=True)
    files = {}
    for rid in robot_ids:
        p = robot_params(sc, rid, lockstep=lockstep, cmd_vel_stamped=cmd_vel_stamped)
        doc = {f"/robot{rid}/{node}": {"ros__parameters": {**values, "use_sim_time": not lockstep}}
               for node, values in p.items()}
        path = pdir / f"robot{rid}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        files[f"robot{rid}"] = path
    return files


@dataclass(frozen=True)
class Plan:
    """A launch's arguments, checked: the scenario, the robots started here, the peers."""

    sc: Scenario
    robots: tuple[int, ...]
    peers: tuple[str, ...] | None


def check_arguments(args: argparse.Namespace) -> Plan:
    """Every check of the launcher's arguments, in one place; raises :class:`LaunchArgumentError`."""
    try:
        config = args.config or config_path(DEFAULT_SCENARIO)
        sc = scenario_with_overrides(load_scenario(config), duration_s=args.duration, seed=args.seed)
    except (ScenarioError, ResourceError) as exc:
        raise LaunchArgumentError(str(exc)) from None
    plan = Plan(sc=sc, robots=parse_robots(args.robots, sc.robot_ids), peers=parse_peers(args.peers))
    if args.export_params:
        return plan  # writes files and exits: the run's options do not apply
    if not (math.isfinite(args.frame_timeout) and args.frame_timeout >= 0):
        raise LaunchArgumentError(f"--frame-timeout must be >= 0 s, got {args.frame_timeout}")
    if args.no_world and not plan.robots:
        raise LaunchArgumentError("--no-world with --robots none starts nothing")
    if args.no_world and (args.video or args.live):
        raise LaunchArgumentError("--video and --live go with the world's host, not --no-world")
    if args.video and args.no_record:
        raise LaunchArgumentError("--video draws the run from its bag: it does not go with --no-record")
    live_error = recording.check_live(args)
    if live_error:
        raise LaunchArgumentError(live_error)
    if not (math.isfinite(args.realtime_factor) and args.realtime_factor > 0):
        raise LaunchArgumentError(f"--realtime-factor must be > 0, got {args.realtime_factor}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise LaunchArgumentError(f"--domain-id must be 0..232, got {args.domain_id}")
    try:  # the data files every run needs, before anything starts
        fastdds_profile()
        if not args.no_record:
            recording.recorder_profile()
    except ResourceError as exc:
        raise LaunchArgumentError(str(exc)) from None
    return plan


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        plan = check_arguments(args)
    except LaunchArgumentError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.export_params:
        for path in export_params(plan.sc, args.export_params, robot_ids=plan.robots,
                                  cmd_vel_stamped=args.cmd_vel_stamped):
            print(f"wrote {path}")
        return 0
    run = Run(plan, args)
    code = run.execute()
    if run.bag is not None:
        recording.finish(run.bag, run.out, run.console.line, analysis=not args.no_analysis, video=args.video)
    return code


class Run:
    """One launch: processes, progress, outcome."""

    def __init__(self, plan: Plan, args: argparse.Namespace) -> None:
        sc = self.sc = plan.sc
        self.args = args
        self.robots = plan.robots
        self.lockstep = not args.realtime
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{stamp}"
        self.domain = args.domain_id if args.domain_id is not None else free_domain_id(np.random.default_rng())
        self.console = Console()
        self.children: list[Child] = []
        self.stop_reason: str | None = None
        self.stop_code = 0
        self.status: dict | None = None
        self.t0 = time.monotonic()
        self.startup_s: float | None = None
        # CPU seconds of every process when all nodes matched and when the world said done:
        # their difference is what the run itself cost, per process (launcher.json, bench_ros.py).
        self.cpu_at: dict[str, dict[str, float | None]] = {}
        self.results = WorldResults()
        self.bag: Path | None = None  # the recorder's bag (None: not recording)
        self.live: Child | None = None  # the live view (--live): not one of the run's nodes, its end ends nothing
        self.node = None  # the launcher's own ROS node: the world's status and results
        self.peers = plan.peers
        self.world: Child | None = None  # None with --no-world (the world runs on another host)

    def on_signal(self, signum, _frame) -> None:
        name = signal.Signals(signum).name
        if self.stop_reason is None:
            self.stop_reason = f"interrupted by {name}"
            self.stop_code = 128 + signum

    def spawn(self, name: str, module: str, ros_args: list[str], env: dict[str, str], batch: bool = False) -> None:
        log = self.out / "logs" / (name.replace("/", "_") + ".log")
        self.children.append(Child(name, node_argv(module, ros_args), env, log, self.console.line, batch=batch))

    def execute(self) -> int:
        sc, out = self.sc, self.out
        (out / "logs").mkdir(parents=True, exist_ok=True)
        for stale in ("summary.json", "world_stats.json"):
            (out / stale).unlink(missing_ok=True)
        for line in vision_report(sc):
            self.console.line(f"[vision] {line}")
        stale = clean_stale_shm()
        if stale:
            self.console.line(f"[launcher] removed {stale} stale Fast DDS shared-memory files from /dev/shm "
                              "(left by killed DDS processes)")
        mode = "lock-step (sim time)" if self.lockstep else "real time"
        self.console.line(f"[launcher] scenario {sc.name} ({sc.path}), {len(sc.robots)} robots, {mode}, "
                          f"ROS_DOMAIN_ID {self.domain}, output {out}")
        others = [r for r in sc.robot_ids if r not in self.robots]
        if others:
            self.console.line(f"[launcher] robots {others} run elsewhere (same domain); the world waits for them. "
                              f"Their params: run_swarm.py --export-params DIR")
        if self.peers:
            self.console.line(f"[launcher] across hosts: discovery on the subnet and {', '.join(self.peers)}, "
                              "UDP only (no shared memory)")
        env = ros_env(self.domain, peers=self.peers)
        os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                               "RMW_IMPLEMENTATION", "ROS_STATIC_PEERS",
                                               "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env})
        old = {s: signal.signal(s, self.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            return self._run(env)
        finally:
            stop_all(self.children + ([self.live] if self.live else []))
            self._close_node()
            for s, h in old.items():
                signal.signal(s, h)

    def _run(self, env: dict[str, str]) -> int:
        sc, out = self.sc, self.out
        files = write_params(sc, out, self.robots, lockstep=self.lockstep, cmd_vel_stamped=self.args.cmd_vel_stamped)
        world_params = {"/world": {"ros__parameters": {
            "scenario": str(Path(sc.path).resolve()), "lockstep": self.lockstep,
            "duration_s": float(sc.timing.duration_s), "seed": int(sc.seed),
            "frame_timeout_s": float(self.args.frame_timeout), "realtime_factor": float(self.args.realtime_factor),
            "camera_sync": self.args.camera_sync,
            # With a recorder, frame 0 waits until it has matched every publisher.
            "wait_for_recorder": not self.args.no_record,
            "wait_for_launcher": True,
            "record_images": not self.args.no_record and self.args.record_images}}}
        (out / "params" / "world.yaml").write_text(yaml.safe_dump(world_params), encoding="utf-8")
        # The launcher's readers exist before the world: it waits for every reader of its results.
        self._open_node()
        recorder = None
        if not self.args.no_record and not self.args.no_world:  # frame 0 waits for the recorder's match
            rec = recording.recorder_launch(out, sc, record_images=self.args.record_images, lockstep=self.lockstep)
            # Across hosts every process keeps the run's UDP-only profile (no shared memory anywhere).
            recorder = Child("recorder", rec.argv, {**env, **rec.env} if not self.peers else env,
                             out / "logs" / "recorder.log", self.console.line, batch=self.lockstep)
            self.bag = rec.bag
        if self.args.live:  # before the world: its readers are matched before frame 0, like the recorder's
            self.live = Child("live", recording.live_launch(out, sc, self.args.live_port), env,
                              out / "logs" / "live.log", self.console.line)
        if not self.args.no_world:
            self.spawn("world", "world", ["-r", "__node:=world", "--params-file",
                                          str(out / "params" / "world.yaml")], env)
            self.world = self.children[0]
        camera = sc.sensing.mode == SensingMode.CAMERA
        for name, nodes in robot_processes(self.robots, camera, self.args.processes):
            if len(nodes) == 1 and self.args.processes == "node":
                (kind, rid), = nodes
                self.spawn(name, kind, ["-r", f"__node:={kind}", "-r", f"__ns:=/robot{rid}",
                                        "--params-file", str(files[f"robot{rid}"])], env, batch=self.lockstep)
            else:
                log = self.out / "logs" / (name.replace("/", "_") + ".log")
                argv = host_argv([(kind, f"/robot{rid}", files[f"robot{rid}"]) for kind, rid in nodes])
                # Lock-step only: in real time a robot woken by its frame should answer at once.
                self.children.append(Child(name, argv, env, log, self.console.line, batch=self.lockstep))
        self.children += [recorder] if recorder else []  # after the world: children[0] stays the world
        if not self.children:
            return self._fail("nothing to start", 2)
        self.console.line(f"[launcher] started {len(self.children)} processes: "
                          + ", ".join(f"{c.name} ({c.pid})" for c in self.children))
        code = self._watch()
        self.console.end_progress()
        return code

    def _open_node(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from swarm_formation.nodes.common import endpoint_qos, message_class

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("swarm_launcher", context=self.ctx, enable_rosout=False,
                                 start_parameter_services=False)
        handlers = {contract.STATUS: self.on_status,
                    contract.SUMMARY: lambda m: self.results.take_summary(m.data),
                    contract.WORLD_STATS: lambda m: self.results.take_stats(m.data),
                    contract.TRAJECTORY: self.results.take_trajectory}
        for name, handler in handlers.items():
            node.create_subscription(message_class(contract.topic(name).msgtype), name, handler,
                                     endpoint_qos(name, contract.LAUNCHER, self.lockstep, publisher=False))
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(node)
        self.node = node

    def _close_node(self) -> None:
        import rclpy

        if self.node is not None:
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.ctx)
            self.node = None

    def _watch(self) -> int:
        world = self.world
        try:
            while self.stop_reason is None:
                self.executor.spin_once(timeout_sec=0.1)
                if world is None:  # --no-world: the run is over when the remote world's summary is here
                    if self.results.summary is not None:
                        return self._finish()
                code = None if world is None else world.poll()
                if code is not None:
                    world.thread.join(timeout=2.0)
                    if code == contract.EXIT_STALLED:
                        return self._fail("world gave up: a frame went unanswered (the world's log names the "
                                          "robot)", 1)
                    if code != 0:
                        return self._fail(f"node died: world (exit code {code})", 1)
                    return self._finish()
                for c in self.children[0 if world is None else 1:]:
                    rc = c.poll()
                    if rc is not None:
                        return self._fail(f"node died: {c.name} (exit code {rc})", 1)
                if self.live is not None and self.live.poll() is not None:
                    self.console.line(f"[launcher] live view exited (exit code {self.live.poll()}); the run goes on")
                    self.live = None
            return self._fail(self.stop_reason, self.stop_code)
        finally:
            self._close_node()

    def _collect_results(self, stop_world: bool) -> None:
        """Take the world's results (it publishes them as it ends; with ``stop_world``, once stopped)."""
        world = self.world
        if world is None and stop_world:  # --no-world and a failure here: nothing more will come
            write_results(self.out, self.sc.robot_ids, self.results)
            return
        if stop_world and world.poll() is None:
            world.signal_group(signal.SIGINT)
        deadline = time.monotonic() + RESULTS_WAIT_S
        gone_since = None
        while not self.results.complete() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if world is not None and world.poll() is not None:  # what it sent before exiting is here or arriving
                gone_since = gone_since or time.monotonic()
                if time.monotonic() - gone_since > RESULTS_AFTER_EXIT_S:
                    break
        if stop_world:
            stop_all([world])
        write_results(self.out, self.sc.robot_ids, self.results)

    def on_status(self, msg) -> None:
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        self.status = st
        if st.get("matched") and self.startup_s is None:
            self.startup_s = time.monotonic() - self.t0
            self.cpu_at["matched"] = self._cpu()
            if self.bag is not None and not self.args.no_analysis:
                recording.preload_analysis()
        if st.get("done") and "done" not in self.cpu_at and "matched" in self.cpu_at:
            self.cpu_at["done"] = self._cpu()
        self.console.set_progress(progress_text(st))

    def _cpu(self) -> dict[str, float | None]:
        return {c.name: cpu_seconds(c.pid) for c in self.children}

    def run_cpu_s(self) -> dict[str, float] | None:
        """CPU seconds each process spent between all nodes matched and the world's end (None: not both seen)."""
        if "done" not in self.cpu_at:
            return None
        a, b = self.cpu_at["matched"], self.cpu_at["done"]
        return {n: round(b[n] - a[n], 3) for n in b if a.get(n) is not None and b[n] is not None}

    def _fail(self, reason: str, code: int) -> int:
        self.console.end_progress()
        self.console.line(f"[launcher] FAILED: {reason}; stopping all nodes")
        # The world first: stopped, it publishes what it has, which the recorder and the launcher take.
        self._collect_results(stop_world=True)
        stop_all(self.children)
        self._write_launcher_json(reason, code)
        return code

    def _finish(self) -> int:
        self.console.end_progress()
        self._collect_results(stop_world=False)
        # The recorder first, while the robots' nodes still run: a writer of theirs that matched
        # it late hands over its history only now, and a recorder behind the run writes its queue
        # (recorder.py: COMPLETE_WAIT_S without progress, COMPLETE_MAX_S in all).
        recorder = [c for c in self.children if c.name == "recorder"]
        stop_all(recorder, grace_s=(COMPLETE_MAX_S + 2.0, STOP_GRACE_S[1]))
        stop_all(self.children)
        path = self.out / "summary.json"
        if self.results.summary is None:
            return self._fail(f"the world ended without publishing its summary ({contract.SUMMARY})", 1)
        s = self.results.summary
        failed = estimator_failures(self.out / "logs")
        if failed:  # the estimator nodes' last guard fired: the summary and its verdict say on how many frames
            s["estimator_failures"] = failed
            s["verdict"] = run_verdict(s)
            path.write_text(json.dumps(s, indent=2) + "\n")
            total = sum(sum(by_type.values()) for by_type in failed.values())
            where = "; ".join(f"{k}: " + ", ".join(f"{t} {n}" for t, n in v.items()) for k, v in failed.items())
            self.console.line(f"[launcher] WARNING: the estimator raised on {total} frames ({where}); those "
                              "frames were answered with no detections (the nodes' logs name the error)")
        errs = s["distance_error_m"]
        fe = s["final_position_error_m"] or {}
        self.console.line(f"[launcher] sim time {s['sim_time_s']:.2f} s in {s['wall_time_s']:.1f} s wall "
                          f"({s['real_time_factor']:.1f} x real time); goal reached: {s['reached_goal']}; "
                          f"final position error {fe.get('max', float('nan')):.4f} m; worst distance error "
                          f"{max(e['max'] for e in errs.values()):.4f} m; collisions {s['collisions']}")
        self.console.line(f"[launcher] summary: {path}")
        verdict = run_verdict(s)
        reasons, code = verdict["reasons"], verdict["exit_code"]
        self._write_launcher_json("; ".join(reasons) or "ok", code)
        if reasons:
            self.console.line(f"[launcher] FAILED: {'; '.join(reasons)}")
        return code

    def _write_launcher_json(self, outcome: str, code: int) -> None:
        info = {"outcome": outcome, "exit_code": code, "domain_id": self.domain, "startup_s": self.startup_s,
                "run_cpu_s": self.run_cpu_s(),
                "processes": {c.name: {"pid": c.pid, "exit_code": c.poll(), "log": str(c.log_path)}
                              for c in self.children}}
        (self.out / "launcher.json").write_text(json.dumps(info, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(main())
