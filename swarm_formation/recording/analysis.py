"""Analysis of a recorded run, from the bag alone: the summary every tool shares, and the paper-style plots.

    python scripts/analyze_bag.py BAG --out DIR

What is read (the topic contract, ``nodes/contract.py``): the scenario from
``/sim/scenario``; ground truth from ``/sim/ground_truth`` (times = header
stamps); each robot's range estimates from its ``detections`` (one CYLINDER
per robot seen, body-frame centre; times = header stamps = image stamps),
against the ground-truth distance at the same stamp; commanded speeds from each
``cmd_vel`` (Twist has no stamp: times = log times, i.e. receive times in sim
time). What only the world knows is taken from the world's summary stored on
``/sim/summary`` (the world publishes it as it ends): ``reached_goal``,
``wall_time_s``, ``min_robot_distance_m``, ``min_obstacle_clearance_m``,
``collision_events``, ``sensing`` (the world checks contacts at its physics
step, finer than the camera-rate ground truth). Without it (a killed run):
``reached_goal`` from the last ``/sim/status`` (``reached``) or else
``GoalMonitor`` over the samples, clearances and contacts from the samples, wall
time from the recorder's wall span. Everything else (sim time, final position errors,
distance errors) is computed from the recorded ground truth.

Outputs: ``summary.json`` (``core.sim.metrics.summarize``: the launcher's keys),
``trajectory.csv``, ``paths.png``, ``distances.png``, ``ranges.png``,
``speeds.png`` (``core.viz.plots``: the simulator's figures).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarm_formation.core.scenario import Scenario
from swarm_formation.core.sim.metrics import GoalMonitor, TrajectoryLog, sampled_contacts, summarize
from swarm_formation.core.units import NS_PER_S
from swarm_formation.nodes import contract
from swarm_formation.recording.bagio import (
    SUMMARY_TOPIC,
    WALL_SPAN_KEY,
    OpenBag,
    deserialize,
)
from swarm_formation.recording.errors import RecordingError

_CMD, _DETECTIONS = contract.topic("cmd_vel").name, contract.topic("detections").name
_ROBOT_TOPIC = re.compile(rf"^/robot(\d+)/({_CMD}|{_DETECTIONS})$")


@dataclass
class RunData:
    """What a bag says about a run; arrays in scenario robot order."""

    scenario: Scenario
    times: np.ndarray  # (N,) ground-truth stamps, s
    poses: np.ndarray  # (N, M, 3) world frame
    commands: dict[int, np.ndarray]  # robot id -> (K, 4) [t_log_s, vx, vy, wz]
    detections: dict[int, list[tuple[float, int, float]]]  # observer -> [(stamp_s, target id, range_m)]
    status: dict = field(default_factory=dict)  # the last /sim/status JSON
    world_summary: dict = field(default_factory=dict)  # /sim/summary: the world's own summary.json
    custom_data: dict = field(default_factory=dict)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z)


def _stamp_s(stamp) -> float:
    return (stamp.sec * NS_PER_S + stamp.nanosec) / 1e9


def load_run(bag: str | os.PathLike) -> RunData:
    """Read a run's scenario, ground truth, commands, detections and status from its bag."""
    with OpenBag(bag) as opened:
        return _load_run(opened)


def _load_run(bag: OpenBag) -> RunData:
    sc = bag.scenario()
    info = bag.info()
    M = len(sc.robot_ids)
    gt_t, gt_p = [], []
    commands: dict[int, list] = {rid: [] for rid in sc.robot_ids}
    detections: dict[int, list] = {rid: [] for rid in sc.robot_ids}
    status: dict = {}
    world_summary: dict = {}
    topics = [contract.GROUND_TRUTH, contract.STATUS, SUMMARY_TOPIC] + [t for t in info.topics if _ROBOT_TOPIC.match(t)]
    for m in bag.messages(topics):
        msg = deserialize(m)
        if m.topic == contract.GROUND_TRUTH:
            if len(msg.poses) != M:
                raise RecordingError(f"{bag.path}: ground truth has {len(msg.poses)} poses, the scenario {M} robots")
            gt_t.append(_stamp_s(msg.header.stamp))
            gt_p.append([[p.position.x, p.position.y, _yaw(p.orientation)] for p in msg.poses])
        elif m.topic in (contract.STATUS, SUMMARY_TOPIC):
            try:
                doc = json.loads(msg.data)
            except json.JSONDecodeError:
                continue
            if isinstance(doc, dict):
                (status if m.topic == contract.STATUS else world_summary).update(doc)
        else:
            rid, kind = _ROBOT_TOPIC.match(m.topic).groups()
            rid = int(rid)
            if rid not in commands:
                continue
            if kind == _CMD:
                tw = getattr(msg, "twist", msg)  # Twist, or TwistStamped (cmd_vel_stamped)
                commands[rid].append((m.log_time_ns / 1e9, tw.linear.x, tw.linear.y, tw.angular.z))
            else:
                for mk in msg.markers:
                    if mk.ns == "robot" and mk.action == 0:
                        detections[rid].append((_stamp_s(mk.header.stamp), int(mk.id),
                                                math.hypot(mk.pose.position.x, mk.pose.position.y)))
    if not gt_t:
        raise RecordingError(f"{bag.path}: no {contract.GROUND_TRUTH} messages: nothing to analyse")
    order = np.argsort(gt_t, kind="stable")
    times, poses = np.asarray(gt_t)[order], np.asarray(gt_p, dtype=float)[order]
    cmds = {rid: np.asarray(v, dtype=float).reshape(-1, 4) for rid, v in commands.items()}
    return RunData(sc, times, poses, cmds, detections, status, world_summary, info.custom_data)


