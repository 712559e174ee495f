# reference_node parameters; see the package README.
reference_node:
  ros__parameters:
    task: circle            # circle or point
    circle_radius: 1.0      # R, m
    circle_omega: 0.5       # w, rad/s
    circle_center: [0.0, 0.0]  # m
    point_start: [0.0, 0.0]    # m
    point_goal: [1.0, 1.0]     # m
    point_duration: 3.0     # s to reach the goal (0: a step)
    heading: 0.0            # reference heading, rad
    frame_id: odom
    rate_hz: 0.0            # > 0: also publish at this rate on the node clock, Hz
    path_points: 100        # poses in /reference_path
