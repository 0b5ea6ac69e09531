"""Simulated robot cell: a UR5 holding the camera and a turntable under the object.

It speaks the interfaces a real arm has, so a ros2_control arm can take its place (README
"Robot cell: replacing the simulated arm"):

- ``joint_states`` (sensor_msgs/JointState) at ``state_rate``, as joint_state_broadcaster;
- ``robot/joint_trajectory`` (trajectory_msgs/JointTrajectory), the message of a
  joint_trajectory_controller: checked (joint names, finite values, limits, timing within the
  velocity and acceleration limits, a collision-free path) and executed in real time, or
  refused with the reason on ``robot/status``; an empty one brakes the arm and holds it;
- ``robot/camera_goal`` (geometry_msgs/PoseStamped, object frame): feasibility (IK, limits,
  collisions), a collision-checked joint path, a trapezoidal time law, execution; the pose
  reached comes back on ``robot/arrived`` with the goal's stamp, the state of every goal on
  ``robot/status`` (JSON);
- ``robot/camera_pose`` (object frame) and ``robot/flange_pose`` (cell frame) with every state;
- ``robot_description`` (the combined URDF) and ``robot/markers`` (the cell), latched.

Execution: one thread samples the active motion at ``state_rate`` in ROS time scaled by
``speedup`` (a state stamped t shows the motion at (t - start) * speedup). Between two ticks
it also publishes the state at every waypoint passed (along a curved trajectory, its dense
sampling), so the published joint states trace the executed path (straight joint-space
segments between consecutive states) and their stamps its timing: an independent re-check
of the recorded states (``core.motion.check_motion``) is a check of the motion itself.

A new goal or trajectory sent while moving is checked first, from where the arm will rest if
it brakes ``preempt_lookahead`` from now (for a goal: the pose, feasibility and a path; for a
trajectory: all of it), while the motion runs on; one that fails is answered and the running
motion goes on. One that passes preempts it: the old one gets state ``preempted``, the arm
brakes at that moment within its acceleration limits along its current direction
(``core.motion.stop_motion``, ``DelayedStop``) and the new motion starts where it comes to
rest; a motion that ends before that moment arrives instead. A check that took longer than
the lookahead brakes the arm at once and is done again from where it stops (a goal's path
then leads back to the checked start if no other is found). A trajectory sent while moving
must therefore not start with a point at 0 s (the start is where the braking ends). A goal
or trajectory re-sent with the same non-zero stamp is answered with its status again, never
planned twice.

``state_rate`` is at least 5 Hz, so the camera pose the scanner takes after an arrival is
younger than its ``max_pose_age`` (0.5 s by default).
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from ..core.cell_planning import DEFAULT_CELL_CHOICE
from ..core.motion import (
    DelayedStop, Motion, PlanMotion, TrajectoryRefused, parse_trajectory, stop_motion,
    trajectory_motion,
)
from ..core.poses import CameraPose, InvalidPoseError
from . import interfaces as ifc
from .common import (
    ParameterRules, change_refused, declare_object_parameters, getter, guarded,
    object_from_parameters, remember, spin_node,
)
from .conversions import check_frame, msg_to_pose, pose_stamped, stamp_key
from .graph_params import OBJECT_PARAMETERS

#: Parameters that rebuild the cell (the robot model and the object it must not hit).
CELL_PARAMETERS = ("cell", *OBJECT_PARAMETERS)
#: How far ahead of this node's clock a trajectory's header.stamp may lie [s] (two clocks
#: a little apart); later, it asks for a delayed start, which this robot does not take.
FUTURE_START_TOLERANCE = 0.5


# -- messages (ROS types, no node) -------------------------------------------------------------
def matrix_pose(matrix: np.ndarray) -> Pose:
    """A 4x4 homogeneous transform as a Pose."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in matrix[:3, 3])
    x, y, z, w = Rotation.from_matrix(matrix[:3, :3]).as_quat()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(x), float(y), float(z), float(w))
    return msg


_MARKER_TYPES = {"box": Marker.CUBE, "cube": Marker.CUBE, "cylinder": Marker.CYLINDER,
                 "sphere": Marker.SPHERE, "mesh": Marker.TRIANGLE_LIST,
                 "triangles": Marker.TRIANGLE_LIST}
_DEFAULT_COLOR = (0.6, 0.6, 0.65, 1.0)


