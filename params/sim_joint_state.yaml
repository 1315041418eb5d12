# The simulated robot: a KUKA controller seen through a 12 ms position interface.
# Arrays are per joint in URDF order (joint_a1 .. joint_a6). With these values a small step
# command reaches 63 % after 65 to 80 ms (2 cycles of dead time plus a 6 to 8 Hz position loop).
sim_joint_state:
  ros__parameters:
    cycle_time: 0.012                          # [s]; 0.004 for RSI's fast mode
    substeps: 12                               # integration steps per cycle
    dead_time: [0.024, 0.024, 0.024, 0.024, 0.024, 0.024]      # [s]
    natural_frequency: [38.0, 38.0, 42.0, 48.0, 48.0, 52.0]     # [rad/s]
    damping_ratio: [0.9, 0.9, 0.9, 0.9, 0.9, 0.9]
    encoder_noise: 1.0e-5                      # standard deviation [rad]
    seed: 1
