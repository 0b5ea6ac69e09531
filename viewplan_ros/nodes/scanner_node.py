"""Simulated RGBD camera: capture at a pose, publish like a driver.

Where the camera is: ``pose_source:=request`` (default) puts it at each capture request's
pose, an ideal robot; ``pose_source:=robot`` takes the pose from robot_node
(``robot/camera_pose``, the pose the arm actually holds), as a camera on a real arm would be
located through tf.

What it sees: the object alone, or with ``cell:=<cell YAML>`` (as planner and robot_node get
it) the object on the cell's turntable, which hides what it covers from the camera (rays
that hit it first return nothing, ``core.cell_planning.cell_scanner``).
"""
from __future__ import annotations

import json
import threading

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.cell_planning import cell_scanner
from ..core.inspection import SEED_RANGE
from ..core.poses import INITIAL_VIEW, CameraPose, InvalidPoseError, spherical_pose
from ..core.scanner import Scanner
from . import interfaces as ifc
from .common import (
    CellChoice, ParameterRules, StampWaiter, change_refused,
    declare_object_parameters, declare_sensor_parameters, getter, guarded,
    object_from_parameters, sensor_from_parameters, spin_node, trigger_json,
)
from .graph_params import OBJECT_PARAMETERS, SENSOR_PARAMETERS
from .conversions import (
    camera_info_msg, check_frame, cloud_to_msg, depth_image_msg, mono_image_msg, msg_to_pose,
    pose_stamped, stamp_key,
)

#: Frames the scanner can publish its clouds in.
CLOUD_FRAMES = ("world", "camera")
#: Where the camera pose of a capture comes from.
POSE_SOURCES = ("request", "robot")


class CaptureRefused(RuntimeError):
    """A capture that cannot be taken (no object, no fresh robot pose); the text says why."""


