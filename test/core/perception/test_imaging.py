"""Tests of the camera's imaging faults (core/perception/imaging.py) as the renderer applies them, and
their scenario keys."""

from __future__ import annotations

import colorsys
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from swarm_formation.core.errors import ScenarioError
from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.estimator import DepthEstimator, MarkerModel
from swarm_formation.core.perception.imaging import IDEAL, PRESETS, WALL_LEVEL, ImagingSpec, SensorStage
from swarm_formation.core.perception.renderer import FLOOR_BGR, WALL_BGR, Renderer
from swarm_formation.core.scenario import load_scenario, one_pixel_range_error, parse_scenario
from swarm_formation.core.sim.world import World, camera_velocity

CONFIG = Path(__file__).resolve().parents[3] / "config"
SCENARIO = load_scenario(CONFIG / "paper_fig5.yaml")
H, R, HC = 0.16, 0.065, 0.08
GREEN, BLUE = (30, 200, 30), (240, 80, 40)
REALISTIC = ImagingSpec(**PRESETS["realistic"])
CAM = PinholeCamera(512, 492, SCENARIO.camera.K)


def _renderer(imaging: ImagingSpec = IDEAL, camera: PinholeCamera = CAM) -> Renderer:
    robots = [(1, R, H, (30, 30, 230)), (2, R, H, GREEN), (3, R, H, BLUE)]
    return Renderer(camera, HC, robots, [], 0.3, (40, 40, 40), imaging=imaging, seed=3)


def _frame(ren: Renderer, *robot_xy, yaw: float = 0.0, rng_seed: int = 1, motion=None) -> np.ndarray:
    far = [np.array([-50.0, 50.0 + k]) for k in range(2)]
    xy = np.array([np.zeros(2), *robot_xy, *far[:2 - len(robot_xy)]])
    return ren.render(np.zeros(2), yaw, xy, 0, np.random.default_rng(rng_seed), ego_velocity=motion)


def _polar(range_m: float, bearing: float) -> np.ndarray:
    return np.array([range_m * math.cos(bearing), range_m * math.sin(bearing)])


# ------------------------------------------------------------------ each fault


def test_ideal_spec_draws_the_ideal_frame() -> None:
    plain = Renderer(CAM, HC, [(1, R, H, (30, 30, 230)), (2, R, H, GREEN), (3, R, H, BLUE)], [], 0.3, (40, 40, 40))
    np.testing.assert_array_equal(_frame(_renderer(), _polar(0.9, 0.2)), _frame(plain, _polar(0.9, 0.2)))
    assert IDEAL.ideal and not REALISTIC.ideal


def test_optical_blur_spreads_an_edge_and_keeps_flat_levels() -> None:
    sharp = _frame(_renderer(), _polar(0.9, 0.0)).astype(float)
    blurred = _frame(_renderer(replace(IDEAL, blur_sigma_px=1.0)), _polar(0.9, 0.0)).astype(float)
    row = 246
    assert np.abs(np.diff(blurred[row, :, 1])).max() < 0.6 * np.abs(np.diff(sharp[row, :, 1])).max()
    np.testing.assert_allclose(blurred[100, 10:30], sharp[100, 10:30], atol=1)  # the plain wall


def test_sensor_noise_is_shot_plus_read_noise_then_8_bits() -> None:
    spec = replace(IDEAL, full_well_e=4300.0, read_noise_e=1.7)
    img = _frame(_renderer(spec)).astype(float)
    wall = img[20:200, 20:490]  # plain wall, level 190
    e_per_level = 4300.0 / 255.0
    expected = math.sqrt(WALL_LEVEL / e_per_level + (1.7 / e_per_level) ** 2)  # 3.36 levels
    assert wall.mean() == pytest.approx(WALL_LEVEL, abs=0.1)
    assert wall.std() == pytest.approx(expected, rel=0.05)
    floor = img[300:480, 20:490]  # level 135: less signal, less noise (shot noise grows with it)
    assert floor.std() == pytest.approx(math.sqrt(135.0 / e_per_level + (1.7 / e_per_level) ** 2), rel=0.05)
    assert img.dtype == float and np.all(img == np.rint(img))  # 8-bit levels


