# Regions of interest from a detector: surface points that must be seen (e.g. a screw head).
# data is the three points below as little-endian float32 x, y, z (12 bytes a point):
#   (0.0, 0.0, 0.0625), (0.03125, 0.0, 0.0625), (0.0, 0.03125, 0.0625)
interface: sensor_msgs/msg/PointCloud2
target: tracker/roi_points
kind: topic
description: >-
  Three RoI points in metres in frame "world" (x, y, z float32, unorganised: height 1,
  width 3, 12-byte points, little-endian). A detector working on a capture may send them in
  the camera frame with that capture's stamp instead; any other frame is refused.
command: >-
  ros2 topic pub --once /tracker/roi_points sensor_msgs/msg/PointCloud2
  "{header: {frame_id: world}, height: 1, width: 3,
  fields: [{name: x, offset: 0, datatype: 7, count: 1}, {name: y, offset: 4, datatype: 7,
  count: 1}, {name: z, offset: 8, datatype: 7, count: 1}], is_bigendian: false,
  point_step: 12, row_step: 36,
  data: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 61, 0, 0, 0, 61, 0, 0, 0, 0, 0, 0, 128, 61,
  0, 0, 0, 0, 0, 0, 0, 61, 0, 0, 128, 61], is_dense: true}"
data:
  header:
    frame_id: world
  height: 1
  width: 3
  fields:
    - {name: x, offset: 0, datatype: 7, count: 1}
    - {name: y, offset: 4, datatype: 7, count: 1}
    - {name: z, offset: 8, datatype: 7, count: 1}
  is_bigendian: false
  point_step: 12
  row_step: 36
  data: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 61,
         0, 0, 0, 61, 0, 0, 0, 0, 0, 0, 128, 61,
         0, 0, 0, 0, 0, 0, 0, 61, 0, 0, 128, 61]
  is_dense: true
