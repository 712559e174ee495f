# estimator_node parameters (ros2 run omni_sim estimator_node --ros-args -r __ns:=/robot1
#   --params-file estimator.yaml). The section key is robot_localization's node name, so one
# file configures either node under any namespace; robot_localization ignores the
# estimator's own names (rate_hz and the noises), its sensor settings (odom0, ...) are
# not read here. Units and meaning: omni_sim/realistic/estimator.py (EkfConfig).
/**/ekf_filter_node:
  ros__parameters:
    # Frames (robot_localization's names and defaults, but world_frame)
    map_frame: map                # frame of the pose fixes (the simulator's map_frame)
    odom_frame: odom              # frame of the wheel odometry
    base_link_frame: base_link    # the robot's frame: child of odometry/filtered
    world_frame: map              # frame of the estimate: map fuses the map-frame fixes
    publish_tf: true              # map -> odom on /tf (odom -> base_link if world_frame: odom)
    # Time
    frequency: 0.0                # Hz; 0: publish once per odometry (lockstep). robot_localization needs > 0
    history_length: 0.5           # s: how old a pose fix may be and still be fused at its time
    rate_hz: 50.0                 # Hz: the simulator's control rate; stamps lie on its grid
    initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x y z roll pitch yaw vx vy vz vroll vpitch vyaw ax ay az; x, y, yaw, vx, vy, vyaw read
    # Process noise (Q = value^2 per second)
    position_noise: 0.01          # random walk of x and y, m/sqrt(s)
    heading_noise: 0.01           # random walk of yaw, rad/sqrt(s)
    accel_noise: 0.5              # white acceleration of vx and vy, m/s^2/sqrt(Hz)
    angular_accel_noise: 1.0      # white angular acceleration, rad/s^2/sqrt(Hz)
    bias_walk: 0.0001             # random walk of the gyro's bias, rad/s/sqrt(s)
    # Odometry's model error (slip), added to each twist's own variance (1 sigma)
    twist_linear_noise: 0.0       # on vx and vy, m/s
    twist_angular_noise: 0.0      # on the yaw rate, rad/s (large: the gyro gives the yaw rate)
    # Uncertainty at a start or set_pose (standard deviations)
    initial_position_std: 0.01    # x and y, m
    initial_heading_std: 0.01     # yaw, rad
    initial_velocity_std: 0.05    # vx and vy (at rest), m/s
    initial_omega_std: 0.05       # yaw rate (at rest), rad/s
    initial_bias_std: 0.01        # the gyro's bias, rad/s
    # Measurements
    min_variance: 1.0e-9          # smaller measurement variances are raised to this (robot_localization's)
    twist_gate: 0.0               # Mahalanobis gate of the odometry twist, chi-square on d^2 (3 DoF); 0: off
    gyro_gate: 0.0                # gate of the IMU yaw rate (1 DoF); 0: off
    pose_gate: 0.0                # gate of a pose fix (3 DoF, e.g. 16.3 for 0.1 %); 0: off
