"""trajectory_server: waypoint goals -> smooth, limit-respecting joint trajectories -> JointState setpoints.

`trajectory_server.interpolation.plan` is the numerical core (numpy and scipy, no ROS imports).
"""

__version__ = "0.1.0"