def test_sensor_noise_is_seeded_by_the_camera_generator() -> None:
    ren = _renderer(replace(IDEAL, full_well_e=4300.0))
    a, b, c = _frame(ren, rng_seed=5), _frame(ren, rng_seed=5), _frame(ren, rng_seed=6)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_vignetting_white_balance_and_exposure_gains() -> None:
    img = _frame(_renderer(replace(IDEAL, vignetting=0.4))).astype(float)
    assert img[0, 0, 0] == pytest.approx(0.6 * WALL_LEVEL, abs=1.5)  # the corner: 1 - vignetting
    assert img[245, 255, 0] == pytest.approx(WALL_LEVEL, abs=1)  # the principal point
    img = _frame(_renderer(replace(IDEAL, white_balance_rgb=(1.1, 1.0, 0.9), exposure_gain=0.8))).astype(float)
    b, g, r = img[100, 100]
    assert (b, g, r) == pytest.approx((0.8 * 0.9 * 190, 0.8 * 190, 0.8 * 1.1 * 190), abs=1)


def test_jpeg_round_trip_is_close_and_deterministic() -> None:
    spec = replace(IDEAL, jpeg_quality=80)
    raw = _frame(_renderer(), _polar(0.9, 0.2)).astype(float)
    a, b = (_frame(_renderer(spec), _polar(0.9, 0.2)) for _ in range(2))
    np.testing.assert_array_equal(a, b)
    assert 0.0 < np.abs(a - raw).mean() < 2.0
    stage = SensorStage(spec, 512, 492, CAM.cx, CAM.cy)
    assert stage.apply(np.zeros((492, 512, 3), np.uint8), np.random.default_rng(0)).shape == (492, 512, 3)


def _horizon_rows(img: np.ndarray, col: int) -> float:
    """The row where the plain wall (190) meets the floor (135) in a column, to a fraction of a pixel."""
    level = img[:, col, 1].astype(float)
    j = int(np.argmax(level < 0.5 * (WALL_BGR[1] + FLOOR_BGR[1])))
    return j - 0.5 + (level[j - 1] - 0.5 * (WALL_BGR[1] + FLOOR_BGR[1])) / (level[j - 1] - level[j])


def test_pitch_moves_the_horizon_and_roll_tilts_it() -> None:
    level = _frame(_renderer())
    pitched = _frame(_renderer(replace(IDEAL, pitch_deg=1.5)))
    shift = _horizon_rows(level, 255) - _horizon_rows(pitched, 255)
    assert shift == pytest.approx(CAM.fy * math.tan(math.radians(1.5)), abs=0.2)  # up by 8.6 px
    rolled = _frame(_renderer(replace(IDEAL, roll_deg=2.0)))
    slope = (_horizon_rows(rolled, 455) - _horizon_rows(rolled, 55)) / 400.0
    # Clockwise roll (seen from behind): the world turns counter-clockwise in the image, its right higher.
    assert slope == pytest.approx(-math.tan(math.radians(2.0)) * CAM.fy / CAM.fx, rel=0.05)


def test_shading_lights_the_side_that_faces_the_light() -> None:
    # A robot straight ahead; the light from the left (+y, azimuth 90 deg) or from the right.
    cols = {}
    for name, azimuth in (("left", 90.0), ("right", -90.0)):
        img = _frame(_renderer(replace(IDEAL, ambient=0.4, light_azimuth_deg=azimuth)), _polar(0.9, 0.0))
        cols[name] = img[246, 245:250, 1].mean(), img[246, 262:267, 1].mean()  # left part, right part
    assert cols["left"][0] > cols["left"][1] + 40  # lit from the left: the image's left part brighter
    assert cols["right"][1] > cols["right"][0] + 40
    assert max(cols["left"]) <= GREEN[1] + 1 and min(cols["left"]) >= 0.4 * GREEN[1] - 1


