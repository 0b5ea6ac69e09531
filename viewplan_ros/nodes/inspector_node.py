"""Inspection executive: one ``inspect`` call runs a whole inspection through the graph.

Loop: reset the tracker, take the fixed initial acquisition, then ask the planner for the
next view(s), send each to the scanner and wait for the tracker's state of that capture,
until the planner answers with an empty path (target reached or budget spent). Every wait
has a timeout, so a dead node ends the inspection with a clear failure, not a hang.

With ``use_robot:=true`` the fixed initial view is first realised by the planner (a
``next_view`` request with the view as ``goal``: the nearest view the cell reaches, as the
core backend and the RL environment take it), and every view is a camera goal for
robot_node: the executive waits for its arrival and captures at the pose the robot reached
(that pose, with the roll the IK chose, is the view recorded). A goal the robot refuses
(unreachable, colliding, no path) is skipped: a progress line with ``skipped`` and the
reason, then the next pending view or a new plan (for a refused first view, the planner's
next realisation of it, which avoids the refused ones); ``max_failed_goals`` refusals in a row end
the inspection, as does a robot that does not arrive within ``robot_timeout`` or goes quiet
(no joint_states for ``robot_state_timeout``). The summary's ``cell`` holds motion,
capture and cycle time, the joint path length and the skipped views; each view its joints.

An inspection is of one object and its own captures only: it fails when another client
captured during it (the tracker's count of views is not its own), when a node's object
changed during it (``/parameter_events``), and it starts only when the nodes that answer
hold one object. A second ``inspect`` while one runs is refused at once.
"""
from __future__ import annotations

import json
import os
from collections import deque
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import qos_profile_parameter_events
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2
from std_msgs.msg import ColorRGBA, Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ..core.poses import INITIAL_VIEW, CameraPose, spherical_pose
from ..core.summary import InspectionSummary, ViewRecord
from . import interfaces as ifc
from .common import (
    ParameterRules, StampWaiter, call_service, finite_vector, guarded, remember, spin_node,
)
from .conversions import msg_to_pose, pose_stamped, stamp_key
from .graph_params import OBJECT_PARAMETERS


#: How robot_node's status starts the reason of a goal without a collision-free path.
BLOCKED_PREFIX = "no collision-free path"


class InspectionFailed(RuntimeError):
    """An inspection that could not finish; the text says which step and node."""


#: The default ``object_name``: the summary then names the object as the tracker does.
UNNAMED_OBJECT = "object"
#: The nodes that hold the object (OBJECT_PARAMETERS): what is scanned, tracked, planned
#: on (greedy) and collided with must be one object.
OBJECT_NODES = ("scanner_node", "tracker_node", "planner_node", "robot_node")
#: Object changes remembered (parameter events), newest last.
MAX_OBJECT_CHANGES = 50


@dataclass
class RobotCycle:
    """What the robot adds to a summary (``summary["cell"]``: core.cell_planning.CycleTime's
    dictionary, so reports read graph and core runs alike, plus the cell's name, the source
    and the skipped views).

    Motion times are the executed trajectories' durations in real time (not divided by a
    simulation speed-up); the capture time is the cell's seconds per capture times the
    captures, as the evaluation counts it. Measured wall time per view stays in each view's
    ``seconds``. A goal the robot refused is a skipped view; it is a blocked move (as the
    core means it) when the robot found no collision-free path to it.
    """

    name: str = ""
    moves: list[float] = field(default_factory=list)
    capture_time: float = 0.0
    joint_path_length: float = 0.0
    skipped_views: list[dict] = field(default_factory=list)

    def add(self, status: dict) -> None:
        """Book the arrival ``status`` of robot_node (one view reached)."""
        self.name = str(status.get("cell", self.name))
        self.moves.append(float(status.get("motion_time", 0.0)))
        self.capture_time += float(status.get("capture_time", 0.0))
        self.joint_path_length += float(status.get("path_length", 0.0))

    def to_dict(self) -> dict:
        from ..core.cell_planning import CycleTime

        blocked = tuple(v["reason"] for v in self.skipped_views
                        if str(v["reason"]).startswith(BLOCKED_PREFIX))
        cycle = CycleTime(len(self.moves), float(sum(self.moves)), self.capture_time,
                          self.joint_path_length, tuple(self.moves), blocked)
        return {"name": self.name, "source": "robot_node", **cycle.to_dict(),
                "skipped_views": list(self.skipped_views)}


