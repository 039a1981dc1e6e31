"""Tests of the renderer and the depth estimator, alone and in round trips."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from swarm_formation.core.errors import CameraError
from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.detections import OBSTACLE, ROBOT
from swarm_formation.core.perception.estimator import DepthEstimator, MarkerModel
from swarm_formation.core.perception.renderer import FLOOR_BGR, WALL_BGR, Renderer
from swarm_formation.core.scenario import load_scenario, one_pixel_range_error, vision_limits

CONFIG = Path(__file__).resolve().parents[3] / "config"
SCENARIO = load_scenario(CONFIG / "paper_fig5.yaml")
H, R, HC = 0.16, 0.065, 0.08  # marker height, robot radius, camera height (m), as in paper_fig5
RED, GREEN, BLUE = (30, 30, 230), (30, 200, 30), (240, 80, 40)
OBSTACLE_BGR, OBSTACLE_H = (40, 40, 40), 0.3
D_BARREL = (-0.25, 0.08, 0.001, -0.001, 0.0)


def _camera(distortion: tuple[float, ...] | None = None) -> PinholeCamera:
    return PinholeCamera(512, 492, SCENARIO.camera.K, distortion)


def _pipeline(camera: PinholeCamera, obstacles: list | None = None) -> tuple[Renderer, DepthEstimator]:
    robots = [(1, R, H, RED), (2, R, H, GREEN), (3, R, H, BLUE)]
    ren = Renderer(camera, HC, robots, obstacles or [], OBSTACLE_H, OBSTACLE_BGR)
    est = DepthEstimator(camera, HC, [MarkerModel(i, c, H, R) for i, _, _, c in robots], OBSTACLE_BGR, OBSTACLE_H)
    return ren, est


def _polar(range_m: float, bearing: float) -> np.ndarray:
    return np.array([range_m * math.cos(bearing), range_m * math.sin(bearing)])


def _scene(*robot_xy: np.ndarray) -> np.ndarray:
    """Robot rows for a renderer of three robots: the camera's own robot 1 at the origin."""
    far = [np.array([-50.0, 50.0 + k]) for k in range(2)]  # behind the camera: not in view
    return np.array([np.zeros(2), *robot_xy, *far[:2 - len(robot_xy)]])


def _bound(camera: PinholeCamera, range_m: float, bearing: float) -> float:
    """Eq. (11) at the image height of a robot whose centre is at this range and bearing."""
    h = camera.fy * H / ((range_m - R) * math.cos(bearing))
    return one_pixel_range_error(camera.fy, H, h)


def _sweep() -> list[tuple[float, float]]:
    """(range, bearing) over the feasible interval (vision_limits) and the field of view."""
    cam = _camera()
    z_min, z_max = cam.fy * H / cam.height, SCENARIO.camera.range_tolerance * cam.fy * H
    assert z_min == pytest.approx(min(lim.min_distance_m for lim in vision_limits(SCENARIO)))
    return [(z / math.cos(b) + R, b) for z in np.linspace(1.05 * z_min, z_max, 8)
            for b in np.linspace(-0.6, 0.6, 7)]


def _by_id(dets: list, robot_id: int):
    hits = [d for d in dets if d.kind == ROBOT and d.robot_id == robot_id]
    assert len(hits) <= 1
    return hits[0] if hits else None


# ------------------------------------------------------------------ hand-worked pixels


def _card(top: int, bottom: int, left: int, right: int, color=RED) -> np.ndarray:
    """A plain image with one flat coloured rectangle of rows top..bottom, columns left..right."""
    img = np.empty((492, 512, 3), np.uint8)
    img[:246], img[246:] = WALL_BGR, FLOOR_BGR
    img[top:bottom + 1, left:right + 1] = color
    return img


