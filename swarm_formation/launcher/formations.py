"""Generated formations for benchmarks: M robots in a strip of unit triangles.

Robot n (0-based) sits at ``(-n d / 2, 0)`` for even n and ``(-n d / 2, -d sqrt(3)/2)``
for odd n, so every robot is at distance d from the two before it: robot 1 leads,
robot 2 follows robot 1, robot n >= 3 follows robots n-1 and n-2 (2M-3
constraints, minimally persistent). Identity hues are spread evenly round the
colour circle. Everything else is copied from a base scenario (Fig. 5).
"""

from __future__ import annotations

import colorsys
import math
from pathlib import Path

import yaml


def strip_formation(base: dict, m: int, *, d_m: float = 1.0, goal_shift_m: float = 5.0,
                    duration_s: float = 10.0, name: str | None = None) -> dict:
    """A scenario dict (the YAML format) of ``m`` robots derived from ``base``."""
    if m < 3:
        raise ValueError(f"a formation needs M >= 3 robots, got {m}")
    doc = {k: v for k, v in base.items() if k not in ("robots", "formation", "goals", "obstacles")}
    doc["name"] = name or f"strip_m{m}"
    doc["description"] = f"generated: {m} robots in a strip of unit triangles (d = {d_m:g} m)"
    doc["timing"] = {**base["timing"], "duration_s": duration_s}
    ref = base["robots"][0]
    x0 = (m - 1) * d_m / 2.0  # keep the formation's tail near the origin
    robots, constraints = [], []
    for n in range(m):
        hue = n / m
        r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 0.9)
        y = 0.0 if n % 2 == 0 else -d_m * math.sqrt(3.0) / 2.0
        robots.append({"id": n + 1, "start": [round(x0 - n * d_m / 2.0, 6), round(y, 6), 0],
                       "radius_m": ref.get("radius_m", 0.065), "marker_height_m": ref.get("marker_height_m", 0.16),
                       "color": [int(round(255 * c)) for c in (r, g, b)], "camera_yaw_deg": 0})
        for j in (n - 1, n - 2)[: min(n, 2)]:
            constraints.append({"follower": n + 1, "target": j + 1, "distance_m": d_m})
    doc["robots"] = robots
    doc["formation"] = {"leader": 1, "constraints": constraints}
    doc["goals"] = {"leader": [robots[0]["start"][0] + goal_shift_m, robots[0]["start"][1]],
                    "first_follower": [robots[1]["start"][0] + goal_shift_m, robots[1]["start"][1]]}
    return doc


def write_strip_formation(base_path: str | Path, m: int, out_path: str | Path, **kw) -> Path:
    """Write :func:`strip_formation` of the base scenario file to ``out_path``."""
    base = yaml.safe_load(Path(base_path).read_text())
    out = Path(out_path)
    out.write_text(yaml.safe_dump(strip_formation(base, m, **kw), sort_keys=False))
    return out
