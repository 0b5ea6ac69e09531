"""robot_node: the simulated UR5 + turntable, alone (in process) and in the multi-process graph.

In-process tests drive one RobotNode (and a ScannerNode) through the test harness of
test_nodes_inprocess.py; the multi-process tests run whole inspections through NodeGraph with
robot_node as its own process, record every JointState it publishes and re-check them with
core.motion.check_states, independently of the node's own checks.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from conftest import next_domain_id
from test_graph import _env, _wait
from test_nodes_inprocess import FAST_TRACKER, set_parameter_msg, wait_until
from viewplan_ros.core.cell import DEFAULT_CELL, Cell
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.poses import CameraPose, spherical_pose
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import msg_to_pose, pose_stamped, stamp_key
from viewplan_ros.nodes.graph import GraphConfig, NodeGraph
from viewplan_ros.nodes.graph_params import (
    FLOAT_PARAMETERS, ROUTES, STRING_PARAMETERS, graph_nodes, graph_parameters,
)
from viewplan_ros.core.motion import (
    SegmentMotion, TrajectoryRefused, segment_profile, trajectory_from_points,
)
from viewplan_ros.nodes.robot_node import RobotNode
from viewplan_ros.nodes.scanner_node import ScannerNode

TIMEOUT = 20.0
#: Fast simulated motion: a 3 s move takes 0.1 s.
FAST = {"speedup": 30.0}
#: Views of the default motor under the default cell (checked against Cell.feasible below).
REACHABLE = [(0.0, 1.0, 0.4), (3.14, 1.0, 0.4), (1.0, 1.9, 0.3), (0.0, 0.3, 0.4)]
UNREACHABLE = (0.0, 1.0, 3.0)  # 3 m away: beyond the arm at every turntable angle
COLLIDING = (0.0, 1.57, 0.05)  # 5 cm from the object centre: the camera is inside it


@pytest.fixture(scope="module")
def cell() -> Cell:
    """The default cell with the default motor, as robot_node builds it."""
    mesh, _ = load_object()
    return Cell.default().with_object(mesh)


# -- helpers ---------------------------------------------------------------------------------
class RobotIO:
    """Client side of a robot_node: goals and trajectories out, state and answers in."""

    def __init__(self, graph) -> None:
        self.graph = graph
        self.states = graph.subscribe(JointState, ifc.ROBOT_JOINT_STATES, ifc.ROBOT_STATE)
        self.status = graph.subscribe(String, ifc.ROBOT_STATUS, ifc.PROGRESS)
        self.arrived = graph.subscribe(PoseStamped, ifc.ROBOT_ARRIVED, ifc.COMMANDS)
        self.goals = graph.publisher(PoseStamped, ifc.ROBOT_CAMERA_GOAL, ifc.COMMANDS)
        self.trajectories = graph.publisher(JointTrajectory, ifc.ROBOT_TRAJECTORY, ifc.COMMANDS)

    def answer(self, stamp: Time, states: tuple[str, ...], kind: str = "goal",
               timeout: float = TIMEOUT) -> dict:
        """The first status of ``stamp`` in one of ``states``."""
        key = list(stamp_key(stamp))

        def match(msg: String) -> bool:
            status = json.loads(msg.data)
            return (status["kind"], status["goal"]) == (kind, key) and status["state"] in states

        return json.loads(self.status.wait(match, timeout, f"{kind} {key} {states}").data)

    def goal(self, view: CameraPose, frame: str = ifc.WORLD_FRAME) -> dict:
        """Send a camera goal; its final status (arrived or failed)."""
        stamp = self.graph.now()
        self.goals.publish(pose_stamped(view, Header(stamp=stamp, frame_id=frame)))
        return self.answer(stamp, ("arrived", "failed"))

    def trajectory(self, names: list[str], points: list[tuple[float, list, list]]) -> dict:
        """Send a JointTrajectory of (time_from_start, positions, velocities); its answer."""
        stamp = self.graph.now()
        msg = JointTrajectory(header=Header(stamp=stamp), joint_names=names)
        for t, positions, velocities in points:
            msg.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in positions], velocities=[float(v) for v in velocities],
                time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
        self.trajectories.publish(msg)
        return self.answer(stamp, ("arrived", "refused"), kind="trajectory")

    def positions(self) -> np.ndarray:
        return np.array([m.position for m in self.states.items])


def recheck(cell: Cell, configs: np.ndarray) -> list[str]:
    """The independent dense re-check of recorded joint states: limits and collisions on
    every state and along the straight segments between consecutive states."""
    from viewplan_ros.core.motion import check_states

    assert len(configs) >= 2
    assert all(cell.within_limits(q) for q in configs)
    return check_states(cell, configs, max_step=0.01)


# -- ROS-free motion helpers -----------------------------------------------------------------
def test_segment_profile_arrives_on_time_within_the_limits() -> None:
    v_max, a_max = np.array([1.0, 1.0]), np.array([2.0, 2.0])
    profile = segment_profile(np.array([1.0, -0.5]), 2.0, v_max, a_max)
    motion = SegmentMotion(np.array([0.0, 2.0]), np.array([[0.0, 0.0], [1.0, -0.5]]), v_max,
                           a_max)
    ts = np.linspace(0.0, 2.0, 401)
    q = np.array([motion.sample(t)[0] for t in ts])
    dq = np.array([motion.sample(t)[1] for t in ts])
    np.testing.assert_allclose(q[-1], [1.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(q[:, 1], -0.5 * q[:, 0], atol=1e-12)  # the straight segment
    assert np.all(np.abs(dq) <= v_max + 1e-9)
    assert np.all(np.abs(np.diff(dq, axis=0)) / (ts[1] - ts[0]) <= a_max + 1e-6)
    assert profile.duration == 2.0
    with pytest.raises(ValueError, match="needs at least 1.500 s.*joint b"):
        segment_profile(np.array([0.1, 1.0]), 1.0, v_max, a_max, ["a", "b"])


# -- in process: one robot_node --------------------------------------------------------------
def test_robot_publishes_state_poses_description_and_markers(make_graph, cell) -> None:
    graph = make_graph(FAST, RobotNode)
    states = graph.subscribe(JointState, ifc.ROBOT_JOINT_STATES, ifc.ROBOT_STATE)
    cameras = graph.subscribe(PoseStamped, ifc.ROBOT_CAMERA_POSE, ifc.ROBOT_STATE)
    flanges = graph.subscribe(PoseStamped, ifc.ROBOT_FLANGE_POSE, ifc.ROBOT_STATE)
    description = graph.subscribe(String, ifc.ROBOT_DESCRIPTION, ifc.LATCHED)
    markers = graph.subscribe(MarkerArray, ifc.ROBOT_MARKERS, ifc.LATCHED)
    start = time.monotonic()
    wait_until(lambda: len(states.items) >= 20, TIMEOUT, "20 joint states")
    rate = (len(states.items) - 1) / (time.monotonic() - start)
    assert 10 < rate < 80  # state_rate 50 Hz (a loaded machine is slower)
    state = states.items[-1]
    assert list(state.name) == list(cell.joint_names)
    np.testing.assert_allclose(state.position, cell.home, atol=1e-12)
    camera = cameras.wait(what="camera pose")
    assert camera.header.frame_id == ifc.WORLD_FRAME
    np.testing.assert_allclose(msg_to_pose(camera.pose).position,
                               cell.camera_pose(cell.home).position, atol=1e-6)
    assert flanges.wait(what="flange pose").header.frame_id == ifc.CELL_FRAME
    urdf = description.wait(what="robot_description").data
    assert urdf == cell.urdf() and "turntable_joint" in urdf
    names = {m.text for m in markers.wait(what="markers").markers}
    assert {"table", "turntable", "camera", "object"} <= names


def test_goals_arrive_and_every_published_state_is_allowed(make_graph, cell) -> None:
    graph = make_graph(FAST, RobotNode)
    io = RobotIO(graph)
    for view in REACHABLE:
        assert cell.feasible(spherical_pose(*view)).ok, view
        status = io.goal(spherical_pose(*view))
        assert status["state"] == "arrived", status
        assert status["motion_time"] > 0 and status["path_length"] > 0
        assert status["capture_time"] == cell.capture_time
        goal_stamp = tuple(status["goal"])
        reached = io.arrived.wait(lambda m: stamp_key(m.header.stamp) == goal_stamp,
                                  what="arrival")
        pose = msg_to_pose(reached.pose)
        wanted = spherical_pose(*view)
        assert np.linalg.norm(pose.position - wanted.position) < 2e-3
        assert np.dot(pose.optical_axis, wanted.optical_axis) > np.cos(np.radians(1.0))
    # re-sent goal (same stamp): answered again, not planned again
    before = len(io.status.items)
    stamp = Time(sec=int(status["goal"][0]), nanosec=int(status["goal"][1]))
    io.goals.publish(pose_stamped(wanted, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: len(io.status.items) > before, TIMEOUT, "the re-sent goal's answer")
    assert json.loads(io.status.items[-1].data)["state"] == "arrived"
    assert recheck(cell, io.positions()) == []


def test_a_new_goal_while_moving_preempts_the_old_one(make_graph, cell) -> None:
    graph = make_graph({"speedup": 0.5}, RobotNode)
    io = RobotIO(graph)
    first = graph.now()
    io.goals.publish(pose_stamped(spherical_pose(*REACHABLE[1]),
                                  Header(stamp=first, frame_id=ifc.WORLD_FRAME)))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0  # > 2 s at half speed
    moved = io.goal(spherical_pose(*REACHABLE[0]))  # sent while the first one moves
    assert moved["state"] == "arrived", moved
    preempted = io.answer(first, ("preempted",))
    assert "while moving" in preempted["reason"]
    assert not [m for m in io.status.items if json.loads(m.data)["goal"] == list(
        stamp_key(first)) and json.loads(m.data)["state"] == "arrived"]
    assert recheck(cell, io.positions()) == []


def test_unreachable_colliding_and_bad_goals_fail_naming_why(make_graph, cell) -> None:
    graph = make_graph(FAST, RobotNode)
    io = RobotIO(graph)
    far = io.goal(spherical_pose(*UNREACHABLE))
    assert far["state"] == "failed" and "IK failed" in far["reason"], far
    inside = io.goal(spherical_pose(*COLLIDING))
    assert inside["state"] == "failed" and "collision" in inside["reason"], inside
    assert "object" in inside["reason"] and ["camera_link", "object"] in inside["collisions"]
    frame = io.goal(spherical_pose(*REACHABLE[0]), frame="cell")
    assert frame["state"] == "failed" and "frame 'cell'" in frame["reason"], frame
    nan = pose_stamped(spherical_pose(*REACHABLE[0]),
                       Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME))
    nan.pose.position.x = float("nan")
    io.goals.publish(nan)
    assert "NaN" in io.answer(nan.header.stamp, ("failed",))["reason"]
    np.testing.assert_allclose(io.states.items[-1].position, cell.home, atol=1e-12)
    assert io.goal(spherical_pose(*REACHABLE[0]))["state"] == "arrived"  # still answers


def test_bad_trajectories_are_refused_naming_why(make_graph, cell) -> None:
    graph = make_graph(FAST, RobotNode)
    io = RobotIO(graph)
    names = list(cell.joint_names)
    home = cell.home.copy()
    target = home.copy()
    target[0] += 0.5
    beyond = home.copy()
    beyond[1] = cell.upper[1] + 0.1
    nan = target.copy()
    nan[2] = float("nan")
    cases = {
        "unknown joint name": (names[:-1] + ["gripper_joint"], [(2.0, target, [])]),
        "missing joint name": (names[:-1], [(2.0, target[:-1], [])]),
        "NaN": (names, [(2.0, nan, [])]),
        "beyond its limits": (names, [(2.0, beyond, [])]),
        "velocity 5.0000 rad/s beyond": (names, [(2.0, target, [5.0] + [0.0] * (len(names) - 1))]),
        "does not increase": (names, [(2.0, target, []), (1.0, home, [])]),
        "needs at least": (names, [(0.1, target, [])]),
        "4 positions for 7 joints": (names, [(2.0, target[:4], [])]),
    }
    for reason, (joint_names, points) in cases.items():
        status = io.trajectory(joint_names, points)
        assert status["state"] == "refused" and reason in status["reason"], (reason, status)
    # joint order is free; a good trajectory still runs afterwards
    order = names[::-1]
    status = io.trajectory(order, [(2.0, target[::-1], []), (4.0, home[::-1], [])])
    assert status["state"] == "arrived", status
    np.testing.assert_allclose(io.states.items[-1].position, home, atol=1e-9)
    assert recheck(cell, io.positions()) == []


def test_trajectory_through_the_table_is_refused(cell) -> None:
    """The straight path from home to a pose below the table top collides (ROS-free)."""
    down = cell.home.copy()
    down[1] = -0.2  # shoulder lifted down: the forearm goes into the table
    with pytest.raises(TrajectoryRefused, match="table"):
        trajectory_from_points(cell, cell.home, cell.joint_names, [10.0], [down], [[]])


def _cell_file(tmp_path: Path, name: str, edit) -> Path:
    """A copy of the default cell, changed by ``edit(data)`` (its URDF is package://, so the
    copy loads from anywhere)."""
    data = yaml.safe_load(DEFAULT_CELL.read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_cell_that_does_not_load_is_refused_and_the_old_one_stays(make_graph, cell,
                                                                     tmp_path) -> None:
    graph = make_graph(FAST, RobotNode)
    robot = graph.nodes[0]
    description = graph.subscribe(String, ifc.ROBOT_DESCRIPTION, ifc.LATCHED)
    before = description.wait(what="robot_description").data
    missing_urdf = _cell_file(tmp_path, "missing.yaml",
                              lambda d: d["robot"].update(urdf="no_such_robot.urdf"))
    bad_transform = _cell_file(tmp_path, "transform.yaml",
                               lambda d: d["robot"]["base"].update(xyz=[0.0, "up"]))
    for path, words in ((missing_urdf, "no_such_robot.urdf"), (bad_transform, "base"),
                        (tmp_path / "absent.yaml", "not found")):
        response = graph.call(SetParameters, "/robot_node/set_parameters",
                              set_parameter_msg("cell", str(path)))
        result = response.results[0]
        assert not result.successful and words in result.reason, (path.name, result.reason)
        assert robot.get_parameter("cell").value == ""
    time.sleep(0.3)  # nothing new on the latched topic
    assert [m.data for m in description.items] == [before]
    io = RobotIO(graph)
    assert io.goal(spherical_pose(*REACHABLE[0]))["state"] == "arrived"  # the old cell moves
    # a cell that loads is taken: no turntable, six joints
    fixed = _cell_file(tmp_path, "fixed.yaml", lambda d: d["turntable"].pop("joint"))
    response = graph.call(SetParameters, "/robot_node/set_parameters",
                          set_parameter_msg("cell", str(fixed)))
    assert response.results[0].successful, response.results[0].reason
    description.wait(lambda m: m.data != before, what="the new robot_description")
    wait_until(lambda: len(io.states.items[-1].name) == 6, TIMEOUT, "six joint states")


def test_a_bad_cell_at_start_up_stops_the_node_with_the_reason(ros_domain, tmp_path) -> None:
    import rclpy
    from rclpy.context import Context

    from viewplan_ros.core.cell import CellError

    path = _cell_file(tmp_path, "missing.yaml",
                      lambda d: d["robot"].update(urdf="no_such_robot.urdf"))
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain, args=["--ros-args", "-p", f"cell:={path}"])
    try:
        with pytest.raises(CellError, match="no_such_robot.urdf"):
            RobotNode(context=context)
    finally:
        rclpy.try_shutdown(context=context)


def test_scanner_captures_at_the_robot_pose_or_refuses_naming_why(make_graph, cell) -> None:
    graph = make_graph({**FAST, "pose_source": "robot", "max_pose_age": 0.5}, ScannerNode,
                       RobotNode)
    io = RobotIO(graph)
    poses = graph.subscribe(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)
    errors = graph.subscribe(String, ifc.SCANNER_ERRORS, ifc.PROGRESS)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    assert io.goal(spherical_pose(*REACHABLE[1]))["state"] == "arrived"
    reached = msg_to_pose(io.arrived.items[-1].pose)
    stamp = graph.now()
    asked = spherical_pose(*REACHABLE[0])  # not where the robot is: the robot's pose wins
    request.publish(pose_stamped(asked, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    taken = msg_to_pose(poses.wait_stamp(stamp, what="capture pose").pose)
    np.testing.assert_allclose(taken.position, reached.position, atol=1e-6)
    # robot gone: the capture is refused on scanner/errors, naming robot_node
    robot = graph.nodes[1]
    graph.executor.remove_node(robot)
    robot.destroy_node()
    graph.nodes.remove(robot)
    time.sleep(0.6)
    stamp = graph.now()
    request.publish(pose_stamped(asked, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    error = json.loads(errors.wait(lambda m: json.loads(m.data)["stamp"] == list(stamp_key(stamp)),
                                   what="refusal").data)
    assert "robot_node" in error["error"] and "max_pose_age" in error["error"]


def test_inspector_skips_a_view_the_robot_refuses_and_stops_after_max_failed_goals(
        make_graph) -> None:
    """An unreachable first view is skipped with the robot's reason; with max_failed_goals 1
    that ends the inspection, naming the robot and the reason."""
    from viewplan_ros.nodes.inspector_node import InspectorNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    params = {**FAST, **FAST_TRACKER, "use_robot": True, "max_failed_goals": 1,
              "initial_view": list(UNREACHABLE), "robot_state_timeout": 5.0}
    graph = make_graph(params, TrackerNode, RobotNode, InspectorNode)
    progress = graph.subscribe(String, ifc.INSPECTOR_PROGRESS, ifc.PROGRESS)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=30.0)
    summary = json.loads(message)
    assert not ok and summary["num_views"] == 0
    assert "robot: 1 goals in a row failed" in summary["error"], summary["error"]
    assert "IK failed" in summary["error"]
    line = json.loads(progress.wait(what="the skipped view").data)
    assert line["index"] == 1 and "IK failed" in line["skipped"]
    assert [v["index"] for v in summary["cell"]["skipped_views"]] == [1]
    assert "IK failed" in summary["cell"]["blocked_moves"][0]
    assert summary["cell"]["motion_time_s"] == 0.0 and summary["cell"]["views"] == 0


# -- graph parameters ------------------------------------------------------------------------
def test_a_cell_choice_adds_robot_node_and_switches_the_graph_to_it(tmp_path) -> None:
    plain = graph_parameters("coverage")
    assert "robot_node" not in plain and "robot_node" not in graph_nodes(plain)
    params = graph_parameters("coverage", cell="default", motor_seed=5, speedup=10)
    assert graph_nodes(params)[-1] == "robot_node"
    assert params["robot_node"]["cell"] == params["planner_node"]["cell"] == str(DEFAULT_CELL)
    assert params["robot_node"]["motor_seed"] == params["scanner_node"]["motor_seed"] == 5
    assert params["robot_node"]["speedup"] == 10.0
    assert params["inspector_node"]["use_robot"] is True
    assert params["scanner_node"]["pose_source"] == "robot"
    external = graph_parameters("roi", cell=str(DEFAULT_CELL), robot="external")
    assert "robot_node" not in external and external["inspector_node"]["use_robot"]
    with pytest.raises(ValueError, match="robot 'real'"):
        graph_parameters("coverage", cell="default", robot="real")


def test_launch_file_starts_robot_node_with_the_launcher_s_parameters() -> None:
    from test_graph_params import _launch_nodes, _typed

    arguments = {"cell": "default", "speedup": "10", "policy": "greedy", "motor_seed": "5"}
    launched = _launch_nodes(arguments)
    wanted = GraphConfig(cell="default", speedup=10, policy="greedy", motor_seed=5).parameters()
    assert _typed(launched) == _typed(wanted) and "robot_node" in launched
    assert "robot_node" not in _launch_nodes({**arguments, "robot": "external"})


def test_robot_choices_reach_parameters_robot_node_declares(ros_domain) -> None:
    """As test_graph_params checks the four nodes: routes, float and string tables."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = RobotNode(context=context)
        declared = node.get_parameters_by_prefix("")
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    for choice, nodes in ROUTES.items():
        if "robot_node" in nodes:
            assert choice in declared, choice
    for name in graph_parameters("coverage", cell="default")["robot_node"]:
        assert name in declared, name
    for name, param in declared.items():
        if param.type_ == Parameter.Type.DOUBLE:
            assert name in FLOAT_PARAMETERS, name
        if param.type_ == Parameter.Type.STRING:
            assert name in STRING_PARAMETERS, name


