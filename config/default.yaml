# trajectory_server parameters, as a ROS 2 params file:
#   ros2 run trajectory_server trajectory_server --ros-args --params-file config/default.yaml
# Units: radians, seconds.
/**:
  ros__parameters:
    interpolator: quintic      # linear | cubic | spline | quintic | lspb
    on_limit: scale            # scale: stretch time uniformly to fit the limits; reject: refuse the goal
    synchronize: true          # all joints start and stop together (the lecture's normalized movement)
    pass_through: false        # lspb: pseudo via points so that every waypoint is reached exactly