def held_commands(run: RunData) -> np.ndarray:
    """(N, M, 3) the last command each robot had sent by each ground-truth time (zero before its first)."""
    out = np.zeros((len(run.times), len(run.scenario.robot_ids), 3))
    for n, rid in enumerate(run.scenario.robot_ids):
        c = run.commands[rid]
        if not len(c):
            continue
        k = np.searchsorted(c[:, 0], run.times + 1e-9, side="right") - 1
        ok = k >= 0
        out[ok, n] = c[k[ok], 1:]
    return out


def range_samples(run: RunData) -> dict[tuple[int, int], np.ndarray]:
    """(observer, target) -> (K, 3) [stamp s, estimated range m, true range m] (truth interpolated to the stamp)."""
    idx = {rid: n for n, rid in enumerate(run.scenario.robot_ids)}
    seen: dict[tuple[int, int], list] = {}
    for obs, dets in run.detections.items():
        for t_s, tgt, est in dets:
            if tgt in idx:
                seen.setdefault((obs, tgt), []).append((t_s, est))
    out = {}
    for (obs, tgt), rows in seen.items():  # the pair's true distance over the run once, not once per detection
        d = run.poses[:, idx[tgt], :2] - run.poses[:, idx[obs], :2]
        stamp_est = np.asarray(rows, dtype=float)
        out[obs, tgt] = np.column_stack([stamp_est, np.interp(stamp_est[:, 0], run.times, np.hypot(d[:, 0], d[:, 1]))])
    return out


def trajectory_log(run: RunData) -> TrajectoryLog:
    """The ground truth with the held commands, as the simulator logs a run."""
    log = TrajectoryLog(run.scenario.robot_ids)
    for t_s, row, cmd in zip(run.times, run.poses, held_commands(run)):
        log.append(t_s, row, cmd)
    return log


def summarize_run(run: RunData) -> dict:
    """The run's summary (``core.sim.metrics.summarize`` keys), world-reported values preferred (module docstring)."""
    sc = run.scenario
    log = trajectory_log(run)
    st = run.world_summary
    if "reached_goal" in st:
        reached = bool(st["reached_goal"])
    elif "reached" in run.status:
        reached = bool(run.status["reached"])
    else:
        monitor = GoalMonitor(sc)
        reached = any(monitor.update(t_s, row) for t_s, row in zip(run.times, run.poses))
    wall = st.get("wall_time_s")
    if wall is None:
        wall = float(run.custom_data.get(WALL_SPAN_KEY, "nan"))
    summary = summarize(sc, log, wall_time_s=float(wall) if wall is not None and math.isfinite(wall) else 0.0,
                        reached_goal=reached,
                        min_robot_distance_m=st.get("min_robot_distance_m"),
                        min_obstacle_clearance_m=st.get("min_obstacle_clearance_m") if sc.obstacles else math.inf,
                        collision_events=st["collision_events"] if "collision_events" in st
                        else sampled_contacts(sc, run.times, run.poses))
    if "sensing" in st:
        summary["sensing"] = st["sensing"]
    return summary


def analyze(bag: str | os.PathLike, out_dir: str | os.PathLike, plots: bool = True) -> dict:
    """Write summary.json, trajectory.csv and the four figures of a bag into ``out_dir``; returns the summary."""
    from swarm_formation.core.viz import plots as P

    run = load_run(bag)
    summary = summarize_run(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "summary.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
    log = trajectory_log(run)
    log.save_csv(str(out / "trajectory.csv"))
    if plots:
        sc = run.scenario
        P.plot_paths(sc, run.times, run.poses, str(out / "paths.png"))
        P.plot_distances(sc, run.times, run.poses, str(out / "distances.png"))
        P.plot_speeds(sc, run.times, log.arrays()[2], str(out / "speeds.png"))
        samples = range_samples(run)
        if samples:
            P.plot_ranges(sc, samples, str(out / "ranges.png"))
    return summary
