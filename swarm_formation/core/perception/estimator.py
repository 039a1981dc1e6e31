"""Single-view depth estimation: robots and obstacles from one level camera image.

The estimator knows only a-priori facts: the camera, its mounting height, each
robot's marker colour, height and radius, and the obstacles' colour and height.

Method (docs/PERCEPTION.md has the full story):

1. Every object is a vertical cylinder taller than the camera, so every object
   crosses the horizon row ``y = cy`` of the (undistorted) image. Segmenting that
   one row into robot colours, obstacle and background gives each visible object
   as a run of columns.
2. The silhouette of a cylinder seen by a level camera is bounded by two vertical
   lines (its tangent planes). Their sub-pixel columns come from the fractional
   coverage of the edge pixels; the centre's bearing is the mean of the two
   tangent bearings. A marker's edge is sought where its colour class ends (a
   dark obstacle behind a shadowed marker has the stronger step farther out).
3. In the column of the centre bearing, the object's image height ``h`` (sub-pixel,
   from the coverage of its top and bottom pixels) gives the optical depth of the
   cylinder's near side ``Z = a_y H / h``; the range to the centre is
   ``Z / cos(bearing) + r``. An obstacle's radius follows from its angular
   half-width alpha: ``sin(alpha) = R / (s + R)``, ``s`` the near-side distance.
4. Partial views: a side is *free* when it borders the background, or a farther
   object. A robot with one free side is placed with its known radius: tangent to
   the free side's line and through the near-side point measured in its innermost
   visible column. A robot with no free side, an obstacle with a hidden side, and
   any object whose top or bottom leaves the image are dropped.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from swarm_formation.core.compiled import compiled
from swarm_formation.core.errors import CameraError
from swarm_formation.core.perception.camera import PinholeCamera
from swarm_formation.core.perception.detections import OBSTACLE, ROBOT, Detection
from swarm_formation.core.scenario import Scenario

MIN_RUN_PX = 3  # narrower runs on the horizon row are noise or slivers: ignored
HUE_TOLERANCE_DEG = (6.0, 25.0)  # a marker's hue tolerance: half the gap to the nearest other, within these
ROBOT_SATURATION_FRACTION = 0.5  # a robot's pixel has at least this part of its marker's saturation
ROBOT_CHROMA_MIN = 20.0  # ... and at least this chroma (levels): darker colours are too noisy to tell
OBSTACLE_VALUE_MARGIN = 40.0  # obstacle pixels are at most this much brighter than the obstacle colour
HORIZON_ROWS = 3  # rows around the horizon averaged for the runs (less noise; every object covers them)
EDGE_CONTRAST = 50.0  # L1 (sum over B, G, R) difference across two pixels that marks an edge
EDGE_PURE = 0.03  # a pixel within this fraction of the inside colour is pure inside
EDGE_FLAT = 0.2  # an edge's blur ends where a pixel is within this fraction of pure inside or outside
MAX_SHADE_SLOPE = 0.1  # a side's shading changes its colour by at most this fraction per pixel
EDGE_BAND = (8, 16)  # pixels before and after an edge's first step searched for its ends
RAMP_PX = EDGE_BAND[1] - 5  # a smeared step's length is followed this far (its outer reference stays in the band)
SIDE_DEPTH = 10  # a side's profile starts this many pixels inside its run
SIDE_REACH = 3  # a marker's edge starts at most this many pixels beyond where its class ends
WEAK_STEP, WEAK_STEP_MIN = 0.4, 12.0  # a weak edge's step: this part of its contrast, at least these levels
SMEAR_STEP = 1.0 / 6.0  # a smeared side's step: this part of the contrast across its class's end (6 px)
MAX_PITCH_DEG = 4.0  # a mount tilted more than this is not told apart from a wrong edge: dropped
_MAX_PITCH_TAN = math.tan(math.radians(MAX_PITCH_DEG))
TOUCH_PX = 3  # runs whose ends are at most this many columns apart touch: one may hide the other
LUMA_ERROR, CHROMA_ERROR = 2.0, 6.0  # expected error (levels) of an edge's brightness and of its colour
THIRD_COLOUR = 25.0  # levels (L2) off the two-colour line that reveal a third colour in an edge's window
FIT_COLUMNS = 5  # adjacent columns whose edges are fitted by lines (averages resampling error and noise)
SIDE_CHECK_PX = 2.5  # a detection's silhouette sides lie within this of the measured free sides, or it is dropped
WIDTH_CHECK_PX = 2.0  # ... and, both sides free, its width within this of the measured width
HEIGHT_CHECK_PX = 2.0  # the image height in each measured column: within this of the detection's there
PARTIAL_INSET = 2  # columns between a hidden side's first measured column and the run's end
CHECK_SPAN = 0.6  # ... in the columns within this part of its half-width from its centre
MIN_PARTIAL_PX = 8  # a robot seen from one side only needs this many columns (the edges' blur stays clear)
# A whole robot's bottom edge, measured again in the frame's JPEG blocks (_block_bottoms):
BLOCK_PX = 8  # JPEG codes 8-row blocks (its 4:2:2 chroma blocks are 8 rows by 16 columns), from the image's top
BLOCK_REACH = 2.0  # the bottom's blur reaches this far (px) either side of where it was first measured
BLOCK_SPAN = 8  # columns either side of each fit column averaged with it (a chroma block is 16 wide)
BLOCK_CONTRAST = 10.0  # levels of colour between the marker and the floor below which the first measure stays
_FIT_STEPS = np.arange(FIT_COLUMNS)
_BAND = np.arange(-EDGE_BAND[0], EDGE_BAND[1] + 1)
_RAMP = np.arange(RAMP_PX)
_BAND_IN = np.arange(EDGE_BAND[0])[:, None]  # band rows before the edge's first step
_BAND_OUT = np.arange(EDGE_BAND[0] + 1, EDGE_BAND[0] + EDGE_BAND[1] + 1)[:, None]  # and after it
_LUMA = np.array([0.114, 0.587, 0.299], dtype=np.float32)  # BT.601 luma of a BGR pixel
_BACKGROUND, _INVALID = -1, -2


@dataclass(frozen=True)
class MarkerModel:
    """What a robot's estimator knows about one other robot."""

    robot_id: int
    color_bgr: tuple[int, int, int]
    height_m: float  # marker (body) height H
    radius_m: float


@dataclass(slots=True)
class _Run:
    """One object's columns on the horizon row (canvas columns)."""

    cls: int  # index into the classes: markers first, then the obstacle class
    first: int
    last: int
    u_left: float  # sub-pixel silhouette sides (canvas columns)
    u_right: float
    left_free: bool
    right_free: bool
    touch_left: bool  # the next run on that side starts within TOUCH_PX: the two may occlude each other
    touch_right: bool