def cell_markers(spec: list[dict], header: Header) -> MarkerArray:
    """RViz markers of :meth:`Cell.markers_spec` (boxes, cylinders, meshes in the cell frame)."""
    markers = MarkerArray()
    markers.markers.append(Marker(header=header, ns="cell", action=Marker.DELETEALL))
    for i, item in enumerate(spec):
        kind = str(item.get("type", "box")).lower()
        if kind not in _MARKER_TYPES:
            raise ValueError(f"marker {item.get('name', i)!r}: unknown type {kind!r}")
        marker = Marker(header=header, ns="cell", id=i, type=_MARKER_TYPES[kind],
                        action=Marker.ADD, lifetime=Duration(), frame_locked=False)
        marker.pose = matrix_pose(np.asarray(item.get("pose", np.eye(4)), dtype=float))
        scale = [float(v) for v in np.broadcast_to(item.get("scale", 1.0), (3,))]
        marker.scale.x, marker.scale.y, marker.scale.z = scale
        r, g, b, a = (float(v) for v in item.get("color", _DEFAULT_COLOR))
        marker.color = ColorRGBA(r=r, g=g, b=b, a=a)
        marker.text = str(item.get("name", ""))
        if marker.type == Marker.TRIANGLE_LIST:
            from geometry_msgs.msg import Point

            vertices = np.asarray(item["vertices"], dtype=float)
            faces = np.asarray(item["faces"], dtype=int)
            marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                             for p in vertices[faces.reshape(-1)]]
        markers.markers.append(marker)
    return markers


def status_json(**fields: Any) -> String:
    return String(data=json.dumps(fields, separators=(",", ":")))


# -- node ----------------------------------------------------------------------------------------
@dataclass
class _Active:
    """The motion being executed and what it answers to."""

    motion: Motion
    kind: str  # "goal", "trajectory", or "brake" (a preempted motion coming to rest)
    stamp: tuple[int, int]
    status: dict
    elapsed: float = 0.0  # motion time executed so far [s]
    clock_ns: int | None = None  # ROS time [ns] up to which ``elapsed`` counts


@dataclass(frozen=True)
class _StopAhead:
    """Where the running ``motion`` rests if it brakes (``brake``) at motion time ``when``."""

    motion: Motion | None  # None: nothing runs, the arm rests at ``rest``
    when: float
    brake: Motion | None
    rest: np.ndarray


#: Least joint state rate [Hz]: the scanner's default max_pose_age (0.5 s) must find a
#: camera pose younger than it after every arrival, on a loaded machine too.
MIN_STATE_RATE = 5.0


