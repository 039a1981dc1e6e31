"""The control laws (2)-(7) of the paper and the practical layers around them, as pure functions.

Every function takes and returns numpy arrays and keeps no state. Positions are
relative to the agent (the agent is at the origin), in the agent's own
non-rotating odometry axes (see ``docs/CONTROL.md``); metres, m/s, radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swarm_formation.core.geometry import wrap_angle
from swarm_formation.core.scenario import ControlParams

# Norms below this are treated as zero: direction undefined (m or m/s).
TINY = 1e-12
# compensation 'predictive': a change of the leader's velocity that the followers cannot see
# yet may move a constrained distance by at most this share of the dead band eps_k. Larger
# shares make the ramp long enough to excite the followers' own start-up steps
# (docs/CONTROL.md derives the limit and gives the scan of shares behind this value).
LEADER_CHANGE_SHARE = 0.5


def _vec2(x: np.ndarray | Sequence[float], name: str) -> np.ndarray:
    v = np.asarray(x, dtype=float)
    if v.shape != (2,):
        raise ValueError(f"{name} must be a 2-vector, got shape {v.shape}")
    if not (math.isfinite(v[0]) and math.isfinite(v[1])):  # two scalars: far cheaper than np.isfinite + all
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def norm2(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a float (2,) vector, bit for bit (it is ``sqrt(v . v)``), without its per-call cost."""
    return math.sqrt(v.dot(v))


# --------------------------------------------------------------------------- helpers


def ramp(e: float, eps: float) -> float:
    """The paper's ramp: 0 for e < eps, (e - eps) / eps for eps <= e < 2 eps, 1 for e >= 2 eps."""
    if not eps > 0:
        raise ValueError(f"ramp: eps must be > 0, got {eps}")
    if e < eps:
        return 0.0
    if e < 2.0 * eps:
        return (e - eps) / eps
    return 1.0


def unit(x: np.ndarray) -> np.ndarray:
    """``x / ||x||`` (2,); the zero vector when ``x`` is (numerically) zero."""
    x = np.asarray(x, dtype=float)
    n = norm2(x)
    return x / n if n > TINY else np.zeros_like(x)


def perp(x: np.ndarray) -> np.ndarray:
    """``x`` turned by +90 degrees: ``(-x_y, x_x)`` (2,)."""
    return np.array([-x[1], x[0]], dtype=float)


def saturate(v: np.ndarray, vbar: float) -> np.ndarray:
    """``v`` (2,) with its norm clipped to ``vbar`` (m/s), direction kept."""
    if vbar < 0:
        raise ValueError(f"saturate: vbar must be >= 0, got {vbar}")
    v = np.asarray(v, dtype=float)
    n = norm2(v)
    return v * (vbar / n) if n > vbar else v.copy()


def _sgn(x: float) -> float:
    """Sign with sgn(0) = +1: the laws need a definite side, and +1 is a deterministic choice."""
    return -1.0 if x < 0 else 1.0


# --------------------------------------------------------------------------- eqs. (2)-(5)


def leader_velocity(p_goal_rel: np.ndarray, params: ControlParams, step_s: float | None = None) -> np.ndarray:
    """Eq. (2): ``sigma_l vbar ramp(||p_1f||; eps_f) u(p_1f)`` (2,), m/s.

    ``p_goal_rel`` (2,) is the (possibly virtual) target relative to the leader, m.
    ``step_s`` (s), when given, caps the speed at ``||p_1f|| / step_s``: what reaches
    the target in one step of that length and no farther (:func:`step_limit`).
    """
    p = _vec2(p_goal_rel, "p_goal_rel")
    n = norm2(p)
    speed = params.sigma_l * params.vbar_mps
    if step_s is not None:
        speed = step_limit(speed, n, step_s)
    v = speed * ramp(n, params.eps_f) * unit(p)
    return saturate(v, params.vbar_mps)


