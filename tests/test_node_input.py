"""In-process: every parameter has a range or a check; camera inputs as real drivers send
them; the scanner's capture-request contract; inputs that must never stall a node."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import trimesh
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from test_graph import _env
from test_nodes_inprocess import (
    FAST_TRACKER, TIMEOUT, TrackerIO, _Said, scan_points, view_pose, wait_until,
)
from viewplan_ros.core.coverage import CoverageTracker
from viewplan_ros.core.poses import CameraPose
from viewplan_ros.core.rois import rois_from_points
from viewplan_ros.core.sensor import SensorModel
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import cloud_to_msg, pose_stamped, stamp_key
from viewplan_ros.nodes.inspector_node import InspectorNode
from viewplan_ros.nodes.planner_node import PlannerNode
from viewplan_ros.nodes.scanner_node import ScannerNode
from viewplan_ros.nodes.shm import SHM_DIR, held_segments
from viewplan_ros.nodes.tracker_node import TrackerNode

NAN = float("nan")
#: (node, parameter, value) that every node must refuse at run time, keeping the old value.
REFUSED = [
    (InspectorNode, "initial_view", [1.0, 2.0]),
    (InspectorNode, "initial_view", [NAN, 0.7, 0.47]),
    (InspectorNode, "initial_view", [1.4, 0.7, -0.47]),
    (InspectorNode, "resend_interval", 0.0),
    (InspectorNode, "step_timeout", 0.0),
    (InspectorNode, "step_timeout", -1.0),
    (InspectorNode, "max_views", 0),
    (InspectorNode, "max_views", -1),
    (InspectorNode, "target_coverage", NAN),
    (PlannerNode, "tracker_timeout", 0.0),
    (PlannerNode, "max_views", -1),
    (PlannerNode, "target_coverage", 120.0),
    (PlannerNode, "action_mode", "greedy"),
    (PlannerNode, "sl_mode", "critic"),
    (PlannerNode, "rl_stall_cone_deg", 95.0),
    (PlannerNode, "rl_stall_gain", -0.1),
    (PlannerNode, "critic_draws", 5000),
    (TrackerNode, "roi_radius", NAN),
    (TrackerNode, "roi_points", 0),
    (TrackerNode, "state", "v3"),
    (TrackerNode, "depth_noise_std", -0.01),
    (TrackerNode, "target_size", 1e-12),  # a ground truth of one point
    (ScannerNode, "target_size", 0.005),
    (ScannerNode, "depth_noise_std", -0.01),
    (ScannerNode, "cloud_frame", "bogus"),
    (ScannerNode, "width", 100_000),
    (ScannerNode, "far", 1e6),
    (ScannerNode, "max_pose_distance", math.inf),
    # frame ids tf2 and RViz refuse, and a camera frame that is the world frame (a cloud in
    # it would be moved by the capture pose twice)
    (ScannerNode, "world_frame", ""),
    (ScannerNode, "camera_frame", ifc.WORLD_FRAME),
    (TrackerNode, "world_frame", " world"),
    (TrackerNode, "camera_frame", ifc.WORLD_FRAME),
    (TrackerNode, "world_frame", ifc.CAMERA_FRAME),
    (PlannerNode, "world_frame", ""),
    (InspectorNode, "world_frame", "/world"),
]


@pytest.mark.parametrize("node_class, name, value", REFUSED,
                         ids=[f"{c.__name__}-{n}-{v}" for c, n, v in REFUSED])
def test_out_of_range_parameters_are_refused_with_the_reason(make_graph, sphere_path,
                                                             node_class, name, value) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, node_class)
    node = graph.nodes[0]
    before = node.get_parameter(name).value
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful, (name, value)
    assert name in result.reason or "range" in result.reason, result.reason
    assert node.get_parameter(name).value == before


def test_start_up_values_outside_their_range_fail_with_the_reason(ros_domain) -> None:
    for args, name in ((["-p", "resend_interval:=0.0"], "resend_interval"),
                       (["-p", "initial_view:=[1.0, 2.0]"], "initial_view"),
                       (["-p", "max_views:=-1"], "max_views")):
        context = Context()
        rclpy.init(context=context, domain_id=ros_domain, args=["--ros-args", *args])
        try:
            with pytest.raises(InvalidParameterValueException, match=name):
                InspectorNode(context=context)
        finally:
            rclpy.try_shutdown(context=context)


def test_a_tracker_started_with_the_world_as_camera_frame_fails_with_the_reason(
        ros_domain) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain,
               args=["--ros-args", "-p", f"camera_frame:={ifc.WORLD_FRAME}"])
    try:
        with pytest.raises(InvalidParameterValueException, match="must differ from world"):
            TrackerNode(context=context)
    finally:
        rclpy.try_shutdown(context=context)


def test_parameter_ranges_are_declared_for_ros2_param_describe(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, ScannerNode, TrackerNode,
                       PlannerNode, InspectorNode)
    for node in graph.nodes:
        for name, param in node.get_parameters_by_prefix("").items():
            if param.type_ in (Parameter.Type.INTEGER, Parameter.Type.DOUBLE):
                descriptor = node.describe_parameter(name)
                ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
                assert ranges or name == "use_sim_time", (node.get_name(), name)


def test_tracker_books_a_best_effort_camera(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "sensor_qos": "best_effort", **FAST_TRACKER},
                       TrackerNode)
    inbox = graph.subscribe(PointCloud2, ifc.TRACKER_STATE, ifc.LATCHED)
    driver = graph.publisher(PointCloud2, ifc.SCANNER_POINTS, qos_profile_sensor_data)
    stamp = graph.now()
    points = scan_points(sphere_path, view_pose())
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:  # best effort may lose one: a driver streams anyway
        driver.publish(cloud_to_msg(points, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
        if not inbox.stays_empty(lambda m: stamp_key(m.header.stamp) == stamp_key(stamp), 0.2):
            break
    report = graph.report()
    assert report["views"] == 1 and report["coverage"] > 0


def test_scanner_latest_capture_request_wins_and_drops_are_counted(make_graph, sphere_path
                                                                   ) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    scanner = graph.nodes[0]
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    stamps = [Time(sec=1000 + i) for i in range(50)]
    for i, stamp in enumerate(stamps):  # 50 requests at 50 Hz
        request.publish(pose_stamped(view_pose(0.1 * i), Header(stamp=stamp,
                                                                frame_id=ifc.WORLD_FRAME)))
        time.sleep(0.02)
    clouds.wait_stamp(stamps[-1], what="the capture of the last request")
    wait_until(lambda: len(clouds.items) + scanner.dropped_requests == len(stamps), TIMEOUT,
               "every request captured or counted as dropped")
    taken = [stamp_key(c.header.stamp) for c in clouds.items]
    assert taken == sorted(taken) and len(set(taken)) == len(taken)  # in order, once each


def test_scanner_refuses_far_poses_at_once_and_keeps_capturing(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    far = pose_stamped(view_pose(r=0.4), Header(stamp=Time(sec=5), frame_id=ifc.WORLD_FRAME))
    far.pose.position.x = 1e308
    start = time.monotonic()
    request.publish(far)
    good = Time(sec=6)
    request.publish(pose_stamped(view_pose(), Header(stamp=good, frame_id=ifc.WORLD_FRAME)))
    clouds.wait_stamp(good, what="the capture after the refused pose")
    assert time.monotonic() - start < 2.0
    assert [stamp_key(c.header.stamp) for c in clouds.items] == [stamp_key(good)]


def test_scanner_answers_refused_requests_on_its_errors_topic(make_graph, sphere_path) -> None:
    """The executive waits for a capture's stamp: a request refused on arrival (too far, in
    another frame) is answered on scanner/errors with the reason, not only logged."""
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    errors = graph.subscribe(String, ifc.SCANNER_ERRORS, ifc.PROGRESS)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    far = pose_stamped(view_pose(), Header(stamp=Time(sec=7), frame_id=ifc.WORLD_FRAME))
    far.pose.position.x = 10.0
    request.publish(far)
    request.publish(pose_stamped(view_pose(), Header(stamp=Time(sec=8), frame_id="map")))
    for sec, reason in ((7, "max_pose_distance"), (8, "'map'")):
        error = json.loads(errors.wait(lambda m, sec=sec: json.loads(m.data)["stamp"] == [sec, 0],
                                       what=f"the refusal of request {sec}").data)
        assert reason in error["error"], error


def test_scanner_refuses_a_robot_camera_pose_beyond_its_limit(make_graph, sphere_path) -> None:
    graph = make_graph({"mesh": sphere_path, "pose_source": "robot"}, ScannerNode)
    errors = graph.subscribe(String, ifc.SCANNER_ERRORS, ifc.PROGRESS)
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    robot = graph.publisher(PoseStamped, ifc.ROBOT_CAMERA_POSE, ifc.ROBOT_STATE)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    stamp = graph.now()
    far = pose_stamped(view_pose(), Header(stamp=stamp, frame_id=ifc.WORLD_FRAME))
    far.pose.position.x = 1e308
    robot.publish(far)
    request.publish(pose_stamped(view_pose(), Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    error = json.loads(errors.wait(what="the refusal of the far robot pose").data)
    assert "robot camera pose" in error["error"] and "max_pose_distance" in error["error"]
    assert clouds.stays_empty()  # nothing captured at 1e308 m


def test_tracker_refuses_an_roi_cloud_with_a_label_per_point(make_graph, sphere_path) -> None:
    """One RoI per distinct label: 5,000 labels would hold the tracker's lock for seconds."""
    graph = make_graph({"mesh": sphere_path, "task": "roi", **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    taken: list[int] = []  # the RoI count of every new inspection the tracker starts
    reset = tracker._reset_locked
    tracker._reset_locked = lambda rois=None, seed=None: (taken.append(len(rois or [])),
                                                          reset(rois, seed))
    detector = graph.publisher(PointCloud2, ifc.TRACKER_ROI_INPUT, ifc.COMMANDS)
    points = tracker.episode.ground_truth.points[:5000]
    msg = cloud_to_msg(points, Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME),
                       extra={"roi": np.arange(len(points), dtype=np.float32)})
    start = time.monotonic()
    detector.publish(msg)
    good = cloud_to_msg(points[:50], Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME),
                        extra={"roi": np.zeros(50, dtype=np.float32)})
    detector.publish(good)
    wait_until(lambda: taken, TIMEOUT, "the one-label RoI cloud taken")
    assert taken == [1] and time.monotonic() - start < 3.0  # the 5,000 labels never were