class DepthEstimator:
    """Detects robots and obstacles in one image of a level camera.

    Parameters
    ----------
    camera : PinholeCamera
    mount_height_m : float
        Camera height above the floor (m), below every object's height.
    markers : list of MarkerModel
        The robots that may be seen.
    obstacle_color_bgr : (3,) ints
        The obstacles' colour (dark grey).
    obstacle_height_m : float
        The obstacles' one known height (m).
    """

    def __init__(self, camera: PinholeCamera, mount_height_m: float, markers: Sequence[MarkerModel],
                 obstacle_color_bgr: Sequence[int] = (40, 40, 40), obstacle_height_m: float = 0.3) -> None:
        self.camera = camera
        self.mount_height_m = float(mount_height_m)
        self.markers = list(markers)
        heights = [m.height_m for m in self.markers] + [float(obstacle_height_m)]
        if min(heights) <= self.mount_height_m:
            raise CameraError(f"every object must be taller than the camera ({self.mount_height_m:g} m): "
                              f"got {min(heights):g} m")
        self._heights = np.array(heights)
        self._height_list = [float(h) for h in heights]  # per-object arithmetic on floats: no numpy scalars
        self._cam_fx, self._cam_fy, self._cam_cx = camera.fx, camera.fy, camera.cx  # properties: read once
        self._n_markers = len(self.markers)
        self.obstacle_color_bgr = tuple(int(c) for c in obstacle_color_bgr)
        hues, sats, chroma = [], [], []
        for m in self.markers:
            b, g, r = (c / 255.0 for c in m.color_bgr)
            h, sat, _ = colorsys.rgb_to_hsv(r, g, b)
            hues.append(h * 360.0)
            sats.append(sat)
            chroma.append(max(m.color_bgr) - min(m.color_bgr))
        self._hues = np.array(hues, dtype=np.float32)
        self._hue_tol = _hue_tolerances(self._hues)
        self._sat_min = np.array(sats, dtype=np.float32) * ROBOT_SATURATION_FRACTION
        obstacle_chroma = max(obstacle_color_bgr) - min(obstacle_color_bgr)
        robot_chroma = min(chroma) * ROBOT_SATURATION_FRACTION if chroma else 255.0
        self._obstacle_chroma_max = 0.5 * (obstacle_chroma + max(robot_chroma, ROBOT_CHROMA_MIN))
        self._obstacle_value_max = max(obstacle_color_bgr) + OBSTACLE_VALUE_MARGIN
        self._table = self._class_table()
        canvas = camera.canvas
        self._u0, self._v0, self._cy = canvas.u0, canvas.v0, camera.cy - canvas.v0
        self._row = int(round(self._cy))  # a canvas row every object fully covers
        self._rows = self._row + np.arange(HORIZON_ROWS) - HORIZON_ROWS // 2
        self._rows_span = (float(self._rows[0]) - 0.5, float(self._rows[-1]) + 0.5)  # what every edge must pass
        if camera.has_distortion:
            m1, m2, valid = camera.undistortion_maps
            self._maps: tuple[np.ndarray, np.ndarray] | None = (m1, m2)
            self._row_maps = (m1[self._rows].copy(), m2[self._rows].copy())
            self._valid_row = valid[self._rows].all(axis=0)
            # Per canvas column: the rows the distorted image sees (a scan stops there).
            any_valid = valid.any(axis=0)
            self._top_valid = np.where(any_valid, valid.argmax(axis=0), canvas.height)
            self._bot_valid = np.where(any_valid, canvas.height - 1 - valid[::-1].argmax(axis=0), -1)
        else:
            self._maps = None
            self._valid_row = np.ones(canvas.width, dtype=bool)
            self._top_valid = np.zeros(canvas.width, dtype=np.int64)
            self._bot_valid = np.full(canvas.width, canvas.height - 1, dtype=np.int64)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> DepthEstimator:
        """The estimator every robot of ``scenario`` runs (it knows all markers)."""
        markers = [MarkerModel(r.id, r.color_bgr, r.marker_height_m, r.radius_m) for r in scenario.robots]
        return cls(PinholeCamera.from_spec(scenario.camera), scenario.camera.mount_height_m, markers,
                   scenario.obstacle_color_bgr, scenario.obstacle_height_m)

    # ------------------------------------------------------------------ frame

    def warm_up(self) -> None:
        """Estimate one synthetic frame (a marker standing on the floor's grey, straight ahead) so that every
        compiled loop is loaded before the first real frame: numba's first call in a process costs most of
        a second of CPU, and a real-time robot would answer its first frames that late."""
        cam = self.camera
        img = np.full((cam.height, cam.width, 3), 135, np.uint8)
        c0, r0 = cam.width // 2, int(round(cam.cy))
        half_w, half_h = max(4, cam.width // 16), max(4, cam.height // 8)
        img[max(0, r0 - half_h):r0 + half_h, c0 - half_w:c0 + half_w] = self.markers[0].color_bgr
        self.estimate(img)

    def estimate(self, image: np.ndarray, camera_yaw_body_rad: float = 0.0, stamp_s: float = 0.0) -> list[Detection]:
        """Detections (body frame) of the robots and obstacles in one image.

        Parameters
        ----------
        image : (height, width, 3) uint8 BGR image of this camera.
        camera_yaw_body_rad : yaw of the camera relative to the body x axis (rad).
        stamp_s : capture time, copied into the detections (s).
        """
        self._check(image)
        row = self._horizon_row(image)
        cls = self._classify(row)
        runs = self._runs(cls)
        if not runs:
            return []
        # Edges are measured, FIT_COLUMNS at a time, around the centre (the full fit) and next to each
        # side that is not free (depth order and one-sided fits); all in one pass with the sides.
        groups: list[tuple[int, str, int, int, int]] = []  # run, 'C' | 'L' | 'R', start, lo, hi
        half = FIT_COLUMNS // 2
        for n, run in enumerate(runs):
            lo, hi = run.first + 1, run.last - 1
            if not run.left_free:  # PARTIAL_INSET in: clear of the blur of the object beside it
                groups.append((n, "L", min(lo + PARTIAL_INSET, hi - FIT_COLUMNS + 1), lo, hi))
            if not run.right_free:
                groups.append((n, "R", max(hi - FIT_COLUMNS + 1 - PARTIAL_INSET, lo), lo, hi))
            # A side that is not free now may become free in _resolve_occlusions only if it touches.
            if (run.left_free or run.touch_left) and (run.right_free or run.touch_right):
                # Around the centre bearing of the classified ends (the measured sides refine it below).
                uc = self._centre_column(run)
                groups.append((n, "C", int(round(min(max(uc, lo), hi))) - half, lo, hi))
        if groups:
            start, lo_g, hi_g = np.array([g[2:] for g in groups], dtype=np.int64).T
            cols = np.minimum(np.maximum(start[:, None] + _FIT_STEPS, lo_g[:, None]), hi_g[:, None])
            col_cls = np.repeat([runs[g[0]].cls for g in groups], FIT_COLUMNS)
        else:
            cols, col_cls = np.zeros((0, FIT_COLUMNS), dtype=np.int64), np.zeros(0, dtype=np.int64)
        grey = _grey_axis(row, cls)  # the edges' and the bottoms' grey
        y_top, y_bot = self._measure(image, row, cls, grey, runs, cols.ravel(), col_cls)
        # Per run and kind: (canvas column, near-side optical depth Z (m), or NaN).
        depths: list[dict[str, tuple[float, float]]] = [{} for _ in runs]
        if groups:
            where = np.array([self._centre_column(runs[n]) if kind == "C" else float(min(max(start + half, lo), hi))
                              for n, kind, start, lo, hi in groups])
            if self._maps is None:
                y_bot = self._block_bottoms(image, grey, runs, groups, cols, where, y_top, y_bot)
            x = cols - where[:, None]
            fits = _line_fit_at(np.concatenate((x, x)), np.concatenate((y_top, y_bot)).reshape(-1, FIT_COLUMNS))
            tops, bots = fits[:len(x)], fits[len(x):]  # one call for both: row by row, the same numbers
            for (n, kind, _, _, _), u, t, b in zip(groups, where.tolist(), tops.tolist(), bots.tolist()):
                depths[n][kind] = (u, self._near_depth(runs[n].cls, t, b))
        self._resolve_occlusions(runs, depths)
        out = []
        for run, d in zip(runs, depths):
            det = self._detect(run, d, camera_yaw_body_rad, stamp_s)
            if det is None:
                continue
            # An obstacle run that is not one cylinder is obstacles merged in the image: kept as it is (one
            # obstacle, too wide; dropping it, or putting its near side at the nearest depth in it, changed
            # the robots' avoidance of Fig. 6: docs/PERCEPTION.md).
            if det.kind == OBSTACLE or self._consistent(run, d, det, camera_yaw_body_rad):
                out.append(det)
        return out

    def _check(self, image: np.ndarray) -> None:
        cam = self.camera
        if not isinstance(image, np.ndarray):
            raise CameraError(f"image must be a numpy array, got {type(image).__name__}")
        if image.dtype != np.uint8:
            raise CameraError(f"image must be uint8 bgr8, got dtype {image.dtype}")
        if image.shape != (cam.height, cam.width, 3):
            raise CameraError(f"image shape {image.shape} does not match the camera ({cam.height}, {cam.width}, 3)")

    # ------------------------------------------------------------------ horizon row

    def _class_table(self) -> np.ndarray:
        """Class of every colour quantised to 5 bits per channel (a 32768-entry lookup table).

        A marker's class needs its hue (within half the gap to the nearest other marker's), half its
        saturation and ROBOT_CHROMA_MIN of chroma: saturation and hue do not change when shading,
        vignetting or exposure scale a colour. The obstacle class is unsaturated and dark.
        """
        levels = np.arange(32, dtype=np.float32) * 8.0 + 4.0
        b, g, r = np.meshgrid(levels, levels, levels, indexing="ij")
        bgr = np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1)
        value, chroma = bgr.max(axis=1), bgr.max(axis=1) - bgr.min(axis=1)
        table = np.full(len(bgr), _BACKGROUND, dtype=np.int8)
        table[(chroma <= self._obstacle_chroma_max) & (value <= self._obstacle_value_max)] = self._n_markers
        if self._n_markers:
            hsv = cv2.cvtColor(np.clip(bgr, 0, 255).astype(np.uint8)[None], cv2.COLOR_BGR2HSV_FULL)[0]
            hue = hsv[:, 0].astype(np.float32) * (360.0 / 256.0)
            sat = chroma / np.maximum(value, 1.0)
            diff = np.abs((hue[:, None] - self._hues[None, :] + 180.0) % 360.0 - 180.0)
            ok = ((diff <= self._hue_tol[None, :] + 360.0 / 512.0) & (sat[:, None] >= self._sat_min[None, :])
                  & (chroma[:, None] >= ROBOT_CHROMA_MIN))
            best = np.where(ok, diff, np.inf).argmin(axis=1)
            hit = ok[np.arange(len(bgr)), best]
            table[hit] = best[hit]
        return table

    def _classify(self, row: np.ndarray) -> np.ndarray:
        """Class per pixel of the horizon row (W, 3): marker index, the obstacle class, or background.

        A single pixel between two of one class takes their class (a noise spike).
        """
        if _classify_compiled is not None:  # the same classes, in a compiled loop
            return _classify_compiled(row, self._table, self._valid_row)
        q = (row // HORIZON_ROWS).astype(np.int32) >> 3
        cls = self._table[(q[:, 0] << 10) | (q[:, 1] << 5) | q[:, 2]].astype(np.int64)
        spike = np.flatnonzero((cls[:-2] == cls[2:]) & (cls[1:-1] != cls[:-2])) + 1
        cls[spike] = cls[spike - 1]
        cls[~self._valid_row] = _INVALID
        return cls

    def _runs(self, cls: np.ndarray) -> list[_Run]:
        """Object runs on the horizon row; their sub-pixel sides are set by :meth:`_measure`."""
        a, b, left_free, right_free, touch_left, touch_right = (
            _run_table(cls) if _run_table_compiled is None else _run_table_compiled(cls))
        return [_Run(c, f, la, f - 0.5, la + 0.5, *flags) for c, f, la, *flags in
                zip(cls[a].tolist(), a.tolist(), b.tolist(), left_free.tolist(), right_free.tolist(),
                    touch_left.tolist(), touch_right.tolist())]

    def _measure(self, image: np.ndarray, row: np.ndarray, cls: np.ndarray, grey: np.ndarray, runs: list[_Run],
                 cols: np.ndarray, col_cls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every edge of the frame in one pass: the runs' sides on the horizon row (set in ``runs``) and
        the top and bottom (canvas rows, NaN where not seen) of the object in each of ``cols``.

        The profiles are :func:`_measure_inputs`'. Above the horizon the background is the far wall, on
        the horizon row the far floor and wall; below it, the floor at the object's foot. A marker's edge
        is sought near where its class ends in the profile (:func:`_edges`); ``grey`` is the image's grey
        axis (:func:`_grey_axis`).
        """
        a = np.array([r.first for r in runs], dtype=np.int64)
        b = np.array([r.last for r in runs], dtype=np.int64)
        m, n = len(runs), len(cols)
        if self._maps is None:
            src, src_cols = image, cols
        else:  # undistort only these columns
            m1, m2 = (np.ascontiguousarray(mp.take(cols, axis=1)) for mp in self._maps)
            src, src_cols = cv2.remap(image, m1, m2, cv2.INTER_LINEAR), np.arange(n)
        r0 = self._row
        s, prof, start, seen, is_marker, far, side, ends, crossed = _measure_inputs_fast(
            src, src_cols, cols, row, cls, a, b, col_cls, r0, self._top_valid, self._bot_valid, self._table,
            self._n_markers, int(self._rows[0]), int(self._rows[-1]))
        length = _edges_fast(prof, start, seen, is_marker, grey, far, side, ends, self._table, self._n_markers)
        # A column whose object does not cover all the rows the runs were classified on (a far object
        # whose edge reaches the horizon under a tilted mount) has no edges to measure from there.
        if crossed.any():
            length[2 * m:] = np.where(np.concatenate((crossed, crossed)), np.nan, length[2 * m:])
        # A side whose edge is not found in its profile keeps its run's end, as classified.
        for run, s_left, s_right, l_left, l_right in zip(runs, s[:m].tolist(), s[m:].tolist(), length[:m].tolist(),
                                                         length[m:2 * m].tolist()):
            run.u_left = run.first - 0.5 if math.isnan(l_left) else s_left + 0.5 - l_left
            run.u_right = run.last + 0.5 if math.isnan(l_right) else s_right - 0.5 + l_right
        return r0 + 0.5 - length[2 * m:2 * m + n], r0 - 0.5 + length[2 * m + n:]

    def _block_bottoms(self, image: np.ndarray, grey: np.ndarray, runs: list[_Run],
                       groups: list[tuple[int, str, int, int, int]], cols: np.ndarray, where: np.ndarray,
                       y_top: np.ndarray, y_bot: np.ndarray) -> np.ndarray:
        """The bottoms of the robots seen whole (their centre groups), measured again in whole JPEG blocks.

        JPEG keeps colour coarse: a marker's bottom over the grey floor, measured on colour, came out
        tenths of a pixel off, systematic with the edge's phase in its block. What it keeps well is each
        block's mean (its DC term, the finest quantised). So the window is widened to the whole blocks
        the edge's blur can reach, BLOCK_REACH around where it was first measured, with the inside and
        outside colours the means of the two blocks above it and the two below; each of its rows is
        averaged over BLOCK_SPAN columns either side (within the run) so that the chroma blocks' own
        means dominate, and the average's bias from the bottom's curvature (the near side's depth grows
        off the centre: ``y = y_c - kappa du^2``, ``kappa = a_y h_c cos^3(bearing) / (2 r a_x^2)``) is
        added back. Without JPEG it is one more window sum, as exact. A distorted image is undistorted
        per column (no blocks there): its first measure stays. So does a bottom whose blocks leave the
        image, whose blocks above reach past the object's top (a far robot), or whose colour contrast is
        below BLOCK_CONTRAST.
        """
        pick = [g for g, (n, kind, _, _, _) in enumerate(groups) if kind == "C" and runs[n].cls < self._n_markers]
        if not pick:
            return y_bot
        fx, fy, hc = self._cam_fx, self._cam_fy, self.mount_height_m
        params = []  # per picked group: its index, the run's columns to average over, centre column, curvature
        for g in pick:
            n, _, _, lo, hi = groups[g]
            u = float(where[g])
            params.append((g, lo, hi, u, fy * hc * math.cos(self._bearing(u)) ** 3
                           / (2.0 * self.markers[runs[n].cls].radius_m * fx * fx)))
        gi, lo, hi, uc, kappa = zip(*params)
        return _block_bottoms_fast(image, cols, y_top, y_bot, np.array(gi), np.array(lo), np.array(hi),
                                   np.array(uc), np.array(kappa), grey)

    def _resolve_occlusions(self, runs: list[_Run], depths: list[dict[str, tuple[float, float]]]) -> None:
        """Where two runs touch, the nearer object's side is free and the farther one's hidden."""
        for n, (left, right) in enumerate(zip(runs[:-1], runs[1:])):
            if not left.touch_right or "R" not in depths[n] or "L" not in depths[n + 1]:
                continue  # apart, or background between them: both sides were classified from it
            z_left, z_right = depths[n]["R"][1], depths[n + 1]["L"][1]
            left.right_free = bool(z_left < z_right)  # NaN (an edge out of the image) compares False: hidden
            right.left_free = bool(z_right < z_left)

    # ------------------------------------------------------------------ columns

    def _centre_column(self, run: _Run) -> float:
        """Canvas column of the mean of the two tangent bearings (NaN for a side cut by the border)."""
        b = 0.5 * (self._bearing(run.u_left) + self._bearing(run.u_right))
        return self._cam_cx - self._cam_fx * math.tan(b) - self._u0

    def _bearing(self, u: float) -> float:
        """Planar bearing (rad) of canvas column ``u`` (``PinholeCamera.bearing_of_column``, for one float)."""
        return -math.atan((u + self._u0 - self._cam_cx) / self._cam_fx)

    def _horizon_row(self, image: np.ndarray) -> np.ndarray:
        """The sum (Wc, 3) int16 of the canvas's HORIZON_ROWS rows at the horizon (HORIZON_ROWS times
        their mean: every profile is measured in these units), undistorted if the lens distorts."""
        if self._maps is None:
            rows = image[self._rows[0]:self._rows[-1] + 1]
        else:
            rows = cv2.remap(image, *self._row_maps, cv2.INTER_LINEAR)
        if _row_sum_compiled is not None:  # sums of small integers: exact in any order
            return _row_sum_compiled(rows)
        return rows.sum(axis=0, dtype=np.int16)

    def _consistent(self, run: _Run, depths: dict[str, tuple[float, float]], det: Detection,
                    cam_yaw: float) -> bool:
        """Whether the detection, drawn back into the image, gives what was measured.

        Its silhouette's sides (bearings centre +- asin(r / range)) lie within SIDE_CHECK_PX of
        the measured free sides (its width within WIDTH_CHECK_PX of theirs when both are free: for a
        robot of known radius the width is a second measure of the range) and do not end inside the
        run on a hidden one; a robot seen from one side spans MIN_PARTIAL_PX at least. In every column
        measured (the centre, next to a hidden side) within CHECK_SPAN of its half-width from its
        centre, the image height is within HEIGHT_CHECK_PX of the cylinder's there; no column
        measured lies outside its silhouette. (Robots only: see :meth:`estimate` for obstacles.)
        What fails was not one cylinder seen where it stands (an edge taken from another object, a
        view too narrow to measure): a robot is dropped.
        """
        rng = det.range_m
        if not (math.isfinite(rng) and rng > det.radius_m > 0.0):
            return False
        theta = math.remainder(det.bearing_rad - cam_yaw, 2.0 * math.pi)  # the camera frame's bearing
        alpha = math.asin(det.radius_m / rng)
        u_left, u_right = self._column(theta + alpha), self._column(theta - alpha)
        if not (math.isfinite(u_left) and math.isfinite(u_right)):
            return False
        tol = SIDE_CHECK_PX
        if run.left_free and abs(u_left - run.u_left) > tol or not run.left_free and u_left > run.u_left + tol:
            return False
        if run.right_free and abs(u_right - run.u_right) > tol or not run.right_free and u_right < run.u_right - tol:
            return False
        if run.left_free and run.right_free:
            if abs((u_right - u_left) - (run.u_right - run.u_left)) > WIDTH_CHECK_PX:
                return False
        elif run.last - run.first + 1 < MIN_PARTIAL_PX:
            return False
        height = self._height_list[run.cls]
        for u, z in depths.values():
            if not z > 0:
                continue  # an edge not seen in a column the detection does not rest on
            t = self._bearing(u)
            off = t - theta
            if abs(off) > CHECK_SPAN * alpha:
                if abs(off) < alpha:
                    continue  # near a limb the cylinder's height changes too fast to compare
                return False
            inner = det.radius_m ** 2 - (rng * math.sin(off)) ** 2
            z_pred = (rng * math.cos(off) - math.sqrt(inner)) * math.cos(t)
            if abs(self._cam_fy * height * (1.0 / z - 1.0 / z_pred)) > HEIGHT_CHECK_PX:
                return False
        return True

    def _column(self, bearing: float) -> float:
        """Canvas column of a planar bearing (rad); NaN behind the camera."""
        if not abs(bearing) < 0.5 * math.pi:
            return math.nan
        return self._cam_cx - self._cam_fx * math.tan(bearing) - self._u0

    # ------------------------------------------------------------------ geometry

    def _near_depth(self, cls: int, y_top: float, y_bot: float) -> float:
        """Optical depth Z (m) of the near side of an object of class ``cls`` whose silhouette spans
        canvas rows ``y_top`` .. ``y_bot`` in one column (NaN if they do not fit its height).

        With the camera level, ``Z = a_y H / h``. A camera pitched by a small, unknown angle (a mount
        that is not exactly level) moves both edges: their elevations A and B then satisfy
        ``tan(A - e) = (H - h_c) / Z`` and ``tan(B - e) = -h_c / Z``. Solving for the pitch e and Z
        gives the depth whatever the pitch, and the same Z for a level camera. An object whose
        edges imply a pitch beyond MAX_PITCH_DEG, or that does not cover the rows the runs were
        classified on, was not measured where it stands (NaN).
        """
        top, bottom = self._height_list[cls] - self.mount_height_m, self.mount_height_m
        fy, cy = self._cam_fy, self._cy
        if not (y_top < self._rows_span[0] and y_bot > self._rows_span[1]):
            return math.nan
        ta, tb = (cy - y_top) / fy, (cy - y_bot) / fy  # tangents of the edges' elevations
        # bottom tan(A - e) + top tan(B - e) = 0 as a quadratic in t = tan e.
        q2 = -(bottom * tb + top * ta)
        q1 = (top + bottom) * (ta * tb - 1.0)
        q0 = bottom * ta + top * tb
        disc = q1 * q1 - 4.0 * q2 * q0
        if not disc >= 0.0:  # also NaN
            return math.nan
        t = -2.0 * q0 / (q1 - math.sqrt(disc))  # the small root (q1 < 0)
        if abs(t) > _MAX_PITCH_TAN:
            return math.nan
        den = ta - t
        return top * (1.0 + ta * t) / den if den > 0 else math.nan

    def _detect(self, run: _Run, depths: dict[str, tuple[float, float]], cam_yaw: float,
                stamp: float) -> Detection | None:
        """The detection of one run, or None when its view cannot give a right range.

        ``depths`` maps 'C' (centre), 'L', 'R' (next to a hidden side) to (canvas column, near-side
        optical depth Z in m).
        """
        is_robot = run.cls < self._n_markers
        if run.left_free and run.right_free:
            uc, z_c = depths["C"]
            if not z_c > 0:  # NaN: the top or bottom left the image
                return None
            bearing = self._bearing(uc)
            near = z_c / math.cos(bearing)  # planar distance to the near side
            if is_robot:
                radius = self.markers[run.cls].radius_m
            else:
                half = 0.5 * (self._bearing(run.u_left) - self._bearing(run.u_right))
                sin_a = math.sin(half)
                radius = near * sin_a / (1.0 - sin_a)  # sin(alpha) = R / (near + R)
            rng = near + radius
        elif is_robot and (run.left_free or run.right_free):
            # One free side: the tangent line on that side and the near-side point measured next to
            # the hidden side fix the centre, given the known radius.
            radius = self.markers[run.cls].radius_m
            u_m, z_m = depths["R" if run.left_free else "L"]
            if not z_m > 0:
                return None
            theta_m = self._bearing(u_m)
            s_m = z_m / math.cos(theta_m)
            theta_e = self._bearing(run.u_left if run.left_free else run.u_right)
            centre = _tangent_circle(theta_e, theta_m, s_m, radius, inward=-1.0 if run.left_free else 1.0)
            if centre is None:
                return None
            rng, bearing = math.hypot(*centre), math.atan2(centre[1], centre[0])
        else:
            return None
        b = bearing + cam_yaw
        p = np.array([rng * math.cos(b), rng * math.sin(b)])
        if is_robot:
            return Detection(ROBOT, self.markers[run.cls].robot_id, p, radius, stamp)
        return Detection(OBSTACLE, 0, p, radius, stamp)


def _hue_tolerances(hues: np.ndarray) -> np.ndarray:
    """Per marker hue (deg): half the hue gap to the nearest other marker, within HUE_TOLERANCE_DEG."""
    if len(hues) < 2:
        return np.full(len(hues), HUE_TOLERANCE_DEG[1], dtype=np.float32)
    gap = np.abs((hues[:, None] - hues[None, :] + 180.0) % 360.0 - 180.0)
    np.fill_diagonal(gap, 360.0)
    return np.clip(0.5 * gap.min(axis=1), *HUE_TOLERANCE_DEG).astype(np.float32)


def _grey_axis(row: np.ndarray, cls: np.ndarray) -> np.ndarray:
    """Unit (3,) direction of grey in this image: the mean background colour on the horizon row
    (the background is unsaturated; a white-balance error tints it). (1, 1, 1) / sqrt 3 when
    there is too little background to tell."""
    if _background_mean_compiled is not None:  # the same sums: of integers, exact in any order
        count, mean = _background_mean_compiled(row, cls)
    else:
        bg = cls == _BACKGROUND
        count = np.count_nonzero(bg)
        mean = row[bg].mean(axis=0) if count else None
    if count < 16:
        return np.full(3, 1.0 / math.sqrt(3.0), dtype=np.float32)
    return (mean / max(math.sqrt(mean.dot(mean)), 1e-6)).astype(np.float32)  # np.linalg.norm's bits, cheaper


def _run_table(cls: np.ndarray) -> tuple[np.ndarray, ...]:
    """The object runs of the class row ``cls``: first and last columns, free sides, touching sides."""
    width = len(cls)
    change = np.flatnonzero(np.diff(cls)) + 1
    first = np.concatenate(([0], change))
    last = np.concatenate((change, [width])) - 1
    keep = (cls[first] >= 0) & (last - first + 1 >= MIN_RUN_PX)
    a, b = first[keep], last[keep]
    left_free, right_free = _free_sides(cls, a, b)
    touch_left = np.append(False, a[1:] - b[:-1] <= TOUCH_PX)
    touch_right = np.append(touch_left[1:], False)
    return a, b, left_free, right_free, touch_left, touch_right


def _free_sides(cls: np.ndarray, first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per run (columns ``first..last`` of the class row ``cls``): is each side free?

    A side is free when two background pixels follow it, directly or after a sliver of fewer
    than MIN_RUN_PX pixels of other objects: an object that shows only a sliver beside a wide run
    is behind it (were it in front, all of it would show). A side at the image border, or next
    to a wide run, is not free (occlusions between runs are resolved later, from depths).
    """
    n = len(cls)
    bg = cls == _BACKGROUND
    pair = np.zeros(n, dtype=bool)
    pair[1:] = bg[1:] & bg[:-1]  # pixel i and i - 1 are background
    idx = np.arange(n)
    # Nearest background pair left of each pixel (its right pixel), and right of it (its left pixel).
    left_pair = np.maximum.accumulate(np.where(pair, idx, -n))
    right_pair = np.minimum.accumulate(np.where(pair, idx - 1, 2 * n)[::-1])[::-1]
    invalid = np.concatenate(([0], np.cumsum(cls == _INVALID)))  # invalid[i]: count in cls[:i]
    j = left_pair[np.maximum(first - 1, 0)]
    left = (first > 0) & (j >= 0) & (first - 1 - j < MIN_RUN_PX) & (invalid[first] == invalid[np.maximum(j, 0)])
    k = right_pair[np.minimum(last + 1, n - 1)]
    right = (last < n - 1) & (k < n) & (k - last - 1 < MIN_RUN_PX) & (invalid[np.minimum(k, n)] == invalid[last + 1])
    return left, right


def _edges(prof: np.ndarray, start: np.ndarray, seen: np.ndarray, marker: np.ndarray, grey: np.ndarray,
           far: np.ndarray, side: np.ndarray, ends: np.ndarray, table: np.ndarray, n_markers: int) -> np.ndarray:
    """:func:`_edge_length` of every profile; a marker's edge starting within SIDE_REACH of ``ends``.

    A step farther out is another object's: a shadowed or dim marker in front of a dark obstacle has a
    weaker step than the obstacle's own far side or top. Not found there, the edge is sought again
    with a step of WEAK_STEP of the contrast across its class's end; a column's then without the
    reach (its top or bottom beyond where the class ends: a marker darkened towards its edge), a
    side's keeps its classified end.
    """
    k = len(prof)
    limited = ends >= 0
    last = np.where(limited, ends + SIDE_REACH, k)
    step = np.full(len(ends), EDGE_CONTRAST * HORIZON_ROWS, dtype=np.float32)
    length = _edge_length(prof, start, seen, marker, grey, far=far, extrapolate=side, last=last, step=step)
    weak = np.flatnonzero(limited & np.isnan(length) & (ends < k - SIDE_REACH - 1))
    if len(weak):
        at = ends[weak]
        beyond = prof[at + SIDE_REACH + 1, weak]
        across = np.abs(beyond.astype(np.int32) - prof[np.maximum(at - 2, 0), weak]).sum(axis=1)
        low = np.maximum(WEAK_STEP * across, WEAK_STEP_MIN * HORIZON_ROWS).astype(np.float32)
        # Not against another marker: two markers' colours meet in JPEG's coarse chroma, a step too
        # blurred to place (the side keeps its classified end).
        q = (beyond // HORIZON_ROWS).astype(np.int32) >> 3
        beyond_cls = table[(q[:, 0] << 10) | (q[:, 1] << 5) | q[:, 2]]
        # A side whose contrast would make the weak step no weaker than the full one has no two-pixel step at
        # all: a smeared edge (motion blur, a shadowed limb), sought at a step scaled to its span.
        smeared = (low >= step[weak]) & side[weak]
        low = np.where(smeared, np.maximum(SMEAR_STEP * across, WEAK_STEP_MIN * HORIZON_ROWS),
                       low).astype(np.float32)
        keep = ((low < step[weak]) | smeared) & ((beyond_cls < 0) | (beyond_cls >= n_markers))
        weak, low = weak[keep], low[keep]
    if len(weak):
        length[weak] = _edge_length(np.ascontiguousarray(prof[:, weak]), start[weak], seen[weak],
                                    marker[weak], grey, far=far[weak], extrapolate=side[weak],
                                    last=last[weak], step=low)
    lost = np.flatnonzero(limited & np.isnan(length) & ~side)
    if len(lost):
        length[lost] = _edge_length(np.ascontiguousarray(prof[:, lost]), start[lost], seen[lost],
                                    marker[lost], grey, far=far[lost], extrapolate=side[lost],
                                    last=np.full(len(lost), k, dtype=np.int64), step=step[lost])
    return length


def _measure_inputs(src: np.ndarray, src_cols: np.ndarray, cols: np.ndarray, row: np.ndarray, cls: np.ndarray,
                    a: np.ndarray, b: np.ndarray, col_cls: np.ndarray, r0: int, top_valid: np.ndarray,
                    bot_valid: np.ndarray, table: np.ndarray, n_markers: int, row_a: int,
                    row_b: int) -> tuple[np.ndarray, ...]:
    """What :func:`_edges` measures, for runs ``a..b`` (their first and last columns on the
    class row ``cls``) and the canvas columns ``cols`` (objects of class ``col_cls``, read from ``src`` at
    ``src_cols``): the side profiles' first columns ``s`` (left sides, then right sides), and per profile
    (left sides, right sides, columns up, columns down) its pixels (:func:`_profiles`), the index its
    edge is sought from, the last index the image shows, whether it is a marker's, whether its background
    is far, whether it is a side, and where its marker's class ends (:func:`_class_ends`); and per column
    whether it changes by more than EDGE_CONTRAST between the rows ``row_a`` and ``row_b`` (its object does
    not cover all the rows the runs were classified on).

    A side's profile runs outwards along the horizon row ``row`` from SIDE_DEPTH pixels inside its run
    (or its middle); a column's two run up and down from the horizon row ``r0``.
    """
    width = len(cls)
    m, n = len(a), len(cols)
    depth = np.minimum(SIDE_DEPTH, (b - a) // 2)
    s = np.concatenate((a + depth, b - depth))  # the side profiles' first columns: left sides, right sides
    out = np.concatenate((-np.ones_like(a), np.ones_like(b)))
    k_side = np.arange(SIDE_DEPTH + EDGE_BAND[1] + 4)
    colsp = s[None, :] + out[None, :] * k_side[:, None]  # (Ks, 2m)
    clipped = np.minimum(np.maximum(colsp, 0), width - 1)
    valid = (colsp >= 0) & (colsp < width) & (cls[clipped] != _INVALID)
    seen_side = np.where(valid.all(axis=0), len(k_side) - 1, valid.argmin(axis=0) - 1)
    prof = _profiles(src, src_cols, row[clipped], r0)
    seen = np.concatenate((seen_side, r0 - top_valid[cols], bot_valid[cols] - r0))
    start = np.concatenate((np.tile(depth, 2) - 2, np.zeros(2 * n, dtype=np.int64)))
    marker = col_cls < n_markers
    run_marker = cls[a] < n_markers
    is_marker = np.concatenate((np.tile(run_marker, 2), marker, marker))
    far = np.concatenate((np.ones(2 * m + n, dtype=bool), np.zeros(n, dtype=bool)))
    side = np.concatenate((np.ones(2 * m, dtype=bool), np.zeros(2 * n, dtype=bool)))
    # Where each marker's class ends in its profiles: the sides' from the runs, the columns' classified here.
    ends = np.concatenate((np.where(np.tile(run_marker, 2), np.tile(depth, 2), -1),
                           _class_ends(prof[:, 2 * m:], table, np.tile(col_cls, 2), n_markers)))
    crossed = np.abs(src[row_b].take(src_cols, axis=0).astype(np.int16)
                     - src[row_a].take(src_cols, axis=0)).sum(axis=1) > EDGE_CONTRAST
    return s, prof, start, seen, is_marker, far, side, ends, crossed


def _class_ends(prof: np.ndarray, table: np.ndarray, col_cls: np.ndarray, n_markers: int) -> np.ndarray:
    """Per column profile (K, n, 3) of a marker of class ``col_cls`` (n,): the last index before two
    pixels in a row of another class (-1 for other objects' profiles, K where its class never ends)."""
    out = np.full(prof.shape[1], -1, dtype=np.int64)
    mk = np.flatnonzero(col_cls < n_markers)
    if len(mk):
        q = (prof[:, mk] // HORIZON_ROWS).astype(np.int32) >> 3
        other = table[(q[..., 0] << 10) | (q[..., 1] << 5) | q[..., 2]] != col_cls[mk][None, :]
        gone = other[1:-1] & other[2:]  # row i + 1 and i + 2 of another class
        out[mk] = np.where(gone.any(axis=0), gone.argmax(axis=0), len(prof))
    return out


def _profiles(src: np.ndarray, src_cols: np.ndarray, side: np.ndarray, r0: int) -> np.ndarray:
    """One block of profiles (K, Ns + 2 n, 3) int16, each padded with its last pixel: the side
    profiles ``side`` (Ks, Ns, 3) int16 of the horizon row, then up and then down from row ``r0`` in
    the columns ``src_cols`` of ``src`` (H, W, 3) uint8, in the horizon row's units."""
    strip = src.take(src_cols, axis=1)
    up, down = strip[r0::-1], strip[r0:]
    k = max(len(up), len(down), len(side))
    ns, n = side.shape[1], len(src_cols)
    prof = np.empty((k, ns + 2 * n, 3), np.int16)
    for c0, p, scale in ((0, side, 1), (ns, up, HORIZON_ROWS), (ns + n, down, HORIZON_ROWS)):
        c1 = c0 + p.shape[1]
        np.multiply(p, scale, out=prof[:len(p), c0:c1], dtype=np.int16, casting="unsafe")
        prof[len(p):, c0:c1] = prof[len(p) - 1:len(p), c0:c1]
    return prof


def _edge_length(prof: np.ndarray, start: np.ndarray, seen: np.ndarray, marker: np.ndarray,
                 grey: np.ndarray, *, far: np.ndarray, extrapolate: np.ndarray, last: np.ndarray,
                 step: np.ndarray) -> np.ndarray:
    """Per profile: how far its object covers it, in pixels, to a fraction of a pixel.

    ``prof`` (K, n, 3) runs outwards, from inside an object (index 0, covered) across its edge;
    the edge's first step (an L1 change above ``step`` (n,) across two pixels, twice in a row) is
    sought from index ``start`` (n,) to ``last`` (n,), within ``seen`` (n,), the last index the
    image shows; while the change keeps its direction the step goes on (a smeared edge), and the
    coarse outer reference that finds the window lies past it. The edge is blurred (optics,
    motion, resampling, compression): its window runs from after the last pure inside pixel
    before the step to before the first pure outside one after it (or a nearly pure one, where
    noise hides every pure one). Each window pixel is a mix of the inside colour (the two pixels
    before the window) and the outside colour (the two after it), and its coverage is its
    projection between them; the sum (unclipped, so noise averages out) is the blur-free edge's
    position for any symmetric blur.

    An obstacle's edge is projected on the colour difference. A ``marker``'s (n,) edge is measured
    on colour alone (orthogonal to the ``grey`` axis: any grey beside a marker, floor texture or a
    dark obstacle's strip just beyond its edge, counts as outside), except against a ``far``
    background (the wall above the horizon, the row at the horizon): there brightness (luma) and
    colour are weighted by the square of their contrast over their expected error (JPEG keeps
    brightness sharp, colour coarse and subsampled), colour alone if a third colour shows in the
    window. With ``extrapolate`` the inside colour's level is extrapolated linearly into the
    window (a side's shading changes it towards the limb).

    Returns (n,) the covered length from index 0's inner border; NaN where no edge is seen.
    """
    k, n = prof.shape[:2]
    cols = np.arange(n)
    diff = np.abs(prof[2:] - prof[:-2])
    d = diff[:, :, 0] + diff[:, :, 1] + diff[:, :, 2]  # (K - 2, n): the step across index j + 1
    big = d > step[None, :]
    first = big[:-1] & big[1:]  # two in a row: not a noise spike
    at = np.arange(1, k - 2)[:, None]
    first &= (at >= start[None, :]) & (at <= last[None, :])
    found = first.any(axis=0)
    e = first.argmax(axis=0) + 1  # (n,) the first pixel of the edge's step
    # How long the step goes on (a smeared edge: motion blur) in the direction it began (not an edge of
    # another object just beyond): its outer reference lies beyond it.
    at = np.minimum(e[None, :] - 1 + _RAMP[:, None], len(big) - 1)
    turn = (prof[at + 2, cols[None, :]] - prof[at, cols[None, :]]).astype(np.int64)  # (R, n, 3)
    dot = (turn * turn[:1]).sum(axis=2)
    same = (dot > 0) & (4 * dot * dot > (turn * turn).sum(axis=2) * (turn[:1] * turn[:1]).sum(axis=2))
    q_out = np.maximum(np.cumprod(big[at, cols[None, :]] & same, axis=0).sum(axis=0) + 1, 4)
    idx = np.minimum(np.maximum(e[None, :] + _BAND[:, None], 0), k - 1)
    band = prof[idx, cols[None, :]].astype(np.float32)  # (B, n, 3), band[EDGE_BAND[0]] is pixel e
    i0 = EDGE_BAND[0]
    g = _projected(band, band[i0 - 3], band[i0 + q_out, cols], marker, grey)  # coarse coverage: the window
    inner, outer = g[:i0], g[i0 + 1:]
    rows_in, rows_out = _BAND_IN, _BAND_OUT
    pure = np.where(inner >= 1.0 - EDGE_PURE, rows_in, -k).max(axis=0)
    nearly = np.where(inner >= 1.0 - EDGE_FLAT, rows_in, -k).max(axis=0)
    a = np.where(pure >= nearly - 2, pure, nearly)  # band row of the last inside reference
    pure_out = np.where(np.abs(outer) <= EDGE_PURE, rows_out, k).min(axis=0)
    nearly_out = np.where(outer <= EDGE_FLAT, rows_out, k).min(axis=0)
    b = np.minimum(pure_out, nearly_out + 2)  # band row of the first outside reference
    # The outside reference must be seen; a side's may be the image's last column when that pixel is pure
    # outside (a robot whole but close to the image side).
    seen_out = (e + b - i0 < np.minimum(seen, k - 1)) | (extrapolate & (e + b - i0 == seen) & (seen < k - 1)
                                                       & (b == pure_out))
    ok = found & (a >= 1) & (b <= len(band) - 2) & (e + a - i0 >= 0) & seen_out
    a, b = np.where(ok, a, i0 - 1), np.where(ok, b, i0 + 1)
    j_a = a - i0
    in_a, in_b, out_a, out_b = band[a, cols], band[a - 1, cols], band[b, cols], band[b + 1, cols]
    # Two references of one side that differ (another object or edge right there): the nearer alone.
    split_in = np.abs(in_a - in_b).sum(axis=1) > step
    split_out = np.abs(out_a - out_b).sum(axis=1) > step
    inside = np.where(split_in[:, None], in_a, 0.5 * (in_a + in_b))
    outside = np.where(split_out[:, None], out_a, 0.5 * (out_a + out_b))
    span = inside - outside
    ok &= np.abs(span).sum(axis=1) > step  # an edge of some contrast
    # Each window pixel's coverage is linear in its colour: h = pixel . v - c.
    chroma = _direction(span, marker, grey)  # colour alone for a marker: its edge's direction, and its contrast
    v = chroma / _norm(span, chroma)[:, None]
    if far.any() and marker.any():
        # A third colour (a strip of another object, clutter) in the window or between the outside
        # references: a pixel off the line between the inside and the outside colour. A dark obstacle's
        # strip between a shadowed marker's top and the wall behind both lies anywhere in the window.
        unit = span / np.maximum(np.sqrt((span * span).sum(axis=1)), 1e-6)[:, None]
        rest = band - outside[None]
        off2 = (rest * rest).sum(axis=2) - ((rest * unit[None]).sum(axis=2)) ** 2
        band_rows = np.arange(len(band))[:, None]
        in_window = (band_rows >= np.minimum(a + 1, b - 1)[None, :]) & (band_rows <= (b + 1)[None, :])
        third = (in_window & (off2 > (THIRD_COLOUR * HORIZON_ROWS) ** 2)).any(axis=0)
        dy = span @ _LUMA
        wy = (dy / LUMA_ERROR) ** 2
        wc = (chroma ** 2).sum(axis=1) / CHROMA_ERROR ** 2
        w = np.where(marker & far & ~third, wy / (wy + wc + 1e-12), 0.0)
        v = (1.0 - w[:, None]) * v + w[:, None] * _LUMA[None, :] / np.where(np.abs(dy) > 1e-3, dy, 1.0)[:, None]
    # A marker's side: projected orthogonally to the marker's own colour (the inside reference's) where that
    # leaves more contrast than colour alone (against a bright background): its shading, which changes
    # steeply towards the limb (a lit side), then does not move the edge.
    limb = marker & extrapolate
    if limb.any():
        m_hat = inside / np.maximum(np.sqrt((inside * inside).sum(axis=1)), 1e-6)[:, None]
        v_limb = span - (span * m_hat).sum(axis=1)[:, None] * m_hat
        contrast = (span * v_limb).sum(axis=1)  # the squared contrast orthogonal to the marker's colour
        limb &= contrast > (chroma * chroma).sum(axis=1)
        v = np.where(limb[:, None], v_limb / np.maximum(contrast, 1.0)[:, None], v)
    c = (outside * v).sum(axis=1)
    h = np.einsum("bnc,nc->bn", band, v) - c[None, :]
    rows = np.arange(len(band))[:, None]
    if extrapolate.any():
        # The level of the inside colour at each window pixel: the line through the four pixels
        # ending at the last inside reference, its slope kept within MAX_SHADE_SLOPE.
        fit = np.minimum(np.maximum(a[None, :] + np.arange(-3, 1)[:, None], 0), len(band) - 1)
        x = np.arange(-1.5, 2.0, dtype=np.float32)[:, None]
        slope = np.clip((x * h[fit, cols[None, :]]).sum(axis=0) / 5.0, -MAX_SHADE_SLOPE, MAX_SHADE_SLOPE)
        slope = np.where(extrapolate & ~limb, slope, 0.0)  # a marker's side is projected free of shading
        h = h / np.maximum(1.0 + slope[None, :] * (rows - a[None, :] + 0.5), 0.5)  # references at a - 0.5
    cover = np.where((rows > a[None, :]) & (rows < b[None, :]), h, 0.0).sum(axis=0)
    ok &= (cover > -0.5) & (cover < b - a - 0.5)  # the edge lies in its window
    return np.where(ok, e + j_a + 1 + cover, np.nan)


def _direction(span: np.ndarray, chroma: np.ndarray, grey: np.ndarray) -> np.ndarray:
    """Projection directions (n, 3): ``span`` itself, or orthogonal to ``grey`` where ``chroma``."""
    along = span @ grey
    return span - np.where(chroma, along, 0.0)[:, None] * grey[None, :]


def _norm(span: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The projection of ``span`` on ``direction`` (n,), kept away from 0 (a colour step of no contrast)."""
    return np.maximum((span * direction).sum(axis=1), 1.0)


def _projected(pixels: np.ndarray, ref_in: np.ndarray, ref_out: np.ndarray, chroma: np.ndarray,
               grey: np.ndarray) -> np.ndarray:
    """Coverage of ``pixels`` (P, n, 3) between the colours ``ref_in`` and ``ref_out`` (n, 3), unclipped."""
    span = _direction(ref_in - ref_out, chroma, grey)
    norm = _norm(ref_in - ref_out, span)
    return (_dot(pixels, span) - (ref_out * span).sum(axis=1)[None, :]) / norm[None, :]


def _dot(pixels: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Per pixel (P, n, 3) the dot product with ``vec`` (n, 3): (P, n)."""
    return np.einsum("pnc,nc->pn", pixels, vec)


def _block_bottoms(image: np.ndarray, cols: np.ndarray, y_top: np.ndarray, y: np.ndarray, group: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray, uc: np.ndarray, kappa: np.ndarray, grey: np.ndarray) -> np.ndarray:
    """The bottoms ``y`` (n FIT_COLUMNS,) of the fit columns ``cols`` (n, FIT_COLUMNS), those of the groups
    ``group`` (k,) measured again in whole JPEG blocks (DepthEstimator._block_bottoms); each stays where it
    cannot be (its blocks above reach within BLOCK_REACH of its top ``y_top``, or leave the image). Per
    group: ``lo``, ``hi`` the run's columns to average over, ``uc`` the robot's centre column, ``kappa``
    its bottom's curvature; ``grey``: the image's grey axis."""
    out = y.astype(np.float64)
    grey = grey.astype(np.float64)
    height = image.shape[0]
    for g, c_lo, c_hi, u_c, kap in zip(group.tolist(), lo.tolist(), hi.tolist(), uc.tolist(), kappa.tolist()):
        for i in range(g * FIT_COLUMNS, (g + 1) * FIT_COLUMNS):
            yb, col = float(y[i]), int(cols.flat[i])
            if not math.isfinite(yb):
                continue
            b_lo = math.floor((yb - BLOCK_REACH + 0.5) / BLOCK_PX)
            b_hi = math.floor((yb + BLOCK_REACH + 0.5) / BLOCK_PX)
            top, w0, w1 = BLOCK_PX * (b_lo - 2), BLOCK_PX * b_lo, BLOCK_PX * (b_hi + 1)
            end = w1 + 2 * BLOCK_PX
            c0, c1 = max(col - BLOCK_SPAN, c_lo), min(col + BLOCK_SPAN, c_hi)
            if not top >= y_top[i] + BLOCK_REACH or end > height or c1 < c0:  # also a NaN top
                continue
            mean = image[top:end, c0:c1 + 1].astype(np.float64).mean(axis=1)  # (rows, 3)
            colour = mean - np.outer(mean @ grey, grey)  # orthogonal to grey: the floor's texture drops out
            inside, outside = colour[:w0 - top].mean(axis=0), colour[w1 - top:].mean(axis=0)
            span = inside - outside
            dd = float(span @ span)
            if dd < BLOCK_CONTRAST ** 2:
                continue
            cover = float(((colour[w0 - top:w1 - top] - outside) @ span).sum()) / dd
            du2 = (np.arange(c0, c1 + 1) - u_c) ** 2
            out[i] = w0 - 0.5 + cover + kap * (float(du2.mean()) - (col - u_c) ** 2)
    return out


def _line_fit_at(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per row of ``x``, ``y`` (n, k) float64: the least-squares line through the points, at x = 0.

    NaN where any y is NaN (an edge left the image).
    """
    if _line_fit_compiled is not None and x.shape[1] < 8:  # numpy sums fewer than 8 in order, as the loop
        return _line_fit_compiled(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64))
    xm, ym = x.mean(axis=1), y.mean(axis=1)
    dx = x - xm[:, None]
    var = (dx * dx).sum(axis=1)
    slope = np.where(var > 0, (dx * (y - ym[:, None])).sum(axis=1) / np.maximum(var, 1e-12), 0.0)
    return ym - slope * xm


def _tangent_circle(theta_e: float, theta_m: float, s_m: float, radius: float,
                    inward: float) -> tuple[float, float] | None:
    """Centre (x fwd, y left) of the circle of ``radius`` tangent to the ray at bearing ``theta_e``
    (on its ``inward`` side: -1 right, +1 left) whose near side is at distance ``s_m`` on the ray
    at bearing ``theta_m``. None if no such circle exists."""
    e = (math.cos(theta_e), math.sin(theta_e))
    n = (-inward * e[1], inward * e[0])  # unit normal towards the circle
    p = (s_m * math.cos(theta_m), s_m * math.sin(theta_m))
    ep = e[0] * p[0] + e[1] * p[1]
    disc = ep * ep - (p[0] ** 2 + p[1] ** 2) + 2.0 * radius * (n[0] * p[0] + n[1] * p[1])
    if disc < 0:
        return None
    t = ep + math.sqrt(disc)  # the circle beyond the point: the point is on its near side
    return (t * e[0] + radius * n[0], t * e[1] + radius * n[1])


# ---------------------------------------------------------------------- compiled loops
#
# _measure_inputs and _edges (its three passes of _edge_length, one profile at a time) in compiled
# loops: the numpy versions' cost is the fixed overhead of their array calls (a hundred and more a
# frame), not their data. The loops repeat numpy's arithmetic in its dtypes and order (float32 where
# it is float32, Python constants cast to float32 where numpy casts them; each pass's flags taken
# over its own profiles, as numpy measures each pass as one block), so both give the same numbers;
# test_estimator_fast_path.py checks them against each other.

_F32 = np.float32
_K_PURE_IN, _K_FLAT_IN = _F32(1.0 - EDGE_PURE), _F32(1.0 - EDGE_FLAT)
_K_PURE, _K_FLAT = _F32(EDGE_PURE), _F32(EDGE_FLAT)
_K_THIRD = _F32((THIRD_COLOUR * HORIZON_ROWS) ** 2)
_K_STEP = _F32(EDGE_CONTRAST * HORIZON_ROWS)
_K_LUMA_ERR, _K_CHROMA_ERR2 = _F32(LUMA_ERROR), _F32(CHROMA_ERROR ** 2)
_K_SLOPE = _F32(MAX_SHADE_SLOPE)
_K_L0, _K_L1, _K_L2 = (_F32(v) for v in _LUMA)
_K_ONE, _K_HALF, _K_FIVE = _F32(1.0), _F32(0.5), _F32(5.0)
_K_DY_MIN, _K_EPS_W, _K_EPS_UNIT = _F32(1e-3), _F32(1e-12), _F32(1e-6)
_K_X = (_F32(-1.5), _F32(-0.5), _F32(0.5), _F32(1.5))


def _edges_loop(prof, start, seen, marker, grey, far, side, ends, table,
                n_markers):  # pragma: no cover - compiled; the same as _edges
    k, n = prof.shape[0], prof.shape[1]
    nb = EDGE_BAND[0] + EDGE_BAND[1] + 1
    i0 = EDGE_BAND[0]
    g0, g1, g2 = grey[0], grey[1], grey[2]
    out = np.full(n, np.nan)
    band = np.empty((nb, 3), np.float32)
    g = np.empty(nb, np.float32)
    h = np.empty(nb, np.float32)
    todo = np.arange(n)
    steps = np.full(n, _K_STEP, np.float32)
    lasts = np.empty(n, np.int64)
    for p in range(n):
        lasts[p] = ends[p] + SIDE_REACH if ends[p] >= 0 else k
    for stage in range(3):
        if stage == 1:  # a marker's edge not found near its class's end: sought with a weak step
            kept = []
            for p in range(n):
                at = ends[p]
                if not (at >= 0 and np.isnan(out[p]) and at < k - SIDE_REACH - 1):
                    continue
                beyond = at + SIDE_REACH + 1
                across = 0
                for c in range(3):
                    across += abs(np.int32(prof[beyond, p, c]) - np.int32(prof[max(at - 2, 0), p, c]))
                low = np.float32(max(WEAK_STEP * across, WEAK_STEP_MIN * HORIZON_ROWS))
                smeared = low >= _K_STEP and side[p]
                if smeared:
                    low = np.float32(max(SMEAR_STEP * across, WEAK_STEP_MIN * HORIZON_ROWS))
                q0, q1, q2 = (prof[beyond, p, 0] // HORIZON_ROWS, prof[beyond, p, 1] // HORIZON_ROWS,
                              prof[beyond, p, 2] // HORIZON_ROWS)
                beyond_cls = table[((q0 >> 3) << 10) | ((q1 >> 3) << 5) | (q2 >> 3)]
                if (low < _K_STEP or smeared) and (beyond_cls < 0 or beyond_cls >= n_markers):
                    kept.append(p)
                    steps[p] = low
            todo = np.array(kept, np.int64)
        elif stage == 2:  # a column's still not found: without the reach, at the full step
            kept = []
            for p in range(n):
                if ends[p] >= 0 and np.isnan(out[p]) and not side[p]:
                    kept.append(p)
                    steps[p] = _K_STEP
                    lasts[p] = k
            todo = np.array(kept, np.int64)
        # As the numpy path, which measures each stage's profiles as one block: its flags are the block's.
        any_far = any_marker = any_side = False
        for p in todo:
            any_far = any_far or far[p]
            any_marker = any_marker or marker[p]
            any_side = any_side or side[p]
        far_marker = any_far and any_marker
        for p in todo:
            st, la = steps[p], lasts[p]
            # The edge's first step: two steps of contrast in a row, from index start on.
            found = False
            e = 1
            for j in range(max(start[p] - 1, 0), k - 3):
                d0 = (abs(prof[j + 2, p, 0] - prof[j, p, 0]) + abs(prof[j + 2, p, 1] - prof[j, p, 1])
                      + abs(prof[j + 2, p, 2] - prof[j, p, 2]))
                d1 = (abs(prof[j + 3, p, 0] - prof[j + 1, p, 0]) + abs(prof[j + 3, p, 1] - prof[j + 1, p, 1])
                      + abs(prof[j + 3, p, 2] - prof[j + 1, p, 2]))
                if j + 1 > la:
                    break
                if d0 > st and d1 > st and j + 1 >= start[p]:
                    found = True
                    e = j + 1
                    break
            # How long the step goes on in the direction it began: the coarse outer reference lies beyond it.
            run = 0
            j0 = min(e - 1, k - 3)
            f0 = np.int64(prof[j0 + 2, p, 0]) - np.int64(prof[j0, p, 0])
            f1 = np.int64(prof[j0 + 2, p, 1]) - np.int64(prof[j0, p, 1])
            f2 = np.int64(prof[j0 + 2, p, 2]) - np.int64(prof[j0, p, 2])
            for t in range(RAMP_PX):
                j = min(e - 1 + t, k - 3)
                t0 = np.int64(prof[j + 2, p, 0]) - np.int64(prof[j, p, 0])
                t1 = np.int64(prof[j + 2, p, 1]) - np.int64(prof[j, p, 1])
                t2 = np.int64(prof[j + 2, p, 2]) - np.int64(prof[j, p, 2])
                dot = t0 * f0 + t1 * f1 + t2 * f2
                if not ((abs(t0) + abs(t1)) + abs(t2) > st and dot > 0
                        and 4 * dot * dot > (t0 * t0 + t1 * t1 + t2 * t2) * (f0 * f0 + f1 * f1 + f2 * f2)):
                    break
                run += 1
            qo = i0 + max(run + 1, 4)
            for r in range(nb):
                q = min(max(e + r - i0, 0), k - 1)
                for c in range(3):
                    band[r, c] = _F32(prof[q, p, c])
            mk = marker[p]
            # Coarse coverage between band rows i0 - 3 and qo.
            r0 = band[i0 - 3, 0] - band[qo, 0]
            r1 = band[i0 - 3, 1] - band[qo, 1]
            r2 = band[i0 - 3, 2] - band[qo, 2]
            along = (r0 * g0 + r1 * g1) + r2 * g2
            if not mk:
                along = _F32(0.0)
            s0, s1, s2 = r0 - along * g0, r1 - along * g1, r2 - along * g2
            norm = max((r0 * s0 + r1 * s1) + r2 * s2, _K_ONE)
            cref = (band[qo, 0] * s0 + band[qo, 1] * s1) + band[qo, 2] * s2
            for r in range(nb):
                g[r] = (((band[r, 0] * s0 + band[r, 1] * s1) + band[r, 2] * s2) - cref) / norm
            pure, nearly = -k, -k
            for r in range(i0):
                if g[r] >= _K_PURE_IN:
                    pure = r
                if g[r] >= _K_FLAT_IN:
                    nearly = r
            a = pure if pure >= nearly - 2 else nearly
            pure_out, nearly_out = k, k
            for r in range(nb - 1, i0, -1):
                if abs(g[r]) <= _K_PURE:
                    pure_out = r
                if g[r] <= _K_FLAT:
                    nearly_out = r
            b = min(pure_out, nearly_out + 2)
            seen_out = (e + b - i0 < min(seen[p], k - 1)
                        or (side[p] and e + b - i0 == seen[p] and seen[p] < k - 1 and b == pure_out))
            ok = found and a >= 1 and b <= nb - 2 and e + a - i0 >= 0 and seen_out
            if not ok:
                a, b = i0 - 1, i0 + 1
            j_a = a - i0
            # References: the two pixels before the window, the two after it (the nearer alone if they differ).
            split_in = ((abs(band[a, 0] - band[a - 1, 0]) + abs(band[a, 1] - band[a - 1, 1]))
                        + abs(band[a, 2] - band[a - 1, 2])) > st
            split_out = ((abs(band[b, 0] - band[b + 1, 0]) + abs(band[b, 1] - band[b + 1, 1]))
                         + abs(band[b, 2] - band[b + 1, 2])) > st
            if split_in:
                in0, in1, in2 = band[a, 0], band[a, 1], band[a, 2]
            else:
                in0 = _K_HALF * (band[a, 0] + band[a - 1, 0])
                in1 = _K_HALF * (band[a, 1] + band[a - 1, 1])
                in2 = _K_HALF * (band[a, 2] + band[a - 1, 2])
            if split_out:
                o0, o1, o2 = band[b, 0], band[b, 1], band[b, 2]
            else:
                o0 = _K_HALF * (band[b, 0] + band[b + 1, 0])
                o1 = _K_HALF * (band[b, 1] + band[b + 1, 1])
                o2 = _K_HALF * (band[b, 2] + band[b + 1, 2])
            sp0, sp1, sp2 = in0 - o0, in1 - o1, in2 - o2
            if not ((abs(sp0) + abs(sp1)) + abs(sp2)) > st:
                ok = False
            along = (sp0 * g0 + sp1 * g1) + sp2 * g2
            if not mk:
                along = _F32(0.0)
            dc0, dc1, dc2 = sp0 - along * g0, sp1 - along * g1, sp2 - along * g2  # _direction(span)
            nv = max((sp0 * dc0 + sp1 * dc1) + sp2 * dc2, _K_ONE)
            v0, v1, v2 = dc0 / nv, dc1 / nv, dc2 / nv
            if far_marker:
                un = max(np.sqrt((sp0 * sp0 + sp1 * sp1) + sp2 * sp2), _K_EPS_UNIT)
                u0, u1, u2 = sp0 / un, sp1 / un, sp2 / un
                third = False
                for rr in range(min(a + 1, b - 1), b + 2):  # a third colour in the window or the references
                    q0, q1, q2 = band[rr, 0] - o0, band[rr, 1] - o1, band[rr, 2] - o2
                    pr = (q0 * u0 + q1 * u1) + q2 * u2
                    if ((q0 * q0 + q1 * q1) + q2 * q2) - pr * pr > _K_THIRD:
                        third = True
                dy = (sp0 * _K_L0 + sp1 * _K_L1) + sp2 * _K_L2
                wy = dy / _K_LUMA_ERR
                wy = wy * wy
                wc = ((dc0 * dc0 + dc1 * dc1) + dc2 * dc2) / _K_CHROMA_ERR2
                w = wy / ((wy + wc) + _K_EPS_W) if (mk and far[p] and not third) else _F32(0.0)
                dyn = dy if abs(dy) > _K_DY_MIN else _K_ONE
                w1 = _K_ONE - w
                v0 = w1 * v0 + (w * _K_L0) / dyn
                v1 = w1 * v1 + (w * _K_L1) / dyn
                v2 = w1 * v2 + (w * _K_L2) / dyn
            limb = False
            if mk and side[p]:  # a marker's side: orthogonal to its own colour where that has more contrast
                mn = max(np.sqrt((in0 * in0 + in1 * in1) + in2 * in2), _K_EPS_UNIT)
                m0, m1, m2 = in0 / mn, in1 / mn, in2 / mn
                sm = (sp0 * m0 + sp1 * m1) + sp2 * m2
                l0, l1, l2 = sp0 - sm * m0, sp1 - sm * m1, sp2 - sm * m2
                contrast = (sp0 * l0 + sp1 * l1) + sp2 * l2
                if contrast > (dc0 * dc0 + dc1 * dc1) + dc2 * dc2:
                    limb = True
                    nl = max(contrast, _K_ONE)
                    v0, v1, v2 = l0 / nl, l1 / nl, l2 / nl
            c = (o0 * v0 + o1 * v1) + o2 * v2
            for r in range(nb):
                h[r] = ((band[r, 0] * v0 + band[r, 1] * v1) + band[r, 2] * v2) - c
            if any_side:
                slope = _F32(0.0)
                if side[p] and not limb:
                    acc = _K_X[0] * h[min(max(a - 3, 0), nb - 1)]
                    for t in range(1, 4):
                        acc = acc + _K_X[t] * h[min(max(a - 3 + t, 0), nb - 1)]
                    slope = min(max(acc / _K_FIVE, -_K_SLOPE), _K_SLOPE)
                cover = 0.0
                for r in range(a + 1, b):
                    cover += np.float64(h[r]) / max(1.0 + np.float64(slope) * (np.float64(r - a) + 0.5), 0.5)
            else:
                cover32 = _F32(0.0)
                for r in range(a + 1, b):
                    cover32 += h[r]
                cover = np.float64(cover32)
            if ok and cover > -0.5 and cover < b - a - 0.5:
                out[p] = np.float64(e + j_a + 1) + cover
            else:
                out[p] = np.nan
    return out


def _measure_inputs_loop(src, src_cols, cols, row, cls, a, b, col_cls, r0, top_valid, bot_valid, table,
                         n_markers, row_a, row_b):  # pragma: no cover - compiled; the same as _measure_inputs
    width, height = cls.shape[0], src.shape[0]
    m, n = a.shape[0], cols.shape[0]
    ks, ns = SIDE_DEPTH + EDGE_BAND[1] + 4, 2 * m
    n_prof = ns + 2 * n
    s = np.empty(ns, np.int64)
    start = np.zeros(n_prof, np.int64)
    seen = np.empty(n_prof, np.int64)
    is_marker = np.empty(n_prof, np.bool_)
    far = np.zeros(n_prof, np.bool_)
    side = np.zeros(n_prof, np.bool_)
    ends = np.full(n_prof, -1, np.int64)
    crossed = np.zeros(n, np.bool_)
    k = max(r0 + 1, height - r0, ks)
    prof = np.empty((k, n_prof, 3), np.int16)
    for p in range(ns):  # the sides: along the horizon row, outwards
        r = p % m
        depth = min(SIDE_DEPTH, (b[r] - a[r]) // 2)
        out = -1 if p < m else 1
        s[p] = a[r] + depth if p < m else b[r] - depth
        start[p] = depth - 2
        run_marker = cls[a[r]] < n_markers
        is_marker[p] = run_marker
        far[p] = True
        side[p] = True
        if run_marker:
            ends[p] = depth
        seen[p] = ks - 1
        for i in range(ks):
            col = s[p] + out * i
            at = min(max(col, 0), width - 1)
            if seen[p] == ks - 1 and not (col >= 0 and col < width and cls[at] != _INVALID):
                seen[p] = i - 1
            for c in range(3):
                prof[i, p, c] = row[at, c]
        for i in range(ks, k):  # padded with its last pixel
            for c in range(3):
                prof[i, p, c] = prof[ks - 1, p, c]
    for q in range(n):  # the columns: up and down from the horizon row
        u = src_cols[q]
        up, down = ns + q, ns + n + q
        seen[up] = r0 - top_valid[cols[q]]
        seen[down] = bot_valid[cols[q]] - r0
        is_marker[up] = is_marker[down] = col_cls[q] < n_markers
        far[up] = True
        change = 0
        for c in range(3):
            change += abs(np.int64(src[row_b, u, c]) - np.int64(src[row_a, u, c]))
        crossed[q] = change > EDGE_CONTRAST
        for i in range(k):
            y_up, y_down = max(r0 - i, 0), min(r0 + i, height - 1)
            for c in range(3):
                prof[i, up, c] = np.int16(src[y_up, u, c]) * HORIZON_ROWS
                prof[i, down, c] = np.int16(src[y_down, u, c]) * HORIZON_ROWS
        if col_cls[q] >= n_markers:
            continue
        for p in (up, down):  # where the marker's class ends: two pixels in a row of another class
            end = k
            for i in range(k - 2):
                gone = True
                for j in (i + 1, i + 2):
                    q0, q1, q2 = (prof[j, p, 0] // HORIZON_ROWS, prof[j, p, 1] // HORIZON_ROWS,
                                  prof[j, p, 2] // HORIZON_ROWS)
                    if table[((q0 >> 3) << 10) | ((q1 >> 3) << 5) | (q2 >> 3)] == col_cls[q]:
                        gone = False
                if gone:
                    end = i
                    break
            ends[p] = end
    return s, prof, start, seen, is_marker, far, side, ends, crossed


def _row_sum_loop(rows):  # pragma: no cover - compiled; DepthEstimator._horizon_row's sum
    out = np.zeros(rows.shape[1:], np.int16)
    for r in range(rows.shape[0]):
        for i in range(rows.shape[1]):
            for c in range(rows.shape[2]):
                out[i, c] += np.int16(rows[r, i, c])
    return out


def _classify_loop(row, table, valid_row):  # pragma: no cover - compiled; the same as DepthEstimator._classify
    w = row.shape[0]
    raw = np.empty(w, np.int64)
    for i in range(w):
        q0, q1, q2 = row[i, 0] // HORIZON_ROWS, row[i, 1] // HORIZON_ROWS, row[i, 2] // HORIZON_ROWS
        raw[i] = table[((q0 >> 3) << 10) | ((q1 >> 3) << 5) | (q2 >> 3)]
    cls = raw.copy()
    for i in range(1, w - 1):
        if raw[i - 1] == raw[i + 1] and raw[i] != raw[i - 1]:
            cls[i] = raw[i - 1]
    for i in range(w):
        if not valid_row[i]:
            cls[i] = _INVALID
    return cls


def _run_table_loop(cls):  # pragma: no cover - compiled; the same as _run_table
    n = len(cls)
    first, last = np.empty(n, np.int64), np.empty(n, np.int64)
    m, i = 0, 0
    while i < n:
        j = i
        while j + 1 < n and cls[j + 1] == cls[i]:
            j += 1
        if cls[i] >= 0 and j - i + 1 >= MIN_RUN_PX:
            first[m], last[m] = i, j
            m += 1
        i = j + 1
    first, last = first[:m], last[:m]
    pair = np.zeros(n, np.bool_)
    for i in range(1, n):
        pair[i] = cls[i] == _BACKGROUND and cls[i - 1] == _BACKGROUND
    left_pair, right_pair = np.empty(n, np.int64), np.empty(n, np.int64)
    cur = -n
    for i in range(n):
        if pair[i]:
            cur = i
        left_pair[i] = cur
    cur = 2 * n
    for i in range(n - 1, -1, -1):
        if pair[i]:
            cur = i - 1
        right_pair[i] = cur
    invalid = np.zeros(n + 1, np.int64)
    for i in range(n):
        invalid[i + 1] = invalid[i] + (1 if cls[i] == _INVALID else 0)
    left, right = np.zeros(m, np.bool_), np.zeros(m, np.bool_)
    touch_left, touch_right = np.zeros(m, np.bool_), np.zeros(m, np.bool_)
    for r in range(m):
        f, la = first[r], last[r]
        j = left_pair[max(f - 1, 0)]
        left[r] = f > 0 and j >= 0 and f - 1 - j < MIN_RUN_PX and invalid[f] == invalid[max(j, 0)]
        k = right_pair[min(la + 1, n - 1)]
        right[r] = la < n - 1 and k < n and k - la - 1 < MIN_RUN_PX and invalid[min(k, n)] == invalid[la + 1]
        if r > 0:
            touch_left[r] = first[r] - last[r - 1] <= TOUCH_PX
            touch_right[r - 1] = touch_left[r]
    return first, last, left, right, touch_left, touch_right


def _line_fit_loop(x, y):  # pragma: no cover - compiled; the same as _line_fit_at
    n, k = x.shape[0], x.shape[1]
    out = np.empty(n, np.float64)
    for i in range(n):
        sx, sy = x[i, 0], y[i, 0]
        for j in range(1, k):
            sx += x[i, j]
            sy += y[i, j]
        xm, ym = sx / k, sy / k
        dx = x[i, 0] - xm
        var, cov = dx * dx, dx * (y[i, 0] - ym)
        for j in range(1, k):
            dx = x[i, j] - xm
            var += dx * dx
            cov += dx * (y[i, j] - ym)
        slope = cov / max(var, 1e-12) if var > 0 else 0.0
        out[i] = ym - slope * xm
    return out


def _background_mean_loop(row, cls):  # pragma: no cover - compiled; the mean of _grey_axis
    count = 0
    total = np.zeros(3, np.float64)
    for i in range(len(cls)):
        if cls[i] == _BACKGROUND:
            count += 1
            for c in range(3):
                total[c] += row[i, c]
    return count, total / max(count, 1)


def _block_bottoms_loop(image, cols, y_top, y, group, lo, hi, uc, kappa, grey):  # pragma: no cover - compiled
    out = y.astype(np.float64)  # the same as _block_bottoms
    height = image.shape[0]
    g0, g1, g2 = np.float64(grey[0]), np.float64(grey[1]), np.float64(grey[2])
    # Per group, the rows and columns its fit columns' windows span, summed along the columns once:
    # each window's row means are differences of these sums (of integers: exact, as numpy's sums).
    tops = np.empty(FIT_COLUMNS, np.int64)
    ends = np.empty(FIT_COLUMNS, np.int64)
    colour = np.empty((6 * BLOCK_PX, 3))
    for q in range(len(group)):
        first = group[q] * FIT_COLUMNS
        r_lo, r_hi = height, 0
        for j in range(FIT_COLUMNS):
            tops[j], ends[j] = -1, -1
            yb = np.float64(y[first + j])
            if not np.isfinite(yb):
                continue
            b_lo = int(math.floor((yb - BLOCK_REACH + 0.5) / BLOCK_PX))
            b_hi = int(math.floor((yb + BLOCK_REACH + 0.5) / BLOCK_PX))
            top, end = BLOCK_PX * (b_lo - 2), BLOCK_PX * (b_hi + 3)
            if not top >= y_top[first + j] + BLOCK_REACH or end > height:  # also a NaN top
                continue
            tops[j], ends[j] = top, end
            r_lo, r_hi = min(r_lo, top), max(r_hi, end)
        if r_hi <= r_lo:
            continue
        u_lo = max(min(cols[first], cols[first + FIT_COLUMNS - 1]) - BLOCK_SPAN, lo[q])
        u_hi = min(max(cols[first], cols[first + FIT_COLUMNS - 1]) + BLOCK_SPAN, hi[q])
        if u_hi < u_lo:
            continue
        prefix = np.zeros((r_hi - r_lo, u_hi - u_lo + 2, 3))
        for r in range(r_hi - r_lo):
            a0 = a1 = a2 = 0.0
            for c in range(u_hi - u_lo + 1):
                a0 += np.float64(image[r_lo + r, u_lo + c, 0])
                a1 += np.float64(image[r_lo + r, u_lo + c, 1])
                a2 += np.float64(image[r_lo + r, u_lo + c, 2])
                prefix[r, c + 1, 0], prefix[r, c + 1, 1], prefix[r, c + 1, 2] = a0, a1, a2
        for j in range(FIT_COLUMNS):
            if tops[j] < 0:
                continue
            i = first + j
            col = cols[i]
            top, end = tops[j], ends[j]
            w0, w1 = top + 2 * BLOCK_PX, end - 2 * BLOCK_PX
            c0, c1 = max(col - BLOCK_SPAN, lo[q]), min(col + BLOCK_SPAN, hi[q])
            if c1 < c0:
                continue
            nc = c1 - c0 + 1
            k0, k1 = c0 - u_lo, c1 - u_lo + 1
            for r in range(end - top):
                rr = top - r_lo + r
                m0 = (prefix[rr, k1, 0] - prefix[rr, k0, 0]) / nc
                m1 = (prefix[rr, k1, 1] - prefix[rr, k0, 1]) / nc
                m2 = (prefix[rr, k1, 2] - prefix[rr, k0, 2]) / nc
                along = m0 * g0 + m1 * g1 + m2 * g2
                colour[r, 0], colour[r, 1], colour[r, 2] = m0 - along * g0, m1 - along * g1, m2 - along * g2
            n_in, n_out = w0 - top, end - w1
            i0 = i1 = i2 = o0 = o1 = o2 = 0.0
            for r in range(n_in):
                i0, i1, i2 = i0 + colour[r, 0], i1 + colour[r, 1], i2 + colour[r, 2]
            for r in range(w1 - top, end - top):
                o0, o1, o2 = o0 + colour[r, 0], o1 + colour[r, 1], o2 + colour[r, 2]
            i0, i1, i2, o0, o1, o2 = i0 / n_in, i1 / n_in, i2 / n_in, o0 / n_out, o1 / n_out, o2 / n_out
            s0, s1, s2 = i0 - o0, i1 - o1, i2 - o2
            dd = s0 * s0 + s1 * s1 + s2 * s2
            if dd < BLOCK_CONTRAST * BLOCK_CONTRAST:
                continue
            cover = 0.0
            for r in range(w0 - top, w1 - top):
                cover += (colour[r, 0] - o0) * s0 + (colour[r, 1] - o1) * s1 + (colour[r, 2] - o2) * s2
            du2 = 0.0
            for c in range(c0, c1 + 1):
                du2 += (c - uc[q]) ** 2
            out[i] = w0 - 0.5 + cover / dd + kappa[q] * (du2 / nc - (col - uc[q]) ** 2)
    return out


_edges_compiled = compiled(_edges_loop)
_block_bottoms_compiled = compiled(_block_bottoms_loop)
_measure_inputs_compiled = compiled(_measure_inputs_loop)
_line_fit_compiled = compiled(_line_fit_loop)
_row_sum_compiled = compiled(_row_sum_loop)
_classify_compiled = compiled(_classify_loop)
_run_table_compiled = compiled(_run_table_loop)
_background_mean_compiled = compiled(_background_mean_loop)


def _measure_inputs_fast(src: np.ndarray, src_cols: np.ndarray, cols: np.ndarray, row: np.ndarray,
                         cls: np.ndarray, a: np.ndarray, b: np.ndarray, col_cls: np.ndarray, r0: int,
                         top_valid: np.ndarray, bot_valid: np.ndarray, table: np.ndarray,
                         n_markers: int, row_a: int, row_b: int) -> tuple[np.ndarray, ...]:
    """:func:`_measure_inputs` by the compiled loop where numba is installed (the same arrays)."""
    if _measure_inputs_compiled is None:
        return _measure_inputs(src, src_cols, cols, row, cls, a, b, col_cls, r0, top_valid, bot_valid, table,
                               n_markers, row_a, row_b)
    i64 = np.int64
    return _measure_inputs_compiled(src, src_cols.astype(i64, copy=False), cols.astype(i64, copy=False),
                                    np.ascontiguousarray(row), cls.astype(i64, copy=False), a, b,
                                    col_cls.astype(i64, copy=False), int(r0), top_valid.astype(i64, copy=False),
                                    bot_valid.astype(i64, copy=False), table, int(n_markers), int(row_a), int(row_b))


def _edges_fast(prof: np.ndarray, start: np.ndarray, seen: np.ndarray, marker: np.ndarray, grey: np.ndarray,
                far: np.ndarray, side: np.ndarray, ends: np.ndarray, table: np.ndarray, n_markers: int) -> np.ndarray:
    """:func:`_edges` by the compiled loop where numba is installed (the same lengths)."""
    if _edges_compiled is None:
        return _edges(prof, start, seen, marker, grey, far, side, ends, table, n_markers)
    i64, b1 = np.int64, np.bool_
    return _edges_compiled(np.ascontiguousarray(prof), start.astype(i64, copy=False), seen.astype(i64, copy=False),
                           marker.astype(b1, copy=False), grey.astype(np.float32, copy=False),
                           far.astype(b1, copy=False), side.astype(b1, copy=False), ends.astype(i64, copy=False),
                           table, int(n_markers))


def _block_bottoms_fast(image: np.ndarray, cols: np.ndarray, y_top: np.ndarray, y: np.ndarray, group: np.ndarray,
                        lo: np.ndarray, hi: np.ndarray, uc: np.ndarray, kappa: np.ndarray,
                        grey: np.ndarray) -> np.ndarray:
    """:func:`_block_bottoms` by the compiled loop where numba is installed (the same sums of integers; the
    rest within 1e-6 px, as test_estimator_fast_path holds it)."""
    if _block_bottoms_compiled is None:
        return _block_bottoms(image, cols, y_top, y, group, lo, hi, uc, kappa, grey)
    i64 = np.int64
    return _block_bottoms_compiled(image, cols.reshape(-1).astype(i64, copy=False), y_top, y,
                                   group.astype(i64, copy=False), lo.astype(i64, copy=False),
                                   hi.astype(i64, copy=False), uc, kappa, grey)
