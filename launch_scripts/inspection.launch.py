"""ros2 launch file for users with a full ROS 2 install (launch is not on the package index).

    ros2 launch viewplan_ros inspection.launch.py policy:=greedy motor_seed:=5

Starts the same four nodes as launch_scripts/inspection_graph.py; call
/inspector/inspect (std_srvs/srv/Trigger) to run an inspection.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "mesh": ("", "mesh file (empty: bundled default motor)"),
    "motor_seed": ("-1", "generated motor seed (-1: off)"),
    "policy": ("heuristic", "random, greedy or heuristic"),
    "task": ("coverage", "coverage or roi"),
    "target_coverage": ("90.0", "target coverage [%]"),
    "max_views": ("10", "view budget"),
}


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()]
    cfg = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    obj = {"mesh": cfg["mesh"], "motor_seed": cfg["motor_seed"]}
    return LaunchDescription(args + [
        Node(package="viewplan_ros", executable="scanner_node", parameters=[obj]),
        Node(package="viewplan_ros", executable="tracker_node",
             parameters=[{**obj, "task": cfg["task"]}]),
        Node(package="viewplan_ros", executable="planner_node",
             parameters=[{**obj, "policy": cfg["policy"],
                          "target_coverage": cfg["target_coverage"],
                          "max_views": cfg["max_views"]}]),
        Node(package="viewplan_ros", executable="inspector_node",
             parameters=[{"target_coverage": cfg["target_coverage"],
                          "max_views": cfg["max_views"], "policy": cfg["policy"]}]),
    ])
