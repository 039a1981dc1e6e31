#!/usr/bin/env python3
"""Speed and accuracy of the synthetic camera and the depth estimator (prints, asserts nothing).

Usage: ``python scripts/bench_perception.py [--config config/paper_fig5.yaml] [--repeats 7] [--no-speed]
[--case TEXT] [--frames 2]``

Accuracy: range error against distance, next to the one-pixel bound of eq. (11),
over the feasible interval of Section V-C (vision_limits), worst case over
bearings across the field of view and two frames per point (``--frames``); and the bearing
error in image columns. First the ideal camera and the old noise and distortion
cases, then each imaging fault of ``camera.imaging`` alone at its ``realistic``
level, then the whole ``realistic`` preset. The camera moves over the exposure as
a unicycle following its neighbours does: 0.25 m/s forward (vbar), turning at
1 rad/s (it matters only where motion blur is on). Recall, from the renderer's
ground truth (``Renderer.visibility``): the frames that show the robot whole and
how many of them report it; those that show it in part, reported or dropped, by
the reason (cut by the image side, by its top or bottom).

Speed: median frames/s over several repeats on one core (OpenCV limited to one
thread), for the scenario's camera with four robots and four obstacles in view,
for the ideal camera, with barrel distortion and under the ``realistic`` preset
(moving as above).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.estimator import DepthEstimator
from swarm_formation.core.perception.imaging import IDEAL, PRESETS, ImagingSpec
from swarm_formation.core.perception.renderer import FULL, PARTIAL, Renderer
from swarm_formation.core.scenario import Scenario, load_scenario, one_pixel_range_error, vision_limits

ROOT = Path(__file__).resolve().parents[1]
BARREL = (-0.25, 0.08, 0.001, -0.001, 0.0)
MOTION = (0.25, 0.0, 1.0)  # the camera's (vx, vy, wz) over the exposure, world frame (yaw 0)
REALISTIC = ImagingSpec(**PRESETS["realistic"])
# Each fault of the realistic preset alone: the keys it sets.
FAULTS = [
    ("optical blur", ("blur_sigma_px",)),
    ("motion blur", ("exposure_time_ms",)),
    ("shading", ("ambient", "light_azimuth_deg")),
    ("vignetting", ("vignetting",)),
    ("white balance", ("white_balance_rgb",)),
    ("exposure gain", ("exposure_gain",)),
    ("sensor noise", ("full_well_e", "read_noise_e")),
    ("JPEG", ("jpeg_quality",)),
    ("pitch and roll", ("pitch_deg", "roll_deg")),
    ("textured floor", ("floor_texture",)),
    ("wall clutter", ("wall_clutter",)),
]


def fault_alone(keys: tuple[str, ...]) -> ImagingSpec:
    """The ideal camera with only these keys at their realistic level."""
    return replace(IDEAL, **{k: getattr(REALISTIC, k) for k in keys})


def _camera(sc: Scenario, distortion: tuple[float, ...] | None = None) -> PinholeCamera:
    return PinholeCamera(sc.camera.width_px, sc.camera.height_px, sc.camera.K,
                         sc.camera.D if distortion is None else distortion)


def _estimator(sc: Scenario, cam: PinholeCamera) -> DepthEstimator:
    return DepthEstimator(cam, sc.camera.mount_height_m, DepthEstimator.from_scenario(sc).markers,
                          sc.obstacle_color_bgr, sc.obstacle_height_m)


def _rate(fn, frames: int, repeats: int) -> tuple[float, float]:
    """Median frames/s of ``fn()``: (wall clock, CPU time of this process)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(frames):
            fn()
        wall.append(frames / (time.perf_counter() - t0))
        cpu.append(frames / max(time.process_time() - c0, 1e-9))
    return statistics.median(wall), statistics.median(cpu)


