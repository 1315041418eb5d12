# Parameters every edge_servo node shares (the /** section applies to all of them).
/**:
  ros__parameters:
    # Robot model, relative to the package share directory. A non-empty robot_description
    # (URDF XML, as robot_state_publisher takes it) replaces the file.
    urdf_file: urdf/kr6r900sixx.urdf
    robot_description: ""
    base_frame: base_link
    tool_frame: tcp                       # glue nozzle tip, 0.25 m along tool0 z
    camera_frame: camera_optical_frame
    # Originally programmed motion (the paper's straight line in y, back and forth).
    reference:
      start: [0.65, -0.35, 0.005]         # TCP at the start of the first pass [m], base_link
      end: [0.65, 0.35, 0.005]            # TCP at its end [m]
      speed: 0.7                          # [m/s]
      acceleration: 5.0                   # at each reversal [m/s^2]
      rpy: [0.0, 3.141592653589793, 0.0]  # tool pointing down, its x towards the robot
    # The start configuration is the IK solution nearest to this seed (elbow up).
    start_seed: [-0.5, -1.2, 1.6, 0.0, 1.2, 0.5]
