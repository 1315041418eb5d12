# An edge with discontinuities: 45 mm step towards +x at y = -0.10 and a 35 mm step back
# at y = 0.12, followed by a slanted edge. Three sheets sharing their boundaries in y.
# Tracked edge: x in 0.605..0.665 m for |y| <= 0.45, y from -0.65 to 0.65.
plane_z: 0.0
sheets:
  - [[0.6200, -0.6500], [0.9200, -0.6500], [0.9200, -0.1000], [0.6200, -0.1000]]
  - [[0.6650, -0.1000], [0.9200, -0.1000], [0.9200, 0.1200], [0.6650, 0.1200]]
  - [[0.6300, 0.1200], [0.9200, 0.1200], [0.9200, 0.6500], [0.5900, 0.6500]]
