"""Next-view planner: serves ``next_view`` (nav_msgs/GetPlan) from the tracker's state.

The response path holds the next camera pose(s) in the world frame. It is empty when the
target is reached or the view budget is spent (frame_id = world frame), and empty with a
frame_id starting ``error:`` when no plan can be made (the reason is also logged and
published on ``planner/errors``), so a client can tell "done" from "failed".
"""
from __future__ import annotations

import json
import threading

import numpy as np
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.policies import (
    BASELINE_POLICIES, RL_ACTION_MODES, PlanningRequest, Policy, make_baseline_policy,
)
from ..core.poses import spherical_box
from . import interfaces as ifc
from .common import (
    StampWaiter, call_service, declare, declare_object_parameters, declare_sensor_parameters,
    object_from_parameters, sensor_from_parameters, spin_node,
)
from .conversions import CloudFormatError, msg_to_fields, pose_stamped, stamp_key

POLICIES = BASELINE_POLICIES + ("rl", "sl")


class PlanError(RuntimeError):
    """A request the planner cannot answer with poses; the text goes to the client."""


class PlannerNode(Node):
    """Thin ROS adapter over :mod:`viewplan_ros.core.policies`."""

    def __init__(self, **kwargs) -> None:
        super().__init__("planner_node", **kwargs)  # kwargs: context=..., for in-process tests
        declare(self, "policy", "heuristic", f"next-view policy: one of {POLICIES}")
        declare(self, "checkpoint", "", "rl: policy.pt to serve (empty: the shipped one for "
                "the task)")
        declare(self, "task", "coverage", "rl: which shipped policy by default (coverage, roi)")
        declare(self, "action_mode", "checkpoint", "rl: 'mean' action, 'sample' from the policy, "
                "'critic' (best of sampled candidates by SAC's critics), or as the checkpoint's "
                "policy.yaml says ('checkpoint')")
        declare(self, "target_coverage", 90.0, "inspection target Ψ* [%]: empty plan once reached")
        declare(self, "max_views", 10, "view budget, the initial view included")
        declare(self, "max_radius", 1.0, "largest view radius R around the object centre [m]")
        declare(self, "seed", 0, "seed of stochastic policies")
        declare(self, "world_frame", ifc.WORLD_FRAME, "frame of the planned poses")
        declare(self, "tracker_timeout", 2.0, "how long to wait for the tracker's report [s]")
        declare_sensor_parameters(self)
        declare_object_parameters(self)  # greedy only: the simulation reference knows the mesh
        self.waiter = StampWaiter()
        self.policy: Policy | None = None
        self.policy_error = ""
        self._policy_lock = threading.Lock()
        try:
            self._setup_policy(None)
        except (ValueError, FileNotFoundError) as exc:  # keep serving: answer with the reason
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
        self.report_client = self.create_client(Trigger, ifc.TRACKER_REPORT,
                                                callback_group=inputs)
        self.errors_pub = self.create_publisher(String, ifc.PLANNER_ERRORS, ifc.PROGRESS)
        self.create_service(GetPlan, ifc.PLANNER_NEXT_VIEW, self._on_next_view,
                            callback_group=MutuallyExclusiveCallbackGroup())

    def _setup_policy(self, overrides: dict | None) -> None:
        get = lambda n: (overrides or {}).get(n, self.get_parameter(n).value)  # noqa: E731
        name = get("policy")
        if name not in POLICIES:
            raise ValueError(f"unknown policy {name!r}; choose one of {POLICIES}")
        if name == "sl":
            from ..learning.sl_policy import DEFAULT_SL_CHECKPOINT, SLPolicy

            checkpoint = get("checkpoint") or str(DEFAULT_SL_CHECKPOINT)
            policy = SLPolicy(checkpoint, float(get("target_coverage")))
            with self._policy_lock:
                self.policy, self.policy_error = policy, ""
            self.get_logger().info(f"policy sl ready ({checkpoint})")
            return
        if name == "rl":
            from ..learning.policy_io import DEFAULT_CHECKPOINTS, RLPolicy

            checkpoint = get("checkpoint") or str(DEFAULT_CHECKPOINTS.get(get("task"), ""))
            mode = get("action_mode")
            if mode not in ("checkpoint",) + RL_ACTION_MODES:
                raise ValueError(f"unknown action_mode {mode!r}; use checkpoint or one of "
                                 f"{RL_ACTION_MODES}")
            policy = RLPolicy(checkpoint, seed=int(get("seed")),
                              mode=None if mode == "checkpoint" else mode)
            with self._policy_lock:
                self.policy, self.policy_error = policy, ""
            self.get_logger().info(f"policy rl ready ({checkpoint})")
            return
        scanner = None
        if name == "greedy":
            from ..core.scanner import Scanner  # open3d only for the simulation reference

            mesh, _ = object_from_parameters(self, overrides)
            scanner = Scanner(mesh, sensor_from_parameters(self, overrides))
        policy = make_baseline_policy(name, scanner, seed=int(get("seed")))
        with self._policy_lock:
            self.policy, self.policy_error = policy, ""
        self.get_logger().info(f"policy {name} ready")

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        if not ({"policy", "checkpoint", "task", "action_mode", "mesh", "motor_seed",
                 "target_size", "seed"}
                & set(changes)):
            return SetParametersResult(successful=True)
        try:
            self._setup_policy(changes)
        except (ValueError, FileNotFoundError) as exc:
            self.get_logger().error(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _store(self, key: str, msg: PointCloud2) -> None:
        try:
            fields = msg_to_fields(msg)
        except CloudFormatError as exc:
            self.get_logger().error(f"{key} cloud ignored: {exc}")
            return
        self.waiter.put(key, stamp_key(msg.header.stamp), fields)

    # -- service --------------------------------------------------------------------------
    def _on_next_view(self, request: GetPlan.Request, response: GetPlan.Response
                      ) -> GetPlan.Response:
        world = self.get_parameter("world_frame").value
        stamp = self.get_clock().now().to_msg()
        try:
            poses = self._plan(request.start)
        except (PlanError, ValueError) as exc:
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
                                 "tracker report (is tracker_node running?)")
        except TimeoutError as exc:
            raise PlanError(str(exc)) from exc
        return json.loads(reply.message)

    def _plan(self, start: PoseStamped | None = None):
        with self._policy_lock:
            policy, error = self.policy, self.policy_error
        if policy is None:
            raise PlanError(error or "no policy configured")
        report = self._tracker_report()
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
        latest_rois = self.waiter.latest("rois")
        if report.get("task") == "roi" and latest_rois is not None:
            fields = latest_rois[1]
            xyz = np.stack([fields["x"], fields["y"], fields["z"]], axis=1)
            labels = fields.get("roi", np.zeros(len(xyz)))
            rois = [xyz[labels == label] for label in np.unique(labels)]
        start_position = None
        if start is not None and start.header.frame_id:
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
        )
        return policy.plan(request)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlannerNode, threads=3, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