def test_textured_floor_moves_with_the_camera_and_stays_a_background() -> None:
    ren = _renderer(replace(IDEAL, floor_texture=0.2, wall_clutter=0.25))
    a, b = _frame(ren), _frame(ren, yaw=0.3)
    floor, wall = a[330:490].astype(float), a[:230].astype(float)
    assert floor[:, :, 1].std() > 4.0 and wall[:, :, 1].std() > 4.0
    assert np.any(a[330:] != b[330:])  # the floor and the wall turn with the camera
    np.testing.assert_array_equal(a, _frame(ren))  # and are the same from the same pose
    # What the estimator assumes of any background: unsaturated, brighter than obstacles.
    px = a[:240].reshape(-1, 3)[::37]
    sat = [colorsys.rgb_to_hsv(*(p[::-1] / 255.0))[1] for p in px]
    assert max(sat) <= 0.2 and px.max(axis=1).min() >= 0.7 * WALL_LEVEL - 1


def test_motion_blur_smears_along_the_turn_and_keeps_a_still_frame() -> None:
    spec = replace(IDEAL, exposure_time_ms=10.0)
    ren = _renderer(spec)
    still = _frame(ren, _polar(0.9, 0.0))
    np.testing.assert_array_equal(still, _frame(_renderer(), _polar(0.9, 0.0)))
    np.testing.assert_array_equal(_frame(ren, _polar(0.9, 0.0), motion=(0.0, 0.0, 0.0)), still)
    turning = _frame(ren, _polar(0.9, 0.0), motion=(0.0, 0.0, 2.0)).astype(float)
    # A 2 rad/s turn over 10 ms sweeps 0.02 rad: each side's transition spans about fx 0.02 = 5 px.
    row = turning[246, 220:300, 1]
    transition = np.count_nonzero((row > still[246, 230, 1] + 5) & (row < GREEN[1] - 25))
    assert 6 <= transition <= 14
    assert turning[246, 255, 1] == pytest.approx(still[246, 255, 1], abs=2)  # the middle stays


def test_world_passes_the_applied_command_to_the_exposure() -> None:
    data = yaml.safe_load((CONFIG / "paper_fig5.yaml").read_text())
    data["camera"]["imaging"] = {"exposure_time_ms": 10.0}
    world = World(parse_scenario(data, "motion"))
    still = world.render(4)
    world.applied[3] = [0.0, 0.25, 0.0]  # robot 4 moving sideways
    assert np.any(world.render(4) != still)
    sc = world.scenario
    assert camera_velocity(sc, np.array([0.0, 0.0, math.pi / 2]), np.array([1.0, 0.5, 3.0])) == \
        pytest.approx((-0.5, 1.0, 0.0))  # single integrator: rotated, never turning
    uni = sc.with_overrides(kinematics="unicycle")
    assert camera_velocity(uni, np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.5, 3.0])) == pytest.approx((1.0, 0.0, 3.0))
    held = uni.with_overrides(camera=replace(uni.camera, pan="stabilized"))
    assert camera_velocity(held, np.zeros(3), np.array([1.0, 0.0, 3.0]))[2] == 0.0


# ------------------------------------------------------------------ the estimator under the preset


PRESET_RANGE_TOLERANCE = 0.7  # of eq. (11): test_estimator_holds_up_under_the_realistic_preset
PRESET_BEARING_PX = 0.42