class ScannerNode(Node):
    """Publishes cloud, depth, shading image, CameraInfo and capture pose, all one stamp.

    The cloud is in the world frame by default (an ideal robot knows its pose); with
    ``cloud_frame:=camera`` it comes in the optical frame, as a real driver delivers it.

    Capture requests on ``scanner/capture_pose``: the latest request wins. Captures run one
    at a time on a worker thread; a request still waiting when a newer one (another stamp)
    arrives is dropped, with a warning naming both stamps, so a fast publisher never queues
    up stale views. A re-sent request (same stamp) replaces its twin silently.

    With ``pose_source:=robot`` a request's own pose is not used: the capture waits up to
    ``max_pose_age`` for a robot camera pose stamped at or after the request (the arm has
    stopped by then when the executive waited for its arrival) and is refused if none comes.
    Refused captures are published on ``scanner/errors`` with the request's stamp.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("scanner_node", **kwargs)  # kwargs: context=..., for in-process tests
        self.rules = rules = ParameterRules(self)
        declare_object_parameters(rules)
        declare_sensor_parameters(rules)
        rules.declare_frame("world_frame", ifc.WORLD_FRAME,
                            "frame of poses and world-frame clouds")
        rules.declare_frame("camera_frame", ifc.CAMERA_FRAME,
                            "optical frame (z forward, x right)")
        rules.distinct("world_frame", "camera_frame")
        rules.declare("cloud_frame", "world", "publish clouds in the 'world' or 'camera' frame",
                      choices=CLOUD_FRAMES)
        rules.declare("seed", 0, "seed of the depth noise", range=SEED_RANGE)
        rules.declare("max_pose_distance", 5.0, "capture poses farther than this from the "
                      "world origin are refused [m]", range=(0.01, 100.0))
        rules.declare("pose_source", "request", "camera pose of a capture: the request's "
                      "('request', an ideal robot) or robot_node's robot/camera_pose ('robot')",
                      choices=POSE_SOURCES)
        rules.declare("max_pose_age", 0.5, "pose_source robot: longest wait for a robot "
                      "camera pose at or after the request; older poses are refused [s]",
                      range=(0.001, 60.0))
        self._cells = CellChoice()
        rules.declare("cell", "", "robot cell YAML ('default': the shipped UR5 + turntable; "
                      "empty: free space): the object is scanned on its turntable, which "
                      "hides what it covers", check=self._cells.check)
        self.robot_poses = StampWaiter()
        self.scanner: Scanner | None = None
        self.object_name = ""
        self.dropped_requests = 0
        self._scan_lock = threading.Lock()  # one scan at a time: the scanner reuses buffers
        self._request_cond = threading.Condition()
        self._request: PoseStamped | None = None
        self._stopping = False
        self._pose = spherical_pose(*INITIAL_VIEW)
        self._load_object()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.cloud_pub = self.create_publisher(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
        self.depth_pub = self.create_publisher(Image, ifc.SCANNER_DEPTH, ifc.SENSOR_DATA)
        self.color_pub = self.create_publisher(Image, ifc.SCANNER_COLOR, ifc.SENSOR_DATA)
        self.info_pub = self.create_publisher(CameraInfo, ifc.SCANNER_CAMERA_INFO, ifc.SENSOR_DATA)
        self.pose_pub = self.create_publisher(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)
        self.errors_pub = self.create_publisher(String, ifc.SCANNER_ERRORS, ifc.PROGRESS)
        self.create_subscription(PoseStamped, ifc.ROBOT_CAMERA_POSE, self._on_robot_pose,
                                 ifc.ROBOT_STATE_LATEST)
        self.create_subscription(PoseStamped, ifc.SCANNER_CAPTURE_POSE, self._on_capture_pose,
                                 ifc.COMMANDS)
        self.create_service(Trigger, ifc.SCANNER_CAPTURE, self._on_capture)
        self._worker = threading.Thread(target=self._capture_requests, daemon=True)
        self._worker.start()

    def _make_scanner(self, changes: dict | None = None) -> tuple[Scanner, str]:
        """The scanner of the parameters (with ``changes`` applied) and the object's name:
        among the cell's occluders when a cell is set."""
        get = getter(self, changes)
        mesh, name = object_from_parameters(self, changes)
        sensor = sensor_from_parameters(self, changes)
        cell = self._cells.load(get("cell")) if get("cell") else None
        return cell_scanner(cell, mesh, sensor, int(get("seed"))), name

    def _load_object(self) -> None:
        try:
            self.scanner, self.object_name = self._make_scanner()
            cell = self.get_parameter("cell").value
            within = f" in cell {cell}" if cell else ""
            self.get_logger().info(f"scanning {self.object_name} "
                                   f"({len(self.scanner.mesh.faces)} triangles){within}")
        except (ValueError, FileNotFoundError) as exc:
            self.scanner = None
            self.get_logger().error(f"no object loaded: {exc}")

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Reload the object when mesh/motor/sensor/cell change; refuse values that do not
        load."""
        refused = self.rules.refusal(params)
        if refused is not None:
            return refused
        watched = {*OBJECT_PARAMETERS, "seed", "cell", *SENSOR_PARAMETERS}
        if not any(p.name in watched for p in params):
            return SetParametersResult(successful=True)
        changes = {p.name: p.value for p in params}
        try:
            scanner, name = self._make_scanner(changes)
        except Exception as exc:  # noqa: BLE001 - a value that does not load is refused
            return change_refused(self, exc)
        with self._scan_lock:
            self.scanner, self.object_name = scanner, name
        self.get_logger().info(f"now scanning {name}")
        return SetParametersResult(successful=True)

    def _check_distance(self, pose: CameraPose, what: str) -> None:
        """Raise CaptureRefused when ``pose`` lies beyond ``max_pose_distance``."""
        limit = float(self.get_parameter("max_pose_distance").value)
        with np.errstate(over="ignore"):  # 1e308 m away: inf, refused below
            distance = float(np.linalg.norm(pose.position))
        if not distance <= limit:
            raise CaptureRefused(f"{what} {distance:.3g} m from the world origin, beyond "
                                 f"max_pose_distance {limit} m")

    @guarded("capture pose")
    def _on_capture_pose(self, msg: PoseStamped) -> None:
        """A refused request is answered on scanner/errors at once (the executive waits
        for the capture's stamp otherwise)."""
        try:
            check_frame(msg.header, self.get_parameter("world_frame").value, "capture pose")
            self._check_distance(msg_to_pose(msg.pose), "capture pose")
        except (InvalidPoseError, CaptureRefused) as exc:
            self._refuse(msg.header.stamp, str(exc))
            return
        with self._request_cond:
            old = self._request
            twin = stamp_key(msg.header.stamp) != (0, 0) and (
                old is not None and stamp_key(old.header.stamp) == stamp_key(msg.header.stamp))
            if old is not None and not twin:  # unstamped requests are never twins
                self.dropped_requests += 1
                self.get_logger().warning(
                    f"capture request {stamp_key(old.header.stamp)} dropped: superseded by "
                    f"{stamp_key(msg.header.stamp)} before it was taken (the latest request "
                    f"wins; {self.dropped_requests} dropped so far)")
            self._request = msg
            self._request_cond.notify()

    @guarded("robot camera pose")
    def _on_robot_pose(self, msg: PoseStamped) -> None:
        check_frame(msg.header, self.get_parameter("world_frame").value, "robot camera pose")
        self.robot_poses.put("camera", stamp_key(msg.header.stamp), msg_to_pose(msg.pose))

    def _robot_pose(self, stamp: tuple[int, int] | None) -> CameraPose:
        """The robot's camera pose stamped at or after ``stamp`` (None: now, no wait)."""
        age = float(self.get_parameter("max_pose_age").value)
        now = self.get_clock().now()
        if stamp is None:  # a Trigger call runs on the executor thread: no waiting there
            latest = self.robot_poses.latest("camera")
            oldest = now - Duration(nanoseconds=int(age * 1e9))
            fresh = latest is not None and latest[0] >= stamp_key(oldest.to_msg())
            pose = latest[1] if fresh else None
        else:
            pose = self.robot_poses.wait_for("camera", stamp, age)
        if pose is None:
            latest = self.robot_poses.latest("camera")
            what = ("none received yet" if latest is None else "the latest is "
                    f"{(now.nanoseconds - latest[0][0] * 10**9 - latest[0][1]) * 1e-9:.2f} s old")
            raise CaptureRefused(
                f"no camera pose from robot_node on {ifc.ROBOT_CAMERA_POSE} within "
                f"max_pose_age {age} s of the request ({what}; is robot_node running?)")
        self._check_distance(pose, "robot camera pose")
        return pose

    def _capture_requests(self) -> None:
        """Worker: take the latest request, move there (or ask the robot where it is) and
        capture; a refusal goes to scanner/errors with the request's stamp."""
        while True:
            with self._request_cond:
                self._request_cond.wait_for(lambda: self._request is not None or self._stopping)
                if self._stopping:
                    return
                msg, self._request = self._request, None
            stamp = msg.header.stamp
            stamped = bool(stamp.sec or stamp.nanosec)
            try:
                if self.get_parameter("pose_source").value == "robot":
                    pose = self._robot_pose(stamp_key(stamp) if stamped else None)
                else:
                    pose = msg_to_pose(msg.pose)
                self._capture(pose, stamp if stamped else None)
            except CaptureRefused as exc:
                self._refuse(stamp, str(exc))
            except Exception as exc:  # noqa: BLE001 - the worker must outlive any capture
                self._refuse(stamp, f"capture failed: {type(exc).__name__}: {exc}")

    def _refuse(self, stamp, reason: str) -> None:
        self.get_logger().error(f"capture {stamp_key(stamp)} refused: {reason}")
        self.errors_pub.publish(String(data=json.dumps(
            {"stamp": list(stamp_key(stamp)), "error": reason})))

    @guarded("capture", service=True)
    def _on_capture(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = trigger_json(False, error="capture failed (log)")
        try:
            pose = (self._robot_pose(None) if self.get_parameter("pose_source").value == "robot"
                    else self._pose)
            points = self._capture(pose, None)
        except CaptureRefused as exc:
            self.get_logger().error(f"capture refused: {exc}")
            response.success, response.message = trigger_json(False, points=0,
                                                              object=self.object_name,
                                                              error=str(exc))
            return response
        response.success, response.message = trigger_json(
            True, points=points, object=self.object_name, error=None)
        return response

    def _capture(self, pose: CameraPose, stamp) -> int:
        """Scan at ``pose`` and publish; raises CaptureRefused without an object."""
        with self._scan_lock:
            if self.scanner is None:
                raise CaptureRefused("no object loaded (see the node's log)")
            self._pose = pose
            scan = self.scanner.scan(pose)
        header = Header(stamp=stamp or self.get_clock().now().to_msg(),
                        frame_id=self.get_parameter("world_frame").value)
        camera_header = Header(stamp=header.stamp,
                               frame_id=self.get_parameter("camera_frame").value)
        if self.get_parameter("cloud_frame").value == "camera":
            cloud = cloud_to_msg(scan.points_in_camera_frame(), camera_header)
        else:
            cloud = cloud_to_msg(scan.points, header)
        # pose first: a consumer pairing camera-frame clouds with poses then never waits
        self.pose_pub.publish(pose_stamped(scan.pose, header))
        self.cloud_pub.publish(cloud)
        self.depth_pub.publish(depth_image_msg(scan.depth, camera_header))
        self.color_pub.publish(mono_image_msg(scan.intensity, camera_header))
        self.info_pub.publish(camera_info_msg(scan.sensor, camera_header))
        if scan.inside_object:
            self.get_logger().warning("camera pose lies inside the object: empty capture")
        return scan.num_points

    def destroy_node(self) -> None:
        with self._request_cond:
            self._stopping = True
            self._request_cond.notify()
        self._worker.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return spin_node(ScannerNode, threads=1, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
