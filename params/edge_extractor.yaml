# Edge extraction: the first light-to-dark transition along base +x in each image, with
# sub-pixel accuracy, put on the work plane with the camera pose at the exposure.
edge_extractor:
  ros__parameters:
    plane_z: 0.0             # height of the work plane in base_link [m]
    joint_history: 0.5       # joint states kept for the pose at an exposure [s]
    edge:
      min_contrast: 0.1      # least table/sheet contrast [fraction of full scale]
      confirm: 2             # pixels confirming each side of a transition
      max_window: 12         # longest transition window on either side [px]
      level_pixels: 4        # pixels averaged for each local level
      line_step: 1           # scan every n-th line
      outlier_px: 4.0        # points this far from the median of their neighbours are dropped [px]
      min_points: 20         # fewest points of a valid observation
