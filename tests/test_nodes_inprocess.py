"""In-process tests of the four nodes: one rclpy context, one executor, a test client node.

Every test builds its own context on a fresh ROS domain (the ``ros_domain`` fixture), passes
parameter overrides through the context's global ``--ros-args``, spins the nodes under test
with a MultiThreadedExecutor in a daemon thread and drives them from a client node in the
same context. Every wait polls with a timeout; the negative checks ("nothing arrives") wait
a short bounded time and are followed by a sentinel message where ordering allows it.
"""
from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import rclpy
import trimesh
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Float32, Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from viewplan_ros.core.objects import load_object
from viewplan_ros.core.policies import DEFAULT_POLICY
from viewplan_ros.core.poses import INITIAL_VIEW, CameraPose, spherical_pose
from viewplan_ros.core.rois import rois_from_points
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.sensor import SensorModel
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import (
    CloudFormatError, cloud_to_msg, msg_to_fields, msg_to_points, msg_to_pose, pose_stamped,
    stamp_key,
)
from viewplan_ros.nodes.inspector_node import InspectorNode
from viewplan_ros.nodes.planner_node import PlannerNode
from viewplan_ros.nodes.scanner_node import ScannerNode
from viewplan_ros.nodes.tracker_node import MAX_PENDING, TrackerNode

RADIUS = 0.08
#: Small tracker: fast ground truth and state.
FAST_TRACKER = {"gt_points": 2000, "state_points": 256}
TIMEOUT = 10.0
#: How long a negative check ("nothing arrives") waits.
QUIET = 0.5


# -- harness ---------------------------------------------------------------------------------
def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``predicate`` until true; fail naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


class Inbox:
    """Thread-safe message collector used as a subscription callback."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._items: list[Any] = []

    def __call__(self, msg: Any) -> None:
        with self._cond:
            self._items.append(msg)
            self._cond.notify_all()

    @property
    def items(self) -> list[Any]:
        with self._cond:
            return list(self._items)

    def wait(self, predicate: Callable[[Any], bool] = lambda _: True,
             timeout: float = TIMEOUT, what: str = "a message") -> Any:
        """First message matching ``predicate`` (waiting up to ``timeout`` s)."""
        def match() -> Any:
            return next((m for m in self._items if predicate(m)), None)

        with self._cond:
            if not self._cond.wait_for(lambda: match() is not None, timeout=timeout):
                raise AssertionError(f"no {what} within {timeout} s (got {len(self._items)})")
            return match()

    def wait_stamp(self, stamp: Time, timeout: float = TIMEOUT, what: str = "a message") -> Any:
        key = stamp_key(stamp)
        return self.wait(lambda m: stamp_key(m.header.stamp) == key, timeout,
                         f"{what} with stamp {key}")

    def stays_empty(self, predicate: Callable[[Any], bool] = lambda _: True,
                    timeout: float = QUIET) -> bool:
        """True if no matching message arrives within the short ``timeout``."""
        try:
            self.wait(predicate, timeout)
        except AssertionError:
            return True
        return False


def ros_value(value: Any) -> str:
    """A parameter value as YAML for ``-p name:=value``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


