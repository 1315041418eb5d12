# Like figure 1 of the paper: straight edges of randomly spread sheets, with vertices where
# the left sides of the sheets turn and where they cross. Four rectangles, x by y size
# 0.30 x 0.42, 0.30 x 0.30, 0.30 x 0.30, 0.30 x 0.42 m, centred at (0.77, -0.44),
# (0.79, -0.13), (0.76, 0.14), (0.80, 0.45) and turned by 7, -11, 14, -6 deg.
# Tracked edge (first light-to-dark along +x): x in 0.578..0.655 m for |y| <= 0.45,
# sheets from y = -0.65 to 0.65 so that the ends stay out of view along the reference line.
plane_z: 0.0
sheets:
  - [[0.6467, -0.6667], [0.9445, -0.6302], [0.8933, -0.2133], [0.5955, -0.2498]]
  - [[0.6141, -0.2486], [0.9086, -0.3059], [0.9659, -0.0114], [0.6714, 0.0459]]
  - [[0.6507, -0.0418], [0.9418, 0.0307], [0.8693, 0.3218], [0.5782, 0.2493]]
  - [[0.6289, 0.2568], [0.9272, 0.2255], [0.9711, 0.6432], [0.6728, 0.6745]]