def test_tracker_drops_far_capture_points_and_books_the_rest(make_graph, sphere_path) -> None:
    """A capture with a driver's finite no-return value (3.4e38 m): that point is dropped,
    said in the log, and the capture counts as it would without it, once."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    io = TrackerIO(graph)
    points = scan_points(sphere_path, view_pose())
    expected = CoverageTracker(graph.nodes[0].episode.ground_truth).update(points).coverage
    bad = cloud_to_msg(np.vstack([points, [[3.4e38, 0.0, 0.0]]]),
                       Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME))
    for _ in range(2):  # re-sent: the stamp counts once
        io.send(bad)
    report = graph.report()
    assert report["views"] == 1 and report["points"] == len(points)
    assert expected > 0 and report["coverage"] == pytest.approx(expected, abs=1e-4)


def test_tracker_ignores_capture_poses_in_another_frame(make_graph, sphere_path) -> None:
    """A capture pose in a frame that is not the world (an arm's base frame, no tf here) is
    never used to place a camera-frame cloud: the cloud waits for the world-frame pose."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    io = TrackerIO(graph)
    pose = view_pose(2.0, 1.9, 0.45)
    points = scan_points(sphere_path, pose)
    stamp = io.hold_back(tracker, points, pose)
    key = stamp_key(stamp)
    shifted = CameraPose(pose.position + [0.05, 0.0, 0.0], pose.rotation)
    io.poses.publish(pose_stamped(shifted, Header(stamp=stamp, frame_id="base_link")))
    assert io.state.stays_empty(lambda m: stamp_key(m.header.stamp) == key)
    assert graph.report()["views"] == 0 and key in tracker._pending
    io.poses.publish(pose_stamped(pose, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    io.state.wait_stamp(stamp, what="the state once the world-frame pose came")
    assert graph.report()["views"] == 1 and graph.report()["coverage"] > 10


def test_tracker_places_roi_clouds_by_their_frame_and_keeps_them_through_a_rebuild(
        make_graph, sphere_path) -> None:
    """RoI clouds: in the world frame as they are, in the camera frame with the pose of the
    capture of their stamp, in any other frame (or a camera frame without that pose) refused
    by name; a parameter change that rebuilds the episode keeps the detector's RoIs, one
    that changes the object does not."""
    graph = make_graph({"mesh": sphere_path, "task": "roi", **FAST_TRACKER}, TrackerNode)
    tracker = graph.nodes[0]
    io = TrackerIO(graph)
    detector = graph.publisher(PointCloud2, ifc.TRACKER_ROI_INPUT, ifc.COMMANDS)
    cap = tracker.episode.ground_truth.points[:40]
    expected = rois_from_points(tracker.episode.ground_truth.points, cap,
                                tracker.episode.ground_truth.seen_threshold)
    resets: list[int] = []
    reset = tracker._reset_locked
    tracker._reset_locked = lambda rois=None, seed=None: (resets.append(len(rois or [])),
                                                          reset(rois, seed))
    pose = view_pose()
    unposed, stamp = Time(sec=3), graph.now()
    in_camera = (cap - pose.position) @ pose.rotation
    io.poses.publish(pose_stamped(pose, Header(stamp=stamp, frame_id=ifc.WORLD_FRAME)))
    wait_until(lambda: stamp_key(stamp) in tracker._poses, TIMEOUT, "the capture pose")
    part = cap[:10]  # on the object as world points: taken if its frame were not read
    detector.publish(cloud_to_msg(part, Header(stamp=stamp, frame_id="base_link")))
    detector.publish(cloud_to_msg(in_camera, Header(stamp=unposed, frame_id=ifc.CAMERA_FRAME)))
    detector.publish(cloud_to_msg(in_camera, Header(stamp=stamp, frame_id=ifc.CAMERA_FRAME)))
    wait_until(lambda: tracker.episode.rois_given and len(tracker.episode.rois[0]) == len(
        expected), TIMEOUT, "the camera-frame RoI cloud taken")
    assert resets == [1]  # in order on one topic: the two before it were refused
    np.testing.assert_array_equal(np.sort(tracker.episode.rois[0]), np.sort(expected))
    result = tracker.set_parameters([Parameter("depth_noise_std", value=0.0002)])[0]
    assert result.successful, result.reason
    assert tracker.episode.rois_given and graph.report()["rois"] == [len(expected)]
    np.testing.assert_array_equal(np.sort(tracker.episode.rois[0]), np.sort(expected))
    # another object (here the same shape at its own size: the RoIs would still fit it):
    # the detector looked at the old one, so its RoIs go
    same_size = float(trimesh.load(sphere_path).extents.max())
    assert tracker.set_parameters([Parameter("target_size", value=same_size)])[0].successful
    assert not tracker.episode.rois_given and graph.report()["rois"] == [150]


def test_inspector_fails_an_inspection_whose_tracker_is_reset_under_it(make_graph,
                                                                       sphere_path) -> None:
    """Another client resets the tracker during an inspection (a detector's RoI cloud does
    too): the inspection fails saying so instead of mixing two inspections' views."""
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", "target_coverage": 100.0,
                        "max_views": 8, **FAST_TRACKER},
                       ScannerNode, TrackerNode, PlannerNode, InspectorNode)
    worker, answer, _ = graph.inspect_in_background()
    assert graph.trigger(ifc.TRACKER_RESET)[0]
    worker.join(timeout=130.0)
    assert answer.get("ok") is False, answer
    error = json.loads(answer["message"])["error"]
    assert "tracker was reset during the inspection" in error, error


def test_inspector_stamps_every_request_anew_on_a_coarse_clock(make_graph) -> None:
    """Scanner, tracker and robot tell requests apart by stamp: on a clock that has not
    moved (sim time at a low rate) the inspector's requests still get distinct stamps."""
    graph = make_graph({}, InspectorNode)
    inspector = graph.nodes[0]
    frozen = rclpy.time.Time(seconds=5, nanoseconds=999_999_999)
    inspector.get_clock = lambda: type("Frozen", (), {"now": lambda self: frozen})()
    stamps = [stamp_key(inspector._fresh_header().stamp) for _ in range(3)]
    assert stamps == [(5, 999_999_999), (6, 0), (6, 1)]


@pytest.mark.parametrize("cell", ["", "default"])
def test_planner_refuses_a_view_to_realise_out_of_its_box(make_graph, sphere_path,
                                                          cell: str) -> None:
    """In free space and in a cell alike: in the cell a view 1e308 m away failed with
    'cannot convert float infinity to integer', and one past max_radius or at the centre
    was moved to a feasible view instead of refused."""
    from nav_msgs.srv import GetPlan

    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", "max_radius": 0.5,
                        **({"cell": cell} if cell else {}), **FAST_TRACKER},
                       TrackerNode, PlannerNode)
    for x, reason in ((1e308, "max_radius"), (1e-300, "outside"), (1e-4, "outside"),
                      (0.6, "outside [0.001, max_radius 0.5] m"), (0.4, None)):
        request = GetPlan.Request()
        request.goal = pose_stamped(view_pose(), Header(frame_id=ifc.WORLD_FRAME))
        request.goal.pose.position.x, request.goal.pose.position.y = x, 0.0
        request.goal.pose.position.z = 0.0
        plan = graph.call(GetPlan, ifc.PLANNER_NEXT_VIEW, request, timeout=120.0).plan
        if reason is None:
            assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1
            assert cell or plan.poses[0].pose.position.x == 0.4  # a cell may move it
        else:
            assert plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX), plan.header
            assert reason in plan.header.frame_id and not plan.poses


