# trajectory_server parameters, as a ROS 2 params file (generated: python -m
# trajectory_server.parameters yaml > config/default.yaml):
#   trajectory_server --ros-args --params-file config/default.yaml
# Units: radians, seconds. Commented out: resolved from the robot at start-up.
/**:
  ros__parameters:
    robot: panda  # a robot name or a URDF path; fixed at start-up
    # joint_names: the robot's arm joints
    rate_hz: 100.0  # 1..10000 Hz; fixed at start-up
    thread_priority: 50  # an integer 0..99; fixed at start-up
    interpolator: quintic  # linear, cubic, spline, quintic, lspb, jerk_limited, auto
    blend_acceleration: 0.0  # 0, or per joint 0.001..the robot's documented value
    pass_through: false  # true, false
    # max_velocity: the URDF's
    # max_acceleration: the robot's documented values (panda: Franka datasheet; others 5)
    # max_jerk: the robot's documented values (panda: Franka datasheet, 7500; others 50)
    velocity_scaling: 1.0  # 0.001..1
    acceleration_scaling: 1.0  # 0.001..1
    on_limit: scale  # scale, reject
    synchronize: true  # true, false
    max_duration: 600.0  # 0.01..3600 s
    allow_nonzero_velocity_at_trajectory_end: false  # true, false
    # initial_positions: the robot's home pose
    goal_position_tolerance: 0.01  # 0..0.1 rad
    allow_partial_joints_goal: true  # true, false
    max_points: 10000  # an integer 1..100000
    # tip_frame: the robot's (below)
    max_linear_velocity: 0.25  # 0.001..10 m/s
    max_linear_acceleration: 1.0  # 0.001..100 m/s^2
    max_linear_jerk: 500.0  # 0.001..100000 m/s^3
    max_angular_velocity: 1.0  # 0.001..20 rad/s
    max_angular_acceleration: 4.0  # 0.001..200 rad/s^2
    max_angular_jerk: 2000.0  # 0.001..200000 rad/s^3
    ik_position_tolerance: 0.0001  # 1e-09..0.01 m
    ik_orientation_tolerance: 0.001  # 1e-09..0.1 rad
    singularity_threshold: 0.01  # 0..1
    max_joint_step: 0.1  # 0.0001..3.14159 rad
    joint_states_topic: ''  # a topic; empty: none; fixed at start-up
    joint_states_timeout: 10.0  # 0..3600 s; fixed at start-up
    max_tracking_error: 0.0  # per joint or one value, >= 0; 0: off
    action_monitor_rate: 20.0  # 0.1..1000 Hz; fixed at start-up
    state_publish_rate: 50.0  # 0.1..1000 Hz; fixed at start-up
    goal_time_tolerance: 1.0  # 0..3600 s
    record: false  # true, false; fixed at start-up
    record_path: ''  # a file or folder; empty: the default; fixed at start-up
