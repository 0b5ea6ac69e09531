# Start a new inspection: forget every covered point (a detector's RoIs are kept).
interface: std_srvs/srv/Trigger
target: tracker/reset
kind: service
description: >-
  Clear the coverage state (no arguments; coverage drops to 0 percent). RoIs a detector sent
  on tracker/roi_points are kept; grown RoIs (task roi without a detector) are grown anew.
  The reply names the new inspection; inspector_node fails an inspection reset under it.
command: ros2 service call /tracker/reset std_srvs/srv/Trigger
data: {}
