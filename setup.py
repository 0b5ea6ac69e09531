"""ament_python package: ``colcon build`` installs the nodes where ``ros2 run`` looks."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "viewplan_ros"
NODES = ("scanner_node", "tracker_node", "planner_node", "inspector_node", "robot_node")

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["tests", "tests.*"]),
    package_data={PACKAGE: ["data/*", "config/*.yaml", "config/*.xml", "config/graph/*.yaml",
                           "config/cells/*.yaml", "checkpoints/*/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch_scripts", glob("launch_scripts/*")),
        (f"share/{PACKAGE}/msg_examples", glob("msg_examples/*.yaml")),
    ],
    # Pins live in launch_scripts/requirements.txt (ROS wheels and torch cannot be
    # resolved from install_requires on a ROS install; rosdep uses package.xml).
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="viewplan_ros maintainers",
    maintainer_email="maintainers@users.noreply.viewplanros.example",
    description="Learned view planning for the visual inspection of used products.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"viewplan = {PACKAGE}.cli:main"]
        + [f"{node} = {PACKAGE}.nodes.{node}:main" for node in NODES],
    },
)