def speed(sc: Scenario, repeats: int, label: str, distortion: tuple[float, ...] | None = None,
          imaging: ImagingSpec = IDEAL) -> None:
    cam = _camera(sc, distortion)
    k = cam.hfov_rad / (math.pi / 2)  # bearings below are laid out for a 90 deg field of view
    # Four robots and four obstacles spread over the view, none hiding another.
    robot_xy = np.array([[r * math.cos(k * b), r * math.sin(k * b)] for r, b in
                         ((0.8, 0.63), (1.0, 0.22), (0.9, -0.19), (1.1, -0.63))])
    obstacles = [(np.array([d * math.cos(k * b), d * math.sin(k * b)]), rad) for d, b, rad in
                 ((2.2, 0.44, 0.15), (2.6, 0.05, 0.2), (2.0, -0.377, 0.1), (2.5, -0.5, 0.1))]
    ren = Renderer(cam, sc.camera.mount_height_m, sc.robots, obstacles, sc.obstacle_height_m,
                   sc.obstacle_color_bgr, imaging=imaging, seed=sc.seed)
    est = _estimator(sc, cam)
    rng = np.random.default_rng(sc.seed)
    motion = None if imaging.ideal else MOTION

    def render() -> np.ndarray:
        return ren.render(np.zeros(2), 0.0, robot_xy, None, rng, ego_velocity=motion)

    img = render()
    kinds = [d.kind for d in est.estimate(img)]
    frames = 400 if imaging.ideal else 100
    r_wall, r_cpu = _rate(render, frames, repeats)
    e_wall, e_cpu = _rate(lambda: est.estimate(img), frames, repeats)
    print(f"speed, {cam.width}x{cam.height}, {label}: {kinds.count('robot')} robots + "
          f"{kinds.count('obstacle')} obstacles detected of 4 + 4 in view")
    print(f"  render   : median {r_wall:7.0f} frames/s wall clock, {r_cpu:7.0f} frames/s CPU ({repeats} x {frames})")
    print(f"  estimate : median {e_wall:7.0f} frames/s wall clock, {e_cpu:7.0f} frames/s CPU ({repeats} x {frames})")


