# The edge seen in one camera image: where the tracked edge lies on the work plane, in the
# robot base frame, and where the same points are in the image.
# Units are SI (m); frames follow REP 103.

# stamp: the exposure time of the image (the middle of the exposure).
# frame_id: the camera optical frame the image was taken in (camera_optical_frame:
# z forward, x right, y down).
std_msgs/Header header

# Pose of the camera optical frame in base_link at the exposure [m, unit quaternion].
geometry_msgs/Pose camera_pose

# Edge points on the work plane in base_link [m], ordered along the path in the direction
# of travel. Empty when valid is false.
geometry_msgs/Point[] points

# Image position of each point [px], one entry per point: u to the right (column),
# v down (row), with (0, 0) at the centre of the top-left pixel.
float32[] pixel_u
float32[] pixel_v

# false: no usable edge in this image; then points may be empty and reason says why.
bool valid

# Why the edge is not valid, in words, for logs; empty when valid is true.
string reason
