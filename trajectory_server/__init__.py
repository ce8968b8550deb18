"""trajectory_server: waypoint goals -> smooth, limit-respecting joint trajectories -> JointState
setpoints.

The numerical core (`interpolation.plan`, `polynomial`, `lspb`, `jerk`; `motion`, `bounds` and
`stream` for the node's goal handling and tick loop) imports numpy, scipy and ruckig only;
`cartesian` adds Pinocchio; `node` (with `action`) is the thin rclpy adapter; `recording`,
`check`, `replay` work on MCAP files offline. Radians and seconds throughout (metres for
Cartesian positions).
"""

__version__ = "0.1.0"