def test_frusta_are_drawn_from_the_cameras_own_camera_info(make_graph, sphere_path) -> None:
    """A camera that is not the default (here 60 x 30 degrees) gets frusta of its own."""
    params = {"mesh": sphere_path, "policy": "heuristic", "fov_x_deg": 60.0,
              "fov_y_deg": 30.0, "width": 320, "height": 240, **FAST_TRACKER}
    graph = make_graph(params, ScannerNode, TrackerNode, PlannerNode, InspectorNode)
    frusta = graph.subscribe(MarkerArray, ifc.INSPECTOR_FRUSTA, ifc.LATCHED)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok, message
    marker = frusta.wait(what="frusta").markers[0]
    p = np.array([[q.x, q.y, q.z] for q in marker.points])
    apex, corners = p[0], p[[1, 5, 9, 13]]
    rays = corners - apex
    k = SensorModel(320, 240, 60.0, 30.0).intrinsic_matrix  # what this camera's K says
    pixels = np.array([[-0.5, -0.5], [319.5, -0.5], [319.5, 239.5], [-0.5, 239.5]])
    expected = np.column_stack([(pixels[:, 0] - k[0, 2]) / k[0, 0],
                                (pixels[:, 1] - k[1, 2]) / k[1, 1], np.ones(4)])

    def angles(v: np.ndarray) -> np.ndarray:
        u = v / np.linalg.norm(v, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(u * np.roll(u, -1, axis=0), axis=1), -1, 1)))

    np.testing.assert_allclose(angles(rays), angles(expected), atol=0.05)
    default = SensorModel().intrinsic_matrix
    assert not np.allclose(default, k)  # a default-sensor frustum would fail the check