def first_follower_velocity(p_leader_rel: np.ndarray, p_goal_rel: np.ndarray, v_leader_ff: np.ndarray,
                            d21: float, params: ControlParams, fov_branch: bool = True,
                            step_s: float | None = None) -> np.ndarray:
    """Eqs. (3)-(4): the first follower's velocity (2,), m/s, saturated to vbar.

    ``v22`` is ``+d_perp`` when ``fov_branch`` and ``|phi| > FOV``, else toward the
    goal's side of the sight line to the leader; both scaled by
    ``sigma_f vbar ramp(||p_2f||; eps_f)``. With ``fov_branch`` False the goal's side
    is always used (see ``docs/CONTROL.md``: the printed branch stalls a follower
    whose goal on the leader's circle lies on the ``-d_perp`` side).

    Parameters
    ----------
    p_leader_rel : (2,) the leader relative to the first follower, m.
    p_goal_rel : (2,) the (possibly virtual) target relative to the first follower, m.
    v_leader_ff : (2,) the estimate of the leader's velocity fed forward, m/s.
    d21 : the distance to keep to the leader, m.
    fov_branch : apply the paper's ``|phi| > FOV`` branch (True) or not.
    step_s : when given (s), the distance correction ``v21`` is capped at
        ``| ||p_1|| - d21 | / step_s`` and the motion round the leader ``v22`` at
        ``||p_2f|| / step_s``: each closes its error in one step of that length
        instead of overshooting it (:func:`step_limit`).
    """
    p1 = _vec2(p_leader_rel, "p_leader_rel")
    p2f = _vec2(p_goal_rel, "p_goal_rel")
    ff = _vec2(v_leader_ff, "v_leader_ff")
    if not d21 > 0:
        raise ValueError(f"first_follower_velocity: d21 must be > 0, got {d21}")
    vbar = params.vbar_mps
    delta = float(p1 @ p1) - d21**2
    beta = ramp(abs(delta), params.eps_k)
    # sgn(delta), not the printed sgn(|delta|): toward the leader when too far, away when too close.
    v21 = vbar * _sgn(delta) * unit(p1)
    if step_s is not None:
        v21 = v21 * (step_limit(vbar, abs(math.sqrt(float(p1 @ p1)) - d21), step_s) / vbar)
    d_perp = perp(unit(p1))
    phi = math.atan2(p1[0] * p2f[1] - p1[1] * p2f[0], float(p1 @ p2f))  # angle p1 -> p2f
    phi = wrap_angle(phi)
    # The goal ramp multiplies both branches (the paper puts it in the second only):
    # at the goal phi is the angle of a vanishing vector, and the first branch would
    # push the follower off its goal at sigma_f vbar whenever that angle exceeds the FOV.
    beta_f = ramp(norm2(p2f), params.eps_f)
    side = 1.0 if fov_branch and abs(phi) > params.fov_rad else _sgn(float(p2f @ d_perp))
    v22 = params.sigma_f * vbar * beta_f * side * d_perp
    if step_s is not None:
        v22 = v22 * (step_limit(params.sigma_f * vbar, norm2(p2f), step_s) / (params.sigma_f * vbar))
    v = beta * v21 + math.sqrt(max(0.0, 1.0 - beta**2)) * v22 + ff
    return saturate(v, vbar)


def circle_intersection_target(p_j: np.ndarray, p_k: np.ndarray, d_ij: float, d_ik: float
                               ) -> tuple[np.ndarray, bool]:
    """The desired position ``p_id`` (2,) of an ordinary follower, and whether it is exact.

    Exact case: of the two intersections of ``C(p_j, d_ij)`` and ``C(p_k, d_ik)``
    (positions relative to the agent, at the origin), the one closer to the origin
    (a tie, agent on the line of centres, picks the +90 degree side of p_j -> p_k).

    Fallback (the circles do not meet, ``exact`` False): the least-squares point,
    minimising ``(|p - p_j| - d_ij)^2 + (|p - p_k| - d_ik)^2``:

    - too far apart (D > d_ij + d_ik): on the segment, splitting the gap
      ``g = D - d_ij - d_ik`` equally: ``p_j + (d_ij + g/2) u``;
    - one inside the other (D < |d_ij - d_ik|): on the ray from the larger
      circle's centre through the smaller one's, at ``(d_big + D + d_small) / 2``
      from the larger centre (both distance errors are then ``g/2``, with
      ``g = |d_ij - d_ik| - D``);
    - coincident centres (D = 0): every point at ``(d_ij + d_ik) / 2`` from the centre
      is optimal; take the one toward the agent (along +x if the agent is at the centre).

    Each fallback meets the exact solution continuously at tangency.
    """
    pj = _vec2(p_j, "p_j")
    pk = _vec2(p_k, "p_k")
    if not (d_ij > 0 and d_ik > 0):
        raise ValueError(f"circle_intersection_target: distances must be > 0, got {d_ij}, {d_ik}")
    base = pk - pj
    dist = norm2(base)
    if dist <= TINY:
        toward = unit(-pj)
        if not np.any(toward):
            toward = np.array([1.0, 0.0])
        return pj + 0.5 * (d_ij + d_ik) * toward, False
    u = base / dist
    if dist > d_ij + d_ik:
        return pj + (d_ij + 0.5 * (dist - d_ij - d_ik)) * u, False
    if dist < abs(d_ij - d_ik):
        if d_ij > d_ik:
            return pj + 0.5 * (d_ij + dist + d_ik) * u, False
        return pk - 0.5 * (d_ik + dist + d_ij) * u, False
    a = (d_ij**2 - d_ik**2 + dist**2) / (2.0 * dist)
    h = math.sqrt(max(d_ij**2 - a**2, 0.0))  # rounding can make a tangent pair's h^2 slightly negative
    mid = pj + a * u
    up, down = mid + h * perp(u), mid - h * perp(u)
    return (up if norm2(up) <= norm2(down) else down), True


