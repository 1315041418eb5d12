# The desired trajectory: impedance smoothing of the sensed path (section 3 of the paper).
# E, D, M, s_r and max_acceleration are per base-frame axis [x, y, z]; the camera senses x (the
# edge normal), y and z follow the reference motion. All of these can be set while running.
impedance_trajectory:
  ros__parameters:
    method: modified         # explicit | impedance (section 3.1) | modified (section 3.2)
    E: [1.0, 1.0, 1.0]
    D: [0.06, 0.0, 0.0]      # [s]
    M: [0.001, 0.0, 0.0]     # [s^2]
    s_r: [0.0, 0.0, 0.0]     # desired offset of the tool from the edge [m]
    n_i: 25                  # horizon of the sensed path [cycles]
    n_d: 15                  # points of the desired trajectory beyond the current one
    cycle_time: 0.012        # [s]
    # Cartesian limit of the desired path [m/s^2]. Along x the limit actually applied is what
    # joint_acceleration_fraction of the joint limits leaves after the reference motion's own
    # acceleration, through the Jacobian (on the reference line the KR6 allows 4.5 to 5.1 m/s^2
    # in x with nothing else moving, joint_a2 binds); these values cap it.
    max_acceleration: [8.0, 8.0, 4.0]
    joint_acceleration_fraction: 0.8   # of each joint's limit the desired path may use
    stop_deceleration: 2.0   # along the reference when the edge is lost [m/s^2]
    start_delay: 0.5         # at rest before the reference motion starts [s]
    prediction:
      max_gap: 0.004         # wider gaps between edge points are unseen [m]
      step_jump: 0.002       # larger jumps between neighbours are steps, not ramps [m]