class Graph:
    """One context with the nodes under test and a client node, spun in a daemon thread."""

    def __init__(self, domain: int, params: dict[str, Any]) -> None:
        args = ["--ros-args"]
        for name, value in params.items():
            args += ["-p", f"{name}:={ros_value(value)}"]
        self.context = Context()
        rclpy.init(args=args, context=self.context, domain_id=domain)
        # planner and inspector block a thread per service call while waiting on others
        self.executor = MultiThreadedExecutor(num_threads=8, context=self.context)
        self.client = Node("test_client", context=self.context)
        self.executor.add_node(self.client)
        self.nodes: list[Node] = []
        self._clients: dict[str, Any] = {}
        self._thread: threading.Thread | None = None

    def add(self, node_class: type[Node]) -> Node:
        node = node_class(context=self.context)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self) -> None:
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for node in [*self.nodes, self.client]:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- client side ---------------------------------------------------------------------
    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile) -> Inbox:
        """Inbox of ``topic``; returns once a publisher of the graph is matched."""
        inbox = Inbox()
        sub = self.client.create_subscription(msg_type, topic, inbox, qos)
        wait_until(lambda: sub.get_publisher_count() > 0, TIMEOUT, f"a publisher of {topic}")
        return inbox

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile) -> Any:
        """Publisher on ``topic``; returns once a node's subscription is matched."""
        pub = self.client.create_publisher(msg_type, topic, qos)
        wait_until(lambda: pub.get_subscription_count() > 0, TIMEOUT,
                   f"a subscriber of {topic}")
        return pub

    def call(self, srv_type: type, name: str, request: Any = None,
             timeout: float = TIMEOUT) -> Any:
        """Call a service and return its response (fails after ``timeout`` s)."""
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.client.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        future = client.call_async(request if request is not None else srv_type.Request())
        wait_until(future.done, timeout, f"an answer from {name}")
        assert future.result() is not None, f"{name} failed: {future.exception()}"
        return future.result()

    def trigger(self, name: str, timeout: float = TIMEOUT) -> tuple[bool, str]:
        response = self.call(Trigger, name, timeout=timeout)
        return response.success, response.message

    def report(self) -> dict:
        ok, message = self.trigger(ifc.TRACKER_REPORT)
        assert ok
        return json.loads(message)

    def next_view(self, timeout: float = TIMEOUT) -> PathMsg:
        return self.call(GetPlan, ifc.PLANNER_NEXT_VIEW, timeout=timeout).plan

    def now(self) -> Time:
        return self.client.get_clock().now().to_msg()

    def inspect_in_background(self, timeout: float = 120.0
                              ) -> tuple[threading.Thread, dict, Inbox]:
        """Start ``inspector/inspect`` in a thread and wait for its first view's progress:
        (the thread, the dict it fills with ``ok`` and ``message``, the progress inbox)."""
        progress = self.subscribe(String, ifc.INSPECTOR_PROGRESS, ifc.PROGRESS)
        answer: dict = {}
        worker = threading.Thread(target=lambda: answer.update(
            zip(("ok", "message"), self.trigger(ifc.INSPECTOR_INSPECT, timeout=timeout))))
        worker.start()
        progress.wait(what="the inspection's first view")
        return worker, answer, progress


# -- helpers ---------------------------------------------------------------------------------
def view_pose(phi: float = 0.3, theta: float = 1.1, r: float = 0.4) -> CameraPose:
    return spherical_pose(phi, theta, r)


def scan_points(path: Path, pose: CameraPose) -> np.ndarray:
    """World-frame points of one simulated capture of the mesh file (as the scanner node)."""
    mesh, _ = load_object(str(path))
    return Scanner(mesh, SensorModel()).scan(pose).points


def radii(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points, axis=1)


def raw_cloud(fields: list[str], point_step: int, count: int, data: bytes, frame: str,
              stamp: Time) -> PointCloud2:
    """A hand-made (possibly malformed) float32 PointCloud2."""
    msg = PointCloud2(header=Header(stamp=stamp, frame_id=frame), height=1, width=count,
                      point_step=point_step, row_step=point_step * count, is_dense=False)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate(fields)]
    msg.data = data
    return msg


def set_parameter_msg(name: str, value: str) -> SetParameters.Request:
    param = ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                         string_value=value))
    return SetParameters.Request(parameters=[param])