def ordinary_follower_velocity(p_id_rel: np.ndarray, p_id_dot: np.ndarray, params: ControlParams,
                               step_s: float | None = None) -> np.ndarray:
    """Eq. (5): ``vbar ramp(||p_id||; eps_k) u(p_id) + p_id'`` (2,), m/s, saturated to vbar.

    ``p_id_rel`` (2,) is the desired position relative to the agent (m); ``p_id_dot``
    (2,) the derivative of the desired point's odom-frame position (m/s). ``step_s``
    (s), when given, caps the correction (the first term) at ``||p_id|| / step_s``
    (:func:`step_limit`); the feed-forward ``p_id'`` is kept whole.
    """
    p = _vec2(p_id_rel, "p_id_rel")
    pdot = _vec2(p_id_dot, "p_id_dot")
    n = norm2(p)
    speed = params.vbar_mps if step_s is None else step_limit(params.vbar_mps, n, step_s)
    v = speed * ramp(n, params.eps_k) * unit(p) + pdot
    return saturate(v, params.vbar_mps)


# --------------------------------------------------------------------------- sampled, delayed loop


def step_limit(speed_mps: float, error_m: float, step_s: float) -> float:
    """``min(speed, |error| / step)``: the speed that closes ``error`` in one step and no more.

    A command holds for one frame period; a correction faster than this carries the
    robot past its target before the next frame can stop it (``docs/CONTROL.md``).
    """
    if not step_s > 0:
        raise ValueError(f"step_limit: step_s must be > 0, got {step_s}")
    return min(speed_mps, abs(error_m) / step_s)


def leader_change_limit(eps_k: float, step_s: float, delay_s: float) -> float:
    """The most the leader's velocity may change in one frame (m/s): ``LEADER_CHANGE_SHARE eps_k / (step + delay)``.

    The followers learn of a change ``dw`` of the leader's velocity one frame period
    plus the delay late; until then each constrained distance drifts by ``dw (step +
    delay)``. This keeps that drift within ``LEADER_CHANGE_SHARE`` of the dead band
    ``eps_k`` (``docs/CONTROL.md``).
    """
    if not step_s > 0 or not delay_s >= 0 or not eps_k > 0:
        raise ValueError(f"leader_change_limit: needs eps_k > 0, step_s > 0, delay_s >= 0; got {eps_k}, {step_s}, "
                         f"{delay_s}")
    return LEADER_CHANGE_SHARE * eps_k / (step_s + delay_s)


def rate_limited(v: np.ndarray, v_prev: np.ndarray, goal_dist_m: float, dv_max_mps: float, step_s: float
                 ) -> np.ndarray:
    """``v`` (2,) changed from ``v_prev`` (2,) by at most ``dv_max_mps`` a step, braking in time for the goal.

    Braking at that rate (deceleration ``a = dv_max / step``) stops within
    ``speed^2 / (2 a)``: the speed is first capped at ``sqrt(2 a d)`` for the goal at
    ``goal_dist_m``, so that the limited change never carries the robot past it.
    """
    v, v_prev = _vec2(v, "v"), _vec2(v_prev, "v_prev")
    if not dv_max_mps > 0 or not step_s > 0 or not goal_dist_m >= 0:
        raise ValueError(f"rate_limited: needs dv_max_mps > 0, step_s > 0, goal_dist_m >= 0; got {dv_max_mps}, "
                         f"{step_s}, {goal_dist_m}")
    cap = math.sqrt(2.0 * (dv_max_mps / step_s) * goal_dist_m)
    speed = norm2(v)
    if speed > cap:
        v = v * (cap / speed)
    change = v - v_prev
    size = norm2(change)
    return v_prev + change * (dv_max_mps / size) if size > dv_max_mps else v


