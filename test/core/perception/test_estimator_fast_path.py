"""The estimator's compiled path (numba) gives the detections of its numpy path.

On the frames of scripts/bench_perception.py (its speed scenes and points of its accuracy sweep, ideal,
distorted and under the ``realistic`` preset) and on the random scenes of the property tests, the
compiled loops' profiles and flags equal numpy's, every edge length equals numpy's within 1e-6 px (NaN
where numpy's is NaN), and every detection within 1e-6 m; without numba the package falls back to the numpy path.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from test_estimator_properties import HC, OBSTACLE_H, ROBOTS, SCENARIO, _estimator, scenes

import swarm_formation.core.perception.estimator as est_mod
from swarm_formation.core.perception.imaging import IDEAL, PRESETS, ImagingSpec
from swarm_formation.core.perception.renderer import Renderer
from swarm_formation.core.scenario import load_scenario, vision_limits

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "scripts"))
import bench_perception as bench  # noqa: E402

REALISTIC = ImagingSpec(**PRESETS["realistic"])
TOL_M = 1e-6
# The estimator's compiled loops (None: its numpy code runs).
COMPILED = ("_edges_compiled", "_measure_inputs_compiled", "_line_fit_compiled", "_classify_compiled",
            "_run_table_compiled", "_background_mean_compiled", "_row_sum_compiled", "_block_bottoms_compiled")


@pytest.fixture
def reference(monkeypatch):
    """A switch: ``reference(True)`` runs the numpy path, ``reference(False)`` the compiled one."""
    compiled = {name: getattr(est_mod, name) for name in COMPILED}
    assert None not in compiled.values(), \
        "numba is not importable (an install requirement): there is no compiled path to compare"

    def use(numpy_path: bool) -> None:
        for name, fn in compiled.items():
            monkeypatch.setattr(est_mod, name, None if numpy_path else fn)

    return use


def _compare(estimator, image, reference, pan: float = 0.0) -> int:
    """Estimate ``image`` both ways; assert the same edges and detections. Returns the detections' count."""
    calls = []
    edges, measure_inputs, bottoms = est_mod._edges_fast, est_mod._measure_inputs_fast, est_mod._block_bottoms_fast

    def spy_inputs(*args):  # the compiled inputs, and numpy's from the same arguments
        out = measure_inputs(*args)
        calls.append(("inputs", out, est_mod._measure_inputs(*args)))
        return out

    def spy_edges(*args):
        out = edges(*args)
        calls.append(("edges", out.copy(), est_mod._edges(*args)))
        return out

    def spy_bottoms(*args):  # the bottoms measured again in JPEG blocks (rows)
        out = bottoms(*args)
        calls.append(("bottoms", out.copy(), est_mod._block_bottoms(*args)))
        return out

    reference(True)
    slow = estimator.estimate(image, pan)
    reference(False)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(est_mod, "_measure_inputs_fast", spy_inputs)
        mp.setattr(est_mod, "_edges_fast", spy_edges)
        mp.setattr(est_mod, "_block_bottoms_fast", spy_bottoms)
        fast = estimator.estimate(image, pan)
    for kind, got, want in calls:
        if kind == "inputs":  # integers and flags: the same values
            for g, w in zip(got, want):
                np.testing.assert_array_equal(g, w)
        else:
            np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-6)
    assert {kind for kind, _, _ in calls} - {"bottoms"} == ({"inputs", "edges"} if calls else set())
    assert [(d.kind, d.robot_id) for d in fast] == [(d.kind, d.robot_id) for d in slow]
    for f, s in zip(fast, slow):
        assert abs(f.range_m - s.range_m) <= TOL_M
        assert float(np.hypot(*(f.p_body - s.p_body))) <= TOL_M
        assert abs(f.radius_m - s.radius_m) <= TOL_M
    return len(fast)