# -- scanner ---------------------------------------------------------------------------------
def test_scanner_publishes_cloud_images_info_and_pose(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    depths = graph.subscribe(Image, ifc.SCANNER_DEPTH, ifc.SENSOR_DATA)
    colors = graph.subscribe(Image, ifc.SCANNER_COLOR, ifc.SENSOR_DATA)
    infos = graph.subscribe(CameraInfo, ifc.SCANNER_CAMERA_INFO, ifc.SENSOR_DATA)
    poses = graph.subscribe(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    stamp = Time(sec=123, nanosec=456)
    pose = view_pose()
    request.publish(pose_stamped(pose, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))

    cloud = clouds.wait_stamp(stamp, what="cloud")
    assert cloud.header.frame_id == ifc.WORLD_FRAME
    assert [(f.name, f.datatype, f.count) for f in cloud.fields] == [
        (n, PointField.FLOAT32, 1) for n in "xyz"]
    points = msg_to_points(cloud)
    assert len(points) > 1000
    np.testing.assert_allclose(radii(points), RADIUS, atol=1e-3)
    assert np.all(np.linalg.norm(points - pose.position, axis=1) < 0.4)  # the near side

    shape = (SensorModel().height, SensorModel().width)
    assert shape == (300, 430)
    depth = depths.wait_stamp(stamp, what="depth image")
    assert (depth.encoding, depth.height, depth.width) == ("32FC1", *shape)
    assert depth.header.frame_id == ifc.CAMERA_FRAME
    values = np.frombuffer(bytes(depth.data), dtype=np.float32).reshape(shape)
    finite = values[np.isfinite(values)]
    assert len(finite) == len(points)
    assert np.all((finite > 0.25) & (finite < 0.5))
    color = colors.wait_stamp(stamp, what="color image")
    assert (color.encoding, color.height, color.width) == ("mono8", *shape)
    assert len(color.data) == shape[0] * shape[1]
    info = infos.wait_stamp(stamp, what="camera info")
    assert (info.height, info.width) == shape
    np.testing.assert_allclose(np.array(info.k).reshape(3, 3), SensorModel().intrinsic_matrix)
    published = poses.wait_stamp(stamp, what="capture pose")
    assert published.header.frame_id == ifc.WORLD_FRAME
    np.testing.assert_allclose(msg_to_pose(published.pose).matrix(), pose.matrix(), atol=1e-9)

    ok, message = graph.trigger(ifc.SCANNER_CAPTURE)
    payload = json.loads(message)
    assert ok and payload["error"] is None
    assert payload["points"] == len(points)  # the last requested pose again
    assert len(clouds.items) == 2


def test_scanner_camera_frame_cloud_transforms_back_onto_sphere(make_graph, sphere_path
                                                                ) -> None:
    graph = make_graph({"mesh": sphere_path, "cloud_frame": "camera"}, ScannerNode)
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    poses = graph.subscribe(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    stamp = Time(sec=77, nanosec=5)
    request.publish(pose_stamped(view_pose(1.0, 0.6, 0.42),
                                 Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    cloud = clouds.wait_stamp(stamp, what="camera-frame cloud")
    assert cloud.header.frame_id == ifc.CAMERA_FRAME
    local = msg_to_points(cloud)
    assert len(local) > 1000
    assert np.all(local[:, 2] > 0.25)  # in front of the camera, along optical z
    assert radii(local).max() > 0.3  # not world coordinates around the origin
    pose = msg_to_pose(poses.wait_stamp(stamp, what="capture pose").pose)
    world = local @ pose.rotation.T + pose.position
    np.testing.assert_allclose(radii(world), RADIUS, atol=1e-3)


def test_scanner_refuses_bad_capture_poses(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    good = view_pose()
    nan_pose = pose_stamped(good, Header(stamp=Time(sec=1), frame_id=ifc.WORLD_FRAME))
    nan_pose.pose.position.x = math.nan
    non_unit = pose_stamped(good, Header(stamp=Time(sec=2), frame_id=ifc.WORLD_FRAME))
    q = non_unit.pose.orientation
    q.x, q.y, q.z, q.w = 0.0, 0.0, 0.0, 2.0
    wrong_frame = pose_stamped(good, Header(stamp=Time(sec=3), frame_id="map"))
    for bad in (nan_pose, non_unit, wrong_frame):
        request.publish(bad)
        assert clouds.stays_empty(), f"a cloud came for the bad request {bad}"
    # a good request afterwards: it comes in order after the bad ones, and only it is served
    sentinel = Time(sec=4)
    request.publish(pose_stamped(good, Header(stamp=sentinel, frame_id=ifc.WORLD_FRAME)))
    clouds.wait_stamp(sentinel, what="cloud of the good request")
    assert [stamp_key(c.header.stamp) for c in clouds.items] == [(4, 0)]
    ok, message = graph.trigger(ifc.SCANNER_CAPTURE)
    assert ok and json.loads(message)["points"] > 1000


def test_scanner_without_mesh_keeps_running(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": "/nonexistent.stl"}, ScannerNode)
    for _ in range(2):  # still answering after the first refusal
        ok, message = graph.trigger(ifc.SCANNER_CAPTURE)
        payload = json.loads(message)
        assert not ok and payload["points"] == 0
        assert "no object loaded" in payload["error"]
    # a good mesh given at runtime makes it work
    response = graph.call(SetParameters, "/scanner_node/set_parameters",
                          set_parameter_msg("mesh", str(sphere_path)))
    assert response.results[0].successful, response.results[0].reason
    ok, message = graph.trigger(ifc.SCANNER_CAPTURE)
    assert ok and json.loads(message)["points"] > 1000


def test_scanner_refuses_missing_mesh_at_runtime(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    scanner = graph.nodes[0]
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    response = graph.call(SetParameters, "/scanner_node/set_parameters",
                          set_parameter_msg("mesh", "/nonexistent_mesh.stl"))
    result = response.results[0]
    assert not result.successful
    assert "nonexistent_mesh.stl" in result.reason
    assert scanner.get_parameter("mesh").value == str(sphere_path)
    # direct, in-process: refused the same way
    direct = scanner.set_parameters([Parameter("mesh", value="/also_missing.stl")])[0]
    assert not direct.successful and "also_missing.stl" in direct.reason
    ok, message = graph.trigger(ifc.SCANNER_CAPTURE)
    assert ok and json.loads(message)["object"] == "sphere"
    cloud = clouds.wait(what="cloud of the old object")
    np.testing.assert_allclose(radii(msg_to_points(cloud)), RADIUS, atol=1e-3)


# -- tracker ---------------------------------------------------------------------------------
class TrackerIO:
    """Client side of a tracker: cloud/pose publishers, coverage and state inboxes."""

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        self.coverage = graph.subscribe(Float32, ifc.TRACKER_COVERAGE, ifc.LATCHED)
        self.state = graph.subscribe(PointCloud2, ifc.TRACKER_STATE, ifc.LATCHED)
        self.clouds = graph.publisher(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
        self.poses = graph.publisher(PoseStamped, ifc.SCANNER_POSE, ifc.COMMANDS)

    def send(self, cloud: PointCloud2) -> PointCloud2:
        """Publish a cloud the tracker will book; returns the state of its stamp."""
        self.clouds.publish(cloud)
        return self.state.wait_stamp(cloud.header.stamp, what="tracker state")

    def last_coverage(self) -> float:
        return self.coverage.items[-1].data

    def hold_back(self, tracker: Node, points: np.ndarray, pose: CameraPose) -> Time:
        """Publish world ``points`` as the camera-frame cloud of a capture at ``pose``, with
        no capture pose yet; returns its stamp once the tracker holds the cloud back."""
        stamp = self.graph.now()
        self.clouds.publish(cloud_to_msg((points - pose.position) @ pose.rotation,
                                         Header(stamp=stamp, frame_id=ifc.CAMERA_FRAME)))
        wait_until(lambda: stamp_key(stamp) in tracker._pending, TIMEOUT,
                   "the camera cloud to be held back")
        return stamp


def test_tracker_books_world_cloud_and_resets(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    io = TrackerIO(graph)
    io.coverage.wait(what="latched initial coverage")
    assert io.last_coverage() == 0.0
    stamp = graph.now()
    state = io.send(cloud_to_msg(scan_points(sphere_path, view_pose()),
                                 Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    assert state.header.frame_id == ifc.WORLD_FRAME
    assert [f.name for f in state.fields] == ["x", "y", "z", "d"]
    assert state.width * state.height == 256
    fields = msg_to_fields(state)
    assert np.any(fields["d"] < -0.5) and np.any(fields["d"] > -0.5)  # seen and unseen
    coverage = io.coverage.wait(lambda m: m.data > 0, what="coverage > 0").data
    assert 0 < coverage < 60
    report = graph.report()
    assert report["views"] == 1
    assert report["coverage"] == pytest.approx(coverage, abs=1e-4)
    assert report["stamp"] == list(stamp_key(stamp))
    assert report["gain"] == pytest.approx(report["coverage"])

    ok, message = graph.trigger(ifc.TRACKER_RESET)
    assert ok and json.loads(message)["reset"] is True
    wait_until(lambda: io.last_coverage() == 0.0, TIMEOUT, "coverage 0 after reset")
    report = graph.report()
    assert (report["views"], report["coverage"]) == (0, 0.0)


def test_tracker_pairs_camera_cloud_with_later_pose(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    io = TrackerIO(graph)
    pose = view_pose(2.0, 1.9, 0.45)
    points = scan_points(sphere_path, pose)
    world_stamp = graph.now()
    io.send(cloud_to_msg(points, Header(stamp=world_stamp, frame_id=ifc.WORLD_FRAME)))
    world_coverage = graph.report()["coverage"]
    assert world_coverage > 0
    graph.trigger(ifc.TRACKER_RESET)
    assert graph.report()["views"] == 0

    stamp = io.hold_back(tracker, points, pose)
    key = stamp_key(stamp)
    assert io.state.stays_empty(lambda m: stamp_key(m.header.stamp) == key)
    assert graph.report()["views"] == 0
    io.poses.publish(pose_stamped(pose, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    io.state.wait_stamp(stamp, what="state of the camera-frame cloud")
    report = graph.report()
    assert report["views"] == 1
    assert report["coverage"] == pytest.approx(world_coverage, abs=0.2)
    assert not tracker._pending


class _Said:
    """Stands in for a node's logger: keeps what it is told, as (level, message) (rclpy's
    own refuses one call site of several severities, so nothing is passed on)."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, level: str) -> Callable[..., bool]:
        def say(message: str, **_: Any) -> bool:
            self.lines.append((level, message))
            return True
        return say


def test_tracker_says_why_a_camera_cloud_waits_and_when_it_is_dropped(
        make_graph, sphere_path, monkeypatch) -> None:
    """A camera-frame cloud whose pose never comes (a driver's clock 1 ns off the robot's)
    was dropped without a word, while the inspector's timeout pointed at the log."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    said = _Said()
    monkeypatch.setattr(tracker, "get_logger", lambda: said)
    io = TrackerIO(graph)
    pose = view_pose()
    points = scan_points(sphere_path, pose)[:200]
    first = io.hold_back(tracker, points, pose)
    off = Time(sec=first.sec, nanosec=first.nanosec + 1)
    io.poses.publish(pose_stamped(pose, Header(stamp=off, frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: stamp_key(off) in tracker._poses, TIMEOUT, "the pose 1 ns off")
    assert ("info", f"cloud {stamp_key(first)} in {ifc.CAMERA_FRAME!r} held until a capture "
            f"pose with its stamp comes") in said.lines
    for _ in range(MAX_PENDING):
        io.hold_back(tracker, points, pose)
    assert stamp_key(first) not in tracker._pending and len(tracker._pending) == MAX_PENDING
    dropped = [m for level, m in said.lines if level == "error"]
    assert len(dropped) == 1 and dropped[0].startswith(f"cloud {stamp_key(first)} dropped: "), \
        said.lines
    assert f"nearest pose stamp: {stamp_key(off)}" in dropped[0]
    assert graph.report()["views"] == 0


def test_tracker_survives_malformed_clouds(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    io = TrackerIO(graph)
    io.send(cloud_to_msg(scan_points(sphere_path, view_pose()),
                         Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
    before = graph.report()
    assert before["views"] == 1 and before["coverage"] > 0
    xyz = np.full((50, 3), 0.08, dtype=np.float32)

    def sentinel() -> PointCloud2:
        """An empty, valid capture: books one view of zero gain after what came before."""
        return cloud_to_msg(np.zeros((0, 3)), Header(stamp=graph.now(),
                                                     frame_id=ifc.WORLD_FRAME))

    no_z = raw_cloud(["x", "y"], 8, 50, xyz[:, :2].tobytes(), ifc.WORLD_FRAME, graph.now())
    bad_step = raw_cloud(["x", "y", "z"], 16, 50, xyz.tobytes(), ifc.WORLD_FRAME, graph.now())
    wrong_frame = cloud_to_msg(xyz, Header(stamp=graph.now(), frame_id="map"))
    stacked = raw_cloud(["x", "y", "z"], 12, 50, xyz.tobytes(), ifc.WORLD_FRAME, graph.now())
    for field in stacked.fields:
        field.offset = 0  # every coordinate read from the same bytes: (x, x, x)
    twice = raw_cloud(["x", "y", "z", "z"], 16, 50, np.zeros((50, 4), np.float32).tobytes(),
                      ifc.WORLD_FRAME, graph.now())
    views = before["views"]
    for bad in (no_z, bad_step, wrong_frame, stacked, twice):
        io.clouds.publish(bad)
        io.send(sentinel())  # same subscription, in order: the bad cloud was handled first
        views += 1
        report = graph.report()
        assert report["views"] == views, f"a malformed cloud was booked: {bad.fields}"
        assert report["coverage"] == before["coverage"] and report["gain"] == 0.0
        assert io.last_coverage() == pytest.approx(before["coverage"], abs=1e-4)

    # all-NaN and empty clouds are valid captures that saw nothing: a view of zero gain
    all_nan = cloud_to_msg(np.full((50, 3), np.nan),
                           Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME))
    for empty in (all_nan, sentinel()):
        io.send(empty)
        views += 1
        report = graph.report()
        assert (report["views"], report["points"], report["gain"]) == (views, 0, 0.0)
        assert report["coverage"] == before["coverage"]
    assert io.last_coverage() == pytest.approx(before["coverage"], abs=1e-4)


@pytest.mark.parametrize("names, offsets, message", [
    (["x", "y", "z"], [0, 0, 0], r"fields 'x' \(bytes 0-3\) and 'y' \(bytes 0-3\) overlap"),
    (["x", "y", "z"], [0, 2, 4], r"fields 'x' \(bytes 0-3\) and 'y' \(bytes 2-5\) overlap"),
    (["x", "y", "z", "z"], [0, 4, 8, 12], r"names field\(s\) \['z'\] more than once"),
])
def test_clouds_with_overlapping_or_repeated_fields_are_refused(names, offsets, message
                                                                ) -> None:
    """numpy reads overlapping fields without a word, and a second field of one name hid
    the first: both gave the tracker a wrong cloud it booked as a view."""
    cloud = raw_cloud(names, 4 * len(names), 5, bytes(4 * len(names) * 5), ifc.WORLD_FRAME,
                      Time())
    for field, offset in zip(cloud.fields, offsets):
        field.offset = offset
    with pytest.raises(CloudFormatError, match=message):
        msg_to_fields(cloud)


def test_padding_fields_may_repeat_and_overlap() -> None:
    """PCL pads points with fields named '_': not read, so never refused."""
    xyz = np.arange(15, dtype=np.float32).reshape(5, 3)
    data = np.concatenate([xyz, np.zeros((5, 1), np.float32)], axis=1).tobytes()
    cloud = raw_cloud(["x", "y", "z", "_"], 16, 5, data, ifc.WORLD_FRAME, Time())
    cloud.fields += [PointField(name="_", offset=12, datatype=PointField.FLOAT32, count=1),
                     PointField(name="_", offset=8, datatype=PointField.UINT8, count=1)]
    fields = msg_to_fields(cloud)
    assert sorted(fields) == ["x", "y", "z"]
    np.testing.assert_array_equal(np.stack([fields[k] for k in "xyz"], axis=1), xyz)


def _cap_points(count: int = 2000) -> np.ndarray:
    """Points on the sphere of radius RADIUS with z > 0.06 (a cap around +z)."""
    rng = np.random.default_rng(3)
    z = rng.uniform(0.06 / RADIUS, 1.0, count)
    angle = rng.uniform(0, 2 * np.pi, count)
    ring = np.sqrt(1 - z ** 2)
    return RADIUS * np.stack([ring * np.cos(angle), ring * np.sin(angle), z], axis=1)


def test_tracker_takes_roi_input_in_roi_task(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "task": "roi", **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    io = TrackerIO(graph)
    rois_in = graph.publisher(PointCloud2, ifc.TRACKER_ROI_INPUT, ifc.COMMANDS)
    grown = graph.report()["rois"]
    assert grown == [150]  # grown RoI of roi_points before any input
    io.send(cloud_to_msg(scan_points(sphere_path, spherical_pose(2.5, 1.6, 0.42)),
                         Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
    assert graph.report()["views"] == 1

    cap = _cap_points()
    gt = tracker.episode.ground_truth
    expected = rois_from_points(gt.points, cap, gt.seen_threshold)
    assert 0 < len(expected) != 150
    rois_in.publish(cloud_to_msg(cap, Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: graph.report()["rois"] == [len(expected)], TIMEOUT, "the given RoI")
    report = graph.report()
    assert (report["views"], report["coverage"]) == (0, 0.0)
    np.testing.assert_array_equal(np.sort(tracker.episode.rois[0]), np.sort(expected))
    # NaN labels are refused whole: half of them NaN gave one RoI of the other half
    labels = np.where(np.arange(len(cap)) % 2, np.nan, 1.0)
    published = len(io.coverage.items)
    rois_in.publish(cloud_to_msg(cap, Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME),
                                 {"roi": labels}))
    assert io.coverage.stays_empty(lambda m: io.coverage.items.index(m) >= published)
    assert graph.report()["rois"] == [len(expected)]
    assert np.all(gt.points[tracker.episode.rois[0]][:, 2] > 0.055)
    # a capture of the cap now counts towards the given RoI
    io.send(cloud_to_msg(scan_points(sphere_path, spherical_pose(0.0, 0.0, 0.42)),
                         Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
    assert graph.report()["coverage"] > 50
    # a reset keeps the given RoI
    graph.trigger(ifc.TRACKER_RESET)
    assert graph.report()["rois"] == [len(expected)]


def test_tracker_ignores_roi_input_in_coverage_task(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    io = TrackerIO(graph)
    rois_in = graph.publisher(PointCloud2, ifc.TRACKER_ROI_INPUT, ifc.COMMANDS)
    io.send(cloud_to_msg(scan_points(sphere_path, view_pose()),
                         Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
    before = graph.report()
    rois_in.publish(cloud_to_msg(_cap_points(), Header(stamp=graph.now(),
                                                       frame_id=ifc.WORLD_FRAME)))
    # no reset follows: no new coverage message within the bounded wait
    published = len(io.coverage.items)
    assert io.coverage.stays_empty(lambda m: io.coverage.items.index(m) >= published)
    report = graph.report()
    assert report["rois"] == [] and tracker.episode.rois == []
    assert (report["views"], report["coverage"]) == (before["views"], before["coverage"])


# -- planner ---------------------------------------------------------------------------------
def _capture_into_tracker(graph: Graph, path: Path) -> None:
    """One initial acquisition, published to the tracker as the scanner would."""
    io = TrackerIO(graph)
    io.send(cloud_to_msg(scan_points(path, spherical_pose(*INITIAL_VIEW)),
                         Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))


def test_planner_needs_initial_acquisition_then_plans(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", **FAST_TRACKER},
                       TrackerNode, PlannerNode)
    errors = graph.subscribe(String, ifc.PLANNER_ERRORS, ifc.PROGRESS)
    plan = graph.next_view()
    assert not plan.poses
    assert plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
    assert "initial acquisition" in plan.header.frame_id
    assert errors.wait(what="planner error").data == plan.header.frame_id

    _capture_into_tracker(graph, sphere_path)
    plan = graph.next_view()
    assert plan.header.frame_id == ifc.WORLD_FRAME
    assert len(plan.poses) == 1
    stamped = plan.poses[0]
    assert stamped.header.frame_id == ifc.WORLD_FRAME
    pose = msg_to_pose(stamped.pose)
    assert np.all(np.isfinite(pose.position))
    assert 0.3 <= np.linalg.norm(pose.position) <= 0.6
    # it looks at the object: the optical axis points at the centre
    np.testing.assert_allclose(pose.optical_axis, -pose.position / np.linalg.norm(pose.position),
                               atol=1e-6)


def test_planner_empty_plan_when_budget_spent(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "max_views": 1, **FAST_TRACKER},
                       TrackerNode, PlannerNode)
    _capture_into_tracker(graph, sphere_path)
    assert graph.report()["coverage"] < 90
    plan = graph.next_view()
    assert not plan.poses
    assert plan.header.frame_id == ifc.WORLD_FRAME


def test_planner_unknown_policy_at_start(make_graph) -> None:
    graph = make_graph({"policy": "telepathy"}, PlannerNode)
    plan = graph.next_view()
    assert not plan.poses
    assert plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
    assert "telepathy" in plan.header.frame_id


def test_planner_refuses_unknown_policy_at_runtime(make_graph) -> None:
    graph = make_graph({}, PlannerNode)
    planner = graph.nodes[0]
    result = planner.set_parameters([Parameter("policy", value="telepathy")])[0]
    assert not result.successful and "telepathy" in result.reason
    assert planner.get_parameter("policy").value == DEFAULT_POLICY  # kept
    assert planner.policy is not None and planner.policy.name == DEFAULT_POLICY
    assert planner.set_parameters([Parameter("policy", value="random")])[0].successful


# -- inspector -------------------------------------------------------------------------------
def test_inspector_runs_whole_inspection(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", **FAST_TRACKER},
                       ScannerNode, TrackerNode, PlannerNode, InspectorNode)
    views = graph.subscribe(PathMsg, ifc.INSPECTOR_VIEWS, ifc.LATCHED)
    frusta = graph.subscribe(MarkerArray, ifc.INSPECTOR_FRUSTA, ifc.LATCHED)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    summary = json.loads(message)
    assert ok, summary["error"]
    assert summary["error"] is None
    count = summary["num_views"]
    assert 2 <= count <= 10
    per_view = summary["coverage_per_view"]
    assert len(per_view) == count
    assert all(b >= a for a, b in zip(per_view, per_view[1:]))
    assert summary["final_coverage"] >= 90 and summary["target_reached"]
    assert per_view[-1] == pytest.approx(graph.report()["coverage"], abs=1e-3)
    path = views.wait(lambda m: len(m.poses) == count, what=f"views path of {count} poses")
    assert path.header.frame_id == ifc.WORLD_FRAME
    markers = frusta.wait(lambda m: len(m.markers) == count, what=f"{count} frusta")
    assert [m.id for m in markers.markers] == list(range(count))


def test_a_manual_capture_during_an_inspection_fails_it_naming_why(
        make_graph, sphere_path) -> None:
    """A user's capture (scanner/capture_pose) booked between two views was taken as the
    next view: its coverage said as that view's, the budget spent, success reported."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER, "target_coverage": 99.9},
                       ScannerNode, TrackerNode, InspectorNode)
    manual = graph.client.create_publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE,
                                           ifc.COMMANDS)
    apart = ReentrantCallbackGroup()  # the plan's wait must not hold up what it waits for
    booked = Inbox()
    graph.client.create_subscription(PointCloud2, ifc.TRACKER_STATE, booked, ifc.LATCHED,
                                     callback_group=apart)
    plans = []

    def answer(request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        plans.append(request)
        if len(plans) == 1:  # between views 1 and 2, the user captures by hand
            seen = len(booked.items)
            manual.publish(pose_stamped(spherical_pose(2.0, 1.0, 0.45),
                                        Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME)))
            wait_until(lambda: len(booked.items) > seen, TIMEOUT, "the manual capture booked")
        response.plan = PathMsg(header=Header(frame_id=ifc.WORLD_FRAME), poses=[pose_stamped(
            spherical_pose(0.5 + len(plans), 1.2, 0.45), Header(frame_id=ifc.WORLD_FRAME))])
        return response

    graph.client.create_service(GetPlan, ifc.PLANNER_NEXT_VIEW, answer,
                                callback_group=ReentrantCallbackGroup())
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=60.0)
    summary = json.loads(message)
    assert not ok and summary["num_views"] == 1, summary
    assert ("view 2: the tracker booked a capture that is not this inspection's (3 views "
            "booked, this inspection took 2") in summary["error"], summary["error"]
    assert ifc.SCANNER_CAPTURE_POSE in summary["error"]


def test_a_second_inspect_call_is_refused_at_once_while_one_runs(
        make_graph, sphere_path) -> None:
    """It was queued behind the first and ran a second whole inspection after it."""
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", **FAST_TRACKER,
                        "target_coverage": 99.9, "max_views": 6},
                       ScannerNode, TrackerNode, PlannerNode, InspectorNode)
    worker, first, _ = graph.inspect_in_background()
    try:
        start = time.monotonic()
        ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=30.0)
        assert not ok and message == "an inspection is already running", message
        assert time.monotonic() - start < 2.0
    finally:
        worker.join(timeout=120.0)
    assert first["ok"], first  # the refusal left the running one alone


def test_an_object_changed_on_one_node_fails_the_inspection_naming_it(make_graph, sphere_path,
                                                                      tmp_path) -> None:
    """The scanner given another object mid-inspection scanned one object and scored it on
    the other (success reported); one left apart from the others mixed the next one."""
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", **FAST_TRACKER,
                        "target_coverage": 99.9, "max_views": 6},
                       ScannerNode, TrackerNode, PlannerNode, InspectorNode)
    scanner, tracker = graph.nodes[0], graph.nodes[1]
    box = tmp_path / "box.stl"
    trimesh.creation.box((0.12, 0.1, 0.08)).export(box)
    elsewhere = Node("scanner_node", namespace="another_cell", context=graph.context)
    elsewhere.declare_parameter("mesh", "")
    worker, outcome, _ = graph.inspect_in_background()
    try:
        # neither counts: the same object again, another graph's node of the same name
        assert scanner.set_parameters([Parameter("mesh", value=str(sphere_path))])[0].successful
        assert elsewhere.set_parameters([Parameter("mesh", value="other.stl")])[0].successful
        assert scanner.set_parameters([Parameter("mesh", value=str(box))])[0].successful
    finally:
        worker.join(timeout=120.0)
        elsewhere.destroy_node()
    error = json.loads(outcome["message"])["error"]
    assert not outcome["ok"] and f"scanner_node changed its mesh to {str(box)!r} during the " \
        "inspection: the views are not all of one object" in error, error
    # the scanner now holds the box, the tracker the sphere: the next one is refused
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=60.0)
    error = json.loads(message)["error"]
    assert not ok and "the nodes do not hold one object (scanner_node mesh=" in error, error
    assert str(box) in error and str(sphere_path) in error and "tracker_node" in error
    assert tracker.set_parameters([Parameter("mesh", value=str(box))])[0].successful
    # the planner still holds the sphere: refused; given none (mesh-free), it needs none
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=60.0)
    assert not ok and "planner_node mesh=" in json.loads(message)["error"], message
    assert graph.nodes[2].set_parameters([Parameter("mesh", value="")])[0].successful
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok and json.loads(message)["num_views"] >= 2, message


def test_inspector_without_tracker_fails_naming_the_service(make_graph) -> None:
    graph = make_graph({"step_timeout": 1.0}, PlannerNode, InspectorNode)
    start = time.monotonic()
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=15.0)
    elapsed = time.monotonic() - start
    assert not ok
    error = json.loads(message)["error"]
    assert "tracker/reset" in error
    assert elapsed < 5.0


@pytest.mark.parametrize("path_frame, pose_frame", [("map", "map"), (ifc.WORLD_FRAME, "map")])
def test_inspector_refuses_a_plan_in_another_frame(make_graph, sphere_path, path_frame: str,
                                                   pose_frame: str) -> None:
    """A planner of another make that answers in 'map': its views were captured as if they
    were in the world frame, and the inspection reported success."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER, "target_coverage": 99.0},
                       ScannerNode, TrackerNode, InspectorNode)
    answered = []

    def answer(request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        answered.append(request)
        pose = pose_stamped(spherical_pose(3.0, 1.2, 0.45), Header(frame_id=pose_frame))
        response.plan = PathMsg(header=Header(frame_id=path_frame), poses=[pose])
        return response

    graph.client.create_service(GetPlan, ifc.PLANNER_NEXT_VIEW, answer)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=60.0)
    summary = json.loads(message)
    assert not ok and answered
    assert "next_view plan is in frame(s)" in summary["error"], summary["error"]
    assert "'map'" in summary["error"] and f"expected {ifc.WORLD_FRAME!r}" in summary["error"]
    assert summary["num_views"] == 1  # the initial acquisition only