def travel_in_window(commands: Sequence[tuple[float, np.ndarray]], delay_s: float, t0_s: float, t1_s: float,
                     next_stamp_s: float) -> np.ndarray:
    """The displacement (2,) that the robot's own commands make over ``[t0_s, t1_s]``.

    ``commands`` holds ``(frame stamp s, velocity (2,) m/s)`` in stamp order; the
    command of stamp ``s_j`` acts from ``s_j + delay_s`` until ``s_{j+1} + delay_s``
    (the next command's effect), the last one until ``next_stamp_s + delay_s``.
    """
    shift = np.zeros(2)
    for n, (s_j, v_j) in enumerate(commands):
        start = s_j + delay_s
        end = (commands[n + 1][0] if n + 1 < len(commands) else next_stamp_s) + delay_s
        overlap = min(end, t1_s) - max(start, t0_s)
        if overlap > 0:
            shift = shift + overlap * np.asarray(v_j, dtype=float)
    return shift


# --------------------------------------------------------------------------- eq. (6)


def segment_intersects_disk(a: np.ndarray, b: np.ndarray, c: np.ndarray, R: float) -> bool:
    """True when the segment ``a``-``b`` (2,) meets the closed disk of centre ``c`` (2,), radius ``R`` (m)."""
    a = _vec2(a, "a")
    return _segment_meets_disk(a, _vec2(b, "b") - a, _vec2(c, "c"), R)


def _segment_meets_disk(a: np.ndarray, ab: np.ndarray, c: np.ndarray, R: float) -> bool:
    """:func:`segment_intersects_disk` of the segment from ``a`` along ``ab``, for checked 2-vectors."""
    if R < 0:
        raise ValueError(f"segment_intersects_disk: R must be >= 0, got {R}")
    L2 = float(ab @ ab)
    t = 0.0 if L2 <= TINY else min(1.0, max(0.0, float((c - a) @ ab) / L2))
    return norm2(a + t * ab - c) <= R


def los_virtual_target(p_goal_rel: np.ndarray, obstacles: Sequence[tuple[np.ndarray, float]],
                       side: float | None = None) -> tuple[np.ndarray, bool]:
    """Eq. (6), line-of-sight avoidance: the (virtual) target (2,) and whether the sight line is blocked.

    ``obstacles`` holds ``(c_rel (2,), R)`` disks relative to the agent (already
    inflated as the caller wants). P = the disks meeting the segment from the agent
    to its target. Empty: the target itself. Otherwise the unit vector
    ``sgn(xi . d) d`` with ``d = perp(u(p_goal))`` and ``xi = u(sum u(-c))``: a step
    perpendicular to the sight line, away from the blocking disks (a tie picks +d).
    ``side`` (+1 or -1), when given, replaces ``sgn(xi . d)``: a caller that keeps
    the side it chose for a whole blocked episode cannot be trapped between two
    blocking sets that pull to opposite sides.
    """
    goal = _vec2(p_goal_rel, "p_goal_rel")
    if side is not None and side not in (-1.0, 1.0):
        raise ValueError(f"los_virtual_target: side must be +1, -1 or None, got {side}")
    origin = np.zeros(2)  # the sight line runs from the agent (b - a is the goal itself, exactly)
    disks = [(_vec2(c, "obstacle centre"), R) for c, R in obstacles]
    blocking = [c for c, R in disks if _segment_meets_disk(origin, goal, c, R)]
    if not blocking:
        return goal.copy(), False
    d = perp(unit(goal))
    if side is None:
        xi = unit(np.sum([unit(-c) for c in blocking], axis=0))
        side = _sgn(float(xi @ d))
    return side * d, True


# --------------------------------------------------------------------------- Section V


