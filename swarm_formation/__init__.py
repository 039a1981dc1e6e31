"""Camera-only formation control of robot swarms (ROS 2 Jazzy, Python)."""

__version__ = "0.1.0"