@pytest.mark.slow
def test_estimator_holds_up_under_the_realistic_preset() -> None:
    """Robot 2 at 20 points of the feasible interval and the field of view, the camera moving as a
    unicycle follower does, through every fault of the ``realistic`` preset.

    PRESET_RANGE_TOLERANCE and PRESET_BEARING_PX are about 1.3 times the worst errors this sweep
    gives: 0.535 of eq. (11) (at 0.75 m straight ahead) and 0.32 px. Every frame must report the robot.
    """
    ren = _renderer(REALISTIC)
    robots = [(1, R, H, (30, 30, 230)), (2, R, H, GREEN), (3, R, H, BLUE)]
    est = DepthEstimator(CAM, HC, [MarkerModel(i, c, H, R) for i, _, _, c in robots], (40, 40, 40), 0.3)
    seen = 0
    for z in np.linspace(0.25, 1.0, 4):
        for bearing in np.linspace(-0.6, 0.6, 5):
            range_m = z / math.cos(bearing) + R
            img = _frame(ren, _polar(range_m, bearing), rng_seed=int(100 * z + 10 * bearing + 50),
                         motion=(0.25, 0.0, 1.0))
            dets = [d for d in est.estimate(img) if d.robot_id == 2]
            assert len(dets) == 1
            seen += 1
            h = CAM.fy * H / z
            assert abs(dets[0].range_m - range_m) <= PRESET_RANGE_TOLERANCE * one_pixel_range_error(CAM.fy, H, h), \
                (z, bearing)
            assert CAM.fx * abs(math.tan(dets[0].bearing_rad) - math.tan(bearing)) <= PRESET_BEARING_PX
    assert seen == 20


# ------------------------------------------------------------------ scenario keys


def _scenario(imaging) -> dict:
    data = yaml.safe_load((CONFIG / "paper_fig5.yaml").read_text())
    data["camera"]["imaging"] = imaging
    return data


def test_preset_and_overrides() -> None:
    sc = parse_scenario(_scenario({"preset": "realistic", "jpeg_quality": 0, "white_balance_rgb": [1, 1, 1]}))
    assert sc.camera.imaging == replace(REALISTIC, jpeg_quality=0, white_balance_rgb=(1.0, 1.0, 1.0))
    assert parse_scenario(_scenario({})).camera.imaging == IDEAL
    assert load_scenario(CONFIG / "paper_fig5.yaml").camera.imaging == IDEAL


@pytest.mark.parametrize(("imaging", "match"), [
    ({"preset": "fancy"}, r"camera\.imaging\.preset: must be one of ideal, realistic"),
    ({"blur_px": 1}, r"camera\.imaging\.blur_px: unknown key"),
    ({"blur_sigma_px": -1}, r"camera\.imaging\.blur_sigma_px: must be >= 0"),
    ({"ambient": 1.5}, r"camera\.imaging\.ambient: must be <= 1"),
    ({"white_balance_rgb": [1, 3, 1]}, r"camera\.imaging\.white_balance_rgb\[1\]: must be within 0\.5\.\.2"),
    ({"white_balance_rgb": [1, 1]}, r"camera\.imaging\.white_balance_rgb: expected a list of 3 numbers"),
    ({"jpeg_quality": 101}, r"camera\.imaging\.jpeg_quality: must be 0 \(raw\) or 1\.\.100"),
    ({"jpeg_quality": 80.5}, r"camera\.imaging\.jpeg_quality: expected an integer"),
    ({"read_noise_e": 2.0}, r"camera\.imaging\.read_noise_e: needs full_well_e"),
    ({"full_well_e": 100}, r"camera\.imaging\.full_well_e: must be 0 \(no sensor noise\) or >= 255"),
    ({"pitch_deg": 12}, r"camera\.imaging\.pitch_deg: must be <= 10"),
    ({"wall_clutter": 0.5}, r"camera\.imaging\.wall_clutter: must be <= 0\.3"),
    ({"exposure_time_ms": 50}, r"camera\.imaging\.exposure_time_ms: 50 ms is longer than the frame period"),
    ("realistic", r"camera\.imaging: expected a mapping"),
])
def test_bad_imaging_keys_name_the_key(imaging, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_scenario(imaging), "cfg.yaml")