@pytest.mark.parametrize("model_yaml", ["{}\n", "[1, 2]\n", "encoder: pointnet\n"])
def test_planner_survives_a_broken_sl_checkpoint(make_graph, tmp_path, model_yaml) -> None:
    (tmp_path / "model.pt").write_bytes(b"not weights")
    (tmp_path / "model.yaml").write_text(model_yaml)
    graph = make_graph({"policy": "sl", "task": "roi",
                        "checkpoint": str(tmp_path / "model.pt")}, PlannerNode)
    planner = graph.nodes[0]
    plan = graph.next_view()
    assert plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
    assert "model" in plan.header.frame_id
    assert planner.set_parameters([Parameter("policy", value="heuristic")])[0].successful
    assert planner.policy is not None and planner.policy.name == "heuristic"


def test_planner_greedy_plans_from_a_visibility_cache(make_graph, sphere_path, tmp_path) -> None:
    """With a cache of this mesh, sensor and ground truth, greedy decides from it."""
    from viewplan_ros.core.coverage import CoverageConfig
    from viewplan_ros.core.objects import load_object
    from viewplan_ros.core.visibility import build_cache

    sensor = {"width": 86, "height": 60}
    mesh, _ = load_object(str(sphere_path))
    build_cache(mesh, SensorModel(86, 60), CoverageConfig(gt_points=2000), cache_dir=tmp_path)
    graph = make_graph({"mesh": sphere_path, "policy": "greedy", "cache_dir": str(tmp_path),
                        **sensor, **FAST_TRACKER}, ScannerNode, TrackerNode, PlannerNode,
                       InspectorNode)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok, message
    planner = next(n for n in graph.nodes if isinstance(n, PlannerNode))
    assert planner.policy.cache is not None  # every decision came from the cache


