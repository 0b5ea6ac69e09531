# Run a whole inspection (plan, capture, track until done); JSON summary in the response.
interface: std_srvs/srv/Trigger
target: inspector/inspect
kind: service
description: Run one inspection to the end; JSON summary (views, coverage percent) returned.
command: ros2 service call /inspector/inspect std_srvs/srv/Trigger
data: {}
