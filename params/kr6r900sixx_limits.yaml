# Joint acceleration limits of the KUKA KR6 R900 sixx [rad/s^2] (KR AGILUS sixx specification).
# URDF carries position and velocity limits only; every edge_servo node that needs acceleration
# limits reads them from here (ros2_control / MoveIt key: joint_limits.<joint>.max_acceleration).
/**:
  ros__parameters:
    joint_limits:
      joint_a1:
        max_acceleration: 21.666
      joint_a2:
        max_acceleration: 6.889
      joint_a3:
        max_acceleration: 31.416
      joint_a4:
        max_acceleration: 133.056
      joint_a5:
        max_acceleration: 135.558
      joint_a6:
        max_acceleration: 268.383