class InspectorNode(Node):
    """The executive: runs whole inspections through the other nodes' interfaces."""

    def __init__(self, **kwargs) -> None:
        super().__init__("inspector_node", **kwargs)  # kwargs: context=..., for in-process tests
        self.rules = rules = ParameterRules(self)
        rules.declare("initial_view", list(INITIAL_VIEW), "fixed first view (φ, θ [rad], r [m])",
                      check=finite_vector(3, positive_last=True))
        rules.declare("initial_acquisition", True, "take the fixed first view (false: RoI "
                      "task, every view planned)")
        rules.declare("max_views", 10, "view budget, the initial view included (safety stop)",
                      range=(1, 1000))
        rules.declare("target_coverage", 90.0, "target Ψ* [%] reported in the summary",
                      range=(0.1, 100.0))
        rules.declare("step_timeout", 10.0, "longest wait for one capture or plan [s]",
                      range=(0.01, 3600.0))
        rules.declare("resend_interval", 1.0, "re-send an unanswered capture request after [s]",
                      range=(0.01, 60.0))
        rules.declare_frame("world_frame", ifc.WORLD_FRAME, "frame of camera poses")
        rules.declare("object_name", UNNAMED_OBJECT, "name of the inspected object, for the "
                      f"summary ('{UNNAMED_OBJECT}': the tracker's name of it)")
        rules.declare("policy", "planner", "name of the planner's policy, for the summary")
        rules.declare("use_robot", False, "move the camera with robot_node (goal, arrival, "
                      "capture at the pose reached); false: the scanner is an ideal robot")
        rules.declare("robot_timeout", 60.0, "longest wait for the robot to arrive at one "
                      "view [s]", range=(0.01, 3600.0))
        rules.declare("robot_state_timeout", 2.0, "robot_node counts as gone after this long "
                      "without joint_states [s]", range=(0.01, 600.0))
        rules.declare("max_failed_goals", 3, "goals the robot refuses in a row before the "
                      "inspection ends", range=(1, 1000))
        self.add_on_set_parameters_callback(
            lambda params: self.rules.refusal(params) or SetParametersResult(successful=True))
        self.waiter = StampWaiter()
        self._busy = threading.Lock()
        self._last_stamp = (0, 0)  # every request's stamp is newer (_fresh_header)
        self._camera_info: CameraInfo | None = None
        self.cycle = RobotCycle()  # of the last inspection with the robot
        self._robot = threading.Condition()
        self._goal_status: dict[tuple[int, int], dict] = {}
        self._arrived: dict[tuple[int, int], PoseStamped] = {}
        self._last_joint_state = float("-inf")  # time.monotonic() of the latest joint_states
        io = ReentrantCallbackGroup()
        self.capture_pub = self.create_publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE,
                                                 ifc.COMMANDS)
        self.progress_pub = self.create_publisher(String, ifc.INSPECTOR_PROGRESS, ifc.PROGRESS)
        self.views_pub = self.create_publisher(Path, ifc.INSPECTOR_VIEWS, ifc.LATCHED)
        self.frusta_pub = self.create_publisher(MarkerArray, ifc.INSPECTOR_FRUSTA, ifc.LATCHED)
        self.create_subscription(PointCloud2, ifc.TRACKER_STATE, self._on_state, ifc.LATCHED,
                                 callback_group=io)
        self.create_subscription(CameraInfo, ifc.SCANNER_CAMERA_INFO, self._on_camera_info,
                                 ifc.sensor_qos("best_effort"), callback_group=io)
        self.create_subscription(String, ifc.SCANNER_ERRORS, self._on_scanner_error,
                                 ifc.PROGRESS, callback_group=io)
        self.goal_pub = self.create_publisher(PoseStamped, ifc.ROBOT_CAMERA_GOAL, ifc.COMMANDS)
        self.create_subscription(String, ifc.ROBOT_STATUS, self._on_robot_status, ifc.PROGRESS,
                                 callback_group=io)
        self.create_subscription(PoseStamped, ifc.ROBOT_ARRIVED, self._on_arrived,
                                 ifc.COMMANDS, callback_group=io)
        self.create_subscription(JointState, ifc.ROBOT_JOINT_STATES, self._on_joint_state,
                                 ifc.ROBOT_STATE_LATEST, callback_group=io)
        self.reset_client = self.create_client(Trigger, ifc.TRACKER_RESET, callback_group=io)
        self.report_client = self.create_client(Trigger, ifc.TRACKER_REPORT, callback_group=io)
        self.plan_client = self.create_client(GetPlan, ifc.PLANNER_NEXT_VIEW, callback_group=io)
        # reentrant: a second call runs beside the first and is refused at once (busy), where
        # a mutually exclusive group queued it and ran a second inspection after the first
        # an object changed on one node mid-inspection mixed two objects without a word
        self._object_changes: deque[tuple[int, str, str, object]] = deque(
            maxlen=MAX_OBJECT_CHANGES)
        self._object_lock = threading.Lock()
        self._began = 2**63  # ROS time [ns] when the running inspection began
        self._objects: dict[str, dict] = {}  # what each object node held then
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event,
                                 qos_profile_parameter_events, callback_group=io)
        self._object_clients = {node: self.create_client(
            GetParameters, f"{node}/get_parameters", callback_group=io) for node in OBJECT_NODES}
        self.create_service(Trigger, ifc.INSPECTOR_INSPECT, self._on_inspect,
                            callback_group=ReentrantCallbackGroup())

    def _on_state(self, msg: PointCloud2) -> None:
        self.waiter.put("state", stamp_key(msg.header.stamp), True)

    @guarded("scanner error")
    def _on_scanner_error(self, msg: String) -> None:
        error = json.loads(msg.data)
        self.waiter.put("scanner_error", tuple(error["stamp"]), str(error["error"]))

    @guarded("robot status")
    def _on_robot_status(self, msg: String) -> None:
        status = json.loads(msg.data)
        if status.get("kind") != "goal":
            return
        with self._robot:
            remember(self._goal_status, tuple(status["goal"]), status)
            self._robot.notify_all()

    @guarded("parameter event")
    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        """Object changes of this graph's nodes (this namespace), at the change's stamp
        (the receipt's where a node of another make sends none)."""
        namespace, _, node = msg.node.rpartition("/")
        if (namespace or "/") != self.get_namespace():
            return
        stamp = msg.stamp.sec * 10**9 + msg.stamp.nanosec
        when = stamp or self.get_clock().now().nanoseconds
        for parameter in msg.changed_parameters:
            if parameter.name in OBJECT_PARAMETERS:
                with self._object_lock:
                    self._object_changes.append((when, node, parameter.name,
                                                 parameter_value_to_python(parameter.value)))

    def _on_arrived(self, msg: PoseStamped) -> None:
        with self._robot:
            remember(self._arrived, stamp_key(msg.header.stamp), msg)
            self._robot.notify_all()

    def _on_joint_state(self, msg: JointState) -> None:
        self._last_joint_state = time.monotonic()

    @guarded("camera_info")
    def _on_camera_info(self, msg: CameraInfo) -> None:
        """The camera's own intrinsics draw the frusta (a real camera is not our default);
        an uncalibrated one (no focal length, no size) is refused."""
        problem = camera_info_problem(msg)
        if problem:
            raise ValueError(problem)
        self._camera_info = msg

    # -- service --------------------------------------------------------------------------
    def _on_inspect(self, request: Trigger.Request, response: Trigger.Response
                    ) -> Trigger.Response:
        if not self._busy.acquire(blocking=False):
            response.success, response.message = False, "an inspection is already running"
            return response
        try:
            summary = self.run_inspection()
            response.success = summary.error is None
            response.message = json.dumps(summary.to_dict(), separators=(",", ":"))
        finally:
            self._busy.release()
        return response

    def run_inspection(self) -> InspectionSummary:
        summary = InspectionSummary(
            self.get_parameter("object_name").value, self.get_parameter("policy").value, "",
            float(self.get_parameter("target_coverage").value),
            int(self.get_parameter("max_views").value))
        path = Path(header=Header(frame_id=self.get_parameter("world_frame").value))
        self.cycle = RobotCycle()
        robot = bool(self.get_parameter("use_robot").value)
        failed_goals = 0
        try:
            report = self._call(self.reset_client, Trigger.Request(), "tracker reset",
                                idempotent=True)
            if not report.success:
                raise InspectionFailed(f"tracker refused the reset: {report.message}")
            self._began = self.get_clock().now().nanoseconds
            self._objects = self._one_object()
            reply = _reset_reply(report.message)
            inspection = reply.get("inspection")  # None from a tracker without one
            if summary.object_name == UNNAMED_OBJECT and isinstance(reply.get("object"), str):
                summary.object_name = reply["object"]  # what the tracker inspects
            initial = (spherical_pose(*self.get_parameter("initial_view").value)
                       if self.get_parameter("initial_acquisition").value else None)
            pending = [] if initial is None else [initial]
            if robot and pending:
                pending = self._realised(initial)
            while len(summary.views) < summary.max_views:
                start = time.perf_counter()
                if not pending:
                    # a refused first view: the planner realises it again, away from the
                    # views the robot refused (every plan needs the first view's state)
                    again = robot and initial is not None and not summary.views
                    try:
                        pending = self._realised(initial) if again else self._next_views(path)
                    except InspectionFailed:  # a reset under it is the cause, if there was one
                        if inspection is not None:
                            self._same_tracker_inspection(inspection, len(summary.views) + 1)
                        raise
                    if not pending:
                        break
                pose = pending.pop(0)
                if robot:
                    reached, status = self._move(pose, len(summary.views) + 1)
                    if reached is None:
                        failed_goals += 1
                        self._skip(summary, pose, status, time.perf_counter() - start)
                        if failed_goals >= int(self.get_parameter("max_failed_goals").value):
                            raise InspectionFailed(
                                f"robot: {failed_goals} goals in a row failed (last, view "
                                f"{len(summary.views) + 1}: {status['reason']})")
                        continue
                    failed_goals = 0
                    self.cycle.add(status)
                    pose = reached
                tracker = self._capture(pose, len(summary.views) + 1, inspection)
                summary.task = tracker.get("task", summary.task)
                record = ViewRecord.make(len(summary.views) + 1, pose, tracker["coverage"],
                                         tracker["gain"], tracker.get("points", 0),
                                         time.perf_counter() - start,
                                         joints=status.get("joints") if robot else None)
                summary.views.append(record)
                path.poses.append(pose_stamped(pose, path.header))
                self._publish_progress(record, path)
                if tracker["coverage"] >= summary.target_coverage - 1e-9:
                    break
            self._same_object(len(summary.views))  # a change during the last view too
        except InspectionFailed as exc:
            summary.error = str(exc)
            self.get_logger().error(f"inspection failed: {exc}")
        except Exception as exc:  # noqa: BLE001 - bad replies end the inspection, not the node
            summary.error = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"inspection failed: {summary.error}")
        if robot:
            summary.cell = self.cycle.to_dict()
        return summary

    # -- steps ----------------------------------------------------------------------------
    def _call(self, client, request, what: str, idempotent: bool = False,
              within: float | None = None):
        """A service call within ``step_timeout`` (or ``within``, if shorter); idempotent
        calls (reset, report) are re-sent every ``resend_interval`` (a restarted server may
        miss the first one)."""
        retry = float(self.get_parameter("resend_interval").value) if idempotent else None
        timeout = float(self.get_parameter("step_timeout").value)
        try:
            return call_service(client, request, min(timeout, within or timeout), what,
                                retry_every=retry)
        except TimeoutError as exc:
            raise InspectionFailed(str(exc)) from exc

    def _capture(self, pose: CameraPose, index: int, inspection: list | None) -> dict:
        """Send the pose to the scanner; wait for the tracker's state of that capture; its
        report, checked to be of this inspection and of this capture, the ``index``-th.

        A capture request sent while discovery is still matching a (re)started node is lost,
        so it is re-sent with the same stamp every ``resend_interval``; the tracker books
        each stamp once, so a late duplicate costs a scan, never a second view.
        """
        header = self._fresh_header()
        stamp = stamp_key(header.stamp)
        timeout = float(self.get_parameter("step_timeout").value)
        resend = float(self.get_parameter("resend_interval").value)
        self._wait_for_scanner(timeout, index)
        deadline = time.monotonic() + timeout
        message = pose_stamped(pose, header)
        while True:
            self.capture_pub.publish(message)
            wait = min(resend, deadline - time.monotonic())
            if wait > 0 and self.waiter.wait_for("state", stamp, wait) is not None:
                break
            refused = self.waiter.latest("scanner_error")
            if refused is not None and refused[0] == stamp:
                raise InspectionFailed(f"view {index}: the scanner refused the capture: "
                                       f"{refused[1]}")
            if time.monotonic() >= deadline:
                raise InspectionFailed(
                    f"view {index}: no tracker state for the capture within {timeout} s "
                    f"(are scanner_node and tracker_node running, with the same "
                    f"world_frame? tracker_node logs why it ignored a cloud)")
        report = self._report()
        self._same_object(index)  # before the reset it causes in the tracker is blamed
        _same_inspection(inspection, report, index)
        booked = tuple(report.get("stamp", ()))
        if booked < stamp:
            raise InspectionFailed(f"view {index}: tracker report is older than the capture")
        views = report.get("views")  # None from a tracker of another make: not checked
        if isinstance(views, int) and views != index:
            # a manual capture (scanner/capture, or a pose on scanner/capture_pose) was
            # booked as a view: the coverage and the count would be said as this one's. (A
            # later stamp alone is no sign: a real driver stamps its acquisition time.)
            raise InspectionFailed(
                f"view {index}: the tracker booked a capture that is not this inspection's "
                f"({views} views booked, this inspection took {index}): another client "
                f"captured during the inspection ({ifc.SCANNER_CAPTURE}, "
                f"{ifc.SCANNER_CAPTURE_POSE})")
        return report

    def _one_object(self) -> dict[str, dict]:
        """What each object node that answers now holds (OBJECT_NODES; a real sensor has
        none, a node of another make has none of ours); the inspection is refused, saying
        what each holds, unless scanner and tracker hold one object and a planner or robot
        given one of its own (a mesh-free planner needs none) holds the same."""
        held = {}
        for node, client in self._object_clients.items():
            if not client.service_is_ready():
                continue
            try:
                reply = call_service(client, GetParameters.Request(
                    names=list(OBJECT_PARAMETERS)), 2.0, f"{node} parameters")
            except TimeoutError:
                continue
            values = [parameter_value_to_python(v) for v in reply.values]
            if len(values) == len(OBJECT_PARAMETERS) and None not in values:
                held[node] = dict(zip(OBJECT_PARAMETERS, values))
        keys = {node: _object_key(values) for node, values in held.items()}
        compared = {n: k for n, k in keys.items()
                    if n in ("scanner_node", "tracker_node") or k != _object_key({})}
        if len(set(compared.values())) > 1:
            said = "; ".join(f"{node} {', '.join(f'{k}={v!r}' for k, v in held[node].items())}"
                             for node in compared)
            raise InspectionFailed(f"the nodes do not hold one object ({said}): set mesh, "
                                   f"motor_seed and target_size alike on each")
        return held

    def _same_object(self, index: int) -> None:
        """InspectionFailed if a node's object changed since this inspection began (to
        another value than it held then: setting the same again changes nothing)."""
        with self._object_lock:
            changes = [c for c in self._object_changes if c[0] >= self._began
                       and self._objects.get(c[1], {}).get(c[2], object()) != c[3]]
        if changes:
            _, node, name, value = changes[0]
            raise InspectionFailed(f"view {index}: {node} changed its {name} to {value!r} "
                                   f"during the inspection: the views are not all of one "
                                   f"object")

    def _fresh_header(self) -> Header:
        """A world-frame header stamped after every earlier request's: the scanner, tracker
        and robot tell requests apart by stamp, and a coarse clock (sim time) can give two
        requests the same one."""
        now = stamp_key(self.get_clock().now().to_msg())
        if now <= self._last_stamp:
            sec, nsec = self._last_stamp
            now = (sec + 1, 0) if nsec >= 999_999_999 else (sec, nsec + 1)
        self._last_stamp = now
        return Header(stamp=Time(sec=now[0], nanosec=now[1]),
                      frame_id=self.get_parameter("world_frame").value)

    def _same_tracker_inspection(self, inspection: list, index: int) -> None:
        """After a planner error: raise the reset's InspectionFailed if the tracker has been
        reset under this inspection. A tracker that does not answer within 2 s leaves the
        planner's error standing, and soon."""
        try:
            report = self._report(within=2.0)
        except (InspectionFailed, ValueError):
            return
        if isinstance(report, dict):
            _same_inspection(inspection, report, index)

    def _report(self, within: float | None = None) -> dict:
        return json.loads(self._call(self.report_client, Trigger.Request(), "tracker report",
                                     idempotent=True, within=within).message)

    def _move(self, pose: CameraPose, index: int) -> tuple[CameraPose | None, dict]:
        """Send ``pose`` to robot_node as a camera goal and wait for the end of it.

        Returns (pose reached, status) on arrival, (None, status) when the robot refused or
        dropped the goal (the status says why). A robot that is missing, does not arrive
        within ``robot_timeout`` or stops publishing joint_states ends the inspection. The
        goal is re-sent with its stamp until the robot answers (discovery may lose the first
        one; the robot answers a twin with its status, it never plans it twice).
        """
        header = self._fresh_header()
        stamp = stamp_key(header.stamp)
        timeout = float(self.get_parameter("robot_timeout").value)
        quiet = float(self.get_parameter("robot_state_timeout").value)
        resend = float(self.get_parameter("resend_interval").value)
        begin = time.monotonic()
        deadline = begin + timeout
        while self.goal_pub.get_subscription_count() == 0:
            if time.monotonic() > min(deadline, begin + quiet):
                raise InspectionFailed(f"robot: nobody subscribes to {ifc.ROBOT_CAMERA_GOAL} "
                                       f"for view {index} (is robot_node running?)")
            time.sleep(0.01)
        message = pose_stamped(pose, header)
        sent = float("-inf")
        with self._robot:
            while True:
                status = self._goal_status.get(stamp)
                state = status.get("state") if status else None
                if state in ("failed", "preempted"):
                    return None, status
                if state == "arrived" and stamp in self._arrived:
                    return msg_to_pose(self._arrived.pop(stamp).pose), status
                now = time.monotonic()
                if now > deadline:
                    raise InspectionFailed(
                        f"robot: no arrival at view {index} within {timeout} s (last state: "
                        f"{state or 'no answer'}; is robot_node running?)")
                if now - max(self._last_joint_state, begin) > quiet:
                    raise InspectionFailed(
                        f"robot: no {ifc.ROBOT_JOINT_STATES} for {quiet} s while moving to "
                        f"view {index} (robot_node not running?)")
                if status is None and now - sent >= resend:
                    self.goal_pub.publish(message)
                    sent = now
                self._robot.wait(0.05)

    def _skip(self, summary: InspectionSummary, pose: CameraPose, status: dict,
              seconds: float) -> None:
        """A view the robot could not reach: reported in progress and the summary."""
        index = len(summary.views) + 1
        record = ViewRecord.make(index, pose, summary.final_coverage, 0.0, 0, seconds)
        line = {**record.__dict__, "skipped": status.get("reason") or status.get("state")}
        self.cycle.skipped_views.append({"index": index, "position": record.position,
                                         "reason": line["skipped"]})
        self.progress_pub.publish(String(data=json.dumps(line)))
        self.get_logger().warning(f"view {index} skipped: {line['skipped']}")

    def _wait_for_scanner(self, timeout: float, index: int) -> None:
        """A volatile message sent before discovery matched a reader is lost: wait for one."""
        deadline = time.monotonic() + timeout
        while self.capture_pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise InspectionFailed(f"view {index}: nobody subscribes to "
                                       f"{ifc.SCANNER_CAPTURE_POSE} (is scanner_node running?)")
            time.sleep(0.01)

    def _realised(self, view: CameraPose) -> list[CameraPose]:
        """``view`` as the planner's cell takes it (a ``next_view`` request with the view as
        goal): the initial view is then the same in the graph as in the core backend."""
        request = GetPlan.Request()
        request.goal = pose_stamped(view, Header(frame_id=self.get_parameter("world_frame").value))
        plan = self._call(self.plan_client, request, "next_view (initial view)").plan
        if plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX):
            raise InspectionFailed(f"planner could not realise the initial view: "
                                   f"{plan.header.frame_id}")
        if not plan.poses:
            raise InspectionFailed("planner answered the initial view with no pose")
        return self._plan_poses(plan, "initial view")[:1]

    def _next_views(self, path: Path) -> list[CameraPose]:
        request = GetPlan.Request()
        if path.poses:
            request.start = path.poses[-1]
        request.goal.header.frame_id = self.get_parameter("world_frame").value
        plan = self._call(self.plan_client, request, "next_view").plan
        if plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX):
            raise InspectionFailed(f"planner: {plan.header.frame_id}")
        return self._plan_poses(plan, "next_view")

    def _plan_poses(self, plan: Path, what: str) -> list[CameraPose]:
        """The plan's poses, in the world frame or refused: there is no tf here, and a view
        planned in another frame would be captured as if it were in this one."""
        world = self.get_parameter("world_frame").value
        frames = {plan.header.frame_id} | ({p.header.frame_id for p in plan.poses} - {""})
        if plan.poses and frames != {world}:
            raise InspectionFailed(f"planner's {what} plan is in frame(s) {sorted(frames)}, "
                                   f"expected {world!r} (no tf here)")
        return [msg_to_pose(p.pose) for p in plan.poses]

    def _publish_progress(self, record: ViewRecord, path: Path) -> None:
        self.progress_pub.publish(String(data=json.dumps(record.__dict__)))
        self.get_logger().info(f"view {record.index}: coverage {record.coverage:.2f} %")
        self.views_pub.publish(path)
        if self._camera_info is None:
            self.get_logger().warning(f"no {ifc.SCANNER_CAMERA_INFO} received: frusta not drawn")
            return
        try:
            self.frusta_pub.publish(frusta_markers(path, self._camera_info))
        except ValueError as exc:
            self.get_logger().warning(f"frusta not drawn: {exc}")