def test_inspector_survives_an_uncalibrated_camera_info(make_graph, sphere_path) -> None:
    """A driver's CameraInfo with K all zeros used to end the inspector at the first view."""
    from sensor_msgs.msg import CameraInfo

    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", **FAST_TRACKER},
                       TrackerNode, PlannerNode, InspectorNode, ScannerNode)
    bad = graph.publisher(CameraInfo, ifc.SCANNER_CAMERA_INFO, ifc.SENSOR_DATA)
    bad.publish(CameraInfo(width=640, height=480))  # K = 0
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok, message
    inspector = graph.nodes[2]
    tiny = CameraInfo(width=640, height=480)  # finite and > 0, but frusta of inf and NaN
    tiny.k = [1e-310, 0.0, 320.0, 0.0, 1e-310, 240.0, 0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="plausible focal length"):
        inspector._on_camera_info.__wrapped__(inspector, tiny)
    bad.publish(tiny)
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)  # still serving
    assert ok, message


def test_initial_view_set_as_ros2_param_set_sends_it(make_graph) -> None:
    """``ros2 param set`` delivers a double array as array.array, not a list."""
    import array

    graph = make_graph({}, InspectorNode)
    inspector = graph.nodes[0]
    value = array.array("d", [1.0, 0.5, 0.4])
    result = inspector.set_parameters([Parameter("initial_view", Parameter.Type.DOUBLE_ARRAY,
                                                 value)])[0]
    assert result.successful, result.reason
    assert list(inspector.get_parameter("initial_view").value) == [1.0, 0.5, 0.4]