def test_depth_and_bearing_from_pixels_on_axis() -> None:
    cam = _camera()
    _, est = _pipeline(cam)
    # fy = 1840 / 5.6 px; a 0.16 m marker at 1 m is 52.57 px tall: rows 219..272 hold 54 px, 27 above
    # and 27 below the horizon cy = 245.5, as a level camera at half the marker's height sees it;
    # 32 px wide, as a 65 mm robot at that range (2 fx tan asin(r / range) = 32.07 px).
    dets = est.estimate(_card(219, 272, 240, 271))
    (d,) = dets
    # Sides at 239.5 and 271.5 are symmetric about cx = 255.5: bearing 0.
    assert d.robot_id == 1 and d.bearing_rad == pytest.approx(0.0, abs=1e-9)
    # The bottom is measured again over 17 columns (BLOCK_SPAN either side) and taken for a cylinder's,
    # whose near side recedes off the centre: kappa times the mean squared column offset, 24, is added
    # back. The card's bottom is flat, so it comes out that much lower.
    assert d.range_m == pytest.approx(cam.fy * H / (54.0 + 24.0 * _kappa(cam, 0.0)) + R, abs=1e-6)


def _kappa(cam: PinholeCamera, bearing: float) -> float:
    """The curvature the estimator gives a robot's bottom edge: rows per column squared."""
    return cam.fy * HC * math.cos(bearing) ** 3 / (2.0 * R * cam.fx ** 2)


def test_depth_and_bearing_from_pixels_off_axis_with_half_covered_row() -> None:
    cam = _camera()
    _, est = _pipeline(cam)
    # 37 px wide, as a 65 mm robot there (sides drawn back from the detection at 383.59 and 420.75).
    img = _card(220, 272, 384, 420)
    img[219, 384:421] = np.rint(0.5 * np.array(RED) + 0.5 * np.array(WALL_BGR))  # half a pixel more
    (d,) = est.estimate(img)
    left, right = 383.5 - cam.cx, 420.5 - cam.cx  # pixels right of the centre: negative bearings
    bearing = -0.5 * (math.atan(left / cam.fx) + math.atan(right / cam.fx))
    assert d.bearing_rad == pytest.approx(bearing, abs=1e-4)
    near = cam.fy * H / (53.5 + 24.0 * _kappa(cam, bearing)) / math.cos(bearing)  # the near side's (above)
    assert d.range_m == pytest.approx(near + R, abs=2e-4)


def test_jpeg_barely_moves_a_bottom_edge_at_any_phase_of_its_block() -> None:
    """JPEG keeps colour coarse: a green marker's bottom over the floor, measured on colour in a window
    of a few pixels, moved with its phase in the 8-row block (up to 0.24 of eq. (11) in this sweep).
    Measured again in whole blocks (DepthEstimator._block_bottoms), the round trip at quality 80, 4:2:2,
    moves the range by at most 0.08 of eq. (11): the card's bottom at each of 8 rows of its block, each
    with 8 fractions of a pixel more, against the same card raw."""
    cam = _camera()
    _, est = _pipeline(cam)
    jpeg = [cv2.IMWRITE_JPEG_QUALITY, 80, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422]
    worst = 0.0
    for shift in range(-4, 4):
        for frac in np.linspace(0.0, 0.875, 8):
            bottom = 272 + shift
            img = _card(219 + shift, bottom, 240, 271, color=GREEN)
            img[bottom + 1, 240:272] = np.rint(frac * np.array(GREEN) + (1.0 - frac) * np.array(FLOOR_BGR))
            (raw,) = est.estimate(img)
            (got,) = est.estimate(cv2.imdecode(cv2.imencode(".jpg", img, jpeg)[1], cv2.IMREAD_COLOR))
            h = cam.fy * H / (raw.range_m - R)
            worst = max(worst, abs(got.range_m - raw.range_m) / one_pixel_range_error(cam.fy, H, h))
    assert worst <= 0.11


