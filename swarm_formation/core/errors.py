"""Errors raised by the core."""

from __future__ import annotations


class SwarmFormationError(Exception):
    """Base class of every error the package raises on purpose."""


class ScenarioError(SwarmFormationError):
    """A scenario file is invalid; the message names the file and the key."""


class CameraError(SwarmFormationError):
    """A camera description or a frame does not fit the camera model."""
