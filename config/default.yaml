# trajectory_server parameters, as a ROS 2 params file:
#   ros2 run trajectory_server trajectory_server --ros-args --params-file config/default.yaml
# Units: radians, seconds.
/**:
  ros__parameters:
    interpolator: quintic      # linear | cubic | spline | quintic | lspb
    on_limit: scale            # scale: stretch time uniformly to fit the limits; reject: refuse the goal
    synchronize: true          # all joints start and stop together (the lecture's normalized movement)
    pass_through: false        # lspb: pseudo via points so that every waypoint is reached exactly
    # Fixed at start-up:
    # robot: panda             # or ur5, ur10, kinova, xarm7, z1, or a URDF path
    # rate_hz: 100.0           # Hz
    thread_priority: 50        # SCHED_FIFO priority of the setpoint thread where allowed; 0: normal
    # Limits default to the URDF's velocities and, since URDFs have no accelerations, to the
    # robot's documented ones; for the panda (Franka datasheet), in rad/s^2:
    # max_acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    # (every other robot: 5.0 per joint). Give per-joint lists in joint_names order.