@pytest.mark.parametrize("gap", [0, 1, 2, 3, 4])
def test_two_objects_a_few_pixels_apart(gap: int) -> None:
    cam = _camera()
    _, est = _pipeline(cam)
    def alone(img: np.ndarray, kind: str):
        (d,) = est.estimate(img)
        assert d.kind == kind
        return d

    # 31 px wide, as a 65 mm robot at 1.062 m, 7.0 deg (drawn back: sides at 207.97 and 239.81)
    robot = alone(_card(220, 272, 209, 239), ROBOT)
    # An obstacle a few pixels to its right, nearer than the robot: 90.5 px above and 33 px below
    # the horizon, as a level camera at 0.08 m sees a 0.3 m obstacle 0.8 m away.
    obstacle = alone(_card(156, 278, 240 + gap, 289 + gap, OBSTACLE_BGR), OBSTACLE)
    img = _card(220, 272, 209, 239)
    img[156:279, 240 + gap:290 + gap] = OBSTACLE_BGR
    dets = est.estimate(img)
    # The nearer obstacle is measured as it is alone (0.888-0.891 m measured, 1 mm apart over the gaps).
    (obs,) = [d for d in dets if d.kind == OBSTACLE]
    assert obs.range_m == pytest.approx(obstacle.range_m, abs=5e-3)
    assert obs.bearing_rad == pytest.approx(obstacle.bearing_rad, abs=math.radians(0.2))
    robots = [d for d in dets if d.kind == ROBOT]
    if gap >= 2:  # both sides free: the robot as it is alone
        (r,) = robots
        assert r.robot_id == 1
        assert r.range_m == pytest.approx(robot.range_m, abs=1e-6)
        assert r.bearing_rad == pytest.approx(robot.bearing_rad, abs=1e-6)
    else:  # its right side touches the nearer obstacle: dropped, or ranged from its free side within a pixel
        assert all(abs(r.range_m - robot.range_m) <= _bound(cam, robot.range_m, robot.bearing_rad) for r in robots)


def test_runs_apart_with_a_sliver_between_do_not_crash() -> None:
    # An obstacle and a robot 4 px apart, a 2 px sliver of another object's colour between them:
    # neither side is free and they do not touch. Fig. 6 with unicycles met this at 14.6 s and
    # raised KeyError 'C' (a side made free by the occlusion pass had no centre fit).
    cam = _camera()
    _, est = _pipeline(cam)
    img = _card(200, 300, 200, 241, OBSTACLE_BGR)
    img[220:273, 242:244] = GREEN
    img[220:273, 245:285] = RED
    dets = est.estimate(img)
    # The obstacle (right side hidden) is dropped; the card is no cylinder, so the robot placed from
    # its free side may be too; the sliver is no object.
    assert all(d.kind == ROBOT and d.robot_id == 1 for d in dets)


@pytest.mark.parametrize("distance_m", [1.8, 2.2, 2.5, 2.55, 2.6, 2.65, 2.7, 2.8, 3.0, 4.0])
@pytest.mark.parametrize("radius_m", [0.1, 0.15, 0.2])
def test_marker_edge_next_to_a_farther_taller_edge(distance_m: float, radius_m: float) -> None:
    # A robot 1 m ahead, an obstacle (0.3 m tall) behind it: near 2.6 m the obstacle's top edge
    # lies within 2 px of the marker's in the image. The marker's coverage was measured against
    # the wall beyond the obstacle's strip: 13 mm short at 2.6 m, 25 mm at 2.5 m (eq. (11) 16 mm),
    # and for the widest obstacle, whose 2 px slivers flank the robot, the robot was dropped.
    cam = _camera()
    ren, est = _pipeline(cam, [(np.array([distance_m, 0.0]), radius_m)])
    d = _by_id(est.estimate(ren.render(np.zeros(2), 0.0, _scene(_polar(1.0, 0.0)), 0)), 2)
    assert d is not None
    assert abs(d.range_m - 1.0) <= 0.05 * _bound(cam, 1.0, 0.0)


def test_fig6_start_ranges_as_fig5() -> None:
    # At t = 0 A4 sees A1 with obstacle 0 behind it in Fig. 6 and with nothing behind it in Fig. 5:
    # the same poses must give the same range (it was 1.6728 m against 1.7324 m).
    from swarm_formation.core.sim.world import World

    ranges = []
    for n in (5, 6):
        sc = load_scenario(CONFIG / f"paper_fig{n}.yaml")
        world = World(sc)
        d = _by_id(DepthEstimator.from_scenario(sc).estimate(world.render(4), world.camera_yaw_body(4)), 1)
        ranges.append(d.range_m)
    true = float(np.hypot(1.732, 0.0))
    assert ranges[1] == pytest.approx(ranges[0], abs=1e-3)
    assert abs(ranges[1] - true) <= 0.05 * _bound(_camera(), true, 0.0)


def test_camera_yaw_rotates_into_the_body_frame() -> None:
    cam = _camera()
    ren, est = _pipeline(cam)
    yaw = 0.7
    img = ren.render(np.zeros(2), yaw, _scene(_polar(0.8, yaw + 0.2)), exclude_index=0)
    d = _by_id(est.estimate(img, camera_yaw_body_rad=yaw, stamp_s=3.5), 2)
    assert d.stamp_s == 3.5 and d.radius_m == R
    np.testing.assert_allclose(d.p_body, _polar(0.8, yaw + 0.2), atol=1e-3)


