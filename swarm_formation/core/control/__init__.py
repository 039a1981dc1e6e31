"""Formation control: the paper's laws as pure functions, and one controller per robot."""

from __future__ import annotations

from swarm_formation.core.control.controller import RobotController
from swarm_formation.core.control.laws import (
    circle_intersection_target,
    collision_safety,
    collision_speed_factor,
    first_follower_velocity,
    leader_velocity,
    los_virtual_target,
    ordinary_follower_velocity,
    perp,
    ramp,
    saturate,
    segment_intersects_disk,
    unicycle_tracking,
    unit,
)

__all__ = [
    "RobotController",
    "circle_intersection_target",
    "collision_safety",
    "collision_speed_factor",
    "first_follower_velocity",
    "leader_velocity",
    "los_virtual_target",
    "ordinary_follower_velocity",
    "perp",
    "ramp",
    "saturate",
    "segment_intersects_disk",
    "unicycle_tracking",
    "unit",
]