def _object_key(values: dict) -> tuple:
    """One object however it is named: a motor by its seed, else the mesh file (empty: the
    bundled default motor) as a normalised path, with the target size."""
    from ..core.objects import DEFAULT_MOTOR

    size = float(values.get("target_size", 0.0) or 0.0)
    seed = int(values.get("motor_seed", -1))
    if seed >= 0:
        return ("motor", seed, size)
    mesh = str(values.get("mesh") or DEFAULT_MOTOR)
    path = os.path.realpath(mesh) if os.path.isabs(mesh) else os.path.normpath(mesh)
    return ("mesh", path, size)


def _reset_reply(message: str) -> dict:
    """A tracker's reset reply as a mapping (its ``inspection``, ``object``); empty from a
    tracker of another make, whose inspection id check after each capture is then skipped."""
    try:
        reply = json.loads(message)
    except ValueError:
        return {}
    return reply if isinstance(reply, dict) else {}


def _same_inspection(inspection: list | None, report: dict, index: int) -> None:
    """Raise InspectionFailed when the tracker's report is of another inspection than the
    one this inspection reset it to (another client reset it, or a new RoI cloud did)."""
    if inspection is not None and report.get("inspection") != inspection:
        raise InspectionFailed(
            f"view {index}: the tracker was reset during the inspection (by another client, "
            f"or a new RoI cloud): its inspection is {report.get('inspection')}, this one's "
            f"{inspection}; the views so far are not all of one inspection")