@pytest.mark.slow
def test_bench_perception_frames_give_the_same_detections(reference):
    sc = load_scenario(ROOT / "config" / "paper_fig5.yaml")
    rng = np.random.default_rng(3)
    detections = 0
    for distortion, imaging in ((None, IDEAL), (bench.BARREL, IDEAL), (None, REALISTIC), (bench.BARREL, REALISTIC)):
        cam = bench._camera(sc, distortion)
        est = bench._estimator(sc, cam)
        motion = None if imaging.ideal else bench.MOTION
        # The speed scene: four robots and four obstacles over the view.
        k = cam.hfov_rad / (math.pi / 2)
        robot_xy = np.array([[r * math.cos(k * b), r * math.sin(k * b)] for r, b in
                             ((0.8, 0.63), (1.0, 0.22), (0.9, -0.19), (1.1, -0.63))])
        obstacles = [(np.array([d * math.cos(k * b), d * math.sin(k * b)]), rad) for d, b, rad in
                     ((2.2, 0.44, 0.15), (2.6, 0.05, 0.2), (2.0, -0.377, 0.1), (2.5, -0.5, 0.1))]
        ren = Renderer(cam, sc.camera.mount_height_m, sc.robots, obstacles, sc.obstacle_height_m,
                       sc.obstacle_color_bgr, imaging=imaging, seed=sc.seed)
        for yaw in (0.0, 0.05, -0.3):
            detections += _compare(est, ren.render(np.zeros(2), yaw, robot_xy, None, rng, ego_velocity=motion),
                                   reference)
        # The accuracy sweep's robot 2 over its feasible depths, at the middle and the outer bearings.
        target = sc.robots[1]
        lim = next(v for v in vision_limits(sc) if v.target == target.id)
        ren = Renderer(cam, sc.camera.mount_height_m, sc.robots[:2], [], sc.obstacle_height_m,
                       sc.obstacle_color_bgr, imaging=imaging, seed=sc.seed)
        for z in np.linspace(1.05 * lim.min_distance_m, lim.max_distance_m, 10):
            for b in (-0.45 * cam.hfov_rad, 0.1, 0.45 * cam.hfov_rad):
                rng_m = z / math.cos(b) + target.radius_m
                xy = np.array([[-50.0, 50.0], [rng_m * math.cos(b), rng_m * math.sin(b)]])
                detections += _compare(est, ren.render(np.zeros(2), 0.0, xy, 0, rng, ego_velocity=motion),
                                       reference)
    assert detections > 100  # the frames have something to detect


@pytest.mark.slow
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                                   HealthCheck.function_scoped_fixture])
@given(scenes())
def test_property_scenes_give_the_same_detections(reference, scene):
    distortion, spec, noise, motion, objects, seed, pan = scene
    est = _estimator(distortion)
    robot_xy = np.array([[-50.0, 50.0 + k] for k in range(len(ROBOTS))])
    for row, xy, _, _ in objects:
        if row is not None:
            robot_xy[row] = xy
    obstacles = [(xy, r) for row, xy, r, _ in objects if row is None]
    ren = Renderer(est.camera, HC, ROBOTS, obstacles, OBSTACLE_H, SCENARIO.obstacle_color_bgr, imaging=spec,
                   seed=seed)
    img = ren.render(np.zeros(2), 0.0, robot_xy, 0, np.random.default_rng(seed), noise, ego_velocity=motion)
    _compare(est, img, reference, pan)


def test_without_numba_the_numpy_path_runs():
    """numba not importable (blocked in a fresh interpreter): the estimator takes the numpy path."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "import swarm_formation.core.perception.estimator as e\n"
        "from swarm_formation.core.perception.renderer import Renderer\n"
        "from swarm_formation.core.scenario import load_scenario\n"
        f"sc = load_scenario({str(ROOT / 'config' / 'paper_fig5.yaml')!r})\n"
        f"assert all(getattr(e, name) is None for name in {COMPILED!r})\n"
        "est = e.DepthEstimator.from_scenario(sc)\n"
        "ren = Renderer(est.camera, sc.camera.mount_height_m, sc.robots)\n"
        "img = ren.render(np.zeros(2), 0.0, np.array([[0.8, 0.1], [1.0, -0.3], [-5.0, 0.0], [-6.0, 0.0]]), None)\n"
        "print(' '.join(f'{d.robot_id}:{d.range_m!r}' for d in est.estimate(img)))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    sc = load_scenario(ROOT / "config" / "paper_fig5.yaml")
    est = est_mod.DepthEstimator.from_scenario(sc)
    ren = Renderer(est.camera, sc.camera.mount_height_m, sc.robots)
    img = ren.render(np.zeros(2), 0.0, np.array([[0.8, 0.1], [1.0, -0.3], [-5.0, 0.0], [-6.0, 0.0]]), None)
    fast = est.estimate(img)
    assert len(fast) == 2
    got = dict(item.split(":") for item in out.stdout.split())
    for d in fast:
        assert abs(float(got[str(d.robot_id)]) - d.range_m) <= TOL_M


def test_warm_up_calls_every_compiled_loop(monkeypatch) -> None:
    """A node's first real frame must not pay for numba's first calls: warm_up makes each of them."""
    import swarm_formation.core.perception.estimator as E

    names = [n for n in dir(E) if n.endswith("_compiled") and n != "_compiled" and callable(getattr(E, n))]
    if not names:
        pytest.skip("numba is not installed: the estimator runs its numpy loops, nothing to warm up")
    called = set()
    for n in names:
        fn = getattr(E, n)
        monkeypatch.setattr(E, n, lambda *a, _n=n, _f=fn: (called.add(_n), _f(*a))[1])
    _estimator(None).warm_up()
    assert called == set(names)