def accuracy(sc: Scenario, label: str, imaging: ImagingSpec = IDEAL, noise_std: float = 0.0,
             distortion: tuple[float, ...] | None = None, trials: int = 2, verbose: bool = False) -> dict:
    """Worst range error / eq. (11) bound and worst bearing error (px) of robot 2 over the sweep, and
    its recall: from the renderer's ground truth (``Renderer.visibility``), how many frames showed it
    fully and how many of those reported it; how many showed it partly, and of those how many
    reported it and how many dropped it, by the reason it was partly visible."""
    cam = _camera(sc, distortion)
    target = sc.robots[1]
    H, r = target.marker_height_m, target.radius_m
    ren = Renderer(cam, sc.camera.mount_height_m, sc.robots[:2], [], sc.obstacle_height_m, sc.obstacle_color_bgr,
                   imaging=imaging, seed=sc.seed)
    est = _estimator(sc, cam)
    lim = next(v for v in vision_limits(sc) if v.target == target.id)
    rng = np.random.default_rng(sc.seed)
    bearings = np.linspace(-0.45, 0.45, 9) * cam.hfov_rad
    motion = MOTION if imaging.moving_exposure else None
    worst = {"whole": 0.0, "cut": 0.0, "bearing_px": 0.0, "dropped": 0, "frames": 0, "full": 0,
             "full_reported": 0, "partial": Counter(), "partial_reported": Counter()}
    if verbose:
        print("     Z m    h px   max |err| mm   eq.(11) mm   max err/bound   (cut by the image side)   dropped")
    for z in np.linspace(1.05 * lim.min_distance_m, lim.max_distance_m, 10):
        h = cam.fy * H / z
        bound = one_pixel_range_error(cam.fy, H, h)
        errs, ratios, cut, dropped = [], [], [], 0
        for b in bearings:
            rng_m = z / math.cos(b) + r  # near side at optical depth z on the centre ray
            p = np.array([rng_m * math.cos(b), rng_m * math.sin(b)])
            robot_xy = np.array([[-50.0, 50.0], p])
            (view,) = [v for v in ren.visibility(np.zeros(2), 0.0, robot_xy, 0) if v.kind == "robot"]
            for _ in range(trials):
                img = ren.render(np.zeros(2), 0.0, robot_xy, 0, rng, noise_std, ego_velocity=motion)
                worst["frames"] += 1
                det = [d for d in est.estimate(img) if d.robot_id == target.id]
                whole = view.state == FULL
                worst["full"] += whole
                worst["full_reported"] += whole and bool(det)
                if view.state == PARTIAL:
                    worst["partial"].update(view.reasons)
                    if det:
                        worst["partial_reported"].update(view.reasons)
                if not det:
                    dropped += 1
                    continue
                err = abs(det[0].range_m - rng_m)
                errs.append(err)
                # A robot whose silhouette reaches past the image side is placed from one side only.
                (ratios if whole else cut).append(err / bound)
                if whole:
                    du = cam.fx * abs(math.tan(det[0].bearing_rad) - math.tan(b))
                    worst["bearing_px"] = max(worst["bearing_px"], du)
        worst["whole"] = max([worst["whole"], *ratios])
        worst["cut"] = max([worst["cut"], *cut])
        worst["dropped"] += dropped
        if verbose:
            print(f"  {z:6.3f}  {h:6.1f}   {1000 * max(errs, default=math.nan):12.3f}   {1000 * bound:10.3f}"
                  f"   {max(ratios, default=math.nan):13.3f}   {max(cut, default=math.nan):23.3f}   {dropped}")
    partial = "; ".join(f"{why}: {worst['partial_reported'][why]} reported, "
                        f"{worst['partial'][why] - worst['partial_reported'][why]} dropped"
                        for why in sorted(worst["partial"])) or "none"
    print(f"| {label} | {worst['whole']:.3f} | {worst['cut']:.3f} | {worst['bearing_px']:.2f} | "
          f"{worst['full_reported']} of {worst['full']} | {partial} |", flush=True)
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "paper_fig5.yaml"))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-speed", action="store_true", help="accuracy only")
    ap.add_argument("--no-accuracy", action="store_true", help="speed only")
    ap.add_argument("--verbose", action="store_true", help="accuracy per depth as well")
    ap.add_argument("--frames", type=int, default=2, help="accuracy: frames at each depth and bearing (2)")
    ap.add_argument("--case", action="append", default=None, metavar="TEXT",
                    help="accuracy only of the cases whose label contains TEXT (repeatable)")
    args = ap.parse_args()
    sc = load_scenario(args.config)
    cv2.setNumThreads(1)  # one core, as a robot's node would get
    if not args.no_speed:
        speed(sc, args.repeats, "ideal camera")
        speed(sc, args.repeats, f"distortion {list(BARREL)}", BARREL)
        speed(sc, args.repeats, "realistic preset, moving", imaging=REALISTIC)
    if args.no_accuracy:
        return
    target = sc.robots[1]
    lim = next(v for v in vision_limits(sc) if v.target == target.id)
    cam = _camera(sc)
    print(f"accuracy: robot {target.id} (H = {target.marker_height_m:g} m, r = {target.radius_m:g} m), "
          f"feasible {lim.min_distance_m:.3f} < Z < {lim.max_distance_m:.3f} m (near-side depth, 10 depths), "
          f"9 bearings in +-{math.degrees(0.45 * cam.hfov_rad):.0f} deg, {args.frames} frames each; camera moving "
          f"{MOTION[0]:g} m/s, turning {MOTION[2]:g} rad/s where motion blur is on")
    print("| case | max range error / eq. (11) bound, whole views | views cut by the image side "
          "| max bearing error (px) | recall: fully visible reported | partly visible (frames, by reason) |")
    print("|---|---|---|---|---|---|")
    cases = [("ideal camera", {}),
             ("barrel distortion (-0.25, 0.08, 0.001, -0.001, 0)", {"distortion": BARREL}),
             ("additive noise std 2 (camera.noise_std)", {"noise_std": 2.0})]
    for label, keys in FAULTS:
        level = ", ".join(f"{k} {getattr(REALISTIC, k)}" for k in keys)
        cases.append((f"{label} ({level})", {"imaging": fault_alone(keys)}))
    cases += [("realistic preset", {"imaging": REALISTIC}),
              ("realistic preset + barrel distortion", {"imaging": REALISTIC, "distortion": BARREL})]
    for label, kwargs in cases:
        if args.case is None or any(text in label for text in args.case):
            accuracy(sc, label, verbose=args.verbose, trials=args.frames, **kwargs)

if __name__ == "__main__":
    main()