class RobotNode(Node):
    """The simulated arm + turntable: joint states out, trajectories and camera goals in."""

    def __init__(self, **kwargs) -> None:
        super().__init__("robot_node", **kwargs)  # kwargs: context=..., for in-process tests
        self.rules = rules = ParameterRules(self)
        rules.declare("cell", DEFAULT_CELL_CHOICE, "cell YAML (robot, table, turntable, "
                      f"camera), or '{DEFAULT_CELL_CHOICE}' for the shipped UR5 + turntable; "
                      "never empty (the robot is always in a cell)", check=_check_cell_choice)
        declare_object_parameters(rules)  # the object the arm must not hit, as the scanner's
        rules.declare("speedup", 1.0, "real-time factor of the simulated motion (tests: 10-50)",
                      range=(0.01, 1000.0))
        rules.declare("preempt_lookahead", 0.3, "a command sent while moving is checked from "
                      "where the arm rests if it brakes this long from now [s]; it goes on "
                      "until then (a check that takes longer: checked again from the rest)",
                      range=(0.0, 5.0))
        rules.declare("state_rate", 50.0, "joint_states and pose publishing rate [Hz] (at "
                      "least 5: the scanner's max_pose_age must see a fresh pose)",
                      range=(MIN_STATE_RATE, 1000.0))
        rules.declare_frame("world_frame", ifc.WORLD_FRAME, "the object frame of goals and "
                            "camera poses")
        rules.declare_frame("cell_frame", ifc.CELL_FRAME, "the fixed frame of the cell "
                            "(markers, flange pose)")
        rules.distinct("world_frame", "cell_frame")
        self._lock = threading.Lock()  # cell, configuration, active motion
        self._command = threading.Lock()  # held while a goal or trajectory is planned
        self._stopping = threading.Event()
        self._active: _Active | None = None
        self._queued: _Active | None = None  # starts when the active one (a brake, or a
        # motion that arrives within the preemption lookahead) ends
        self._answered: dict[tuple[str, tuple[int, int]], list] = {}  # re-sent goals
        self._requests: dict[tuple[str, tuple[int, int]], tuple] = {}  # what each stamp asked
        self._object_marker: Marker | None = None
        # A bad cell stops the node here. Two copies: the model's kinematic data is not
        # shared between the planning callbacks and the execution thread.
        self.cell, self._fk, self.object_name = self._build_cell(None)
        self._q = np.array(self.cell.home, dtype=float)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.state_pub = self.create_publisher(JointState, ifc.ROBOT_JOINT_STATES,
                                               ifc.ROBOT_STATE)
        self.camera_pub = self.create_publisher(PoseStamped, ifc.ROBOT_CAMERA_POSE,
                                                ifc.ROBOT_STATE)
        self.flange_pub = self.create_publisher(PoseStamped, ifc.ROBOT_FLANGE_POSE,
                                                ifc.ROBOT_STATE)
        self.arrived_pub = self.create_publisher(PoseStamped, ifc.ROBOT_ARRIVED, ifc.COMMANDS)
        self.status_pub = self.create_publisher(String, ifc.ROBOT_STATUS, ifc.PROGRESS)
        self.description_pub = self.create_publisher(String, ifc.ROBOT_DESCRIPTION, ifc.LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, ifc.ROBOT_MARKERS, ifc.LATCHED)
        commands = MutuallyExclusiveCallbackGroup()  # one goal or trajectory at a time
        self.create_subscription(PoseStamped, ifc.ROBOT_CAMERA_GOAL, self._on_goal,
                                 ifc.COMMANDS, callback_group=commands)
        self.create_subscription(JointTrajectory, ifc.ROBOT_TRAJECTORY, self._on_trajectory,
                                 ifc.COMMANDS, callback_group=commands)
        with self._command:
            self._publish_cell(self.cell)
        self._thread = threading.Thread(target=self._execute, daemon=True)
        self._thread.start()

    # -- cell ----------------------------------------------------------------------------------
    def _build_cell(self, overrides: dict | None):
        """(cell for planning, cell for the execution thread, object name), both with the
        object; raises CellError/ValueError/FileNotFoundError naming why."""
        from ..core.cell_planning import load_cell  # pinocchio: only the robot pays for it

        cell = load_cell(getter(self, overrides)("cell"))
        mesh, name = object_from_parameters(self, overrides)
        planning, execution = cell.with_object(mesh), cell.with_object(mesh)
        self.get_logger().info(f"cell {cell.name} ({cell.path or 'default'}), joints "
                               f"{list(cell.joint_names)}, object {name}")
        return planning, execution, name

    def _on_set_parameters(self, params) -> SetParametersResult:
        """A new cell or object is loaded before it is taken; one that does not load is
        refused with the reason and the old cell stays. The arm starts the new cell at its
        home configuration (a simulated cell is set up anew), so it must be idle."""
        refused = self.rules.refusal(params)
        if refused is not None:
            return refused
        changes = {p.name: p.value for p in params}
        if not set(changes) & set(CELL_PARAMETERS):
            return SetParametersResult(successful=True)
        if not self._command.acquire(blocking=False):
            return change_refused(self, "the robot is planning a motion: change the cell when "
                                  "it has arrived")
        try:
            with self._lock:
                moving = self._active is not None or self._queued is not None
            if moving:
                return change_refused(self, "the robot is moving: change the cell when it has "
                                      "arrived")
            try:
                cell, fk, name = self._build_cell(changes)
            except Exception as exc:  # noqa: BLE001 - CellError, a missing mesh, bad YAML ...
                return change_refused(self, exc)
            with self._lock:
                self.cell, self._fk, self.object_name = cell, fk, name
                self._q = np.array(cell.home, dtype=float)
                self._answered.clear()
                self._requests.clear()
                self._object_marker = None
            self._publish_cell(cell)  # before a goal may use this (planning) copy
        finally:
            self._command.release()
        return SetParametersResult(successful=True)

    def _publish_cell(self, cell) -> None:
        """robot_description and markers of a cell just loaded (both latched). Called with
        ``_command`` held: ``cell`` is the planning copy, whose kinematic data the goal
        callbacks use."""
        self.description_pub.publish(String(data=cell.urdf()))
        self._publish_markers(cell, cell.home)

    def _publish_markers(self, cell, config: np.ndarray) -> None:
        """The cell's shapes at ``config`` (turntable angle, camera). ``cell`` must be the
        calling thread's copy. The object's triangles are built once per cell; later calls
        only move it."""
        header = Header(stamp=self.get_clock().now().to_msg(),
                        frame_id=self.get_parameter("cell_frame").value)
        try:
            spec = cell.markers_spec(config)
            with self._lock:  # the parameter thread resets it with a new cell
                cached = self._object_marker
            shapes = [s for s in spec if not (cached is not None and s["type"] == "mesh")]
            markers = cell_markers(shapes, header)
            for item in spec:
                if item["type"] == "mesh" and cached is not None:
                    cached.header = header
                    cached.pose = matrix_pose(np.asarray(item["pose"], dtype=float))
                    markers.markers.append(cached)
            if cached is None:
                with self._lock:
                    self._object_marker = next((m for m in markers.markers
                                                if m.type == Marker.TRIANGLE_LIST), None)
            self.markers_pub.publish(markers)
        except (KeyError, ValueError, TypeError) as exc:
            self.get_logger().warning(f"cell markers not published: {exc}")

    # -- inputs --------------------------------------------------------------------------------
    def _resent(self, kind: str, stamp: tuple[int, int], request: tuple) -> bool:
        """A goal/trajectory seen before (same non-zero stamp, same request): answer again,
        plan nothing. Another request under a stamp already answered (a client with a
        coarse clock) is a new one: planned, and said in the log."""
        if stamp == (0, 0):
            return False
        request = repr(request)  # NaN == NaN as text: a re-sent NaN goal is the same goal
        with self._lock:
            known = self._requests.get((kind, stamp))
            remember(self._requests, (kind, stamp), request, limit=100)
            other = known is not None and known != request
            answers = None if other else self._answered.get((kind, stamp))
            if other:
                self._answered.pop((kind, stamp), None)
        if other:
            self.get_logger().warning(f"{kind} {stamp}: the stamp of an earlier {kind} with "
                                      f"another content; taken as a new {kind}")
        if answers is None:
            return False
        for publisher, msg in answers:
            publisher.publish(msg)
        return True

    def _remember(self, kind: str, stamp: tuple[int, int], *answers) -> None:
        if stamp == (0, 0):
            return
        with self._lock:
            self._answered[(kind, stamp)] = list(answers)
            while len(self._answered) > 100:  # the recent ones are the ones re-sent
                self._answered.pop(next(iter(self._answered)))

    def _status(self, kind: str, stamp: tuple[int, int], state: str, reason: str = "",
                **extra: Any) -> dict:
        status = {"kind": kind, "goal": list(stamp), "state": state, "reason": reason, **extra}
        msg = status_json(**status)
        self.status_pub.publish(msg)
        self._remember(kind, stamp, (self.status_pub, msg))
        text = f"{kind} {stamp}: {state}{': ' + reason if reason else ''}"
        if state in ("failed", "refused"):  # rclpy: one severity per call site
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        return status

    @guarded("camera goal")
    def _on_goal(self, msg: PoseStamped) -> None:
        """Every goal is answered: moving (then arrived or preempted) or failed, with why."""
        stamp = stamp_key(msg.header.stamp)
        pose = msg.pose
        if self._resent("goal", stamp, (msg.header.frame_id, pose.position.x, pose.position.y,
                                        pose.position.z, pose.orientation.x, pose.orientation.y,
                                        pose.orientation.z, pose.orientation.w)):
            return
        with self._command:
            try:
                self._plan_goal(msg, stamp)
            except Exception as exc:  # noqa: BLE001 - an answer, never silence
                self._status("goal", stamp, "failed", f"{type(exc).__name__}: {exc}")

    def _plan_goal(self, msg: PoseStamped, stamp: tuple[int, int]) -> None:
        """Feasibility, path, time law, execution; failures are answered with the reason.
        The running motion is preempted only once the goal has a feasible, collision-free
        path from where the arm would come to rest (a bad goal never stops a good one)."""
        from ..core.motion import PathError, joint_path_length, plan_path, time_parameterize

        start_time = time.perf_counter()
        try:
            check_frame(msg.header, self.get_parameter("world_frame").value, "camera goal")
            view = msg_to_pose(msg.pose)
        except InvalidPoseError as exc:
            self._status("goal", stamp, "failed", f"invalid goal: {exc}")
            return
        with self._lock:
            cell, current = self.cell, self._q.copy()
        feasibility = cell.feasible(view, current)
        if not feasibility.ok:
            self._status("goal", stamp, "failed", feasibility.reason,
                         collisions=[list(pair) for pair in feasibility.collisions])
            return
        try:
            waypoints = self._checked_from_rest(
                lambda start: plan_path(cell, start, feasibility.config),
                lambda rest, start, planned: _path_from(cell, rest, start, planned))
        except PathError as exc:
            self._status("goal", stamp, "failed", f"no collision-free path: {exc}")
            return
        plan = time_parameterize(cell, waypoints)
        status = self._status(
            "goal", stamp, "moving", motion_time=round(float(plan.duration), 4),
            path_length=round(float(joint_path_length(waypoints)), 5),
            planning_time=round(time.perf_counter() - start_time, 4),
            capture_time=float(cell.capture_time), cell=cell.name)
        self._start(_Active(PlanMotion(plan), "goal", stamp, status))

    @guarded("joint trajectory")
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        """Every trajectory is answered: moving (then arrived or preempted) or refused."""
        stamp = stamp_key(msg.header.stamp)
        stop = not msg.joint_names and not msg.points  # pressed again: it brakes again
        if not stop and self._resent("trajectory", stamp, (msg.header.frame_id, tuple(
                msg.joint_names), tuple(
                (tuple(p.positions), tuple(p.velocities), tuple(p.accelerations),
                 p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points))):
            return
        with self._command:
            try:
                self._take_trajectory(msg, stamp)
            except Exception as exc:  # noqa: BLE001 - an answer, never silence
                self._status("trajectory", stamp, "refused", f"{type(exc).__name__}: {exc}")

    def _take_trajectory(self, msg: JointTrajectory, stamp: tuple[int, int]) -> None:
        """Check the trajectory against the cell, execute it or refuse it with the reason;
        an empty one (no joint names, no points) stops the arm where it can brake to, as a
        joint_trajectory_controller holds its position on one."""
        from ..core.motion import joint_path_length

        if not msg.joint_names and not msg.points:  # joint_trajectory_controller's stop
            with self._lock:
                was_moving = self._active is not None or self._queued is not None
            rest = self._preempt()
            self._status("trajectory", stamp, "stopped",
                         "an empty trajectory: the arm brakes within its limits and holds"
                         if was_moving else "an empty trajectory: the arm was at rest",
                         joints=[round(float(q), 6) for q in rest])
            return
        with self._lock:
            cell = self.cell
        ahead = (stamp[0] * 10**9 + stamp[1] - self.get_clock().now().nanoseconds) * 1e-9
        if stamp != (0, 0) and ahead > FUTURE_START_TOLERANCE:
            self._status("trajectory", stamp, "refused",
                         f"header.stamp lies {ahead:.3g} s ahead: joint_trajectory_controller "
                         f"would start it then, this robot starts a trajectory when it comes "
                         f"(stamp it now, or 0)")
            return
        try:  # all of it from where the arm would stop first: a bad one leaves it running
            points = parse_trajectory(
                cell, msg.joint_names,
                [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points],
                [list(p.positions) for p in msg.points], [list(p.velocities) for p in msg.points],
                [list(p.accelerations) for p in msg.points])
            motion = self._checked_from_rest(
                lambda start: trajectory_motion(cell, start, points),
                lambda rest, start, checked: trajectory_motion(cell, rest, points))
        except TrajectoryRefused as exc:
            self._status("trajectory", stamp, "refused", str(exc))
            return
        if points.accelerations_given:
            self.get_logger().info(
                f"trajectory {stamp}: its accelerations are checked but not followed: this "
                f"robot runs a cubic Hermite curve through the positions and velocities",
                throttle_duration_sec=60.0)
        path = np.array([motion.sample(float(t))[0] for t in motion.corner_times])
        status = self._status("trajectory", stamp, "moving",
                              motion_time=round(motion.duration, 4),
                              path_length=round(float(joint_path_length(path)), 5))
        self._start(_Active(motion, "trajectory", stamp, status))

    # -- execution -----------------------------------------------------------------------------
    def _checked_from_rest(self, check: Callable[[np.ndarray], Any],
                           again: Callable[[np.ndarray, np.ndarray, Any], Any]) -> Any:
        """``check(start)`` from where the arm will rest (``_stop_ahead``; where it is, when
        idle) while any motion runs on, then the preemption; if the arm came to rest
        elsewhere (the check took longer than the lookahead), ``again(rest, start, result)``.
        A check that raises leaves the running motion as it was."""
        ahead = self._stop_ahead()
        result = check(ahead.rest)
        rest = self._preempt(ahead)
        if np.allclose(rest, ahead.rest, rtol=0.0, atol=1e-9):
            return result
        return again(rest, ahead.rest, result)

    def _stop_ahead(self) -> _StopAhead:
        """Where the running motion comes to rest if it brakes ``preempt_lookahead`` from
        now (motion time: times ``speedup``): a new command is checked from there while the
        motion runs on, and ``_preempt`` brakes it then if the check is done by then."""
        lead = (float(self.get_parameter("preempt_lookahead").value)
                * float(self.get_parameter("speedup").value))
        with self._lock:
            active, rest = self._active, self._q.copy()
            if active is None:
                return _StopAhead(None, 0.0, None, rest)
            motion, when = active.motion, min(active.elapsed + lead, active.motion.duration)
        brake = stop_motion(self.cell, motion, when)  # the command thread's own cell
        return _StopAhead(motion, when, brake, np.asarray(brake.final, dtype=float).copy())

    def _preempt(self, ahead: _StopAhead | None = None) -> np.ndarray:
        """Brake any running motion within the acceleration limits (``stop_motion``, along
        its current direction): at ``ahead``'s time if that is still to come for the same
        motion (one that ends by then is not preempted: it arrives), else now; the
        configuration where the arm comes to rest, where the next motion starts. Runs in
        the command thread: the planning cell is its own."""
        with self._lock:
            active, queued, self._queued = self._active, self._queued, None
            rest, preempted = self._q.copy(), [queued]
            if active is not None:
                planned = (ahead is not None and ahead.motion is active.motion
                           and active.elapsed <= ahead.when)
                if planned and ahead.when >= active.motion.duration:
                    rest = np.asarray(active.motion.final, dtype=float).copy()
                else:
                    brake = (DelayedStop(active.motion, active.elapsed, ahead.when, ahead.brake)
                             if planned else stop_motion(self.cell, active.motion, active.elapsed))
                    self._active = _Active(brake, "brake", (0, 0), {}, clock_ns=active.clock_ns)
                    rest = np.asarray(brake.final, dtype=float).copy()
                    preempted.append(active)
        for old in preempted:
            if old is not None and old.kind != "brake":
                self._status(old.kind, old.stamp, "preempted",
                             "a new goal or trajectory arrived while moving")
        return rest

    def _start(self, active: _Active) -> None:
        """Run ``active`` now, or once the motion still running (a preempted one's braking,
        or one that ends where ``active`` starts) is done."""
        with self._lock:
            if self._active is not None:
                self._queued = active
            else:
                active.clock_ns = self.get_clock().now().nanoseconds
                self._active = active

    def _execute(self) -> None:
        """Sample the active motion at state_rate and publish; announce arrivals."""
        tick = time.monotonic()
        while not self._stopping.is_set() and self.context.ok():
            rate = float(self.get_parameter("state_rate").value)
            tick += 1.0 / rate
            now = time.monotonic()
            if tick < now - 1.0 / rate:  # fell behind (a loaded machine): no catch-up burst
                tick = now
            if self._stopping.wait(max(tick - now, 0.0)):
                return
            try:
                self._step(float(self.get_parameter("speedup").value))
            except Exception as exc:  # noqa: BLE001 - the state must keep coming
                if not self.context.ok():  # shutting down (SIGINT): publishers are gone
                    return
                self.get_logger().error(f"execution step failed: {type(exc).__name__}: {exc}")

    def _step(self, speedup: float) -> None:
        """One tick: the motion advanced to now (ROS time since the motion's last tick,
        times ``speedup``: the stamps and the motion share one clock, so no step time is
        lost), the states published, an arrival announced."""
        now = self.get_clock().now()
        velocity = None
        states: list[tuple[Time, np.ndarray, np.ndarray | None]] = []
        finished = None
        with self._lock:
            cell, active = self._fk, self._active
            if active is not None:
                wall = (now.nanoseconds - (active.clock_ns or now.nanoseconds)) * 1e-9
                active.clock_ns = now.nanoseconds
                before, active.elapsed = active.elapsed, active.elapsed + wall * speedup
                motion = active.motion
                reached = min(active.elapsed, motion.duration)
                for corner in motion.corner_times:  # every bend of the path, exactly
                    if before < corner < reached:
                        q, dq = motion.sample(float(corner))
                        lag = (active.elapsed - corner) / speedup
                        states.append((_before(now, lag), q, dq))
                if active.elapsed >= motion.duration:
                    self._q, velocity = motion.final.copy(), np.zeros(len(motion.final))
                    finished = None if active.kind == "brake" else active
                    self._active, self._queued = self._queued, None  # it starts from rest
                    if self._active is not None:
                        self._active.clock_ns = now.nanoseconds
                else:
                    self._q, velocity = motion.sample(active.elapsed)
            q = self._q.copy()
        states.append((now.to_msg(), q, velocity))
        names = list(cell.joint_names)
        for stamp, position, speed in states:
            msg = JointState(header=Header(stamp=stamp), name=names,
                             position=[float(v) for v in position])
            msg.velocity = [float(v) for v in (speed if speed is not None
                                               else np.zeros(len(position)))]
            self.state_pub.publish(msg)
        stamp = states[-1][0]
        camera = cell.camera_pose(q)
        world = self.get_parameter("world_frame").value
        self.camera_pub.publish(pose_stamped(camera, Header(stamp=stamp, frame_id=world)))
        self.flange_pub.publish(PoseStamped(
            header=Header(stamp=stamp, frame_id=self.get_parameter("cell_frame").value),
            pose=matrix_pose(cell.flange_pose_cell(q))))
        if finished is not None:
            # the turntable and the camera moved. Markers first: converting the object's
            # triangles holds the interpreter 0.1-0.4 s, which must not delay the poses a
            # capture waits for once the arrival is announced
            self._publish_markers(cell, q)
            self._arrive(finished, camera)

    def _arrive(self, active: _Active, camera: CameraPose) -> None:
        """The pose reached (goal stamp echoed) and the final status; the markers are out."""
        arrived = pose_stamped(camera, Header(
            stamp=Time(sec=active.stamp[0], nanosec=active.stamp[1]),
            frame_id=self.get_parameter("world_frame").value))
        if active.kind == "goal":
            self.arrived_pub.publish(arrived)
        extra = {k: v for k, v in active.status.items()
                 if k not in ("kind", "goal", "state", "reason")}
        self._status(active.kind, active.stamp, "arrived",
                     joints=[round(float(q), 6) for q in active.motion.final], **extra)
        if active.kind == "goal":
            with self._lock:
                key = ("goal", active.stamp)
                if key in self._answered:
                    self._answered[key].insert(0, (self.arrived_pub, arrived))

    def destroy_node(self) -> None:
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()


def _path_from(cell: Any, rest: np.ndarray, start: np.ndarray, waypoints: np.ndarray
               ) -> np.ndarray:
    """``waypoints`` (planned from ``start``) for an arm that came to rest at ``rest``
    instead: a path planned from there, else one back to ``start`` and on along them."""
    from ..core.motion import PathError, plan_path

    try:
        return plan_path(cell, rest, waypoints[-1])
    except PathError:
        return np.vstack([plan_path(cell, rest, start), waypoints[1:]])


def _check_cell_choice(value) -> str | None:
    """robot_node is always in a cell: empty is refused (the planner's empty is free
    space); whether a file loads is checked when it is taken."""
    if not isinstance(value, str) or not value.strip():
        return (f"robot_node needs a cell: a cell YAML or '{DEFAULT_CELL_CHOICE}', "
                f"got {value!r}")
    return None


def _before(now, seconds: float) -> Time:
    """``now`` (rclpy Time) minus ``seconds``, as a message stamp."""
    from rclpy.duration import Duration as RclDuration

    return (now - RclDuration(nanoseconds=int(seconds * 1e9))).to_msg()


def main(args: list[str] | None = None) -> int:
    return spin_node(RobotNode, threads=2, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
