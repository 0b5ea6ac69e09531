# Ask for the coverage so far; the answer is JSON in the response's message field.
interface: std_srvs/srv/Trigger
target: tracker/report
kind: service
description: Report coverage (percent of required points) and counts as JSON (no arguments).
command: ros2 service call /tracker/report std_srvs/srv/Trigger
data: {}
