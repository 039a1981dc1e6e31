"""The ground-truth world: exact kinematics, the command delay, odometry, collisions, ideal sensing."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import swarm_formation.core.sim.world as world_mod
from swarm_formation.core.scenario import load_scenario
from swarm_formation.core.sim.metrics import GoalMonitor, TrajectoryLog, summarize
from swarm_formation.core.sim.world import World, integrate_pose, integrate_poses

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def fig5():
    return load_scenario(REPO / "config" / "paper_fig5.yaml")


def test_single_integrator_moves_in_the_body_frame() -> None:
    pose = np.array([1.0, 2.0, math.pi / 2])  # facing +y
    out = integrate_pose(pose, np.array([0.5, 0.2, 9.0]), 2.0, "single_integrator")
    np.testing.assert_allclose(out, [1.0 - 0.4, 2.0 + 1.0, math.pi / 2])  # wz ignored


def test_unicycle_arc_is_exact() -> None:
    # Quarter circle of radius 1: v = 1, w = 1 for pi/2 s from the origin facing +x -> (1, 1), facing +y.
    out = integrate_pose(np.zeros(3), np.array([1.0, 0.7, 1.0]), math.pi / 2, "unicycle")
    np.testing.assert_allclose(out, [1.0, 1.0, math.pi / 2], atol=1e-12)
    steps = np.zeros(3)
    for _ in range(100):
        steps = integrate_pose(steps, np.array([1.0, 0.0, 1.0]), math.pi / 200, "unicycle")
    np.testing.assert_allclose(steps, out, atol=1e-12)  # splitting the interval changes nothing


def test_world_advance_integrates_unicycles_exactly(fig5) -> None:
    # World.advance integrates with integrate_poses: a quarter circle of radius 0.5 (v = 0.25, w = 0.5)
    # over pi s in physics steps, a straight robot beside it, and one that stands still.
    sc = replace(fig5, kinematics="unicycle", timing=replace(fig5.timing, delay_s=0.0))
    w = World(sc, sensing="ideal")
    w.command(1, np.array([0.25, 0.9, 0.5]), 0.0)  # vy ignored by a unicycle
    w.command(2, np.array([0.3, 0.0, 0.0]), 0.0)
    w.advance(math.pi)
    x1, y1, _ = sc.robot(1).start
    np.testing.assert_allclose(w.poses[0], [x1 + 0.5, y1 + 0.5, math.pi / 2], atol=1e-9)
    x2, y2, _ = sc.robot(2).start
    np.testing.assert_allclose(w.poses[1], [x2 + 0.3 * math.pi, y2, 0.0], atol=1e-9)
    np.testing.assert_allclose(w.poses[3], sc.robot(4).start, atol=0)


def test_integrate_poses_matches_integrate_pose_row_by_row() -> None:
    rng = np.random.default_rng(3)
    poses = rng.uniform(-3, 3, (6, 3))
    cmds = rng.uniform(-1, 1, (6, 3))
    cmds[2, 2] = 0.0  # a straight unicycle
    cmds[4, 2] = 4.0  # a fast turn: the heading wraps past pi
    for kin in ("single_integrator", "unicycle"):
        rows = np.array([integrate_pose(p, c, 0.9, kin) for p, c in zip(poses, cmds)])
        np.testing.assert_allclose(integrate_poses(poses, cmds, 0.9, kin), rows, atol=1e-12)
    assert np.all(np.abs(integrate_poses(poses, cmds, 0.9, "unicycle")[:, 2]) <= math.pi)


def test_command_applies_after_the_delay(fig5) -> None:
    sc = replace(fig5, timing=replace(fig5.timing, delay_s=0.02))
    w = World(sc, sensing="ideal")
    w.command(1, np.array([1.0, 0.0, 0.0]), stamp_s=0.0)
    w.advance(0.02)
    np.testing.assert_allclose(w.poses[0, :2], sc.robot(1).start[:2])  # not yet moved
    w.advance(0.05)
    np.testing.assert_allclose(w.poses[0, :2], sc.robot(1).start[:2] + [0.03, 0.0], atol=1e-12)
    # A newer command replaces the old one at its own due time.
    w.command(1, np.array([0.0, -1.0, 0.0]), stamp_s=0.04)
    w.advance(0.08)
    np.testing.assert_allclose(w.poses[0, :2], sc.robot(1).start[:2] + [0.04, -0.02], atol=1e-12)


def test_odometry_starts_at_origin_in_the_start_frame(fig5) -> None:
    robots = list(fig5.robots)
    robots[0] = replace(robots[0], start=np.array([1.732, 0.0, math.pi / 2]))
    sc = replace(fig5, robots=tuple(robots), timing=replace(fig5.timing, delay_s=0.0))
    w = World(sc, sensing="ideal")
    np.testing.assert_allclose(w.odom(1), [0.0, 0.0, 0.0])
    w.command(1, np.array([0.5, 0.0, 0.0]), 0.0)
    w.advance(1.0)
    np.testing.assert_allclose(w.poses[0, :2], [1.732, 0.5], atol=1e-12)  # world: +y
    np.testing.assert_allclose(w.odom(1), [0.5, 0.0, 0.0], atol=1e-12)  # own frame: straight ahead


def test_compiled_world_step_gives_numpys_poses_and_clearances_bit_for_bit() -> None:
    """World.advance's compiled loops (numba: the poses in place, the clearances' minima) against the
    numpy path, on random poses and commands: still, straight, turning past pi, both kinematics."""
    assert world_mod._integrate_compiled is not None, "numba is not importable (an install requirement)"
    rng = np.random.default_rng(11)
    touched = 0
    for trial in range(200):
        m = int(rng.integers(1, 9))
        poses = rng.uniform(-3, 3, (m, 3))
        cmds = rng.uniform(-1, 1, (m, 3)) * rng.choice([0.0, 1.0, 5.0], (m, 1))
        cmds[rng.random(m) < 0.2, 2] = 0.0
        cmds[rng.random(m) < 0.1, 2] = 1e-10  # a unicycle's straight branch
        for kin in ("single_integrator", "unicycle"):
            moving = np.any(cmds != 0.0, axis=1)
            expect = poses.copy()
            expect[moving] = integrate_poses(poses[moving], cmds[moving], 0.01 * (1 + trial % 7), kin)
            got = poses.copy()
            world_mod._integrate_compiled(got, cmds, 0.01 * (1 + trial % 7), kin == "unicycle")
            assert got.tobytes() == expect.tobytes(), (trial, kin)
        radii = rng.uniform(0.03, 0.1, m)
        pairs = np.triu_indices(m, 1)
        obstacle_c = rng.uniform(-3, 3, (int(rng.integers(0, 4)), 2))
        obstacle_r = rng.uniform(0.05, 0.5, len(obstacle_c))
        robot_min, obstacle_min, touching = world_mod._clearances_compiled(
            poses[:, :2], pairs[0], pairs[1], radii[pairs[0]] + radii[pairs[1]], obstacle_c, obstacle_r, radii)
        d = poses[pairs[0], :2] - poses[pairs[1], :2]
        dist = np.hypot(d[:, 0], d[:, 1])
        clear = (np.hypot(*np.moveaxis(poses[:, None, :2] - obstacle_c[None], 2, 0)) - obstacle_r[None, :]
                 - radii[:, None])
        assert robot_min == (dist.min() if m > 1 else math.inf)
        assert obstacle_min == (clear.min() if clear.size else math.inf)
        assert touching == bool(np.any(dist - (radii[pairs[0]] + radii[pairs[1]]) < 0) or np.any(clear < 0))
        touched += touching
    assert touched >= 10  # the random poses put robots into one another and into obstacles often enough


def test_collisions_are_counted_once_per_contact(fig5) -> None:
    w = World(fig5, sensing="ideal")
    # Drive robot 4 into robot 2 and through it.
    d = fig5.robot(2).start[:2] - fig5.robot(4).start[:2]
    w.command(4, np.array([*(d / np.linalg.norm(d)), 0.0]), 0.0)
    w.advance(2.0)
    assert [(e.kind, e.robot_id, e.other) for e in w.collisions] == [("robot", 2, 4)]
    assert w.min_robot_distance_m < 0.01


def test_ideal_detections_respect_the_field_of_view(fig5) -> None:
    w = World(fig5, sensing="ideal")
    seen = {d.robot_id for d in w.ideal_detections(3, 0.0)}
    assert seen == {1, 2}  # camera yaw -60 deg, 90 deg field: A1 at -30 and A2 at -90 deg; A4 behind
    det = {d.robot_id: d for d in w.ideal_detections(4, 0.0)}
    assert det[3].range_m == pytest.approx(1.0, abs=1e-3)
    assert math.degrees(det[3].bearing_rad) == pytest.approx(30.0, abs=0.1)


def test_quantized_ideal_sensing_errs_within_one_pixel(fig5) -> None:
    sc = replace(fig5, sensing=replace(fig5.sensing, mode="ideal", quantize=True))
    w = World(sc)
    dets = w.ideal_detections(4, 0.0)
    assert {d.robot_id for d in dets} == {1, 2, 3}
    for d in dets:
        true = float(np.linalg.norm(sc.robot(d.robot_id).start[:2] - sc.robot(4).start[:2]))
        h = sc.camera.fy_px * 0.16 / (true - 0.065)
        bound = sc.camera.fy_px * 0.16 / (h * (h - 1))
        assert abs(d.range_m - true) <= bound
    # Rounded to whole pixels, not exact: measured 0.35 mm at 1 m, 24 mm at 1.73 m (exact without rounding).
    errors = sorted(abs(d.range_m - float(np.linalg.norm(sc.robot(d.robot_id).start[:2] - sc.robot(4).start[:2])))
                    for d in dets)
    assert errors[0] > 1e-5, errors


def test_goal_monitor_and_summary(fig5) -> None:
    from swarm_formation.core.scenario import realise_formation

    final = realise_formation(fig5)
    row = np.array([[*final[rid], 0.0] for rid in fig5.robot_ids])
    mon = GoalMonitor(fig5)
    assert not mon.update(0.0, row) and not mon.update(0.5, row)
    assert mon.update(1.0, row)
    log = TrajectoryLog(fig5.robot_ids)
    log.append(0.0, row)
    log.append(1.0, row)
    s = summarize(fig5, log, wall_time_s=0.5, reached_goal=True)
    assert s["real_time_factor"] == pytest.approx(2.0)
    assert s["final_position_error_m"]["max"] < 1e-3
    assert s["distance_error_m"]["4-2"]["max"] < 1e-3
    assert s["collisions"] == 0 and s["min_obstacle_clearance_m"] is None
    assert set(s) >= {"reached_goal", "sim_time_s", "wall_time_s", "real_time_factor", "final_position_error_m",
                      "distance_error_m", "min_robot_distance_m", "min_obstacle_clearance_m", "collisions"}
