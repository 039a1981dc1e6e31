"""A fast synthetic camera: what a robot's level camera sees of cylinders on a flat floor.

The scene is a flat floor (below the horizon), a plain wall/sky above it, robots
(vertical cylinders of their identity colour over their whole height) and
obstacles (dark grey vertical cylinders). Every silhouette is computed in closed
form per image column and drawn with its exact fractional pixel coverage, so the
depth estimator can measure heights to a fraction of a pixel. The faults of a
real camera (``core.perception.imaging``: texture, shading, motion blur, mount tilt, optics,
sensor noise, JPEG) are added on top when the scenario's ``camera.imaging`` asks.

Geometry of one cylinder (centre C at planar distance D, radius r, height H) seen
by a level camera at height h_c < H: the cylinder's silhouette is bounded left
and right by the vertical images of its two tangent planes, at bearings
theta_c +- asin(r / D). In the column of bearing theta the visible part of the
cylinder is the vertical segment above the nearest point of the circle on that
ray (planar distance s, optical depth Z = s cos theta): its top is at
``cy - fy (H - h_c) / Z`` and its bottom at ``cy + fy h_c / Z``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cmp_to_key
from itertools import accumulate

import cv2
import numpy as np

from swarm_formation.core.compiled import compiled
from swarm_formation.core.perception.camera import Canvas, PinholeCamera
from swarm_formation.core.perception.imaging import (
    IDEAL,
    Backdrop,
    ImagingSpec,
    SensorStage,
    lambert_shade,
    tilt_rotation,
)
from swarm_formation.core.scenario import RobotSpec

WALL_BGR = (190, 190, 190)  # the plain wall/sky above the horizon: light, unsaturated
FLOOR_BGR = (135, 135, 135)  # the floor: mid grey, unsaturated
SHADING = 0.15  # cylinders darken by up to this fraction towards their limbs (Lambert-like)
_PIXEL = np.dtype((np.void, 3))  # a BGR pixel as one item
_MIN_FORWARD = 1e-6  # rays closer than this to the image plane are not drawn (m)
_MOTION_STEP_PX = 1.0  # motion blur: sub-frames at most this far apart in the image (the blur's mean is kept)
_MAX_SUBFRAMES = 16
_BACKDROP_SUBFRAMES = 3


@dataclass(frozen=True)
class _Body:
    """One drawable cylinder."""

    radius_m: float
    height_m: float
    color: np.ndarray  # (3,) float32 BGR


FULL = "full"  # the whole silhouette in the image, no nearer body in front of any of it
PARTIAL = "partial"  # some of it in the image: cut by the image side, top or bottom, or behind a nearer body
HIDDEN = "hidden"  # in the field of view, wholly behind nearer bodies
OUT_OF_VIEW = "out_of_view"  # behind the camera or outside the image
CUT_SIDE, CUT_TOP_BOTTOM, OCCLUDED = "cut by the image side", "cut by the image top or bottom", "occluded"
_OUTLINE_SAMPLES = 24  # points along each of a silhouette's four edges checked against the image


@dataclass(frozen=True)
class BodyView:
    """Ground truth of what one body shows in a frame (:meth:`Renderer.visibility`).

    Columns are the level, undistorted camera's (ideal image columns); ``border_px`` is measured in
    the image itself (after the mount's tilt and the lens distortion).
    """

    kind: str  # "robot" or "obstacle"
    index: int  # row of robot_xy, or index into the obstacles
    state: str  # FULL, PARTIAL, HIDDEN or OUT_OF_VIEW
    reasons: tuple[str, ...]  # why PARTIAL: CUT_SIDE, CUT_TOP_BOTTOM, OCCLUDED (empty otherwise)
    u_left: float  # silhouette sides, ideal columns (NaN out of view)
    u_right: float
    visible_fraction: float  # of its silhouette's bearings not behind a nearer body
    border_px: float  # least distance of its outline inside the image border (negative: cut)
    gap_px: float  # columns to the nearest other body's silhouette (negative: they overlap; inf: none)
    distance_m: float  # planar distance of its centre from the camera
    horizon_cover_px: float  # at its centre bearing: rows from the nominal horizon to its nearer top or bottom

    @property
    def width_px(self) -> float:
        return self.u_right - self.u_left


class Renderer:
    """Renders the images of one scenario's cameras.

    Parameters
    ----------
    camera : PinholeCamera
        The camera every robot carries.
    mount_height_m : float
        Camera height above the floor (m); must be below every object's height.
    robots : list of RobotSpec or (id, radius_m, height_m, color_bgr) tuples
        The robots, in the order of the rows of ``robot_xy`` given to :meth:`render`.
    obstacles : list of (center (2,), radius_m)
        Static obstacles (world frame, m).
    obstacle_height_m : float
        The one height of every obstacle (m).
    obstacle_color_bgr : (3,) ints
        The obstacles' colour.
    imaging : ImagingSpec, optional
        The camera's imaging faults (default: none, the ideal frame).
    seed : int
        Seed of the backdrop's textures (the same world for every robot's camera).
    """

    def __init__(self, camera: PinholeCamera, mount_height_m: float,
                 robots: Sequence[RobotSpec | tuple[int, float, float, Sequence[int]]],
                 obstacles: Sequence[tuple[np.ndarray, float]] = (),
                 obstacle_height_m: float = 0.3, obstacle_color_bgr: Sequence[int] = (40, 40, 40),
                 imaging: ImagingSpec | None = None, seed: int = 0) -> None:
        self.camera = camera
        self.imaging = imaging = imaging or IDEAL
        self.mount_height_m = float(mount_height_m)
        self._robots = [_robot_body(r) for r in robots]
        obstacle_color = np.asarray(obstacle_color_bgr, dtype=np.float32)
        self._obstacles = [_Body(float(r), float(obstacle_height_m), obstacle_color) for _, r in obstacles]
        self._obstacle_xy = np.array([np.asarray(c, dtype=float) for c, _ in obstacles]).reshape(-1, 2)
        for body in self._robots + self._obstacles:
            if body.height_m <= self.mount_height_m:
                raise ValueError(f"object height {body.height_m:g} m must exceed the camera height "
                                 f"{self.mount_height_m:g} m")
        # The level camera drawn into the canvas: the same rays, shifted pixel origin.
        canvas, maps = _scene_geometry(camera, imaging)
        self._cx = camera.cx - canvas.u0
        self._cy = camera.cy - canvas.v0
        self._background = _background(canvas.height, canvas.width, self._cy)
        self._distort: tuple[np.ndarray, np.ndarray] | None = None
        if maps is not None:
            self._distort = cv2.convertMaps(*maps, cv2.CV_16SC2)
        self._backdrop = (Backdrop(imaging, camera.fx, camera.fy, self._cx, self._cy, canvas.width, canvas.height,
                                   self.mount_height_m, seed) if imaging.textured else None)
        self._sensor = (SensorStage(imaging, camera.width, camera.height, camera.cx, camera.cy)
                        if imaging.sensor else None)
        self._bodies_for: dict[int | None, tuple[list[int], list[_Body]]] = {}  # _drawn_bodies, per camera
        self._scratch: np.ndarray | None = None  # render's reuse: the kept canvas and the box its last frame drew
        self._dirty: tuple[int, int, int, int] | None = None
        self._rng = np.random.default_rng([seed, 29])  # sensor noise when the caller gives no generator
        self._floor_near_m = self.mount_height_m * camera.fy / max(canvas.height - 0.5 - self._cy, 1.0)

    # ------------------------------------------------------------------ frame

    def render(self, cam_xy: np.ndarray, cam_yaw_world: float, robot_xy: np.ndarray,
               exclude_index: int | None = None, rng: np.random.Generator | None = None,
               noise_std: float = 0.0, ego_velocity: Sequence[float] | None = None,
               reuse: bool = False) -> np.ndarray:
        """One camera frame.

        Parameters
        ----------
        cam_xy : (2,) camera position, world frame (m).
        cam_yaw_world : camera yaw in the world frame (rad).
        robot_xy : (M, 2) robot centres, world frame (m), in the order given at construction.
        exclude_index : row of ``robot_xy`` that is the camera's own robot (not drawn), or None.
        rng : the camera's generator: sensor noise (``imaging``) and the additive noise below.
        noise_std : additive Gaussian pixel noise of this std (intensity levels), if ``rng`` is given.
        ego_velocity : (vx, vy, wz) of the camera, world frame (m/s, m/s, rad/s), over the exposure
            (motion blur, ``imaging.exposure_time_ms``); None: still.
        reuse : draw into a canvas the renderer keeps, and return it: the frame is valid until the next
            call with ``reuse`` (for callers that are done with a frame before they ask for the next, as the
            in-process simulator's estimators are). The same pixels as a fresh frame, without writing a
            whole new image: only what the last frame drew is put back.

        Returns
        -------
        (height, width, 3) uint8 BGR image.
        """
        robot_xy = np.asarray(robot_xy, dtype=float).reshape(-1, 2)
        if len(robot_xy) != len(self._robots):
            raise ValueError(f"robot_xy has {len(robot_xy)} rows, the renderer has {len(self._robots)} robots")
        keep, bodies = self._drawn_bodies(exclude_index)
        centres = np.concatenate([robot_xy[keep], self._obstacle_xy])
        cam_xy = np.asarray(cam_xy, dtype=float)
        poses = self._exposure(cam_xy, cam_yaw_world, ego_velocity, bodies, centres)
        if len(poses) == 1:
            kept = reuse and self._backdrop is None
            canvas = self._scratch_canvas() if kept else self._backdrop_at(cam_xy, cam_yaw_world)
            img = self._scene(canvas, cam_xy, cam_yaw_world, bodies, centres)
        else:
            img = self._motion_blurred(poses, bodies, centres)
        if self._distort is not None:
            img = cv2.remap(img, self._distort[0], self._distort[1], cv2.INTER_LINEAR)
        if self._sensor is not None:
            img = self._sensor.apply(img, rng if rng is not None else self._rng)
        if rng is not None and noise_std > 0:
            noisy = img + rng.normal(0.0, noise_std, img.shape).astype(np.float32)
            img = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
        return img

    def warm_up(self) -> None:
        """Draw one frame of a robot straight ahead (through the whole sensor stage), so that the compiled
        loops are loaded before the first real frame: numba's first call in a process costs most of a
        second of CPU. It draws with a generator of its own: the camera's is left as it was."""
        if not self._robots:
            return
        xy = np.full((len(self._robots), 2), -1e3)
        xy[0] = (1.0, 0.0)
        self.render(np.zeros(2), 0.0, xy, None, np.random.default_rng(0), ego_velocity=(0.1, 0.0, 0.5))

    def _drawn_bodies(self, exclude_index: int | None) -> tuple[list[int], list[_Body]]:
        """The rows of ``robot_xy`` drawn when ``exclude_index`` is the camera's own robot, and the bodies
        drawn (those robots, then the obstacles): the same for every frame of that camera."""
        if exclude_index not in self._bodies_for:
            keep = [i for i in range(len(self._robots)) if i != exclude_index]
            self._bodies_for[exclude_index] = keep, [self._robots[i] for i in keep] + self._obstacles
        return self._bodies_for[exclude_index]

    def _scratch_canvas(self) -> np.ndarray:
        """The kept canvas with the plain background again where the last frame drew (render's ``reuse``)."""
        if self._scratch is None:
            self._scratch = self._background.copy()
        elif self._dirty is not None:
            r0, r1, c0, c1 = self._dirty
            self._scratch[r0:r1, c0:c1] = self._background[r0:r1, c0:c1]
        self._dirty = None
        return self._scratch

    def _backdrop_at(self, cam_xy: np.ndarray, cam_yaw_world: float) -> np.ndarray:
        """A fresh canvas with the background seen from this pose."""
        if self._backdrop is not None:
            return self._backdrop.draw(cam_xy, cam_yaw_world)
        return self._background.copy()

    def _scene(self, img: np.ndarray, cam_xy: np.ndarray, cam_yaw_world: float, bodies: list[_Body],
               centres: np.ndarray) -> np.ndarray:
        """The canvas ``img`` (background drawn) with the cylinders seen from this pose, far to near."""
        if bodies:
            c, s = math.cos(cam_yaw_world), math.sin(cam_yaw_world)
            d = centres - cam_xy
            fwd = d[:, 0] * c + d[:, 1] * s
            left = -d[:, 0] * s + d[:, 1] * c
            views = [(math.hypot(f, l), math.atan2(l, f), b)
                     for f, l, b in zip(fwd.tolist(), left.tolist(), bodies)]
            # (dist, bearing, body, angular half width), for those in front of the camera.
            views = [(*v, math.asin(v[2].radius_m / v[0])) for v in views if v[0] > v[2].radius_m]
            views = [v for v in views if _in_front(v[1], v[3])]
            # Painter's order, far to near: exact for disjoint cylinders (see _farther_first).
            self._draw(img, sorted(views, key=cmp_to_key(_farther_first)), cam_yaw_world)
        return img

    def _motion_blurred(self, poses: list[tuple[np.ndarray, float]], bodies: list[_Body],
                        centres: np.ndarray) -> np.ndarray:
        """The mean of the sub-frames over the exposure.

        A textured background is averaged over at most _BACKDROP_SUBFRAMES of the poses (its
        mapping is the costly part, and its detail is not what is measured); each sub-frame then
        draws the cylinders of its own pose over that mean.
        """
        n = len(poses)
        if self._backdrop is not None:
            picks = poses[::max(1, -(-n // _BACKDROP_SUBFRAMES))]
            acc = np.zeros(self._background.shape, np.uint16)
            for xy, yaw in picks:
                acc += self._backdrop.draw(xy, yaw)
            backdrop = ((acc + len(picks) // 2) // len(picks)).astype(np.uint8)
        else:
            backdrop = self._background
        # The cylinders stay inside one box over the exposure: only it changes between sub-frames.
        box = self._extent(poses, bodies, centres)
        if box is None:
            return backdrop.copy()
        r0, r1, c0, c1 = box
        work = backdrop.copy()
        acc = np.zeros((r1 - r0, c1 - c0, 3), np.uint16)
        for xy, yaw in poses:
            work[r0:r1, c0:c1] = backdrop[r0:r1, c0:c1]
            acc += self._scene(work, xy, yaw, bodies, centres)[r0:r1, c0:c1]
        work[r0:r1, c0:c1] = (acc + n // 2) // n
        return work

    def _extent(self, poses: list[tuple[np.ndarray, float]], bodies: list[_Body],
                centres: np.ndarray) -> tuple[int, int, int, int] | None:
        """Canvas rows r0..r1 and columns c0..c1 (end exclusive) that hold every cylinder seen from
        any of ``poses`` (None: none in view). A cylinder at distance d, bearing b and angular half
        width a spans the columns of b +- a and no more rows than its near side at optical depth
        (d - r) cos(|b| + a) would."""
        hgt, wid = self._background.shape[:2]
        fx, fy, cx, cy = self.camera.fx, self.camera.fy, self._cx, self._cy
        radius = np.array([b.radius_m for b in bodies])
        tall = np.array([b.height_m for b in bodies]) - self.mount_height_m
        u_lo, u_hi, v_lo, v_hi = [], [], [], []
        for xy, yaw in poses:
            d = centres - xy
            fwd = d[:, 0] * math.cos(yaw) + d[:, 1] * math.sin(yaw)
            left = -d[:, 0] * math.sin(yaw) + d[:, 1] * math.cos(yaw)
            dist = np.hypot(fwd, left)
            seen = dist > radius
            if not seen.any():
                continue
            bearing = np.arctan2(left[seen], fwd[seen])
            half = np.arcsin(radius[seen] / dist[seen])
            hi, lo = np.minimum(bearing + half, 1.55), np.maximum(bearing - half, -1.55)
            front = (hi > -1.55) & (lo < 1.55)
            if not front.any():
                continue
            u_lo.append(cx - fx * np.tan(hi[front]))
            u_hi.append(cx - fx * np.tan(lo[front]))
            z = np.maximum((dist[seen] - radius[seen]) * np.cos(np.minimum(np.abs(bearing) + half, 1.55)), 1e-3)
            v_lo.append(cy - fy * tall[seen][front] / z[front])
            v_hi.append(cy + fy * self.mount_height_m / z[front])
        if not u_lo:
            return None
        c0 = int(max(math.floor(min(a.min() for a in u_lo)) - 2, 0))
        c1 = int(min(math.ceil(max(a.max() for a in u_hi)) + 3, wid))
        r0 = int(max(math.floor(min(a.min() for a in v_lo)) - 2, 0))
        r1 = int(min(math.ceil(max(a.max() for a in v_hi)) + 3, hgt))
        return (r0, r1, c0, c1) if c1 > c0 and r1 > r0 else None

    def _exposure(self, cam_xy: np.ndarray, cam_yaw_world: float, ego_velocity: Sequence[float] | None,
                  bodies: list[_Body], centres: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """Camera poses (xy, yaw) of the sub-frames of one exposure, centred on the frame time.

        As many as keep the fastest image point within _MOTION_STEP_PX between two of them: the
        turn moves the image sides by up to 2 fx w T, a translation moves an object at distance d by
        up to (fx + fy) v T / d (d: the nearest object's distance).
        """
        t_exp = self.imaging.exposure_time_ms / 1000.0
        if t_exp <= 0 or ego_velocity is None:
            return [(cam_xy, cam_yaw_world)]
        vx, vy, wz = (float(v) for v in ego_velocity)
        speed = math.hypot(vx, vy)
        if speed == 0.0 and wz == 0.0:
            return [(cam_xy, cam_yaw_world)]
        fx, fy = self.camera.fx, self.camera.fy
        turn_px = 2.0 * fx * abs(wz) * t_exp

        def subframes(near_m: float) -> int:
            return 1 + int(math.ceil((turn_px + (fx + fy) * speed * t_exp / near_m) / _MOTION_STEP_PX))

        n = subframes(math.inf)
        if len(bodies):
            gaps = np.hypot(*(centres - cam_xy).T) - np.array([b.radius_m for b in bodies])
            n = subframes(float(np.min(np.maximum(gaps, 0.05))))
        if self._backdrop is not None:  # the floor's own blur is coarser (_motion_blurred)
            n = max(n, min(_BACKDROP_SUBFRAMES, subframes(self._floor_near_m)))
        n = min(_MAX_SUBFRAMES, n)
        if n < 2:
            return [(cam_xy, cam_yaw_world)]
        taus = t_exp * (np.arange(n) / (n - 1) - 0.5)
        return [(cam_xy + tau * np.array([vx, vy]), cam_yaw_world + tau * wz) for tau in taus.tolist()]

    def _draw(self, img: np.ndarray, views: list[tuple[float, float, _Body, float]], cam_yaw_world: float) -> None:
        """Blend cylinders (dist m, bearing rad, body, angular half width rad), in this order, into the canvas
        ``img``.

        The per-column silhouettes of all objects are computed in one vectorised
        pass; each object then touches only its own region of interest.
        """
        fx, fy, cx, cy = self.camera.fx, self.camera.fy, self._cx, self._cy
        hgt, wid = img.shape[:2]
        spans, params = [], []
        for dist, bearing, body, alpha in views:
            # Edge columns of the silhouette (image u grows to the right, bearings to the left).
            hi, lo = bearing + alpha, bearing - alpha
            u_left = max(cx - fx * math.tan(hi) if hi < math.pi / 2 else -math.inf, -0.5)
            u_right = min(cx - fx * math.tan(lo) if lo > -math.pi / 2 else math.inf, wid - 0.5)
            if u_right <= u_left:
                continue
            i0, i1 = int(math.floor(u_left + 0.5)), int(math.ceil(u_right - 0.5))
            spans.append((i0, i1, body))
            params.append((i0, u_left, u_right, dist, bearing, body.radius_m, body.height_m, *body.color))
        if not spans:
            return
        # Painter's levels: an object goes one level above every farther object it shares a column
        # with; drawing level by level keeps the order where it matters.
        level: list[int] = []
        for i0, i1, _ in spans:
            below = [lv for (j0, j1, _), lv in zip(spans, level) if j0 <= i1 and i0 <= j1]
            level.append(max(below) + 1 if below else 0)
        order = sorted(range(len(spans)), key=lambda n: level[n])  # stable: painter's order within a level
        spans, level = [spans[n] for n in order], [level[n] for n in order]
        counts = [i1 - i0 + 1 for i0, i1, _ in spans]
        starts = [0, *accumulate(counts)]
        table = np.array([params[n] for n in order])
        if _columns_compiled is not None and _paint_compiled is not None:  # the same pixels, by compiled loops
            starts_i = np.array(starts, dtype=np.int64)
            u_i, h_cov, y_top, y_bot, colors, colors_u8, n_fwd, n_left, top, bottom = _columns_compiled(
                table, starts_i, cx, fx, fy, cy, self.mount_height_m, self.imaging.shaded)
            if self.imaging.shaded:
                shade = lambert_shade(n_fwd, n_left, cam_yaw_world, self.imaging)
                colors = (np.repeat(table[:, 7:10], counts, axis=0) * shade[:, None]).astype(np.float32)
                colors_u8 = np.rint(colors).astype(np.uint8)
            if img is self._scratch:
                self._note_drawn(hgt, spans, top, bottom)
            _paint_compiled(img, u_i, y_top, y_bot, h_cov, colors, colors_u8, starts_i)
            return
        table[:, 0] -= starts[:-1]  # column = this + index into the concatenated columns
        per_col = np.repeat(table, counts, axis=0)
        u = per_col[:, 0] + np.arange(starts[-1])
        u_left, u_right, dist, bearing, radius, height = per_col[:, 1:7].T
        # Horizontal coverage, and the middle of each column's covered part (where its height is taken).
        a, b = np.maximum(u - 0.5, u_left), np.minimum(u + 0.5, u_right)
        h_cov = (b - a).astype(np.float32)
        theta = -np.arctan((0.5 * (a + b) - cx) / fx)
        delta = theta - bearing
        chord = np.sqrt(np.maximum(radius * radius - (dist * np.sin(delta)) ** 2, 0.0))
        z_near = np.maximum((dist * np.cos(delta) - chord) * np.cos(theta), _MIN_FORWARD)
        y_top = cy - fy * (height - self.mount_height_m) / z_near
        y_bot = cy + fy * self.mount_height_m / z_near
        y_top, y_bot = y_top.astype(np.float32), y_bot.astype(np.float32)
        if img is self._scratch:
            self._note_drawn(hgt, spans, float(y_top.min()), float(y_bot.max()))
        if self.imaging.shaded:  # under the scene's light: the surface normal at the near point
            near = dist * np.cos(delta) - chord
            shade = lambert_shade((near * np.cos(theta) - dist * np.cos(bearing)) / radius,
                                  (near * np.sin(theta) - dist * np.sin(bearing)) / radius, cam_yaw_world,
                                  self.imaging)
        else:
            shade = (1.0 - SHADING) + SHADING * (chord / radius)
        colors = (per_col[:, 7:10] * shade[:, None]).astype(np.float32)
        colors_u8 = np.rint(colors).astype(np.uint8)
        # Per column: the pixel rows holding the top and bottom edges; rows between are fully covered.
        j_top = np.floor(y_top + 0.5).astype(np.int64)
        j_bot = np.ceil(y_bot - 0.5).astype(np.int64)
        edge = h_cov < 1.0 - 1e-6  # the columns cut by a silhouette's side: partial in every row
        # Per object, rows m0..m1 are covered in every inner column: a plain fill. The rest of each
        # column (one run from its top edge, one to its bottom edge; all of an edge column) is
        # blended with its exact coverage.
        big, first = np.int64(1 << 40), starts[:-1]
        t_hi = np.maximum.reduceat(np.where(edge, -big, j_top), first)
        b_lo = np.minimum.reduceat(np.where(edge, big, j_bot), first)
        t_hi_c, b_lo_c = np.repeat(t_hi, counts), np.repeat(b_lo, counts)
        split = ~edge & (t_hi_c + 2 <= b_lo_c)
        lo1, hi1 = np.maximum(j_top, 0), np.minimum(np.where(split, t_hi_c, j_bot), hgt - 1)
        lo2, hi2 = np.maximum(b_lo_c, 0), np.minimum(j_bot, hgt - 1)
        n1 = np.maximum(hi1 - lo1 + 1, 0)
        n_part = n1 + np.where(split, np.maximum(hi2 - lo2 + 1, 0), 0)
        first_part = np.cumsum(n_part) - n_part
        q = np.repeat(np.arange(len(u)), n_part)
        t = np.arange(len(q)) - first_part[q]
        row = np.where(t < n1[q], lo1[q] + t, lo2[q] + t - n1[q])
        rowf = row.astype(np.float32)
        cover = np.minimum(np.maximum(np.minimum(rowf + 0.5, y_bot[q]) - np.maximum(rowf - 0.5, y_top[q]), 0.0), 1.0)
        cover *= h_cov[q]
        keep = (1.0 - cover)[:, None]
        paint = cover[:, None] * colors.take(q, axis=0) + 0.5
        pix = row * wid + u.astype(np.int64)[q]
        part_at = np.append(first_part, len(q))[starts].tolist()
        t_hi, b_lo = t_hi.tolist(), b_lo.tolist()
        flat = img.reshape(-1, 3)
        pixels = img.view(_PIXEL).reshape(-1)  # one 3-byte item per pixel: a fast scatter target
        # Objects of one level share no column: blend each level's partial pixels in one go.
        n = 0
        while n < len(spans):
            m = n
            while m < len(spans) and level[m] == level[n]:
                m += 1
            a, b = part_at[n], part_at[m]
            under = flat.take(pix[a:b], axis=0)  # take: much faster than fancy row indexing
            for k in range(n, m):
                k0, k1 = starts[k] + int(edge[starts[k]]), starts[k + 1] - int(edge[starts[k + 1] - 1])
                m0, m1 = max(t_hi[k] + 1, 0), min(b_lo[k] - 1, hgt - 1)
                if k1 > k0 and m1 >= m0:
                    c0 = spans[k][0] + k0 - starts[k]
                    img[m0:m1 + 1, c0:c0 + k1 - k0] = colors_u8[None, k0:k1]
            blended = (under * keep[a:b] + paint[a:b]).astype(np.uint8)
            pixels[pix[a:b]] = blended.view(_PIXEL).reshape(-1)
            n = m

    def _note_drawn(self, hgt: int, spans: list, top: float, bottom: float) -> None:
        """Remember the rows and columns a frame drawn into the kept canvas (render's ``reuse``) covers, to
        put the background back there before the next frame: its ``spans``' columns, the rows from the
        highest top edge ``top`` to the lowest bottom edge ``bottom`` (in a canvas ``hgt`` rows high)."""
        r0 = max(int(math.floor(top + 0.5)), 0)
        r1 = min(int(math.ceil(bottom - 0.5)), hgt - 1) + 1
        self._dirty = (r0, r1, min(sp[0] for sp in spans), max(sp[1] for sp in spans) + 1) if r1 > r0 else None

    # ------------------------------------------------------------------ ground truth

    def visibility(self, cam_xy: np.ndarray, cam_yaw_world: float, robot_xy: np.ndarray,
                   exclude_index: int | None = None) -> list[BodyView]:
        """What each robot (but ``exclude_index``) and obstacle shows in the frame :meth:`render` draws
        from this pose (at the frame time: the middle of a moving exposure), from the geometry alone.

        A body is FULL when its whole outline (both sides from top to bottom, the top and bottom
        edges) lies inside the image, after the mount's tilt and the lens distortion, and no nearer
        body covers any of its bearings; PARTIAL with the reasons when some of it shows; HIDDEN
        behind nearer bodies; OUT_OF_VIEW otherwise. Not called by :meth:`render`: it costs nothing
        unless asked.
        """
        robot_xy = np.asarray(robot_xy, dtype=float).reshape(-1, 2)
        if len(robot_xy) != len(self._robots):
            raise ValueError(f"robot_xy has {len(robot_xy)} rows, the renderer has {len(self._robots)} robots")
        keep, bodies = self._drawn_bodies(exclude_index)
        tags = [("robot", i) for i in keep] + [("obstacle", j) for j in range(len(self._obstacles))]
        centres = np.concatenate([robot_xy[keep], self._obstacle_xy]).reshape(-1, 2)
        c, s = math.cos(cam_yaw_world), math.sin(cam_yaw_world)
        d = centres - np.asarray(cam_xy, dtype=float)
        fwd, left = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
        # Per body: (dist, bearing, body) and its bearings (lo, hi), for those in front of the camera.
        views = []
        for f, lt, body in zip(fwd.tolist(), left.tolist(), bodies):
            dist, bearing = math.hypot(f, lt), math.atan2(lt, f)
            alpha = math.asin(body.radius_m / dist) if dist > body.radius_m else 0.0
            front = dist > body.radius_m and _in_front(bearing, alpha)
            alpha = alpha if front else 0.0
            views.append((dist, bearing, body, front, bearing - alpha, bearing + alpha))
        fx, cx = self.camera.fx, self.camera.cx
        limit = 0.5 * math.pi - 1e-6

        def column(theta: float) -> float:
            return cx - fx * math.tan(min(max(theta, -limit), limit))

        out = []
        for n, (dist, bearing, body, front, lo, hi) in enumerate(views):
            kind, index = tags[n]
            if not front:
                out.append(BodyView(kind, index, OUT_OF_VIEW, (), math.nan, math.nan, 0.0, -math.inf, math.inf,
                                    dist, math.nan))
                continue
            # Bearings of this body behind a nearer one (disjoint cylinders: compare along a shared ray).
            hidden, gap = [], math.inf
            for m, (dq, bq, oq, fq, lq, hq) in enumerate(views):
                if m == n or not fq:
                    continue
                a, b = max(lo, lq), min(hi, hq)
                if a < b:
                    mid = 0.5 * (a + b)
                    if _near_distance(dq, bq, oq.radius_m, mid) < _near_distance(dist, bearing, body.radius_m, mid):
                        hidden.append((a, b))
                    gap = min(gap, -(column(a) - column(b)))
                else:
                    gap = min(gap, column(hi) - column(lq) if lq >= hi else column(hq) - column(lo))
            covered = _union_length(hidden)
            fraction = max(0.0, 1.0 - covered / max(hi - lo, 1e-12))
            border, cut_side, cut_tb, inside = self._outline_in_image(dist, bearing, body)
            reasons = tuple(r for r, on in ((CUT_SIDE, cut_side), (CUT_TOP_BOTTOM, cut_tb), (OCCLUDED, bool(hidden)))
                            if on)
            if not inside:
                state = OUT_OF_VIEW
            elif fraction <= 0.0:
                state = HIDDEN
            else:
                state = PARTIAL if reasons else FULL
            out.append(BodyView(kind, index, state, reasons if state == PARTIAL else (), column(hi), column(lo),
                                fraction, border, gap, dist, self._horizon_cover(dist, bearing, body)))
        return out

    def _outline_in_image(self, dist: float, bearing: float, body: _Body) -> tuple[float, bool, bool, bool]:
        """(least distance inside the image border of the outline, cut by a side, cut by the top or
        bottom, any of it inside) of one cylinder in front of the camera."""
        cam = self.camera
        fx, fy, cx, cy = cam.fx, cam.fy, cam.cx, cam.cy
        alpha = math.asin(body.radius_m / dist)
        lo, hi = bearing - alpha, bearing + alpha
        limit = 0.5 * math.pi - 1e-3
        k = _OUTLINE_SAMPLES
        theta = np.clip(np.linspace(lo, hi, k), -limit, limit)
        delta = theta - bearing
        chord = np.sqrt(np.maximum(body.radius_m ** 2 - (dist * np.sin(delta)) ** 2, 0.0))
        z = np.maximum((dist * np.cos(delta) - chord) * np.cos(theta), _MIN_FORWARD)
        u = cx - fx * np.tan(theta)
        top, bot = cy - fy * (body.height_m - self.mount_height_m) / z, cy + fy * self.mount_height_m / z
        t = np.linspace(0.0, 1.0, k)
        pts = [np.column_stack([u, top]), np.column_stack([u, bot]), np.column_stack([u, np.full(k, cy)])]
        for end in (0, -1):  # the two sides, top to bottom
            pts.append(np.column_stack([np.full(k, u[end]), top[end] + t * (bot[end] - top[end])]))
        px = self._level_to_image(np.concatenate(pts))
        w, h = cam.width - 0.5, cam.height - 0.5
        du = np.minimum(px[:, 0] + 0.5, w - px[:, 0])
        dv = np.minimum(px[:, 1] + 0.5, h - px[:, 1])
        margin = np.minimum(du, dv)
        horizon = slice(2 * k, 3 * k)
        inside = bool(np.any((du[horizon] > 0) & (dv[horizon] > 0)))
        return float(margin.min()), bool(np.any(du < 0)), bool(np.any(dv < 0)), inside

    def _horizon_cover(self, dist: float, bearing: float, body: _Body) -> float:
        """Rows (ideal image, after the mount's tilt) between the nominal horizon row and the nearer of
        the cylinder's top and bottom at its centre bearing: how far it covers the horizon the level
        camera assumes (negative: it misses it)."""
        cam = self.camera
        theta = min(max(bearing, -1.55), 1.55)
        z = max((dist - body.radius_m) * math.cos(theta), _MIN_FORWARD)
        u = cam.cx - cam.fx * math.tan(theta)
        ends = np.array([[u, cam.cy - cam.fy * (body.height_m - self.mount_height_m) / z],
                         [u, cam.cy + cam.fy * self.mount_height_m / z]])
        if self.imaging.tilted:
            ends = self._tilt(ends)
        return float(min(cam.cy - ends[0, 1], ends[1, 1] - cam.cy))

    def _tilt(self, ideal: np.ndarray) -> np.ndarray:
        """The tilted camera's ideal pixels (N, 2) of the level camera's (N, 2)."""
        K = self.camera.K
        to_tilted = K @ tilt_rotation(self.imaging.pitch_deg, self.imaging.roll_deg) @ np.linalg.inv(K)
        hom = np.column_stack([ideal, np.ones(len(ideal))]) @ to_tilted.T
        return hom[:, :2] / hom[:, 2:3]

    def _level_to_image(self, ideal: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) of the level camera's ideal pixels (N, 2): the mount's tilt, then the lens."""
        return self.camera.distort_pixels(self._tilt(ideal) if self.imaging.tilted else ideal)


def _union_length(spans: list[tuple[float, float]]) -> float:
    """Total length of the union of intervals (a, b)."""
    total, end = 0.0, -math.inf
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def _scene_geometry(camera: PinholeCamera, imaging: ImagingSpec) -> tuple[Canvas, tuple | None]:
    """The level canvas the scene is drawn into, and the maps (H, W) float32 for ``cv2.remap`` that
    take it to the image (lens distortion, and the mount's tilt), or None when it is the image."""
    if not imaging.tilted:
        return camera.canvas, camera.distortion_maps if camera.has_distortion else None
    K = camera.K
    # Tilted ideal pixel -> level ideal pixel: the inverse of the homography K R K^-1.
    to_level = K @ tilt_rotation(imaging.pitch_deg, imaging.roll_deg).T @ np.linalg.inv(K)

    def level_of(px: np.ndarray) -> np.ndarray:
        ideal = camera.undistort_pixels(px)
        h = np.column_stack([ideal, np.ones(len(ideal))]) @ to_level.T
        return h[:, :2] / h[:, 2:3]

    w, h = camera.width, camera.height
    t = np.linspace(0.0, 1.0, 257)
    border = np.concatenate([np.column_stack([t * (w - 1), np.zeros_like(t)]),
                             np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                             np.column_stack([np.zeros_like(t), t * (h - 1)]),
                             np.column_stack([np.full_like(t, w - 1), t * (h - 1)])])
    seen = level_of(border)
    u0, v0 = (int(math.floor(c)) - 2 for c in seen.min(axis=0))
    u1, v1 = (int(math.ceil(c)) + 2 for c in seen.max(axis=0))
    canvas = Canvas(u0, v0, u1 - u0 + 1, v1 - v0 + 1)
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    level = level_of(np.column_stack([uu.ravel(), vv.ravel()]))
    mx = (level[:, 0] - u0).reshape(h, w).astype(np.float32)
    my = (level[:, 1] - v0).reshape(h, w).astype(np.float32)
    return canvas, (mx, my)


def _robot_body(robot: RobotSpec | tuple[int, float, float, Sequence[int]]) -> _Body:
    if isinstance(robot, RobotSpec):
        return _Body(robot.radius_m, robot.marker_height_m, np.asarray(robot.color_bgr, dtype=np.float32))
    _, radius, height, color = robot
    return _Body(float(radius), float(height), np.asarray(color, dtype=np.float32))


def _background(height: int, width: int, horizon_row: float) -> np.ndarray:
    """The empty scene: wall above the horizon row, floor below, the horizon anti-aliased."""
    rows = np.arange(height, dtype=np.float64)
    floor_part = np.clip(rows + 0.5 - horizon_row, 0.0, 1.0)[:, None]
    col = np.asarray(WALL_BGR, dtype=float) * (1 - floor_part) + np.asarray(FLOOR_BGR, dtype=float) * floor_part
    return np.ascontiguousarray(np.broadcast_to(np.rint(col)[:, None, :], (height, width, 3)).astype(np.uint8))


def _in_front(bearing: float, alpha: float) -> bool:
    """True when some of the cylinder's bearings (``bearing`` +- ``alpha``) lie in front of the camera."""
    return abs(bearing) - alpha < math.pi / 2 - 1e-9


def _near_distance(dist: float, bearing: float, radius: float, theta: float) -> float:
    """Planar distance along the ray at bearing ``theta`` to the near side of a circle."""
    delta = theta - bearing
    return dist * math.cos(delta) - math.sqrt(max(radius * radius - (dist * math.sin(delta)) ** 2, 0.0))


def _farther_first(p: tuple, q: tuple) -> int:
    """Order two views (dist, bearing, body, angular half width) far to near.

    Centre distance orders disjoint circles that do not overlap in bearing well
    enough (any order is right); where they overlap, compare the near-side
    distances along a shared ray, which is exact for disjoint cylinders.
    """
    (dp, bp, op, ap), (dq, bq, oq, aq) = p, q
    lo, hi = max(bp - ap, bq - aq), min(bp + ap, bq + aq)
    if lo < hi:
        mid = 0.5 * (lo + hi)
        sp, sq = _near_distance(dp, bp, op.radius_m, mid), _near_distance(dq, bq, oq.radius_m, mid)
    else:
        sp, sq = dp, dq
    return -1 if sp > sq else (1 if sp < sq else 0)


_F32 = np.float32
_K_HALF, _K_ZERO, _K_ONE = _F32(0.5), _F32(0.0), _F32(1.0)
_K_EDGE = _F32(1.0 - 1e-6)  # numpy compares the float32 coverage with this constant cast to float32


def _columns_loop(table, starts, cx, fx, fy, cy, mount, shaded):  # pragma: no cover - compiled
    """Renderer._draw's per-column geometry of its cylinders, object ``k`` = row ``k`` of ``table``
    (first column, u_left, u_right, dist, bearing, radius, height, colour) over columns
    ``starts[k]..starts[k+1]``: each column's pixel column, horizontal coverage, top and bottom rows
    and colour (unshaded; shaded: the surface normal at the near point, for ``lambert_shade``), and
    the highest top and lowest bottom of them all. The same float64 arithmetic in numpy's order, so
    the same numbers where the transcendental functions are the C library's (numpy's are, but on CPUs
    with AVX-512, where they may differ in the last bit; the float32 rows and coverage would almost
    never notice)."""
    n = starts[-1]
    u = np.empty(n, np.int64)
    h_cov, y_top, y_bot = np.empty(n, np.float32), np.empty(n, np.float32), np.empty(n, np.float32)
    colors, colors_u8 = np.empty((n, 3), np.float32), np.empty((n, 3), np.uint8)
    n_fwd, n_left = np.empty(n if shaded else 0), np.empty(n if shaded else 0)
    bottom_scale, unshaded = fy * mount, 1.0 - SHADING
    top, bottom = math.inf, -math.inf
    for k in range(len(starts) - 1):
        i0, u_left, u_right, dist, bearing, radius, height = table[k, 0], table[k, 1], table[k, 2], \
            table[k, 3], table[k, 4], table[k, 5], table[k, 6]
        for i in range(starts[k], starts[k + 1]):
            uf = i0 + np.float64(i - starts[k])
            a, b = max(uf - 0.5, u_left), min(uf + 0.5, u_right)
            u[i] = np.int64(uf)
            h_cov[i] = np.float32(b - a)
            theta = -math.atan((0.5 * (a + b) - cx) / fx)
            delta = theta - bearing
            r_sin = dist * math.sin(delta)
            chord = math.sqrt(max(radius * radius - r_sin * r_sin, 0.0))
            near = dist * math.cos(delta) - chord
            z_near = max(near * math.cos(theta), _MIN_FORWARD)
            y_top[i] = np.float32(cy - fy * (height - mount) / z_near)
            y_bot[i] = np.float32(cy + bottom_scale / z_near)
            top, bottom = min(top, np.float64(y_top[i])), max(bottom, np.float64(y_bot[i]))
            if shaded:
                n_fwd[i] = (near * math.cos(theta) - dist * math.cos(bearing)) / radius
                n_left[i] = (near * math.sin(theta) - dist * math.sin(bearing)) / radius
            else:
                shade = unshaded + SHADING * (chord / radius)
                for c in range(3):
                    colors[i, c] = np.float32(table[k, 7 + c] * shade)
                    colors_u8[i, c] = np.uint8(np.rint(colors[i, c]))
    return u, h_cov, y_top, y_bot, colors, colors_u8, n_fwd, n_left, top, bottom


def _paint_loop(img, u, y_top, y_bot, h_cov, colors, colors_u8, starts):  # pragma: no cover - compiled
    """Renderer._draw's blending of its cylinders' columns into ``img``, one object after another in the
    order of ``starts`` (its levels' order): the same float32 arithmetic in the same order, so the
    same pixels. Objects of one level share no column, and an object's blended pixels and its plain
    fill never overlap, so blending object by object gives what numpy's level by level does."""
    hgt = img.shape[0]
    big = np.int64(1) << 40
    for k in range(len(starts) - 1):
        c0, c1 = starts[k], starts[k + 1]
        t_hi, b_lo = -big, big  # rows m0..m1 covered in every inner column: a plain fill
        for i in range(c0, c1):
            if not h_cov[i] < _K_EDGE:
                t_hi = max(t_hi, np.int64(np.floor(y_top[i] + _K_HALF)))
                b_lo = min(b_lo, np.int64(np.ceil(y_bot[i] - _K_HALF)))
        for i in range(c0, c1):
            j_top, j_bot = np.int64(np.floor(y_top[i] + _K_HALF)), np.int64(np.ceil(y_bot[i] - _K_HALF))
            split = (not h_cov[i] < _K_EDGE) and t_hi + 2 <= b_lo
            col = u[i]
            for part in range(2):
                if part == 0:
                    lo, hi = max(j_top, 0), min(t_hi if split else j_bot, hgt - 1)
                elif split:
                    lo, hi = max(b_lo, 0), min(j_bot, hgt - 1)
                else:
                    break
                for row in range(lo, hi + 1):
                    rowf = _F32(row)
                    cover = min(max(min(rowf + _K_HALF, y_bot[i]) - max(rowf - _K_HALF, y_top[i]), _K_ZERO), _K_ONE)
                    cover = cover * h_cov[i]
                    keep = _K_ONE - cover
                    for c in range(3):
                        paint = cover * colors[i, c] + _K_HALF
                        img[row, col, c] = np.uint8(_F32(img[row, col, c]) * keep + paint)
        k0 = c0 + (1 if h_cov[c0] < _K_EDGE else 0)
        k1 = c1 - (1 if h_cov[c1 - 1] < _K_EDGE else 0)
        m0, m1 = max(t_hi + 1, 0), min(b_lo - 1, hgt - 1)
        if k1 > k0 and m1 >= m0:
            for row in range(m0, m1 + 1):
                for i in range(k0, k1):
                    for c in range(3):
                        img[row, u[i], c] = colors_u8[i, c]


_paint_compiled = compiled(_paint_loop)
_columns_compiled = compiled(_columns_loop)
