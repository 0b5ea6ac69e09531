"""robot_node: the simulated UR5 + turntable, alone (in process) and in the multi-process graph.

In-process tests drive one RobotNode (and a ScannerNode) through the test harness of
test_nodes_inprocess.py; the multi-process tests run whole inspections through NodeGraph with
robot_node as its own process, record every JointState it publishes and re-check them with
core.motion.check_states, independently of the node's own checks.
"""
from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from conftest import next_domain_id
from test_graph import _env, _wait
from test_nodes_inprocess import FAST_TRACKER, _Said, set_parameter_msg, wait_until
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
    MAX_TRAJECTORY_DURATION, MAX_TRAJECTORY_POINTS, BrakeMotion, PathError, SegmentMotion,
    TrajectoryRefused, check_motion, parse_trajectory, plan_path, segment_profile,
    stop_motion, time_parameterize, trajectory_from_points, trajectory_motion,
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

    def send(self, view: CameraPose, frame: str = ifc.WORLD_FRAME) -> Time:
        """Send a camera goal without waiting; its stamp (the key of its answers)."""
        stamp = self.graph.now()
        self.goals.publish(pose_stamped(view, Header(stamp=stamp, frame_id=frame)))
        return stamp

    def goal(self, view: CameraPose, frame: str = ifc.WORLD_FRAME) -> dict:
        """Send a camera goal; its final status (arrived or failed)."""
        return self.answer(self.send(view, frame), ("arrived", "failed"))

    def trajectory(self, names: list[str], points: list[tuple[float, list, list]],
                   ahead: float = 0.0, answers: tuple[str, ...] = ("arrived", "refused")
                   ) -> dict:
        """Send a JointTrajectory of (time_from_start, positions, velocities), stamped now
        plus ``ahead`` seconds; its first status in ``answers``."""
        now = self.graph.now()
        ns = now.sec * 10**9 + now.nanosec + int(ahead * 1e9)
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        msg = JointTrajectory(header=Header(stamp=stamp), joint_names=names)
        for t, positions, velocities in points:
            msg.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in positions], velocities=[float(v) for v in velocities],
                time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
        self.trajectories.publish(msg)
        return self.answer(stamp, answers, kind="trajectory")

    def positions(self) -> np.ndarray:
        return np.array([m.position for m in self.states.items])


def stamps(states: list[JointState]) -> np.ndarray:
    """Stamps [s] from the first one, in integer nanoseconds first (seconds since the epoch
    as floats lose a few hundred ns: too much for accelerations over a millisecond)."""
    ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in states],
                  dtype=np.int64)
    return (ns - ns[0]) * 1e-9


def recheck(cell: Cell, states: list[JointState], speedup: float, rate: float = 50.0
            ) -> list[str]:
    """The independent dense re-check of recorded joint states: limits and collisions on
    every state and along the straight segments between consecutive states, and their
    timing (core.motion.check_motion): velocities and accelerations within the limits in
    simulated time, and no gap over 5 s: a state at every bend of the path is published
    on its own and the QoS keeps 100, so a gap means delayed ticks, which a loaded machine
    makes (0.5 s and 1.2 s seen under CI with a training beside it), not a lost corner."""
    configs = np.array([m.position for m in states])
    assert len(configs) >= 2
    assert all(cell.within_limits(q) for q in configs)
    return check_motion(cell, stamps(states), configs, speedup=speedup,
                        max_gap=max(5.0, 3.0 / rate), max_step=0.01)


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


def _goal_plan(cell: Cell, view=REACHABLE[1]):
    config = cell.feasible(spherical_pose(*view), cell.home).config
    return time_parameterize(cell, plan_path(cell, cell.home, config))


def test_check_motion_sees_timing_faults_the_states_alone_do_not(cell) -> None:
    """A motion sampled on its own time law passes; the same states stamped 10x faster (an
    executor running too fast), an instant stop, or lost states do not."""
    plan = _goal_plan(cell)
    times = np.arange(0.0, plan.duration, 0.02)
    times = np.append(times, plan.duration)
    configs = np.array([plan.sample(t)[0] for t in times])
    assert check_motion(cell, times, configs, max_gap=0.05) == []
    fast = check_motion(cell, times / 10.0, configs)
    assert fast and any("rad/s, beyond its limit" in p for p in fast), fast
    half = len(times) // 2   # cut mid-motion: at rest from there on
    stopped = np.vstack([configs[:half], np.repeat(configs[half - 1:half], 10, axis=0)])
    t_stop = np.concatenate([times[:half], times[half - 1] + 0.02 * np.arange(1, 11)])
    assert any("accelerates" in p for p in check_motion(cell, t_stop, stopped))
    lost = np.delete(np.arange(len(times)), range(10, 30))
    assert any("gap of" in p for p in check_motion(cell, times[lost], configs[lost],
                                                   max_gap=0.05))


def test_a_preempted_motion_brakes_within_the_acceleration_limits(cell) -> None:
    plan = _goal_plan(cell)
    from viewplan_ros.core.motion import PlanMotion

    motion = PlanMotion(plan)
    elapsed = plan.duration / 2
    brake = stop_motion(cell, motion, elapsed)
    assert isinstance(brake, BrakeMotion) and brake.duration > 0
    q0, dq0 = motion.sample(elapsed)
    np.testing.assert_allclose(brake.sample(0.0)[0], q0)
    np.testing.assert_allclose(brake.sample(0.0)[1], dq0)
    np.testing.assert_allclose(brake.sample(brake.duration)[1], 0.0, atol=1e-12)
    ts = np.linspace(0.0, plan.duration + brake.duration, 400)
    q = np.array([motion.sample(t)[0] if t <= elapsed else brake.sample(t - elapsed)[0]
                  for t in ts])
    assert check_motion(cell, ts, q, tolerance=0.02) == []


