# The simulated camera on the flange: renders the layout from the true camera pose at each
# exposure (URDF camera_optical_frame) and publishes /camera/image_raw (mono8) and
# /camera/camera_info stamped with the exposure time.
sim_camera:
  ros__parameters:
    layout: params/layouts/figure1.yaml  # relative to the package share directory
    period: 0.020                        # one image field every 20 ms [s]
    latency: 0.004                       # exposure to publication (readout, transfer) [s]
    camera:                              # sensor_msgs/CameraInfo: 640 x 480, sees +-0.25 m of path
      width: 640
      height: 480
      distortion_model: plumb_bob
      d: [0.0, 0.0, 0.0, 0.0, 0.0]
      k: [760.0, 0.0, 319.5, 0.0, 760.0, 239.5, 0.0, 0.0, 1.0]
      r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
      p: [760.0, 0.0, 319.5, 0.0, 0.0, 760.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    render:
      light: 200.0                       # table grey level
      dark: 40.0                         # sheet grey level
      noise_sigma: 2.5                   # Gaussian pixel noise [grey levels]
      blur_sigma: 0.6                    # focus and motion blur [px]
      exposure_jitter: 0.03              # relative gain change between fields
      seed: 11