# ------------------------------------------------------------------ round trips


# Per (distortion, noise std): the round trip's range error (eq. (11)) and bearing error (px) allowed.
ROUND_TRIP_TOLERANCE = {(False, 0.0): (0.04, 0.03), (True, 0.0): (0.18, 0.18), (False, 2.0): (0.11, 0.06),
                        (True, 2.0): (0.21, 0.21)}


@pytest.mark.parametrize(("distortion", "noise_std"), [(None, 0.0), (D_BARREL, 0.0), (None, 2.0), (D_BARREL, 2.0)])
@pytest.mark.slow
def test_round_trip_range_within_eq11_bound(distortion, noise_std: float) -> None:
    """A robot over the feasible interval and the field of view, rendered and estimated.

    ROUND_TRIP_TOLERANCE is about 1.3 times the worst errors measured over this sweep: of range, 0.030
    of eq. (11) for the ideal camera, 0.135 with barrel distortion, 0.083 with noise std 2, 0.160 with
    both; of bearing, 0.023, 0.136, 0.044 and 0.158 px. The margin covers a change of noise draw,
    not a change of method: an estimator a fifth of a pixel off anywhere fails.
    """
    cam = _camera(distortion)
    ren, est = _pipeline(cam)
    rng = np.random.default_rng(7)
    tolerance, bearing_px = ROUND_TRIP_TOLERANCE[distortion is not None, noise_std]
    seen = 0
    for range_m, bearing in _sweep():
        img = ren.render(np.zeros(2), 0.0, _scene(_polar(range_m, bearing)), 0, rng, noise_std)
        d = _by_id(est.estimate(img), 2)
        if d is None:
            # Only the nearest robots far off axis leave the image (too close): a drop, never a wrong range.
            assert range_m < 0.25 and abs(bearing) > 0.3
            continue
        seen += 1
        assert abs(d.range_m - range_m) <= tolerance * _bound(cam, range_m, bearing), (range_m, bearing)
        assert cam.fx * abs(math.tan(d.bearing_rad) - math.tan(bearing)) <= bearing_px, (range_m, bearing)
    assert seen >= 54


def test_several_robots_at_once_keep_their_identities() -> None:
    cam = _camera()
    ren, est = _pipeline(cam)
    p2, p3 = _polar(0.9, 0.3), _polar(1.0, -0.25)
    dets = est.estimate(ren.render(np.zeros(2), 0.0, _scene(p2, p3), 0))
    assert sorted(d.robot_id for d in dets) == [2, 3]
    np.testing.assert_allclose(_by_id(dets, 2).p_body, p2, atol=2e-3)
    np.testing.assert_allclose(_by_id(dets, 3).p_body, p3, atol=2e-3)


def test_empty_scene_gives_nothing() -> None:
    for distortion in (None, D_BARREL):
        ren, est = _pipeline(_camera(distortion))
        img = ren.render(np.zeros(2), 0.0, _scene(), 0, np.random.default_rng(1), 3.0)
        assert est.estimate(img) == []


# ------------------------------------------------------------------ partial views


@pytest.mark.parametrize("shift", [0.02, 0.05, 0.08, 0.11, 0.15])
def test_half_hidden_robot_gives_no_wrong_range(shift: float) -> None:
    cam = _camera()
    ren, est = _pipeline(cam)
    front, back = _polar(0.6, 0.0), _polar(1.0, 0.0) + [0.0, shift]
    dets = est.estimate(ren.render(np.zeros(2), 0.0, _scene(front, back), 0))
    d_front, d_back = _by_id(dets, 2), _by_id(dets, 3)
    np.testing.assert_allclose(d_front.p_body, front, atol=1e-3)
    if d_back is not None:  # either right (from its free side and known radius) or dropped
        np.testing.assert_allclose(d_back.p_body, back, atol=2e-3)
    assert shift < 0.08 or d_back is not None


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_border_cut_robot_gives_no_wrong_range(side: float) -> None:
    cam = _camera()
    ren, est = _pipeline(cam)
    edge = 0.5 * cam.hfov_rad
    seen = 0
    for bearing in side * (edge + np.array([-0.06, -0.03, 0.0, 0.03, 0.06])):  # cut by the image side
        p = _polar(0.9, bearing)
        d = _by_id(est.estimate(ren.render(np.zeros(2), 0.0, _scene(p), 0)), 2)
        if d is not None:  # placed from its free side and known radius, or dropped
            seen += 1
            np.testing.assert_allclose(d.p_body, p, atol=2e-3)
    assert seen >= 3


