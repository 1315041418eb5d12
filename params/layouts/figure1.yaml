# Like figure 1 of the paper: sheets spread on the table, the tracked edge (the boundary of
# their union facing -x) made of straight pieces with vertices, slopes up to 0.2 (11 degrees),
# within 0.630..0.664 m of x, no steps. Valleys (towards -x) are corners of a sheet's outline,
# peaks (towards +x) are where two sheets' edges cross. The sheets run from y = -0.70 to 0.70 m
# so their ends stay out of view along the reference line (y = -0.35 .. 0.35 at x = 0.65).
plane_z: 0.0
sheets:
  - [[0.645, -0.70], [0.95, -0.70], [0.95, -0.20], [0.6644, -0.20], [0.630, -0.42]]
  - [[0.6648, -0.32], [0.95, -0.32], [0.95, 0.08], [0.672, 0.08], [0.632, -0.12]]
  - [[0.6686, -0.04], [0.95, -0.04], [0.95, 0.36], [0.6743, 0.36], [0.640, 0.16]]
  - [[0.6734, 0.24], [0.95, 0.24], [0.95, 0.70], [0.6581, 0.70], [0.642, 0.44]]
