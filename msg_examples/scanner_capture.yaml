# Capture at the scanner's current pose; the cloud comes out on scanner/points/xyz.
interface: std_srvs/srv/Trigger
target: scanner/capture
kind: service
description: Capture one frame at the current camera pose (no arguments; cloud in metres).
command: ros2 service call /scanner/capture std_srvs/srv/Trigger
data: {}
