"""The ROS-free core: scenarios, control laws, camera, renderer, estimator, simulator.

Nothing in this package imports rclpy; the ROS nodes in ``swarm_formation.nodes``
are thin adapters around it.
"""
