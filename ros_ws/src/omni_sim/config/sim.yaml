# sim_node parameters (ros2 run omni_sim sim_node --ros-args --params-file sim.yaml).
# Defaults are the paper's Table 1; see the package README for units and meaning.
# The section key /**/sim_node matches a node named sim_node under any namespace (rcl matches
# keys against the fully qualified name: a bare "sim_node:" would reach only /sim_node).
/**/sim_node:
  ros__parameters:
    # Robot (paper, Table 1)
    I_v: 11.25          # robot moment of inertia, kg m^2
    M: 9.4              # robot mass, kg
    L: 0.178            # centre-to-wheel distance, m
    k: 0.448            # drive gain, N m per unit of u
    c: 0.1889           # wheel viscous friction, kg m^2/s
    I_w: 0.02108        # wheel moment of inertia, kg m^2
    r: 0.0245           # wheel radius, m
    u_max: 20.0         # bound on each drive input |u_i|
    # The plant: ideal (the paper's model), realistic (slip, motors, encoders, IMU, pose
    # fix, latency: omni_sim.realistic) or mujoco; on those the robot parameters above are
    # the plant's and must stay at their defaults here
    plant: ideal
    plant_base: paper   # realistic: paper (Table 1) or plausible (inertias from geometry)
    plant_seed: -1      # realistic: draw the plant of this seed (-1: the typical plant)
    plant_file: ""      # realistic: a plant YAML (omni-sysid writes one) instead
    noise_seed: 0       # realistic: seeds the sensor noise and the latency jitter
    mujoco_model: ""    # plant mujoco: an MJCF file instead of the model built from the plant
    map_frame: map      # realistic: frame of ground_truth/odom and pose_fix
    # Integration and drive
    rate_hz: 50.0       # control rate, Hz
    physics_dt: 0.0     # integration period, s (divides 1 / rate_hz; 0: the plant's,
                        # 0.005 s RK4 ideal, 0.002 s realistic)
    drive_mode: velocity  # velocity (wheel speeds, rad/s) or voltage (u)
    wheel_speed_max: 40.0  # command bound, rad/s (live)
    drive_kp: 1.5       # wheel-speed loop gain, u per rad/s (live)
    drive_ki: 5.0       # wheel-speed loop integral gain, u per rad (live)
    drive_feedforward: true
    # Time and safety
    lockstep: false     # true: one control period per command, publish /clock
    publish_clock: false
    cmd_timeout: 0.5    # s without a valid command before the wheels stop (live)
    cmd_vel_stamped: false  # cmd_vel is geometry_msgs/TwistStamped (else Twist)
    max_input_bytes: 4096  # larger serialized /wheel_cmd, /initialpose are refused unconverted
    initial_pose: [0.0, 0.0, 0.0]  # reset pose x (m), y (m), phi (rad) (live)
    # Frames and covariances
    frame_prefix: ""    # put before odom_frame and base_frame (e.g. robot1/), on /odom and /tf
    odom_frame: odom
    base_frame: base_link
    publish_tf: true    # odom -> base_link on /tf
    wheel_joints: [wheel_1_joint, wheel_2_joint, wheel_3_joint]
    pose_covariance_diagonal: [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6]
    twist_covariance_diagonal: [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6]
