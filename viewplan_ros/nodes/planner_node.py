"""Next-view planner: serves ``next_view`` (nav_msgs/GetPlan) from the tracker's state.

The response path holds the next camera pose(s) in the world frame. It is empty when the
target is reached or the view budget is spent (frame_id = world frame), and empty with a
frame_id starting ``error:`` when no plan can be made (the reason is also logged and
published on ``planner/errors``), so a client can tell "done" from "failed".

With a robot cell (parameter ``cell``) every pose is one the cell reaches: the policy is
wrapped (``core.cell_planning.CellPolicy``: greedy among the feasible candidates, any other
proposal moved to the nearest feasible view, several ordered in joint space), and each
answered pose is the camera pose the arm reaches (object frame, with the roll its IK chose),
from the robot's latest ``joint_states`` when they arrive, else from the last planned view.
A cell file that does not load is refused with the reason and the cell before stays; setting
the same file again reloads it (it may have been edited).

Under a cell the planner also follows the robot: a camera goal (``robot/camera_goal``) that
robot_node answers ``failed`` on ``robot/status`` (same stamp) is a refused view, excluded for
the rest of the inspection (``CellPolicy.exclude``: out of greedy's feasible mask, never a
realised view), so the next plan is not the same refused view again. Before planning, the
planner waits (up to ``tracker_timeout``) for the final state of every goal it saw.

A request whose ``goal`` holds a camera pose (world frame; any position but the object
centre, where no camera can be: the default goal asks for a plan) asks for that view as the
cell takes it, without planning: the answer is the realised view (the nearest feasible
one with a collision-free path from the robot's joints, as ``core.runner`` and the RL
environment realise the initial view), the view itself in free space. The inspector asks so
for its fixed initial view.
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.cell_planning import CellPolicy, same_view
from ..core.inspection import COVERAGE_MAX_RADIUS, SEED_RANGE, TASKS
from ..core.policies import (
    DEFAULT_POLICY, DEFAULT_SL_MODE, MAX_CRITIC_DRAWS, POLICIES, RL_ACTION_MODES,
    RL_STALL_CONE_DEG, RL_STALL_GAIN, SL_MODES, PlanningRequest, Policy, PolicyOptions,
    make_policy, policy_entry,
)
from ..core.poses import CameraPose, InvalidPoseError, spherical_box
from . import interfaces as ifc
from .common import (
    CellChoice, ParameterRules, StampWaiter, call_service, change_refused,
    declare_object_parameters, declare_sensor_parameters, getter, guarded,
    object_from_parameters, remember, sensor_from_parameters, spin_node,
)
from .graph_params import SENSOR_PARAMETERS
from .conversions import (
    CloudFormatError, check_frame, msg_to_fields, msg_to_pose, pose_stamped, stamp_key,
)

#: Serving modes of the rl policy: as its checkpoint says, or one of RL_ACTION_MODES.
ACTION_MODES = ("checkpoint",) + RL_ACTION_MODES
#: Largest tracker cloud (state, uncovered, RoIs) the planner reads.
MAX_INPUT_POINTS = 2_000_000
#: Robot goal states after which a goal is settled (robot_node's status ``state``).
GOAL_FINAL = ("arrived", "failed", "preempted")

#: A view to realise nearer the object centre than this [m] is inside the object.
MIN_VIEW_DISTANCE = 1e-3


class PlanError(RuntimeError):
    """A request the planner cannot answer with poses; the text goes to the client."""


class PlannerNode(Node):
    """Thin ROS adapter over the policy registry (:mod:`viewplan_ros.core.policies`)."""

    #: Parameters that (re)build the policy when they change.
    _REBUILD = {"policy", "checkpoint", "task", "action_mode", "sl_mode", "rl_stall_cone_deg",
                "rl_stall_gain", "critic_draws", "mesh", "motor_seed",
                "target_size", "seed", "cache_dir", "target_coverage", "cell",
                *SENSOR_PARAMETERS}

    def __init__(self, **kwargs) -> None:
        super().__init__("planner_node", **kwargs)  # kwargs: context=..., for in-process tests
        self.rules = rules = ParameterRules(self)
        # not a checked choice: a policy that does not build leaves the node serving the
        # reason on next_view (start-up) or refuses the change (run time)
        rules.declare("policy", DEFAULT_POLICY, "next-view policy: "
                      + "; ".join(f"{n} ({e.description})" for n, e in POLICIES.items()))
        rules.declare("checkpoint", "", "rl/sl/nbv: weights to serve (empty: the shipped ones "
                      "for the task)")
        rules.declare("task", "coverage", "which shipped checkpoint by default; with rl, sl or "
                      "nbv it must be the tracker's task", choices=TASKS)
        rules.declare("action_mode", "checkpoint", "rl: 'mean' action, 'sample' from the "
                      "policy, 'critic' (best of sampled candidates by SAC's critics), or as "
                      "the checkpoint's policy.yaml says ('checkpoint')", choices=ACTION_MODES)
        rules.declare("sl_mode", DEFAULT_SL_MODE, "sl: the pose as regressed ('regress', the "
                      "paper's), aimed at the RoI ('aim'), or the best aimed view around it "
                      "by the state cloud's visibility ('search')", choices=SL_MODES)
        rules.declare("rl_stall_cone_deg", RL_STALL_CONE_DEG, "rl: no view within this angle "
                      "[deg] of a view that stalled (0: no stall rule)", range=(0.0, 89.0))
        rules.declare("rl_stall_gain", RL_STALL_GAIN, "rl: a view stalled when fewer than this "
                      "share of the required state points turned seen", range=(0.0, 0.99))
        rules.declare("critic_draws", 0, "rl, critic serving: actor draws the critics rank "
                      "besides the mean (0: as the checkpoint's policy.yaml says, else 16)",
                      range=(0, MAX_CRITIC_DRAWS))
        rules.declare("target_coverage", 90.0, "inspection target Ψ* [%]: empty plan once "
                      "reached", range=(0.1, 100.0))
        rules.declare("max_views", 10, "view budget, the initial view included",
                      range=(1, 1000))
        rules.declare("max_radius", COVERAGE_MAX_RADIUS, "largest view radius R around the "
                      "object centre [m]", range=(0.01, 10.0))
        rules.declare("seed", 0, "seed of stochastic policies (rl: its draws start again "
                      "from it at each new inspection, whatever came before)", range=SEED_RANGE)
        rules.declare("cache_dir", "", "greedy: folder of visibility caches (empty: "
                      "$VIEWPLAN_CACHE or ~/.cache/viewplan/visibility)")
        self._cells = CellChoice()
        rules.declare("cell", "", "robot cell YAML ('default': the shipped UR5 + turntable; "
                      "empty: free space): every planned pose is one the cell reaches "
                      "(with the object of mesh/motor_seed/target_size as obstacle)",
                      check=self._cells.check)
        rules.declare_frame("world_frame", ifc.WORLD_FRAME, "frame of the planned poses")
        rules.declare("tracker_timeout", 2.0, "how long to wait for the tracker's report [s]",
                      range=(0.01, 600.0))
        declare_sensor_parameters(rules)
        declare_object_parameters(rules)  # greedy (knows the mesh) and a cell (its obstacle)
        self.waiter = StampWaiter()
        self._joints: JointState | None = None  # the robot's latest joint state (a cell)
        self.policy: Policy | None = None
        self.policy_error = ""
        self._inspection: list | None = None  # the tracker's inspection the policy plans for
        self._policy_lock = threading.Lock()
        self._goals = threading.Condition()  # camera goals seen, until the robot settles them
        self._goal_views: dict[tuple[int, int], CameraPose] = {}
        self._goal_states: dict[tuple[int, int], str] = {}
        self._ambiguous: dict[tuple[int, int], bool] = {}  # stamps two goals shared
        try:
            self._setup_policy(None)
        except Exception as exc:  # noqa: BLE001 - keep serving: answer with the reason
            self.policy_error = f"policy not ready: {exc}"
            self.get_logger().error(self.policy_error)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        inputs = ReentrantCallbackGroup()
        self.create_subscription(PointCloud2, ifc.TRACKER_STATE,
                                 lambda m: self._store("state", m), ifc.LATCHED,
                                 callback_group=inputs)
        self.create_subscription(PointCloud2, ifc.TRACKER_UNCOVERED,
                                 lambda m: self._store("uncovered", m), ifc.LATCHED,
                                 callback_group=inputs)
        self.create_subscription(PointCloud2, ifc.TRACKER_ROIS,
                                 lambda m: self._store("rois", m), ifc.LATCHED,
                                 callback_group=inputs)
        self.create_subscription(JointState, ifc.ROBOT_JOINT_STATES, self._on_joints,
                                 ifc.ROBOT_STATE_LATEST, callback_group=inputs)
        self.create_subscription(PoseStamped, ifc.ROBOT_CAMERA_GOAL, self._on_camera_goal,
                                 ifc.COMMANDS, callback_group=inputs)
        self.create_subscription(String, ifc.ROBOT_STATUS, self._on_robot_status,
                                 ifc.PROGRESS, callback_group=inputs)
        self.report_client = self.create_client(Trigger, ifc.TRACKER_REPORT,
                                                callback_group=inputs)
        self.errors_pub = self.create_publisher(String, ifc.PLANNER_ERRORS, ifc.PROGRESS)
        self.create_service(GetPlan, ifc.PLANNER_NEXT_VIEW, self._on_next_view,
                            callback_group=MutuallyExclusiveCallbackGroup())

    def _setup_policy(self, overrides: dict | None) -> None:
        """Build the configured policy through the registry; raises with the reason."""
        get = getter(self, overrides)
        name = get("policy")
        entry = policy_entry(name)
        scanner = mesh = cell = feasible = None
        if entry.needs_scanner or get("cell"):
            mesh, _ = object_from_parameters(self, overrides)
        if get("cell"):
            from ..core.cell_planning import FeasibleCandidates

            cell = self._cells.load(get("cell")).with_object(mesh)
            feasible = FeasibleCandidates(cell, mesh, get("cache_dir") or None)
        if entry.needs_scanner:  # open3d only for the simulation reference
            from ..core.cell_planning import cell_scanner  # under a cell: its occluders too

            scanner = cell_scanner(cell, mesh, sensor_from_parameters(self, overrides))
        mode = get("action_mode")
        options = PolicyOptions(
            task=get("task"), seed=int(get("seed")), scanner=scanner,
            cache_dir=get("cache_dir") or None,
            checkpoint=get("checkpoint") or None,
            action_mode=None if mode == "checkpoint" else mode, sl_mode=get("sl_mode"),
            rl_stall=(float(get("rl_stall_cone_deg")), float(get("rl_stall_gain"))),
            critic_draws=int(get("critic_draws")),
            target_coverage=float(get("target_coverage")), cell=cell, feasible=feasible)
        policy = make_policy(name, options)
        with self._policy_lock:
            # the views the robot refused stay refused for the rest of this inspection,
            # whatever policy plans it now in that cell; a tracker reset later clears them
            old = self.policy
            if (isinstance(old, CellPolicy) and isinstance(policy, CellPolicy)
                    and old.cell.name == policy.cell.name):
                policy.reset()
                for view in old.excluded:
                    policy.exclude(view)
            else:
                self._inspection = None  # the next plan resets it for the tracker's inspection
            self.policy, self.policy_error = policy, ""
        where = f" ({options.checkpoint or 'shipped checkpoint'})" if entry.needs_checkpoint else ""
        within = f" in cell {cell.name}" if cell is not None else ""
        self.get_logger().info(f"policy {policy.label} ready{where}{within}")

    def _on_set_parameters(self, params) -> SetParametersResult:
        refused = self.rules.refusal(params)
        if refused is not None:
            return refused
        changes = {p.name: p.value for p in params}
        if not self._REBUILD & set(changes):
            return SetParametersResult(successful=True)
        try:
            self._setup_policy(changes)
        except Exception as exc:  # noqa: BLE001 - a value that does not load is refused
            return change_refused(self, exc)
        return SetParametersResult(successful=True)

    @guarded("tracker cloud")
    def _store(self, key: str, msg: PointCloud2) -> None:
        try:
            fields = msg_to_fields(msg, max_points=MAX_INPUT_POINTS)
        except CloudFormatError as exc:
            self.get_logger().error(f"{key} cloud ignored: {exc}")
            return
        self.waiter.put(key, stamp_key(msg.header.stamp), fields)

    def _on_joints(self, msg: JointState) -> None:
        self._joints = msg

    @guarded("robot camera goal")
    def _on_camera_goal(self, msg: PoseStamped) -> None:
        """Remember the goal, so a ``failed`` answer names the view to exclude. A goal in
        another frame is not one of this planner's views: its failure excludes nothing."""
        if msg.header.frame_id != self.get_parameter("world_frame").value:
            return
        view = msg_to_pose(msg.pose)
        key = stamp_key(msg.header.stamp)
        with self._goals:
            if key in self._ambiguous:
                return
            earlier = self._goal_views.get(key)
            if earlier is not None and not same_view(earlier, view):
                # two goals under one stamp (a coarse clock): an answer could be either's,
                # so no answer under it excludes a view
                self._goal_views.pop(key)
                remember(self._ambiguous, key, True)
                self.get_logger().warning(f"goal {key}: a second goal with this stamp; its "
                                          f"answers exclude no view")
                return
            remember(self._goal_views, key, view)
            self._settle(key)

    @guarded("robot status")
    def _on_robot_status(self, msg: String) -> None:
        status = json.loads(msg.data)
        if not isinstance(status, dict):
            raise ValueError(f"robot status is not a JSON object: {msg.data[:80]!r}")
        if status.get("kind") != "goal" or status.get("state") not in GOAL_FINAL:
            return
        goal = status.get("goal")
        if not (isinstance(goal, list) and len(goal) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in goal)):
            raise ValueError(f"robot status 'goal' must be the goal's stamp [sec, nanosec], "
                             f"got {goal!r}")
        key = (goal[0], goal[1])
        with self._goals:
            if key in self._ambiguous:
                return
            remember(self._goal_states, key, str(status["state"]))
            self._settle(key)

    def _settle(self, key: tuple[int, int]) -> None:
        """A goal whose view and final state are both known: a refused view is excluded
        from planning; the goal is forgotten. Called with ``_goals`` held."""
        if key not in self._goal_views or key not in self._goal_states:
            return
        view, state = self._goal_views.pop(key), self._goal_states.pop(key)
        if state == "failed":
            with self._policy_lock:
                policy = self.policy
            if isinstance(policy, CellPolicy):
                policy.exclude(view)
                self.get_logger().info(f"view at {np.round(view.position, 3).tolist()} "
                                       f"refused by the robot: excluded from planning")
        self._goals.notify_all()

    def _wait_for_goals(self, timeout: float) -> None:
        """Every goal seen settled (the robot's answer read), so a view it just refused is
        excluded before the next plan; goals still open after ``timeout`` are dropped."""
        deadline = time.monotonic() + timeout
        with self._goals:
            while self._goal_views:
                left = deadline - time.monotonic()
                if left <= 0:
                    self._goal_views.clear()
                    return
                self._goals.wait(left)

    def _robot_joints(self, policy: Policy) -> np.ndarray | None:
        """The robot's latest configuration in the cell's joint order, when every joint of
        the cell is in it and finite; else None (the policy goes on from its last plan)."""
        msg = self._joints
        if not isinstance(policy, CellPolicy) or msg is None or len(msg.position) != len(
                msg.name):
            return None
        cell = policy.cell
        positions = dict(zip(msg.name, msg.position))
        if not all(n in positions for n in cell.joint_names):
            return None
        joints = np.array([positions[n] for n in cell.joint_names], dtype=np.float64)
        return joints if np.all(np.isfinite(joints)) else None

    # -- service --------------------------------------------------------------------------
    def _on_next_view(self, request: GetPlan.Request, response: GetPlan.Response
                      ) -> GetPlan.Response:
        world = self.get_parameter("world_frame").value
        stamp = self.get_clock().now().to_msg()
        try:
            p = request.goal.pose.position
            if (p.x, p.y, p.z) != (0.0, 0.0, 0.0):  # a view asked for, not a plan
                poses = self._realise_goal(request.goal)
            else:
                poses = self._plan(request.start)
        except Exception as exc:  # noqa: BLE001 - every failure is an answer, never a crash
            message = f"{ifc.PLAN_ERROR_PREFIX} {exc}"
            self.get_logger().error(f"next_view failed: {exc}")
            self.errors_pub.publish(String(data=message))
            response.plan = Path(header=Header(stamp=stamp, frame_id=message))
            return response
        header = Header(stamp=stamp, frame_id=world)
        response.plan = Path(header=header, poses=[pose_stamped(p, header) for p in poses])
        return response

    def _tracker_report(self) -> dict:
        timeout = float(self.get_parameter("tracker_timeout").value)
        try:
            reply = call_service(self.report_client, Trigger.Request(), timeout,
                                 "tracker report (is tracker_node running?)",
                                 retry_every=min(timeout, 0.5))
        except TimeoutError as exc:
            raise PlanError(str(exc)) from exc
        return json.loads(reply.message)

    def _sync_inspection(self) -> tuple[Policy, dict]:
        """The policy and the tracker's report; the policy reset when the tracker's
        inspection is a new one."""
        with self._policy_lock:
            policy, error = self.policy, self.policy_error
        if policy is None:
            raise PlanError(error or "no policy configured")
        report = self._tracker_report()
        task, name = self.get_parameter("task").value, self.get_parameter("policy").value
        if report.get("task", task) != task and policy_entry(name).needs_checkpoint:
            # its weights are the other task's: it would plan for that one
            raise PlanError(f"the tracker runs the {report['task']} task, this planner's "
                            f"{name} policy the {task} task: set both alike")
        with self._policy_lock:
            if report.get("inspection") != self._inspection:  # tracker reset: new inspection
                policy.reset()
                self._inspection = report.get("inspection")
        return policy, report

    def _realise_goal(self, goal: PoseStamped) -> list[CameraPose]:
        """The view of ``goal`` as the cell takes it (itself in free space)."""
        from ..core.cell_planning import NoFeasibleView

        try:
            check_frame(goal.header, self.get_parameter("world_frame").value, "view to realise")
            view = msg_to_pose(goal.pose)
        except InvalidPoseError as exc:
            raise PlanError(f"view to realise: {exc}") from exc
        limit = float(self.get_parameter("max_radius").value)
        with np.errstate(over="ignore"):  # 1e308 m away: inf, refused below
            distance = float(np.linalg.norm(view.position))
        if not MIN_VIEW_DISTANCE <= distance <= limit:  # in a cell too: it moved such a view
            raise PlanError(f"view to realise: {distance:.3g} m from the object centre, "
                            f"outside [{MIN_VIEW_DISTANCE}, max_radius {limit}] m")
        policy, _ = self._sync_inspection()
        if not isinstance(policy, CellPolicy):
            return [view]
        self._wait_for_goals(float(self.get_parameter("tracker_timeout").value))
        request = PlanningRequest(
            state=np.zeros((0, 4)), joints=self._robot_joints(policy),
            box=spherical_box(float(self.get_parameter("max_radius").value)))
        try:
            realised = policy.realise(view, request)
        except NoFeasibleView as exc:
            raise PlanError(str(exc)) from exc
        policy.planner.advance(realised)
        return [realised.camera]

    def _plan(self, start: PoseStamped | None = None):
        policy, report = self._sync_inspection()
        if isinstance(policy, CellPolicy):
            self._wait_for_goals(float(self.get_parameter("tracker_timeout").value))
        if report.get("views", 0) < 1 and report.get("task") != "roi":
            raise PlanError("no tracker state yet: take the initial acquisition first")
        if report["coverage"] >= float(self.get_parameter("target_coverage").value) - 1e-9:
            return []
        if report["views"] >= int(self.get_parameter("max_views").value):
            return []
        stamp = tuple(report["stamp"])
        timeout = float(self.get_parameter("tracker_timeout").value)
        state = self.waiter.wait_for("state", stamp, timeout)
        uncovered = self.waiter.wait_for("uncovered", stamp, timeout)
        if state is None or uncovered is None:
            raise PlanError(f"tracker state of capture {stamp} did not arrive within {timeout} s")
        columns = [state["x"], state["y"], state["z"]] + ([state["d"]] if "d" in state else [])
        rois = []
        fields = (self.waiter.wait_for("rois", stamp, timeout) if report.get("task") == "roi"
                  else None)  # the RoIs of this very state, not the previous inspection's
        if report.get("task") == "roi" and fields is None:
            raise PlanError(f"tracker RoIs of capture {stamp} did not arrive within {timeout} s")
        if fields is not None:
            xyz = np.stack([fields["x"], fields["y"], fields["z"]], axis=1)
            labels = fields.get("roi", np.zeros(len(xyz)))
            rois = [xyz[labels == label] for label in np.unique(labels)]
        start_position = None
        if start is not None and start.header.frame_id:  # where the camera is: sl orders by it
            try:
                check_frame(start.header, self.get_parameter("world_frame").value, "start pose")
            except InvalidPoseError as exc:
                raise PlanError(str(exc)) from exc
            p = start.pose.position
            start_position = np.array([p.x, p.y, p.z])
        request = PlanningRequest(
            state=np.stack(columns, axis=1),
            uncovered=np.stack([uncovered["x"], uncovered["y"], uncovered["z"]], axis=1),
            seen_threshold=float(report.get("seen_threshold", 0.0015)),
            views_taken=int(report["views"]),
            sensor=sensor_from_parameters(self),
            box=spherical_box(float(self.get_parameter("max_radius").value)),
            rois=rois,
            start_position=start_position,
            joints=self._robot_joints(policy),
        )
        return policy.plan(request)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlannerNode, threads=3, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
