"""msg_examples/*.yaml stay sendable: each resolves, fills, serialises and targets a real name."""
from __future__ import annotations

import importlib
import shlex
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message

from viewplan_ros.nodes import interfaces
from viewplan_ros.nodes.conversions import msg_to_points, msg_to_pose
from viewplan_ros.nodes.msg_yaml import (
    EXAMPLE_KEYS, fill_message, load_example, resolve_interface, type_name,
)

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "msg_examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.yaml"))

#: Every topic and service a user sends to by hand; each must have an example file.
USER_INPUTS = {
    interfaces.SCANNER_CAPTURE_POSE: "geometry_msgs/msg/PoseStamped",
    interfaces.SCANNER_CAPTURE: "std_srvs/srv/Trigger",
    interfaces.TRACKER_RESET: "std_srvs/srv/Trigger",
    interfaces.TRACKER_REPORT: "std_srvs/srv/Trigger",
    interfaces.TRACKER_ROI_INPUT: "sensor_msgs/msg/PointCloud2",
    interfaces.PLANNER_NEXT_VIEW: "nav_msgs/srv/GetPlan",
    interfaces.INSPECTOR_INSPECT: "std_srvs/srv/Trigger",
    interfaces.ROBOT_CAMERA_GOAL: "geometry_msgs/msg/PoseStamped",
    interfaces.ROBOT_TRAJECTORY: "trajectory_msgs/msg/JointTrajectory",
}
SERVICES = {interfaces.SCANNER_CAPTURE, interfaces.TRACKER_RESET, interfaces.TRACKER_REPORT,
            interfaces.PLANNER_NEXT_VIEW, interfaces.INSPECTOR_INSPECT}


def _graph_names() -> set[str]:
    """Every topic/service name interfaces.py defines (constants with a slash)."""
    return {value for key, value in vars(interfaces).items()
            if key.isupper() and isinstance(value, str) and "/" in value}


