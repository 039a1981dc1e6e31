"""Hostile scenes: where a camera-only estimator is most easily fooled, and what this one reports there.

Each test renders one kind of scene (a robot partly behind an obstacle, two robots of close hue side
by side, a robot at the near and the far end of the vision limits, a backlit and a dim scene, a
camera turning at the unicycle's full rate), ideal and through the ``realistic`` preset, and holds
the estimator to what it states: a robot is reported within a stated error, or knowingly not
reported (and then for a stated reason, from the renderer's ground truth). In none of them may the
estimator report a robot that is not in view, under another robot's identity, or off by more than
the stated error: a misreport is worse than a drop, which the controller's hold-last-estimate
already covers.

The errors allowed are about 1.3 times what the estimator gives in each scene (its range error in
units of the eq. (11) one-pixel bound at the robot's depth, its bearing error in image columns).
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.detections import ROBOT
from swarm_formation.core.perception.estimator import DepthEstimator, MarkerModel
from swarm_formation.core.perception.imaging import IDEAL, PRESETS, ImagingSpec
from swarm_formation.core.perception.renderer import CUT_TOP_BOTTOM, FULL, HIDDEN, BodyView, Renderer
from swarm_formation.core.scenario import load_scenario, one_pixel_range_error, vision_limits

SCENARIO = load_scenario(Path(__file__).resolve().parents[3] / "config" / "paper_fig5.yaml")
CAM = PinholeCamera(512, 492, SCENARIO.camera.K)
H, R, HC = 0.16, 0.065, 0.08
OBSTACLE_BGR, OBSTACLE_H = (40, 40, 40), 0.3
RGB = [(1, R, H, (30, 30, 230)), (2, R, H, (30, 200, 30)), (3, R, H, (240, 80, 40))]
REALISTIC = ImagingSpec(**PRESETS["realistic"])
FOLLOWING = (0.25, 0.0, 1.0)  # a unicycle follower's motion over the exposure (m/s, m/s, rad/s)
FULL_TURN_RPS = SCENARIO.control.max_angular_speed_rps


def _polar(range_m: float, bearing: float) -> np.ndarray:
    return np.array([range_m * math.cos(bearing), range_m * math.sin(bearing)])


@dataclass
class Seen:
    """One placed robot: its ground truth and what the estimator made of it."""

    view: BodyView
    reported: bool
    range_err: float = math.nan  # of eq. (11) at its depth
    bearing_px: float = math.nan


def _observe(robots, obstacles, spec: ImagingSpec, xy, motion=None, seed: int = 1) -> list[Seen]:
    """Render the robots ``robots[1:]`` at ``xy`` (the camera rides on ``robots[0]``) and estimate.

    Asserts what no scene may give: a robot reported twice, not in view or not placed.
    """
    ren = Renderer(CAM, HC, robots, obstacles, OBSTACLE_H, OBSTACLE_BGR, imaging=spec, seed=3)
    est = DepthEstimator(CAM, HC, [MarkerModel(i, c, h, r) for i, r, h, c in robots], OBSTACLE_BGR, OBSTACLE_H)
    poses = np.array([np.zeros(2), *xy])
    img = ren.render(np.zeros(2), 0.0, poses, 0, np.random.default_rng(seed), ego_velocity=motion)
    views = {v.index: v for v in ren.visibility(np.zeros(2), 0.0, poses, 0) if v.kind == "robot"}
    dets = [d for d in est.estimate(img) if d.kind == ROBOT]
    ids = [d.robot_id for d in dets]
    placed = [robots[k][0] for k in range(1, len(poses))]
    assert len(set(ids)) == len(ids) and set(ids) <= set(placed), f"reported {ids}, placed {placed}"
    out = []
    for k, p in enumerate(xy, start=1):
        view = views[k]
        hit = [d for d in dets if d.robot_id == robots[k][0]]
        if not hit:
            out.append(Seen(view, False))
            continue
        assert view.state not in (HIDDEN, "out_of_view"), f"robot {robots[k][0]} reported, not in view"
        true_range, true_bearing = float(np.hypot(*p)), math.atan2(p[1], p[0])
        z = (true_range - robots[k][1]) * math.cos(true_bearing)
        bound = one_pixel_range_error(CAM.fy, robots[k][2], CAM.fy * robots[k][2] / z)
        out.append(Seen(view, True, abs(hit[0].range_m - true_range) / bound,
                        CAM.fx * abs(math.tan(hit[0].bearing_rad) - math.tan(true_bearing))))
    return out


def _within(seen: Seen, range_tol: float, bearing_px: float) -> None:
    assert seen.range_err <= range_tol, f"range off by {seen.range_err:.3f} x eq. (11) ({seen.view})"
    assert seen.bearing_px <= bearing_px, f"bearing off by {seen.bearing_px:.2f} px ({seen.view})"


# ------------------------------------------------------------------ occlusion


@pytest.mark.parametrize("spec", [IDEAL, REALISTIC], ids=["ideal", "realistic"])
def test_robot_partly_behind_an_obstacle(spec: ImagingSpec) -> None:
    """A robot 1 m ahead, a nearer obstacle (0.6 m, r 0.08 m) moved across it.

    Wholly hidden: not reported. A quarter of its width visible or more (one side free, placed from it
    with its known radius) and whole: reported, ideal within 0.11 of eq. (11) and 0.3 px (measured
    0.082 and 0.014 px), under the preset within 0.24 and 0.3 px (measured 0.18 and 0.16 px).
    """
    range_tol = 0.11 if spec.ideal else 0.24
    reported = 0
    for offset in np.linspace(0.0, 0.16, 9):
        (seen,) = _observe(RGB[:2], [(np.array([0.6, offset]), 0.08)], spec, [_polar(1.0, 0.0)],
                           motion=None if spec.ideal else FOLLOWING)
        if seen.view.state == HIDDEN:
            assert not seen.reported
        elif seen.view.visible_fraction >= 0.24:
            assert seen.reported, seen.view
            _within(seen, range_tol, 0.3)
            reported += 1
    assert reported == 6


# ------------------------------------------------------------------ close hue


def _hsv_bgr(hue_deg: float) -> tuple[int, int, int]:
    r, g, b = colorsys.hsv_to_rgb(hue_deg / 360.0, 0.85, 0.8)
    return int(255 * b), int(255 * g), int(255 * r)


CLOSE_HUES = [(1, R, H, (30, 30, 230)), (2, R, H, _hsv_bgr(120.0)), (3, R, H, _hsv_bgr(134.0))]


@pytest.mark.parametrize(("spec", "range_tol", "bearing_px"), [(IDEAL, 0.04, 0.3), (REALISTIC, 0.42, 1.1)],
                         ids=["ideal", "realistic"])
def test_two_robots_of_close_hue_side_by_side(spec: ImagingSpec, range_tol: float, bearing_px: float) -> None:
    """Two markers 14 deg of hue apart (the assumption: at least 12), 0.9 m ahead, side by side: just
    apart in the image, touching, or one 0.1 m behind the other and overlapping it.

    Each is reported under its own identity: ideal within 0.04 of eq. (11) and 0.3 px (measured
    0.029 and 0.22 px), under the preset within 0.42 and 1.1 px (measured 0.35 and 0.89 px).
    """
    alpha = math.asin(R / 0.9)
    for gap, behind in ((0.0, 0.0), (0.02, 0.0), (0.05, 0.0), (0.0, 0.1), (0.05, 0.1), (-0.02, 0.1)):
        xy = [_polar(0.9, alpha + gap / 2), _polar(0.9 + behind, -alpha - gap / 2)]
        for seen in _observe(CLOSE_HUES, [], spec, xy, motion=None if spec.ideal else FOLLOWING):
            assert seen.reported, seen.view
            _within(seen, range_tol, bearing_px)


# ------------------------------------------------------------------ vision limits


LIMIT = next(v for v in vision_limits(SCENARIO) if v.target == 2)


def test_robot_at_the_near_vision_limit() -> None:
    """The nearest feasible depth, a_y H / N_v (the marker fills the image height).

    Ideal camera: inside it (1.02 and 1.05 times) the robot is reported within 0.04 of eq. (11)
    (measured 0.015); at it, its edges on the image's top and bottom rows, and closer (cut by the top
    and bottom), it is knowingly not reported: an edge needs pixels beyond it. Under the preset its
    1.5 deg pitch already cuts it at 1.05 times: not reported.
    """
    for factor, reported in ((0.98, False), (1.0, False), (1.02, True), (1.05, True)):
        z = factor * LIMIT.min_distance_m
        (seen,) = _observe(RGB[:2], [], IDEAL, [_polar(z + R, 0.0)])
        assert seen.reported == reported, (factor, seen.view)
        if reported:
            _within(seen, 0.04, 0.05)
        else:
            assert seen.view.reasons == (CUT_TOP_BOTTOM,) or seen.view.border_px < 1.0
        (seen,) = _observe(RGB[:2], [], REALISTIC, [_polar(z + R, 0.0)], motion=FOLLOWING)
        assert not seen.reported and CUT_TOP_BOTTOM in seen.view.reasons


@pytest.mark.parametrize("bearing", [0.0, 0.5])
def test_robot_beyond_the_far_vision_limit(bearing: float) -> None:
    """At the farthest feasible depth (eq. (12) for range_tolerance) and 1.5, 2.5 and 4 times it.

    Ideal camera: reported within 0.04 of eq. (11) at every one (measured 0.026). Under the preset:
    reported within 0.24 of eq. (11) and 0.31 px (measured 0.18 and 0.24 px) while it covers the
    horizon rows the level camera segments by 4 px; the mount's 1.5 deg pitch lifts a far robot's
    foot above them (beyond about 2.5 m): then knowingly not reported.
    """
    for factor in (1.0, 1.5, 2.5, 4.0):
        z = factor * LIMIT.max_distance_m
        p = _polar(z / math.cos(bearing) + R, bearing)
        (seen,) = _observe(RGB[:2], [], IDEAL, [p])
        assert seen.reported and seen.view.state == FULL
        _within(seen, 0.04, 0.05)
        (seen,) = _observe(RGB[:2], [], REALISTIC, [p], motion=FOLLOWING)
        if seen.view.horizon_cover_px >= 4.0:
            assert seen.reported, seen.view
            _within(seen, 0.24, 0.31)
        else:
            assert not seen.reported


# ------------------------------------------------------------------ light


def _lit_scene(spec: ImagingSpec) -> list[list[Seen]]:
    """Robots 2 (green) and 3 (blue) at depths 0.2, 0.5, 1 m across the view, moving as a follower."""
    out = []
    for z in (0.2, 0.5, 1.0):
        for bearing in (-0.5, 0.0, 0.5):
            out.append(_observe(RGB, [(np.array([2.0, 0.6]), 0.15)], spec,
                                [_polar(z / math.cos(bearing) + R, bearing), _polar(1.5, -0.4)], motion=FOLLOWING))
    return out


BACKLIT = dict(ambient=0.3, light_azimuth_deg=0.0, exposure_gain=1.3)  # the light behind the robots, the wall bright


def test_backlit_scene() -> None:
    """The light behind the robots (their visible side at the ambient 0.3), the exposure raised 0.4 EV.

    Every fully visible robot reported (also the green one 0.2 m ahead in front of the obstacle, whose
    shadowed side meets the obstacle's dark): ideal sensor within 0.04 of eq. (11) and 0.5 px
    (measured 0.026 and 0.37 px), through the preset's sensor and JPEG within 0.53 and 0.35 px
    (measured 0.41 and 0.27 px).
    """
    for spec, range_tol, bearing_px in ((replace(IDEAL, **BACKLIT), 0.04, 0.5),
                                        (replace(REALISTIC, **BACKLIT), 0.53, 0.35)):
        for frame in _lit_scene(spec):
            for seen in frame:
                if seen.view.state == FULL:
                    assert seen.reported, seen.view
                if seen.reported:
                    _within(seen, range_tol, bearing_px)


def test_dim_scene() -> None:
    """Under-exposed: the preset at exposure gain 0.6 (-0.7 EV against the preset's -0.25) and 0.45.

    At 0.6 every robot reported is within 0.68 of eq. (11) and 0.33 px (measured 0.52 and 0.25 px); the
    blue marker is reported wherever fully visible, the green one, dimmed to about (10, 60, 10), in 6
    of the 9 frames (dropped twice in front of the dark obstacle, its edges against it too weak to
    measure, and once at 1 m, 0.5 rad, clear of it). At 0.45 the floor (135 x 0.45 = 61 levels) is as dark as the
    obstacle class allows (the obstacle colour + 40): the horizon row is mostly one obstacle run; the
    green marker is reported in 2 of the 18 views, within 1.12 of eq. (11) and 1.6 px (measured 0.86
    and 1.21 px), the others not.
    """
    green_reported = 0
    for green, blue in _lit_scene(replace(REALISTIC, exposure_gain=0.6)):
        for seen in (green, blue):
            if seen.reported:
                _within(seen, 0.68, 0.33)
        if blue.view.state == FULL:
            assert blue.reported, blue.view
        green_reported += green.reported
    assert green_reported >= 6
    reported = 0
    for frame in _lit_scene(replace(REALISTIC, exposure_gain=0.45)):
        for seen in frame:
            if seen.reported:
                _within(seen, 1.12, 1.6)
                reported += 1
    assert reported <= 2


def test_dim_green_marker_in_front_of_the_obstacle() -> None:
    """The preset at exposure gain 0.7: the green marker, dimmed to about (12, 75, 12), 0.95 to 1.15 m
    ahead at 0.25 to 0.35 rad, in front of the dark obstacle (centre (2.0, 0.6) m, r 0.15 m) that
    stands higher than it on its right.

    Its top and its right side are weaker steps than the obstacle's own top and far side, the next
    steps out; taking those instead ranged it up to 11 times eq. (11) off, and a check of the
    detection against the image could not tell (the two edges agree on a nearer robot). Its edge is
    now sought where its class ends (estimator.SIDE_REACH), with a weaker step there. Every report is
    within 0.48 of eq. (11) and 0.95 px (measured 0.37 and 0.73 px), and it is reported in 23 of the 27
    frames (the others dropped by the check against the image).
    """
    spec = replace(REALISTIC, exposure_gain=0.7)
    reported = 0
    for range_m in np.linspace(0.95, 1.15, 9):
        for bearing in (0.25, 0.3, 0.35):
            green, _ = _observe(RGB, [(np.array([2.0, 0.6]), 0.15)], spec,
                                [_polar(range_m, bearing), _polar(1.5, -0.4)], motion=FOLLOWING)
            if green.reported:
                _within(green, 0.48, 0.95)
                reported += 1
    assert reported >= 23


def test_dim_green_marker_under_a_taller_obstacles_top() -> None:
    """The preset at exposure gain 0.7: the green marker, dimmed, 0.8 and 1 m ahead at three bearings, a
    dark obstacle (r 0.15 m) straight behind it, a little to either side, so far that its top shows only
    0.5 to 3 px above the marker's (the closed loop of Fig. 6 met it: robot 4 ranged robot 2
    centimetres short for seconds).

    Between the marker's top and the wall the obstacle is a strip of a third colour a pixel or two
    high; an edge window that holds it is measured on colour alone, where the dark strip counts as
    outside (step 3 of docs/PERCEPTION.md). Every report within 2.0 of eq. (11) and 1.7 px (measured
    1.54 and 1.31 px; 3.7 times eq. (11) when the third colour was sought only at the window's end),
    reported in 30 of the 60 views (the others dropped by the check against the image).
    """
    spec = replace(REALISTIC, exposure_gain=0.7)
    reported = 0
    for z in (0.8, 1.0):
        top = CAM.fy * (H - HC) / z
        for gap_px in (0.5, 1.0, 1.5, 2.0, 3.0):
            z_obstacle = CAM.fy * (OBSTACLE_H - HC) / (top + gap_px)
            for bearing in (0.25, 0.0, -0.25):
                for aside in (-0.05, 0.05):
                    obstacle = _polar(z_obstacle + 0.15, bearing) + np.array([0.0, aside])
                    green, _ = _observe(RGB, [(obstacle, 0.15)], spec, [_polar(z + R, bearing), _polar(1.5, -0.6)],
                                        motion=FOLLOWING)
                    if green.reported:
                        _within(green, 2.0, 1.7)
                        reported += 1
    assert reported >= 30


# ------------------------------------------------------------------ motion


@pytest.mark.parametrize("turn", [FULL_TURN_RPS, -FULL_TURN_RPS])
def test_camera_turning_at_the_full_rate(turn: float) -> None:
    """The camera turning at the unicycle's max_angular_speed_rps (4 rad/s) over a 10 ms exposure: a
    10 px smear across the image.

    Motion blur alone: always reported, within 0.15 of eq. (11) and 0.35 px (measured 0.11 and 0.27
    px; the edge's coarse outer reference follows the smeared step, which once measured the sides
    2.7 px narrower and had the width check drop it at the image centre). Under the whole preset every
    robot reported is within 0.31 of eq. (11) and 1.5 px (measured 0.24 and 1.14 px; 0.58 of eq. (11)
    before the bottoms were measured in JPEG's blocks), 7 and 8 of the 9 views for the two turns.
    """
    for spec, range_tol, bearing_px in ((replace(IDEAL, exposure_time_ms=10.0), 0.15, 0.35), (REALISTIC, 0.31, 1.5)):
        for z in (0.2, 0.5, 1.0):
            for bearing in (-0.5, 0.0, 0.5):
                (seen,) = _observe(RGB[:2], [], spec, [_polar(z / math.cos(bearing) + R, bearing)],
                                   motion=(0.0, 0.0, turn))
                if spec.jpeg_quality == 0:
                    assert seen.reported, (z, bearing)
                if seen.reported:
                    _within(seen, range_tol, bearing_px)