def test_unstamped_capture_requests_are_counted_when_superseded(make_graph, sphere_path
                                                                ) -> None:
    graph = make_graph({"mesh": sphere_path}, ScannerNode)
    scanner = graph.nodes[0]
    clouds = graph.subscribe(PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
    request = graph.publisher(PoseStamped, ifc.SCANNER_CAPTURE_POSE, ifc.COMMANDS)
    for i in range(30):  # as `ros2 topic pub --rate 50` with the shipped example: no stamp
        request.publish(pose_stamped(view_pose(0.1 * i), Header(frame_id=ifc.WORLD_FRAME)))
        time.sleep(0.01)
    wait_until(lambda: len(clouds.items) + scanner.dropped_requests == 30, TIMEOUT,
               "every unstamped request captured or counted as dropped")


def test_default_planner_names_a_v1_state_and_keeps_serving(make_graph, sphere_path) -> None:
    """The default policy (nbv) needs the V2 state: a tracker publishing V1 fails the
    inspection with that reason, and the planner serves the next one once the tracker
    publishes V2."""
    from viewplan_ros.core.policies import DEFAULT_POLICY

    graph = make_graph({"mesh": sphere_path, "state": "v1", **FAST_TRACKER},
                       TrackerNode, PlannerNode, InspectorNode, ScannerNode)
    planner = graph.nodes[1]
    assert planner.get_parameter("policy").value == DEFAULT_POLICY
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert not ok and "V2" in message, message
    tracker = graph.nodes[0]
    assert tracker.set_parameters([Parameter("state", value="v2")])[0].successful
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok, message


def test_planner_refuses_to_plan_for_a_tracker_of_the_other_task(
        make_graph, sphere_path) -> None:
    """A planner set to the roi task beside a coverage tracker would plan the inspection with
    the other task's policy: the inspection fails naming both tasks, and once they agree the
    same planner serves it."""
    graph = make_graph({"mesh": sphere_path, **FAST_TRACKER}, TrackerNode, PlannerNode,
                       InspectorNode, ScannerNode)
    planner = graph.nodes[1]
    assert planner.set_parameters([Parameter("task", value="roi")])[0].successful
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert not ok and ("the tracker runs the coverage task, this planner's nbv policy the "
                       "roi task" in message), message
    assert planner.set_parameters([Parameter("task", value="coverage")])[0].successful
    ok, message = graph.trigger(ifc.INSPECTOR_INSPECT, timeout=120.0)
    assert ok, message
    # an inspector not told the object's name reports the tracker's name of it
    assert json.loads(message)["object_name"] == graph.nodes[0].object_name != "object"


def test_planner_names_a_state_whose_d_is_not_a_v2_label(make_graph, sphere_path) -> None:
    """A tracker that is not ours may send d as a score (0.5) or NaN: the plan fails naming
    it instead of reading 0.5 as seen; the planner serves again on the tracker's own state."""
    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", "task": "roi",
                        **FAST_TRACKER}, TrackerNode, PlannerNode)  # roi: a state at once
    assert graph.next_view().header.frame_id == ifc.WORLD_FRAME
    forged = graph.publisher(PointCloud2, ifc.TRACKER_STATE, ifc.LATCHED)
    xyz = graph.nodes[0].episode.ground_truth.points[:512]
    for d in (0.5, NAN):
        forged.publish(cloud_to_msg(xyz, Header(stamp=graph.now(), frame_id=ifc.WORLD_FRAME),
                                    extra={"d": np.full(len(xyz), d, dtype=np.float32)}))
        wait_until(lambda: graph.next_view().header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX),
                   TIMEOUT, "the forged state read")
        error = graph.next_view().header.frame_id
        assert "d = " in error and "V2 needs -1" in error, error
    assert graph.call(Trigger, ifc.TRACKER_RESET).success  # the tracker publishes again
    plan = graph.next_view()
    assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1


def test_planner_names_a_start_pose_it_cannot_order_from(make_graph, sphere_path) -> None:
    from nav_msgs.srv import GetPlan

    graph = make_graph({"mesh": sphere_path, "policy": "heuristic", "task": "roi",
                        **FAST_TRACKER}, TrackerNode, PlannerNode)
    for frame, x, reason in (("map", 0.4, "start pose is in frame 'map'"),
                             (ifc.WORLD_FRAME, NAN, "start_position must be finite"),
                             (ifc.WORLD_FRAME, 0.4, None)):
        request = GetPlan.Request()
        request.start = pose_stamped(view_pose(), Header(frame_id=frame))
        request.start.pose.position.x = x
        plan = graph.call(GetPlan, ifc.PLANNER_NEXT_VIEW, request).plan
        if reason is None:
            assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1
        else:
            assert reason in plan.header.frame_id and not plan.poses, plan.header.frame_id


