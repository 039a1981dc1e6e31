"""The renderer's compiled loops (numba) draw the pixels of its numpy path, byte for byte.

``_columns_loop`` (the cylinders' per-column geometry), ``_paint_loop`` (their columns blended into the
canvas) and the sensor stage's one-pass gain, noise and quantisation, on random scenes: robots and
obstacles near and far, cut by the image sides, top and bottom, hiding one another, one or two columns
wide; ideal, shaded, distorted and under the ``realistic`` preset with the camera moving (many
sub-frames). And the kept canvas of ``render(reuse=True)``: the same pixels as a fresh frame.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import swarm_formation.core.perception.imaging as imaging_mod
import swarm_formation.core.perception.renderer as renderer_mod
from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.imaging import IDEAL, PRESETS, ImagingSpec
from swarm_formation.core.perception.renderer import Renderer
from swarm_formation.core.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]
SC = load_scenario(ROOT / "config" / "paper_fig5.yaml")
REALISTIC = ImagingSpec(**PRESETS["realistic"])
CASES = {
    "ideal": (None, IDEAL),
    "shaded": (None, replace(IDEAL, ambient=0.45, light_azimuth_deg=35.0)),
    "distorted": ((-0.25, 0.08, 0.001, -0.001, 0.0), IDEAL),
    "realistic, moving": (None, REALISTIC),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_loops_draw_numpys_pixels(case: str, monkeypatch) -> None:
    loops = {(renderer_mod, "_paint_compiled"): renderer_mod._paint_compiled,
             (renderer_mod, "_columns_compiled"): renderer_mod._columns_compiled,
             (imaging_mod, "_sensor_noise_compiled"): imaging_mod._sensor_noise_compiled}
    assert None not in loops.values(), "numba is not importable (an install requirement): nothing to compare"
    distortion, spec = CASES[case]
    cam = PinholeCamera(SC.camera.width_px, SC.camera.height_px, SC.camera.K,
                        SC.camera.D if distortion is None else distortion)
    rng = np.random.default_rng(20261221)
    frames = 0
    for _ in range(12 if spec.moving_exposure else 40):
        # Robots from touching the camera to far away, anywhere around it; a few obstacles, some thin.
        robot_xy = np.column_stack([rng.uniform(-0.6, 3.0, 4), rng.uniform(-1.6, 1.6, 4)])
        obstacles = [(rng.uniform(-1.0, 4.0, 2) * [1.0, 0.8], rng.uniform(0.02, 0.3))
                     for _ in range(int(rng.integers(0, 6)))]
        ren = Renderer(cam, SC.camera.mount_height_m, SC.robots, obstacles, SC.obstacle_height_m,
                       SC.obstacle_color_bgr, imaging=spec, seed=SC.seed)
        pose = (rng.uniform(-0.1, 0.1, 2), float(rng.uniform(-3.2, 3.2)))
        motion = (float(rng.uniform(0.0, 0.3)), 0.0, float(rng.uniform(-1.5, 1.5)))
        seed = int(rng.integers(1 << 30))
        drawn = []
        for numpy_path in (False, True):
            for (mod, name), fn in loops.items():
                monkeypatch.setattr(mod, name, None if numpy_path else fn)
            drawn.append(ren.render(*pose, robot_xy, None, np.random.default_rng(seed), ego_velocity=motion))
        np.testing.assert_array_equal(drawn[0], drawn[1])
        frames += int(np.any(drawn[0] != ren.render(*pose, np.full((4, 2), -50.0), None,
                                                       np.random.default_rng(seed), ego_velocity=motion)))
    assert frames >= 5  # most frames show a robot (else they would compare only the background)


def test_warm_up_calls_the_compiled_loops_and_changes_no_frame(monkeypatch) -> None:
    """The world warms its renderer while the robots start: the first frame must not pay numba's first call."""
    ren = Renderer(PinholeCamera.from_spec(SC.camera), SC.camera.mount_height_m, SC.robots, [], SC.obstacle_height_m,
                   SC.obstacle_color_bgr, imaging=REALISTIC, seed=SC.seed)
    xy = np.array([[0.8, 0.1], [1.0, -0.3], [1.5, 0.4], [2.0, 0.0]])
    before = ren.render(np.zeros(2), 0.0, xy, None, None, ego_velocity=(0.2, 0.0, 0.3))
    ren = Renderer(PinholeCamera.from_spec(SC.camera), SC.camera.mount_height_m, SC.robots, [], SC.obstacle_height_m,
                   SC.obstacle_color_bgr, imaging=REALISTIC, seed=SC.seed)
    called = set()
    for mod, name in ((renderer_mod, "_paint_compiled"), (renderer_mod, "_columns_compiled"),
                      (imaging_mod, "_sensor_noise_compiled")):
        fn = getattr(mod, name)
        monkeypatch.setattr(mod, name, lambda *a, _n=name, _f=fn: (called.add(_n), _f(*a))[1])
    ren.warm_up()
    assert called == {"_paint_compiled", "_columns_compiled", "_sensor_noise_compiled"}
    np.testing.assert_array_equal(ren.render(np.zeros(2), 0.0, xy, None, None, ego_velocity=(0.2, 0.0, 0.3)), before)


# The preset on a plain backdrop: the kept canvas goes through the sensor stage, the mount's tilt and the
# lens (still frames), or the sub-frames average it (moving ones).
REUSE_CASES = {**CASES, "realistic on a plain backdrop": (None, replace(REALISTIC, floor_texture=0.0,
                                                                          wall_clutter=0.0))}


@pytest.mark.parametrize("case", sorted(REUSE_CASES))
def test_reused_canvas_draws_fresh_frames_pixels(case: str) -> None:
    """``render(reuse=True)`` draws into one kept canvas, putting back only what the last frame drew: the
    same pixels as a fresh frame, frame after frame (near robots filling the image, far ones, none;
    the camera still and moving)."""
    distortion, spec = REUSE_CASES[case]
    cam = PinholeCamera(SC.camera.width_px, SC.camera.height_px, SC.camera.K,
                        SC.camera.D if distortion is None else distortion)
    obstacles = [(np.array([1.2, 0.5]), 0.15), (np.array([3.0, -1.0]), 0.05)]
    ren = Renderer(cam, SC.camera.mount_height_m, SC.robots, obstacles, SC.obstacle_height_m,
                   SC.obstacle_color_bgr, imaging=spec, seed=SC.seed)
    rng = np.random.default_rng(7)
    kept = []
    for k in range(30):
        robot_xy = np.column_stack([rng.uniform(-0.3, 3.0, 4), rng.uniform(-1.5, 1.5, 4)])
        if k % 7 == 3:
            robot_xy[:] = -50.0  # nothing but the obstacles, if in view
        yaw = float(rng.uniform(-3.2, 3.2)) if k % 5 else 0.0
        seed, motion = int(rng.integers(1 << 30)), (0.2, 0.0, 0.8) if k % 3 == 2 else None
        fresh = ren.render(np.zeros(2), yaw, robot_xy, None, np.random.default_rng(seed), ego_velocity=motion)
        reused = ren.render(np.zeros(2), yaw, robot_xy, None, np.random.default_rng(seed), ego_velocity=motion,
                            reuse=True)
        np.testing.assert_array_equal(reused, fresh, err_msg=f"frame {k}")
        kept.append(reused)
    if spec == IDEAL and distortion is None:  # nothing after the canvas: the frame returned is the canvas itself
        assert all(img is kept[0] for img in kept)