def test_a_delayed_stop_runs_the_motion_on_then_brakes_to_the_rest_planned_ahead(cell) -> None:
    """DelayedStop: the motion as it is until the stop moment, then its brake from there;
    continuous, within the limits, ending at rest where the brake planned ahead ends."""
    from viewplan_ros.core.motion import DelayedStop, PlanMotion

    plan = _goal_plan(cell)
    motion = PlanMotion(plan)
    now, when = plan.duration * 0.3, plan.duration * 0.5
    ahead = stop_motion(cell, motion, when)
    delayed = DelayedStop(motion, now, when, ahead)
    lead = when - now
    assert delayed.duration == pytest.approx(lead + ahead.duration)
    np.testing.assert_allclose(delayed.final, ahead.final)
    for t in (0.0, lead / 2):
        np.testing.assert_allclose(delayed.sample(t)[0], motion.sample(now + t)[0])
    before, after = delayed.sample(lead - 1e-9), delayed.sample(lead)
    np.testing.assert_allclose(before[0], after[0], atol=1e-6)
    np.testing.assert_allclose(before[1], after[1], atol=1e-6)
    np.testing.assert_allclose(delayed.sample(delayed.duration)[1], 0.0, atol=1e-12)
    assert np.all((delayed.corner_times >= 0) & (delayed.corner_times <= delayed.duration))
    assert np.all(np.diff(delayed.corner_times) > 0)  # each bend once: no state twice
    ts = np.linspace(0.0, delayed.duration, 400)
    q = np.array([delayed.sample(t)[0] for t in ts])
    assert check_motion(cell, ts, q, tolerance=0.02) == []


def _moveit_points(cell: Cell, joint: int = 0, speed: float = 0.5, accel: float = 1.0,
                   distance: float = 1.0, step: float = 0.1):
    """What a MoveIt-style client sends: a point every ``step`` s along a smooth profile of
    one joint (trapezoid at ``speed``, ``accel``), positions and velocities."""
    t_acc = speed / accel
    duration = distance / speed + t_acc
    times = np.append(np.arange(0.0, duration, step), duration)

    def law(t: float) -> tuple[float, float]:
        if t < t_acc:
            return 0.5 * accel * t * t, accel * t
        if t <= duration - t_acc:
            return 0.5 * accel * t_acc ** 2 + speed * (t - t_acc), speed
        left = duration - t
        return distance - 0.5 * accel * left * left, accel * left

    positions, velocities = [], []
    for t in times:
        s, ds = law(t)
        q, v = cell.home.copy(), np.zeros(len(cell.home))
        q[joint], v[joint] = cell.home[joint] + s, ds
        positions.append(q)
        velocities.append(v)
    velocities[-1] = np.zeros(len(cell.home))
    return times, positions, velocities


def test_a_controller_trajectory_with_velocities_runs_as_cubic_hermite(cell) -> None:
    """One joint at 0.5 rad/s, a point every 0.1 s: within 1 rad/s and 2 rad/s^2 and taken
    (stop-to-stop segments of that length need longer); velocities and accelerations along
    the curve within the limits, passing through every point with its velocity."""
    times, positions, velocities = _moveit_points(cell)
    motion = trajectory_from_points(cell, cell.home, cell.joint_names, times, positions,
                                    velocities)
    assert motion.duration == pytest.approx(times[-1])
    for t, q, v in zip(times, positions, velocities):
        sq, sv = motion.sample(float(t))
        np.testing.assert_allclose(sq, q, atol=1e-9)
        np.testing.assert_allclose(sv, v, atol=1e-9)
    ts = np.linspace(0.0, motion.duration, 2001)
    dq = np.array([motion.sample(t)[1] for t in ts])
    assert np.all(np.abs(dq) <= cell.max_velocity + 1e-9)
    assert np.all(np.abs(np.diff(dq, axis=0)) / (ts[1] - ts[0]) <= cell.max_acceleration + 1e-6)
    assert len(motion.corner_times) > len(times)  # the curve's dense sampling is published
    # without velocities: stop-to-stop, as before
    with pytest.raises(TrajectoryRefused, match="needs at least .* has 0.100 s"):
        trajectory_from_points(cell, cell.home, cell.joint_names, times, positions,
                               [[]] * len(times))
    # with velocities that break the acceleration limit along the curve: refused
    jerky = [v * 0.0 for v in velocities]
    jerky[5] = velocities[5] * 2.0   # 1 rad/s at one point, at rest around it
    with pytest.raises(TrajectoryRefused, match="accelerates at .* along the curve"):
        trajectory_from_points(cell, cell.home, cell.joint_names, times, positions, jerky)
    with pytest.raises(TrajectoryRefused, match="some points but not all"):
        trajectory_from_points(cell, cell.home, cell.joint_names, times, positions,
                               [velocities[0]] + [[]] * (len(times) - 1))