def test_inspector_forgets_robot_answers_nobody_waits_for(make_graph) -> None:
    """Another client's goals are answered on the same topics for days: the inspector keeps
    the latest MAX_GOALS of them, not all."""
    from viewplan_ros.nodes.common import MAX_GOALS

    graph = make_graph({}, InspectorNode)
    inspector = graph.nodes[0]
    status = graph.publisher(String, ifc.ROBOT_STATUS, ifc.PROGRESS)
    arrived = graph.publisher(PoseStamped, ifc.ROBOT_ARRIVED, ifc.COMMANDS)
    for i in range(MAX_GOALS + 50):  # one at a time: a burst would overrun the queues
        status.publish(String(data=json.dumps({"kind": "goal", "goal": [i, 0],
                                               "state": "arrived"})))
        arrived.publish(pose_stamped(view_pose(), Header(stamp=Time(sec=i),
                                                         frame_id=ifc.WORLD_FRAME)))
        wait_until(lambda i=i: (i, 0) in inspector._goal_status and (i, 0) in inspector._arrived,
                   TIMEOUT, f"the answers to goal {i}")
    assert len(inspector._goal_status) == len(inspector._arrived) == MAX_GOALS
    assert (0, 0) not in inspector._goal_status  # the oldest went first


def test_a_node_process_stops_cleanly_when_its_executor_raises_while_shut_down(
        monkeypatch, ros_domain, capsys) -> None:
    """rclpy's executor can raise a plain RuntimeError while SIGINT shuts its context down
    (ros2/rclpy#1279; a scanner_node exited 1 so under load): exit code 0, saying so. The
    same error with the context still up is a fault: exit code 1, named."""
    from rclpy.node import Node

    from viewplan_ros.nodes import common

    class Racing:  # the executor as it fails under a signal
        def __init__(self, *args, **kwargs) -> None:
            pass

        def add_node(self, node) -> None:
            pass

        def spin(self) -> None:
            rclpy.shutdown()  # what the SIGINT handler does
            raise RuntimeError("Unable to convert call argument '0' to Python object")

    class Late(Racing):  # it raises just before the handler's shutdown shows (seen in CI)
        def spin(self) -> None:
            threading.Timer(0.3, rclpy.shutdown).start()
            raise RuntimeError("Unable to convert call argument '0' to Python object")

    class Faulty(Racing):
        def spin(self) -> None:
            raise RuntimeError("Unable to convert call argument '0' to Python object")

    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    monkeypatch.setattr(common, "SingleThreadedExecutor", Racing)
    assert common.spin_node(lambda: Node("racing_node"), args=[]) == 0
    assert "stopped: the executor raised while shutting down" in capsys.readouterr().err
    monkeypatch.setattr(common, "SingleThreadedExecutor", Late)
    assert common.spin_node(lambda: Node("late_node"), args=[]) == 0
    assert "stopped: the executor raised while shutting down" in capsys.readouterr().err
    monkeypatch.setattr(common, "SingleThreadedExecutor", Faulty)
    assert common.spin_node(lambda: Node("faulty_node"), args=[]) == 1
    assert "fatal: RuntimeError: Unable to convert" in capsys.readouterr().err


_STUCK_NODE = """
import sys, time
from rclpy.node import Node
from viewplan_ros.nodes import common


class Stuck(Node):  # a teardown that never ends (as a DDS participant's can under load)
    def __init__(self):
        super().__init__("stuck_node")
        print("up", flush=True)

    def destroy_node(self):
        print("tearing down", flush=True)
        time.sleep(600)


sys.exit(common.spin_node(Stuck, args=[], teardown_s=1.0))
"""


def test_a_node_process_whose_teardown_hangs_still_stops_when_asked(ros_domain) -> None:
    """A node process asked to stop (SIGINT) whose teardown hangs exits within its bound
    with the stop's exit code, saying why and where it hung (the stacks, in its log); a
    SIGUSR1 first writes its stacks without stopping it (NodeGraph.stop asks before it
    kills)."""
    env = _env(ros_domain)
    proc = subprocess.Popen([sys.executable, "-c", _STUCK_NODE], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout.readline() == "up\n", proc.communicate()  # built, about to spin
        held = held_segments(proc.pid)
        proc.send_signal(signal.SIGUSR1)
        time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()
        start = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20.0)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "tearing down" in out
    assert err.count("Thread 0x") >= 2  # the stacks on SIGUSR1, then at the cut
    assert "the teardown did not finish within 1 s" in err
    assert "destroy_node" in err.split("the teardown did not finish")[1]  # where it hung
    assert took < 10.0, took
    # its shared memory goes with it, as its teardown would have removed it (RAM otherwise)
    assert held and not [n for n in held if (SHM_DIR / n).exists()], held


