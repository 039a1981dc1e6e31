"""A fast synthetic camera: what a robot's level camera sees of cylinders on a flat floor.

The scene is a flat floor (below the horizon), a plain wall/sky above it, robots
(vertical cylinders of their identity colour over their whole height) and
obstacles (dark grey vertical cylinders). Every silhouette is computed in closed
form per image column and drawn with its exact fractional pixel coverage, so the
depth estimator can measure heights to a fraction of a pixel.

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

from swarm_formation.core.camera import PinholeCamera
from swarm_formation.core.scenario import RobotSpec

WALL_BGR = (190, 190, 190)  # the plain wall/sky above the horizon: light, unsaturated
FLOOR_BGR = (135, 135, 135)  # the floor: mid grey, unsaturated
SHADING = 0.15  # cylinders darken by up to this fraction towards their limbs (Lambert-like)
_PIXEL = np.dtype((np.void, 3))  # a BGR pixel as one item
_MIN_FORWARD = 1e-6  # rays closer than this to the image plane are not drawn (m)


@dataclass(frozen=True)
class _Body:
    """One drawable cylinder."""

    radius_m: float
    height_m: float
    color: np.ndarray  # (3,) float32 BGR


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
    """

    def __init__(self, camera: PinholeCamera, mount_height_m: float,
                 robots: Sequence[RobotSpec | tuple[int, float, float, Sequence[int]]],
                 obstacles: Sequence[tuple[np.ndarray, float]] = (),
                 obstacle_height_m: float = 0.3, obstacle_color_bgr: Sequence[int] = (40, 40, 40)) -> None:
        self.camera = camera
        self.mount_height_m = float(mount_height_m)
        self._robots = [_robot_body(r) for r in robots]
        obstacle_color = np.asarray(obstacle_color_bgr, dtype=np.float32)
        self._obstacles = [_Body(float(r), float(obstacle_height_m), obstacle_color) for _, r in obstacles]
        self._obstacle_xy = np.array([np.asarray(c, dtype=float) for c, _ in obstacles]).reshape(-1, 2)
        for body in self._robots + self._obstacles:
            if body.height_m <= self.mount_height_m:
                raise ValueError(f"object height {body.height_m:g} m must exceed the camera height "
                                 f"{self.mount_height_m:g} m")
        canvas = camera.canvas
        # The ideal camera drawn into the canvas: the same rays, shifted pixel origin.
        self._cx = camera.cx - canvas.u0
        self._cy = camera.cy - canvas.v0
        self._background = _background(canvas.height, canvas.width, self._cy)
        self._distort: tuple[np.ndarray, np.ndarray] | None = None
        if camera.has_distortion:
            self._distort = cv2.convertMaps(*camera.distortion_maps, cv2.CV_16SC2)

    # ------------------------------------------------------------------ frame

    def render(self, cam_xy: np.ndarray, cam_yaw_world: float, robot_xy: np.ndarray,
               exclude_index: int | None = None, rng: np.random.Generator | None = None,
               noise_std: float = 0.0) -> np.ndarray:
        """One camera frame.

        Parameters
        ----------
        cam_xy : (2,) camera position, world frame (m).
        cam_yaw_world : camera yaw in the world frame (rad).
        robot_xy : (M, 2) robot centres, world frame (m), in the order given at construction.
        exclude_index : row of ``robot_xy`` that is the camera's own robot (not drawn), or None.
        rng, noise_std : additive Gaussian pixel noise of this std (intensity levels), if both given.

        Returns
        -------
        (height, width, 3) uint8 BGR image.
        """
        robot_xy = np.asarray(robot_xy, dtype=float).reshape(-1, 2)
        if len(robot_xy) != len(self._robots):
            raise ValueError(f"robot_xy has {len(robot_xy)} rows, the renderer has {len(self._robots)} robots")
        keep = [i for i in range(len(self._robots)) if i != exclude_index]
        bodies = [self._robots[i] for i in keep] + self._obstacles
        centres = np.concatenate([robot_xy[keep], self._obstacle_xy])
        img = self._background.copy()
        if bodies:
            c, s = math.cos(cam_yaw_world), math.sin(cam_yaw_world)
            d = centres - np.asarray(cam_xy, dtype=float)
            fwd = d[:, 0] * c + d[:, 1] * s
            left = -d[:, 0] * s + d[:, 1] * c
            views = [(math.hypot(f, l), math.atan2(l, f), b)
                     for f, l, b in zip(fwd.tolist(), left.tolist(), bodies)]
            views = [v for v in views if v[0] > v[2].radius_m and _in_front(v[1], v[2].radius_m / v[0])]
            # Painter's order, far to near: exact for disjoint cylinders (see _farther_first).
            self._draw(img, sorted(views, key=cmp_to_key(_farther_first)))
        if self._distort is not None:
            img = cv2.remap(img, self._distort[0], self._distort[1], cv2.INTER_LINEAR)
        if rng is not None and noise_std > 0:
            noisy = img + rng.normal(0.0, noise_std, img.shape).astype(np.float32)
            img = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
        return img

    def _draw(self, img: np.ndarray, views: list[tuple[float, float, _Body]]) -> None:
        """Blend cylinders (dist m, bearing rad, body), in this order, into the canvas ``img``.

        The per-column silhouettes of all objects are computed in one vectorised
        pass; each object then touches only its own region of interest.
        """
        fx, fy, cx, cy = self.camera.fx, self.camera.fy, self._cx, self._cy
        hgt, wid = img.shape[:2]
        spans, params = [], []
        for dist, bearing, body in views:
            alpha = math.asin(body.radius_m / dist)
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


def _in_front(bearing: float, sin_alpha: float) -> bool:
    """True when some of the cylinder's bearings lie in front of the camera."""
    return abs(bearing) - math.asin(sin_alpha) < math.pi / 2 - 1e-9


def _near_distance(dist: float, bearing: float, radius: float, theta: float) -> float:
    """Planar distance along the ray at bearing ``theta`` to the near side of a circle."""
    delta = theta - bearing
    return dist * math.cos(delta) - math.sqrt(max(radius * radius - (dist * math.sin(delta)) ** 2, 0.0))


def _farther_first(p: tuple, q: tuple) -> int:
    """Order two views (dist, bearing, body) far to near.

    Centre distance orders disjoint circles that do not overlap in bearing well
    enough (any order is right); where they overlap, compare the near-side
    distances along a shared ray, which is exact for disjoint cylinders.
    """
    (dp, bp, op), (dq, bq, oq) = p, q
    ap, aq = math.asin(op.radius_m / dp), math.asin(oq.radius_m / dq)
    lo, hi = max(bp - ap, bq - aq), min(bp + ap, bq + aq)
    if lo < hi:
        mid = 0.5 * (lo + hi)
        sp, sq = _near_distance(dp, bp, op.radius_m, mid), _near_distance(dq, bq, oq.radius_m, mid)
    else:
        sp, sq = dp, dq
    return -1 if sp > sq else (1 if sp < sq else 0)
