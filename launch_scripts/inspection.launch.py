"""ros2 launch file for users with a full ROS 2 install (launch is not on the package index).

    ros2 launch viewplan_ros inspection.launch.py policy:=greedy motor_seed:=5
    ros2 launch viewplan_ros inspection.launch.py task:=roi n_rois:=2 policy:=sl
    ros2 launch viewplan_ros inspection.launch.py cell:=default policy:=greedy

Starts the same nodes with the same parameters as `viewplan inspect` and
launch_scripts/inspection_graph.py: the task's nav2-style file (viewplan_ros/config/graph/)
plus the arguments given, both through viewplan_ros.nodes.graph_params; then call
/inspector/inspect (std_srvs/srv/Trigger) to run an inspection. With ``cell:=`` robot_node
(the simulated arm) starts too; for a real arm, leave it out of the graph (README, "Robot
cell: replacing the simulated arm").
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from viewplan_ros.nodes.graph_params import (
    FASTDDS_PROFILE, LAUNCH_ARGUMENTS, graph_nodes, launch_parameters,
)


def _nodes(context, *args, **kwargs):
    arguments = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    params = launch_parameters(arguments)
    return [Node(package="viewplan_ros", executable=name, name=name, output="screen",
                 parameters=[params[name]]) for name in graph_nodes(params)]


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument(name, default_value="", description=text)
            for name, text in LAUNCH_ARGUMENTS.items()]
    profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILE))
    return LaunchDescription(args + [
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", profile),
        OpaqueFunction(function=_nodes),
    ])