def unicycle_tracking(v_des: np.ndarray, theta: float, alpha: float, max_w: float,
                      min_speed: float = 0.0) -> tuple[float, float]:
    """Section V-A, eq. (7): linear and angular speed ``(v m/s, w rad/s)`` tracking ``v_des`` (2,).

    ``theta_d = atan2(v_y, v_x)``, ``w = -alpha wrap(theta - theta_d)`` clipped to
    ``+-max_w``, ``v = ||v_des|| max(0, cos(theta - theta_d))``. The cosine factor is
    a "more sophisticated controller" the paper allows: its ``v = ||v_i||`` drives
    away from the desired direction while the robot still faces backwards.

    A desired speed below ``min_speed`` (m/s, a dead band) is no motion: ``(0, 0)``.
    The direction of a vanishing velocity is noise (a feed-forward estimate of a
    still neighbour, rounding), and turning at full rate after it would spin the
    robot in place.
    """
    vd = _vec2(v_des, "v_des")
    if not alpha > 0:
        raise ValueError(f"unicycle_tracking: alpha must be > 0, got {alpha}")
    if not max_w > 0:
        raise ValueError(f"unicycle_tracking: max_w must be > 0, got {max_w}")
    if not min_speed >= 0:
        raise ValueError(f"unicycle_tracking: min_speed must be >= 0, got {min_speed}")
    speed = norm2(vd)
    if speed <= max(TINY, min_speed):
        return 0.0, 0.0
    err = wrap_angle(theta - math.atan2(vd[1], vd[0]))
    w = min(max_w, max(-max_w, -alpha * err))
    return speed * max(0.0, math.cos(err)), w


def _near_objects(others: Sequence[tuple[np.ndarray, float]], safety_distance: float
                  ) -> list[tuple[np.ndarray, float]]:
    """``(unit vector toward the object, k)`` for the objects closer than ``safety_distance``.

    ``k = 1 - gap / safety_distance`` grows from 0 at the safety distance to 1 at
    contact (and stays 1 for an overlap).
    """
    if safety_distance < 0:
        raise ValueError(f"collision safety: safety_distance must be >= 0, got {safety_distance}")
    near = []
    for p, radius_sum in others:
        p = _vec2(p, "object position")
        dist = norm2(p)
        gap = dist - radius_sum
        if gap < safety_distance and dist > TINY:  # unit(p) is zero otherwise: no direction to limit
            near.append((p / dist, 1.0 if gap <= 0 else 1.0 - gap / safety_distance))
    return near


def collision_safety(v: np.ndarray, others: Sequence[tuple[np.ndarray, float]], safety_distance: float,
                     passes: int = 8) -> np.ndarray:
    """Section V-D, a low-level collision layer: ``v`` (2,) with approach components removed.

    ``others`` holds ``(p_rel (2,), radius_sum)`` pairs: an object's centre relative
    to the agent and the sum of the two radii (m). For each object whose surface gap
    ``|p| - radius_sum`` is below ``safety_distance`` (m), the speed toward it may be
    at most ``(1 - k)`` times the original approach speed, ``k = 1 - gap /
    safety_distance`` (k = 1 at contact or overlap); tangential and away components
    are kept. The gap then decays at most exponentially and does not close. Each
    constraint is a half-plane containing the zero velocity, so projecting onto it
    never adds speed; the projections are repeated (``passes``) because meeting one
    constraint can break another (objects on opposite sides).
    """
    v0 = _vec2(v, "v")
    limits = [(n, (1.0 - k) * max(0.0, float(v0 @ n))) for n, k in _near_objects(others, safety_distance)]
    out = v0.copy()
    for _ in range(passes):
        changed = False
        for n, allowed in limits:
            excess = float(out @ n) - allowed
            if excess > TINY:
                out -= excess * n
                changed = True
        if not changed:
            break
    return out


def collision_speed_factor(heading: float, others: Sequence[tuple[np.ndarray, float]],
                           safety_distance: float) -> float:
    """The same layer for a robot that can only move along its heading (rad): a factor in [0, 1].

    A unicycle does not move along the velocity it was asked for but along its
    heading, so the forward speed itself is scaled: by ``min(1 - k)`` over the near
    objects the heading approaches, the same bound :func:`collision_safety` puts on
    the approach speed.
    """
    h = np.array([math.cos(heading), math.sin(heading)])
    factor = 1.0
    for n, k in _near_objects(others, safety_distance):
        if float(h @ n) > TINY:
            factor = min(factor, 1.0 - k)
    return factor