def _spec(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def _by_target() -> dict[str, Path]:
    return {_spec(path)["target"]: path for path in EXAMPLE_FILES}


def _check_pose_stamped(msg, frame: str = interfaces.WORLD_FRAME) -> None:
    """Frame, unit quaternion, and an optical axis (camera z) that looks at the origin."""
    assert msg.header.frame_id == frame
    q = msg.pose.orientation
    assert np.isclose(np.linalg.norm([q.x, q.y, q.z, q.w]), 1.0, atol=1e-9)
    p = msg.pose.position
    position = np.array([p.x, p.y, p.z])
    assert np.isclose(np.linalg.norm(position), 0.47)
    pose = msg_to_pose(msg.pose)
    np.testing.assert_allclose(pose.optical_axis, -position / np.linalg.norm(position), atol=1e-9)


def test_there_are_examples() -> None:
    assert len(EXAMPLE_FILES) >= len(USER_INPUTS)


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_example_loads_resolves_and_serialises(path: Path) -> None:
    spec = _spec(path)
    assert set(EXAMPLE_KEYS) <= set(spec), f"{path.name} lacks {set(EXAMPLE_KEYS) - set(spec)}"
    assert spec["kind"] in ("topic", "service")
    assert spec["target"] in _graph_names(), f"{path.name}: unknown target {spec['target']!r}"
    assert isinstance(spec["description"], str) and "\n" not in spec["description"].strip()
    interface, msg = load_example(path)
    assert interface == spec["interface"]
    package, kind, name = interface.split("/")
    assert kind == ("srv" if spec["kind"] == "service" else "msg")
    cls = resolve_interface(interface)
    assert type(msg) is cls
    generated = getattr(importlib.import_module(f"{package}.{kind}"), name)
    expected = generated.Request if kind == "srv" else generated
    assert cls is expected
    raw = serialize_message(msg)
    assert isinstance(raw, bytes) and len(raw) >= 4  # CDR header at least
    assert deserialize_message(raw, cls) == msg


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_command_matches_data(path: Path) -> None:
    """The ros2 CLI line sends what ``data`` says, to ``target``: the two cannot drift apart."""
    spec = _spec(path)
    args = shlex.split(spec["command"])
    if spec["kind"] == "topic":
        assert args[:4] == ["ros2", "topic", "pub", "--once"], spec["command"]
        args = args[4:]
    else:
        assert args[:3] == ["ros2", "service", "call"], spec["command"]
        args = args[3:]
    assert args[0].lstrip("/") == spec["target"]
    assert args[1] == spec["interface"]
    assert len(args) in (2, 3)
    sent = yaml.safe_load(args[2]) if len(args) == 3 else {}
    assert sent == (spec["data"] or {})


def test_every_user_input_has_an_example() -> None:
    by_target = _by_target()
    missing = sorted(set(USER_INPUTS) - set(by_target))
    assert not missing, f"no msg_examples/*.yaml for {missing}"
    for target, interface in USER_INPUTS.items():
        spec = _spec(by_target[target])
        assert spec["interface"] == interface, by_target[target].name
        assert spec["kind"] == ("service" if target in SERVICES else "topic")


def test_capture_pose_looks_at_origin() -> None:
    _, msg = load_example(EXAMPLES / "scanner_capture_pose.yaml")
    _check_pose_stamped(msg)
    q = msg.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (1.0, 0.0, 0.0, 0.0)


def test_next_view_request() -> None:
    _, request = load_example(EXAMPLES / "planner_next_view.yaml")
    _check_pose_stamped(request.start)
    assert request.goal.header.frame_id == interfaces.WORLD_FRAME
    assert request.goal.pose.orientation.w == 1.0  # ROS default, still a valid pose
    assert request.tolerance == 0.0


def test_roi_cloud_parses_to_three_points() -> None:
    _, cloud = load_example(EXAMPLES / "tracker_roi_points.yaml")
    assert cloud.header.frame_id == interfaces.WORLD_FRAME
    assert (cloud.height, cloud.width, cloud.point_step, cloud.row_step) == (1, 3, 12, 36)
    assert [f.name for f in cloud.fields] == ["x", "y", "z"]
    assert len(cloud.data) == 36 and cloud.is_dense and not cloud.is_bigendian
    points = msg_to_points(cloud)
    assert points.shape == (3, 3)
    np.testing.assert_array_equal(points, [[0.0, 0.0, 0.0625], [0.03125, 0.0, 0.0625],
                                           [0.0, 0.03125, 0.0625]])


def test_trigger_examples_are_empty() -> None:
    for path in EXAMPLE_FILES:
        spec = _spec(path)
        if spec["interface"] == "std_srvs/srv/Trigger":
            assert not spec["data"], path.name


def test_unknown_field_names_field_and_type() -> None:
    from geometry_msgs.msg import PoseStamped

    with pytest.raises(ValueError, match=r"'frame'.*std_msgs/msg/Header"):
        fill_message(PoseStamped(), {"header": {"frame": "world"}})
    with pytest.raises(ValueError, match=r"'positon'.*geometry_msgs/msg/Pose\b"):
        fill_message(PoseStamped(), {"pose": {"positon": {"x": 1.0}}})


def test_unknown_field_in_a_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    spec = _spec(EXAMPLES / "scanner_capture_pose.yaml")
    spec["data"]["pose"]["orientaton"] = spec["data"]["pose"].pop("orientation")
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(ValueError, match=r"bad\.yaml.*'orientaton'.*geometry_msgs/msg/Pose"):
        load_example(path)


def test_fill_nested_lists_bytes_time_and_arrays() -> None:
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import CameraInfo, CompressedImage
    from visualization_msgs.msg import MarkerArray

    path = fill_message(PathMsg(), {
        "header": {"frame_id": "world", "stamp": {"sec": 12, "nanosec": 5}},
        "poses": [{"pose": {"position": {"x": 1}}}, {"pose": {"position": {"y": 2.5}}}],
    })
    assert [p.pose.position.x for p in path.poses] == [1.0, 0.0]
    assert path.poses[1].pose.position.y == 2.5 and path.header.stamp.sec == 12
    markers = fill_message(MarkerArray(), {"markers": [
        {"id": 3, "type": 4, "points": [{"x": 0.1}, {"z": 1}], "color": {"a": 1}}]})
    assert markers.markers[0].id == 3 and len(markers.markers[0].points) == 2
    assert markers.markers[0].color.a == 1.0
    image = fill_message(CompressedImage(), {"format": "png", "data": b"\x89PNG"})
    assert bytes(image.data) == b"\x89PNG"
    info = fill_message(CameraInfo(), {"k": [1, 0, 0, 0, 1, 0, 0, 0, 1], "d": [0.1, 0]})
    assert list(info.k) == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    for msg in (path, markers, image, info):
        assert serialize_message(msg)
    assert type_name(info) == "sensor_msgs/msg/CameraInfo"


def test_fill_rejects_bad_values() -> None:
    """Jazzy's setters skip type checks by default, so fill_message must catch these itself."""
    from sensor_msgs.msg import CameraInfo, CompressedImage, PointCloud2

    with pytest.raises(ValueError, match=r"'k'.*9 items"):
        fill_message(CameraInfo(), {"k": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"'height'.*integer"):
        fill_message(PointCloud2(), {"height": 1.5})
    with pytest.raises(ValueError, match=r"'is_dense'"):
        fill_message(PointCloud2(), {"is_dense": "yes"})
    with pytest.raises(ValueError, match=r"'data'.*item 1: .*300"):
        fill_message(PointCloud2(), {"data": [1, 300]})
    with pytest.raises(ValueError, match=r"'header'.*mapping"):
        fill_message(PointCloud2(), {"header": "world"})
    with pytest.raises(ValueError, match=r"'format'.*CompressedImage.*string"):
        fill_message(CompressedImage(), {"format": 5})
    with pytest.raises(ValueError, match=r"'fields\[0\]\.nme'.*sensor_msgs/msg/PointField"):
        fill_message(PointCloud2(), {"fields": [{"nme": "x"}]})


@pytest.mark.parametrize("bad", ["geometry_msgs/PoseStamped", "geometry_msgs/msg/Nope",
                                 "no_such_pkg/msg/X", "std_srvs/action/Trigger"])
def test_resolve_interface_rejects(bad: str) -> None:
    with pytest.raises(ValueError, match=bad.split("/")[0]):
        resolve_interface(bad)
