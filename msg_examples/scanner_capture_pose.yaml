# Move the simulated scanner to a pose and capture there (a camera on a robot arm would do both).
interface: geometry_msgs/msg/PoseStamped
target: scanner/capture_pose
kind: topic
description: >-
  Capture at the camera optical frame (z forward) 0.47 m above the world origin, looking down
  at it (180 deg about x: quaternion x=1, y=0, z=0, w=0); position in metres, frame "world".
command: >-
  ros2 topic pub --once /scanner/capture_pose geometry_msgs/msg/PoseStamped
  "{header: {frame_id: world}, pose: {position: {x: 0.0, y: 0.0, z: 0.47},
  orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}}}"
data:
  header:
    frame_id: world
  pose:
    position: {x: 0.0, y: 0.0, z: 0.47}
    orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}