# -- multi-process: whole inspections with robot_node ----------------------------------------
ROBOT_GRAPH = {"robot_node": {"speedup": 20.0},
               "inspector_node": {"robot_timeout": 60.0, "robot_state_timeout": 5.0},
               "tracker_node": {"gt_points": 2000, "state_points": 256}}


def _record(graph: NodeGraph) -> tuple[list[JointState], list[dict]]:
    states: list[JointState] = []
    statuses: list[dict] = []
    graph.client_node.create_subscription(JointState, ifc.ROBOT_JOINT_STATES, states.append,
                                          ifc.ROBOT_STATE)
    graph.client_node.create_subscription(
        String, ifc.ROBOT_STATUS, lambda m: statuses.append(json.loads(m.data)), ifc.PROGRESS)
    _wait(lambda: len(states) > 5, 20, "joint states from robot_node")
    return states, statuses


@pytest.mark.parametrize("object_choice", ["default_motor", "shared_mesh"])
def test_whole_inspection_with_the_robot_is_collision_free_and_within_limits(
        tmp_path, object_choice, request) -> None:
    mesh, target_size = None, None
    if object_choice == "shared_mesh":
        mesh = str(request.getfixturevalue("shared_meshes") / "featuretype.STL")
        target_size = 0.2
    config = GraphConfig(policy="heuristic", cell="default", mesh=mesh, target_size=target_size,
                         extra=ROBOT_GRAPH)
    graph = NodeGraph(config, log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        ready = graph.start(timeout=90)
        assert "robot_node" in ready
        states, statuses = _record(graph)
        summary = graph.inspect(timeout=240)
        assert summary["success"], summary
        assert summary["num_views"] >= 2
        cycle = summary["cell"]
        assert cycle["name"] == "ur5_turntable" and cycle["views"] == summary["num_views"]
        assert cycle["motion_time_s"] > 0 and cycle["joint_path_length_rad"] > 0
        assert cycle["cycle_time_s"] == pytest.approx(
            cycle["motion_time_s"] + cycle["capture_time_s"], abs=1e-2)
        assert all(len(view["joints"]) == 7 for view in summary["views"])
        arrived = [s for s in statuses if s["kind"] == "goal" and s["state"] == "arrived"]
        _wait(lambda: len([s for s in statuses if s["state"] == "arrived"]) >= summary["num_views"],
              10, "every arrival")
        time.sleep(0.2)  # the last states after the last arrival
    finally:
        codes = graph.stop()
    assert codes == {name: 0 for name in codes}, {n: graph.log_tail(n) for n in codes}
    assert len(arrived) >= summary["num_views"]
    mesh_obj, _ = load_object(mesh, None, target_size)
    checker = Cell.default().with_object(mesh_obj)
    configs = np.array([s.position for s in states])
    assert list(states[0].name) == list(checker.joint_names)
    assert np.ptp(configs, axis=0).max() > 0.1  # it moved
    assert recheck(checker, configs) == []


def test_killing_robot_node_mid_motion_ends_the_inspection_naming_the_step(tmp_path) -> None:
    extra = {**ROBOT_GRAPH, "robot_node": {"speedup": 0.5},
             "inspector_node": {"robot_timeout": 120.0, "robot_state_timeout": 2.0}}
    graph = NodeGraph(GraphConfig(policy="heuristic", cell="default", extra=extra),
                      log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        graph.start(timeout=90)
        _, statuses = _record(graph)
        result: dict = {}
        worker = threading.Thread(target=lambda: result.update(graph.inspect(180)))
        worker.start()
        _wait(lambda: any(s["state"] == "moving" for s in statuses), 60, "a motion")
        graph.kill("robot_node")
        killed = time.monotonic()
        worker.join(timeout=60)
        assert not worker.is_alive(), "inspect hung after robot_node died"
        assert time.monotonic() - killed < 15
        assert result["success"] is False, result
        assert "robot:" in result["error"] and "robot_node not running" in result["error"]
        assert graph.dead_nodes() == {"robot_node": -9}
    finally:
        graph.stop()