def camera_info_problem(info: CameraInfo) -> str | None:
    """Why ``info`` cannot open a frustum, or None: a size, finite K and focal lengths of at
    least one pixel (below that the view would open wider than 179 degrees)."""
    k = list(info.k)
    if not (info.width > 0 and info.height > 0 and all(np.isfinite(k))):
        return f"camera_info without a usable K or size: K={k}, {info.width} x {info.height}"
    if not (k[0] >= 1.0 and k[4] >= 1.0):
        return (f"camera_info K has no plausible focal length: fx={k[0]}, fy={k[4]} "
                f"(at least 1 pixel)")
    return None


def frusta_markers(path: Path, info: CameraInfo, depth: float = 0.08) -> MarkerArray:
    """One LINE_LIST pyramid per view (apex at the camera) for RViz, opened as the camera's
    CameraInfo says (the image corners back-projected through K to ``depth``)."""
    problem = camera_info_problem(info)
    if problem:
        raise ValueError(problem)
    fx, cx, fy, cy = info.k[0], info.k[2], info.k[4], info.k[5]
    us = np.array([-0.5, info.width - 0.5, info.width - 0.5, -0.5])
    vs = np.array([-0.5, -0.5, info.height - 0.5, info.height - 0.5])
    corners = np.stack([(us - cx) / fx * depth, (vs - cy) / fy * depth,
                        np.full(4, depth)], axis=1)
    markers = MarkerArray()
    for i, stamped in enumerate(path.poses):
        pose = msg_to_pose(stamped.pose)
        world = pose.to_world(corners)
        apex = pose.position
        segments = []
        for k in range(4):
            segments += [apex, world[k], world[k], world[(k + 1) % 4]]
        marker = Marker(header=path.header, ns="view_frusta", id=i, type=Marker.LINE_LIST,
                        action=Marker.ADD, lifetime=Duration())
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.002
        marker.color = ColorRGBA(r=0.1, g=0.6, b=1.0, a=1.0)
        marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in segments]
        markers.markers.append(marker)
    return markers


def main(args: list[str] | None = None) -> int:
    return spin_node(InspectorNode, threads=4, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