_STUCK_WITH_CONTEXT_UP = """
import sys, time
from rclpy.node import Node
from viewplan_ros.nodes import common


class Stuck(Node):  # its spin ends with the context still up, then its teardown hangs
    def __init__(self):
        super().__init__("stuck_node")
        self.create_timer(0.05, self.end)

    def end(self):
        raise KeyboardInterrupt  # as Python's own SIGINT handler would, before rclpy's

    def destroy_node(self):
        print("tearing down", flush=True)
        time.sleep(600)


sys.exit(common.spin_node(Stuck, args=[], teardown_s=1.0))
"""


def test_a_teardown_that_hangs_with_the_context_still_up_is_cut_short(ros_domain) -> None:
    """Seen in CI: a tracker node stuck in destroy_node after SIGINT with rclpy.ok() still
    true, killed only by the graph's SIGKILL. The bound runs from the teardown's start too."""
    env = _env(ros_domain)
    proc = subprocess.run([sys.executable, "-c", _STUCK_WITH_CONTEXT_UP], env=env, text=True,
                          capture_output=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "tearing down" in proc.stdout
    assert "the teardown did not finish within 1 s" in proc.stderr, proc.stderr


_DEAF_NODE = """
import faulthandler, signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)  # as spin_node
print("up", flush=True)


def deaf_to_stops():
    while True:
        time.sleep(0.01)


deaf_to_stops()
"""


def test_a_node_that_ignores_every_stop_is_killed_after_its_stacks_are_in_its_log(
        tmp_path) -> None:
    """NodeGraph.stop on a node deaf to SIGINT and SIGTERM: it asks for the stacks
    (SIGUSR1), waits for them in the node's log, then kills; the log says where it was."""
    from viewplan_ros.nodes.graph import GraphConfig, NodeGraph

    class Deaf(NodeGraph):
        def command(self, name: str) -> list[str]:
            return [sys.executable, "-c", _DEAF_NODE]

    graph = Deaf(GraphConfig(policy="heuristic"), log_dir=tmp_path)
    graph.start_node("deaf_node")
    log = tmp_path / "deaf_node.log"
    wait_until(lambda: log.read_text().startswith("up"), 20.0, "the node to start")
    codes = graph.stop(grace=0.3)
    assert codes == {"deaf_node": -signal.SIGKILL}
    text = log.read_text(errors="replace")
    assert "most recent call first" in text and "deaf_to_stops" in text, text


def test_a_node_started_with_a_parameter_it_does_not_have_names_it_and_runs_on(
        ros_domain, tmp_path) -> None:
    """rclpy drops start-up values for undeclared names without a word, so a typo in a
    params file would run the node on its default: the node's log names each one (with the
    nearest real name) and the node runs on. A QoS override is one too: no node here
    declares any (graph_params refuses them in a file alike)."""
    params = tmp_path / "typo.yaml"
    params.write_text("inspector_node:\n  ros__parameters:\n    max_veiws: 3\n"
                      "    colour: blue\n    qos_overrides./tf.publisher.depth: 3\n")
    log = tmp_path / "inspector_node.log"
    env = _env(ros_domain)
    with log.open("w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "viewplan_ros.nodes.inspector_node",
                                 "--ros-args", "--params-file", str(params)],
                                env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: all(f"{name}' given" in log.read_text() for name in (
            "colour", "max_veiws", "qos_overrides./tf.publisher.depth")), 30.0,
            "the start-up report")
        text = log.read_text()
        assert ("parameter 'max_veiws' given at start-up is not one of inspector_node's "
                "parameters and was ignored (did you mean 'max_views'?)") in text, text
        assert "did you mean" not in text.split("'colour'")[1].splitlines()[0], text
        time.sleep(0.5)
        assert proc.poll() is None, text
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20.0) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("data, message", [
    ("[]", "robot status is not a JSON object: '[]'"),
    ("null", "robot status is not a JSON object"),
    ('{"kind": "goal", "state": "failed", "goal": null}',
     "robot status 'goal' must be the goal's stamp [sec, nanosec], got None"),
    ('{"kind": "goal", "state": "failed", "goal": [1.5, "x"]}',
     "robot status 'goal' must be the goal's stamp"),
])
def test_planner_names_what_is_wrong_with_a_robot_status(make_graph, monkeypatch, data: str,
                                                         message: str) -> None:
    """Garbage on robot/status was logged as a Python error ('list' object has no attribute
    'get'); the planner plans on either way."""
    graph = make_graph({}, PlannerNode)
    planner = graph.nodes[0]
    said = _Said()
    monkeypatch.setattr(planner, "get_logger", lambda: said)
    planner._on_robot_status(String(data=data))
    assert len(said.lines) == 1 and said.lines[0][0] == "error", said.lines
    assert said.lines[0][1].startswith(f"robot status refused: ValueError: {message}"), said
