"""Coverage / RoI tracker: turns captures into Ψ, P_cov, P_inv and the policy's state."""
from __future__ import annotations

import json
import threading
from collections import OrderedDict

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32, Header
from std_srvs.srv import Trigger

from ..core.inspection import (
    SEED_RANGE, STATE_POINTS, STATES, TASKS, InspectionEpisode, TaskConfig, subsample,
)
from ..core.poses import CameraPose, InvalidPoseError
from ..core.rois import rois_from_points
from ..core.sensor import MAX_PIXELS
from . import interfaces as ifc
from .common import (
    ParameterRules, change_refused, declare_object_parameters,
    declare_sensor_parameters, getter, guarded, object_from_parameters, sensor_from_parameters,
    spin_node, trigger_json,
)
from .graph_params import OBJECT_PARAMETERS, SENSOR_PARAMETERS
from .conversions import (
    CloudFormatError, check_frame, cloud_to_msg, msg_to_fields, msg_to_points, msg_to_pose,
    stamp_key,
)
from .interfaces import SENSOR_QOS

#: Clouds published for display are capped: RViz does not need 10^5 points per topic.
DISPLAY_POINTS = 20_000

#: Most RoIs one inspection tracks (grown, or labelled in an RoI cloud).
MAX_ROIS = 64
#: Camera-frame clouds kept waiting for the capture pose of their stamp.
MAX_PENDING = 10


