# Drive the arm and turntable as a joint_trajectory_controller is driven: every joint, named.
interface: trajectory_msgs/msg/JointTrajectory
target: robot/joint_trajectory
kind: topic
description: >-
  From the default cell's home, the shoulder pans 0.3 rad and the turntable turns 0.5 rad,
  reaching the point 3 s after the start (no velocities: one stop-to-stop trapezoid); header
  stamp 0 (start when it comes). robot_node checks the joints, limits, timing and collisions,
  runs it and reports moving then arrived, or refused with the reason, on robot/status.
command: >-
  ros2 topic pub --once /robot/joint_trajectory trajectory_msgs/msg/JointTrajectory
  "{joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
  wrist_2_joint, wrist_3_joint, turntable_joint], points: [{positions: [0.08, -1.34, 0.44,
  -0.67, -1.5708, 0.0, 0.5], time_from_start: {sec: 3}}]}"
data:
  joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
                wrist_2_joint, wrist_3_joint, turntable_joint]
  points:
    - positions: [0.08, -1.34, 0.44, -0.67, -1.5708, 0.0, 0.5]
      time_from_start: {sec: 3}
