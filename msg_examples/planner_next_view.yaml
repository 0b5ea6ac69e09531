# Ask for the next best view from the current camera pose; the answer is a one-pose Path
# (an empty Path whose frame_id starts with "error:" is an error, an empty one otherwise: done).
interface: nav_msgs/srv/GetPlan
target: planner/next_view
kind: service
description: >-
  Next view from the current camera pose (start, metres, frame "world"); goal is unused
  (empty pose in "world"), tolerance 0.0 m.
command: >-
  ros2 service call /planner/next_view nav_msgs/srv/GetPlan
  "{start: {header: {frame_id: world}, pose: {position: {x: 0.0, y: 0.0, z: 0.47},
  orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}}}, goal: {header: {frame_id: world}},
  tolerance: 0.0}"
data:
  start:
    header:
      frame_id: world
    pose:
      position: {x: 0.0, y: 0.0, z: 0.47}
      orientation: {x: 1.0, y: 0.0, z: 0.0, w: 0.0}
  goal:
    header:
      frame_id: world
  tolerance: 0.0
