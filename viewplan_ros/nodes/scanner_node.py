"""Simulated RGBD camera on an ideal robot: move to a pose, capture, publish like a driver."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ..core.poses import INITIAL_VIEW, InvalidPoseError, spherical_pose
from ..core.scanner import Scanner
from . import interfaces as ifc
from .common import (
    declare, declare_object_parameters, declare_sensor_parameters, object_from_parameters,
    sensor_from_parameters, spin_node, trigger_json,
)
from .conversions import (
    camera_info_msg, check_frame, cloud_to_msg, depth_image_msg, mono_image_msg, msg_to_pose,
    pose_stamped,
)


class ScannerNode(Node):
    """Publishes cloud, depth, shading image, CameraInfo and capture pose, all one stamp.

    The cloud is in the world frame by default (an ideal robot knows its pose); with
    ``cloud_frame:=camera`` it comes in the optical frame, as a real driver delivers it.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("scanner_node", **kwargs)  # kwargs: context=..., for in-process tests
        declare_object_parameters(self)
        declare_sensor_parameters(self)
        declare(self, "world_frame", ifc.WORLD_FRAME, "frame of poses and world-frame clouds")
        declare(self, "camera_frame", ifc.CAMERA_FRAME, "optical frame (z forward, x right)")
        declare(self, "cloud_frame", "world", "publish clouds in 'world' or 'camera' frame")
        declare(self, "depth_noise_std", 0.0, "Gaussian range noise per point [m] (0: ideal)")
        declare(self, "seed", 0, "seed of the depth noise")
        self.scanner: Scanner | None = None
        self.object_name = ""
        self._rng = np.random.default_rng(int(self.get_parameter("seed").value))
        self._pose = spherical_pose(*INITIAL_VIEW)
        self._load_object()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.cloud_pub = self.create_publisher(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
        self.depth_pub = self.create_publisher(Image, ifc.SCANNER_DEPTH, ifc.SENSOR_DATA)
        self.color_pub = self.create_publisher(Image, ifc.SCANNER_COLOR, ifc.SENSOR_DATA)
        self.info_pub = self.create_publisher(CameraInfo, ifc.SCANNER_CAMERA_INFO, ifc.SENSOR_DATA)
        self.pose_pub = self.create_publisher(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)
        self.create_subscription(PoseStamped, ifc.SCANNER_CAPTURE_POSE, self._on_capture_pose,
                                 ifc.COMMANDS)
        self.create_service(Trigger, ifc.SCANNER_CAPTURE, self._on_capture)

    def _load_object(self) -> None:
        try:
            mesh, self.object_name = object_from_parameters(self)
            self.scanner = Scanner(mesh, sensor_from_parameters(self))
            self.get_logger().info(f"scanning {self.object_name} ({len(mesh.faces)} triangles)")
        except (ValueError, FileNotFoundError) as exc:
            self.scanner = None
            self.get_logger().error(f"no object loaded: {exc}")

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Reload the object when mesh/motor/sensor change; refuse values that do not load."""
        watched = {"mesh", "motor_seed", "target_size", "width", "height", "fov_x_deg",
                   "fov_y_deg", "near", "far"}
        if not any(p.name in watched for p in params):
            return SetParametersResult(successful=True)
        changes = {p.name: p.value for p in params}
        try:
            sensor = sensor_from_parameters(self, changes)
            mesh, name = object_from_parameters(self, changes)
        except (ValueError, FileNotFoundError) as exc:
            self.get_logger().error(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        self.scanner, self.object_name = Scanner(mesh, sensor), name
        self.get_logger().info(f"now scanning {name}")
        return SetParametersResult(successful=True)

    def _on_capture_pose(self, msg: PoseStamped) -> None:
        try:
            check_frame(msg.header, self.get_parameter("world_frame").value, "capture pose")
            pose = msg_to_pose(msg.pose)
        except InvalidPoseError as exc:
            self.get_logger().error(f"capture pose refused: {exc}")
            return
        self._pose = pose
        self._capture(msg.header.stamp if (msg.header.stamp.sec or msg.header.stamp.nanosec)
                      else None)

    def _on_capture(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ok, points = self._capture(None)
        response.success, response.message = trigger_json(
            ok, points=points, object=self.object_name,
            error=None if ok else "no object loaded (see the node's log)")
        return response

    def _capture(self, stamp) -> tuple[bool, int]:
        if self.scanner is None:
            self.get_logger().error("capture refused: no object loaded")
            return False, 0
        scan = self.scanner.scan(self._pose)
        points = scan.points
        noise = float(self.get_parameter("depth_noise_std").value)
        if noise > 0 and len(points):
            rays = points - scan.pose.position
            dist = np.linalg.norm(rays, axis=1, keepdims=True)
            points = scan.pose.position + rays * (1 + self._rng.normal(0, noise, dist.shape) / dist)
        header = Header(stamp=stamp or self.get_clock().now().to_msg(),
                        frame_id=self.get_parameter("world_frame").value)
        camera_header = Header(stamp=header.stamp, frame_id=self.get_parameter("camera_frame").value)
        if self.get_parameter("cloud_frame").value == "camera":
            cloud = cloud_to_msg((points - scan.pose.position) @ scan.pose.rotation, camera_header)
        else:
            cloud = cloud_to_msg(points, header)
        # pose first: a consumer pairing camera-frame clouds with poses then never waits
        self.pose_pub.publish(pose_stamped(scan.pose, header))
        self.cloud_pub.publish(cloud)
        self.depth_pub.publish(depth_image_msg(scan.depth, camera_header))
        self.color_pub.publish(mono_image_msg(scan.intensity, camera_header))
        self.info_pub.publish(camera_info_msg(scan.sensor, camera_header))
        if scan.inside_object:
            self.get_logger().warning("camera pose lies inside the object: empty capture")
        return True, scan.num_points


def main(args: list[str] | None = None) -> int:
    return spin_node(ScannerNode, threads=1, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
