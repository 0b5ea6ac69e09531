# Stop the arm: an empty trajectory, as a joint_trajectory_controller takes one.
interface: trajectory_msgs/msg/JointTrajectory
target: robot/joint_trajectory
kind: topic
description: >-
  No joint names, no points: the motion under way is preempted, the arm brakes within its
  acceleration limits and holds there; robot/status says stopped, with the joints it rests at.
command: >-
  ros2 topic pub --once /robot/joint_trajectory trajectory_msgs/msg/JointTrajectory "{}"
data: {}
