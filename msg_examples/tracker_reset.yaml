# Start a new inspection: forget every covered point and RoI.
interface: std_srvs/srv/Trigger
target: tracker/reset
kind: service
description: Clear the coverage state and RoIs (no arguments; coverage drops to 0 percent).
command: ros2 service call /tracker/reset std_srvs/srv/Trigger
data: {}