def test_robot_too_close_is_dropped() -> None:
    cam = _camera()
    ren, est = _pipeline(cam)
    z = 0.9 * cam.fy * H / cam.height  # taller than the image
    assert est.estimate(ren.render(np.zeros(2), 0.0, _scene(_polar(z + R, 0.0)), 0)) == []


# ------------------------------------------------------------------ obstacles


@pytest.mark.parametrize("distortion", [None, D_BARREL])
def test_obstacle_centre_and_radius(distortion) -> None:
    cam = _camera(distortion)
    obstacles = [(_polar(1.5, 0.3), 0.12), (_polar(2.2, -0.35), 0.25), (_polar(1.0, 0.0), 0.05)]
    ren, est = _pipeline(cam, obstacles)
    dets = [d for d in est.estimate(ren.render(np.zeros(2), 0.0, _scene(), 0)) if d.kind == OBSTACLE]
    assert len(dets) == 3
    for centre, radius in obstacles:
        d = min(dets, key=lambda det: np.linalg.norm(det.p_body - centre))
        assert d.robot_id == 0
        np.testing.assert_allclose(d.p_body, centre, atol=0.01 * np.linalg.norm(centre))
        assert d.radius_m == pytest.approx(radius, rel=0.03)


def test_obstacle_hidden_on_one_side_is_dropped() -> None:
    cam = _camera()
    ren, est = _pipeline(cam, [(_polar(2.0, 0.04), 0.2)])
    dets = est.estimate(ren.render(np.zeros(2), 0.0, _scene(_polar(0.8, 0.0)), 0))
    assert [d.kind for d in dets] == [ROBOT]


# ------------------------------------------------------------------ renderer


def test_renderer_draws_nearer_over_farther() -> None:
    cam = _camera()
    ren, _ = _pipeline(cam)
    row, col = 246, int(round(cam.cx))
    for near, far in ((0.7, 1.2), (1.2, 0.7)):
        img = ren.render(np.zeros(2), 0.0, _scene(_polar(near, 0.0), _polar(far, 0.0)), 0)
        expected = GREEN if near < far else BLUE
        np.testing.assert_array_equal(img[row, col], expected)


def test_renderer_skips_what_is_behind_or_outside() -> None:
    cam = _camera()
    ren, _ = _pipeline(cam, [(np.array([-1.0, 0.0]), 0.2)])
    empty = ren.render(np.zeros(2), 0.0, _scene(), 0)
    np.testing.assert_array_equal(empty[:245], np.broadcast_to(WALL_BGR, (245, 512, 3)))
    np.testing.assert_array_equal(empty[246:], np.broadcast_to(FLOOR_BGR, (246, 512, 3)))
    behind = ren.render(np.zeros(2), 0.0, _scene(_polar(1.0, math.pi), _polar(1.0, 2.0)), 0)
    np.testing.assert_array_equal(behind, empty)


def test_renderer_coverage_is_exact_at_the_top_edge() -> None:
    cam = _camera()
    ren, _ = _pipeline(cam)
    img = ren.render(np.zeros(2), 0.0, _scene(_polar(1.0, 0.0)), 0)
    col = int(round(cam.cx))
    y_top = cam.cy - cam.fy * (H - HC) / (1.0 - R)
    j = int(math.floor(y_top + 0.5))
    cover = j + 0.5 - y_top
    expected = np.rint(cover * np.array(GREEN) + (1 - cover) * np.array(WALL_BGR))
    np.testing.assert_allclose(img[j, col], expected, atol=1)


def test_renderer_noise_is_seeded() -> None:
    ren, _ = _pipeline(_camera())
    a = ren.render(np.zeros(2), 0.0, _scene(), 0, np.random.default_rng(3), 2.0)
    b = ren.render(np.zeros(2), 0.0, _scene(), 0, np.random.default_rng(3), 2.0)
    np.testing.assert_array_equal(a, b)
    assert 1.5 < np.std(a[:200].astype(float)) < 2.5


