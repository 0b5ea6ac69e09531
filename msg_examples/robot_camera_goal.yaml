# Move the camera (on robot_node's arm) to a view; it answers on robot/status and robot/arrived.
interface: geometry_msgs/msg/PoseStamped
target: robot/camera_goal
kind: topic
description: >-
  Camera optical frame (z forward) 0.4 m above the object's origin, looking down at it (180 deg
  about x: quaternion x=1, y=0, z=0, w=0); frame "world" (the object frame, on the turntable).
  robot_node finds the joints (IK, free roll about the optical axis), a collision-free path and
  its timing, moves, and reports moving then arrived (or failed, with why) on robot/status.
command: >-
  ros2 topic pub --once /robot/camera_goal geometry_msgs/msg/PoseStamped
  "{header: {frame_id: world}, pose: {position: {x: 0.0, y: 0.0, z: 0.4},
  orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}}}"
data:
  header:
    frame_id: world
  pose:
    position: {x: 0.0, y: 0.0, z: 0.4}
    orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}