class TrackerNode(Node):
    """Keeps ground truth, coverage and RoIs of one object; publishes after every capture.

    World-frame clouds are used as they come; camera-frame clouds are transformed with the
    capture pose of the same stamp (held back until that pose arrives).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("tracker_node", **kwargs)  # kwargs: context=..., for in-process tests
        self.rules = rules = ParameterRules(self)
        declare_object_parameters(rules)
        declare_sensor_parameters(rules)
        rules.declare("task", "coverage", "coverage (whole surface) or roi (RoIs only)",
                      choices=TASKS)
        rules.declare("state", "v2", "policy state encoding: v1 (P_cov, m x 3) or v2 (m x 4)",
                      choices=STATES)
        rules.declare("state_points", STATE_POINTS, "m: points in the policy state",
                      range=(1, 200_000))
        rules.declare("gt_points", 0, "ground-truth points sampled on the surface (0: the "
                      "task's default, 8192 coverage, 1024 roi)", range=(0, 1_000_000),
                      check=lambda v: None if v == 0 or v >= 16 else "must be 0 or >= 16")
        rules.declare("n_rois", 1, "RoIs grown on the surface (task roi)",
                      range=(1, MAX_ROIS))
        rules.declare("roi_points", 150, "ground-truth points per RoI", range=(1, 1_000_000))
        rules.declare("roi_radius", 0.0, "RoI input: ground truth within this of a given "
                      "point counts as RoI [m] (0: the seen threshold)", range=(0.0, 0.1))
        rules.declare("seed", 0, "seed of ground truth, RoIs and state subsampling",
                      range=SEED_RANGE)
        rules.declare_frame("world_frame", ifc.WORLD_FRAME, "frame of the ground truth")
        rules.declare_frame("camera_frame", ifc.CAMERA_FRAME,
                            "optical frame of camera-frame clouds")
        rules.distinct("world_frame", "camera_frame")
        rules.declare("sensor_qos", "reliable", "QoS of the camera inputs (cloud, pose): "
                      "reliable (this package's scanner) or best_effort (many drivers)",
                      choices=SENSOR_QOS)
        rules.declare("max_cloud_points", MAX_PIXELS, "captures with more points are refused",
                      range=(1, 10 * MAX_PIXELS))
        rules.declare("max_roi_points", 100_000, "RoI inputs with more points are refused",
                      range=(1, 10_000_000))
        rules.declare("max_point_distance", 20.0, "capture points farther than this from the "
                      "world origin are dropped, said in the log (a driver's no-return "
                      "values; 20 m: beyond a 5 m pose plus a 10 m range) [m]",
                      range=(0.01, 1000.0))
        self._lock = threading.Lock()
        self.episode: InspectionEpisode | None = None
        self._poses: OrderedDict[tuple[int, int], CameraPose] = OrderedDict()
        self._pending: OrderedDict[tuple[int, int], PointCloud2] = OrderedDict()
        self._booked: set[tuple[int, int]] = set()
        self._reset_stamp = (0, 0)
        #: the detector's RoI points (world frame, one array per RoI): kept through a rebuild
        self._roi_input: list[np.ndarray] | None = None
        self._last: dict = {"views": 0, "coverage": 0.0, "stamp": [0, 0]}
        self.coverage_pub = self.create_publisher(Float32, ifc.TRACKER_COVERAGE, ifc.LATCHED)
        self.state_pub = self.create_publisher(PointCloud2, ifc.TRACKER_STATE, ifc.LATCHED)
        self.covered_pub = self.create_publisher(PointCloud2, ifc.TRACKER_COVERED, ifc.LATCHED)
        self.uncovered_pub = self.create_publisher(PointCloud2, ifc.TRACKER_UNCOVERED, ifc.LATCHED)
        self.rois_pub = self.create_publisher(PointCloud2, ifc.TRACKER_ROIS, ifc.LATCHED)
        self._build_episode()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        camera_qos = ifc.sensor_qos(self.get_parameter("sensor_qos").value)
        self.create_subscription(PointCloud2, ifc.SCANNER_POINTS, self._on_cloud, camera_qos)
        self.create_subscription(PoseStamped, ifc.SCANNER_POSE, self._on_pose,
                                 ifc.sensor_qos(self.get_parameter("sensor_qos").value,
                                                depth=ifc.COMMANDS.depth))
        self.create_subscription(PointCloud2, ifc.TRACKER_ROI_INPUT, self._on_roi_points,
                                 ifc.COMMANDS)
        self.create_service(Trigger, ifc.TRACKER_RESET, self._on_reset)
        self.create_service(Trigger, ifc.TRACKER_REPORT, self._on_report)

    # -- set-up ---------------------------------------------------------------------------
    def _task_config(self, overrides: dict | None = None) -> TaskConfig:
        get = getter(self, overrides)
        return TaskConfig.from_flat(
            get("task"), state=get("state"), state_points=get("state_points"),
            gt_points=get("gt_points"), n_rois=get("n_rois"), roi_points=get("roi_points"),
            sensor=sensor_from_parameters(self, overrides))

    def _build_episode(self, overrides: dict | None = None) -> None:
        config = self._task_config(overrides)
        mesh, name = object_from_parameters(self, overrides)
        get = getter(self, overrides)
        seed = int(get("seed"))
        episode = InspectionEpisode.from_mesh(mesh, config, seed=seed)
        other_object = bool(set(overrides or {}) & set(OBJECT_PARAMETERS))
        with self._lock:
            rois, kept = None, ""
            if other_object or config.task != "roi":
                self._roi_input = None  # a detector's RoIs are of the object it looked at
            if self._roi_input is not None:
                rois, self._roi_input = self._rois_on(
                    episode, self._roi_input, float(get("roi_radius")),
                    "the detector's RoIs, on the rebuilt object")
                if rois:
                    kept = f", the detector's {len(rois)} RoI(s) kept"
                else:
                    self.get_logger().warning(
                        "the detector's RoIs do not lie on the rebuilt object: RoIs grown "
                        "instead (send them again)")
                    rois = self._roi_input = None
            self.episode, self.object_name = episode, name
            self._reset_locked(rois, seed=seed)
        self.get_logger().info(f"tracking {name}: {len(episode.ground_truth)} ground-truth "
                               f"points, task {config.task}, state {config.state}{kept}")

    def _rois_on(self, episode: InspectionEpisode, inputs: list[np.ndarray], radius: float,
                 what: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(ground-truth indices, input points) of the input RoIs that lie on the object
        (within ``radius``, 0: the seen threshold); those that miss it are left out, said in
        the log as ``what``'s."""
        radius = radius or episode.ground_truth.seen_threshold
        found = [rois_from_points(episode.ground_truth.points, points, radius)
                 for points in inputs]
        on = [i for i, roi in enumerate(found) if len(roi)]
        if on and len(on) < len(found):
            self.get_logger().warning(f"{len(found) - len(on)} of {len(found)} RoIs ({what}) "
                                      f"lie off the object: left out")
        return [found[i] for i in on], [inputs[i] for i in on]

    #: Parameters that define ground truth, RoIs or state: changing one rebuilds the episode.
    _REBUILD = {*OBJECT_PARAMETERS, *SENSOR_PARAMETERS, "task", "state",
                "state_points", "gt_points", "n_rois", "roi_points", "seed"}

    def _on_set_parameters(self, params) -> SetParametersResult:
        refused = self.rules.refusal(params)
        if refused is not None:
            return refused
        changes = {p.name: p.value for p in params}
        if "sensor_qos" in changes:
            return SetParametersResult(successful=False, reason="sensor_qos is read at "
                                       "start-up; restart the node to change it")
        if not self._REBUILD & set(changes):
            return SetParametersResult(successful=True)
        try:
            self._build_episode(changes)
        except Exception as exc:  # noqa: BLE001 - a value that does not load is refused
            return change_refused(self, exc)
        return SetParametersResult(successful=True)

    def _reset_locked(self, rois: list[np.ndarray] | None = None, seed: int | None = None
                      ) -> None:
        if seed is None:
            seed = int(self.get_parameter("seed").value)
        self.episode.reset(seed=seed, rois=rois)
        self._poses.clear()
        self._pending.clear()
        self._booked = set()
        header = Header(stamp=self.get_clock().now().to_msg(),
                        frame_id=self.get_parameter("world_frame").value)
        self._reset_stamp = stamp_key(header.stamp)  # nothing stamped before counts
        self._last = {"views": 0, "coverage": 0.0, "gain": 0.0,
                      "stamp": list(stamp_key(header.stamp))}
        self._publish_locked(header)

    # -- inputs ---------------------------------------------------------------------------
    @guarded("capture pose")
    def _on_pose(self, msg: PoseStamped) -> None:
        try:  # in the world frame, as clouds are transformed into it (no tf here)
            check_frame(msg.header, self.get_parameter("world_frame").value, "the capture pose")
            pose = msg_to_pose(msg.pose)
        except InvalidPoseError as exc:
            self.get_logger().error(f"capture pose ignored: {exc}")
            return
        key = stamp_key(msg.header.stamp)
        with self._lock:
            self._poses[key] = pose
            while len(self._poses) > 100:
                self._poses.popitem(last=False)
            pending = self._pending.pop(key, None)
        if pending is not None:
            self._on_cloud(pending)

    @guarded("cloud")
    def _on_cloud(self, msg: PointCloud2) -> None:
        world = self.get_parameter("world_frame").value
        camera = self.get_parameter("camera_frame").value
        key = stamp_key(msg.header.stamp)
        try:
            points = msg_to_points(msg, int(self.get_parameter("max_cloud_points").value))
        except CloudFormatError as exc:
            self.get_logger().error(f"cloud ignored: {exc}")
            return
        with self._lock:
            if key in self._booked:
                return  # a re-sent capture: each stamp counts once
            if key < self._reset_stamp:
                self.get_logger().warning(
                    f"cloud ignored: stamped {key}, before the last reset {self._reset_stamp} "
                    f"(a late capture of the previous inspection)")
                return
            pose = self._poses.get(key)
            if msg.header.frame_id == camera:
                if pose is None:  # wait for the matching capture pose
                    self._hold_locked(key, msg)
                    return
                points = pose.to_world(points)
            elif self._unknown_frame("cloud", msg.header.frame_id, world, camera):
                return
            points = self._near_points(points, key)
            step = self.episode.record(pose, points)
            self._booked.add(key)
            self._last = {
                "views": self.episode.views, "coverage": step.update.coverage,
                "overall_coverage": self.episode.tracker.overall_coverage,
                "gain": step.update.gain, "points": step.update.scan_points,
                "reward": step.reward, "stamp": list(key),
            }
            self._publish_locked(Header(stamp=msg.header.stamp, frame_id=world))

    def _hold_locked(self, key: tuple[int, int], msg: PointCloud2) -> None:
        """Keep a camera-frame cloud until the capture pose of its stamp comes; past
        :data:`MAX_PENDING` the oldest goes, said with the nearest pose stamp (a driver and a
        robot on different clocks never match)."""
        self._pending[key] = msg
        self.get_logger().info(f"cloud {key} in {msg.header.frame_id!r} held until a capture "
                               f"pose with its stamp comes", throttle_duration_sec=5.0)
        while len(self._pending) > MAX_PENDING:
            old, _ = self._pending.popitem(last=False)
            nearest = min(self._poses, default=None,
                          key=lambda k: abs((k[0] - old[0]) * 10**9 + k[1] - old[1]))
            self.get_logger().error(
                f"cloud {old} dropped: no capture pose came with its stamp in the "
                f"{MAX_PENDING} clouds after it (nearest pose stamp: {nearest}); a camera-frame "
                f"cloud needs a pose of the very same stamp")

    def _unknown_frame(self, what: str, frame: str, world: str, camera: str) -> bool:
        """A cloud in neither the world nor the camera frame is ignored, said in the log."""
        if frame in (world, camera):
            return False
        self.get_logger().error(f"{what} ignored: frame {frame!r} is neither {world!r} nor "
                                f"{camera!r} (no tf here)")
        return True

    def _near_points(self, points: np.ndarray, key: tuple[int, int]) -> np.ndarray:
        """The capture's points within ``max_point_distance`` of the world origin; the rest
        (finite no-return values of some drivers, e.g. 3.4e38) dropped, said in the log."""
        limit = float(self.get_parameter("max_point_distance").value)
        points = np.asarray(points, dtype=np.float64)  # float32 squares overflow at 3.4e38
        far = np.einsum("ij,ij->i", points, points) > limit * limit  # NaN rows: the core's
        if far.any():
            self.get_logger().warning(
                f"capture {key}: {int(far.sum())} of {len(points)} points lie farther than "
                f"max_point_distance ({limit:g} m) from the world origin: dropped")
            points = points[~far]
        return points

    @guarded("RoI cloud")
    def _on_roi_points(self, msg: PointCloud2) -> None:
        """RoIs from an upstream detector; an ``roi`` field splits them into several RoIs."""
        try:
            fields = msg_to_fields(msg, max_points=int(
                self.get_parameter("max_roi_points").value))
        except CloudFormatError as exc:
            self.get_logger().error(f"RoI cloud ignored: {exc}")
            return
        camera = self.get_parameter("camera_frame").value
        with self._lock:
            if self.episode.config.task != "roi":
                self.get_logger().error("RoI cloud ignored: tracker runs task 'coverage' "
                                        "(set task:=roi)")
                return
            points = np.stack([fields["x"], fields["y"], fields["z"]], axis=1)
            if msg.header.frame_id == camera:  # a detector on a capture: that capture's pose
                pose = self._poses.get(stamp_key(msg.header.stamp))
                if pose is None:
                    self.get_logger().error(
                        f"RoI cloud ignored: it is in {camera!r}, and no capture pose has its "
                        f"stamp {stamp_key(msg.header.stamp)} (the last 100 are kept)")
                    return
                points = pose.to_world(points)
            elif self._unknown_frame("RoI cloud", msg.header.frame_id,
                                     self.get_parameter("world_frame").value, camera):
                return
            labels = fields.get("roi", np.zeros(len(points)))
            if not np.all(np.isfinite(labels)):
                self.get_logger().error(
                    f"RoI cloud ignored: {int((~np.isfinite(labels)).sum())} of {len(labels)} "
                    f"points have a non-finite roi label; each point needs its RoI's number")
                return
            distinct = np.unique(labels)
            if len(distinct) > MAX_ROIS:
                self.get_logger().error(
                    f"RoI cloud ignored: its roi field holds {len(distinct)} labels, at most "
                    f"{MAX_ROIS} RoIs are tracked (one label per RoI, not per point)")
                return
            rois, inputs = self._rois_on(
                self.episode, [points[labels == label] for label in distinct],
                float(self.get_parameter("roi_radius").value), "the RoI cloud's")
            if not rois:
                self.get_logger().error("RoI cloud ignored: no point lies on the object")
                return
            self._roi_input = inputs
            self._reset_locked(rois)
        self.get_logger().info(f"{len(rois)} RoI(s) received: new RoI inspection")

    # -- outputs --------------------------------------------------------------------------
    def _publish_locked(self, header: Header) -> None:
        ep = self.episode
        self.coverage_pub.publish(Float32(data=float(ep.coverage)))
        state = ep.observation()
        extra = {"d": state[:, 3]} if state.shape[1] == 4 else None
        self.state_pub.publish(cloud_to_msg(state[:, :3], header, extra))
        rng = np.random.default_rng(0)
        self.covered_pub.publish(cloud_to_msg(subsample(ep.tracker.covered_cloud, DISPLAY_POINTS,
                                                        rng), header))
        self.uncovered_pub.publish(cloud_to_msg(ep.uncovered_required(), header))
        if ep.rois:
            pts = np.concatenate([ep.ground_truth.points[r] for r in ep.rois])
            labels = np.concatenate([np.full(len(r), i) for i, r in enumerate(ep.rois)])
            self.rois_pub.publish(cloud_to_msg(pts, header, {"roi": labels}))

    @guarded("reset", service=True)
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = trigger_json(False, error="reset failed (see log)")
        with self._lock:
            self._reset_locked(self.episode.rois if self.episode.rois_given else None)
            inspection = list(self._reset_stamp)
        response.success, response.message = trigger_json(
            True, reset=True, object=self.object_name, inspection=inspection)
        return response

    @guarded("report", service=True)
    def _on_report(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            ep = self.episode
            report = dict(self._last, task=ep.config.task, object=self.object_name,
                          inspection=list(self._reset_stamp),
                          ground_truth_points=len(ep.ground_truth),
                          seen_threshold=ep.ground_truth.seen_threshold,
                          rois=[len(r) for r in ep.rois])
        response.success, response.message = True, json.dumps(report, separators=(",", ":"))
        return response


def main(args: list[str] | None = None) -> int:
    return spin_node(TrackerNode, threads=2, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