# ------------------------------------------------------------------ wrong input


@pytest.mark.parametrize(("image", "match"), [
    (np.zeros((492, 512, 3), np.float32), "dtype"),
    (np.zeros((480, 640, 3), np.uint8), "does not match"),
    (np.zeros((492, 512), np.uint8), "does not match"),
    ([[0]], "numpy array"),
])
def test_wrong_image_raises_camera_error(image, match: str) -> None:
    _, est = _pipeline(_camera())
    with pytest.raises(CameraError, match=match):
        est.estimate(image)


def test_from_scenario_knows_every_marker() -> None:
    est = DepthEstimator.from_scenario(SCENARIO)
    assert [m.robot_id for m in est.markers] == list(SCENARIO.robot_ids)
    assert est.camera.fy == pytest.approx(SCENARIO.camera.fy_px)


# ------------------------------------------------------------------ ground-truth visibility


def test_visibility_tells_full_cut_occluded_hidden_and_out_of_view() -> None:
    from swarm_formation.core.perception.renderer import (
        CUT_SIDE,
        CUT_TOP_BOTTOM,
        FULL,
        HIDDEN,
        OCCLUDED,
        OUT_OF_VIEW,
        PARTIAL,
    )

    cam = _camera()
    ren, _ = _pipeline(cam, [(_polar(2.0, 0.04), 0.2)])
    edge = 0.5 * cam.hfov_rad

    def views(*xy):
        return {(v.kind, v.index): v for v in ren.visibility(np.zeros(2), 0.0, _scene(*xy), 0)}

    v = views(_polar(0.8, 0.0), _polar(1.0, 0.05))  # robot 3 half behind robot 2, the obstacle behind both
    assert v["robot", 1].state == FULL and v["robot", 1].reasons == ()
    assert v["robot", 2].state == PARTIAL and v["robot", 2].reasons == (OCCLUDED,)
    assert 0.0 < v["robot", 2].visible_fraction < 0.5 and v["robot", 2].gap_px < 0
    assert v["obstacle", 0].state == PARTIAL and v["obstacle", 0].reasons == (OCCLUDED,)
    # The silhouette's sides where the renderer draws them: the ideal columns of bearings +- asin(r / d).
    half = math.asin(R / 0.8)
    assert v["robot", 1].u_left == pytest.approx(cam.cx - cam.fx * math.tan(half), abs=1e-6)
    assert v["robot", 1].width_px == pytest.approx(2 * cam.fx * math.tan(half), abs=1e-6)
    v = views(_polar(0.8, edge), _polar(0.12, 0.0))  # robot 2 cut by the left side, robot 3 too close
    assert v["robot", 1].reasons == (CUT_SIDE,) and v["robot", 1].border_px < 0
    assert v["robot", 2].reasons == (CUT_TOP_BOTTOM,)
    assert v["obstacle", 0].state == HIDDEN  # wholly behind the near robot 3
    v = views(_polar(0.8, 2.0), _polar(1.0, -0.3))
    assert v["robot", 1].state == OUT_OF_VIEW  # behind the camera
    assert v["robot", 2].state == FULL and v["obstacle", 0].state == FULL
    assert v["robot", 2].gap_px > 0


@pytest.mark.parametrize("distortion", [None, D_BARREL])
def test_visibility_agrees_with_the_drawn_image(distortion) -> None:
    # A robot swept across the image side: fully visible exactly when its colour leaves the outermost
    # columns untouched and its whole silhouette is drawn (the ground truth is the renderer's geometry).
    cam = _camera(distortion)
    ren, _ = _pipeline(cam)
    for bearing in np.linspace(0.5, 1.0, 26):
        xy = _scene(_polar(0.9, bearing))
        (view,) = [v for v in ren.visibility(np.zeros(2), 0.0, xy, 0) if v.kind == "robot" and v.index == 1]
        img = ren.render(np.zeros(2), 0.0, xy, 0).astype(int)
        touched = np.abs(img - ren.render(np.zeros(2), 0.0, _scene(), 0).astype(int)).sum(axis=2) > 0
        if view.state == "full":
            assert not touched[:, 0].any() and touched.any()
        elif view.state == "partial":
            assert touched[:, 0].any() or view.border_px > -1.0  # cut: it reaches the image side
        else:
            assert not touched.any()