def test_trajectory_checks_that_need_no_start_state(cell) -> None:
    """Size caps, and the arm's own state at a limit (+ rounding) is a valid point."""
    names = cell.joint_names
    at_limit = cell.home.copy()
    at_limit[1] = cell.upper[1] + 1e-7   # the arm reports a state at the limit, rounded
    parse_trajectory(cell, names, [2.0], [at_limit], [[]])
    many = MAX_TRAJECTORY_POINTS + 1
    with pytest.raises(TrajectoryRefused, match=f"{many} points, more than"):
        parse_trajectory(cell, names, list(np.arange(1, many + 1) * 0.1), [cell.home] * many,
                         [[]] * many)
    with pytest.raises(TrajectoryRefused, match="longer than the 600 s"):
        parse_trajectory(cell, names, [MAX_TRAJECTORY_DURATION + 1.0], [cell.home], [[]])
    wobble = [cell.home + (0.0 if i % 2 else 3.0) * np.eye(len(names))[0] for i in range(50)]
    with pytest.raises(TrajectoryRefused, match="joint path of .* rad, longer than"):
        parse_trajectory(cell, names, list(np.arange(1, 51) * 10.0), wobble, [[]] * 50)
    # every knot at home, the velocities swinging the joints between them: the straight
    # path is 0 rad, the curve executed was 280 rad for 50 segments (1,699 rad for 299)
    swing = [[(-0.95 if k % 2 else 0.95) * float(j < 6) * float(k < 49) for j in
              range(len(names))] for k in range(50)]
    points = parse_trajectory(cell, names, list(np.arange(1, 51) * 2.0), [cell.home] * 50,
                              swing)
    with pytest.raises(TrajectoryRefused, match="joint path of more than 100 rad along the "
                                                "curve by point"):
        trajectory_motion(cell, cell.home, points)
    with pytest.raises(TrajectoryRefused, match="empty .*a stop, not a motion"):
        parse_trajectory(cell, [], [], [], [])
    # accelerations (MoveIt sends them): checked, said as not followed; they were ignored
    target = [cell.home + 0.1 * np.eye(len(names))[0]]
    assert parse_trajectory(cell, names, [2.0], target, [[]],
                            [[0.0] * len(names)]).accelerations_given
    assert not parse_trajectory(cell, names, [2.0], target, [[]], [[]]).accelerations_given
    with pytest.raises(TrajectoryRefused, match="point 0 has 3 accelerations for 7 joints"):
        parse_trajectory(cell, names, [2.0], target, [[]], [[0.0] * 3])
    with pytest.raises(TrajectoryRefused, match="point 0 has NaN/inf accelerations"):
        parse_trajectory(cell, names, [2.0], target, [[]], [[float("nan")] * len(names)])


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
    # another goal under a stamp already answered (a coarse clock): a new goal, planned
    stamp = Time(sec=1, nanosec=7)
    io.goals.publish(pose_stamped(spherical_pose(*UNREACHABLE),
                                  Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    assert io.answer(stamp, ("arrived", "failed"))["state"] == "failed"
    before = len(io.status.items)
    io.goals.publish(pose_stamped(spherical_pose(*REACHABLE[0]),
                                  Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: any(json.loads(m.data)["state"] == "arrived"
                           for m in io.status.items[before:]), TIMEOUT,
               "the second goal under one stamp planned and reached")
    assert recheck(cell, io.states.items, FAST["speedup"]) == []


def test_motion_runs_on_its_time_law_no_step_time_lost(make_graph, cell) -> None:
    """The stamps of the states from the last one at home to the first at the goal span
    the motion time (the executor's clock is the stamps' clock)."""
    rate, speedup = 100.0, 1.0
    graph = make_graph({"speedup": speedup, "state_rate": rate}, RobotNode)
    io = RobotIO(graph)
    status = io.goal(spherical_pose(*REACHABLE[1]))
    assert status["state"] == "arrived"
    final = np.array(status["joints"])
    # the status follows the first state at the goal; the inbox may not have it yet
    wait_until(lambda: any(np.max(np.abs(np.array(m.position) - final)) < 1e-5
                           for m in list(io.states.items)[-20:]), TIMEOUT, "a state at the goal")
    states = list(io.states.items)
    q = np.array([m.position for m in states])
    t = stamps(states)
    at_home = np.flatnonzero(np.max(np.abs(q - cell.home), axis=1) < 1e-12)
    at_goal = np.flatnonzero(np.max(np.abs(q - final), axis=1) < 1e-5)  # joints: 6 digits
    span = (t[at_goal[0]] - t[at_home[at_home < at_goal[0]][-1]]) * speedup
    # a lost step time adds up over the motion (every tick slower); a delayed tick on a
    # loaded machine only moves the first state at the goal later: 0.3 s of slack for that
    assert status["motion_time"] - 1e-3 <= span <= status["motion_time"] + 3.0 / rate + 0.3
    assert recheck(cell, states, speedup, rate) == []


def test_a_bad_goal_or_trajectory_does_not_stop_the_running_motion(make_graph, cell) -> None:
    graph = make_graph({"speedup": 0.5}, RobotNode)
    io = RobotIO(graph)
    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0
    nan = cell.home.copy()
    nan[0] = float("nan")
    refused = io.trajectory(list(cell.joint_names), [(2.0, nan, [])])
    assert refused["state"] == "refused" and "NaN" in refused["reason"]
    far = io.goal(spherical_pose(*UNREACHABLE))
    assert far["state"] == "failed" and "IK failed" in far["reason"]
    assert io.answer(first, ("arrived", "preempted"), timeout=60.0)["state"] == "arrived"
    assert recheck(cell, io.states.items, 0.5) == []


def test_a_goal_without_a_path_from_where_the_arm_would_stop_leaves_the_motion_running(
        make_graph, cell, monkeypatch) -> None:
    """A new goal's path is planned from where the running motion would brake to, before
    it brakes: here no path leads from there (plan_path fails from a start nearer that rest
    than the arm), so the goal fails and the running motion arrives, never preempted; a
    trajectory is checked from there too."""
    from viewplan_ros.core import motion

    graph = make_graph({"speedup": 0.5}, RobotNode)
    node, io = graph.nodes[0], RobotIO(graph)
    real, starts = motion.plan_path, []

    def plan_path(cell_, start, goal, *args, **kwargs):
        with node._lock:
            active, now = node._active, node._q.copy()
            rest = (None if active is None or active.kind != "goal" else
                    stop_motion(node.cell, active.motion, active.elapsed).final)
        if rest is not None:  # the second goal, while the first one moves
            to_rest, to_arm = np.linalg.norm(start - rest), np.linalg.norm(start - now)
            starts.append((to_rest, to_arm))
            if to_rest < to_arm:
                raise PathError("blocked from where the arm would stop (test)")
        return real(cell_, start, goal, *args, **kwargs)

    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0
    monkeypatch.setattr(motion, "plan_path", plan_path)
    wait_until(lambda: io.states.items and max(np.abs(io.states.items[-1].velocity)) > 0.8,
               TIMEOUT, "the arm at speed")  # braking takes it 0.16 rad on
    # a trajectory from where the arm was, refused from where it would stop: the same
    home = cell.home.copy()
    late = io.trajectory(list(cell.joint_names), [(0.0, home, []), (3.0, home, [])])
    assert late["state"] == "refused" and "is not the current state" in late["reason"], late
    second = io.goal(spherical_pose(*REACHABLE[0]))
    assert second["state"] == "failed" and "blocked from where the arm would stop" in \
        second["reason"], second
    assert io.answer(first, ("arrived", "preempted"), timeout=60.0)["state"] == "arrived"
    assert starts and all(to_arm > to_rest + 0.1 for to_rest, to_arm in starts), starts
    assert recheck(cell, io.states.items, 0.5) == []


def test_state_rate_below_what_the_scanner_needs_is_refused(make_graph) -> None:
    from rclpy.parameter import Parameter

    graph = make_graph(FAST, RobotNode)
    result = graph.nodes[0].set_parameters([Parameter("state_rate", value=1.0)])[0]
    assert not result.successful
    assert graph.nodes[0].get_parameter("state_rate").value == 50.0


def test_a_new_goal_while_moving_preempts_the_old_one(make_graph, cell) -> None:
    graph = make_graph({"speedup": 0.5}, RobotNode)
    io = RobotIO(graph)
    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0  # > 2 s at half speed
    moved = io.goal(spherical_pose(*REACHABLE[0]))  # sent while the first one moves
    assert moved["state"] == "arrived", moved
    preempted = io.answer(first, ("preempted",))
    assert "while moving" in preempted["reason"]
    assert not [m for m in io.status.items if json.loads(m.data)["goal"] == list(
        stamp_key(first)) and json.loads(m.data)["state"] == "arrived"]
    assert recheck(cell, io.states.items, 0.5) == []  # it braked within the limits


def test_an_empty_trajectory_brakes_the_arm_and_holds_it(make_graph, cell) -> None:
    """joint_trajectory_controller's stop (an empty trajectory on its topic) was refused
    here, so a cell's stop button sent the usual way left the arm moving."""
    graph = make_graph({"speedup": 0.5}, RobotNode)
    io = RobotIO(graph)
    wait_until(lambda: io.states.items, TIMEOUT, "a joint state")
    stop = ("stopped", "refused")
    idle = io.trajectory([], [], answers=stop)
    assert idle["state"] == "stopped" and "was at rest" in idle["reason"], idle
    assert np.allclose(idle["joints"], io.states.items[-1].position, atol=1e-6)
    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0  # > 2 s at half speed
    wait_until(lambda: not np.allclose(io.states.items[-1].position, idle["joints"],
                                       atol=0.02), TIMEOUT, "the arm under way")
    braked = io.trajectory([], [], answers=stop)
    assert braked["state"] == "stopped" and "brakes" in braked["reason"], braked
    assert "while moving" in io.answer(first, ("preempted",))["reason"]
    wait_until(lambda: np.allclose(io.states.items[-1].position, braked["joints"], atol=1e-6),
               TIMEOUT, "the arm at rest where the stop said")
    held = len(io.states.items)
    wait_until(lambda: len(io.states.items) > held + 3, TIMEOUT, "more joint states")
    assert all(np.allclose(m.position, braked["joints"], atol=1e-6)
               for m in io.states.items[held:])  # it holds there
    assert not [m for m in io.status.items if json.loads(m.data)["goal"] == list(
        stamp_key(first)) and json.loads(m.data)["state"] == "arrived"]
    assert recheck(cell, io.states.items, 0.5) == []  # it braked within the limits
    # a stop button that sends one stamp each time: every press stops, none is a resend
    pressed = JointTrajectory(header=Header(stamp=Time(sec=7, nanosec=7)))
    io.trajectories.publish(pressed)
    io.answer(Time(sec=7, nanosec=7), ("stopped",), kind="trajectory")
    again = io.send(spherical_pose(*REACHABLE[0]))
    assert io.answer(again, ("moving",))["motion_time"] > 1.0
    io.trajectories.publish(pressed)  # pressed again, the same stamp: the arm brakes
    assert "while moving" in io.answer(again, ("preempted", "arrived"))["reason"]


def test_the_robot_s_message_examples_do_what_they_say(make_graph, cell) -> None:
    """msg_examples/robot_*.yaml as ``ros2 topic pub`` sends them (stamp 0): the trajectory
    from home arrives where it says, the goal arrives, and the stop brakes a motion under way."""
    from viewplan_ros.nodes.msg_yaml import load_example

    examples = Path(__file__).resolve().parent.parent / "msg_examples"
    graph = make_graph({"speedup": 2.0}, RobotNode)
    io = RobotIO(graph)
    wait_until(lambda: io.states.items, TIMEOUT, "a joint state")
    assert np.allclose(io.states.items[-1].position, cell.home, atol=1e-9)

    def answer(publisher, msg, kind: str, states: tuple[str, ...]) -> dict:
        """The first status of ``kind`` in ``states`` after this message was sent."""
        seen = len(io.status.items)
        publisher.publish(msg)
        return json.loads(io.status.wait(
            lambda m: (m in io.status.items[seen:] and json.loads(m.data)["kind"] == kind
                       and json.loads(m.data)["state"] in states),
            60.0, f"{kind} {states}").data)

    _, trajectory = load_example(examples / "robot_joint_trajectory.yaml")
    done = answer(io.trajectories, trajectory, "trajectory", ("arrived", "refused"))
    assert done["state"] == "arrived", done
    wait_until(lambda: np.allclose(io.states.items[-1].position,
                                   trajectory.points[-1].positions, atol=1e-9),
               TIMEOUT, "the joints the example names")
    _, goal = load_example(examples / "robot_camera_goal.yaml")
    done = answer(io.goals, goal, "goal", ("arrived", "failed"))
    assert done["state"] == "arrived", done
    _, stop = load_example(examples / "robot_stop.yaml")
    graph.nodes[0].set_parameters([Parameter("speedup", value=0.5)])
    back = JointTrajectory(joint_names=list(cell.joint_names), points=[JointTrajectoryPoint(
        positions=[float(q) for q in cell.home], time_from_start=Duration(sec=4))])
    assert answer(io.trajectories, back, "trajectory", ("moving", "refused"))["state"] == (
        "moving")
    stopped = answer(io.trajectories, stop, "trajectory", ("stopped", "refused"))
    assert stopped["state"] == "stopped" and "brakes" in stopped["reason"], stopped
    assert not np.allclose(stopped["joints"], cell.home, atol=1e-3)  # it never got home


def test_a_new_goal_is_planned_once_from_where_the_arm_rests_after_the_lookahead(
        make_graph, cell, monkeypatch) -> None:
    """The running motion goes on for preempt_lookahead, then brakes to where the new goal's
    path was planned from: one plan, no second one from another rest, and every state
    within the limits (the hand-over from the old motion to the braking included)."""
    from viewplan_ros.core import motion

    graph = make_graph({"speedup": 0.5, "preempt_lookahead": 0.5}, RobotNode)
    io = RobotIO(graph)
    real, starts = motion.plan_path, []

    def plan_path(cell_, start, goal, *args, **kwargs):
        starts.append(np.array(start))
        return real(cell_, start, goal, *args, **kwargs)

    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0
    wait_until(lambda: io.states.items and max(np.abs(io.states.items[-1].velocity)) > 0.5,
               TIMEOUT, "the arm at speed")
    monkeypatch.setattr(motion, "plan_path", plan_path)
    sent = len(io.states.items)
    second = io.goal(spherical_pose(*REACHABLE[0]))
    assert second["state"] == "arrived", second
    assert io.answer(first, ("preempted",))["state"] == "preempted"
    assert len(starts) == 1, starts  # planned once, from the rest it came to
    states = io.states.items[sent:]
    rest = [m for m in states if max(np.abs(m.velocity)) < 1e-9]
    assert np.allclose(rest[0].position, starts[0], atol=1e-9), (rest[0].position, starts[0])
    assert recheck(cell, io.states.items, 0.5) == []


def test_a_goal_sent_as_the_motion_ends_within_the_lookahead_lets_it_arrive(
        make_graph, cell) -> None:
    """A motion that ends within preempt_lookahead is not preempted: it arrives (announced),
    and the new goal starts from its end."""
    graph = make_graph({"speedup": 1.0, "preempt_lookahead": 5.0}, RobotNode)
    io = RobotIO(graph)
    first = io.send(spherical_pose(*REACHABLE[1]))
    assert io.answer(first, ("moving",))["motion_time"] > 1.0
    second = io.send(spherical_pose(*REACHABLE[0]))
    assert io.answer(second, ("moving",))["state"] == "moving"
    assert io.answer(first, ("arrived", "preempted"), timeout=60.0)["state"] == "arrived"
    assert io.answer(second, ("arrived", "preempted"), timeout=60.0)["state"] == "arrived"
    assert recheck(cell, io.states.items, 1.0) == []


def test_unreachable_colliding_and_bad_goals_fail_naming_why(make_graph, cell, monkeypatch
                                                             ) -> None:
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
    said = _Said()  # re-sent as it was, it is the same goal (NaN != NaN took it as another)
    monkeypatch.setattr(graph.nodes[0], "get_logger", lambda: said)
    answers = len(io.status.items)
    io.goals.publish(nan)
    wait_until(lambda: len(io.status.items) > answers, TIMEOUT, "the answer again")
    assert not [m for _, m in said.lines if "another content" in m], said.lines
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
        f"{MAX_TRAJECTORY_POINTS + 1} points, more than": (
            names, [(0.01 * (i + 1), home, []) for i in range(MAX_TRAJECTORY_POINTS + 1)]),
        "longer than the 600 s": (names, [(MAX_TRAJECTORY_DURATION + 1.0, target, [])]),
    }
    for reason, (joint_names, points) in cases.items():
        status = io.trajectory(joint_names, points)
        assert status["state"] == "refused" and reason in status["reason"], (reason, status)
    # a start in 5 s (joint_trajectory_controller would wait): it moved at once
    status = io.trajectory(names, [(2.0, target, [])], ahead=5.0)
    ahead = re.search(r"header\.stamp lies ([0-9.]+) s ahead", status["reason"])
    assert status["state"] == "refused" and ahead and 3.0 < float(ahead[1]) <= 5.0, status
    # joint order is free; a good trajectory still runs afterwards
    order = names[::-1]
    status = io.trajectory(order, [(2.0, target[::-1], []), (4.0, home[::-1], [])])
    assert status["state"] == "arrived", status
    # the status and the last joint state travel on two topics: either may come first
    wait_until(lambda: np.allclose(io.states.items[-1].position, home, atol=1e-9),
               TIMEOUT, "the joint state back at home")
    # a controller trajectory with velocities (MoveIt-style: a point every 0.1 s) runs
    times, positions, velocities = _moveit_points(cell)
    status = io.trajectory(names, [(float(t), q, v) for t, q, v in
                                   zip(times, positions, velocities)])
    assert status["state"] == "arrived", status
    wait_until(lambda: np.allclose(io.states.items[-1].position, positions[-1], atol=1e-9),
               TIMEOUT, "the state at the trajectory's last point")
    assert recheck(cell, io.states.items, FAST["speedup"]) == []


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
        assert robot.get_parameter("cell").value == "default"
    empty = graph.call(SetParameters, "/robot_node/set_parameters",
                       set_parameter_msg("cell", "")).results[0]
    assert not empty.successful and "needs a cell" in empty.reason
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


def test_a_new_cell_is_published_while_goals_are_held_off(make_graph, tmp_path) -> None:
    """The markers of a new cell run forward kinematics on the planning copy that goal
    callbacks use: they are published with the command lock held."""
    graph = make_graph(FAST, RobotNode)
    robot = graph.nodes[0]
    held: list[bool] = []
    publish = robot._publish_cell

    def record(cell) -> None:
        held.append(robot._command.locked())
        publish(cell)

    robot._publish_cell = record
    fixed = _cell_file(tmp_path, "fixed.yaml", lambda d: d["turntable"].pop("joint"))
    response = graph.call(SetParameters, "/robot_node/set_parameters",
                          set_parameter_msg("cell", str(fixed)))
    assert response.results[0].successful, response.results[0].reason
    assert held == [True]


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
    assert not errors.items


def test_scanner_without_robot_poses_refuses_naming_robot_node(make_graph) -> None:
    """No camera pose from robot_node: the capture is refused on scanner/errors, naming
    robot_node and max_pose_age (a robot that dies mid-inspection is the multi-process kill
    test; removing a node from a spinning executor here raced under load)."""
    graph = make_graph({"pose_source": "robot", "max_pose_age": 0.5}, ScannerNode)
    errors = graph.subscribe(String, ifc.SCANNER_ERRORS, ifc.PROGRESS)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    stamp = graph.now()
    request.publish(pose_stamped(spherical_pose(*REACHABLE[0]),
                                 Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    error = json.loads(errors.wait(lambda m: json.loads(m.data)["stamp"] == list(stamp_key(stamp)),
                                   what="refusal").data)
    assert "robot_node" in error["error"] and "max_pose_age" in error["error"]
    assert "none received yet" in error["error"]


def test_inspector_skips_a_view_the_robot_refuses_and_stops_after_max_failed_goals(
        make_graph) -> None:
    """An unreachable first view is skipped with the robot's reason; with max_failed_goals 1
    that ends the inspection, naming the robot and the reason."""
    from viewplan_ros.nodes.inspector_node import InspectorNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    params = {**FAST, **FAST_TRACKER, "use_robot": True, "max_failed_goals": 1,
              "initial_view": list(UNREACHABLE), "robot_state_timeout": 5.0}
    graph = make_graph(params, TrackerNode, RobotNode, InspectorNode)
    _stub_planner(graph)
    progress = graph.subscribe(String, ifc.INSPECTOR_PROGRESS, ifc.PROGRESS)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=30.0)
    summary = json.loads(message)
    assert not ok and summary["num_views"] == 0
    assert "robot: 1 goals in a row failed" in summary["error"], summary["error"]
    assert "IK failed" in summary["error"]
    line = json.loads(progress.wait(what="the skipped view").data)
    assert line["index"] == 1 and "IK failed" in line["skipped"]
    assert [v["index"] for v in summary["cell"]["skipped_views"]] == [1]
    assert summary["cell"]["blocked_moves"] == []  # IK refused it: no move was blocked
    assert summary["cell"]["motion_time_s"] == 0.0 and summary["cell"]["views"] == 0


def test_a_refused_first_view_is_realised_again_not_planned_without_its_state(
        make_graph) -> None:
    """Every policy plans from the first view's state, so a refused first view is asked of
    the planner again (which avoids the views the robot refused), never a plan without a
    state; max_failed_goals refusals in a row still end it, naming the robot's reason."""
    from viewplan_ros.nodes.inspector_node import InspectorNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    params = {**FAST, **FAST_TRACKER, "use_robot": True, "max_failed_goals": 2,
              "initial_view": list(UNREACHABLE), "robot_state_timeout": 5.0}
    graph = make_graph(params, TrackerNode, RobotNode, InspectorNode)
    requests = _stub_planner(graph)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=30.0)
    summary = json.loads(message)
    assert not ok and summary["num_views"] == 0
    assert "robot: 2 goals in a row failed" in summary["error"], summary["error"]
    assert "IK failed" in summary["error"]
    initial = spherical_pose(*UNREACHABLE).position
    assert len(requests) == 2, [r.goal.pose.position for r in requests]
    for request in requests:  # both realisations of the first view, no plan asked for
        p = request.goal.pose.position
        assert np.allclose([p.x, p.y, p.z], initial), (p, initial)
    assert [v["index"] for v in summary["cell"]["skipped_views"]] == [1, 1]


def _stub_planner(graph) -> list:
    """A next_view service that answers a view to realise (a goal away from the object
    centre) with the view itself, as a planner without a cell, and a plan with nothing."""
    from nav_msgs.msg import Path as PathMsg
    from nav_msgs.srv import GetPlan

    requests: list = []

    def answer(request, response):
        requests.append(request)
        header = Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)
        p = request.goal.pose.position
        poses = [request.goal] if (p.x, p.y, p.z) != (0.0, 0.0, 0.0) else []
        response.plan = PathMsg(header=header, poses=poses)
        return response

    graph.client.create_service(GetPlan, ifc.PLANNER_NEXT_VIEW, answer)
    return requests


def test_robot_cycle_is_core_s_cycle_time_and_blocked_means_no_path() -> None:
    from viewplan_ros.core.cell_planning import CycleTime
    from viewplan_ros.nodes.inspector_node import RobotCycle

    cycle = RobotCycle()
    cycle.add({"cell": "c", "motion_time": 2.0, "capture_time": 1.0, "path_length": 0.5})
    cycle.skipped_views += [{"index": 2, "position": [0, 0, 1], "reason": "IK failed (x)"},
                            {"index": 3, "position": [0, 1, 0],
                             "reason": "no collision-free path: straight line blocked"}]
    out = cycle.to_dict()
    core = CycleTime(1, 2.0, 1.0, 0.5, (2.0,), ("no collision-free path: straight line "
                                                "blocked",)).to_dict()
    assert {k: out[k] for k in core} == core
    assert out["blocked_moves"] == ["no collision-free path: straight line blocked"]
    assert len(out["skipped_views"]) == 2 and out["name"] == "c"


def test_the_view_search_skips_views_below_the_table_of_the_cell_file(tmp_path) -> None:
    from viewplan_ros.core.cell_planning import CellPlanner

    raised = _cell_file(tmp_path, "raised.yaml",
                        lambda d: d["table"].update(xyz=[d["table"]["xyz"][0],
                                                         d["table"]["xyz"][1],
                                                         d["table"]["xyz"][2] + 0.3]))
    cell = Cell.load(raised)
    assert cell.table_top == pytest.approx(Cell.default().table_top + 0.3)
    planner = CellPlanner(cell)
    object_cell = cell.object_pose_cell(0.0)
    between = np.linalg.inv(object_cell) @ np.array([0.5, 0.0, cell.table_top - 0.1, 1.0])
    view = CameraPose(between[:3], np.eye(3))
    assert planner._below_table(view)   # above z = 0, below this cell's table top


def test_cycle_time_drops_a_blocked_view_and_its_time(cell, monkeypatch) -> None:
    """As robot_node refuses a goal without a path: no motion, no capture for that view,
    the next move from where the arm still is."""
    from viewplan_ros.core import motion
    from viewplan_ros.core.cell_planning import cycle_time

    a = cell.feasible(spherical_pose(*REACHABLE[0])).config
    b = cell.feasible(spherical_pose(*REACHABLE[1])).config
    real = motion.plan_path

    def blocked(c, start, goal, max_step=0.05):
        if np.allclose(goal, b):
            raise motion.PathError("straight line blocked by wrist_3_link/table")
        return real(c, start, goal, max_step)

    free = cycle_time(cell, [a])
    monkeypatch.setattr(motion, "plan_path", blocked)
    cycle = cycle_time(cell, [a, b])
    assert cycle.views == 1 and len(cycle.blocked) == 1 and "table" in cycle.blocked[0]
    assert cycle.capture_time == cell.capture_time and cycle.move_times == free.move_times


def test_cell_planner_never_answers_a_refused_view_or_one_without_a_path(cell, monkeypatch
                                                                         ) -> None:
    """The planner side of a refused goal: an excluded view is replaced (and leaves the
    feasible candidates), and a view with no collision-free path is not feasible."""
    from viewplan_ros.core import motion
    from viewplan_ros.core.cell_planning import CellPolicy, ExcludingCandidates, \
        FeasibleCandidates
    from viewplan_ros.core.policies import make_policy, PolicyOptions

    mesh, _ = load_object()
    candidates = FeasibleCandidates(cell, mesh, "")
    policy = CellPolicy(make_policy("heuristic", PolicyOptions()), cell, candidates)
    view = spherical_pose(*REACHABLE[0])
    first = policy.realise(view)
    assert not first.replaced
    policy.reset()
    policy.exclude(first.camera)
    again = policy.realise(view)
    assert again.replaced and np.linalg.norm(again.camera.position - view.position) > 0.01
    excluding = ExcludingCandidates(candidates, policy.excluded)
    assert candidates.allows(view) and not excluding.allows(view)
    policy.reset()
    assert policy.excluded == [] and excluding.allows(view)
    # no path to the proposal's configuration: replaced like an infeasible view
    real = motion.plan_path

    def blocked(c, start, goal, max_step=0.05):
        if np.allclose(goal, first.config):
            raise motion.PathError("straight line blocked by wrist_3_link/table")
        return real(c, start, goal, max_step)

    monkeypatch.setattr(motion, "plan_path", blocked)
    moved = policy.realise(view)
    assert moved.replaced and "no collision-free path" in moved.reason


def test_only_failures_the_turntable_does_not_change_rule_out_its_turns(cell, monkeypatch
                                                                        ) -> None:
    """A collision with the object alone (it is not symmetric) or a missing path does not rule
    out the same view turned by the turntable; a table collision or no IK does."""
    from viewplan_ros.core.cell import Feasibility
    from viewplan_ros.core.cell_planning import CellPlanner

    planner = CellPlanner(cell)
    view = spherical_pose(*REACHABLE[0])
    for pairs, symmetric in (((("camera_link", "object"),), False),
                             ((("camera_link", "object"), ("camera_link", "turntable")), True),
                             ((("wrist_3_link", "table"),), True), ((), True)):
        answer = Feasibility(False, None, None, "test", pairs, 0.0)
        monkeypatch.setattr(cell, "feasible", lambda v, current=None, a=answer: a)
        assert planner._reach(view, cell.home)[1] is symmetric, pairs


def test_planner_excludes_a_view_the_robot_refused_and_realises_the_initial_view(
        make_graph, tmp_path) -> None:
    """The planner listens to robot/camera_goal and robot/status: a failed goal's view is
    excluded; a request with a view as goal is answered with the view the cell takes (in
    ur5_fixed the initial view itself is not reachable: IK misses by 7 mm)."""
    from nav_msgs.srv import GetPlan

    from viewplan_ros.core.cell import CELLS_DIR
    from viewplan_ros.core.cell_planning import same_view
    from viewplan_ros.core.poses import INITIAL_VIEW
    from viewplan_ros.nodes.planner_node import PlannerNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    fixed = CELLS_DIR / "ur5_fixed.yaml"
    graph = make_graph({**FAST_TRACKER, "cell": str(fixed), "policy": "heuristic"},
                       TrackerNode, PlannerNode)
    planner = graph.nodes[1]
    assert graph.trigger(ifc.TRACKER_RESET)[0]
    request = GetPlan.Request()
    initial = spherical_pose(*INITIAL_VIEW)
    request.goal = pose_stamped(initial, Header(frame_id=ifc.WORLD_FRAME))
    plan = graph.call(GetPlan, ifc.PLANNER_NEXT_VIEW, request, timeout=60.0).plan
    assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1, plan.header
    realised = msg_to_pose(plan.poses[0].pose)
    assert np.linalg.norm(realised.position - initial.position) > 1e-3
    assert planner.policy.cell.feasible(realised).ok
    # the robot refuses that view: the planner hears it and excludes it
    goals = graph.publisher(PoseStamped, ifc.ROBOT_CAMERA_GOAL, ifc.COMMANDS)
    status = graph.client.create_publisher(String, ifc.ROBOT_STATUS, ifc.PROGRESS)
    wait_until(lambda: status.get_subscription_count() > 0, TIMEOUT, "planner on status")

    def refuse(view, frame: str) -> None:
        stamp = graph.now()
        goals.publish(pose_stamped(view, Header(stamp=stamp, frame_id=frame)))
        status.publish(String(data=json.dumps({"kind": "goal", "goal": list(stamp_key(stamp)),
                                               "state": "failed", "reason": "no collision-"
                                               "free path: test"})))

    refuse(spherical_pose(1.0, 1.0, 0.4), "base_link")  # not a view of this planner's frame
    refuse(realised, ifc.WORLD_FRAME)
    wait_until(lambda: any(np.allclose(v.position, realised.position)
                           for v in planner.policy.excluded), TIMEOUT, "the refused view excluded")
    assert len(planner.policy.excluded) == 1  # the other frame's goal excluded nothing
    # a run-time change that rebuilds the policy keeps what the robot refused in this
    # inspection
    assert planner.set_parameters([Parameter("seed", value=5)])[0].successful
    plan = graph.call(GetPlan, ifc.PLANNER_NEXT_VIEW, request, timeout=60.0).plan
    other = msg_to_pose(plan.poses[0].pose)
    assert np.linalg.norm(other.position - realised.position) > 0.01
    assert len(planner.policy.excluded) == 1
    # two goals under one stamp (a coarse clock): its failure could be either's, so it
    # excludes neither
    stamp = graph.now()
    for view in (other, spherical_pose(2.0, 1.0, 0.4)):
        goals.publish(pose_stamped(view, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: stamp_key(stamp) in planner._ambiguous, TIMEOUT, "the second goal seen")
    status.publish(String(data=json.dumps({"kind": "goal", "goal": list(stamp_key(stamp)),
                                           "state": "failed", "reason": "test"})))
    third = spherical_pose(4.0, 1.0, 0.4)
    refuse(third, ifc.WORLD_FRAME)  # after the ambiguous answer on the same topics
    wait_until(lambda: len(planner.policy.excluded) >= 2, TIMEOUT, "the third view excluded")
    assert len(planner.policy.excluded) == 2 and same_view(planner.policy.excluded[1], third)


def test_the_graph_takes_the_initial_view_as_the_core_backend_does(make_graph) -> None:
    """In ur5_fixed the raw initial view is out of reach by 7 mm; the inspector asks the
    planner for it realised (the nearest feasible view, as core.runner), so the robot
    reaches it and the inspection's first view is taken, not skipped."""
    from viewplan_ros.core.cell import CELLS_DIR
    from viewplan_ros.nodes.inspector_node import InspectorNode
    from viewplan_ros.nodes.planner_node import PlannerNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    params = {**FAST, **FAST_TRACKER, "use_robot": True, "cell": str(CELLS_DIR / "ur5_fixed.yaml"),
              "pose_source": "robot", "policy": "heuristic", "max_views": 1,
              "robot_state_timeout": 5.0, "step_timeout": 60.0}
    graph = make_graph(params, TrackerNode, ScannerNode, RobotNode, PlannerNode, InspectorNode)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    summary = json.loads(message)
    assert ok, summary.get("error")
    assert summary["num_views"] == 1 and summary["cell"]["skipped_views"] == []


def test_planner_reloads_a_cell_file_set_again_under_the_same_name(make_graph, tmp_path
                                                                   ) -> None:
    from viewplan_ros.nodes.planner_node import PlannerNode

    path = _cell_file(tmp_path, "cell.yaml", lambda d: d.update(capture_time=1.0))
    graph = make_graph({"cell": str(path), "policy": "heuristic"}, PlannerNode)
    planner = graph.nodes[0]
    assert planner.policy.cell.capture_time == 1.0
    _cell_file(tmp_path, "cell.yaml", lambda d: d.update(capture_time=2.5))
    response = graph.call(SetParameters, "/planner_node/set_parameters",
                          set_parameter_msg("cell", str(path)), timeout=60.0)
    assert response.results[0].successful, response.results[0].reason
    assert planner.policy.cell.capture_time == 2.5


def test_robot_node_takes_the_default_cell_choice(ros_domain) -> None:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain, args=["--ros-args", "-p", "cell:=default"])
    try:
        node = RobotNode(context=context)
        assert node.cell.path == DEFAULT_CELL
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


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
        # a node still in a callback under load (a plan or a feasible mask of 512 views
        # takes seconds on 2 busy cores) finishes it before it exits: 15 s per signal
        codes = graph.stop(grace=15.0)
    assert codes == {name: 0 for name in codes}, {n: graph.log_tail(n) for n in codes}
    assert len(arrived) >= summary["num_views"]
    mesh_obj, _ = load_object(mesh, None, target_size)
    checker = Cell.default().with_object(mesh_obj)
    configs = np.array([s.position for s in states])
    assert list(states[0].name) == list(checker.joint_names)
    assert np.ptp(configs, axis=0).max() > 0.1  # it moved
    speedup = ROBOT_GRAPH["robot_node"]["speedup"]
    assert recheck(checker, states, speedup) == []  # in space and in time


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
